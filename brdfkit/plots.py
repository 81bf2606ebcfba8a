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
