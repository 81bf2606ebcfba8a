"""Model no more than a scene needs: the cheapest candidate whose image is within a
colour tolerance of the reference's.

Candidates (:func:`candidates`, from the model registry): ``lambert`` with the
reference's albedo at normal incidence (quadrature of :mod:`brdfkit.validate.energy`),
every other empirical model fitted to the reference (:mod:`brdfkit.studies.fit`:
Phong normalised, also written in its ``brdf`` and ``lighting`` forms with ks
rescaled so that the specular term equals the normalised one at normal incidence,
ks (n+2)/(2 pi) and ks (n+2)/2; Blinn-Phong), and the catalog's microfacet presets.
Each is rendered in the scene at ``spp``; its error is the mean ΔE2000 of a
converged render (``reference_spp``) against the reference's converged render,
and its cost the median of ``repeats`` render times at ``spp`` (kernel
compilation excluded).  The recommendation is the cheapest candidate with error
<= tolerance; none qualifies -> ``recommended`` is null.  Timings on a shared
machine are noisy: candidates whose median is within the larger of the two
timing spreads (half the max - min of the repeats) of the cheapest are tied, and
a tie goes to the simpler model, in the candidate order above (Lambert, then
the fitted empirical models, then the physically based presets): a difference the measurement
cannot resolve is no reason for a more complex model.
"""

import dataclasses
import os
import statistics
from typing import Optional

import numpy as np

from .. import metrics, models
from ..errors import ParameterError
from ..materials import Material, resolve
from ..models.base import rgb
from ..render import MAX_SPP, RES_RANGE, render
from ..validate import energy
from . import fit as _fit
from .base import StudyConfig, check_int, check_scene

def _albedo(bsdf):
    """The reference's albedo at normal incidence by quadrature of ``eval``: a float
    for a grey BSDF, an ``rgb`` dict for a coloured one (each channel in [0, 1])."""
    value = np.clip(energy.quadrature(bsdf, [0.0])[0][0], 0.0, 1.0)
    return float(value.mean()) if np.ptp(value) <= 1e-6 else rgb(*value)


def candidates(reference, seed=0):
    """The candidate materials for ``reference`` (a Material), simplest first, all
    from the model registry (:mod:`brdfkit.models`):

    1. each empirical diffuse model that has a fit and an albedo inverse, with the
       reference's albedo at normal incidence (``lambert``);
    2. each other empirical model with a fit, fitted to the reference (kd too), and
       the same fitted lobe in the model's other forms (Phong's ``brdf`` and
       ``lighting``, ks rescaled to the same specular term at normal incidence);
    3. the presets of the physically based microfacet models without a diffuse base
       (:func:`brdfkit.models.is_microfacet`), except the reference.  (Physically
       based diffuse presets are not candidates: for a diffuse reference they are never
       simpler than Lambert, and their renders cost the same, so only timing noise
       could pick one.)
    """
    bsdf = reference.load()
    out = []
    for m in models.models(family="empirical"):
        if m.fit is None:
            continue
        if m.lobe == "diffuse" and m.from_albedo:
            out.append(Material(m.name, m.spec(**m.from_albedo(_albedo(bsdf)))))
            continue
        f = _fit.fit_one(reference, fit_kd=True, seed=seed, model=m.name)
        spec = f["fitted_bsdf"]
        label = m.name + "".join(f"-{v}" for k, v in m.fit.fixed.items() if k == "form")
        out.append(Material(f"{label} (fitted)", spec))
        for form, other in (m.equivalents(models.params_of(spec)) if m.equivalents else ()):
            out.append(Material(f"{m.name}-{form} (fitted)", m.spec(**other)))
    for m, preset in models.presets():
        spec = m.spec(**preset.params)
        if models.is_microfacet(spec) and spec != reference.spec:
            out.append(resolve(preset.name))
    return out


@dataclasses.dataclass
class Config(StudyConfig):
    """The selection's settings (``reference`` is required)."""
    NAME = "select"
    scene: str = "point"
    reference: Optional[Material] = None
    tolerance: float = 2.0
    spp: int = 64
    reference_spp: int = 512
    res: int = 64
    repeats: int = 5
    seed: int = 0

    @classmethod
    def report_defaults(cls, materials, settings):
        """The report's reference: its first microfacet material (a physically based
        microfacet model without a diffuse base, by the registry), else its first."""
        return {"reference": next((m for m in materials if models.is_microfacet(m)),
                                  materials[0] if materials else None)}

    def _check(self, p):
        check_scene(p, "scene", self.scene)
        if not isinstance(self.reference, Material):
            raise ParameterError(p("reference"), self.reference, "a material")
        if isinstance(self.tolerance, bool) or not isinstance(self.tolerance, (int, float)) \
                or not self.tolerance > 0:
            raise ParameterError(p("tolerance"), self.tolerance, "a mean ΔE2000 > 0")
        check_int(p, "spp", self.spp, 1, MAX_SPP)
        check_int(p, "reference_spp", self.reference_spp, 1, MAX_SPP)
        check_int(p, "res", self.res, *RES_RANGE)
        check_int(p, "repeats", self.repeats, 1)
        check_int(p, "seed", self.seed, 0)


def run(config):
    """The selection (a :class:`Config`); returns ``{"recommended", "candidates", ...}``."""
    config.check()
    scene, reference, tolerance = config.scene, config.reference, config.tolerance
    spp, reference_spp, res, repeats, seed = (config.spp, config.reference_spp, config.res,
                                              config.repeats, config.seed)
    ref_img = render(scene, reference, spp=reference_spp, res=res, seed=seed + 7,
                     progress=False).image
    rows = []
    for m in candidates(reference, seed):
        img = render(scene, m, spp=reference_spp, res=res, seed=seed + 11, progress=False).image
        times = [render(scene, m, spp=spp, res=res, seed=seed + k, progress=False).seconds
                 for k in range(repeats + 1)][1:]
        # the converged images' own noise sets a floor: report it with the error
        rows.append({"model": m.name, "params": m.spec,
                     "error": metrics.delta_e2000_mean(img, ref_img),
                     "seconds": statistics.median(times),
                     "seconds_spread": (max(times) - min(times)) / 2})
    ok = [r for r in rows if r["error"] <= tolerance]
    best = None
    if ok:
        cheapest = min(ok, key=lambda r: r["seconds"])
        tied = [r for r in ok if r["seconds"] - cheapest["seconds"] <=
                max(r["seconds_spread"], cheapest["seconds_spread"])]
        best = tied[0]                  # rows keep the candidate order: simplest first
    return {"scene": str(scene), "reference": reference.name, "reference_bsdf": reference.spec,
            "tolerance": tolerance, "spp": spp, "reference_spp": reference_spp,
            "recommended": best, "candidates": rows}


def figures(data, out, prefix="select"):
    from .. import plots
    fig, ax = plots.plt.subplots(figsize=(4.6, 3.2))
    for r in data["candidates"]:
        best = data["recommended"] is not None and r["model"] == data["recommended"]["model"]
        ax.plot(r["seconds"], r["error"], "o", ms=6 if best else 4,
                color="C3" if best else "C0")
        ax.annotate(r["model"], (r["seconds"], r["error"]), fontsize=5,
                    xytext=(3, 3), textcoords="offset points")
    ax.axhline(data["tolerance"], color="C3", ls="--", lw=0.8, label="tolerance")
    ax.set_yscale("log")
    ax.set_xlabel(f"render seconds at {data['spp']} spp", fontsize=7)
    ax.set_ylabel("mean ΔE2000 against the reference", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=6)
    ax.set_title(f"{data['reference']} in {os.path.basename(data['scene'])}", fontsize=8)
    rel = f"{prefix}-cost-error.png"
    plots.save(fig, os.path.join(out, rel))
    return {"cost_error": rel}


def summary(data):
    """Lines for the terminal."""
    lines = [f"{'candidate':<28}{'mean dE2000':>12}{'ms':>8}"]
    lines += [f"{r['model'][:27]:<28}{r['error']:>12.2f}{r['seconds'] * 1e3:>8.1f}"
              for r in data["candidates"]]
    rec = data["recommended"]
    return lines + [f"recommended: {rec['model'] if rec else 'none within the tolerance'}"]
