"""Speed against accuracy: error against a converged reference as a function of
spp and of wall time, per material and sampling strategy.

Strategies (names as printed and in JSON):

* ``lobe`` / ``cosine`` / ``uniform``: the plugins' own sampling, as each model's
  registry entry (:mod:`brdfkit.models`) maps them to its parameters (``lobe`` is
  Phong's and Blinn-Phong's ``mixture``, Lambert's and Oren-Nayar's ``cosine``),
  rendered with MIS;
* ``emitter``, ``bsdf``, ``mis``: Mitsuba's ``direct`` integrator with emitter
  samples only, BSDF samples only, or both (MIS), for any material.

The error is relMSE (and mean ΔE2000) against a reference of the same material
rendered with MIS at ``reference_spp``.  The reference has noise of its own:
E[relMSE] = c (1/s + 1/R) for s test and R reference spp, so the reported
relMSE is the measured one times 1/(1 + s/R), the test image's own error.  For
an unbiased strategy relMSE falls as spp^-1: the reported ``slope`` is the
least-squares slope of log relMSE against log spp.  Efficiency is
1/(relMSE x seconds); the Pareto front is over all (seconds, relMSE) points.
BSDF-only sampling cannot hit a delta light (point, spot, directional): use the
``ambient`` or ``furnace`` scene to compare it.
"""

import dataclasses
import os
from typing import Dict, Optional, Tuple, Union

import numpy as np

from .. import metrics, models
from ..errors import ParameterError
from ..materials import Material
from ..render import MAX_SPP, RES_RANGE, render
from .base import StudyConfig, check_int, check_scene

#: ``{plugin: {strategy: {parameter: value}}}``: the plugins that take their own
#: sampling strategy, from the model registry (:mod:`brdfkit.models`).
PLUGIN_STRATEGIES = models.strategies()
INTEGRATORS = {"emitter": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
               "bsdf": {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1},
               "mis": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 1}}
ALL = ("lobe", "cosine", "uniform", "emitter", "bsdf", "mis")
DEFAULT_SPP = (4, 8, 16, 32, 64, 128)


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


def pareto_front(series):
    """The Pareto front over every (seconds, relMSE) point of every series."""
    pts = [(t, e, i, j) for i, s in enumerate(series)
           for j, (t, e) in enumerate(zip(s["seconds"], s["relmse"]))
           if t is not None and e is not None and np.isfinite(t) and np.isfinite(e)]
    return [{"series": pts[k][2], "point": pts[k][3], "seconds": pts[k][0], "relmse": pts[k][1]}
            for k in pareto([(p[0], p[1]) for p in pts])]


@dataclasses.dataclass
class Config(StudyConfig):
    """The convergence study's settings.  ``strategies``: None for every strategy that
    applies to each material, a list for every material, or ``{material name: list}``."""
    NAME = "convergence"
    scene: str = "ambient"
    materials: Tuple[Material, ...] = ()
    strategies: Optional[Union[Tuple[str, ...], Dict[str, Tuple[str, ...]]]] = None
    spp: Tuple[int, ...] = DEFAULT_SPP
    res: int = 64
    reference_spp: int = 4096
    seed: int = 0

    def wanted(self, material):
        """The strategies asked for ``material`` (None: all that apply)."""
        if isinstance(self.strategies, dict):
            return self.strategies.get(material.name)
        return self.strategies

    @classmethod
    def report_defaults(cls, materials, settings):
        """The report's: its materials, each (or each of the table's ``materials``) with
        its own sampling ('lobe' for the plugins, MIS otherwise) and uniform sampling
        where the plugin offers it, in ``ambient``, at 8 to 128 spp against 2048."""
        mats = settings.get("materials", tuple(materials))
        return {"materials": tuple(materials), "spp": (8, 16, 32, 64, 128),
                "reference_spp": 2048,
                "strategies": {m.name: ("lobe", "uniform") if m.kind in PLUGIN_STRATEGIES
                               else ("mis",) for m in mats}}

    def _check(self, p):
        check_scene(p, "scene", self.scene)
        if not self.materials:
            raise ParameterError(p("materials"), list(self.materials), "a non-empty list of "
                                 "materials")
        if isinstance(self.strategies, dict):
            names = {m.name for m in self.materials}
            for key in self.strategies:
                if key not in names:
                    raise ParameterError(f"{p('strategies')}.{key}", self.strategies[key],
                                         "keyed by one of the study's material names: " +
                                         ", ".join(sorted(names)))
        for m in self.materials:
            try:
                strategies_for(m, self.wanted(m))
            except ParameterError as exc:
                raise ParameterError(p("strategies"), exc.value, exc.allowed) from None
        if not self.spp:
            raise ParameterError(p("spp"), list(self.spp), "a non-empty list of integers")
        for s in self.spp:
            check_int(p, "spp", s, 1, MAX_SPP)
        check_int(p, "res", self.res, *RES_RANGE)
        check_int(p, "reference_spp", self.reference_spp, 1, MAX_SPP)
        check_int(p, "seed", self.seed, 0)


def run(config):
    """The convergence study (a :class:`Config`); returns ``{"scene", "series": [...],
    "pareto": [...], "errors": [...]}``.  A material whose renders raise fails alone: it
    is listed in ``errors`` (material, error, traceback) and the others are measured."""
    import traceback
    config.check()                  # bad strategy names fail before any work
    c = config
    series, errors = [], []
    for m in c.materials:
        try:
            series += _series(c.scene, m, c.wanted(m), c.spp, c.res, c.reference_spp, c.seed)
        except Exception as exc:
            errors.append({"material": m.name, "error": f"{type(exc).__name__}: {exc}",
                           "traceback": traceback.format_exc()})
    return {"scene": str(c.scene), "res": c.res, "reference_spp": c.reference_spp,
            "series": series, "pareto": pareto_front(series), "errors": errors}


def _series(scene, m, strategies, spp, res, reference_spp, seed):
    series = []
    ref_mat, ref_integ = _variant(m, "mis") if m.kind not in PLUGIN_STRATEGIES \
        else _variant(m, "lobe")
    ref = render(scene, ref_mat, spp=reference_spp, res=res, seed=seed + 999_983,
                 progress=False, integrator=ref_integ).image
    for strategy in strategies_for(m, strategies):
        mat, integ = _variant(m, strategy)
        rows = {"spp": [], "seconds": [], "relmse": [], "delta_e_mean": []}
        for s in spp:
            r = render(scene, mat, spp=s, res=res, seed=seed + s, progress=False,
                       integrator=integ)
            rows["spp"].append(s)
            rows["seconds"].append(r.seconds)
            rows["relmse"].append(metrics.relmse(r.image, ref) / (1 + s / reference_spp))
            rows["delta_e_mean"].append(metrics.delta_e2000_mean(r.image, ref))
        eff = [1 / (e * t) if e > 0 and t > 0 else None
               for e, t in zip(rows["relmse"], rows["seconds"])]
        series.append({"material": m.name, "strategy": strategy, **rows,
                       "slope": slope(rows["spp"], rows["relmse"]), "efficiency": eff})
    return series


def figures(data, out, prefix="convergence"):
    from .. import plots
    fig, ax = plots.plt.subplots(figsize=(5.2, 3.6))
    bad = 0
    for s in data["series"]:
        t, e = plots.floats(s["seconds"]), plots.floats(s["relmse"])
        ok = np.isfinite(t) & np.isfinite(e) & (t > 0) & (e > 0)
        bad += int((~ok).sum())
        ax.loglog(np.where(ok, t, np.nan), np.where(ok, e, np.nan), "o-", ms=3, lw=1,
                  label=f"{s['material']} / {s['strategy']} (slope {s['slope']:.2f})")
    if bad:
        ax.text(0.01, 0.01, f"{bad} points NaN/inf/non-positive (not drawn)",
                transform=ax.transAxes, fontsize=6, color="#d00000")
    fig.nonfinite = bad
    front = data["pareto"]
    if front:
        ax.loglog([p["seconds"] for p in front], [p["relmse"] for p in front], "k--", lw=1.5,
                  label="Pareto front")
    ax.set_xlabel("render seconds (compile excluded)", fontsize=8)
    ax.set_ylabel("relMSE", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1))
    ax.set_title(f"error against time in {os.path.basename(data['scene'])}", fontsize=9)
    rel = f"{prefix}-error-time.png"
    plots.save(fig, os.path.join(out, rel))
    return {"error_time": rel}


def summary(data):
    """Lines for the terminal."""
    lines = [f"{'material':<28}{'strategy':<10}{'slope':>7}{'relMSE@max':>12}"]
    lines += [f"{s['material'][:27]:<28}{s['strategy']:<10}{s['slope']:>7.2f}"
              f"{(s['relmse'][-1] if s['relmse'] else float('nan')):>12.3g}"
              for s in data["series"]]
    return lines + [f"{e['material'][:27]:<28}error: {e['error']}"
                    for e in data.get("errors", [])]
