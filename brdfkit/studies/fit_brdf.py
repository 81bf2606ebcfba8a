"""The BRDF-space fit: an empirical model's free parameters fitted to a reference BSDF.

The fit minimises, over the model's free parameters (the registry's
:class:`~brdfkit.models.FitSpec`; for Phong the exponent n, ks and optionally kd),
the cos-weighted L2 distance between the two models' f cos(theta_o)::

    L = sum_i cos(theta_i) sum_o v_o (g_model(wi, wo) - g_ref(wi, wo))^2

for ``incidences`` angles theta_i from 0 to ``max_theta`` and fixed outgoing
directions drawn half uniformly, half from the reference's own sampler, with
v_o = 1 / (N q(wo)), q the mixture density: a deterministic Monte Carlo estimate
of the integral over all outgoing directions, smooth in the parameters.  The
gradient comes from Dr.Jit's AD through the plugin (``mi.traverse``); the outer
loop is scipy's L-BFGS-B on the variables of :class:`_Layout` (log n, and (s, t)
with ks = s t and kd = s (1 - t), s and t in [0, 1], so that the fit stays
energy-conserving: kd + ks <= 1).  The residual against theta_i, up to 89 degrees,
is the relative L2 error at each incident angle: where it grows, Phong's
mirror-centred lobe stops following the microfacet lobe (which moves off-specular
and stretches toward grazing).

Exponent-roughness correspondence.  Walter et al. (2007) give alpha =
sqrt(2/(n_h + 2)) for a Blinn-Phong lobe cos^n_h(theta_h) about the half vector.
For a lobe about the mirror direction at normal incidence the deviation phi of
wo from the mirror direction is 2 theta_h to first order, so cos^n(phi) ~
exp(-n phi^2/2) = exp(-2 n theta_h^2) ~ cos^(4n)(theta_h): n_h = 4 n, hence

    alpha = sqrt(2 / (4 n + 2)) = 1 / sqrt(2 n + 1),    n = (alpha^-2 - 1) / 2.

This holds near normal incidence and for small alpha; the study reports it next to
the fitted exponents.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import models
from ..errors import ParameterError
from ..models.base import rgb
from ..validate import query

def walter_mirror_exponent(alpha):
    """Phong (mirror-lobe) exponent corresponding to microfacet roughness ``alpha``.

    >>> round(walter_mirror_exponent(0.1), 3)
    49.5
    """
    return models.phong.mirror_exponent(alpha)


#: The settings of a fitted material (:func:`fitted_material`, the report's ``[pairs]``):
#: the model's whole parameter set, over incidences 0-60 degrees.
FITTED_DEFAULTS = {"fit_kd": True, "max_theta": 60.0, "seed": 0}
_FITTED = {}


def fitted_name(model, reference):
    """The name of ``model`` fitted to the material called ``reference``.

    >>> fitted_name("phong", "ggx-0.1")
    'phong fitted to ggx-0.1'
    """
    return f"{model} fitted to {reference}"


def need_variant():
    """Set brdfkit's default variant if none is set (a fit evaluates BSDFs): where none
    can start, the :class:`~brdfkit.errors.EnvironmentProblem` that says the fix."""
    from ..variant import set_variant
    if mi.variant() is None:
        set_variant()


def fitted_material(model, reference, name=None, **settings):
    """The Material of ``model`` fitted in BRDF space to the Material ``reference``
    (:func:`fit_one` with :data:`FITTED_DEFAULTS`), named :func:`fitted_name` unless
    ``name`` is given; computed once per process and variant.  Sets brdfkit's default
    variant if none is set.  A fit that does not converge is a ParameterError: such a
    material would be no approximation of the reference."""
    from ..materials import Material
    need_variant()
    opts = {**FITTED_DEFAULTS, **settings}
    key = (model, reference.key, mi.variant(), tuple(sorted(opts.items())))
    if key not in _FITTED:
        rec = fit_one(reference, model=model, **opts)
        if not rec["converged"]:        # a material that is no fit is no approximation
            raise ParameterError("fit", fitted_name(model, reference.name),
                                 f"a fit that converges; this one did not: "
                                 f"{rec['not_converged_reason']}")
        _FITTED[key] = rec["fitted_bsdf"]
    return Material(name or fitted_name(model, reference.name), _FITTED[key])


def fit_model(name):
    """The registered model ``name`` with a fit description, or
    ParameterError naming ``--model`` and the ones there are."""
    names = [m.name for m in models.fittable()]
    if name not in names:
        raise ParameterError("--model", name, "a model with a fit description: " +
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
        # what each variable at its lower / upper bound means
        self.names = [n for kind, n in self.vars if n]
        if self.budget:
            a, b = self.budget
            self.names += [(f"{a} + {b} = 0", f"{a} + {b} = 1 (the energy budget)"),
                           (f"{a} = 0", f"{b} = 0")]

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
        per_channel = tint_factors(m, params, tint)
        for n in colours:
            spec[n] = rgb(*(params[n] * k for k in per_channel))
    return spec


def tint_factors(model, params, tint):
    """The per-channel factors of a fit's colour parameters: the reference's ``tint``,
    scaled down in a channel where the budget pair (kd + ks; a model without one: its
    colour parameters, Lambert's R) would exceed 1 there."""
    budget = model.fit.budget or [p.name for p in model.fit.free
                                  if model.parameter(p.name).kind == "color"]
    totals = [sum(params.get(n, 0.0) * k for n in budget) for k in tint]
    return [k / t if t > 1 else k for k, t in zip(tint, totals)]


#: The fit's error measures (``metric``): ``l2``, the cos(theta_i)-weighted L2 distance
#: of f cos(theta_o); and Ngan et al.'s compressed forms, the same distance of
#: c(f cos(theta_o) cos(theta_i)) with c the cube root (``cuberoot``, their choice:
#: it keeps a sharp peak from outweighing the rest of the lobe) or log(1 + x) (``log``).
#: Each is relative: divided by the same measure of the reference against zero.
METRICS = ("l2", "cuberoot", "log")
_CUBE_EPS = 1e-6          # (x + eps)^(1/3): a finite derivative at x = 0


def _compress(x, metric):
    if metric == "cuberoot":
        return dr.power(dr.maximum(x, 0.0) + _CUBE_EPS, 1 / 3) - _CUBE_EPS ** (1 / 3)
    return dr.log(1 + dr.maximum(x, 0.0))


def fit_one(reference_material, max_theta=60.0, fit_kd=False, incidences=8, n_out=4096,
            seed=0, model=models.DEFAULT_FIT, metric="l2"):
    """Fit the registered ``model`` (:func:`fit_model`) to one reference under
    ``metric`` (one of :data:`METRICS`); returns the fit record: ``model``, ``params``
    (the fitted and held parameters), ``tint``, ``fitted_bsdf``, ``predicted`` (the
    model's parameters for the reference's roughness), the loss (``error``, relative,
    in ``metric``), convergence and the residual curve."""
    if metric not in METRICS:
        raise ParameterError("metric", metric, "one of " + ", ".join(METRICS))
    from scipy.optimize import minimize
    m = fit_model(model)
    ref = reference_material.load()
    thetas = np.linspace(0, max_theta, incidences)
    wi, wo, v, w = _directions(ref, thetas, n_out, seed)
    g_ref_c = query.evaluate(ref, wi, wo)
    g_ref = g_ref_c.mean(axis=0)
    tint = _tint(g_ref_c, v * w)
    if tint is not None and len(tint) != 3:
        raise ParameterError("reference", reference_material.name,
                             "a grey reference in a spectral variant: a fit's colour is an "
                             "RGB tint, so fit a coloured reference in an RGB variant")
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
    if metric == "l2":
        norm = float(np.sum(v * w * g_ref ** 2))
    else:
        cos_i, vv = mi.Float(w.astype(np.float32)), mi.Float(v.astype(np.float32))
        ref_c = _compress(target * cos_i, metric)
        norm = float(dr.sum(vv * ref_c * ref_c)[0])
    scale = norm or 1.0

    def loss_and_grad(x):
        for name, val in layout.values(x).items():
            params[keys[name]] = mi.Float(val)
            dr.enable_grad(params[keys[name]])
        params.update()
        g = bsdf.eval(ctx, si, wo_)
        channels = [g[c] for c in range(len(g))] if hasattr(g, "__len__") else [g]
        mean = sum(channels) / len(channels)
        if metric == "l2":
            diff = mean - target
            loss = dr.sum(weight * diff * diff) / scale
        else:
            diff = _compress(mean * cos_i, metric) - ref_c
            loss = dr.sum(vv * diff * diff) / scale
        dr.backward(loss)
        d = {n: float(dr.grad(params[keys[n]])[0]) for n in keys}
        return float(loss[0]), layout.gradient(x, d)

    res = minimize(loss_and_grad, layout.x0, jac=True, method="L-BFGS-B",
                   bounds=layout.bounds, options={"maxiter": 200})
    values = {**layout.values(res.x), **held}
    reason = not_converged_reason(res, layout.x0, norm, m.name)
    curve_t = list(np.linspace(0, 89, 18))
    residual = [float("nan")] * len(curve_t)
    spec = fitted_spec(m, values, tint)
    if reason is None or np.isfinite(list(values.values())).all():
        try:
            residual = residual_curve(ref, mi.load_dict(spec), curve_t)
        except Exception:           # parameters the plugin refuses: the fit failed anyway
            reason = reason or f"the fitted parameters are not a valid {m.name}"
    return fit_record(reference_material, m, values, tint, spec, predicted, res, reason,
                      curve_t, residual, max_theta=max_theta, reference_alpha=alpha,
                      at_bound=at_bound(res.x, layout.bounds, layout.names), metric=metric)


def fit_record(reference_material, model, values, tint, spec, predicted, res, reason,
               curve_t, residual, **extra):
    """The JSON record of a fit (either space): the reference, the model, its fitted
    parameters (under ``params`` only: a model's parameter may share a name with a
    record key, ``alpha`` say), ``tint``, the fitted BSDF, the prediction from the
    reference's roughness, the optimiser's outcome and the residual curve; ``extra``
    adds or overrides keys."""
    return {"reference": reference_material.name, "reference_bsdf": reference_material.spec,
            "model": model.name, "params": values, "tint": tint,
            "fitted_bsdf": spec, "predicted": predicted,
            "prediction": model.fit.prediction or None,
            "walter_mirror_exponent": (predicted or {}).get("exponent"),
            "error": float(res.fun), "iterations": int(res.nit),
            "converged": reason is None, "not_converged_reason": reason,
            "optimizer_message": str(res.message),
            "residual": {"theta_deg": [float(t) for t in curve_t], "relative_l2": residual},
            **extra}


def at_bound(x, bounds, names, rel=1e-6):
    """The names of the parameters an optimiser left at (within ``rel`` of) one of its
    bounds: there the fit is the bound's, not the reference's (a lobe narrower than
    the model can make, say).  A name may be a pair: what the variable means at its
    lower and at its upper bound.

    >>> at_bound([1.0, 0.0], [(0, 1), (0, 1)], ["n", ("ks = 0", "kd = 0")])
    ['n', 'ks = 0']
    """
    out = []
    for xi, (lo, hi), name in zip(x, bounds, names):
        for i, b in enumerate((lo, hi)):
            if b is not None and np.isfinite(b) and abs(xi - b) <= rel * (1 + abs(b)):
                out.append(name[i] if isinstance(name, tuple) else name)
                break
    return out


#: A fit whose relative loss (the squared L2 distance over the reference's own squared
#: norm) is this large or larger has not fitted the reference: the lobe misses most of it.
MAX_RELATIVE_LOSS = 0.5

def not_converged_reason(res, x0, norm, model="fitted"):
    """Why an L-BFGS-B result is not a fit (None if it is one): the optimiser failed,
    did not leave its starting guess, the loss is not finite, the reference is black
    on every direction used, or the relative loss is MAX_RELATIVE_LOSS or more."""
    if not np.isfinite(norm) or norm <= 0:
        return "the reference is zero or not finite on every direction used: nothing to fit"
    if not np.isfinite(res.fun) or not np.isfinite(res.x).all():
        return "the loss is not finite"
    if not res.success:
        msg = str(res.message).strip().rstrip(":").strip()
        if msg.upper().startswith("ABNORMAL"):     # SciPy 1.17 says "ABNORMAL: " alone
            msg = "L-BFGS-B's line search found no lower loss"
        return f"the optimiser stopped without converging ({msg})"
    if int(res.nit) == 0 or np.allclose(res.x, x0, rtol=0, atol=1e-12):
        return "the optimiser did not move from its starting guess"
    if res.fun >= MAX_RELATIVE_LOSS:
        return (f"relative loss {res.fun:.3g} >= {MAX_RELATIVE_LOSS}: the {model} lobe does "
                f"not follow the reference")
    return None


