"""The MERL BRDF database's binary format (Matusik et al. 2003), in numpy: reading with
checks, writing, and the half/difference coordinates it is tabulated in.

A file is three little-endian int32 sizes (90, 90, 180: theta_h, theta_d, phi_d), then
three channels (red, green, blue) of 90 * 90 * 180 float64 each, phi_d fastest, theta_h
slowest.  A stored value times the channel's scale (1/1500, 1.15/1500, 1.66/1500) is the
BRDF f (per steradian); a negative value means "not measured".  The coordinates are
Rusinkiewicz's (1998) half vector h = (wi + wo)/|wi + wo| at (theta_h, phi_h) and the
difference vector, wi in the frame where h is the normal, at (theta_d, phi_d).  Indices,
as in MERL's ``BRDFRead.cpp``:

* theta_h: i = sqrt(theta_h / (pi/2)) * 90 (non-linear: dense near the specular peak);
* theta_d: j = theta_d / (pi/2) * 90;
* phi_d: k = phi_d / pi * 180, phi_d folded into [0, pi) by reciprocity (f is unchanged
  under phi_d -> phi_d + pi).

Bin (i, j, k) stands for its centre (i + 1/2, j + 1/2, k + 1/2) in index space: that is
where :func:`bin_centres` puts it and where a texture with linear interpolation has its
texels.

References: W. Matusik, H. Pfister, M. Brand, L. McMillan, "A data-driven reflectance
model", SIGGRAPH 2003, and the database's ``BRDFRead.cpp``.  S. Rusinkiewicz, "A new
change of variables for efficient BRDF representation", EGWR 1998.
"""

import os

import numpy as np

SIZES = (90, 90, 180)
SCALES = (1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0)
CELLS = SIZES[0] * SIZES[1] * SIZES[2]
FILE_BYTES = 12 + 3 * CELLS * 8


class MerlFormatError(ValueError):
    """A file that is not a usable MERL binary, with a one-line reason."""

    def __init__(self, path, reason):
        self.path, self.reason = path, reason
        super().__init__(f"{path}: not a usable MERL BRDF file: {reason}")


def read(path):
    """The table of ``path`` as BRDF values: (3, 90, 90, 180) float64 (the channel scales
    applied, unmeasured entries NaN).  Raises :class:`MerlFormatError` for a file of the
    wrong size or sizes, a truncated one, NaN or infinite entries, or one with no
    measured entry."""
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            head = f.read(12)
            body = f.read()
    except OSError as exc:
        raise MerlFormatError(path, exc.strerror or str(exc)) from None
    if len(head) < 12:
        raise MerlFormatError(path, f"{size} bytes, shorter than its 12-byte header")
    dims = tuple(int(d) for d in np.frombuffer(head, "<i4"))
    if dims != SIZES:
        raise MerlFormatError(path, f"sizes {dims} in the header, not {SIZES}")
    if len(body) != 3 * CELLS * 8:
        what = "truncated" if len(body) < 3 * CELLS * 8 else "longer than its table"
        raise MerlFormatError(path, f"{what}: {size} bytes, want {FILE_BYTES}")
    raw = np.frombuffer(body, "<f8").reshape(3, *SIZES)
    if not np.isfinite(raw).all():
        bad = int((~np.isfinite(raw)).sum())
        raise MerlFormatError(path, f"{bad} NaN or infinite entries")
    measured = raw >= 0
    if not measured.any():
        raise MerlFormatError(path, "no measured entry (every value negative)")
    table = raw * np.asarray(SCALES).reshape(3, 1, 1, 1)
    return np.where(measured, table, np.nan)


def encode(table):
    """The bytes of a MERL binary holding ``table`` (3, 90, 90, 180) of BRDF values (NaN:
    not measured, written as -1)."""
    table = np.asarray(table, dtype=np.float64)
    if table.shape != (3, *SIZES):
        raise ValueError(f"a MERL table is (3, {SIZES[0]}, {SIZES[1]}, {SIZES[2]}), "
                         f"not {table.shape}")
    raw = table / np.asarray(SCALES).reshape(3, 1, 1, 1)
    raw = np.where(np.isnan(raw), -1.0, raw)
    return np.asarray(SIZES, "<i4").tobytes() + np.ascontiguousarray(raw, "<f8").tobytes()


def write(path, table):
    """Write ``table`` as a MERL binary at ``path`` (:func:`encode`; not atomic)."""
    with open(path, "wb") as f:
        f.write(encode(table))


def bin_centres():
    """(theta_h, theta_d, phi_d) in radians at every bin centre, each (90, 90, 180)."""
    i, j, k = (np.arange(n) + 0.5 for n in SIZES)
    th = (i / SIZES[0]) ** 2 * (np.pi / 2)
    td = j / SIZES[1] * (np.pi / 2)
    pd = k / SIZES[2] * np.pi
    return np.meshgrid(th, td, pd, indexing="ij")


def directions(theta_h, theta_d, phi_d, phi_h=0.0):
    """The (wi, wo) pair (each (..., 3)) with those half/difference angles (inverse of
    :func:`half_diff`); wi is the difference vector turned back into the local frame."""
    th, td, pd = np.broadcast_arrays(theta_h, theta_d, phi_d)
    diff = np.stack([np.sin(td) * np.cos(pd), np.sin(td) * np.sin(pd), np.cos(td)], -1)
    half = np.stack([np.sin(th) * np.cos(phi_h), np.sin(th) * np.sin(phi_h), np.cos(th)], -1)
    # wi = R_z(phi_h) R_y(theta_h) diff
    c, s = np.cos(th), np.sin(th)
    x = c * diff[..., 0] + s * diff[..., 2]
    z = -s * diff[..., 0] + c * diff[..., 2]
    y = diff[..., 1]
    cp, sp = np.cos(phi_h), np.sin(phi_h)
    wi = np.stack([cp * x - sp * y, sp * x + cp * y, z], -1)
    wo = 2 * np.sum(wi * half, -1, keepdims=True) * half - wi
    return wi, wo


def half_diff(wi, wo):
    """(theta_h, theta_d, phi_d) of local direction pairs (numpy, (..., 3) each), phi_d
    in [0, pi)."""
    h = wi + wo
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    th = np.arccos(np.clip(h[..., 2], -1, 1))
    ph = np.arctan2(h[..., 1], h[..., 0])
    # diff = R_y(-theta_h) R_z(-phi_h) wi
    cp, sp = np.cos(ph), np.sin(ph)
    x = cp * wi[..., 0] + sp * wi[..., 1]
    y = -sp * wi[..., 0] + cp * wi[..., 1]
    z = wi[..., 2]
    c, s = np.cos(th), np.sin(th)
    dx, dz = c * x - s * z, s * x + c * z
    td = np.arccos(np.clip(dz, -1, 1))
    pd = np.mod(np.arctan2(y, dx), np.pi)
    return th, td, pd


def nearest(table, theta_h, theta_d, phi_d):
    """``table`` (3, 90, 90, 180) at the bins holding those angles (numpy; no
    interpolation), (3, ...)."""
    i = np.clip((np.sqrt(np.clip(theta_h, 0, None) / (np.pi / 2)) * SIZES[0]).astype(int),
                0, SIZES[0] - 1)
    j = np.clip((theta_d / (np.pi / 2) * SIZES[1]).astype(int), 0, SIZES[1] - 1)
    k = np.clip((np.mod(phi_d, np.pi) / np.pi * SIZES[2]).astype(int), 0, SIZES[2] - 1)
    return table[:, i, j, k]


#: The importance sampler's grid: incident angles (its parameter), then outgoing theta
#: and phi - phi_i folded into [0, pi] (an isotropic BRDF is even in it), as nodes.
SAMPLER_GRID = (32, 64, 64)


def sampler_density(table):
    """(density, theta_i nodes): the importance sampler's unnormalised density over
    (u, v) = ((phi_o - phi_i)/pi folded, theta_o/(pi/2)) per incident angle node, the
    channel mean of f cos(theta_o) sin(theta_o) (nearest bin) plus a tenth of the
    cosine density's (so that no direction the table leaves at 0 is unreachable)."""
    n_i, n_t, n_p = SAMPLER_GRID
    ti = np.linspace(0, np.pi / 2, n_i)
    to = np.linspace(0, np.pi / 2, n_t)
    pr = np.linspace(0, np.pi, n_p)
    TI, TO, PR = np.meshgrid(ti, to, pr, indexing="ij")
    wi = np.stack([np.sin(TI), np.zeros_like(TI), np.cos(TI)], -1)
    wo = np.stack([np.sin(TO) * np.cos(PR), np.sin(TO) * np.sin(PR), np.cos(TO)], -1)
    f = np.nan_to_num(nearest(table, *half_diff(wi, wo)), nan=0.0).mean(axis=0)
    jac = np.cos(TO) * np.sin(TO)
    mean = np.maximum(f.mean(axis=(1, 2), keepdims=True), 1e-12)
    density = f * jac + 0.1 * mean * jac
    return density.astype(np.float32), ti
