"""A render pass whose compiled kernel does not depend on the image's size or spp.

Mitsuba's ``SamplingIntegrator::render`` (``src/render/integrator.cpp``, 3.9.1)
writes the film into its kernel: a sample's pixel is its index divided by the
film's width (a literal), its image-plane position that pixel times 1 / crop size
(literals), and the perspective camera adds its principal-point offset scaled by
film size / crop size (``src/sensors/perspective.cpp``: literals again).  It finds
the pixel from the sample index with a shift by an opaque log2 spp when the pass's
spp is a power of two and a division by an opaque spp otherwise.  So every image
size, and the power-of-two spp apart from the rest, compile the whole render
kernel again (0.2-0.7 s each here): the report's studies render at 32 and 64
pixels where its pages render at 128, and compiled some 140 render kernels that
differ from the pages' in those literals alone (docs/performance.md).

:func:`render_pass` does what ``render`` and ``render_sample`` do for a film that
:func:`supported` accepts (``hdrfilm``, RGB, box filter, no border, no crop
offset; a path or direct integrator; an RGB or spectral JIT variant) with the
width, height and spp as opaque values: the same sampler, seeded the same way,
drawing the same dimensions in the same order (pixel offset, aperture, time,
wavelength, then the integrator's), the same camera ray and weight, the same
integrator call, and the box filter's sum per pixel (R, G, B and weight in one packet
scatter-add, as Mitsuba's ``ImageBlock`` puts them; divided by the weight, as its
film develops them).  The scene is loaded with its
film at :data:`NOMINAL_RES` whatever the image's size (:func:`nominal_res`
decides when that is safe: a square film sized by the scene's ``$res`` alone), so
that the camera's literals are the same for every size; the image-plane position is
normalised, so the camera's rays are the same as at the image's own size, and ray
differentials are rescaled to the image's pixel (and, as Mitsuba does, by
1 / sqrt(spp)).  The image equals ``mi.render``'s to float rounding
(``tests/test_wavefront.py``), and one kernel serves every size up to
:data:`NOMINAL_RES` squared and every spp.
"""

import re

import numpy as np

from .lane_index import divide

#: The film size at which scenes are loaded for :func:`render_pass` (any fixed value).
NOMINAL_RES = 128

#: Integrators whose ``sample`` is Mitsuba's C++ ``SamplingIntegrator::sample``.
INTEGRATORS = ("PathIntegrator", "DirectIntegrator")


def nominal_res(scene_text):
    """Whether a scene (its XML text) may be loaded at :data:`NOMINAL_RES` and
    rendered at another size: its film's width and height are both ``$res`` and
    ``$res`` is used nowhere else.

    >>> nominal_res('<film type="hdrfilm"><integer name="width" value="$res"/>'
    ...             '<integer name="height" value="$res"/></film>')
    True
    >>> nominal_res('<film><integer name="width" value="$res"/>'
    ...             '<integer name="height" value="96"/></film>')
    False
    """
    uses = re.findall(r"\$res\b", scene_text)
    films = re.findall(r"<film\b.*?</film>", scene_text, re.S)
    if len(uses) != 2 or len(films) != 1 or "crop_" in films[0]:
        return False
    film = films[0]
    return all(re.search(rf'<integer\s+name="{k}"\s+value="\$res"\s*/>', film)
               for k in ("width", "height"))


def supported(scene, integrator, spp):
    """None when :func:`render_pass` renders this scene with this integrator at ``spp``
    samples per pixel per pass as ``mi.render`` would, else why not (``mi.render`` is
    used then).  A sampler that rounds the sample count (``stratified`` to a square,
    ``ldsampler`` to a power of two) renders another spp in ``mi.render``: refused."""
    import drjit as dr
    import mitsuba as mi
    if not dr.is_jit_v(mi.Float) or mi.is_polarized or not (mi.is_rgb or mi.is_spectral):
        return f"variant {mi.variant()}"
    name = integrator.class_name()
    if name not in INTEGRATORS or integrator.aov_names():
        return f"integrator {name}"
    sensors = scene.sensors()
    if not sensors:
        return "no sensor"
    film = sensors[0].film()
    if (film.class_name() != "HDRFilm" or "pixel_format = rgb," not in str(film)
            or film.base_channels_count() != 3 or not film.rfilter().is_box_filter()
            or film.sample_border() or any(int(v) for v in film.crop_offset())
            or list(film.crop_size()) != list(film.size())
            or film.flags() & (mi.FilmFlags.Alpha | mi.FilmFlags.Special)):
        return "film other than an uncropped RGB hdrfilm with a box filter"
    sampler = sensors[0].sampler()
    sampler.set_sample_count(spp)
    if sampler.sample_count() != spp:
        return f"sampler {sampler.class_name()} renders {sampler.sample_count()} spp for {spp}"
    return None


def render_pass(scene, integrator, width, height, spp, seed):
    """One pass of ``spp`` samples per pixel of a ``width`` x ``height`` image; the
    image (height, width, 3) as float64, the mean of each pixel's samples."""
    import drjit as dr
    with dr.suspend_grad():             # as mi.render does for a plain render
        return _render_pass(scene, integrator, width, height, spp, seed)


def _render_pass(scene, integrator, width, height, spp, seed):
    import drjit as dr
    import mitsuba as mi
    sensor = scene.sensors()[0]
    film_w = int(sensor.film().crop_size()[0])
    sampler = sensor.sampler()
    sampler.set_sample_count(spp)
    sampler.set_samples_per_wavefront(spp)
    n = width * height * spp
    sampler.seed(seed, n)
    # the lane's pixel and the pixel's row, divided without literals (lane_index)
    pixel = divide(dr.arange(mi.UInt32, n), spp, n)
    row = divide(pixel, width, width * height)
    col = pixel - row * dr.opaque(mi.UInt32, width)
    pos = mi.Vector2f(mi.Float(col), mi.Float(row)) + sampler.next_2d()
    pos *= mi.Vector2f(dr.opaque(mi.Float, 1.0 / width), dr.opaque(mi.Float, 1.0 / height))
    aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
    time = mi.Float(sensor.shutter_open())
    if sensor.shutter_open_time() > 0:
        time += sampler.next_1d() * sensor.shutter_open_time()
    wavelength = sampler.next_1d() if mi.is_spectral else mi.Float(0.0)
    ray, weight = sensor.sample_ray_differential(time, wavelength, pos, aperture)
    # the camera's differentials are a step of its film's pixel: rescale to the image's
    ray.scale_differential(dr.opaque(mi.Float, film_w / width / spp ** 0.5))
    value, _, _ = integrator.sample(scene, sampler, ray, None)
    value = weight * value
    rgb = mi.spectrum_to_srgb(value, ray.wavelengths) if mi.is_spectral else mi.Color3f(value)
    # R, G, B and the box filter's weight per pixel in one packet scatter-add, as Mitsuba's
    # ImageBlock puts them.  Up to NOMINAL_RES^2 pixels in Dr.Jit's Expand mode (its own
    # choice for such a buffer on the LLVM backend: a copy per thread, whose size is a
    # literal of the kernel), into a buffer of that one size for every image; a larger
    # image in Dr.Jit's choice (Expand's copies would take size x cores).  Dr.Jit's Local
    # mode has no such literal but lost NaN samples (docs/rendering.md); Direct is 10-15 %
    # slower.  Backends other than LLVM take Expand as Auto.
    pixels = width * height
    small = pixels <= NOMINAL_RES ** 2
    total = dr.zeros(mi.Float, (NOMINAL_RES ** 2 if small else pixels) * 4)
    dr.scatter_reduce(dr.ReduceOp.Add, total, mi.Vector4f(rgb[0], rgb[1], rgb[2], 1.0), pixel,
                      mode=dr.ReduceMode.Expand if small else dr.ReduceMode.Auto)
    dr.eval(total)
    sampler.seed(0, 1)              # let go of the pass's sampler state, as mi.render does
    out = np.array(total, dtype=np.float64)[:pixels * 4].reshape(height, width, 4)
    count = out[..., 3:]        # the samples' box-filter weights: spp in every pixel
    return np.divide(out[..., :3], count, out=np.zeros_like(out[..., :3]), where=count > 0)
