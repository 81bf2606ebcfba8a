"""Figures.  Every function returns ``(fig, ax)`` and never calls ``show()``;
callers save with :func:`save`.  The Agg backend is used, so no display is needed.

Every figure handles NaN, inf and missing (``None``) values: it draws what is
finite, marks each non-finite value where it belongs (a red ``×`` at the edge of
the plot; magenta pixels in images), says how many there are on the figure, and
records the count as ``fig.nonfinite`` for captions.  No data makes a figure fail.
"""

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import atomic_path  # noqa: E402

#: Colour of non-finite pixels in images (and of their markers in plots).
BAD_COLOUR = "#ff00ff"
MARK = dict(marker="x", color="#d00000", ms=5, mew=1.2, ls="none", clip_on=False, zorder=5)


#: zlib level of the PNGs brdfkit writes: 1 encodes a figure's or a difference image's
#: PNG about 4x faster than PIL's default 6, for files about 10 % larger (measured).
PNG_LEVEL = 1


def save(fig, path, dpi=110):
    """Save ``fig`` to ``path`` atomically and close it, cropped to what it draws with
    matplotlib's padding (``bbox_inches="tight"``; a PNG in one draw, :func:`_png_cropped`)."""
    fmt = str(path).rsplit(".", 1)[-1]
    png = fmt.lower() == "png"
    try:
        with atomic_path(path) as tmp:
            if not (png and _png_cropped(fig, tmp, dpi)):
                extra = {"pil_kwargs": {"compress_level": PNG_LEVEL}} if png else {}
                fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=fmt, **extra)
    finally:
        plt.close(fig)
    return path


#: Inches drawn around a figure's canvas on each side by :func:`_png_cropped`: room for
#: what reaches beyond the canvas (legends below the axes, titles above them).
CROP_MARGIN = 1.0


def _png_cropped(fig, path, dpi):
    """Write ``fig`` as a PNG cropped to its ink plus matplotlib's ``savefig.pad_inches``,
    from one draw; False (nothing written) where that cannot stand for
    ``bbox_inches="tight"``: a layout engine (which takes a draw of its own), a figure
    legend (placed on the box drawn, not on the canvas), an axes, legend or text (tick
    labels aside: they stay by their axes) beyond the margin, ink reaching the margin's
    edge, or no ink.

    ``bbox_inches="tight"`` draws a figure twice: once (drawing disabled) to measure
    every artist's extent, then for real on a canvas of that box.  Here the figure is
    drawn once on its canvas widened by the margin on every side (a whole number of
    pixels, so that it is rasterised on the grid of a plain ``savefig``), and the pixels
    that differ from the figure's face colour give the box.  The picture is the same;
    the box can be tighter where an artist's extent is blank (the lower half of a
    half-polar plot's circle).  The default report's page (64 figures) was written in
    8.2-9.7 s against 12.0-13.3 s with ``bbox_inches="tight"`` (serially, four
    alternations on the standard machine)."""
    import io

    from matplotlib.colors import to_rgba
    from matplotlib.transforms import Bbox
    from PIL import Image
    w, h = fig.get_size_inches()
    m = math.ceil(CROP_MARGIN * dpi) / dpi
    if not _within(fig, m):
        return False
    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=dpi, bbox_inches=Bbox.from_extents(-m, -m, w + m, h + m))
    raw = buf.getvalue()
    x, y = (w + 2 * m) * dpi, (h + 2 * m) * dpi      # the canvas, truncated or rounded
    shape = next(((b, a) for a in (int(x), round(x)) for b in (int(y), round(y))
                  if 4 * a * b == len(raw)), None)
    if shape is None:
        return False
    rgba = np.frombuffer(raw, np.uint8).reshape(*shape, 4)
    face = np.round(np.array(to_rgba(fig.get_facecolor())) * 255).astype(np.uint8)
    ink = np.any(rgba != face, axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    if not len(rows) or min(rows[0], cols[0]) < 1 or rows[-1] >= shape[0] - 1 or \
            cols[-1] >= shape[1] - 1:
        return False
    pad = plt.rcParams["savefig.pad_inches"]
    pad = round((pad if isinstance(pad, (int, float)) else 0.1) * dpi)
    crop = rgba[max(rows[0] - pad, 0):rows[-1] + pad + 1,
                max(cols[0] - pad, 0):cols[-1] + pad + 1]
    Image.fromarray(crop, "RGBA").save(path, format="PNG", compress_level=PNG_LEVEL,
                                       dpi=(dpi, dpi))
    return True


def _within(fig, margin):
    """Whether ``fig`` has no layout engine, figure legend or subfigure, and every axes,
    legend and text of it but tick labels lies within ``margin`` inches of its canvas
    (about 6 ms for one of the report's figures, measured)."""
    from matplotlib.axes import Axes
    from matplotlib.axis import Tick
    from matplotlib.legend import Legend
    from matplotlib.text import Text
    if fig.legends or fig.subfigs or fig.get_layout_engine() is not None:
        return False
    renderer, d = fig.canvas.get_renderer(), fig.dpi
    w, h = fig.get_size_inches()

    def boxes(artist):
        for child in artist.get_children():
            if isinstance(child, Tick) or not child.get_visible():
                continue
            if isinstance(child, Axes):
                yield child.bbox
            elif isinstance(child, (Text, Legend)):
                yield child.get_window_extent(renderer)
            if not isinstance(child, Legend):
                yield from boxes(child)
    return all(b.x0 >= -margin * d and b.y0 >= -margin * d and b.x1 <= (w + margin) * d
               and b.y1 <= (h + margin) * d for b in boxes(fig))


def floats(values):
    """``values`` (a list, maybe nested, with ``None``, strings, numbers) as a float array;
    what is not a number becomes NaN."""
    def one(v):
        if isinstance(v, (list, tuple)):
            return [one(x) for x in v]
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan
    try:
        return np.asarray(one(values if values is not None else []), dtype=float)
    except ValueError:                    # ragged
        return np.asarray([math.nan])


def count_nonfinite(values):
    """How many entries of ``values`` (nested lists allowed) are NaN, inf or missing."""
    a = floats(values)
    return int(a.size - np.isfinite(a).sum())


def _note(fig, ax, count, total=None, what="values"):
    """Write the non-finite count on the axes and record it on the figure."""
    fig.nonfinite = getattr(fig, "nonfinite", 0) + int(count)
    if count:
        of = f" of {total}" if total is not None else ""
        ax.text(0.01, 0.01, f"{count}{of} {what} NaN/inf/missing (× / magenta)",
                transform=ax.transAxes, fontsize=6, color="#d00000", va="bottom",
                bbox=dict(facecolor="white", alpha=0.8, lw=0))


def _top(*arrays, default=1.0):
    vals = [a[np.isfinite(a)] for a in arrays if a.size]
    vals = [v for v in vals if v.size]
    return float(max(v.max() for v in vals)) if vals else default


def panel(images, labels, title=None, cols=None):
    """Side-by-side panel of sRGB 8-bit images with a label under each."""
    n = len(images)
    cols = max(1, cols or min(max(n, 1), 5))
    rows = max(1, int(np.ceil(n / cols)))
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.9 * rows), squeeze=False)
    fig.nonfinite = 0
    for i, ax in enumerate(axes.ravel()):
        ax.axis("off")
        if i < n:
            ax.imshow(images[i], interpolation="nearest")
            ax.set_title(labels[i], fontsize=8, y=-0.12)
    if not n:
        axes[0, 0].text(0.5, 0.5, "no images", ha="center", va="center", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig, axes


def _image_cmap(name):
    return plt.get_cmap(name).with_extremes(bad=BAD_COLOUR)


#: The ΔE2000 scale of every difference map: 0 (black) to this value (white-yellow)
#: and above.  One fixed scale, so that maps side by side (a page's row, two
#: reports) compare at a glance: 2 is about the tolerance, 10 a plainly different colour.
DELTA_E_SCALE = 10.0
#: Colour of pixels where the material is not seen (outside the comparison's mask).
OUTSIDE_COLOUR = (200, 200, 200)


def _magma_lut():
    return np.round(plt.get_cmap("magma")(np.linspace(0, 1, 256))[:, :3] * 255).astype(np.uint8)


def scale_css(n=9):
    """The difference maps' colour scale as a CSS ``linear-gradient`` (for a page's one
    legend of every map, :data:`DELTA_E_SCALE`)."""
    stops = ", ".join("#{:02x}{:02x}{:02x} {:.0f}%".format(*c, 100 * i / (n - 1))
                      for i, c in enumerate(_magma_lut()[np.linspace(0, 255, n).astype(int)]))
    return f"linear-gradient(to right, {stops})"


def difference_image(err, mask=None, label=None, scale=DELTA_E_SCALE, legend=True):
    """A false-colour map (uint8 RGB) of the per-pixel ΔE2000 ``err`` (H, W) on the
    fixed scale [0, ``scale``] (magma): pixels outside ``mask`` (where the material is
    not seen) light grey, non-finite ones magenta; with ``legend``, ``label`` over it
    and a labelled colour bar under it (a page that shows many maps gives one legend
    for all, :func:`scale_css`).  Drawn directly (no matplotlib figure: a report
    draws one per render), magnified to at least 256 pixels across."""
    from PIL import Image, ImageDraw, ImageFont
    err = np.asarray(err, np.float64)
    h, w = err.shape
    lut = _magma_lut()
    idx = np.clip(np.nan_to_num(err / scale, nan=0.0, posinf=1.0) * 255, 0, 255)
    rgb = lut[np.round(idx).astype(int)]
    if mask is not None:
        rgb[~(np.asarray(mask) > 0)] = OUTSIDE_COLOUR
    rgb[~np.isfinite(err)] = [int(BAD_COLOUR[i:i + 2], 16) for i in (1, 3, 5)]
    k = max(1, math.ceil(256 / w))
    rgb = np.repeat(np.repeat(rgb, k, axis=0), k, axis=1)
    if not legend:
        return np.ascontiguousarray(rgb)
    font = ImageFont.truetype(matplotlib.font_manager.findfont("DejaVu Sans"), 11)
    top, bar, below = (16 if label else 2), 10, 16
    canvas = Image.new("RGB", (w * k + 8, top + h * k + 4 + bar + below), "white")
    canvas.paste(Image.fromarray(rgb), (4, top))
    y0 = top + h * k + 4
    ramp = lut[np.linspace(0, 255, w * k).astype(int)][None].repeat(bar, axis=0)
    canvas.paste(Image.fromarray(np.ascontiguousarray(ramp)), (4, y0))
    draw = ImageDraw.Draw(canvas)
    if label:
        draw.text((4, 1), str(label)[:60], fill="black", font=font)
    draw.text((4, y0 + bar + 1), "0", fill="black", font=font)
    draw.text((4 + w * k // 2, y0 + bar + 1), f"{scale / 2:g}", fill="black", font=font,
              anchor="ma")
    draw.text((4 + w * k, y0 + bar + 1), f"≥ {scale:g} ΔE2000", fill="black", font=font,
              anchor="ra")
    return np.asarray(canvas)


def png_text(srgb8):
    """An sRGB8 image (H, W, 3) as base64 PNG text (to keep in a study's JSON data)."""
    import base64
    import io
    buf = io.BytesIO()
    plt.imsave(buf, np.asarray(srgb8, dtype=np.uint8), format="png")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def from_png_text(text):
    """The sRGB8 image (H, W, 3) of :func:`png_text`."""
    import base64
    import io
    img = plt.imread(io.BytesIO(base64.b64decode(text)), format="png")
    return (np.clip(img[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8)


def save_image(rgb, path):
    """Write an 8-bit RGB array as a PNG, atomically."""
    from PIL import Image
    with atomic_path(path) as tmp:
        Image.fromarray(np.asarray(rgb, np.uint8)).save(tmp, format="PNG",
                                                        compress_level=PNG_LEVEL)
    return path


def lobe_slices(profile, title):
    """In-plane polar slices of f cos(theta_o), one curve per incident angle."""
    fig = plt.figure(figsize=(3.6, 2.6))
    ax = fig.add_subplot(projection="polar")
    fig.nonfinite = 0
    t = np.radians(floats(profile.get("theta_o_deg")))
    slices = profile.get("slices") or []
    vals = [floats(s.get("value")) for s in slices]
    top = _top(*vals, default=1.0) or 1.0
    bad_total = 0
    for s, v in zip(slices, vals):
        n = min(len(t), len(v))
        tt, vv = t[:n], v[:n]
        ok = np.isfinite(vv) & np.isfinite(tt)
        theta_i = floats([s.get("theta_i_deg")])[0]
        line, = ax.plot(tt, np.where(ok, vv, np.nan), lw=1.2, label=f"θi = {theta_i:.0f}°")
        if np.isfinite(theta_i):
            peak = float(vv[ok].max()) if ok.any() else top
            ax.plot([-np.radians(theta_i)] * 2, [0, max(peak, 1e-9)],
                    lw=0.6, ls=":", color=line.get_color())
        bad = ~np.isfinite(vv) & np.isfinite(tt)
        if bad.any():
            ax.plot(tt[bad], np.full(bad.sum(), top), **MARK)
        bad_total += int((~np.isfinite(vv)).sum()) + abs(len(v) - n)
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_thetamin(-90)
    ax.set_thetamax(90)
    ax.set_ylim(0, top * 1.05)
    # few radial labels: eight of them ran into one another along the horizon
    ax.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(3))
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)
    if slices:
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(0.95, 1.0))
    _note(fig, ax, bad_total, sum(len(v) for v in vals))
    return fig, ax


def albedo_curve(rows, title):
    """Albedo against incident angle: quadrature (line), Monte Carlo (±2 stderr)."""
    fig, ax = plt.subplots(figsize=(3.6, 2.6))
    fig.nonfinite = 0
    rows = [r for r in rows or [] if isinstance(r, dict)]
    t = floats([r.get("theta_deg") for r in rows])
    mc = floats([r.get("monte_carlo") for r in rows])
    se = floats([r.get("stderr") for r in rows])
    quad = floats([r.get("quadrature") for r in rows])
    has_quad = bool(rows) and any(r.get("quadrature") is not None for r in rows)
    top = max(1.05, _top(mc + 2 * np.where(np.isfinite(se), se, 0), quad, default=1.0) * 1.05)
    if has_quad:
        ax.plot(t, np.where(np.isfinite(quad), quad, np.nan), "-", lw=1.2,
                label="quadrature of eval")
    ok = np.isfinite(t) & np.isfinite(mc)
    ax.errorbar(t[ok], mc[ok], yerr=2 * np.where(np.isfinite(se[ok]), se[ok], 0), fmt="o",
                ms=2.5, capsize=2, lw=0.8, label="Monte Carlo of sample (±2σ)")
    bad_mc = np.isfinite(t) & ~np.isfinite(mc)
    bad_q = np.isfinite(t) & ~np.isfinite(quad) if has_quad else np.zeros_like(bad_mc)
    bad = bad_mc | bad_q
    if bad.any():
        ax.plot(t[bad], np.full(bad.sum(), top), **MARK)
    ax.axhline(1.0, color="0.5", lw=0.6, ls="--")
    ax.set_xlabel("θi (degrees)", fontsize=7)
    ax.set_ylabel("directional albedo", fontsize=7)
    ax.set_ylim(0, top)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=6)
    ax.set_title(title, fontsize=8)
    count = int(bad_mc.sum() + bad_q.sum() + (~np.isfinite(t)).sum()
                + (np.isfinite(mc) & ~np.isfinite(se)).sum())
    _note(fig, ax, count, len(rows) * (3 if has_quad else 2))
    return fig, ax


def asymmetry_map(asym, title):
    """log10 relative asymmetry |f(wi,wo) - f(wo,wi)| / max over (theta_i, theta_o);
    non-finite cells magenta."""
    fig, ax = plt.subplots(figsize=(3.4, 2.8))
    fig.nonfinite = 0
    rel = floats(asym.get("rel_asymmetry"))
    t = floats(asym.get("theta_deg"))
    if rel.ndim != 2:
        rel = np.full((max(len(t), 1), max(len(t), 1)), np.nan)
    ext = [t[0], t[-1], t[0], t[-1]] if len(t) and np.isfinite(t[[0, -1]]).all() else None
    logged = np.where(np.isfinite(rel), np.log10(np.maximum(np.abs(rel), 1e-9)), np.nan)
    im = ax.imshow(np.ma.masked_invalid(logged), origin="lower", extent=ext, vmin=-9, vmax=0,
                   cmap=_image_cmap("viridis"))
    ax.set_xlabel("θo (degrees)", fontsize=7)
    ax.set_ylabel("θi (degrees)", fontsize=7)
    ax.tick_params(labelsize=6)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="log10 rel. asymmetry")
    ax.set_title(title, fontsize=8)
    _note(fig, ax, int((~np.isfinite(rel)).sum()), rel.size, "cells")
    return fig, ax


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power_of_ten(value, _pos=None):
    """A log axis's decade as plain text with Unicode superscripts ("10⁻³"; "" off a
    decade), in place of matplotlib's mathtext labels, which its parser lays out at
    several milliseconds each.

    >>> [_power_of_ten(v) for v in (1e-12, 0.01, 1.0, 10.0, 2e-3)]
    ['10⁻¹²', '10⁻²', '1', '10', '']
    """
    if not value > 0:
        return ""
    exp = round(math.log10(value))
    if abs(math.log10(value) - exp) > 1e-9:
        return ""
    return {0: "1", 1: "10"}.get(exp, "10" + str(exp).translate(_SUPERSCRIPT))


def p_values(angles, pvals, level, title):
    """Chi-square p-values per incident angle against the significance level; a
    non-finite p-value is a hatched grey bar marked ×, one of 0 (or below the
    axis) a red triangle at the bottom.

    The log axis is labelled at its decades in plain text, without minor ticks: the
    mathtext labels and the 30-odd minor ticks of matplotlib's default took more than
    half of the figure's time (16 figures in 2.1 s against 4.6 s, measured), and the
    bars are read against the level's line, not between decades."""
    fig, ax = plt.subplots(figsize=(3.2, 2.4))
    fig.nonfinite = 0
    p = floats(pvals)
    a = floats(angles)
    level = floats([level])[0]
    n = len(p)
    labels = [f"{x:.0f}°" if np.isfinite(x) else "?" for x in a[:n]] + ["?"] * (n - len(a))
    x = np.arange(n)
    ok = np.isfinite(p)
    lo = min([v for v in p[ok] if v > 0] + ([level] if np.isfinite(level) else []),
             default=1e-3)
    bottom = min(lo / 10, 1e-3)
    if ok.any():
        ax.bar(x[ok], np.maximum(p[ok], bottom * 1.01),
               color=["C0" if (not np.isfinite(level) or v >= level) else "C3" for v in p[ok]])
    tiny = ok & (p <= bottom * 1.01)         # 0 or below the axis: a bar would not show
    if tiny.any():
        ax.plot(x[tiny], np.full(tiny.sum(), bottom * 2), marker="v", color="C3", ls="none",
                ms=6)
        for xi in x[tiny]:
            ax.text(xi, bottom * 4, f"< {bottom:.0e}", ha="center", fontsize=5, color="C3")
    if (~ok).any():
        ax.bar(x[~ok], np.full((~ok).sum(), 1.0), color="0.85", hatch="//", edgecolor="0.5")
        ax.plot(x[~ok], np.full((~ok).sum(), 1.0), **MARK)
    if np.isfinite(level):
        ax.axhline(level, color="C3", lw=0.8, ls="--", label=f"level {level:.2g}")
        ax.legend(fontsize=6)
    ax.set_yscale("log")
    ax.set_ylim(bottom, 1.5)
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(_power_of_ten))
    ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xticks(x, labels, fontsize=6)
    if not n:
        ax.text(0.5, 0.5, "no p-values", transform=ax.transAxes, ha="center", va="center",
                fontsize=8)
    ax.set_ylabel("p-value", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_title(title, fontsize=8)
    _note(fig, ax, int((~ok).sum()), n)
    return fig, ax
