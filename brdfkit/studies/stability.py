"""Where methods fail: a sweep over exponent (1 to 10^5), roughness (10^-3 to 1),
incident angle (0 to 89.9 degrees) and variant.

At every point (model, strategy, parameter, incident angle, variant) the sweep
marks, in this order of precedence:

``non-finite``  NaN or Inf from ``eval``, ``pdf`` or the weight of a valid sample;
``energy``      albedo above 1 beyond the stated error (:mod:`brdfkit.validate.energy`,
                in importance transport: light along wi);
``sampling``    the chi-square test rejects ``sample`` against ``pdf``;
``variance``    at a fixed budget of ``samples`` weights the albedo estimate's
                relative standard error exceeds ``VARIANCE_LIMIT`` (0.05): the
                strategy's weights blow up;
``ok``          none of these.

A correct sharp lobe is not a failure: the quadrature and the chi-square test run
on a lobe-fitted domain (see :mod:`brdfkit.validate.domain`), and normalised Phong
with lobe sampling is clean up to n = 10^5 at 89.9 degrees.  What remains marked
at alpha = 10^-3 within a degree of grazing is float32 itself: Mitsuba's GGX and
Beckmann sample weights there no longer equal eval/pdf to 10^-3 (the point's
``weight_mismatch`` and ``p_value`` say which test tripped).  The significance
of the statistical tests is split over the whole sweep (Šidák), so that a
correct model is marked with probability ``significance`` in all.
"""

import os

import numpy as np

from ..validate import energy, query, sampling
from ..validate.record import sidak

EXPONENTS = (1, 10, 100, 1e3, 1e4, 1e5)
ROUGHNESS = (1e-3, 1e-2, 0.05, 0.2, 1.0)
ANGLES = (0.0, 45.0, 80.0, 89.0, 89.9)
VARIANCE_LIMIT = 0.05
STATES = ("ok", "variance", "sampling", "energy", "non-finite")

MODELS = {
    "phong normalized / lobe": ("exponent", {"type": "phong", "form": "normalized",
                                             "sampling": "mixture"}),
    "phong normalized / cosine": ("exponent", {"type": "phong", "form": "normalized",
                                               "sampling": "cosine"}),
    "phong normalized / uniform": ("exponent", {"type": "phong", "form": "normalized",
                                                "sampling": "uniform"}),
    "phong brdf / lobe": ("exponent", {"type": "phong", "form": "brdf"}),
    "phong lighting / lobe": ("exponent", {"type": "phong", "form": "lighting"}),
    "ggx / visible normals": ("alpha", {"type": "roughconductor", "distribution": "ggx",
                                        "material": "none"}),
    "beckmann / visible normals": ("alpha", {"type": "roughconductor",
                                             "distribution": "beckmann", "material": "none"}),
}


def _non_finite(bsdf, theta, gen, n=4096):
    wi = np.repeat(query.incident([theta]), n, axis=0)
    z = gen.random(n)
    wo = query.spherical(np.arccos(z), 2 * np.pi * gen.random(n))
    value, pdf = query.eval_pdf(bsdf, wi, wo)
    s = query.sample(bsdf, wi, gen.random(n), gen.random((n, 2)))
    live = np.abs(s["weight"]).max(axis=0) > 0
    return bool((~np.isfinite(value)).any() or (~np.isfinite(pdf)).any()
                or (~np.isfinite(s["weight"])).any()
                or (live & ~np.isfinite(s["pdf"])).any())


def point(bsdf, theta, alpha, gen, samples, chi2_samples):
    """(state, figures) at one point of the sweep."""
    if _non_finite(bsdf, theta, gen):
        return "non-finite", {}
    e = energy.energy(bsdf, angles=[theta], samples=samples, seed=int(gen.integers(1 << 30)),
                      significance=alpha)
    row = e.figures["albedo"][0]
    figures = {"albedo": row["quadrature"], "monte_carlo": row["monte_carlo"],
               "stderr": row["stderr"]}
    if row["gains_energy"]:
        return "energy", figures
    s = sampling.sampling(bsdf, angles=[theta], samples=chi2_samples,
                          seed=int(gen.integers(1 << 30)), significance=alpha)
    a = s.figures["per_angle"][0]
    figures.update(p_value=a["p_value"], pdf_mismatch=a["pdf_mismatch_fraction"],
                   weight_mismatch=a["weight_mismatch_fraction"])
    if not s.passed:
        return "sampling", figures
    rel_se = row["stderr"] / row["monte_carlo"] if row["monte_carlo"] > 0 else 0.0
    figures["relative_stderr"] = rel_se
    if rel_se > VARIANCE_LIMIT:
        return "variance", figures
    return "ok", figures


def run(models=None, exponents=EXPONENTS, roughness=ROUGHNESS, angles=ANGLES,
        variants=("llvm_ad_rgb",), samples=4096, chi2_samples=200_000, seed=0,
        significance=0.01):
    """The sweep; returns ``{"points": [...], "models": [...], ...}``."""
    import mitsuba as mi

    from .. import set_variant
    models = models or list(MODELS)
    grid = {"exponent": list(exponents), "alpha": list(roughness)}
    count = sum(len(grid[MODELS[m][0]]) for m in models) * len(angles) * len(variants)
    alpha = sidak(significance, 2 * count)      # energy and chi-square at every point
    gen = query.rng(seed)
    before = mi.variant()
    points = []
    try:
        for variant in variants:
            set_variant(variant)
            for name in models:
                param, base = MODELS[name]
                for value in grid[param]:
                    bsdf = mi.load_dict({**base, param: float(value)})
                    for theta in angles:
                        state, figs = point(bsdf, theta, alpha, gen, samples, chi2_samples)
                        points.append({"variant": variant, "model": name, "parameter": param,
                                       "value": float(value), "theta_deg": float(theta),
                                       "state": state, **figs})
    finally:
        if before:
            set_variant(before)
    return {"points": points, "models": models, "angles": list(angles),
            "variants": list(variants), "variance_limit": VARIANCE_LIMIT,
            "significance_per_test": alpha}


def figures(data, out, prefix="stability"):
    """One heat map per (variant, model): parameter x angle, coloured by state."""
    from matplotlib.colors import ListedColormap

    from .. import plots
    colours = ListedColormap(["#3b8f3b", "#e8c547", "#e8873a", "#c43c3c", "#5a2a82"])
    files = {}
    for variant in data["variants"]:
        for model in data["models"]:
            pts = [p for p in data["points"] if p["variant"] == variant and p["model"] == model]
            values = sorted({p["value"] for p in pts})
            angles = data["angles"]
            grid = np.zeros((len(angles), len(values)))
            fig, ax = plots.plt.subplots(figsize=(0.55 * len(values) + 1.8, 2.4))
            for p in pts:
                i, j = angles.index(p["theta_deg"]), values.index(p["value"])
                grid[i, j] = STATES.index(p["state"])
                if p["state"] != "ok":
                    ax.text(j, i, p["state"][:4], ha="center", va="center", fontsize=5,
                            color="white")
            ax.imshow(grid, cmap=colours, vmin=-0.5, vmax=len(STATES) - 0.5, aspect="auto",
                      origin="lower")
            ax.set_xticks(range(len(values)), [f"{v:g}" for v in values], fontsize=6)
            ax.set_yticks(range(len(angles)), [f"{a:g}°" for a in angles], fontsize=6)
            ax.set_xlabel(pts[0]["parameter"] if pts else "", fontsize=7)
            ax.set_title(f"{model} ({variant})", fontsize=7)
            slug = "".join(c if c.isalnum() else "-" for c in f"{model}-{variant}")
            rel = f"{prefix}-{slug}.png"
            plots.save(fig, os.path.join(out, rel))
            files[f"{model} ({variant})"] = rel
    return files


def report(materials, out_dir, seed=0):
    data = run(exponents=(1, 100, 1e4, 1e5), roughness=(1e-3, 0.05, 1.0),
               angles=(0.0, 80.0, 89.9), variants=("llvm_ad_rgb", "llvm_ad_spectral"),
               samples=4096, chi2_samples=100_000, seed=seed)
    files = figures(data, out_dir)
    return data, files


def html(data, out):
    from ..report.html import esc, figures_html
    figs = figures_html(data.get("files"))
    bad = [p for p in data["points"] if p["state"] != "ok"]
    rows = "".join(f"<tr><td>{esc(p['model'])}</td><td>{esc(p['variant'])}</td>"
                   f"<td>{esc(p['parameter'])} = {p['value']:g}</td><td>{p['theta_deg']:g}°</td>"
                   f"<td class='FAIL'>{esc(p['state'])}</td></tr>" for p in bad)
    return (f"<h2 id='study-stability'>Study: stability</h2><p>States: ok, variance (relative "
            f"standard error above {data['variance_limit']}), sampling (chi-square rejects), "
            f"energy (albedo above 1), non-finite.</p>{figs}"
            f"<table><tr><th>model</th><th>variant</th><th>parameter</th><th>θi</th>"
            f"<th>state</th></tr>{rows}</table>")


def summary(data):
    """Lines for the terminal: every marked point."""
    bad = [p for p in data["points"] if p["state"] != "ok"]
    return [f"{len(data['points'])} points, {len(bad)} marked"] + [
        f"  {p['model']:<28} {p['parameter']}={p['value']:<8g} theta={p['theta_deg']:<5g}"
        f" {p['variant']:<16} {p['state']}" for p in bad]
