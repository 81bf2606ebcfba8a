"""brdfkit.plots.save: a PNG is matplotlib's tight picture, drawn once."""

import matplotlib.figure
import numpy as np
import pytest
from PIL import Image

from brdfkit import plots


def _figure(far=None):
    """A plot with a title, a legend below the axes and a label right of them (both
    beyond the canvas), and optionally a text ``far`` axes heights below it."""
    fig, ax = plots.plt.subplots(figsize=(4, 3))
    ax.plot([0, 1, 2], [1, 3, 2], label="a line with a long legend entry")
    ax.set_title("a title")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.25))
    ax.text(1.05, 0.5, "beside", transform=ax.transAxes)
    if far is not None:
        ax.text(0.5, -far, "far below", transform=ax.transAxes, ha="center")
    return fig


def _ink(path):
    """(height, width) of the non-white part of a PNG, and the PNG's (height, width)."""
    a = np.asarray(Image.open(path).convert("RGB"))
    ink = np.any(a != 255, axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    return (rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1), a.shape[:2]


def _tight(fig, path):
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plots.plt.close(fig)


@pytest.mark.parametrize("far", [None, 3.0])
def test_a_png_holds_what_the_tight_box_holds_and_is_drawn_once_within_the_margin(
        far, tmp_path, monkeypatch):
    """Within the margin: one draw (bbox_inches="tight" takes two), and the same ink as
    matplotlib's tight save, padded alike.  Ink beyond it (a text three axes heights
    below): the tight save itself, nothing cut off."""
    _tight(_figure(far), tmp_path / "tight.png")
    draws = []
    real = matplotlib.figure.Figure.draw
    monkeypatch.setattr(matplotlib.figure.Figure, "draw",
                        lambda self, r: (draws.append(1), real(self, r))[1])
    plots.save(_figure(far), tmp_path / "one.png")
    assert len(draws) == (1 if far is None else 2)
    (ink_h, ink_w), (h, w) = _ink(tmp_path / "one.png")
    (tink_h, tink_w), (th, tw) = _ink(tmp_path / "tight.png")
    assert abs(ink_h - tink_h) <= 1 and abs(ink_w - tink_w) <= 1
    assert abs(h - th) <= 2 and abs(w - tw) <= 2
    assert ink_h > 1.2 * 3 * 110 if far else ink_h > 3 * 110   # the legend is in


def test_other_formats_and_a_blank_figure_are_saved_by_matplotlib(tmp_path):
    fig, _ = plots.plt.subplots()
    plots.save(fig, tmp_path / "f.pdf")
    assert (tmp_path / "f.pdf").read_bytes().startswith(b"%PDF")
    blank = plots.plt.figure(figsize=(2, 1))
    plots.save(blank, tmp_path / "blank.png")
    assert Image.open(tmp_path / "blank.png").size[0] > 0
