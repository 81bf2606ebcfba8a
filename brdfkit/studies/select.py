"""Model no more than a scene needs: per reference and scene, the cheapest candidate
whose image is within a colour tolerance of the reference's.

**Candidates** (:func:`candidates`, from the model registry), simplest first:
``lambert`` with the reference's albedo at normal incidence (quadrature of
:mod:`brdfkit.validate.energy`), every other empirical model fitted to the reference
(:mod:`brdfkit.studies.fit`: Phong normalised, also written in its ``brdf`` and
``lighting`` forms with ks rescaled so that the specular term equals the normalised
one at normal incidence; Blinn-Phong), and the catalog's microfacet presets.  The
fits are BRDF-space fits (:func:`brdfkit.studies.fit.fit_one`, theta_i <= 60
degrees), made once per reference and used in every scene: an image-space fit
(``brdfkit study fit --space image``) per reference x scene would cost a
differentiable render loop per cell, far beyond this study's budget; the fit study
shows, per scene, where the image-space fit and the BRDF-space fit disagree.

**Deduplication** (:func:`dedup`).  Equal BSDFs are one candidate: each candidate's
``eval`` (f cos theta_o, every channel) and ``pdf`` are computed on one fixed set of
direction pairs (:func:`direction_pairs`: six incident angles from 0 to 85 degrees
and two off the plane, each with 96 outgoing directions uniform on the hemisphere,
the mirror direction and 24 around it at 1, 3 and 10 degrees, and 16 samples of every
candidate's own sampler); two candidates are equal when both agree everywhere within
``DEDUP_RTOL`` (relative, float32 arithmetic) of the larger value.  The first
(simplest) is kept and lists the ones it absorbed in ``same_as``.  A candidate that is
the reference itself (the reference's plugin and an equal BSDF: a preset named as the
reference) is dropped (``same_as_reference``): the question is what may replace the
reference.  The same BRDF in another model stays, marked ``exact`` (Lambert for
Mitsuba's ``diffuse``: another code, maybe cheaper).  A candidate the plugin refuses
(a tinted fit's ``brdf`` form, whose rescaled ks exceeds 1 in a channel) is dropped
and listed in ``not_loadable``.  The fitted ``phong-brdf``
(ks rescaled) is the normalised Phong again (same f, and the same lobe-selection
probability, hence the same pdf); the ``lighting`` form, with its 1/cos(theta_l), is
another BRDF off normal incidence and stays.

**Error.**  Each candidate, and the reference, is rendered converged
(``reference_spp`` in two independent halves); its error is the mean ΔE2000 of its
converged image against the reference's over the pixels where the material is seen,
with the noise of both removed (:func:`brdfkit.metrics.denoised`, each image's
per-pixel variance from its halves, (A - B)^2 / 4); ``error_raw`` is the measured one,
``error_noise`` what the noise alone gives.  ``noise_floor`` is the mean ΔE2000 that
the converged images' own noise alone gives: that of the reference's two halves
against each other, divided by sqrt 2 (each half has twice the variance; for small
noise ΔE2000 grows with the noise amplitude).

**Cost = time to a noise target** (:mod:`brdfkit.studies.cost`): seconds per spp
times the spp needed to reach relMSE ``target`` against the candidate's own
converged image.  The noise constant c (relMSE = c / spp) comes from the two
halves A and B of the converged render, each at s = reference_spp / 2 spp:
E[(A - B)^2] = 2 sigma^2 / s, so relMSE at s spp is mean((A - B)^2 / (M^2 + eps)) / 2
(M = (A + B) / 2, eps = :data:`brdfkit.metrics.RELMSE_EPS`), and c =
:func:`~brdfkit.studies.cost.noise_constant` of that point (slope -1: unbiased
estimators, as the convergence study tests), with its standard error over pixels.
Seconds per spp come from ``repeats`` renders of at least ``min_seconds`` (0.25 s)
each (Mitsuba's render time, kernel compilation excluded; the median, spread the larger
of half the range and the standard deviation pooled over the scene's code paths,
:func:`.cost.pool_spreads`; interleaved across the code paths of a scene, so that a
shared machine's changing load falls on all of them), measured once per **code path
and scene**: the
code path is the plugin and its string and boolean parameters (Phong's ``form`` and
``sampling``, a microfacet ``distribution``), not its numbers and colours, which are
data to the same compiled kernels (brdfkit's plugins and Mitsuba's store them opaque:
renders of ``roughconductor``, ``phong`` and ``lambert`` with fresh random parameter
values compile no new kernel, measured; a grey and a coloured one neither, as
:func:`brdfkit.render.render` writes a grey number as its RGB triple), so one
candidate's timing serves every candidate of that code path in that scene, for every
reference.  Only what the choice
needs is timed: the code paths of candidates within the tolerance; a candidate beyond
it has ``seconds`` only when its code path was timed in that scene anyway (else null:
its cost cannot change the choice).  The spp needed are c / target, at least 1 (a noiseless image, c = 0).  The
cost's spread is seconds x (relative spread of the seconds per spp + relative standard
error of c).

**Choice: the simplest model that is enough, and the fastest.**  Of the candidates
with error <= tolerance (and a usable fit), ``simplest`` is the one of lowest
complexity rank (:attr:`brdfkit.models.base.Model.complexity`: Lambert < Oren-Nayar,
Phong, Blinn-Phong < microfacet models), ties in rank to the cheaper and ties in cost
(within the larger of the two cost spreads) to the first in the candidate order;
``fastest`` is the one with the least time to the noise target, with its
``speedup_over_simplest`` and the error bar of that ratio (``speedup_spread``, the two
cost spreads in quadrature); one not faster than the simplest beyond that error bar
makes no claim, and the simplest is then the fastest (``faster_within_noise`` names the
one that measured faster).  ``recommended`` is ``simplest`` ("model no more than a
scene needs"); none qualifies -> both null.  A scene whose every emitter is a uniform
environment (the furnace) shows only the directional albedo: its cells say
``albedo_only`` true, and a ranking there says nothing about the lobe.

Data: ``{"references", "scenes", "tolerance", "target", ..., "matrix": [{"reference",
"scene", "recommended": {"model", "params", "error", "seconds", ...} or null,
"simplest" (the same), "fastest": {"model", ..., "speedup_over_simplest",
"speedup_spread"} or null, "albedo_only", "candidates": [...], "noise_floor",
"same_as_reference", "not_loadable"}],
"timings": [{"scene", "code_path", "timed_with", "seconds_per_spp", "spread", "spp",
"seconds"}],
"errors": [...]}``; with one reference and one scene the top level also has that
cell's ``"scene"``, ``"reference"``, ``"recommended"`` and ``"candidates"``.
"""

import dataclasses
import math
import os
import traceback
from typing import Tuple

import numpy as np

from .. import metrics, models
from ..errors import ParameterError
from ..materials import Material, resolve
from ..models.base import rgb
from ..render import MAX_SPP, RES_RANGE, Memo, render
from ..validate import energy, query
from . import cost
from . import fit as _fit
from .base import StudyConfig, check_int, check_number, check_scene, pm, require_lobe
from ..threads import flushing_denormals

#: The study needs a vectorised (JIT) variant: it queries the BSDFs in Dr.Jit
#: arrays to merge equal candidates and fit them.
JIT_ONLY = True

#: Relative tolerance of two BSDFs' eval and pdf values (of the larger) to be the same.
DEDUP_RTOL = 1e-4


def _albedo(bsdf):
    """The reference's albedo at normal incidence by quadrature of ``eval``: a float
    for a grey BSDF, an ``rgb`` dict for a coloured one (each channel in [0, 1])."""
    value = np.clip(energy.quadrature(bsdf, [0.0])[0][0], 0.0, 1.0)
    return float(value.mean()) if np.ptp(value) <= 1e-6 else rgb(*value)


def candidates(reference, seed=0, presets=True):
    """The candidate materials for ``reference`` (a Material), simplest first, all
    from the model registry (:mod:`brdfkit.models`), before deduplication:

    1. each empirical diffuse model that has a fit and an albedo inverse, with the
       reference's albedo at normal incidence (``lambert``);
    2. each other empirical model with a fit, fitted to the reference in BRDF space
       (kd too), and the same fitted lobe in the model's other forms (Phong's ``brdf``
       and ``lighting``, ks rescaled to the same specular term at normal incidence);
       then each physically based microfacet model with a fit (Cook-Torrance), fitted
       the same way, unless it is the reference's own model;
    3. the presets of the physically based microfacet models without a diffuse base
       (:func:`brdfkit.models.is_microfacet`), unless ``presets`` is false.
       (Physically based diffuse presets are not candidates: for a diffuse reference
       they are never simpler than Lambert, and their renders cost about the same, so
       only timing noise could pick one.)
    """
    bsdf = reference.load()
    out = []
    own = models.model_of(reference)
    fitted = models.models(family="empirical") + [
        m for m in models.models(family="physically based", lobe="microfacet")
        if m is not own and not m.layered]
    for m in fitted:
        if m.fit is None:
            continue
        if m.lobe == "diffuse" and m.from_albedo:
            out.append(Material(m.name, m.spec(**m.from_albedo(_albedo(bsdf)))))
            continue
        f = _fit.fit_one(reference, fit_kd=True, seed=seed, model=m.name)
        spec = f["fitted_bsdf"]
        label = m.name + "".join(f"-{v}" for k, v in m.fit.fixed.items() if k == "form")
        status = fit_status(f)
        out.append(Material(f"{label} (fitted)", spec))
        out[-1].fit = status
        for form, other in (m.equivalents(models.params_of(spec)) if m.equivalents else ()):
            out.append(Material(f"{m.name}-{form} (fitted)", m.spec(**other)))
            out[-1].fit = status
    for m, preset in (models.presets() if presets else ()):
        spec = m.spec(**preset.params)
        if models.is_microfacet(spec):
            out.append(resolve(preset.name))
    return out


def fit_status(record):
    """A candidate's fit: ``{"converged", "at_bound", "why"}``; ``why`` is None for a
    fit that can stand for its reference (converged, no parameter at a bound)."""
    bound = list(record.get("at_bound") or [])
    why = record.get("not_converged_reason")
    if why is None and bound:
        why = f"{', '.join(bound)} at the bound of its range (the fit is the bound's)"
    return {"converged": bool(record.get("converged")), "at_bound": bound, "why": why}


# -- deduplication: equal BSDFs by their values on fixed direction pairs -------------

def _ring(wi, degrees, count=8):
    """``count`` directions at ``degrees`` around the mirror direction of each ``wi``."""
    out = []
    for w in wi:
        r = np.array([-w[0], -w[1], w[2]])
        a = np.cross(r, [0.0, 1.0, 0.0] if abs(r[1]) < 0.9 else [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(r, a)
        t = np.radians(degrees)
        for phi in np.linspace(0, 2 * np.pi, count, endpoint=False):
            out.append(np.cos(t) * r + np.sin(t) * (np.cos(phi) * a + np.sin(phi) * b))
    return np.array(out)


def direction_pairs(bsdfs, n_uniform=96, n_sampled=16):
    """The fixed (wi, wo) pairs (two (N, 3) arrays) on which :func:`dedup` compares
    BSDFs: per incident direction (0, 20, 40, 60, 75, 85 degrees in the xz-plane and
    two off it), ``n_uniform`` outgoing directions uniform on the hemisphere (one fixed
    random set), the mirror direction, 8 directions at each of 1, 3 and 10 degrees
    around it, and ``n_sampled`` samples of each BSDF's own sampler."""
    gen = np.random.default_rng(0xD3D0)
    wis = list(query.incident([0.0, 20.0, 40.0, 60.0, 75.0, 85.0]))
    wis += list(query.spherical(np.radians([35.0, 70.0]), np.radians([50.0, 200.0])))
    wi_all, wo_all = [], []
    for wi in wis:
        z = gen.random(n_uniform)
        uni = query.spherical(np.arccos(z), 2 * np.pi * gen.random(n_uniform))
        mirror = np.array([[-wi[0], -wi[1], wi[2]]])
        ring = np.concatenate([_ring([wi], d) for d in (1.0, 3.0, 10.0)])
        u1, u2 = gen.random(n_sampled), gen.random((n_sampled, 2))
        sampled = [query.sample(b, np.repeat([wi], n_sampled, axis=0), u1, u2)["wo"]
                   for b in bsdfs]
        wo = np.concatenate([uni, mirror, ring, *sampled])
        wo = wo[np.isfinite(wo).all(axis=1) & (wo[:, 2] > 1e-4)]
        wo /= np.linalg.norm(wo, axis=1, keepdims=True)
        wi_all.append(np.repeat([wi], len(wo), axis=0))
        wo_all.append(wo)
    return np.concatenate(wi_all), np.concatenate(wo_all)


def _signature(bsdf, wi, wo):
    value, pdf = query.eval_pdf(bsdf, wi, wo)
    return np.nan_to_num(value, nan=-1.0), np.nan_to_num(pdf, nan=-1.0)


def _close(a, b, rtol=DEDUP_RTOL):
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:          # e.g. a spectral and an RGB channel count
        return False
    scale = np.maximum(np.abs(a), np.abs(b))
    return bool(np.all(np.abs(a - b) <= rtol * scale + 1e-6 * rtol * max(scale.max(), 1e-30)))


def same_bsdf(sig_a, sig_b):
    """Whether two signatures (:func:`_signature`: eval and pdf on the same pairs) agree
    within :data:`DEDUP_RTOL`."""
    return _close(sig_a[0], sig_b[0]) and _close(sig_a[1], sig_b[1])


def dedup(reference, cands):
    """``(kept, same_as_reference, not_loadable)``: ``kept`` is ``[(material, [names it
    absorbed], exact)]`` in the candidates' order, the first of each group of equal
    BSDFs kept, ``exact`` when it is the reference's BRDF in another model (Lambert for
    Mitsuba's ``diffuse``: a real alternative, maybe cheaper code);
    ``same_as_reference`` names the candidates that are the reference itself (its
    plugin, equal BSDF: not a substitute for it), dropped; ``not_loadable`` lists
    ``{"model", "reason"}`` of candidates the plugin refuses (e.g. a tinted fit's
    ``brdf`` form, whose rescaled ks exceeds 1 in a channel: an ``rgb`` reflectance
    must stay in [0, 1]), dropped."""
    loaded, not_loadable = [], []
    for c in cands:
        try:
            loaded.append((c, c.load()))
        except ParameterError as exc:
            not_loadable.append({"model": c.name, "reason": exc.allowed})
    bsdfs = [reference.load()] + [b for _, b in loaded]
    wi, wo = direction_pairs(bsdfs)
    sigs = [_signature(b, wi, wo) for b in bsdfs]
    kept, same_ref = [], []
    for (c, _), sig in zip(loaded, sigs[1:]):
        exact = same_bsdf(sig, sigs[0])
        if exact and plugin_of(c) == plugin_of(reference):
            same_ref.append(c.name)
            continue
        twin = next((k for k in kept if same_bsdf(sig, k[2])), None)
        if twin is None:
            kept.append((c, [], sig, exact))
        else:
            twin[1].append(c.name)
    return [(c, same, exact) for c, same, _, exact in kept], same_ref, not_loadable


# -- measurements --------------------------------------------------------------------

def plugin_of(material):
    """The plugin name of a material (its model's, else its spec's ``type``, else the
    XML element's)."""
    model = models.model_of(material)
    if model is not None:
        return model.plugin
    spec = material.spec
    if "type" in spec:
        return str(spec["type"])
    import xml.etree.ElementTree as ET
    from ..materials import XML_KEY
    return str(ET.fromstring(spec[XML_KEY]).get("type"))


def code_path(material):
    """What selects a material's compiled code: its plugin and its string and boolean
    parameters (numbers, colours and the content of files, e.g. a measured table, are
    data to the same kernels)."""
    plugin = plugin_of(material)
    model = models.model_of(material)
    files = {q.name for q in model.parameters if q.kind == "file"} if model else set()
    switches = sorted((k, v) for k, v in models.params_of(material).items()
                      if isinstance(v, (str, bool)) and k not in files)
    return plugin + ("(" + ", ".join(f"{k}={v}" for k, v in switches) + ")" if switches else "")


#: In-process memo of :func:`converged` records (a study's parts in one worker share a
#: reference's renders).
_SHOTS = Memo(32)


def converged(scene, material, spp, res, seeds):
    """The converged render of ``material`` in two independent halves: ``{"image"}``
    (their mean), the noise constant ``c`` and its standard error ``c_se``, the
    ``half_spp`` and the halves' mean render ``seconds``, and ``halves_error`` (mean
    ΔE2000 of one half against the other).  Memoised in this process by the scene XML
    with the material and the settings (:func:`brdfkit.render.reference_key`)."""
    from ..render import reference_key
    key = (reference_key(scene, material, res, spp, seeds[0]), seeds[1])
    return _SHOTS.get(key, lambda: _converged_halves(scene, material, spp, res, seeds))


def _converged_halves(scene, material, spp, res, seeds):
    half = max(1, spp // 2)
    a, b = (render(scene, material, spp=half, res=res, seed=s, progress=False)
            for s in seeds)
    ia, ib = a.image.astype(np.float64), b.image.astype(np.float64)
    m = (ia + ib) / 2
    inside = None if a.mask is None else (a.mask > 0).astype(float)
    d = ((ia - ib) ** 2 / (m ** 2 + metrics.RELMSE_EPS)).mean(axis=-1) / 2
    rel, se = metrics.mean_stderr(d, inside)
    c = cost.noise_constant([half], [rel])
    c_se = half * se
    return {"image": m.astype(np.float32), "c": c, "c_se": c_se, "relmse": rel,
            "half_spp": half, "mask": a.mask,
            # the mean of two halves: variance (a - b)^2 / 4, a noise image (a - b) / 2
            "var": (ia - ib) ** 2 / 4, "noise": (ia - ib) / 2,
            "seconds": (a.seconds + b.seconds) / 2,
            "halves_error": metrics.delta_e2000_mean(a.image, b.image, a.mask)}


def time_code_paths(scene, chosen, res, repeats, min_seconds, seed):
    """Seconds per spp in ``scene`` of each code path in ``chosen`` (``{path:
    (material, estimate)}``, ``estimate`` the short converged renders' seconds per spp):
    :func:`brdfkit.studies.cost.seconds_per_spp_many`, ``repeats`` renders of at least
    ``min_seconds`` each, **interleaved** across the paths, so that a shared machine's
    changing load falls on every path alike and shows in the spread.
    Returns ``{path: {"seconds_per_spp", "spread", "spp", "seconds"} or an exception}``."""
    paths = list(chosen)
    jobs = [{"scene": scene, "material": chosen[p][0], "res": res, "integrator": None,
             "seed": seed + 101, "estimate": chosen[p][1]} for p in paths]
    return dict(zip(paths, cost.seconds_per_spp_many(jobs, min_seconds, repeats)))


# -- the study -----------------------------------------------------------------------

@dataclasses.dataclass
class Config(StudyConfig):
    """The selection's settings: ``references`` x ``scenes`` (``references`` is
    required; a report runs its own scenes where the table sets none)."""
    NAME = "select"
    LOBED = ("references",)
    references: Tuple[Material, ...] = ()
    scenes: Tuple[str, ...] = ("point",)
    tolerance: float = 2.0
    target: float = cost.DEFAULT_TARGET
    reference_spp: int = 256
    res: int = 32
    repeats: int = 2
    min_seconds: float = cost.MIN_SECONDS
    presets: bool = True
    seed: int = 0

    @classmethod
    def report_defaults(cls, materials, settings):
        """The report's references: its first physically based diffuse material and its
        first microfacet material (a physically based microfacet model without a
        diffuse base, by the registry), else its first material."""
        def first(test):
            return next((m for m in materials if test(models.model_of(m), m)), None)
        diffuse = first(lambda mod, m: mod is not None and mod.family == "physically based"
                        and mod.lobe == "diffuse")
        metal = first(lambda mod, m: models.is_microfacet(m))
        refs = tuple(m for m in (diffuse, metal) if m is not None)
        return {"references": refs or tuple(materials[:1])}

    def _check(self, p):
        if not self.references or not all(isinstance(r, Material) for r in self.references):
            raise ParameterError(p("references"), list(self.references),
                                 "a non-empty list of materials")
        if isinstance(self.scenes, str) or not self.scenes:
            raise ParameterError(p("scenes"), self.scenes, "a non-empty list of scene names "
                                 "(brdfkit scenes) or XML files")
        for s in self.scenes:
            check_scene(p, "scenes", s)
        check_number(p, "tolerance", self.tolerance, allowed="a finite mean ΔE2000 > 0")
        check_cost_settings(p, self)
        check_int(p, "reference_spp", self.reference_spp, 2, MAX_SPP)
        check_int(p, "res", self.res, *RES_RANGE)
        if not isinstance(self.presets, bool):
            raise ParameterError(p("presets"), self.presets, "true or false")
        check_int(p, "seed", self.seed, 0)


def check_cost_settings(p, config):
    """The cost's settings of a study config: ``target``, ``repeats``, ``min_seconds``."""
    check_number(p, "target", config.target, 0, 1, "a relMSE in (0, 1)")
    check_int(p, "repeats", config.repeats, 1)
    check_number(p, "min_seconds", config.min_seconds, allowed="a finite number of seconds > 0")


def _error_record(material, scene, exc):
    return {"material": material, "scene": scene, "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc()}


def _complexity(material):
    """The registry's complexity rank of ``material``'s model (3 for a model the
    registry does not know: never preferred as the simpler)."""
    m = models.model_of(material)
    return m.complexity if m is not None else 3


def _usable(rows, tolerance):
    """Rows within ``tolerance``, timed, and whose fit (if any) can stand for the
    reference: a fitted candidate that did not converge or left a parameter at a bound
    (``fit["why"]``) never qualifies."""
    return [r for r in rows if r["error"] <= tolerance and cost.finite_number(r["seconds"])
            and not (r.get("fit") or {}).get("why")]


def _spread(r):
    s = r.get("seconds_spread")
    return s if s is not None and math.isfinite(s) else 0.0


def _simplest(rows, tolerance):
    """The lowest-complexity row within ``tolerance`` (:attr:`Model.complexity`), ties
    in rank to the cheaper, ties in cost (within the larger spread) to the first in the
    candidate order; None if none qualifies."""
    ok = _usable(rows, tolerance)
    if not ok:
        return None
    rank = min(r["complexity"] for r in ok)
    same = [r for r in ok if r["complexity"] == rank]
    cheapest = min(same, key=lambda r: r["seconds"])
    tied = [r for r in same if r["seconds"] - cheapest["seconds"] <=
            max(_spread(r), _spread(cheapest))]
    return tied[0]


def _row_summary(r):
    return {"model": r["model"], "error": r["error"], "seconds": r["seconds"],
            "seconds_spread": r["seconds_spread"], "complexity": r["complexity"]}


def speedup(slow, fast):
    """(ratio, spread) of ``slow``'s seconds over ``fast``'s: the relative cost spreads
    of the two rows in quadrature."""
    ratio = slow["seconds"] / fast["seconds"]
    rel = math.hypot(_spread(slow) / slow["seconds"] if slow["seconds"] else 0,
                     _spread(fast) / fast["seconds"])
    return ratio, ratio * rel


def fastest_row(rows, tolerance, simplest):
    """The row within ``tolerance`` with the least time to the noise target, and its
    speed-up over ``simplest`` with the error bar of that ratio (the two cost spreads
    in quadrature); None if none qualifies.  A fastest row not faster than the simplest
    beyond that error bar is no claim: then the simplest is the fastest (speed-up exactly
    1), and ``faster_within_noise`` names the row that measured faster."""
    ok = _usable(rows, tolerance)
    if not ok:
        return None
    best = min(ok, key=lambda r: r["seconds"])
    out = _row_summary(best)
    if simplest is best:
        out.update(speedup_over_simplest=1.0, speedup_spread=0.0)   # one measurement
    elif simplest is not None and best["seconds"] > 0:
        ratio, spread = speedup(simplest, best)
        if ratio - 1 <= spread:                      # not significantly faster
            return {**_row_summary(simplest), "speedup_over_simplest": 1.0,
                    "speedup_spread": 0.0, "faster_within_noise": best["model"]}
        out.update(speedup_over_simplest=ratio, speedup_spread=spread)
    return out


def albedo_only(scene):
    """Whether ``scene`` shows only a material's directional albedo: every emitter a
    uniform environment (Mitsuba's ``constant``), as in the furnace, where any two
    BSDFs with one albedo look alike and a ranking says nothing about the lobe."""
    from .. import scenes as _scenes
    try:
        emitters = _scenes.load(scene, None).emitters()
    except Exception:           # the renders say why the scene does not load
        return False
    return bool(emitters) and all(str(e).startswith("ConstantBackgroundEmitter")
                                  for e in emitters)


def fill_cost(row, timing, target):
    """Fill ``row``'s cost from its noise constant and its code path's ``timing``: the
    time to error at ``target`` (at least one spp: a noiseless image, c = 0, needs one)
    and its spread."""
    sps, c, se = timing["seconds_per_spp"], row["noise_constant"], row["noise_constant_se"]
    if not cost.finite_number(c):
        c = 0.0 if row["noise_relmse"] == 0 else float("nan")
    seconds = cost.time_to_error(max(c, target), target, sps)
    # below the target one spp is enough whatever c is: then c's error does not count
    rel = (timing["spread"] / sps if sps > 0 and cost.finite_number(timing["spread"]) else 0.0) + \
        (se / c if c > target and cost.finite_number(se) else 0.0)
    row.update(seconds=seconds if cost.finite_number(seconds) else None,
               seconds_spread=seconds * rel if cost.finite_number(seconds) else None,
               seconds_per_spp=sps, seconds_per_spp_spread=timing["spread"],
               timing_spp=timing["spp"])


@flushing_denormals
def run(config):
    """The selection matrix (a :class:`Config`); see the module docstring for the data.
    A reference whose candidates cannot be made (a fit raises), or a candidate whose
    render raises, fails alone: listed in ``errors``."""
    config.check()
    for r in config.references:
        require_lobe("references", r)
    res, spp, seed = config.res, config.reference_spp, config.seed
    prepared, errors = [], []
    for ref in config.references:
        try:
            prepared.append((ref, *dedup(ref, candidates(ref, seed, config.presets))))
        except Exception as exc:
            errors.append(_error_record(ref.name, None, exc))
    matrix, timings = [], []
    for scene in config.scenes:
        flat = albedo_only(scene)
        shots, cells = {}, []                  # BSDF spec -> converged record
        for ref, kept, same_ref, refused in prepared:
            try:
                ref_shot = converged(scene, ref, spp, res, (seed + 7, seed + 8))
            except Exception as exc:
                errors.append(_error_record(ref.name, str(scene), exc))
                continue
            rows = []
            for material, same_as, exact in kept:
                key = material.key
                try:
                    if key not in shots:
                        shots[key] = converged(scene, material, spp, res,
                                               (seed + 11, seed + 12))
                except Exception as exc:
                    errors.append(_error_record(material.name, str(scene), exc))
                    continue
                shot = shots[key]
                err = metrics.denoised(shot["image"], ref_shot["image"], shot["var"],
                                       ref_shot["var"], shot["noise"], ref_shot["noise"],
                                       mask=ref_shot["mask"])
                rows.append({"model": material.name, "params": material.spec,
                             "error": err["delta_e2000_mean"],
                             "error_raw": err["delta_e2000_mean_raw"],
                             "error_noise": err["delta_e2000_noise"],
                             "seconds": None, "seconds_spread": None,
                             "seconds_per_spp": None, "seconds_per_spp_spread": None,
                             "timing_spp": None, "noise_constant": shot["c"],
                             "noise_constant_se": shot["c_se"], "noise_spp": shot["half_spp"],
                             "noise_relmse": shot["relmse"],
                             "code_path": code_path(material), "same_as": same_as,
                             "complexity": _complexity(material),
                             "exact": exact, "fit": getattr(material, "fit", None),
                             "_material": material, "_per": shot["seconds"] / shot["half_spp"]})
            cells.append({"reference": ref.name, "scene": str(scene),
                          "reference_bsdf": ref.spec,
                          "noise_floor": ref_shot["halves_error"] / math.sqrt(2),
                          "same_as_reference": same_ref, "not_loadable": refused,
                          "candidates": rows})
        chosen = {}                            # code path -> (a material, its estimate)
        for cell in cells:
            for row in cell["candidates"]:
                if row["error"] <= config.tolerance and row["code_path"] not in chosen:
                    chosen[row["code_path"]] = (row["_material"], row["_per"])
        timed = time_code_paths(scene, chosen, res, config.repeats, config.min_seconds, seed)
        for path, t in list(timed.items()):
            if isinstance(t, Exception):
                errors.append({"material": chosen[path][0].name, "scene": str(scene),
                               "error": f"{type(t).__name__}: {t}", "traceback": ""})
                del timed[path]
            else:
                timings.append({"scene": str(scene), "code_path": path,
                                "timed_with": chosen[path][0].name, **t})
        for cell in cells:
            for row in cell["candidates"]:
                if timed.get(row["code_path"]):
                    fill_cost(row, timed[row["code_path"]], config.target)
                del row["_material"], row["_per"]
            cell["simplest"] = _simplest(cell["candidates"], config.tolerance)
            cell["fastest"] = fastest_row(cell["candidates"], config.tolerance,
                                       cell["simplest"])
            cell["recommended"] = cell["simplest"]
            cell["albedo_only"] = flat
            matrix.append(cell)
    data = {"references": [r.name for r in config.references],
            "reference_bsdfs": [r.spec for r in config.references],
            "scenes": [str(s) for s in config.scenes], "tolerance": config.tolerance,
            "target": config.target, "res": res, "reference_spp": spp,
            "repeats": config.repeats, "min_seconds": config.min_seconds,
            "matrix": matrix, "timings": timings, "errors": errors}
    if len(config.references) == 1 and len(config.scenes) == 1:
        cell = matrix[0] if matrix else {"recommended": None, "candidates": []}
        data.update(scene=str(config.scenes[0]), reference=config.references[0].name,
                    reference_bsdf=config.references[0].spec,
                    recommended=cell["recommended"], candidates=cell["candidates"])
    return data


# -- figures and summary ---------------------------------------------------------------

MARKERS = "osD^vP*X<>hp"


def styles(data):
    """``{candidate name: (colour, marker)}``, one distinct pair per name in the data."""
    from .. import plots
    names = list(dict.fromkeys(r["model"] for c in data["matrix"] for r in c["candidates"]))
    cmap = plots.plt.get_cmap("tab20")
    return {n: (cmap((2 * k) % 20 + (k // 10) % 2), MARKERS[k % len(MARKERS)])
            for k, n in enumerate(names)}


def figures(data, out, prefix="select"):
    """One small-multiples figure: per cell (rows references, columns scenes) each
    candidate's cost (seconds to the noise target) against its error; the recommended
    one ringed; untimed candidates (beyond the tolerance) hollow at the right edge."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    from .. import plots
    cells = {(c["reference"], c["scene"]): c for c in data["matrix"]}
    refs = [r for r in data["references"] if any(k[0] == r for k in cells)]
    scenes = data["scenes"]
    if not refs:
        return {}
    style = styles(data)
    nr, nc = len(refs), len(scenes)
    errors = [r["error"] for c in data["matrix"] for r in c["candidates"]
              if r["error"] is not None and math.isfinite(r["error"]) and r["error"] > 0]
    ylim = (min(errors + [data["tolerance"]]) / 1.6, max(errors + [data["tolerance"]]) * 1.6)
    fig, axes = plots.plt.subplots(nr, nc, figsize=(0.6 + 1.85 * nc, 0.5 + 1.75 * nr),
                                   squeeze=False, sharey=True)
    handles = {}
    for i, ref in enumerate(refs):
        for j, scene in enumerate(scenes):
            ax = axes[i][j]
            cell = cells.get((ref, scene))
            ax.set_yscale("log")
            ax.set_xscale("log")
            ax.set_ylim(*ylim)
            ax.grid(True, which="major", lw=0.3, color="0.85")
            if i == 0:
                ax.set_title(os.path.basename(scene), fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{ref}\nmean ΔE2000", fontsize=7)
            if i == nr - 1:
                ax.set_xlabel("s to relMSE target", fontsize=6)
            if cell is None:
                ax.text(0.5, 0.5, "failed", transform=ax.transAxes, ha="center", fontsize=7)
                continue
            ax.axhline(data["tolerance"], color="C3", ls="--", lw=0.8)
            rec = cell["recommended"]
            edge = ax.get_yaxis_transform()
            xs = [r["seconds"] for r in cell["candidates"] if r["seconds"]]
            if xs:
                ax.set_xlim(min(xs) / 3, max(xs) * 3)
            for r in cell["candidates"]:
                colour, marker = style[r["model"]]
                err = max(r["error"], ylim[0])
                if r["seconds"]:
                    h, = ax.plot(r["seconds"], err, marker, color=colour, ms=4.5, ls="none",
                                 mec="k", mew=0.3)
                    if rec is not None and r["model"] == rec["model"]:
                        ax.plot(r["seconds"], err, "o", ms=10, mfc="none", mec="C3", mew=1.2)
                else:
                    h, = ax.plot(0.97, err, marker, color=colour, ms=4, ls="none", mfc="none",
                                 transform=edge)
                handles.setdefault(r["model"], h)
            ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 3.0)))
            ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.tick_params(which="both", labelsize=6)
    rows = math.ceil(len(handles) / 6)
    # the legend of the whole figure, held by an axes (placed in figure coordinates):
    # :func:`brdfkit.plots.save` then writes the figure from one draw, not two
    axes[0][0].legend(list(handles.values()), list(handles), loc="lower center",
                      bbox_to_anchor=(0, -0.15 / (0.5 + 1.75 * nr), 1, 1),
                      bbox_transform=fig.transFigure,
                      fontsize=6, ncol=min(6, len(handles)), frameon=False)
    fig.suptitle(f"cost against error: dashed, tolerance ΔE {data['tolerance']:g}; ringed, "
                 f"recommended; hollow at the right edge, beyond the tolerance and not timed "
                 f"(target relMSE {data['target']:g}, {data['res']}² pixels)", fontsize=7)
    fig.subplots_adjust(left=0.9 / (0.6 + 1.85 * nc), right=0.99, wspace=0.25, hspace=0.35,
                        bottom=(0.45 + 0.14 * rows) / (0.5 + 1.75 * nr + 0.14 * rows),
                        top=1 - 0.45 / (0.5 + 1.75 * nr))
    rel = f"{prefix}-cost-error.png"
    plots.save(fig, os.path.join(out, rel))
    return {"cost_error": rel}


def _seconds(row):
    """A row's seconds to the target, to the digits its spread supports ("-" when not
    timed; a NaN or inf shown as such)."""
    v = row.get("seconds")
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return pm(v, row.get("seconds_spread"))


def _choice_lines(cell):
    """The terminal's lines for one cell's choice: simplest (recommended), fastest."""
    rec, fast = cell.get("simplest"), cell.get("fastest")
    out = [f"recommended (simplest): {rec['model'] if rec else 'none within the tolerance'}"]
    if fast:
        ratio = fast.get("speedup_over_simplest")
        spread = fast.get("speedup_spread")
        out.append(f"fastest: {fast['model']}" + (
            f" ({pm(ratio, spread)}x the simplest's speed)"
            if ratio is not None and spread is not None else ""))
    if cell.get("albedo_only"):
        out.append("this scene shows only the directional albedo: the ranking says "
                   "nothing about the lobe")
    return out


def summary(data):
    """Lines for the terminal: the candidates of a single cell, or the matrix."""
    lines = []
    if "candidates" in data and len(data["matrix"]) <= 1:
        lines.append(f"{'candidate':<28}{'mean dE2000':>12}{'s to target':>18}")
        lines += [f"{r['model'][:27]:<28}{r['error']:>12.1f}{_seconds(r):>18}"
                  + (f"  fit not usable: {r['fit']['why']}" if (r.get("fit") or {}).get("why")
                     else "") for r in data["candidates"]]
        cell = data["matrix"][0] if data["matrix"] else {}
        lines += _choice_lines(cell)
    else:
        width = max([len(r) for r in data["references"]] + [9]) + 2
        lines.append(f"{'reference':<{width}}{'scene':<18}recommended (mean dE2000, s to "
                     f"relMSE {data['target']:g})")
        for c in data["matrix"]:
            rec = c["recommended"]
            fast = c.get("fastest") or {}
            what = (f"{rec['model']} ({rec['error']:.1f}, {_seconds(rec)} s)"
                    if rec else "none within the tolerance")
            if rec and fast and fast.get("model") != rec["model"]:
                what += f"; fastest {fast['model']}"
            if c.get("albedo_only"):
                what += " [albedo only]"
            lines.append(f"{c['reference'][:width - 1]:<{width}}"
                         f"{os.path.basename(c['scene'])[:17]:<18}{what}")
    for e in data.get("errors", []):
        lines.append(f"error: {e['material']}" + (f" in {e['scene']}" if e.get("scene") else "")
                     + f": {e['error']}")
    return lines
