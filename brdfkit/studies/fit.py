"""Empirical against physical: normalised Phong fitted to a reference BSDF.

The fit minimises, over exponent n, ks (and optionally kd), the cos-weighted L2
distance between the two models' f cos(theta_o)::

    L = sum_i cos(theta_i) sum_o v_o (g_phong(wi, wo) - g_ref(wi, wo))^2

for ``incidences`` angles theta_i from 0 to ``max_theta`` and fixed outgoing
directions drawn half uniformly, half from the reference's own sampler, with
v_o = 1 / (N q(wo)), q the mixture density: a deterministic Monte Carlo estimate
of the integral over all outgoing directions, smooth in the parameters.  The
gradient comes from Dr.Jit's AD through the plugin (``mi.traverse``); the outer
loop is scipy's L-BFGS-B on (log n, s, t) with ks = s t and kd = s (1 - t), s and t
in [0, 1], so that the fit stays energy-conserving (kd + ks <= 1).  The residual against
theta_i, up to 89 degrees, is the relative L2 error at each incident angle: where
it grows, Phong's mirror-centred lobe stops following the microfacet lobe (which
moves off-specular and stretches toward grazing).

Exponent-roughness correspondence.  Walter et al. (2007) give alpha =
sqrt(2/(n_h + 2)) for a Blinn-Phong lobe cos^n_h(theta_h) about the half vector.
For a lobe about the mirror direction at normal incidence the deviation phi of
wo from the mirror direction is 2 theta_h to first order, so cos^n(phi) ~
exp(-n phi^2/2) = exp(-2 n theta_h^2) ~ cos^(4n)(theta_h): n_h = 4 n, hence

    alpha = sqrt(2 / (4 n + 2)) = 1 / sqrt(2 n + 1),    n = (alpha^-2 - 1) / 2.

This holds near normal incidence and for small alpha; the study reports it next to
the fitted exponents.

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

import dataclasses
import os
import time
from typing import Optional, Tuple, Union

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import models
from ..errors import ParameterError
from ..materials import Material
from ..models.base import rgb
from ..validate import query
from ..render import MAX_SPP, RES_RANGE
from .base import StudyConfig, check_int, check_scene


def walter_mirror_exponent(alpha):
    """Phong (mirror-lobe) exponent corresponding to microfacet roughness ``alpha``.

    >>> round(walter_mirror_exponent(0.1), 3)
    49.5
    """
    return models.phong.mirror_exponent(alpha)


def fit_model(name):
    """The registered empirical model ``name`` with a fit description, or
    ParameterError naming ``--model`` and the ones there are."""
    names = [m.name for m in models.fittable()]
    if name not in names:
        raise ParameterError("--model", name, "an empirical model with a fit description: " +
                             ", ".join(names))
    return models.get(name)


def _directions(reference, thetas, n_out, seed):
    """Fixed (wi, wo, v) sets: wo half uniform, half from the reference's sampler."""
    gen = np.random.default_rng(seed)
    wis, wos, vs, ws = [], [], [], []
    for theta in thetas:
        wi = np.repeat(query.incident([theta]), n_out, axis=0)
        half = n_out // 2
        z = gen.random(half)
        uni = query.spherical(np.arccos(z), 2 * np.pi * gen.random(half))
        s = query.sample(reference, wi[:n_out - half], gen.random(n_out - half),
                         gen.random((n_out - half, 2)))
        wo = np.concatenate([uni, s["wo"]])
        wo[~np.isfinite(wo).all(axis=1)] = [0.0, 0.0, 1.0]
        _, pdf = query.eval_pdf(reference, wi, wo)
        q = 0.5 / (2 * np.pi) + 0.5 * pdf
        wis.append(wi)
        wos.append(wo)
        vs.append(np.where(wo[:, 2] > 0, 1.0 / (n_out * q), 0.0))
        ws.append(np.full(n_out, np.cos(np.radians(theta))))
    return (np.concatenate(wis), np.concatenate(wos), np.concatenate(vs), np.concatenate(ws))


def residual_curve(reference, fitted, thetas, n_out=4096, seed=1):
    """Relative L2 error of the fit's f cos(theta_o) at each incident angle."""
    out = []
    for theta in thetas:
        wi, wo, v, _ = _directions(reference, [theta], n_out, seed)
        g_r = query.evaluate(reference, wi, wo).mean(axis=0)
        g_p = query.evaluate(fitted, wi, wo).mean(axis=0)
        den = np.sqrt(np.sum(v * g_r ** 2))
        out.append(float(np.sqrt(np.sum(v * (g_p - g_r) ** 2)) / den) if den > 0 else 0.0)
    return out


class _Layout:
    """The optimiser's variables for a model's :class:`~brdfkit.models.FitSpec`: a
    ``log`` parameter is optimised as its logarithm, a ``linear`` one as itself, and
    a ``budget`` pair (a, b), both free, as (s, t) in [0, 1]^2 with a = s t,
    b = s (1 - t), so that a + b <= 1."""

    def __init__(self, fit, free_names, start):
        self.budget = fit.budget if fit.budget and all(n in free_names
                                                       for n in fit.budget) else None
        self.vars, self.x0, self.bounds = [], [], []
        for p in fit.free:
            if p.name not in free_names or (self.budget and p.name in self.budget):
                continue
            v0 = float(np.clip(start.get(p.name, p.initial), p.low, p.high))
            if p.scale == "log":
                self.vars.append(("log", p.name))
                self.x0.append(np.log(max(v0, p.low, 1e-30)))
                self.bounds.append((np.log(max(p.low, 1e-30)), np.log(p.high)))
            else:
                self.vars.append(("linear", p.name))
                self.x0.append(v0)
                self.bounds.append((p.low, p.high))
        if self.budget:
            self.vars += [("s", None), ("t", None)]
            self.x0 += [0.5, 0.5]
            self.bounds += [(0.0, 1.0), (0.0, 1.0)]
        self.names = [n for kind, n in self.vars if n] + list(self.budget or ())

    def point(self, values):
        """The optimiser's x for parameter ``values`` (clipped to the bounds); names
        ``values`` lacks keep their place in :attr:`x0`."""
        x = list(self.x0)
        for i, (kind, name) in enumerate(self.vars):
            if kind in ("log", "linear") and name in values:
                v = float(values[name])
                x[i] = np.log(max(v, 1e-30)) if kind == "log" else v
        if self.budget and all(n in values for n in self.budget):
            a, b = (max(float(values[n]), 0.0) for n in self.budget)
            x[-2], x[-1] = a + b, (a / (a + b) if a + b > 0 else 0.5)
        return [float(np.clip(xi, lo, hi)) for xi, (lo, hi) in zip(x, self.bounds)]

    def values(self, x):
        out = {}
        for (kind, name), xi in zip(self.vars, x):
            if kind in ("log", "linear"):
                out[name] = float(np.exp(xi) if kind == "log" else xi)
        if self.budget:
            s, t = x[-2], x[-1]
            out[self.budget[0]], out[self.budget[1]] = float(s * t), float(s * (1 - t))
        return out

    def gradient(self, x, d):
        """d loss / d x from ``d`` = {name: d loss / d value}."""
        vals = self.values(x)
        g = []
        for kind, name in self.vars:
            if kind == "log":
                g.append(d[name] * vals[name])
            elif kind == "linear":
                g.append(d[name])
        if self.budget:
            a, b = self.budget
            s, t = x[-2], x[-1]
            g += [d[a] * t + d[b] * (1 - t), (d[a] - d[b]) * s]
        return np.array(g, dtype=float)


def _tint(g_ref, weight):
    """The reference's colour: per channel, its weighted albedo over the channel mean
    (1 in every channel for a grey reference, then None)."""
    mean = float(np.sum(weight * g_ref.mean(axis=0)))
    if g_ref.shape[0] < 2 or not mean > 0:
        return None
    ratio = np.sum(weight * g_ref, axis=1) / mean
    return [float(r) for r in ratio] if np.max(np.abs(ratio - 1)) > 1e-3 else None


def fitted_spec(model, params, tint=None):
    """The ``mi.load_dict`` dict of a fit: ``model``'s fixed parameters and the fitted
    ones; with ``tint``, the fitted reflectances (``color`` parameters) coloured by
    it, scaled down per channel where a budget pair would exceed 1 there."""
    m = models.get(model) if isinstance(model, str) else model
    spec = m.spec(**m.fit.fixed, **params)
    if tint:
        colours = [p.name for p in m.fit.free if m.parameter(p.name).kind == "color"]
        totals = [sum(params.get(n, 0.0) * k for n in (m.fit.budget or ())) for k in tint]
        per_channel = [k / t if t > 1 else k for k, t in zip(tint, totals)]
        for n in colours:
            spec[n] = rgb(*(params[n] * k for k in per_channel))
    return spec


def fit_one(reference_material, max_theta=60.0, fit_kd=False, incidences=8, n_out=4096,
            seed=0, model=models.DEFAULT_FIT):
    """Fit the registered empirical ``model`` (:func:`fit_model`) to one reference;
    returns the fit record: ``model``, ``params`` (the fitted and held parameters,
    each also at the top level under its own name), ``tint``, ``fitted_bsdf``,
    ``predicted`` (the model's parameters for the reference's roughness), the loss,
    convergence and the residual curve."""
    from scipy.optimize import minimize
    m = fit_model(model)
    ref = reference_material.load()
    thetas = np.linspace(0, max_theta, incidences)
    wi, wo, v, w = _directions(ref, thetas, n_out, seed)
    g_ref_c = query.evaluate(ref, wi, wo)
    g_ref = g_ref_c.mean(axis=0)
    si, wo_ = query.interaction(wi), query.directions(wo)
    weight = mi.Float((v * w).astype(np.float32))
    target = mi.Float(g_ref.astype(np.float32))
    alpha = models.roughness_of(reference_material)
    predicted = m.fit.from_roughness(alpha) if alpha and m.fit.from_roughness else None
    held = {n: 0.0 for n in m.fit.optional if not fit_kd}
    free_names = [p.name for p in m.fit.free if p.name not in held]
    layout = _Layout(m.fit, free_names, predicted or {})
    start = layout.values(layout.x0)
    bsdf = mi.load_dict(m.spec(**m.fit.fixed, **start, **held))
    params = mi.traverse(bsdf)
    keys = {p.name: p.key for p in m.fit.free if p.name in free_names}
    ctx = mi.BSDFContext()
    norm = float(np.sum(v * w * g_ref ** 2))
    scale = norm or 1.0

    def loss_and_grad(x):
        for name, val in layout.values(x).items():
            params[keys[name]] = mi.Float(val)
            dr.enable_grad(params[keys[name]])
        params.update()
        g = bsdf.eval(ctx, si, wo_)
        channels = [g[c] for c in range(len(g))] if hasattr(g, "__len__") else [g]
        diff = sum(channels) / len(channels) - target
        loss = dr.sum(weight * diff * diff) / scale
        dr.backward(loss)
        d = {n: float(dr.grad(params[keys[n]])[0]) for n in keys}
        return float(loss[0]), layout.gradient(x, d)

    res = minimize(loss_and_grad, layout.x0, jac=True, method="L-BFGS-B",
                   bounds=layout.bounds, options={"maxiter": 200})
    values = {**layout.values(res.x), **held}
    reason = not_converged_reason(res, layout.x0, norm, m.name)
    tint = _tint(g_ref_c, v * w)
    curve_t = list(np.linspace(0, 89, 18))
    residual = [float("nan")] * len(curve_t)
    spec = fitted_spec(m, values, tint)
    if reason is None or np.isfinite(list(values.values())).all():
        try:
            residual = residual_curve(ref, mi.load_dict(spec), curve_t)
        except Exception:           # parameters the plugin refuses: the fit failed anyway
            reason = reason or f"the fitted parameters are not a valid {m.name}"
    return {"reference": reference_material.name, "reference_bsdf": reference_material.spec,
            "model": m.name, "params": values, **values, "tint": tint, "fitted_bsdf": spec,
            "alpha": alpha, "predicted": predicted, "prediction": m.fit.prediction or None,
            "walter_mirror_exponent": (predicted or {}).get("exponent"),
            "error": float(res.fun), "iterations": int(res.nit),
            "converged": reason is None, "not_converged_reason": reason,
            "optimizer_message": str(res.message),
            "residual": {"theta_deg": [float(t) for t in curve_t], "relative_l2": residual},
            "max_theta": max_theta}


#: A fit whose relative loss (the squared L2 distance over the reference's own squared
#: norm) is this large or larger has not fitted the reference: the lobe misses most of it.
MAX_RELATIVE_LOSS = 0.5

#: The image loss's tone curve T(y) = (y + TONE_OFFSET)^(1/3) on exposure-normalised
#: linear RGB (the reference's 99th-percentile luminance at 1, as for ΔE2000): CIELAB's
#: cube root, its offset near Lab's linear toe (0.008856).
TONE_OFFSET = 0.01

#: Seed offset of an image fit's differentiable renders (one fixed seed for every
#: iteration: common random numbers), apart from the converged renders' seeds.
FIT_RENDER_SEED = 0x5EED

#: In-process memo of converged renders ``{render.reference_key: image}``: a study's
#: ``figures`` shows the images its ``run`` measured without rendering them again.
_CONVERGED = {}


def converged_image(scene, material, spp, res, seed):
    """A converged render (the scene's own integrator) of ``material`` at ``spp``,
    ``res``, memoised in this process by the scene XML with the material and the
    settings (:func:`brdfkit.render.reference_key`)."""
    from ..render import reference_key, render
    key = reference_key(scene, material, res, spp, seed)
    if key not in _CONVERGED:
        if len(_CONVERGED) >= 64:
            _CONVERGED.clear()
        _CONVERGED[key] = render(scene, material, spp=spp, res=res, seed=seed,
                                 progress=False).image
    return _CONVERGED[key]


def reference_image(scene, material, spp, res, seed=0):
    """The reference's converged render: seeded apart from the candidates' (seed + 1)."""
    from ..render import REFERENCE_SEED_OFFSET
    return converged_image(scene, material, spp, res, seed + REFERENCE_SEED_OFFSET)


def image_error(scene, reference_material, fitted, spp, res, seed=0):
    """Mean ΔE2000 of ``fitted``'s (a Material) converged render against the
    reference's in ``scene`` (both at ``spp``, ``res``; independent seeds)."""
    from .. import metrics
    return metrics.delta_e2000_mean(converged_image(scene, fitted, spp, res, seed + 1),
                                    reference_image(scene, reference_material, spp, res, seed))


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
        if not tint:
            return None
        totals = [sum(values.get(n, 0.0) * c for n in (m.fit.budget or ())) for c in tint]
        return [c / t if t > 1 else c for c, t in zip(tint, totals)]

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
    return {"reference": reference_material.name, "reference_bsdf": reference_material.spec,
            "model": m.name, "params": values, **values, "tint": tint, "fitted_bsdf": spec,
            "alpha": alpha, "predicted": predicted, "prediction": m.fit.prediction or None,
            "walter_mirror_exponent": (predicted or {}).get("exponent"),
            "error": float(res_.fun), "iterations": int(res_.nit),
            "converged": reason is None, "not_converged_reason": reason,
            "optimizer_message": str(res_.message),
            "residual": {"theta_deg": [float(t) for t in curve_t], "relative_l2": residual},
            "max_theta": (start or {}).get("max_theta"),
            "space": "image", "scene": str(scene), "image_error": err,
            "image_error_floor": image_error_floor(scene, reference_material, reference_spp,
                                                   res, seed),
            "start": {**first, "from": "brdf fit" if usable else "registry"},
            "image_fit": {"loss": loss, "spp": spp, "res": res, "reference_spp": reference_spp,
                          "max_iterations": int(iterations), "evaluations": len(history),
                          "start_loss": history[0] if history else None,
                          "seconds": time.perf_counter() - t0}}


def not_converged_reason(res, x0, norm, model="fitted"):
    """Why an L-BFGS-B result is not a fit (None if it is one): the optimiser failed,
    did not leave its starting guess, the loss is not finite, the reference is black
    on every direction used, or the relative loss is MAX_RELATIVE_LOSS or more."""
    if not np.isfinite(norm) or norm <= 0:
        return "the reference is zero or not finite on every direction used: nothing to fit"
    if not np.isfinite(res.fun) or not np.isfinite(res.x).all():
        return "the loss is not finite"
    if not res.success:
        return f"the optimiser stopped without converging ({res.message})"
    if int(res.nit) == 0 or np.allclose(res.x, x0, rtol=0, atol=1e-12):
        return "the optimiser did not move from its starting guess"
    if res.fun >= MAX_RELATIVE_LOSS:
        return (f"relative loss {res.fun:.3g} >= {MAX_RELATIVE_LOSS}: the {model} lobe does "
                f"not follow the reference")
    return None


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


#: The fit spaces: ``brdf`` (:func:`fit_one`), ``image`` (:func:`fit_image`, started
#: from the BRDF-space fit) and ``both`` (each reference's fits in both spaces).
SPACES = ("brdf", "image", "both")


def scene_list(scene):
    """A Config's ``scene`` (None, a scene or a list of them) as a list."""
    if scene is None:
        return []
    return [scene] if isinstance(scene, str) else list(scene)


@dataclasses.dataclass
class Config(StudyConfig):
    """The fit's settings: the empirical ``model`` (the name :func:`fit_one` takes; it
    raises ParameterError for an unknown one) fitted to every reference, in ``space``
    (:data:`SPACES`).  ``scene`` (one or a list) is where image fits are made and every
    fit's ``image_error`` measured; an image fit needs one.  ``image_references`` (a
    subset of ``references``; empty: all) get the image-space fits; ``spp``, ``res``
    and ``iterations`` (L-BFGS-B's limit; evaluations 2 iterations + 5) are the
    image fit's differentiable renders, ``reference_spp`` its converged renders (the
    reference's, which it fits, and every image error's)."""
    NAME = "fit"
    references: Tuple[Material, ...] = ()
    max_theta: float = 60.0
    fit_kd: bool = False
    model: str = models.DEFAULT_FIT
    space: str = "brdf"
    scene: Optional[Union[str, Tuple[str, ...]]] = None
    image_references: Tuple[Material, ...] = ()
    spp: int = 16
    res: int = 32
    iterations: int = 20
    reference_spp: int = 256
    seed: int = 0

    @classmethod
    def report_defaults(cls, materials, settings):
        """The report's references: its microfacet materials (physically based
        microfacet models without a diffuse base, by the registry), else the catalog's
        presets of those models."""
        from ..materials import resolve
        return {"references": tuple(m for m in materials if models.is_microfacet(m)) or
                tuple(resolve(p.name) for m, p in models.presets()
                      if models.is_microfacet(m.spec(**p.params)))}

    def _check(self, p):
        if not self.references or not all(isinstance(r, Material) for r in self.references):
            raise ParameterError(p("references"), list(self.references),
                                 "a non-empty list of materials")
        if isinstance(self.max_theta, bool) or not isinstance(self.max_theta, (int, float)) \
                or not 0 < self.max_theta < 90:
            raise ParameterError(p("max_theta"), self.max_theta, "in (0, 90) degrees")
        if not isinstance(self.fit_kd, bool):
            raise ParameterError(p("fit_kd"), self.fit_kd, "true or false")
        fittable = [m.name for m in models.fittable()]
        if self.model not in fittable:
            raise ParameterError(p("model"), self.model, "an empirical model with a fit "
                                 "description: " + ", ".join(fittable))
        if self.space not in SPACES:
            raise ParameterError(p("space"), self.space, "one of " + ", ".join(SPACES))
        if self.scene is not None:
            if isinstance(self.scene, (list, tuple)) and not self.scene:
                raise ParameterError(p("scene"), list(self.scene),
                                     "a scene or a non-empty list of scenes")
            for s in scene_list(self.scene):
                check_scene(p, "scene", s)
        elif self.space != "brdf":
            raise ParameterError(p("scene"), None, f"a scene name (brdfkit scenes) or XML "
                                 f"file when {p('space')} is {self.space} (an image-space "
                                 f"fit fits a scene's image)")
        names = [r.name for r in self.references]
        for r in self.image_references:
            if not isinstance(r, Material) or r.name not in names:
                raise ParameterError(p("image_references"), getattr(r, "name", r),
                                     "a subset of the references: " + ", ".join(names))
        check_int(p, "spp", self.spp, 1, MAX_SPP)
        check_int(p, "res", self.res, *RES_RANGE)
        check_int(p, "iterations", self.iterations, 1, 1000)
        check_int(p, "reference_spp", self.reference_spp, 1, MAX_SPP)
        check_int(p, "seed", self.seed, 0)


def _failure(material, exc, space, scene=None):
    import traceback
    return {"material": material.name, "space": space, "scene": scene,
            "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}


def run(config):
    """Fit ``config.model`` to every reference (a :class:`Config`); returns ``{"fits":
    [...], "disagreements": [...], "failures": [...], "errors": [...]}``.

    ``fits``: in space ``brdf``, a :func:`fit_one` record per reference and scene
    (one with ``scene`` null when there is none), each with ``space: "brdf"``,
    ``scene`` and ``image_error`` (mean ΔE2000 of its converged render against the
    reference's in that scene, at ``res`` and ``reference_spp``; null without a scene)
    and ``image_error_floor`` (the same for a second render of the reference: the
    noise under every image error there); in space ``image``, a :func:`fit_image`
    record per image reference and scene, started from that reference's BRDF-space fit.
    ``disagreements``: per image fit, the BRDF-space fit beside it (parameters and
    image errors, and the BRDF-space error minus the image-space one).
    A reference whose fit raises fails alone: it is listed in ``errors`` (material,
    space, scene, error, traceback) and the others are fitted; a fit that did not
    converge stays in ``fits`` with ``converged: false`` and is named in ``failures``.
    A ParameterError about the model (an unknown name) is bad input, not a reference's
    failure: it is raised."""
    config.check()
    references, max_theta, fit_kd, seed = (config.references, config.max_theta,
                                           config.fit_kd, config.seed)
    scenes_ = scene_list(config.scene)
    image_names = {r.name for r in config.image_references} or {r.name for r in references}
    fits, errors, disagreements = [], [], []
    for r in references:
        try:
            brdf = fit_one(r, max_theta, fit_kd, seed=seed, model=config.model)
        except ParameterError as exc:
            if "model" in str(exc.name):
                raise
            errors.append(_failure(r, exc, "brdf"))
            continue
        except Exception as exc:
            errors.append(_failure(r, exc, "brdf"))
            continue
        brdf_records = {}
        if config.space in ("brdf", "both"):
            for s in scenes_ or [None]:
                rec = {**brdf, "space": "brdf", "scene": None if s is None else str(s),
                       "image_error": None, "image_error_floor": None}
                if s is not None and brdf.get("converged", True) and "fitted_bsdf" in brdf:
                    try:
                        rec["image_error"] = image_error(s, r, fitted_material(brdf),
                                                         config.reference_spp, config.res, seed)
                        rec["image_error_floor"] = image_error_floor(
                            s, r, config.reference_spp, config.res, seed)
                    except Exception as exc:
                        errors.append(_failure(r, exc, "brdf", str(s)))
                fits.append(rec)
                brdf_records[s] = rec
        if config.space not in ("image", "both") or r.name not in image_names:
            continue
        for s in scenes_:
            try:
                rec = fit_image(r, s, start=brdf, fit_kd=fit_kd, model=config.model,
                                spp=config.spp, res=config.res, iterations=config.iterations,
                                reference_spp=config.reference_spp, seed=seed)
            except Exception as exc:
                errors.append(_failure(r, exc, "image", str(s)))
                continue
            fits.append(rec)
            b = brdf_records.get(s)
            if b is not None and b["image_error"] is not None and rec["converged"]:
                disagreements.append({
                    "reference": r.name, "scene": str(s), "brdf_params": b["params"],
                    "image_params": rec["params"], "brdf_image_error": b["image_error"],
                    "image_image_error": rec["image_error"],
                    "image_error_gain": b["image_error"] - rec["image_error"],
                    "image_error_floor": rec["image_error_floor"]})
    failures = list(dict.fromkeys(
        ("image-space fit" if f.get("space") == "image" else "fit") + f" to {f['reference']}"
        + (f" in {f['scene']}" if f.get("space") == "image" else "")
        + f" did not converge: {f['not_converged_reason']}"
        for f in fits if not f["converged"]))
    return {"fits": fits, "max_theta": max_theta, "fit_kd": fit_kd, "space": config.space,
            "seed": seed,
            "scenes": [str(s) for s in scenes_],
            "image_fit": {"spp": config.spp, "res": config.res,
                          "iterations": config.iterations,
                          "reference_spp": config.reference_spp},
            "disagreements": disagreements, "failures": failures, "errors": errors}


def fitted_material(fit):
    """The fitted BSDF of a fit record as a :class:`Material` (e.g. "phong fit to
    ggx-0.1"; a record without ``model`` is from before the registry: Phong's)."""
    model = fit.get("model", models.DEFAULT_FIT)
    spec = fit.get("fitted_bsdf") or fitted_spec(model, {
        k: fit[k] for k in ("exponent", "specular_reflectance", "diffuse_reflectance")})
    return Material(f"{model} fit to {fit['reference']}", spec)


def _by_reference(fits):
    """The BRDF-space fits, one per reference (a fit is repeated per scene only for
    its image errors)."""
    out = {}
    for f in fits:
        if f.get("space", "brdf") == "brdf":
            out.setdefault(f["reference"], f)
    return list(out.values())


def figures(data, out, prefix="fit", scene="point", spp=64, res=96):
    """The exponent against α and the residual against θi (BRDF-space fits, and the
    image-space fits beside them), renders of each reference and its BRDF-space fit
    in ``scene``, and per image fit its reference, BRDF-space fit and image-space fit
    side by side in the fit's scene (the converged renders its image errors measured)."""
    from .. import plots
    from ..render import render, srgb8
    files = {}
    fits = _by_reference(data["fits"])
    image_fits = [f for f in data["fits"] if f.get("space") == "image"]
    usable = [f for f in fits + image_fits if f["alpha"] and f.get("converged", True) and
              "exponent" in f.get("params", f)]
    if usable:
        fig, ax = plots.plt.subplots(figsize=(3.6, 2.6))
        a = np.array([f["alpha"] for f in usable])
        grid = np.geomspace(a.min() * 0.8, a.max() * 1.25, 50)
        names = dict.fromkeys(f.get("model", models.DEFAULT_FIT) for f in usable)
        for k, name in enumerate(names):
            for space, fill in (("brdf", None), ("image", "none")):
                mine = [f for f in usable if f.get("model", models.DEFAULT_FIT) == name and
                        f.get("space", "brdf") == space]
                if mine:
                    ax.loglog([f["alpha"] for f in mine], [f["exponent"] for f in mine],
                              "os^v"[k % 4], color=f"C{k}", mfc=fill,
                              label=f"{name}, fitted" + (" in image space" if fill else ""))
            spec = models.get(name).fit
            if spec.from_roughness:
                ax.loglog(grid, [spec.from_roughness(x)["exponent"] for x in grid], "-",
                          lw=1, color=f"C{k}", label=spec.prediction or name)
        ax.set_xlabel("reference α", fontsize=7)
        ax.set_ylabel("exponent n", fontsize=7)
        ax.legend(fontsize=5)
        ax.tick_params(labelsize=6)
        plots.save(fig, os.path.join(out, f"{prefix}-exponent-alpha.png"))
        files["exponent_alpha"] = f"{prefix}-exponent-alpha.png"
    fig, ax = plots.plt.subplots(figsize=(3.6, 2.6))
    for k, f in enumerate(fits):
        ax.plot(f["residual"]["theta_deg"], f["residual"]["relative_l2"], "o-", ms=2.5,
                color=f"C{k % 10}", label=f["reference"])
        for g in (g for g in image_fits if g["reference"] == f["reference"]):
            ax.plot(g["residual"]["theta_deg"], g["residual"]["relative_l2"], "--", lw=0.8,
                    color=f"C{k % 10}", label=f"{g['reference']}, image fit in {g['scene']}")
    ax.axvline(data["max_theta"], color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("θi (degrees)", fontsize=7)
    ax.set_ylabel("relative L2 residual (BRDF space)", fontsize=7)
    ax.legend(fontsize=5)
    ax.tick_params(labelsize=6)
    plots.save(fig, os.path.join(out, f"{prefix}-residual.png"))
    files["residual"] = f"{prefix}-residual.png"
    imgs, labels = [], []
    for f in (f for f in fits if f.get("converged", True)):
        for m in (Material(f["reference"], f["reference_bsdf"]), fitted_material(f)):
            imgs.append(srgb8(render(scene, m, spp=spp, res=res, progress=False).image))
            labels.append(m.name)
    fig, _ = plots.panel(imgs, labels, cols=2 if imgs else 1)
    plots.save(fig, os.path.join(out, f"{prefix}-renders.png"))
    files["renders"] = f"{prefix}-renders.png"
    files.update(_image_renders(data, image_fits, out, prefix))
    return files


#: The ``figures`` key of an image fit's side-by-side renders: ``IMAGE_RENDER.format(i=
#: index among the image fits, kind="reference" | "brdf" | "image")``.
IMAGE_RENDER = "image-fit {i} {kind}"


def _image_renders(data, image_fits, out, prefix):
    """Per image fit, its reference, BRDF-space fit and image-space fit in its scene, one
    sRGB PNG each at the fit's resolution (the converged renders its image errors
    measured); ``{IMAGE_RENDER key: relative path}``."""
    from .. import plots
    from ..io import atomic_path
    from ..render import srgb8
    seed = data.get("seed", 0)
    files = {}
    for i, g in enumerate(image_fits):
        spp, res = g["image_fit"]["reference_spp"], g["image_fit"]["res"]
        ref = Material(g["reference"], g["reference_bsdf"])
        brdf = next((f for f in data["fits"] if f.get("space", "brdf") == "brdf" and
                     f["reference"] == g["reference"] and f.get("scene") == g["scene"]), None)
        images = {"reference": reference_image(g["scene"], ref, spp, res, seed)}
        for kind, f in (("brdf", brdf), ("image", g)):
            if f is not None and f.get("converged", True):
                images[kind] = converged_image(g["scene"], fitted_material(f), spp, res,
                                               seed + 1)
        for kind, img in images.items():
            rel = f"{prefix}-image-{i}-{kind}.png"
            with atomic_path(os.path.join(out, rel)) as tmp:
                plots.plt.imsave(tmp, srgb8(img), format="png")
            files[IMAGE_RENDER.format(i=i, kind=kind)] = rel
    return files


def failures(data):
    """The fits that did not converge, one line each (the command exits 1 on any)."""
    return list(data.get("failures", []))


def summary(data):
    """Lines for the terminal, a fit each: the fitted parameters by name, the model's
    prediction from the reference's roughness where it has one, and (where a fit has a
    scene) its space, scene and image error (mean ΔE2000); a fit that did not converge
    says so instead of numbers."""
    scened = any(f.get("scene") for f in data["fits"])
    lines = [f"{'reference':<24}{'alpha':>7}  {'model':<12}" +
             (f"{'space':<7}{'scene':<14}{'ΔE2000':>7}  " if scened else "") +
             "fitted (prediction)"]
    for f in data["fits"]:
        model = f.get("model", models.DEFAULT_FIT)
        head = f"{f['reference'][:23]:<24}{str(f['alpha']):>7}  {model:<12}"
        if scened:
            err = f.get("image_error")
            head += (f"{f.get('space', 'brdf'):<7}{os.path.basename(str(f.get('scene')))[:13]:<14}"
                     f"{'-' if err is None else format(err, '.2f'):>7}  ")
        if not f.get("converged", True):
            lines.append(f"{head}NOT CONVERGED: {f.get('not_converged_reason')}")
            continue
        params = f.get("params") or {k: f[k] for k in ("exponent", "specular_reflectance",
                                                      "diffuse_reflectance")}
        predicted = f.get("predicted") or {}
        shown = ", ".join(f"{k} {v:.4g}" + (f" ({predicted[k]:.4g})" if k in predicted else "")
                          for k, v in params.items())
        lines.append(head + shown + (" tinted" if f.get("tint") else ""))
    for d in data.get("disagreements", []):
        lines.append(f"{d['reference']} in {os.path.basename(d['scene'])}: the image-space fit "
                     f"lowers the image error by {d['image_error_gain']:.2f} ΔE2000 "
                     f"({d['brdf_image_error']:.2f} -> {d['image_image_error']:.2f}; noise "
                     f"floor {d['image_error_floor']:.2f})")
    for e in data.get("errors", []):
        where = f" ({e.get('space')}" + (f", {e['scene']}" if e.get("scene") else "") + ")" \
            if e.get("space") else ""
        lines.append(f"{e['material'][:23]:<24}  error{where}: {e['error']}")
    return lines
