"""Rendering materials in the comparison scenes, timed, with images written to disk.

:func:`render` renders in passes of equal sample count (one compiled kernel,
reused), so that long renders show progress and Ctrl-C stops between passes.
Its ``seconds`` exclude kernel compilation: Dr.Jit's kernel history gives the
code-generation and LLVM/CUDA compile time of every kernel that missed the
cache, reported on its own as ``compile_seconds``; ``seconds`` is the wall time
minus that (it keeps tracing and execution, which every render pays).
"""

import collections
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from . import exrfile, inputs, scenes, wavefront
from .errors import ParameterError
from .io import atomic_path, atomic_write_json, code_digest
from .threads import exr_safe, flushing_denormals

#: Samples (pixels x spp) per pass; a pass of this size takes about 0.1-1 s on 2 cores.
PASS_SAMPLES = 1 << 21
#: The integrator of a scene that declares none (Mitsuba's path tracer, its defaults).
DEFAULT_INTEGRATOR = {"type": "path"}
MAX_SPP = 1 << 20
RES_RANGE = (4, 4096)


@dataclass
class RenderResult:
    """A rendered image (linear sRGB, float32, (H, W, 3)) and how it was made.

    ``res`` is the image width: brdfkit's ``res`` where the scene declares it as a
    ``<default>``, else the width of the scene's own film (``extra`` has ``height``).
    """

    image: np.ndarray
    scene: str
    material: str
    spp: int
    res: int
    seed: int
    variant: str
    seconds: float
    compile_seconds: float
    extra: dict = field(default_factory=dict)
    #: The fraction (H, W) of each pixel where the material is seen
    #: (:func:`material_mask`), or None where it is not known.
    mask: Optional[np.ndarray] = None
    #: With ``noise=True``: the per-pixel variance of ``image`` (the mean of its
    #: passes: their sample variance / passes), and one noise-only image of that
    #: variance ((pass 0 - pass 1) / sqrt(2 passes)), both (H, W, 3).
    variance: Optional[np.ndarray] = None
    noise: Optional[np.ndarray] = None

    def record(self):
        return {"scene": self.scene, "material": self.material, "spp": self.spp,
                "res": self.res, "seed": self.seed, "variant": self.variant,
                "seconds": self.seconds, "compile_seconds": self.compile_seconds,
                "samples_per_second": self.spp * self.image.shape[0] * self.image.shape[1]
                / max(self.seconds, 1e-9),
                "non_finite_pixels": int((~np.isfinite(self.image).all(axis=-1)).sum()),
                **self.extra}


def check_settings(spp, res):
    """Raise ParameterError unless 1 <= spp <= 2^20 and 4 <= res <= 4096."""
    if not isinstance(spp, (int, np.integer)) or not 1 <= spp <= MAX_SPP:
        raise ParameterError("spp", spp, f"an integer in [1, {MAX_SPP}]")
    if not isinstance(res, (int, np.integer)) or not RES_RANGE[0] <= res <= RES_RANGE[1]:
        raise ParameterError("res", res, f"an integer in [{RES_RANGE[0]}, {RES_RANGE[1]}]")


def pass_size(spp, res, height=None):
    """The largest divisor of ``spp`` whose pass holds at most PASS_SAMPLES samples
    (``res`` x ``height`` pixels; ``height`` defaults to ``res``)."""
    limit = max(1, PASS_SAMPLES // (res * (height or res)))
    best = 1
    for d in range(1, int(math.isqrt(spp)) + 1):
        if spp % d == 0:
            for c in (d, spp // d):
                if c <= limit:
                    best = max(best, c)
    return best


#: Sub-pixel rays per axis of :func:`material_mask` (coverage in steps of 1/16).
MASK_RAYS = 4


def material_mask(scene, n=MASK_RAYS, size=None):
    """The fraction (H, W) of each pixel of the scene's first sensor where the material
    under study is seen: n x n stratified rays per pixel through the sensor, a pixel
    counting the rays whose first hit is a shape whose BSDF is the scene's
    ``material`` (the object and, in ``interreflection``, the ground it lies on).
    ``size`` (W, H) is the image's, by default the sensor's film's (a scene loaded at
    :data:`brdfkit.wavefront.NOMINAL_RES` for another size is given that size).

    Comparisons are taken over these pixels (:mod:`brdfkit.metrics`): background,
    identical in both renders, would dilute every mean.  Read from Mitsuba's own ray
    intersection, so that it is the geometry the render sees.
    """
    import drjit as dr
    import mitsuba as mi
    sensor = scene.sensors()[0]
    w, h = size or (int(v) for v in sensor.film().crop_size())
    shapes = [s for s in scene.shapes()
              if s.bsdf() is not None and s.bsdf().id() == scenes.MATERIAL_ID]
    if not dr.is_jit_v(mi.Float):     # scalar variants (debug only): one ray per pixel
        return _material_mask_scalar(scene, sensor, w, h)
    # the sizes opaque: one kernel per scene whatever the image's size
    idx = dr.arange(mi.UInt32, w * h * n * n)
    nn, n_, w_ = (dr.opaque(mi.UInt32, v) for v in (n * n, n, w))
    pix, sub = idx // nn, idx % nn
    x = (mi.Float(pix % w_) + (mi.Float(sub % n_) + 0.5) / n) * dr.opaque(mi.Float, 1 / w)
    y = (mi.Float(pix // w_) + (mi.Float(sub // n_) + 0.5) / n) * dr.opaque(mi.Float, 1 / h)
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(x, y), mi.Point2f(0.5))
    si = scene.ray_intersect(ray)
    hit = mi.Bool(False)
    for s in shapes:
        hit |= si.is_valid() & (si.shape == dr.opaque(mi.ShapePtr, s))
    cover = dr.block_sum(dr.select(hit, 1.0, 0.0), n * n) / (n * n)
    return np.array(cover, dtype=np.float32).reshape(h, w)


def _material_mask_scalar(scene, sensor, w, h):
    import mitsuba as mi
    out = np.zeros((h, w), np.float32)
    for j in range(h):
        for i in range(w):
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f((i + 0.5) / w, (j + 0.5) / h),
                                       mi.Point2f(0.5))
            si = scene.ray_intersect(ray)
            if si.is_valid() and si.shape.bsdf().id() == scenes.MATERIAL_ID:
                out[j, i] = 1.0
    return out


def _compile_ms(history):
    import drjit as dr
    total = 0.0
    for h in history:
        if h.get("type") == dr.KernelType.JIT and not h.get("cache_hit", 0):
            total += h.get("codegen_time", 0.0) + h.get("backend_time", 0.0)
    return total


#: Set (to anything) to render every pass with ``mi.render`` instead of
#: :func:`brdfkit.wavefront.render_pass` (for comparisons and debugging).
MI_RENDER_VAR = "BRDFKIT_MI_RENDER"


def _load(scene, material, spp, res, scene_params, nominal):
    """``(loaded scene, (width, height) or None)``: with ``nominal``, at
    :data:`brdfkit.wavefront.NOMINAL_RES` with the image's size beside it where the
    variant and scene allow (:func:`brdfkit.wavefront.nominal_res`), else at ``res``
    with None (the film's own size)."""
    import drjit as dr
    import mitsuba as mi
    nominal = (nominal and dr.is_jit_v(mi.Float)
               and wavefront.nominal_res(scenes.scene_xml(scene, material)))
    loaded = scenes.load(scene, material, spp=spp,
                         res=wavefront.NOMINAL_RES if nominal else res, **scene_params)
    if not loaded.sensors():
        raise ParameterError("--scene", str(scene), "a scene with a <sensor>")
    return loaded, ((res, res) if nominal else None)


#: Passes of a render whose noise is measured (``noise=True``): its variance is their
#: sample variance, with NOISE_PASSES - 1 degrees of freedom per pixel.
NOISE_PASSES = 4


@flushing_denormals
def render(scene, material, spp=64, res=128, seed=0, progress=True, integrator=None,
           noise=False, **scene_params):
    """Render ``material`` in ``scene``; returns a :class:`RenderResult`.

    Parameters
    ----------
    scene : str
        A scene name (see :func:`brdfkit.scenes.available`) or an XML path.
    material : brdfkit.materials.Material
    spp, res : int
        Samples per pixel in [1, 2^20] (always brdfkit's: it renders in passes);
        image width and height in [4, 4096], passed where the scene declares a
        ``<default name="res">`` (otherwise the scene's film keeps its size).
    seed : int
    progress : bool
        Show a progress bar (stderr) when the render will take over a second.
    integrator : dict, optional
        A ``mi.load_dict`` integrator replacing the scene's (e.g. ``{"type": "direct",
        "emitter_samples": 1, "bsdf_samples": 0}``); by default the scene's own, or
        :data:`DEFAULT_INTEGRATOR` where it has none.
    noise : bool
        Also measure the image's noise: render in at least :data:`NOISE_PASSES` passes
        (of equal spp; where spp allows) and return their per-pixel variance of the
        mean and a noise-only image (``variance``, ``noise``).
    scene_params
        Overrides of the scene's ``<default>`` parameters (e.g. light_position).
    """
    import drjit as dr
    import mitsuba as mi
    check_settings(spp, res)
    # grey and coloured parameters alike as RGB: one render kernel for both (RGB variants)
    mat = material.with_rgb_colours()
    forced = os.environ.get(MI_RENDER_VAR)
    loaded, size = _load(scene, mat, spp, res, scene_params, nominal=not forced)
    if integrator is None and loaded.integrator() is None:
        integrator = DEFAULT_INTEGRATOR
    integ = mi.load_dict(integrator) if integrator is not None else None
    # the nominal load's size is the image's (a square $res film): the same passes
    width, height = size or (int(n) for n in loaded.sensors()[0].film().crop_size())
    per_pass = pass_size(spp, width, height)
    if noise and spp // per_pass < NOISE_PASSES and spp >= NOISE_PASSES:
        per_pass = max(d for d in range(1, spp // NOISE_PASSES + 1) if spp % d == 0
                       and spp // d >= NOISE_PASSES)
    passes = spp // per_pass
    why_not = (f"{MI_RENDER_VAR} is set" if forced else
               wavefront.supported(loaded, integ or loaded.integrator(), per_pass))
    if why_not is not None and size is not None:     # loaded at the nominal size: reload
        loaded, size = _load(scene, mat, spp, res, scene_params, nominal=False)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    accum, squares, first, wall, compile_ms, bar = None, None, [], 0.0, 0.0, None
    try:
        for k in range(passes):
            t0 = time.perf_counter()
            pass_seed = (int(seed) * 7919 + k) & 0xFFFFFFFF
            if why_not is None:
                img = wavefront.render_pass(loaded, integ or loaded.integrator(), width,
                                            height, per_pass, pass_seed)
            else:
                img = np.array(mi.render(loaded, seed=pass_seed, spp=per_pass,
                                         integrator=integ), dtype=np.float64)
            wall += time.perf_counter() - t0
            compile_ms += _compile_ms(dr.kernel_history())
            accum = img if accum is None else accum + img
            if noise:
                squares = img * img if squares is None else squares + img * img
                if k < 2:
                    first.append(img)
            if k == 0 and progress and passes > 1:
                per = max(wall - compile_ms / 1000, 1e-6)
                if per * (passes - 1) > 1.0:
                    from tqdm import tqdm
                    bar = tqdm(total=passes, initial=1, unit="pass", file=sys.stderr,
                               desc=f"{material.name} in {os.path.basename(str(scene))}",
                               leave=False)
            elif bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    mean = accum / passes
    image = mean.astype(np.float32)
    compile_s = compile_ms / 1000.0
    mask = material_mask(loaded, size=(width, height))
    variance = noise_image = None
    if noise and passes >= 2:      # the passes' sample variance / passes
        variance = (np.maximum(squares / passes - mean * mean, 0.0)
                    / (passes - 1)).astype(np.float32)
        noise_image = ((first[0] - first[1]) / np.sqrt(2 * passes)).astype(np.float32)
    return RenderResult(image, str(scene), material.name, spp, width, int(seed), mi.variant(),
                        max(wall - compile_s, 0.0), compile_s,
                        {"height": height, "passes": passes, "spp_per_pass": per_pass,
                         "material_pixels": round(float(mask.sum()), 2)}, mask,
                        variance, noise_image)


#: sRGB 8-bit colour of a pixel with a NaN or infinite channel (so that it shows).
NON_FINITE_RGB8 = (255, 0, 255)


def srgb8(image):
    """Linear sRGB float image -> 8-bit sRGB (clipped), as Mitsuba writes PNGs; pixels
    with a NaN or infinite channel become magenta (:data:`NON_FINITE_RGB8`)."""
    x = np.asarray(image, np.float64)
    bad = ~np.isfinite(x).all(axis=-1) if x.ndim == 3 else ~np.isfinite(x)
    x = np.clip(np.where(np.isfinite(x), x, 0.0), 0, 1)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    out = np.round(x * 255).astype(np.uint8)
    if bad.any() and out.ndim == 3 and out.shape[-1] >= 3:
        out[bad, :3] = NON_FINITE_RGB8
    return out


def write_outputs(result, folder):
    """Write ``image.exr`` (linear), ``image.png`` (sRGB) and ``render.json`` into ``folder``."""
    import mitsuba as mi
    os.makedirs(folder, exist_ok=True)
    write_exr(os.path.join(folder, "image.exr"), result.image)
    with atomic_path(os.path.join(folder, "image.png")) as tmp:
        mi.Bitmap(srgb8(result.image)).write(tmp)
    atomic_write_json(os.path.join(folder, "render.json"), result.record())
    return folder


def read_exr(path):
    """The RGB of the EXR ``path`` (H, W, 3) float32; ValueError for a damaged file
    (:mod:`brdfkit.exrfile`: Mitsuba would abort on a cut-short one)."""
    import mitsuba as mi
    why = exrfile.check(path)
    if why:
        raise ValueError(f"{path}: {why}")
    with exr_safe():
        return np.array(mi.Bitmap(path), dtype=np.float32)[..., :3]


def write_exr(path, image, small=False):
    """Write ``image`` (H, W, C) to the EXR ``path`` atomically (:func:`read_exr`'s twin):
    an RGB image uncompressed (:func:`brdfkit.exrfile.write_rgb`, 0.8 ms for 128 x 128
    where Mitsuba's PIZ writer takes 15 ms), any other, or any with ``small`` (a file
    that ships: about 0.7 times the size), through Mitsuba."""
    image = np.asarray(image, np.float32)
    if image.ndim == 3 and image.shape[2] == 3 and not small:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                exrfile.write_rgb(f, image)
        return
    import mitsuba as mi
    with atomic_path(path) as tmp, exr_safe():
        mi.Bitmap(image).write(tmp)


def reference_key(scene, material, res, spp, seed=0, scene_params=None):
    """Cache key of a reference render: the scene XML with the material, the content of
    every file they name (:mod:`brdfkit.inputs`), settings, and brdfkit's code
    (:func:`brdfkit.io.code_digest`: its plugins render the material)."""
    import mitsuba as mi
    text = scenes.scene_xml(scene, material)
    key = {"xml": text, "res": res, "spp": spp, "seed": seed,
           "params": scene_params or {}, "variant": mi.variant(), "code": code_digest()}
    files = inputs.digest(text, inputs.search_dirs(scenes.path_of(scene)))
    if files:           # every file the scene and material read (textures, meshes)
        key["files"] = files
    blob = json.dumps(key, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


class Memo:
    """A bounded in-process memo of renders by :func:`reference_key` (a study's
    ``figures`` shows, and its parts in one worker share, the images its ``run``
    measured without rendering them again); the least recently used goes first.

    >>> m = Memo(2)
    >>> [m.get(k, lambda: k * 10) for k in (1, 2, 1, 3)], sorted(m._items)
    ([10, 20, 10, 30], [1, 3])
    """

    def __init__(self, size):
        self.size, self._items = size, collections.OrderedDict()

    def get(self, key, make):
        """The value memoised under ``key``, else ``make()`` (remembered)."""
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = self._items[key] = make()
        if len(self._items) > self.size:
            self._items.popitem(last=False)
        return value


def default_cache_dir():
    return os.environ.get("BRDFKIT_CACHE",
                          os.path.join(os.path.expanduser("~"), ".cache", "brdfkit"))


#: Offset of a reference render's seed from the test renders' seed, so that the two
#: never share random numbers.
REFERENCE_SEED_OFFSET = 1_000_003


def render_reference(scene, material, spp, res, seed=0, progress=True, noise=False,
                     **scene_params):
    """A converged render of ``material`` (seeded apart from the test renders)."""
    return render(scene, material, spp=spp, res=res, seed=seed + REFERENCE_SEED_OFFSET,
                  progress=progress, noise=noise, **scene_params)


def _cached_reference(path, warn_):
    """The image at ``path`` when it and its sidecar ``.json`` (which records the EXR's
    size and SHA-256, written after it) agree and it reads as an image; else None, with
    a one-line warning naming the file when there was something there."""
    from .io import file_record
    side = path[:-4] + ".json"
    if not os.path.exists(path) and not os.path.exists(side):
        return None
    problem = None
    try:
        with open(side, encoding="utf-8") as f:
            rec = json.load(f)
        want = rec["file"] if isinstance(rec, dict) else None
        if not isinstance(want, dict):
            problem = f"{side}: no size and SHA-256 of the image recorded"
        elif not os.path.isfile(path):
            problem = f"{path}: missing"
        elif file_record(path) != {"size": want.get("size"), "sha256": want.get("sha256")}:
            problem = f"{path}: size or content differs from {os.path.basename(side)}"
    except (OSError, ValueError, KeyError, TypeError) as exc:
        problem = f"{side}: unreadable ({type(exc).__name__}: {exc})"
    image = None
    if problem is None:
        try:
            image = read_exr(path)
        except Exception as exc:          # Mitsuba raises RuntimeError for a bad EXR
            problem = f"{path}: not a readable EXR ({type(exc).__name__}: {exc})"
    if problem is None:
        return image
    # Not deleted: the new render replaces both files atomically, and a file that does
    # not match may be another process's fresh write whose sidecar is still to come.
    warn_(f"cached reference render is corrupt and will be recomputed: {problem}")
    return None


def reference(scene, material, res, spp, cache_dir=None, seed=0, progress=True,
              warn=None, **scene_params):
    """A converged render of ``material``, cached on disk by :func:`reference_key`.

    Returns (image, path, was_cached).  The cache is verified, not trusted: the
    image's sidecar ``<key>.json`` records its size and SHA-256 and is written after
    it; a truncated, edited or unreadable image (or sidecar) is rendered again, with
    a one-line warning naming the file.
    """
    from .io import file_record
    from .io import warn as _warn
    cache_dir = cache_dir or default_cache_dir()
    key = reference_key(scene, material, res, spp, seed, scene_params)
    path = os.path.join(cache_dir, "references", f"{key}.exr")
    image = _cached_reference(path, warn or _warn)
    if image is not None:
        return image, path, True
    result = render_reference(scene, material, spp, res, seed, progress, noise=True,
                              **scene_params)
    noise_files = {}
    for kind in NOISE_KINDS:         # written first: the sidecar, last, names them all
        extra = f"{path[:-4]}.{kind}.exr"
        write_exr(extra, getattr(result, kind))
        noise_files[kind] = file_record(extra)
    write_exr(path, result.image)
    atomic_write_json(path[:-4] + ".json", {**result.record(), "file": file_record(path),
                                           "noise_files": noise_files})
    return result.image, path, False


#: The noise measurements a cached reference keeps beside its image.
NOISE_KINDS = ("variance", "noise")


def reference_noise(path):
    """``(variance, noise)`` of the cached reference at ``path`` (:func:`reference`),
    each verified against its sidecar's size and SHA-256; ``(None, None)`` where the
    cache holds none (written before references kept their noise) or they do not match."""
    from .io import file_record
    try:
        with open(path[:-4] + ".json", encoding="utf-8") as f:
            want = json.load(f)["noise_files"]
        out = []
        for kind in NOISE_KINDS:
            extra = f"{path[:-4]}.{kind}.exr"
            rec = want[kind]
            if file_record(extra) != {"size": rec["size"], "sha256": rec["sha256"]}:
                return None, None
            out.append(read_exr(extra))
        return tuple(out)
    except Exception:           # missing, unreadable or from before: no noise to remove
        return None, None
