"""Image metrics between a test image and a reference, both linear sRGB (H, W, 3).

Dispatched by name through :data:`METRICS`; :func:`compare` computes them all.

``relmse``
    mean over pixels and channels of (x - r)^2 / (r^2 + eps), eps = 1e-2: the
    relative MSE of rendering papers (Rousselle et al. 2011), eps keeping dark
    pixels from dominating.
``rmse``
    sqrt(mean((x - r)^2)).
``delta_e2000_mean``, ``delta_e2000_p95``
    CIEDE2000 colour difference per pixel (colour-science: linear sRGB -> XYZ
    (D65) -> CIELAB), mean and 95th percentile.  Images are scaled together so
    that the reference's 99th-percentile luminance maps to Y = 1, an
    assumption about display exposure that every compared image shares.
``flip``
    Mean HDR-FLIP (Andersson et al. 2021) from ``flip-evaluator``, NVIDIA's own
    package (the reference implementation, maintained by the authors); chosen
    over re-implementations because its results are the published metric's.

References
----------
F. Rousselle, C. Knaus, M. Zwicker, "Adaptive sampling and reconstruction using
greedy error minimization", SIGGRAPH Asia 2011.
G. Sharma, W. Wu, E. Dalal, "The CIEDE2000 color-difference formula", 2005.
P. Andersson et al., "Visualizing errors in rendered high dynamic range images",
Eurographics 2021.
"""

import numpy as np

RELMSE_EPS = 1e-2


def _check(test, ref):
    test, ref = np.asarray(test, np.float64), np.asarray(ref, np.float64)
    if test.shape != ref.shape or test.ndim != 3 or test.shape[2] != 3:
        raise ValueError(f"images must both be (H, W, 3); got {test.shape} and {ref.shape}")
    return test, ref


def relmse(test, ref):
    """Relative MSE.

    >>> r = np.ones((2, 2, 3)); relmse(r, r)
    0.0
    """
    test, ref = _check(test, ref)
    return float(np.mean((test - ref) ** 2 / (ref ** 2 + RELMSE_EPS)))


def rmse(test, ref):
    test, ref = _check(test, ref)
    return float(np.sqrt(np.mean((test - ref) ** 2)))


def _exposure(ref):
    import colour
    y = colour.sRGB_to_XYZ(np.clip(ref, 0, None), apply_cctf_decoding=False)[..., 1]
    p = float(np.percentile(y, 99))
    return 1.0 / p if p > 0 else 1.0


def delta_e2000_map(test, ref):
    """Per-pixel CIEDE2000 between two linear sRGB images (H, W)."""
    import colour
    test, ref = _check(test, ref)
    k = _exposure(ref)

    def lab(img):
        xyz = colour.sRGB_to_XYZ(np.clip(img, 0, None) * k, apply_cctf_decoding=False)
        return colour.XYZ_to_Lab(xyz)

    return colour.delta_E(lab(test), lab(ref), method="CIE 2000")


def delta_e2000_mean(test, ref):
    return float(np.mean(delta_e2000_map(test, ref)))


def delta_e2000_p95(test, ref):
    return float(np.percentile(delta_e2000_map(test, ref), 95))


def flip(test, ref):
    """Mean HDR-FLIP error in [0, 1]."""
    import flip_evaluator
    test, ref = _check(test, ref)
    _, mean, _ = flip_evaluator.evaluate(np.clip(ref, 0, None).astype(np.float32),
                                         np.clip(test, 0, None).astype(np.float32), "HDR",
                                         applyMagma=False)
    return float(mean)


METRICS = {"relmse": relmse, "rmse": rmse, "delta_e2000_mean": delta_e2000_mean,
           "delta_e2000_p95": delta_e2000_p95, "flip": flip}


def compare(test, ref, metrics=tuple(METRICS)):
    """``{metric name: value}`` for ``test`` against ``ref``."""
    return {name: METRICS[name](test, ref) for name in metrics}
