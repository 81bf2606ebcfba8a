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


# --- errors over the pixels where the material is seen ------------------------------

def _images(seed=0, shape=(24, 32)):
    rng = np.random.default_rng(seed)
    ref = rng.uniform(0.05, 1.5, shape + (3,))
    test = ref * rng.uniform(0.7, 1.3, shape + (3,))
    mask = np.zeros(shape)
    mask[4:18, 6:25] = 1.0
    mask[4, 6:25] = 0.25            # a partly covered edge row
    return test, ref, mask


def test_masked_errors_are_the_weighted_means_over_the_material_written_here():
    test, ref, mask = _images()
    w = mask.ravel()
    per_pixel = (((test - ref) ** 2) / (ref ** 2 + metrics.RELMSE_EPS)).mean(-1).ravel()
    assert metrics.relmse(test, ref, mask) == pytest.approx(np.sum(per_pixel * w) / w.sum())
    sq = ((test - ref) ** 2).mean(-1).ravel()
    assert metrics.rmse(test, ref, mask) == pytest.approx(np.sqrt(np.sum(sq * w) / w.sum()))


def test_background_both_images_share_does_not_dilute_the_masked_error():
    test, ref, mask = _images(1)
    outside = mask == 0
    test[outside] = ref[outside] = 0.3          # identical background
    whole = metrics.compare(test, ref, metrics=("relmse", "delta_e2000_mean"))
    masked = metrics.compare(test, ref, metrics=("relmse", "delta_e2000_mean"), mask=mask)
    share = mask.sum() / mask.size
    # Over the whole image the background's zero error scales the mean down by the
    # material's share of the pixels; the masked mean does not.
    assert whole["relmse"] == pytest.approx(masked["relmse"] * share, rel=0.05)
    assert masked["relmse"] > 1.5 * whole["relmse"]
    test2 = test.copy()
    test2[outside] = ref[outside] = 7.0          # another background: same masked relMSE
    assert metrics.relmse(test2, ref, mask) == pytest.approx(masked["relmse"])


def test_weighted_percentile_counts_each_pixel_by_its_weight():
    v = np.arange(10.0).reshape(2, 5)
    assert metrics.percentile(v, 50) == pytest.approx(np.percentile(v, 50))
    w = np.zeros((2, 5))
    w[0, :2] = 1.0                               # only values 0 and 1
    assert metrics.percentile(v, 95, w) == 1.0
    assert metrics.percentile(v, 40, w) == 0.0


def test_an_empty_mask_is_refused_not_averaged_over_nothing():
    test, ref, _ = _images()
    with pytest.raises(ValueError, match="seen in no pixel"):
        metrics.relmse(test, ref, np.zeros(ref.shape[:2]))
    with pytest.raises(ValueError, match="mask must be"):
        metrics.relmse(test, ref, np.ones((3, 3)))


def test_flip_exposure_range_is_flips_own_over_the_whole_image():
    """Without a mask, :func:`metrics.flip_exposures` is the range NVIDIA's FLIP
    computes itself (its returned parameters), so that over a mask only the pixels
    the statistics are taken over change."""
    flip_evaluator = pytest.importorskip("flip_evaluator")
    _, ref, _ = _images(2)
    _, _, params = flip_evaluator.evaluate(ref.astype(np.float32), ref.astype(np.float32),
                                           "HDR", applyMagma=False)
    start, stop, count = metrics.flip_exposures(ref)
    assert start == pytest.approx(params["startExposure"], abs=1e-4)
    assert stop == pytest.approx(params["stopExposure"], abs=1e-4)
    assert count == params["numExposures"]


def test_flip_over_a_black_background_uses_the_objects_exposures():
    """A black background makes FLIP's whole-image median 0 and its range some 24
    stops; over the material the range is the material's own."""
    test, ref, mask = _images(3)
    test[mask == 0] = ref[mask == 0] = 0.0
    start, stop, count = metrics.flip_exposures(ref, metrics.weights(mask, ref.shape))
    y = ref @ np.array([0.2126, 0.7152, 0.0722])
    assert count <= int(np.ceil(np.log2(y[mask > 0].max() / y[mask > 0].min()))) + 1
    assert 0.0 <= metrics.flip(test, ref, mask) <= 1.0
    assert metrics.flip(ref, ref, mask) == pytest.approx(0.0, abs=1e-6)
