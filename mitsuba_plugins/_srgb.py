"""Mitsuba's RGB-to-spectrum upsampling of many colours at once, in numpy.

``mi.srgb_model_fetch`` (Jakob & Hanika 2019) takes one scalar colour (about 2 us a
call); a plugin that upsamples a table of a million texels at load time, as Mitsuba's
``bitmap`` texture does per pixel in spectral variants, needs it vectorised.  This is
``rgb2spec_fetch`` of the ``rgb2spec`` library Mitsuba links, on the coefficient table
Mitsuba ships (``data/srgb.coeff``): the closed form for grey inputs, else a trilinear
lookup in the table's (largest component, x, y) parametrisation.  The tests hold it to
``mi.srgb_model_fetch`` itself; the coefficients are those of
``mi.srgb_model_eval``'s sigmoid polynomial.

An unbounded colour (a BRDF value) is upsampled scaled (:func:`fetch_scaled`): divided
by its largest component, the coefficients of that colour, and the factor kept.  The
spectrum then never exceeds the colour's largest component (the sigmoid is in [0, 1]),
so a table whose RGB albedos are below 1 stays below 1 at every wavelength, and the
round trip back to sRGB is within 0.06 % (36 colours, measured 2026-12-21).  Mitsuba's
``d65`` spectrum divides an emitter's RGB by *twice* its largest component: an emitter
has no bound to keep, and that spectrum reaches up to twice the largest component (1.2x
the red albedo at 700 nm for a tinted Blinn-Phong table, which the validator's energy
law rightly fails).

References: W. Jakob, J. Hanika, "A low-dimensional function space for efficient
spectral upsampling", Eurographics 2019; ``rgb2spec.c`` (github.com/mitsuba-renderer/
rgb2spec); Mitsuba 3, ``src/spectra/d65.cpp`` and ``src/textures/bitmap.cpp``.
"""

import functools

import numpy as np

#: Grey inputs at 0 and 1 map to these (the library's finite stand-ins for -/+ infinity).
GREY_LIMIT = 8192.0


@functools.lru_cache(maxsize=None)
def table(path):
    """(scale (res,), data (3, res, res, res, 3)) of an ``rgb2spec`` coefficient file."""
    with open(path, "rb") as f:
        raw = f.read()
    if raw[:4] != b"SPEC":
        raise ValueError(f"{path}: not an rgb2spec coefficient file")
    res = int(np.frombuffer(raw, "<u4", 1, 4)[0])
    scale = np.frombuffer(raw, "<f4", res, 8)
    data = np.frombuffer(raw, "<f4", 9 * res ** 3, 8 + 4 * res).reshape(3, res, res, res, 3)
    return scale, data


def fetch(rgb, path):
    """Coefficients (..., 3) of colours ``rgb`` (..., 3), each clamped to [0, 1] (float32
    arithmetic, as ``rgb2spec_fetch``)."""
    scale, data = table(path)
    res = len(scale)
    c = np.clip(np.asarray(rgb, np.float32), 0, 1)
    flat = c.reshape(-1, 3)
    out = np.empty_like(flat)
    # the largest component, ties to the later one (as the C loop's >=)
    i = np.where(flat[:, 2] >= np.maximum(flat[:, 0], flat[:, 1]), 2,
                 np.where(flat[:, 1] >= flat[:, 0], 1, 0))
    rows = np.arange(len(flat))
    z = flat[rows, i]
    z = np.where(z < 1e-30, np.float32(0), z)   # (res - 1) / z would overflow: as black
    safe = np.where(z > 0, z, np.float32(1))
    s = np.float32(res - 1) / safe
    x = flat[rows, (i + 1) % 3] * s
    y = flat[rows, (i + 2) % 3] * s
    xi = np.minimum(x.astype(np.int64), res - 2)
    yi = np.minimum(y.astype(np.int64), res - 2)
    zi = np.clip(np.searchsorted(scale, z, side="right") - 1, 0, res - 2)
    x1, y1 = (x - xi).astype(np.float32), (y - yi).astype(np.float32)
    z1 = ((z - scale[zi]) / (scale[zi + 1] - scale[zi])).astype(np.float32)
    x0, y0, z0 = 1 - x1, 1 - y1, 1 - z1

    flat_data = data.reshape(-1, 3)
    base = ((i * res + zi) * res + yi) * res + xi

    def at(dz, dy, dx):
        return flat_data[base + (dz * res + dy) * res + dx]

    x0, x1, y0, y1, z0, z1 = (a[:, None] for a in (x0, x1, y0, y1, z0, z1))
    out[:] = ((at(0, 0, 0) * x0 + at(0, 0, 1) * x1) * y0 +
              (at(0, 1, 0) * x0 + at(0, 1, 1) * x1) * y1) * z0 + \
        ((at(1, 0, 0) * x0 + at(1, 0, 1) * x1) * y0 +
         (at(1, 1, 0) * x0 + at(1, 1, 1) * x1) * y1) * z1
    out[z <= 0] = data[0, 0, 0, 0]
    grey = (flat[:, 0] == flat[:, 1]) & (flat[:, 1] == flat[:, 2])
    v = flat[grey, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(v <= 0, -GREY_LIMIT, np.where(v >= 1, GREY_LIMIT,
                                                    (v - 0.5) / np.sqrt(v * (1 - v))))
    out[grey] = 0
    out[grey, 2] = r
    return out.reshape(c.shape)


def fetch_scaled(rgb, path):
    """(coefficients (..., 3), scale (...)) of unbounded colours: scale = max(rgb) and
    the coefficients of rgb / scale (0 and black's coefficients for a black colour), so
    that scale x srgb_model_eval(coefficients) is the upsampled spectrum, at most scale."""
    rgb = np.asarray(rgb, np.float32)
    scale = np.max(rgb, axis=-1)
    unit = rgb / np.where(scale > 0, scale, 1)[..., None]
    return fetch(unit, path), np.where(scale > 0, scale, 0).astype(np.float32)
