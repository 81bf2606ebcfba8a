"""Fits in image space: an empirical model fitted to a reference's image in a scene.

Fits in image space (:func:`fit_image`, ``space="image"``).  The same free parameters
(the registry's FitSpec through :class:`_Layout`) fitted to the reference's converged
image in a scene: the scene loaded with the candidate, ``mi.render`` with Mitsuba's
``prb`` integrator and AD through the plugin (``dr.backward``), L-BFGS-B outside, from
the BRDF-space fit.  Every iteration renders with the same seed (common random
numbers), so the loss is a deterministic function of the parameters; prb's gradient is
its exact gradient under delta lights and an estimate of the expected image's gradient
under environments, so a line search that stops after lowering the loss ends a fit.
The loss is L2 on the tone-mapped images T(x) = (k x + TONE_OFFSET)^(1/3) (k: ΔE2000's
exposure, the reference's 99th-percentile luminance at 1), linearised about the
reference so that the candidate's noise adds variance rather than moving the mean.

Image errors (``image_error``): mean ΔE2000 (:func:`brdfkit.metrics.delta_e2000_mean`)
of a fit's converged render (``reference_spp``, the scene's own integrator, seed + 1)
against the reference's (seeded apart); every fit in a scene renders with the same seed,
so their difference carries less noise than either.  ``image_error_floor`` is the same
measure for a second render of the reference itself: the noise under every image error.
"""

import time

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import models
from ..materials import Material
from ..render import Memo
from .fit_brdf import (_Layout, fit_model, fit_record, fitted_spec, not_converged_reason,
                       residual_curve, tint_factors)

#: The image loss's tone curve T(y) = (y + TONE_OFFSET)^(1/3) on exposure-normalised
#: linear RGB (the reference's 99th-percentile luminance at 1, as for ΔE2000): CIELAB's
#: cube root, its offset near Lab's linear toe (0.008856).
TONE_OFFSET = 0.01

#: Seed offset of an image fit's differentiable renders (one fixed seed for every
#: iteration: common random numbers), apart from the converged renders' seeds.
FIT_RENDER_SEED = 0x5EED

#: In-process memo of converged renders ``{render.reference_key: (image, mask)}``: a
#: study's ``figures`` shows the images its ``run`` measured without rendering them again.
_CONVERGED = Memo(64)


def _converged(scene, material, spp, res, seed):
    """(image, mask where the material is seen) of a converged render, memoised."""
    from ..render import reference_key, render

    def make():
        r = render(scene, material, spp=spp, res=res, seed=seed, progress=False)
        return r.image, r.mask
    return _CONVERGED.get(reference_key(scene, material, res, spp, seed), make)


def converged_image(scene, material, spp, res, seed):
    """A converged render (the scene's own integrator) of ``material`` at ``spp``,
    ``res``, memoised in this process by the scene XML with the material and the
    settings (:func:`brdfkit.render.reference_key`)."""
    return _converged(scene, material, spp, res, seed)[0]


def reference_image(scene, material, spp, res, seed=0):
    """The reference's converged render: seeded apart from the candidates' (seed + 1)."""
    from ..render import REFERENCE_SEED_OFFSET
    return converged_image(scene, material, spp, res, seed + REFERENCE_SEED_OFFSET)


def image_error(scene, reference_material, fitted, spp, res, seed=0):
    """Mean ΔE2000 of ``fitted``'s (a Material) converged render against the
    reference's in ``scene`` (both at ``spp``, ``res``; independent seeds), over the
    pixels where the material is seen."""
    from .. import metrics
    from ..render import REFERENCE_SEED_OFFSET
    ref, mask = _converged(scene, reference_material, spp, res, seed + REFERENCE_SEED_OFFSET)
    return metrics.delta_e2000_mean(converged_image(scene, fitted, spp, res, seed + 1), ref,
                                    mask)


def image_error_map(scene, reference_material, fitted, spp, res, seed=0):
    """(per-pixel ΔE2000, mask) behind :func:`image_error` (the same renders, memoised):
    for differences of two fits' errors pixel by pixel (common random numbers)."""
    from .. import metrics
    from ..render import REFERENCE_SEED_OFFSET
    ref, mask = _converged(scene, reference_material, spp, res, seed + REFERENCE_SEED_OFFSET)
    return metrics.delta_e2000_map(converged_image(scene, fitted, spp, res, seed + 1), ref,
                                   mask), mask


def image_error_floor(scene, reference_material, spp, res, seed=0):
    """The noise floor under every image error: mean ΔE2000 of a second converged
    render of the reference itself (the candidates' seed) against the reference's."""
    return image_error(scene, reference_material, reference_material, spp, res, seed)


def _scene_depth(scene):
    """The path depth of the image fit's integrator: the scene's ``max_depth`` default
    where it declares one, else 6."""
    from .. import scenes
    try:
        return int(scenes.defaults(scene).get("max_depth", 6))
    except (TypeError, ValueError):
        return 6


def _loss_weights(ref, loss):
    """(k, target, w): the exposure k (1 / the reference's 99th-percentile luminance),
    the exposure-normalised reference and the per-pixel weights of the image loss."""
    from .. import metrics
    k = metrics._exposure(ref)
    target = np.clip(np.nan_to_num(np.asarray(ref, np.float64) * k), 0.0, None)
    if loss == "tone":
        w = (target + TONE_OFFSET) ** (-4.0 / 3.0) / 9.0
    elif loss == "l2":
        w = np.ones_like(target)
    else:
        raise ValueError(f"unknown image loss {loss!r}")
    return k, target, w


def fit_image(reference_material, scene, start=None, fit_kd=False, model=models.DEFAULT_FIT,
              spp=16, res=32, iterations=20, reference_spp=256, seed=0, loss="tone"):
    """Fit the registered empirical ``model`` to ``reference_material``'s image in
    ``scene`` by differentiable rendering; returns a fit record shaped like
    :func:`fit_one`'s, with ``space: "image"``, ``scene``, ``image_error``,
    ``image_error_floor``, ``start`` and ``image_fit`` (its settings and losses).

    ``start``: a BRDF-space fit record (:func:`fit_one`) to start from (its
    parameters and tint), else the registry's starting guess.  The free parameters,
    bounds, scales and kd + ks <= 1 budget are the BRDF-space fit's (:class:`_Layout`).
    The loss (``loss="tone"``) is the squared difference of the tone-mapped images
    T(x) = (x k + TONE_OFFSET)^(1/3) (k the exposure of ΔE2000), linearised about the
    reference: sum w (k x - k r)^2 with w = T'(k r)^2, over the same sum for a black
    image; ``"l2"`` is plain L2 on exposure-normalised radiance."""
    from scipy.optimize import minimize
    from .. import scenes
    m = fit_model(model)
    t0 = time.perf_counter()
    ref = reference_image(scene, reference_material, reference_spp, res, seed)
    k, target, w = _loss_weights(ref, loss)
    norm = float(np.mean(w * target ** 2))
    held = {n: 0.0 for n in m.fit.optional if not fit_kd}
    free_names = [p.name for p in m.fit.free if p.name not in held]
    alpha = models.roughness_of(reference_material)
    predicted = m.fit.from_roughness(alpha) if alpha and m.fit.from_roughness else None
    usable = start is not None and start.get("model") == m.name and start.get("converged", True)
    start_values = dict(start["params"]) if usable else dict(predicted or {})
    tint = start.get("tint") if usable else None
    layout = _Layout(m.fit, free_names, start_values)
    x0 = layout.point(start_values)
    first = {**layout.values(x0), **held}
    material = Material(f"{m.name} image fit to {reference_material.name}",
                        fitted_spec(m, first, tint))
    sc = scenes.load(scene, material, res=res)
    params = mi.traverse(sc)
    keys = {p.name: f"{scenes.MATERIAL_ID}.{p.key}" for p in m.fit.free if p.name in free_names}
    colour = {n: isinstance(params[key], mi.Color3f) for n, key in keys.items()}
    integrator = mi.load_dict({"type": "prb", "max_depth": _scene_depth(scene)})
    target_t = mi.TensorXf(target.astype(np.float32))
    weight_t = mi.TensorXf((w / (norm or 1.0) / target.size).astype(np.float32))
    render_seed = (FIT_RENDER_SEED + 7919 * int(seed)) & 0xFFFFFFFF
    history = []

    def channels(values):
        """Per channel factors of the colour parameters (fitted_spec's tint)."""
        return tint_factors(m, values, tint) if tint else None

    def loss_and_grad(x):
        values = layout.values(x)
        factor = channels({**values, **held})
        leaves = {}
        for name, val in values.items():
            leaf = mi.Float(val)
            dr.enable_grad(leaf)
            leaves[name] = leaf
            if colour[name]:
                f = factor or (1.0, 1.0, 1.0)
                params[keys[name]] = mi.Color3f(leaf * f[0], leaf * f[1], leaf * f[2])
            else:
                params[keys[name]] = leaf
        params.update()
        img = mi.render(sc, params, integrator=integrator, spp=spp, seed=render_seed)
        diff = img * k - target_t
        value = dr.sum((weight_t * diff * diff).array)
        dr.backward(value)
        d = {n: float(dr.grad(leaves[n])[0]) for n in leaves}
        history.append(float(value[0]))
        return float(value[0]), layout.gradient(x, d)

    res_ = minimize(loss_and_grad, x0, jac=True, method="L-BFGS-B", bounds=layout.bounds,
                    options={"maxiter": int(iterations), "maxfun": 2 * int(iterations) + 5})
    values = {**layout.values(res_.x), **held}
    spec = fitted_spec(m, values, tint)
    reason = image_not_converged_reason(res_, x0, norm, history[0] if history else None,
                                        m.name)
    fitted = Material(f"{m.name} image fit to {reference_material.name}", spec)
    err = image_error(scene, reference_material, fitted, reference_spp, res, seed)
    curve_t = list(np.linspace(0, 89, 18))
    try:
        residual = residual_curve(reference_material.load(), mi.load_dict(spec), curve_t)
    except Exception:               # parameters the plugin refuses: the fit failed anyway
        residual = [float("nan")] * len(curve_t)
        reason = reason or f"the fitted parameters are not a valid {m.name}"
    return fit_record(
        reference_material, m, values, tint, spec, predicted, res_, reason, curve_t, residual,
        reference_alpha=alpha, max_theta=(start or {}).get("max_theta"), space="image",
        scene=str(scene), image_error=err,
        image_error_floor=image_error_floor(scene, reference_material, reference_spp, res,
                                            seed),
        start={**first, "from": "brdf fit" if usable else "registry"},
        image_fit={"loss": loss, "spp": spp, "res": res, "reference_spp": reference_spp,
                   "max_iterations": int(iterations), "evaluations": len(history),
                   "start_loss": history[0] if history else None,
                   "seconds": time.perf_counter() - t0})


def image_not_converged_reason(res, x0, norm, start_loss, model="fitted"):
    """:func:`not_converged_reason` for an image-space fit, whose gradient is a Monte
    Carlo estimate (prb's, of the expected image; exact under delta lights only): the
    iteration or evaluation budget, or a line search that stops because that gradient
    no longer points downhill, ends a fit that lowered the loss below its start's (the
    loss, with one seed throughout, is a deterministic function of the parameters)."""
    if not np.isfinite(norm) or norm <= 0:
        return "the reference's image is black or not finite in this scene: nothing to fit"
    msg = str(res.message).upper()
    lowered = start_loss is not None and np.isfinite(res.fun) and res.fun < start_loss
    if lowered and ("TOTAL NO." in msg or "ABNORMAL" in msg):
        res = _Success(res)
    elif "ABNORMAL" in msg:
        return ("the line search found no lower loss than the start's: the Monte Carlo "
                "gradient does not point downhill there (raise spp)")
    return not_converged_reason(res, x0, norm, model)


class _Success:
    """An optimiser result read as a success (its other fields as they are)."""

    def __init__(self, res):
        self.fun, self.x, self.nit, self.message, self.success = (res.fun, res.x, res.nit,
                                                                  res.message, True)


