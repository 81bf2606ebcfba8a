"""The image metrics' colour science, held to colour-science and to published values."""

import numpy as np
import pytest

from brdfkit import metrics

# Sharma, Wu & Dalal (2005), "The CIEDE2000 color-difference formula: implementation
# notes, supplementary test data, and mathematical observations", Table 1, pairs 1-3, 7
# (achromatic), 17 and 18.
SHARMA = [((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
          ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
          ((50.0, 2.8361, -74.0200), (50.0, 0.0, -82.7485), 3.4412),
          ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
          ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
          ((50.0, 2.5, 0.0), (61.0, -5.0, 29.0), 22.8977)]


@pytest.mark.parametrize("lab1, lab2, expected", SHARMA)
def test_ciede2000_reproduces_sharmas_table(lab1, lab2, expected):
    got = float(metrics.delta_e2000(np.array(lab1), np.array(lab2)))
    assert got == pytest.approx(expected, abs=5e-5)
    assert float(metrics.delta_e2000(np.array(lab2), np.array(lab1))) == pytest.approx(got)


def test_lab_and_ciede2000_agree_with_colour_science():
    colour = pytest.importorskip("colour")
    gen = np.random.default_rng(7)
    rgb = np.concatenate([gen.random((4000, 3)) * 1.5, np.eye(3), [[0, 0, 0], [1, 1, 1]]])
    ours = metrics.srgb_to_lab(rgb)
    theirs = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb, apply_cctf_decoding=False))
    assert np.abs(ours - theirs).max() < 1e-9
    lab2 = theirs[::-1] + gen.normal(0, 3, theirs.shape) * (gen.random((len(rgb), 1)) < 0.5)
    assert np.abs(metrics.delta_e2000(ours, lab2)
                  - colour.delta_E(theirs, lab2, method="CIE 2000")).max() < 1e-9


def test_the_map_is_zero_for_equal_images_and_scales_with_the_reference():
    gen = np.random.default_rng(3)
    img = gen.random((8, 8, 3))
    assert np.all(metrics.delta_e2000_map(img, img) == 0)
    # the exposure is the reference's: scaling both images together changes nothing
    other = img * gen.uniform(0.8, 1.2, img.shape)
    assert np.allclose(metrics.delta_e2000_map(other, img),
                       metrics.delta_e2000_map(4 * other, 4 * img))
