"""Speed against accuracy: noise against time per material and sampling strategy, and
each approximate model's bias floor against its exact reference.

Strategies (names as printed and in JSON):

* ``lobe`` / ``cosine`` / ``uniform``: the plugins' own sampling, as each model's
  registry entry (:mod:`brdfkit.models`) maps them to its parameters (``lobe`` is
  Phong's and Blinn-Phong's ``mixture``, Lambert's and Oren-Nayar's ``cosine``),
  rendered with MIS (Mitsuba's ``direct`` integrator, one emitter and one BSDF
  sample);
* ``emitter``, ``bsdf``, ``mis``: the ``direct`` integrator with emitter samples
  only, BSDF samples only, or both (MIS), for any material.

**Converged image.**  Each material is rendered with its own sampling (``lobe`` for
the plugins, ``mis`` otherwise) in ``repeats`` independent parts of at least
``reference_spp / repeats`` spp each, more where a one-pass warm-up render says a
part would take under 1.4 x ``min_seconds`` (0.35 s at the default; rounded up to
whole passes, :func:`.cost.round_spp`; ``converged_spp`` in the series), part k of
every material before part k + 1; the converged image is their mean, and its own
noise v (the variance of that mean, per pixel) is the parts' sample variance /
``repeats``.

**Noise and cost.**  Each strategy is rendered at every ``spp``; its relMSE against
the material's converged image M has expectation c/s + mean(v / (M^2 + eps)), so the
reported ``relmse`` is the measured one less that measured term, and an unbiased
strategy shows ``slope`` -1 (the least-squares slope of log relMSE against log spp).
``noise_constant`` c is the geometric mean of relMSE x spp (:func:`.cost.noise_constant`;
``noise_constant_error`` its relative standard error).  ``seconds_per_spp`` is the
median of ``repeats`` renders of at least ``min_seconds`` (0.25 s) each,
``seconds_per_spp_spread`` the larger of half their range and their standard
deviation pooled over all the study's timings (:func:`.cost.pool_spreads`; Mitsuba's
render time, compilation excluded): the parts of the converged image where each took
that long, else renders timed in rounds across all series
(:func:`.cost.seconds_per_spp_many`: a change of the machine's load falls on all of
them alike).  **Time to error** = c / ``target``
x seconds per spp: the seconds to reach relMSE ``target`` at that noise
(``time_to_error_spread`` from the timing's spread).  A strategy whose relMSE does
not fall as 1/spp (slope above -0.5: biased against the converged image, as
BSDF-only sampling under a point light, which it can never hit) gets no time to
error and is not timed.  ``efficiency`` is 1/(c x seconds per spp), relMSE^-1 s^-1.
The few-millisecond render times of the spp points stay in ``seconds`` but are not
used.

**Bias.**  A material may have an exact reference (``references``: material name
-> Material; a reference not among ``materials`` is measured with its own
sampling).  Its **bias floor** B is the error of its converged image M against the
reference's R with both noises taken out: relMSE = mean[((M - R)^2 - v_M - v_R) /
(R^2 + eps)], the measured form of subtracting c_M/R_M + c_R/R_R
(``relmse_estimate``, can be below 0 within its noise; ``relmse`` = max(0, it);
``relmse_raw`` and ``relmse_noise`` the two terms; ``relmse_stderr`` the standard
error over pixels; ``resolved``: above 3 standard errors).  Mean ΔE2000 is not
additive: its floor is sqrt(max(0, ΔE^2 - ΔE_noise^2)) of the image means, ΔE_noise
the mean ΔE2000 of R against R plus a noise-only image of the variance of M - R
(made from the parts); an approximation, good when bias or noise dominates.
A candidate's total error against the exact model after t seconds is B + k/t
(``total_relmse`` at each spp point; k = its noise constant measured against R's
image, ``noise_constant_vs_reference``, x seconds per spp), the exact model's
k_exact/t (its best strategy).  ``crossover_seconds`` t* = (k_exact - k)/B
(:func:`.cost.crossover`) is when the exact model becomes the better buy: 0 when
k_exact <= k (it is at any time); none when B is not resolved.
``crossover_seconds_max`` is the latest t* with B at its estimate less 2 standard
errors, k less and k_exact more by 2 relative errors (noise constant and timing
spread in quadrature).  ``time_to_target_vs_reference`` is k/(target - B), none
when the floor is above the target.

**Pareto fronts** of (seconds = spp x seconds per spp, relMSE against the reference)
are per group: an exact reference with its candidates, or a material alone; points
of different references are never compared.

In a scene with a point light (``studio``, ``point``) BSDF-only sampling cannot hit
the light: its image lacks the key light and never converges to the MIS image.
The plugins' strategies all take emitter samples too, so the point light is sampled
alike in each: they differ in the ambient term only.
"""

import dataclasses
import math
import os
from typing import Dict, Optional, Tuple, Union

import numpy as np

from .. import metrics, models
from ..errors import ParameterError
from ..materials import Material
from ..render import MAX_SPP, PASS_SAMPLES, RES_RANGE, render
from . import cost
from .base import StudyConfig, check_int, check_number, check_scene, material_table, pm
from ..threads import flushing_denormals

#: ``{plugin: {strategy: {parameter: value}}}``: the plugins that take their own
#: sampling strategy, from the model registry (:mod:`brdfkit.models`).
PLUGIN_STRATEGIES = models.strategies()
INTEGRATORS = {"emitter": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
               "bsdf": {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1},
               "mis": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 1}}
ALL = ("lobe", "cosine", "uniform", "emitter", "bsdf", "mis")
DEFAULT_SPP = (4, 8, 16, 32, 64, 128)
#: The registry's lobe kinds for which the report also measures uniform sampling.
SHARP_LOBES = ("mirror-lobe", "half-vector", "microfacet")
#: A part of a converged image is sized (from a warm-up render) for this many times
#: ``min_seconds``, so that the parts take at least that long and time the material's
#: own strategy (0.35 s at the default 0.25 s).
PART_FACTOR = 1.4
#: A series converges as 1/spp when its fitted slope is below this.
SLOPE_LIMIT = -0.5
#: A bias floor is resolved when it exceeds this many standard errors.
BIAS_SIGMAS = 3.0
_EPS = metrics.RELMSE_EPS


def strategies_for(material, wanted=None):
    """The strategies that apply to ``material`` (plugin ones only for our plugins).

    Raises ParameterError for an unknown strategy name, and when none of ``wanted``
    applies to the material (the study would have nothing to measure for it)."""
    kind = material.kind if hasattr(material, "kind") else material.spec.get("type")
    names = list(wanted or ALL)
    if wanted:
        unknown = [s for s in wanted if s not in ALL]
        if unknown:
            raise ParameterError("--strategies", unknown[0], "names from " + ", ".join(ALL))
    own = PLUGIN_STRATEGIES.get(kind, {})
    names = [s for s in names if s in INTEGRATORS or s in own]
    if wanted is None:          # a strategy equal to a later one (Lambert's lobe = cosine)
        names = [s for i, s in enumerate(names) if s in INTEGRATORS or
                 all(own[s] != own.get(t) for t in names[i + 1:])]
    if not names:
        plugins = ", ".join(sorted(PLUGIN_STRATEGIES))
        raise ParameterError("--strategies", list(wanted or ()),
                             f"strategies that apply to {material.name} (a {kind}): "
                             f"lobe, cosine and uniform are the own sampling of the "
                             f"plugins {plugins}, so only {', '.join(INTEGRATORS)} apply "
                             f"to it")
    return names


def own_strategy(material):
    """The strategy of a material's converged image: ``lobe`` for the plugins that
    have their own sampling, ``mis`` otherwise."""
    return "lobe" if material.kind in PLUGIN_STRATEGIES else "mis"


def _variant(material, strategy):
    """(material, integrator dict or None) for a strategy."""
    if strategy in INTEGRATORS:
        return material, INTEGRATORS[strategy]
    for name, value in PLUGIN_STRATEGIES[material.kind][strategy].items():
        material = material.with_string(name, value)
    return material, INTEGRATORS["mis"]


def slope(spp, relmse):
    """Least-squares slope of log relMSE against log spp over the finite points (NaN
    with fewer than two)."""
    x = np.asarray(spp, float)
    y = np.asarray([np.nan if v is None else v for v in relmse], float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(np.maximum(y[ok], 1e-30)), 1)[0])


def pareto(points):
    """Indices of the points (seconds, error) no other point beats on both."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], np.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def group_points(series, group):
    """The (seconds, relMSE against the group's reference) points of a group
    (``{"reference", "series": [index], ...}``): ``[(seconds, relmse, series, point)]``;
    seconds are spp x the series' measured seconds per spp."""
    ref = group["reference"]
    pts = []
    for i in group["series"]:
        s = series[i]
        errs = s["relmse"] if s["material"] == ref else (s.get("total_relmse") or [])
        sps = s.get("seconds_per_spp")
        if not cost.finite_number(sps):
            continue
        for j, (n, e) in enumerate(zip(s["spp"], errs)):
            if cost.finite_number(e) and e > 0:
                pts.append((n * sps, e, i, j))
    return pts


def pareto_fronts(series, groups):
    """Per group (one exact reference with its candidates, or one material alone): the
    Pareto front of its (seconds, relMSE against the reference) points,
    ``[{"reference", "points": [{"series", "point", "seconds", "relmse"}]}]``.  Points of
    different references are never compared."""
    out = []
    for g in groups:
        pts = group_points(series, g)
        front = [{"series": pts[k][2], "point": pts[k][3], "seconds": pts[k][0],
                  "relmse": pts[k][1]} for k in pareto([(p[0], p[1]) for p in pts])]
        out.append({"reference": g["reference"], "points": front})
    return out


@dataclasses.dataclass
class Config(StudyConfig):
    """The convergence study's settings.  ``strategies``: None for every strategy that
    applies to each material, a list for every material, or ``{material name: list}``.
    ``references``: ``{material name: exact reference Material}`` (a reference that is
    not one of ``materials`` is measured with its own sampling; a material named as its
    own reference has none).  ``target``: the relMSE of the time to error.
    ``repeats``: timed renders per series (and parts of each converged image), each of
    at least ``min_seconds``."""
    NAME = "convergence"
    scene: str = "studio"
    materials: Tuple[Material, ...] = ()
    strategies: Optional[Union[Tuple[str, ...], Dict[str, Tuple[str, ...]]]] = None
    spp: Tuple[int, ...] = DEFAULT_SPP
    res: int = 64
    reference_spp: int = 4096
    target: float = cost.DEFAULT_TARGET
    references: Dict[str, Material] = dataclasses.field(default_factory=dict)
    repeats: int = 3
    min_seconds: float = cost.MIN_SECONDS
    seed: int = 0

    def wanted(self, material):
        """The strategies asked for ``material`` (None: all that apply)."""
        if isinstance(self.strategies, dict):
            return self.strategies.get(material.name)
        return self.strategies

    def measured(self):
        """Every material measured: ``materials``, then each reference not among them
        (by name), in order."""
        out = list(self.materials)
        names = {m.name for m in out}
        for ref in self.references.values():
            if ref.name not in names:
                out.append(ref)
                names.add(ref.name)
        return out

    def reference_of(self, material):
        """The name of ``material``'s exact reference, or None."""
        ref = self.references.get(material.name)
        return None if ref is None or ref.name == material.name else ref.name

    def strategies_of(self, material):
        """The strategies measured for ``material`` (a reference that is not one of
        ``materials`` and has no ``strategies`` entry: its own sampling only)."""
        if material.name not in {m.name for m in self.materials}:
            wanted = self.strategies.get(material.name) if isinstance(self.strategies, dict) \
                else None
            return strategies_for(material, wanted or (own_strategy(material),))
        return strategies_for(material, self.wanted(material))

    @classmethod
    def report_defaults(cls, materials, settings):
        """The report's: its materials, each (or each of the table's ``materials``) with
        its own sampling ('lobe' for the plugins, MIS otherwise) and uniform sampling
        where the plugin offers it for a lobe that is not diffuse (where the strategy
        matters), in ``studio``, at 8 to 128 spp against 3072 in 3 parts."""
        mats = settings.get("materials", tuple(materials))
        return {"materials": tuple(materials), "spp": (8, 16, 32, 64, 128),
                "reference_spp": 3072,
                "strategies": {m.name: _report_strategies(m) for m in mats}}

    def all_materials(self):
        return super().all_materials() + [r for r in self.references.values()
                                          if isinstance(r, Material)]

    def portable_settings(self, settings):
        out = super().portable_settings(settings)
        if "references" in settings:
            out["references"] = {k: material_table(v) for k, v in self.references.items()}
        return out

    def _check(self, p):
        check_scene(p, "scene", self.scene)
        if not self.materials:
            raise ParameterError(p("materials"), list(self.materials), "a non-empty list of "
                                 "materials")
        names = {m.name: m for m in self.materials}
        if not isinstance(self.references, dict):
            raise ParameterError(p("references"), self.references, "a table {material name "
                                 "= reference material}")
        for key, ref in self.references.items():
            if key not in names:
                raise ParameterError(f"{p('references')}.{key}", getattr(ref, "name", ref),
                                     "keyed by one of the study's material names: " +
                                     ", ".join(sorted(names)))
            if not isinstance(ref, Material):
                raise ParameterError(f"{p('references')}.{key}", ref, "a material")
            same = names.get(ref.name)
            if same is not None and same.spec != ref.spec:
                raise ParameterError(f"{p('references')}.{key}", ref.name,
                                     f"a material; {ref.name!r} is the name of one of the "
                                     f"study's materials with another BSDF (rename one)")
        measured = self.measured()
        if isinstance(self.strategies, dict):
            known = {m.name for m in measured}
            for key in self.strategies:
                if key not in known:
                    raise ParameterError(f"{p('strategies')}.{key}", self.strategies[key],
                                         "keyed by one of the study's material names: " +
                                         ", ".join(sorted(known)))
        for m in measured:
            try:
                self.strategies_of(m)
            except ParameterError as exc:
                raise ParameterError(p("strategies"), exc.value, exc.allowed) from None
        if not self.spp:
            raise ParameterError(p("spp"), list(self.spp), "a non-empty list of integers")
        for s in self.spp:
            check_int(p, "spp", s, 1, MAX_SPP)
        check_int(p, "res", self.res, *RES_RANGE)
        check_int(p, "reference_spp", self.reference_spp, 2, MAX_SPP)
        if isinstance(self.target, bool) or not isinstance(self.target, (int, float)) or \
                not 0 < self.target < 1:
            raise ParameterError(p("target"), self.target, "a relMSE in (0, 1)")
        check_int(p, "repeats", self.repeats, 2, 64)
        check_number(p, "min_seconds", self.min_seconds,
                     allowed="a finite number of seconds > 0")
        check_int(p, "seed", self.seed, 0)


def _report_strategies(m):
    if m.kind not in PLUGIN_STRATEGIES:
        return ("mis",)
    model = models.model_of(m)
    sharp = model is not None and model.lobe in SHARP_LOBES
    return ("lobe", "uniform") if sharp and "uniform" in PLUGIN_STRATEGIES[m.kind] \
        else ("lobe",)


def _wmse(test, ref, norm, mask=None):
    """mean((test - ref)^2 / (norm^2 + eps)): relMSE with another image's normalisation,
    over the pixels of ``mask`` (where the material is seen)."""
    return _over(((test - ref) ** 2 / (norm ** 2 + _EPS)), mask)


def _over(per_channel, mask):
    """The mean over channels and the pixels of ``mask`` (each by its share)."""
    x = np.asarray(per_channel, np.float64)
    return metrics.mean(x.mean(axis=-1), metrics.weights(mask, x.shape))


def _converged(c, measured, failed):
    """``{name: converged}`` for each material: the mean of ``repeats`` parts (rendered
    in rounds, part k of every material, then part k + 1, so that they double as
    interleaved timings), its per-pixel variance of the mean, a noise-only
    realisation of that variance, and the parts' timing."""
    base = cost.round_spp(math.ceil(c.reference_spp / c.repeats), c.res)
    one_pass = max(1, PASS_SAMPLES // (c.res * c.res))
    runs = {m.name: [] for m in measured}
    part = {}
    for i, m in enumerate(measured):    # warm-up: compiles, and sizes the parts
        mat, integ = _variant(m, own_strategy(m))
        try:
            r = render(c.scene, mat, spp=one_pass, res=c.res, seed=c.seed + (1 << 21) + 64 * i
                       + 63, progress=False, integrator=integ)
        except Exception as exc:
            failed[m.name] = exc
            continue
        per = max(r.seconds, 1e-6) / one_pass
        wanted = math.ceil(PART_FACTOR * c.min_seconds / per)
        part[m.name] = max(base, cost.round_spp(wanted, c.res))
    for k in range(c.repeats):
        for i, m in enumerate(measured):
            if m.name in failed:
                continue
            mat, integ = _variant(m, own_strategy(m))
            try:
                runs[m.name].append(render(c.scene, mat, spp=part[m.name], res=c.res,
                                           seed=c.seed + (1 << 21) + 64 * i + k,
                                           progress=False, integrator=integ))
            except Exception as exc:
                failed[m.name] = exc
    out = {}
    for m in measured:
        if m.name in failed:
            continue
        parts = np.stack([r.image.astype(np.float64) for r in runs[m.name]])
        k = len(parts)
        out[m.name] = {"image": parts.mean(0), "var": parts.var(0, ddof=1) / k,
                       "noise": (parts[0] - parts[1]) / math.sqrt(2 * k),
                       "mask": runs[m.name][0].mask,
                       "spp": part[m.name] * k,
                       "timing": cost.timing(runs[m.name]), "strategy": own_strategy(m)}
    return out


def _bias(mc, rc):
    """The bias floor of the converged ``mc`` against the converged ``rc`` (module
    docstring), over the pixels where the material is seen:
    :func:`brdfkit.metrics.denoised`."""
    d = metrics.denoised(mc["image"], rc["image"], mc["var"], rc["var"], mc["noise"],
                         rc["noise"], mask=mc.get("mask"))
    b, stderr = d["relmse_estimate"], d["relmse_stderr"]
    return {"relmse": d["relmse"], "relmse_estimate": b, "relmse_raw": d["relmse_raw"],
            "relmse_noise": d["relmse_noise"], "relmse_stderr": stderr,
            "resolved": bool(b > BIAS_SIGMAS * stderr),
            "delta_e_mean": d["delta_e2000_mean"],
            "delta_e_raw": d["delta_e2000_mean_raw"], "delta_e_noise": d["delta_e2000_noise"]}


@flushing_denormals
def run(config):
    """The convergence study (a :class:`Config`); returns ``{"scene", "res",
    "reference_spp", "target", "repeats", "series": [...], "groups": [...], "pareto":
    [...], "errors": [...]}``.  A material whose renders raise fails alone: it is listed
    in ``errors`` (material, error, traceback) and the others are measured (its
    candidates lose their bias floor)."""
    import traceback
    c = config.check()                  # bad strategy names fail before any work
    measured = c.measured()
    failed = {}                         # name -> exception (with its traceback)

    def guard(m, fn, *args):
        try:
            return fn(*args)
        except Exception as exc:
            failed[m.name] = exc
            return []

    conv = _converged(c, measured, failed)
    series = []
    for i, m in enumerate(measured):
        if m.name in conv and m.name not in failed:
            series += guard(m, _series, c, m, i, conv)
    jobs = [s.pop("_timing_job") for s in series if "_timing_job" in s]
    timings = cost.seconds_per_spp_many(jobs, min_seconds=c.min_seconds, repeats=c.repeats,
                                        pool=False)
    for job, t in zip(jobs, timings):
        if isinstance(t, BaseException):
            failed.setdefault(job["material_name"], t)
        else:
            job["series"]["_timing"] = t
    series = [s for s in series if s["material"] not in failed]
    # every timing of the study (the converged images' parts and the timed renders)
    # shares one pooled scatter, each once
    cost.pool_spreads(list({id(t): t for t in (s.get("_timing") for s in series)
                            if isinstance(t, dict)}.values()))
    for s in series:
        _finish(c, s, s.pop("_timing"))
    groups = _groups(c, measured, series)
    errors = [{"material": name, "error": f"{type(exc).__name__}: {exc}",
               "traceback": "".join(traceback.format_exception(exc))}
              for name, exc in failed.items()]
    return {"scene": str(c.scene), "res": c.res, "reference_spp": c.reference_spp,
            "target": c.target, "repeats": c.repeats, "min_seconds": c.min_seconds,
            "series": series, "groups": groups, "pareto": pareto_fronts(series, groups),
            "errors": errors}


def _series(c, m, index, conv):
    """The series of ``m``: errors at every spp, against its own converged image and
    its reference's; timing taken from the converged parts or left as a job."""
    own = conv[m.name]
    ref_name = c.reference_of(m)
    rc = conv.get(ref_name) if ref_name else None
    bias = _bias(own, rc) if rc is not None else None
    out = []
    for k, strategy in enumerate(c.strategies_of(m)):
        mat, integ = _variant(m, strategy)
        rows = {"spp": [], "seconds": [], "relmse": [], "delta_e_mean": []}
        total, vs_ref = [], []
        for s in c.spp:
            r = render(c.scene, mat, spp=s, res=c.res, seed=c.seed + s, progress=False,
                       integrator=integ)
            img = r.image.astype(np.float64)
            rows["spp"].append(s)
            rows["seconds"].append(r.seconds)
            mask = own.get("mask")
            rows["relmse"].append(_wmse(img, own["image"], own["image"], mask) -
                                  _over(own["var"] / (own["image"] ** 2 + _EPS), mask))
            rows["delta_e_mean"].append(metrics.delta_e2000_mean(img, own["image"], mask))
            if rc is not None:
                rimg = rc["image"]
                total.append(_wmse(img, rimg, rimg, mask) -
                             _over(rc["var"] / (rimg ** 2 + _EPS), mask))
                vs_ref.append(_wmse(img, own["image"], rimg, mask) -
                              _over(own["var"] / (rimg ** 2 + _EPS), mask))
        rec = {"material": m.name, "strategy": strategy, **rows,
               "converged_spp": own["spp"], "reference": ref_name,
               "bias_floor": bias, "total_relmse": None,
               "noise_constant_vs_reference": None}
        if rc is not None:
            c_ref = cost.noise_constant(rows["spp"], vs_ref)
            rec["total_relmse"] = total
            rec["noise_constant_vs_reference"] = c_ref if cost.finite_number(c_ref) else None
        if not slope(rows["spp"], rows["relmse"]) < SLOPE_LIMIT:
            rec["_timing"] = None               # never reaches a target: not timed
        elif strategy == own["strategy"] and \
                min(own["timing"]["seconds"]) >= c.min_seconds:
            rec["_timing"] = own["timing"]      # the converged image's parts were long enough
        else:
            rec["_timing_job"] = {"scene": c.scene, "material": mat, "res": c.res,
                                  "integrator": integ, "material_name": m.name,
                                  "seed": c.seed + (1 << 22) + 64 * (8 * index + k),
                                  "estimate": own["timing"]["seconds_per_spp"], "series": rec}
        out.append(rec)
    return out


def _finish(c, rec, t):
    """A series' cost figures from its timing ``t``."""
    sl = slope(rec["spp"], rec["relmse"])
    noise_c = cost.noise_constant(rec["spp"], rec["relmse"])
    c_err = cost.noise_constant_error(rec["spp"], rec["relmse"])
    sps = t["seconds_per_spp"] if t else None
    converges = bool(t and sl < SLOPE_LIMIT and cost.finite_number(noise_c) and noise_c > 0)
    tte = cost.time_to_error(noise_c, c.target, sps) if converges else None
    rec.update({
        "slope": sl, "noise_constant": noise_c if cost.finite_number(noise_c) else None,
        "noise_constant_error": c_err if cost.finite_number(c_err) else None,
        "converges": converges, "seconds_per_spp": sps,
        "seconds_per_spp_spread": t["spread"] if t else None,
        "timing": {"spp": t["spp"], "seconds": t["seconds"], "repeats": t["repeats"],
                   "pooled_relative_sd": t.get("pooled_relative_sd"),
                   "pooled_dof": t.get("pooled_dof")} if t else None,
        "target": c.target, "time_to_error": tte,
        "time_to_error_spread": tte * t["spread"] / sps if tte is not None else None,
        "efficiency": 1 / (noise_c * sps) if converges else None,
        "crossover_seconds": None, "crossover_seconds_max": None,
        "time_to_target_vs_reference": None})


def _groups(c, measured, series):
    """The groups of series compared with each other: each exact reference with its
    candidates, then each material that is neither alone.  Fills each candidate's
    ``crossover_seconds`` and ``time_to_target_vs_reference``."""
    refs = {}
    for m in measured:
        r = c.reference_of(m)
        if r is not None:
            refs.setdefault(r, []).append(m.name)
    names = [m.name for m in measured]
    groups = []
    for name in names:
        if name in refs:
            groups.append({"reference": name, "exact": True, "candidates": refs[name]})
        elif not any(name in v for v in refs.values()):
            groups.append({"reference": name, "exact": False, "candidates": []})
    for g in groups:
        members = {g["reference"], *g["candidates"]}
        g["series"] = [i for i, s in enumerate(series) if s["material"] in members]
        own = [series[i] for i in g["series"] if series[i]["material"] == g["reference"]
               and series[i]["converges"]]
        best = min(own, key=lambda s: s["noise_constant"] * s["seconds_per_spp"]) \
            if own else None
        g["exact_strategy"] = best["strategy"] if best else None
        g["k_exact"] = best["noise_constant"] * best["seconds_per_spp"] if best else None
        g["k_exact_error"] = _k_error(best) if best else None
        for i in g["series"]:
            s = series[i]
            if s["material"] == g["reference"]:
                continue
            b, cr = s["bias_floor"], s["noise_constant_vs_reference"]
            if b is None or not cost.finite_number(cr) or not s["converges"]:
                continue
            k = cr * s["seconds_per_spp"]
            s["k"] = k
            if b["relmse"] < c.target:
                s["time_to_target_vs_reference"] = k / (c.target - b["relmse"])
            if g["k_exact"] is None:
                continue
            ke, dk, de = g["k_exact"], _k_error(s), g["k_exact_error"]
            if b["resolved"] or ke <= k:
                t = cost.crossover(b["relmse"] if b["resolved"] else 0.0, k, ke)
                s["crossover_seconds"] = t if math.isfinite(t) else None
            low_b = b["relmse_estimate"] - 2 * b["relmse_stderr"]
            if low_b > 0:
                t = cost.crossover(low_b, k * max(1 - 2 * dk, 0.0), ke * (1 + 2 * de))
                s["crossover_seconds_max"] = t if math.isfinite(t) else None
    return groups


def _k_error(s):
    """Relative error of k = c x seconds per spp: the noise constant's relative
    standard error and the timing's relative half-range, in quadrature."""
    ce = s.get("noise_constant_error") or 0.0
    return math.hypot(ce, s["seconds_per_spp_spread"] / s["seconds_per_spp"])


# -- figures -----------------------------------------------------------------------

#: Colours per material (Okabe-Ito, then more), markers and line styles per strategy.
COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
           "#8C564B", "#7F7F7F", "#BCBD22", "#9467BD", "#17BECF")
MARKERS = {"lobe": "o", "cosine": "s", "uniform": "^", "emitter": "D", "bsdf": "v",
           "mis": "P"}
LINES = {"lobe": "-", "cosine": "--", "uniform": ":", "emitter": "-.", "bsdf": (0, (1, 1)),
         "mis": "-"}


def styles(data):
    """``{series index: colour}``: a colour of its own per series (model and strategy;
    they cycle past 12, where the strategy's marker still tells them apart)."""
    return {i: COLOURS[i % len(COLOURS)] for i in range(len(data["series"]))}


def _tick_label(v, plain=True):
    """A log axis' tick label: plain (0.002, 0.5, 20) where ``plain``, else 10^k or
    m x 10^k."""
    if v <= 0:
        return ""
    if plain:
        return f"{v:g}"
    e = math.floor(math.log10(v) + 1e-9)
    m = round(v / 10 ** e)
    return f"$10^{{{e}}}$" if m == 1 else f"${m}\\times10^{{{e}}}$"


def _log_axes(ax, lo, hi, axis):
    """Log ``axis`` ('x' or 'y') from ``lo`` to ``hi``: labelled major ticks at 1, 2, 5
    x 10^k over at most 3 decades, else at powers of ten (at most 8 labels), minor
    ticks unlabelled; so labels never crowd."""
    from matplotlib import ticker
    lo, hi = float(lo), float(hi)
    if not (lo > 0 and hi > lo):
        lo, hi = (lo, lo * 10) if lo > 0 else (1e-3, 1.0)
    (ax.set_xlim if axis == "x" else ax.set_ylim)(lo, hi)
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    subs = (1, 2, 5) if b - a <= 3 else (1,)
    step = 1 if b - a <= 7 else math.ceil((b - a) / 7)
    ticks = [m * 10.0 ** e for e in range(a, b + 1, step) for m in subs]
    ticks = [t for t in ticks if lo <= t <= hi]
    target = ax.xaxis if axis == "x" else ax.yaxis
    target.set_major_locator(ticker.FixedLocator(ticks))
    plain = lo >= 1e-3 and hi <= 1e4              # one style per axis
    target.set_major_formatter(ticker.FuncFormatter(lambda v, _: _tick_label(v, plain)))
    target.set_minor_locator(ticker.LogLocator(base=10, subs=np.arange(2, 10) * 1.0,
                                               numticks=100))
    target.set_minor_formatter(ticker.NullFormatter())


def _panel(ax, data, g, colours):
    series = data["series"]
    target = data.get("target", cost.DEFAULT_TARGET)
    pts = group_points(series, g)
    if not pts:
        ax.text(0.5, 0.5, "no finite points", transform=ax.transAxes, ha="center")
        return 0
    ts = [p[0] for p in pts]
    t_lo, t_hi = min(ts) / 2, max(ts) * 3
    for i in g["series"]:                # show the crossovers and where floors flatten
        s = series[i]
        extra = [s.get("crossover_seconds"), s.get("crossover_seconds_max")]
        b = s.get("bias_floor") or {}
        if cost.finite_number(s.get("k")) and b.get("resolved") and b["relmse"] > 0:
            extra.append(3 * s["k"] / b["relmse"])          # noise a third of the floor
        t_hi = max([t_hi] + [2 * t for t in extra if cost.finite_number(t) and t > 0])
        t_lo = min([t_lo] + [t / 2 for t in extra[:2] if cost.finite_number(t) and t > 0])
    t_hi = min(t_hi, max(ts) * 1e4)
    tt = np.geomspace(t_lo, t_hi, 100)
    es = [p[1] for p in pts] + [target]
    ref = g["reference"]
    notes = {}                          # material -> strategies with t* = 0
    for i in g["series"]:
        s = series[i]
        col, mk, ls = colours[i], MARKERS.get(s["strategy"], "o"), \
            LINES.get(s["strategy"], "-")
        mine = [(p[0], p[1]) for p in pts if p[2] == i]
        exact = s["material"] == ref
        b = s.get("bias_floor") or {}
        label = f"{s['material']} / {s['strategy']}"
        if exact and g["exact"]:
            label += " (exact)"
        elif b:
            label += f", floor {b['relmse']:.2g}"
        if mine:
            ax.plot([p[0] for p in mine], [p[1] for p in mine], ls="none", marker=mk, ms=6,
                    color=col, mfc=col if exact else "white", mew=1.3, label=label, zorder=3)
        cr = s.get("noise_constant") if exact else s.get("noise_constant_vs_reference")
        if s.get("converges") and cost.finite_number(cr):
            k = cr * s["seconds_per_spp"]
            bias = 0.0 if exact else b.get("relmse", 0.0)
            model = cost.error_at_time(tt, bias, k)
            ax.plot(tt, model, ls=ls, color=col, lw=1.2, alpha=0.85, zorder=2)
            es += [float(model.min()), float(model.max())]
            if bias > 0:
                ax.axhline(bias, color=col, lw=0.8, ls=(0, (2, 3)), alpha=0.7, zorder=1)
        t, t_max = s.get("crossover_seconds"), s.get("crossover_seconds_max")
        if cost.finite_number(t) and g.get("k_exact") is not None:
            who = f"{s['material']} / {s['strategy']}"
            bound = f" (t* ≤ {t_max:.2g} s)" if cost.finite_number(t_max) and t_max > t else ""
            if t > 0:
                e = g["k_exact"] / t
                ax.axvline(t, color=col, lw=0.9, ls="--", alpha=0.8, zorder=1)
                bound = f" (≤ {t_max:.2g})" if bound else ""
                ax.plot([t], [e], marker="*", ms=12, color=col, mec="black", mew=0.6,
                        ls="none", zorder=4, label=f"t* = {t:.2g} s{bound} vs {who}")
            else:
                notes.setdefault(s["material"], []).append(s["strategy"] + bound)
    front = next((f["points"] for f in data.get("pareto", []) if f["reference"] == ref), [])
    if len(front) > 1:
        ax.plot([p["seconds"] for p in front], [p["relmse"] for p in front], color="black",
                lw=4, alpha=0.15, zorder=0, solid_capstyle="round", label="Pareto front")
    ax.axhline(target, color="#444444", lw=0.8, ls="-.", zorder=1,
               label=f"target relMSE {target:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    es = [e for e in es if cost.finite_number(e) and e > 0]
    _log_axes(ax, t_lo, t_hi, "x")
    _log_axes(ax, min(es) / 1.5, max(es) * 1.5, "y")
    ax.grid(True, which="major", lw=0.4, alpha=0.5)
    ax.set_xlabel("seconds (spp x measured seconds per spp)", fontsize=10)
    ax.set_ylabel(f"relMSE against {ref}" + (" (exact)" if g["exact"] else ""), fontsize=10)
    ax.tick_params(labelsize=10)
    title = (f"{', '.join(g['candidates'])} against {ref}" if g["exact"]
             else f"{ref}: noise only (no exact reference)")
    ax.set_title(title, fontsize=11)
    for mat, strategies in notes.items():   # t* = 0: no point to mark; said in the legend
        ax.plot([], [], ls="none", marker="", label=f"t* = 0 vs {mat} / "
                f"{', '.join(strategies)}")
    ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
              frameon=False, title=f"t*: after it {ref} is the better buy" if g["exact"]
              else None, title_fontsize=9)
    return 0


def _time_chart(data, colours, out, rel):
    from .. import plots
    series = data["series"]
    order, breaks = [], []
    for g in data["groups"]:
        new = [i for i in g["series"] if i not in order]
        if new and order:
            breaks.append(len(order))
        order += new
    order += [i for i in range(len(series)) if i not in order]
    n = len(order)
    fig, ax = plots.plt.subplots(figsize=(10, 0.45 * n + 1.8))
    fig.nonfinite = 0
    vals = []
    for row, i in enumerate(order):
        s = series[i]
        y = n - 1 - row
        col, mk = colours[i], MARKERS.get(s["strategy"], "o")
        tte, tv = s.get("time_to_error"), s.get("time_to_target_vs_reference")
        if cost.finite_number(tte):
            err = s.get("time_to_error_spread") or 0.0
            ax.errorbar([tte], [y], xerr=[[min(err, tte * 0.99)], [err]], marker=mk, ms=7,
                        color=col, ls="none", capsize=3, zorder=3)
            vals.append(tte)
        if cost.finite_number(tv):
            ax.plot([tv], [y], marker=mk, ms=8, mfc="white", mec=col, mew=1.5, ls="none",
                    zorder=3)
            if cost.finite_number(tte):
                ax.plot([tte, tv], [y, y], color=col, lw=0.8, alpha=0.6, zorder=2)
            vals.append(tv)
    lo, hi = (min(vals), max(vals)) if vals else (1e-3, 1.0)
    _log_axes(ax, lo / 1.6, hi * 1.6, "x")
    x_right = ax.get_xlim()[1]
    for row, i in enumerate(order):
        s = series[i]
        y = n - 1 - row
        note = []
        if not cost.finite_number(s.get("time_to_error")):
            note.append(f"no 1/spp convergence (slope {s['slope']:.2f})")
        b = s.get("bias_floor")
        if b and b["relmse"] >= data["target"]:
            note.append(f"floor {b['relmse']:.2g} > target against {s['reference']}")
        if note:
            ax.text(x_right, y, "  " + "; ".join(note), va="center", ha="left", fontsize=9,
                    color="#b00000", clip_on=False)
    for row in breaks:                  # between groups (one reference each)
        ax.axhline(n - row - 0.5, color="#999999", lw=0.6)
    ax.set_yticks(range(n))
    ax.set_yticklabels([f"{series[i]['material']} / {series[i]['strategy']}"
                        for i in reversed(order)], fontsize=10)
    ax.set_ylim(-0.7, n - 0.3)
    ax.grid(True, axis="x", which="major", lw=0.4, alpha=0.5)
    ax.tick_params(axis="x", labelsize=10)
    ax.set_xlabel(f"seconds to relMSE {data['target']:g} (filled: noise against its own "
                  f"converged image; hollow: total error against its exact reference)",
                  fontsize=9.5)
    ax.set_title(f"time to error in {os.path.basename(data['scene'])} at "
                 f"{data.get('res', '?')}\u00b2 (bars: timing spread)", fontsize=11)
    plots.save(fig, os.path.join(out, rel))


def figures(data, out, prefix="convergence"):
    """``error_time``: per group, relMSE against the group's reference against seconds
    (measured points, model curves B + k/t, floors, crossovers, Pareto front);
    ``time_to_error``: each series' seconds to the target."""
    from .. import plots
    colours = styles(data)
    groups = data.get("groups") or []
    files = {}
    if groups:
        cols = 2 if len(groups) > 1 else 1
        rows = math.ceil(len(groups) / cols)
        entries = max(2 * len(g["series"]) + 2 for g in groups)   # legend lines, at most
        height = 4.6 + 0.2 * math.ceil(entries / 2)
        fig, axes = plots.plt.subplots(rows, cols, figsize=(7.6 * cols, height * rows),
                                       squeeze=False, layout="constrained")
        fig.nonfinite = 0
        for ax, g in zip(axes.ravel(), groups):
            _panel(ax, data, g, colours)
        for ax in axes.ravel()[len(groups):]:
            ax.set_visible(False)
        fig.suptitle(f"error against time in {os.path.basename(data['scene'])}: each panel "
                     f"one reference (filled markers: the exact model, hollow: "
                     f"candidates; lines: B + k/t)", fontsize=12)
        rel = f"{prefix}-error-time.png"
        plots.save(fig, os.path.join(out, rel))
        files["error_time"] = rel
    if data["series"]:
        rel = f"{prefix}-time-to-error.png"
        _time_chart(data, colours, out, rel)
        files["time_to_error"] = rel
    return files


def summary(data):
    """Lines for the terminal."""
    def g(x, fmt=None):          # measured values to two digits (their errors: ~5-15 %)
        if not cost.finite_number(x):
            return "-"
        return pm(x, None) if fmt is None else format(x, fmt)
    lines = [f"{'material':<22}{'strategy':<9}{'slope':>6}{'s/spp':>10}{'t(target)':>11}"
             f"{'reference':>16}{'floor':>9}{'ΔE':>6}{'t*':>9}"]
    for s in data["series"]:
        b = s.get("bias_floor") or {}
        lines.append(f"{s['material'][:21]:<22}{s['strategy']:<9}{g(s['slope'], '.2f'):>6}"
                     f"{g(s['seconds_per_spp']):>10}{g(s['time_to_error']):>11}"
                     f"{(s.get('reference') or '')[:15]:>16}{g(b.get('relmse')):>9}"
                     f"{g(b.get('delta_e_mean'), '.1f'):>6}"
                     f"{g(s.get('crossover_seconds')):>9}")
    lines.append(f"t(target): seconds to relMSE {data.get('target', cost.DEFAULT_TARGET):g}; "
                 f"floor: relMSE bias against the reference; t*: seconds after which the "
                 f"reference is the better buy")
    return lines + [f"{e['material'][:21]:<22}error: {e['error']}"
                    for e in data.get("errors", [])]
