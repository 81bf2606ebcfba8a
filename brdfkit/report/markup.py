"""The page's small formatting pieces, shared by :mod:`.html` and :mod:`.study_pages`
(so that neither imports the other for them)."""

import html
import math


def esc(x):
    return html.escape(str(x))


def num(x, fmt=".3g"):
    """``x`` formatted with ``fmt``; NaN, inf and missing values as a visible marker."""
    if x is None:
        return '<span class="nonfinite" title="missing value">–</span>'
    try:
        v = float(x)
    except (TypeError, ValueError):
        return esc(x)
    if not math.isfinite(v):
        return f'<span class="nonfinite" title="non-finite value">{esc(v)}</span>'
    return esc(format(v, fmt))


#: How a noise-free mean ΔE2000 is shown: to 0.1, what the noise removal is tested to
#: (a known albedo difference within 0.05: tests/test_render.py).
DE_FMT = ".1f"


def figures_html(files):
    """A ``<div class="figs">`` of ``{caption: relative path}`` images ("" when empty)."""
    if not files:
        return ""
    figs = "".join(f'<figure><img src="{esc(p)}" alt="{esc(k)}"></figure>'
                   for k, p in files.items())
    return f'<div class="figs">{figs}</div>'
