"""Figures.  Every function returns ``(fig, ax)`` and never calls ``show()``;
callers save with :func:`save`.  The Agg backend is used, so no display is needed."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import atomic_path  # noqa: E402


def save(fig, path, dpi=110):
    """Save ``fig`` to ``path`` atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=str(path).rsplit(".", 1)[-1])
    plt.close(fig)
    return path


def panel(images, labels, title=None, cols=None):
    """Side-by-side panel of sRGB 8-bit images with a label under each."""
    n = len(images)
    cols = cols or min(n, 5)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.9 * rows), squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        ax.axis("off")
        if i < n:
            ax.imshow(images[i], interpolation="nearest")
            ax.set_title(labels[i], fontsize=8, y=-0.12)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig, axes


def difference(image, ref, label, metric="delta_e2000"):
    """False-colour |difference| to the reference with a colour bar.

    ``metric`` is ``"delta_e2000"`` (per-pixel CIEDE2000) or ``"abs"`` (mean
    absolute linear difference over channels).
    """
    if metric == "delta_e2000":
        from .metrics import delta_e2000_map
        err, unit = delta_e2000_map(image, ref), "ΔE2000"
    else:
        err, unit = np.abs(np.asarray(image) - np.asarray(ref)).mean(axis=2), "|Δ| (linear)"
    fig, ax = plt.subplots(figsize=(3.2, 2.8))
    im = ax.imshow(err, cmap="magma", vmin=0, vmax=max(float(np.percentile(err, 99.5)), 1e-6))
    ax.axis("off")
    ax.set_title(label, fontsize=8)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=unit)
    return fig, ax


def lobe_slices(profile, title):
    """In-plane polar slices of f cos(theta_o), one curve per incident angle."""
    fig = plt.figure(figsize=(3.6, 2.6))
    ax = fig.add_subplot(projection="polar")
    t = np.radians(profile["theta_o_deg"])
    for s in profile["slices"]:
        ax.plot(t, s["value"], lw=1.2, label=f"θi = {s['theta_i_deg']:.0f}°")
        ax.plot([-np.radians(s["theta_i_deg"])] * 2, [0, max(max(s["value"]), 1e-9)],
                lw=0.6, ls=":", color=ax.lines[-1].get_color())
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_thetamin(-90)
    ax.set_thetamax(90)
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(0.95, 1.0))
    return fig, ax


def albedo_curve(rows, title):
    """Albedo against incident angle: quadrature (line), Monte Carlo (±2 stderr)."""
    fig, ax = plt.subplots(figsize=(3.6, 2.6))
    t = [r["theta_deg"] for r in rows]
    mc = np.array([r["monte_carlo"] for r in rows])
    se = np.array([r["stderr"] for r in rows])
    if rows and rows[0]["quadrature"] is not None:
        ax.plot(t, [r["quadrature"] for r in rows], "-", lw=1.2, label="quadrature of eval")
    ax.errorbar(t, mc, yerr=2 * se, fmt="o", ms=2.5, capsize=2, lw=0.8,
                label="Monte Carlo of sample (±2σ)")
    ax.axhline(1.0, color="0.5", lw=0.6, ls="--")
    ax.set_xlabel("θi (degrees)", fontsize=7)
    ax.set_ylabel("directional albedo", fontsize=7)
    top = max(1.05, float(np.nanmax(mc + 2 * se)) * 1.05 if len(mc) else 1.05)
    ax.set_ylim(0, top)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=6)
    ax.set_title(title, fontsize=8)
    return fig, ax


def asymmetry_map(asym, title):
    """log10 relative asymmetry |f(wi,wo) - f(wo,wi)| / max over (theta_i, theta_o)."""
    fig, ax = plt.subplots(figsize=(3.4, 2.8))
    rel = np.array(asym["rel_asymmetry"], dtype=float)
    t = asym["theta_deg"]
    im = ax.imshow(np.log10(np.maximum(np.nan_to_num(rel, nan=0.0), 1e-9)), origin="lower",
                   extent=[t[0], t[-1], t[0], t[-1]], vmin=-9, vmax=0, cmap="viridis")
    ax.set_xlabel("θo (degrees)", fontsize=7)
    ax.set_ylabel("θi (degrees)", fontsize=7)
    ax.tick_params(labelsize=6)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="log10 rel. asymmetry")
    ax.set_title(title, fontsize=8)
    return fig, ax


def p_values(angles, pvals, level, title):
    """Chi-square p-values per incident angle against the significance level."""
    fig, ax = plt.subplots(figsize=(3.2, 2.4))
    x = np.arange(len(angles))
    ax.bar(x, np.maximum(pvals, 1e-300), color=["C0" if p >= level else "C3" for p in pvals])
    ax.axhline(level, color="C3", lw=0.8, ls="--", label=f"level {level:.2g}")
    ax.set_yscale("log")
    ax.set_ylim(min(min(pvals + [level]) / 10, 1e-3) if pvals else 1e-3, 1.5)
    ax.set_xticks(x, [f"{a:.0f}°" for a in angles], fontsize=6)
    ax.set_ylabel("p-value", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=6)
    ax.set_title(title, fontsize=8)
    return fig, ax
