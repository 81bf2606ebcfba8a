"""Ngan et al.'s question, model by material: every registry model fitted to every
measured material, ranked by its fit error, and (in chosen scenes) the error in the image.

**Fits.** Each model with a fit description (the registry's; every family but the
measured one) is fitted in BRDF space to each reference with its whole parameter set
(:func:`brdfkit.studies.fit_brdf.fit_one`, incidences 0 to ``max_theta``) under
``metric``: ``cuberoot`` by default, Ngan et al.'s choice (the L2 distance of the cube
root of f cos(theta_o) cos(theta_i): a sharp peak does not outweigh the rest of the
lobe), or ``log`` (log(1 + x) in place of the cube root), or ``l2`` (no compression).
Errors are relative (divided by the reference's own measure against zero).  One
(reference, model) pair is one part (:func:`parts`), so a folder of materials runs as
parallel report jobs, cached and resumable.

**Ranks.** Per material, the converged fits ordered by error (rank 1 the closest); per
model, the median of its ranks over the materials (Ngan et al.'s summary figure), and a
model that did not converge on a material ranks last there.

**Images** (``scene`` given).  Per fit and scene, the mean ΔE2000 of its converged
render against the reference's over the pixels where the material is seen, with the
noise of both removed (:func:`brdfkit.studies.fit.image_error`, its floor and
:func:`brdfkit.metrics.delta_e_without_noise`).  The select matrix per material and
scene: the simplest model (registry complexity, then error) within ``tolerance``, and
the closest.  Speed is not measured here (``brdfkit study select`` times code paths).

References: A. Ngan, F. Durand, W. Matusik, "Experimental analysis of BRDF models",
EGSR 2005.  W. Matusik et al., "A data-driven reflectance model", SIGGRAPH 2003.
"""

import dataclasses
import os
from typing import Optional, Tuple, Union

import numpy as np

from .. import models
from ..errors import ParameterError
from ..materials import Material, resolve
from ..metrics import delta_e_without_noise
from ..render import MAX_SPP, RES_RANGE
from .base import StudyConfig, check_int, check_scene, material_table
from .fit import image_error, image_error_floor, scene_list
from .fit_brdf import METRICS, fit_one

#: The study queries BSDFs in Dr.Jit arrays.
JIT_ONLY = True


def default_models():
    """Every registered model with a fit description, the measured family left out."""
    return tuple(m.name for m in models.fittable() if m.family != "measured")


def measured_materials(paths, base_dir=None):
    """Materials from ``paths``: a folder is every file in it that a registered measured
    model reads (:func:`brdfkit.models.model_for_file`: MERL's ``.binary``), sorted; such
    a file is one material named by its stem; anything else a material as the command
    line writes it."""
    out = []
    for text in paths:
        full = text if os.path.isabs(text) or base_dir is None else os.path.join(base_dir, text)
        if os.path.isdir(full):
            files = sorted(f for f in os.listdir(full) if models.model_for_file(f))
            if not files:
                raise ParameterError("references", text, "a folder holding MERL .binary files")
            out += [_from_file(os.path.join(full, f)) for f in files]
        elif models.model_for_file(text):
            if not os.path.isfile(full):
                raise ParameterError("references", text, "an existing MERL .binary file")
            out.append(_from_file(full))
        elif os.sep in str(text) and not str(text).lower().endswith(".xml") and \
                not str(text).lstrip().startswith("{"):
            raise ParameterError("references", text, "an existing folder of MERL .binary "
                                 "files, a .binary file, or a material")
        else:
            out.append(resolve(text, base_dir))
    return tuple(out)


def _from_file(path):
    model, param = models.model_for_file(path)
    return Material(os.path.splitext(os.path.basename(path))[0],
                    model.spec(**{param: os.path.abspath(path)}))


@dataclasses.dataclass
class Config(StudyConfig):
    """The study's settings: ``references`` (materials: measured ones, or any BSDF),
    ``models`` (empty: :func:`default_models`), ``metric`` (:data:`METRICS`),
    ``max_theta``, and for the images ``scene`` (none: BRDF space only), ``res``,
    ``reference_spp`` and ``tolerance`` (mean ΔE2000, noise removed)."""
    NAME = "measured"
    references: Tuple[Material, ...] = ()
    models: Tuple[str, ...] = ()
    metric: str = "cuberoot"
    max_theta: float = 80.0
    scene: Optional[Union[str, Tuple[str, ...]]] = None
    res: int = 32
    reference_spp: int = 256
    tolerance: float = 2.0
    seed: int = 0

    def _check(self, p):
        if not self.references or not all(isinstance(r, Material) for r in self.references):
            raise ParameterError(p("references"), list(self.references),
                                 "a non-empty list of materials (MERL files or folders)")
        names = [r.name for r in self.references]
        if len(set(names)) != len(names):
            raise ParameterError(p("references"), names, "materials of distinct names")
        known = default_models()
        for m in self.models:
            if m not in known:
                raise ParameterError(p("models"), m, "models with a fit description: " +
                                     ", ".join(known))
        if self.metric not in METRICS:
            raise ParameterError(p("metric"), self.metric, "one of " + ", ".join(METRICS))
        if isinstance(self.max_theta, bool) or not isinstance(self.max_theta, (int, float)) \
                or not 0 < self.max_theta < 90:
            raise ParameterError(p("max_theta"), self.max_theta, "in (0, 90) degrees")
        for s in scene_list(self.scene):
            check_scene(p, "scene", s)
        check_int(p, "res", self.res, *RES_RANGE)
        check_int(p, "reference_spp", self.reference_spp, 1, MAX_SPP)
        if isinstance(self.tolerance, bool) or not isinstance(self.tolerance, (int, float)) \
                or not 0 < self.tolerance < float("inf"):
            raise ParameterError(p("tolerance"), self.tolerance, "a ΔE2000 > 0")
        check_int(p, "seed", self.seed, 0)

    def model_names(self):
        return tuple(self.models) or default_models()

    @classmethod
    def report_defaults(cls, materials, settings):
        """The report's measured materials (the registry's measured family) as references."""
        return {"references": tuple(m for m in materials if
                                    getattr(models.model_of(m), "family", None) == "measured")}

    @classmethod
    def from_settings(cls, settings, materials, seed, prefix=None, base_dir=None):
        """As every study's, with ``references`` entries that are folders or ``.binary``
        files (relative to the spec) expanded into their materials."""
        refs = settings.get("references") if isinstance(settings, dict) else None
        if isinstance(refs, list):
            expanded = []
            for r in refs:
                full = r if not isinstance(r, str) or os.path.isabs(r) or base_dir is None \
                    else os.path.join(base_dir, r)
                if isinstance(r, str) and (models.model_for_file(r) or os.path.isdir(full)):
                    try:
                        found = measured_materials([r], base_dir)
                    except ParameterError as exc:
                        raise ParameterError(f"{prefix or 'studies.measured'}.references",
                                             r, exc.allowed) from None
                    expanded += [material_table(m) for m in found]
                else:
                    expanded.append(r)
            settings = {**settings, "references": expanded}
        return super().from_settings(settings, materials, seed, prefix, base_dir)


def parts(config):
    """One part per (reference, model), each a JSON-able dict."""
    config.check()
    return [{"index": i * 1000 + j, "label": f"{r.name} / {m}", "reference": material_table(r),
             "model": m}
            for i, r in enumerate(config.references)
            for j, m in enumerate(config.model_names())]


def run_part(config, part):
    """One (reference, model): the fit record and, per scene, its image error."""
    ref = Material(part["reference"]["name"], part["reference"]["bsdf"])
    rec = {"reference": ref.name, "model": part["model"], "index": part["index"]}
    try:
        f = fit_one(ref, config.max_theta, fit_kd=True, seed=config.seed,
                    model=part["model"], metric=config.metric)
    except Exception as exc:
        return {**rec, "converged": False, "error": None,
                "not_converged_reason": f"{type(exc).__name__}: {exc}", "images": {}}
    rec.update(converged=bool(f["converged"]), error=float(f["error"]), params=f["params"],
               fitted_bsdf=f["fitted_bsdf"], tint=f["tint"],
               not_converged_reason=f["not_converged_reason"], at_bound=f["at_bound"],
               images={})
    if f["converged"]:
        fitted = Material(f"{part['model']} fitted to {ref.name}", f["fitted_bsdf"])
        for s in scene_list(config.scene):
            raw = image_error(s, ref, fitted, config.reference_spp, config.res, config.seed)
            floor = image_error_floor(s, ref, config.reference_spp, config.res, config.seed)
            rec["images"][str(s)] = {"raw": raw, "floor": floor,
                                     "noise_free": delta_e_without_noise(raw, floor)}
    return rec


def merge(config, results):
    """The study's data from every part's result: ``fits`` (one per reference and model),
    ``ranks`` ({reference: [models, closest first]}), ``median_rank`` ({model: median}),
    ``select`` ([{reference, scene, simplest, closest}]) and the settings."""
    fits = sorted(results, key=lambda r: r["index"])
    names = config.model_names()
    ranks, per_model = {}, {m: [] for m in names}
    for r in config.references:
        mine = [f for f in fits if f["reference"] == r.name]
        good = sorted((f for f in mine if f["converged"]), key=lambda f: f["error"])
        order = [f["model"] for f in good] + [f["model"] for f in mine if not f["converged"]]
        ranks[r.name] = order
        for k, m in enumerate(order):
            per_model[m].append(k + 1)
    median = {m: float(np.median(v)) for m, v in per_model.items() if v}
    select = []
    for r in config.references:
        for s in scene_list(config.scene):
            cands = [f for f in fits if f["reference"] == r.name and f["converged"] and
                     str(s) in f["images"]]
            within = [f for f in cands if f["images"][str(s)]["noise_free"] <= config.tolerance]
            simplest = min(within, key=lambda f: (models.get(f["model"]).complexity,
                                                  f["images"][str(s)]["noise_free"]),
                           default=None)
            closest = min(cands, key=lambda f: f["images"][str(s)]["noise_free"], default=None)
            select.append({"reference": r.name, "scene": str(s),
                           "simplest": simplest and simplest["model"],
                           "closest": closest and closest["model"],
                           "closest_error": closest and closest["images"][str(s)]["noise_free"]})
    return {"references": [material_table(r) for r in config.references], "models": list(names),
            "metric": config.metric, "max_theta": config.max_theta,
            "scenes": [str(s) for s in scene_list(config.scene)], "tolerance": config.tolerance,
            "fits": fits, "ranks": ranks, "median_rank": median, "select": select,
            "failures": [f"{f['model']} did not converge on {f['reference']}: "
                         f"{f['not_converged_reason']}" for f in fits if not f["converged"]]}


def run(config):
    """The whole study in this process (``merge`` of every ``run_part``)."""
    return merge(config, [run_part(config, p) for p in parts(config)])


def figures(data, out, prefix="measured"):
    """The median rank per model (Ngan et al.'s figure) and the fit errors, material x
    model (log colour scale), drawn from ``data`` alone."""
    from .. import plots
    files = {}
    med = data.get("median_rank") or {}
    if med:
        order = sorted(med, key=lambda m: med[m])
        fig, ax = plots.plt.subplots(figsize=(3.8, 0.3 * len(order) + 0.9))
        ax.barh(range(len(order)), [med[m] for m in order], color="C0")
        ax.set_yticks(range(len(order)), order, fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel(f"median rank over {len(data['ranks'])} materials ({data['metric']})",
                      fontsize=7)
        ax.tick_params(labelsize=7)
        fig.tight_layout()
        plots.save(fig, os.path.join(out, f"{prefix}-median-rank.png"))
        files["median_rank"] = f"{prefix}-median-rank.png"
    refs = [r["name"] for r in data.get("references", [])]
    names = data.get("models", [])
    if refs and names:
        grid = np.full((len(refs), len(names)), np.nan)
        for f in data["fits"]:
            if f["converged"] and f["error"] is not None:
                grid[refs.index(f["reference"]), names.index(f["model"])] = f["error"]
        fig, ax = plots.plt.subplots(figsize=(0.5 * len(names) + 2.4,
                                              max(2.4, 0.3 * len(refs) + 1.6)))
        shown = np.log10(np.where(grid > 0, grid, np.nan))
        im = ax.imshow(shown, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(names)), names, rotation=45, ha="right", fontsize=7)
        ax.set_yticks(range(len(refs)), refs, fontsize=7)
        bar = fig.colorbar(im, ax=ax)
        bar.set_label(f"log10 relative error ({data['metric']})", fontsize=7)
        bar.ax.tick_params(labelsize=6)
        fig.tight_layout()
        plots.save(fig, os.path.join(out, f"{prefix}-errors.png"))
        files["errors"] = f"{prefix}-errors.png"
    return files


def failures(data):
    """The fits that did not converge, one line each."""
    return list(data.get("failures", []))


def summary(data):
    """Lines for the terminal: per material the models closest first with their errors
    (2 significant digits: the fits' own noise), the median ranks, the select matrix."""
    err = {(f["reference"], f["model"]): f["error"] for f in data["fits"] if f["converged"]}
    lines = [f"fit error ({data['metric']}, relative), closest first:"]
    for ref, order in data["ranks"].items():
        shown = ", ".join(f"{m} {err[(ref, m)]:.2g}" if (ref, m) in err else f"{m} -"
                          for m in order)
        lines.append(f"  {ref}: {shown}")
    lines.append("median rank: " + ", ".join(
        f"{m} {r:g}" for m, r in sorted(data["median_rank"].items(), key=lambda x: x[1])))
    for c in data["select"]:
        lines.append(f"{c['reference']} in {os.path.basename(c['scene'])}: simplest within "
                     f"ΔE {data['tolerance']:g}: {c['simplest'] or 'none'}; closest "
                     f"{c['closest']} (ΔE {c['closest_error']:.1f})" if c["closest"] else
                     f"{c['reference']} in {c['scene']}: no converged fit")
    return lines
