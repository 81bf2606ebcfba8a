"""Image metrics between a test image and a reference, both linear sRGB (H, W, 3).

Dispatched by name through :data:`METRICS`; :func:`compare` computes them all.  Each
takes a ``mask``: the fraction (H, W) of each pixel where the material is seen
(:func:`brdfkit.render.material_mask`); its statistics are then over those pixels,
each weighted by its fraction, never over background that both images share.

``relmse``
    mean over pixels and channels of (x - r)^2 / (r^2 + eps), eps = 1e-2: the
    relative MSE of rendering papers (Rousselle et al. 2011), eps keeping dark
    pixels from dominating.
``rmse``
    sqrt(mean((x - r)^2)).
``delta_e2000_mean``, ``delta_e2000_p95``
    CIEDE2000 colour difference per pixel (linear sRGB -> XYZ (D65) -> CIELAB,
    :func:`srgb_to_lab`, and Sharma et al.'s formulas, :func:`delta_e2000`; the tests
    hold both to colour-science's and to Sharma's published pairs), mean and 95th
    percentile.  Images are scaled together so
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


def weights(mask, shape):
    """Per-pixel weights (H, W) from ``mask`` (the fraction of each pixel where the
    material is seen, :func:`brdfkit.render.material_mask`), or None for every pixel
    alike.  A mask where the material is seen nowhere is refused: an error over
    nothing is not a number."""
    if mask is None:
        return None
    w = np.asarray(mask, np.float64)
    if w.shape != tuple(shape[:2]):
        raise ValueError(f"the mask must be (H, W) = {tuple(shape[:2])}; got {w.shape}")
    w = np.where(np.isfinite(w), np.clip(w, 0.0, 1.0), 0.0)
    if not w.sum() > 0:
        raise ValueError("the material is seen in no pixel of the image (empty mask)")
    return w


def mean(values, w=None):
    """Mean of per-pixel ``values`` (H, W), weighted by ``w`` (:func:`weights`)."""
    values = np.asarray(values, np.float64)
    return float(np.mean(values) if w is None else np.sum(values * w) / np.sum(w))


def mean_stderr(values, w=None):
    """(mean, standard error of the mean) of per-pixel ``values`` (H, W), each pixel
    weighted by ``w`` (:func:`weights`; all alike by default): the weighted sample
    variance with Bessel's correction for the effective count (sum w)^2 / sum w^2,
    which is n - 1 for equal weights."""
    values = np.asarray(values, np.float64)
    w = np.ones(values.shape) if w is None else np.asarray(w, np.float64)
    m = float(np.sum(values * w) / np.sum(w))
    n_eff = float(np.sum(w) ** 2 / np.sum(w * w))
    if n_eff <= 1:
        return m, float("nan")
    var = float(np.sum(w * (values - m) ** 2) / np.sum(w)) * n_eff / (n_eff - 1)
    return m, float(np.sqrt(var / n_eff))


def percentile(values, q, w=None):
    """The ``q``-th percentile of per-pixel ``values``, each pixel counted with its
    weight ``w`` (the smallest value whose cumulative weight reaches q %).

    >>> percentile(np.array([[1.0, 2.0], [3.0, 4.0]]), 50, np.array([[1, 1], [0, 0]]))
    1.0
    """
    values = np.asarray(values, np.float64)
    if w is None:
        return float(np.percentile(values, q))
    order = np.argsort(values, axis=None)
    v, cw = values.ravel()[order], np.cumsum(np.asarray(w, np.float64).ravel()[order])
    return float(v[min(np.searchsorted(cw, q / 100 * cw[-1]), len(v) - 1)])


def relmse(test, ref, mask=None):
    """Relative MSE (over the pixels of ``mask``, all by default).

    >>> r = np.ones((2, 2, 3)); relmse(r, r)
    0.0
    """
    test, ref = _check(test, ref)
    return mean(np.mean((test - ref) ** 2 / (ref ** 2 + RELMSE_EPS), axis=-1),
                weights(mask, ref.shape))


def rmse(test, ref, mask=None):
    test, ref = _check(test, ref)
    return float(np.sqrt(mean(np.mean((test - ref) ** 2, axis=-1), weights(mask, ref.shape))))


#: Linear sRGB to CIE XYZ (IEC 61966-2-1, D65), and the D65 white (CIE 1931 2 degree
#: xy = 0.3127, 0.3290) that CIELAB is taken relative to: colour-science's
#: ``sRGB_to_XYZ(..., apply_cctf_decoding=False)`` and ``XYZ_to_Lab`` defaults.
SRGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805],
                        [0.2126, 0.7152, 0.0722],
                        [0.0193, 0.1192, 0.9505]])
D65 = np.array([0.3127 / 0.3290, 1.0, (1 - 0.3127 - 0.3290) / 0.3290])


def srgb_to_lab(rgb):
    """CIELAB (L in [0, 100]) of linear sRGB values (..., 3), D65 white.

    >>> np.round(srgb_to_lab(np.array([1.0, 1.0, 1.0])), 2).tolist()  # the 4-digit matrix
    [100.0, 0.01, 0.0]
    """
    xyz = np.asarray(rgb, np.float64) @ SRGB_TO_XYZ.T / D65
    eps, kappa = 216 / 24389, 24389 / 27
    f = np.where(xyz > eps, np.cbrt(np.maximum(xyz, eps)), (kappa * xyz + 16) / 116)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


def delta_e2000(lab1, lab2):
    """CIEDE2000 colour difference of CIELAB colours (..., 3), kL = kC = kH = 1
    (Sharma, Wu & Dalal 2005, equations 1-23; their test pair 1):

    >>> round(float(delta_e2000(np.array([50.0, 2.6772, -79.7751]),
    ...                         np.array([50.0, 0.0, -82.7485]))), 4)
    2.0425
    """
    L1, a1, b1 = np.moveaxis(np.asarray(lab1, np.float64), -1, 0)
    L2, a2, b2 = np.moveaxis(np.asarray(lab2, np.float64), -1, 0)
    c_bar = (np.hypot(a1, b1) + np.hypot(a2, b2)) / 2
    g = 0.5 * (1 - np.sqrt(c_bar ** 7 / (c_bar ** 7 + 25.0 ** 7)))
    a1p, a2p = (1 + g) * a1, (1 + g) * a2
    c1p, c2p = np.hypot(a1p, b1), np.hypot(a2p, b2)
    h1p = np.degrees(np.arctan2(b1, a1p)) % 360
    h2p = np.degrees(np.arctan2(b2, a2p)) % 360
    chroma = c1p * c2p
    dh = h2p - h1p
    dh = np.where(dh > 180, dh - 360, np.where(dh < -180, dh + 360, dh))
    dh = np.where(chroma == 0, 0.0, dh)
    dL, dC = L2 - L1, c2p - c1p
    dH = 2 * np.sqrt(chroma) * np.sin(np.radians(dh) / 2)
    l_bar, cp_bar = (L1 + L2) / 2, (c1p + c2p) / 2
    h_sum = h1p + h2p
    h_bar = np.where(np.abs(h1p - h2p) <= 180, h_sum / 2,
                     np.where(h_sum < 360, (h_sum + 360) / 2, (h_sum - 360) / 2))
    h_bar = np.where(chroma == 0, h_sum, h_bar)
    t = (1 - 0.17 * np.cos(np.radians(h_bar - 30)) + 0.24 * np.cos(np.radians(2 * h_bar))
         + 0.32 * np.cos(np.radians(3 * h_bar + 6)) - 0.20 * np.cos(np.radians(4 * h_bar - 63)))
    d_theta = 30 * np.exp(-(((h_bar - 275) / 25) ** 2))
    r_c = 2 * np.sqrt(cp_bar ** 7 / (cp_bar ** 7 + 25.0 ** 7))
    s_l = 1 + 0.015 * (l_bar - 50) ** 2 / np.sqrt(20 + (l_bar - 50) ** 2)
    s_c = 1 + 0.045 * cp_bar
    s_h = 1 + 0.015 * cp_bar * t
    r_t = -np.sin(np.radians(2 * d_theta)) * r_c
    x, y, z = dL / s_l, dC / s_c, dH / s_h
    return np.sqrt(np.maximum(x * x + y * y + z * z + r_t * y * z, 0.0))


def _exposure(ref, w=None):
    y = np.clip(ref, 0, None) @ SRGB_TO_XYZ[1]
    p = percentile(y, 99, w)
    return 1.0 / p if p > 0 else 1.0


def delta_e2000_map(test, ref, mask=None):
    """Per-pixel CIEDE2000 between two linear sRGB images (H, W), both scaled so that
    the reference's 99th-percentile luminance over ``mask`` maps to Y = 1."""
    test, ref = _check(test, ref)
    k = _exposure(ref, weights(mask, ref.shape))
    return delta_e2000(srgb_to_lab(np.clip(test, 0, None) * k),
                       srgb_to_lab(np.clip(ref, 0, None) * k))


def delta_e2000_mean(test, ref, mask=None):
    return mean(delta_e2000_map(test, ref, mask), weights(mask, np.shape(ref)))


def delta_e2000_p95(test, ref, mask=None):
    return percentile(delta_e2000_map(test, ref, mask), 95, weights(mask, np.shape(ref)))


def _aces_x(t=0.85):
    """The linear value that HDR-FLIP's ACES tone mapper maps to ``t`` (its exposure
    bounds use t = 0.85: Andersson et al. 2021, section 4, and
    ``compute_exposure_params`` of NVIDIA's FLIP)."""
    k0, k1, k2 = 0.6 * 0.6 * 2.51, 0.6 * 0.03, 0.0
    k3, k4, k5 = 0.6 * 0.6 * 2.43, 0.6 * 0.59, 0.14
    c0 = (k1 - k4 * t) / (k0 - k3 * t)
    c1 = (k2 - k5 * t) / (k0 - k3 * t)
    return -0.5 * c0 + np.sqrt((0.5 * c0) ** 2 - c1)


def flip_exposures(ref, w=None):
    """HDR-FLIP's (start, stop, count) of exposures, from the reference's luminance
    over the pixels of ``w``: start = log2(x / max Y), stop = log2(x / median Y),
    count = max(2, ceil(stop - start)), as FLIP computes them over the whole image.
    Over the whole image a black background makes the median 0 and the range some
    24 stops (24 LDR-FLIP evaluations); over the object it is the object's range."""
    y = np.clip(ref, 0, None) @ np.array([0.2126, 0.7152, 0.0722])
    if w is None:       # FLIP's median: the element at n / 2 of the sorted values
        hi, lo = float(np.max(y)), float(np.partition(y.ravel(), y.size // 2)[y.size // 2])
    else:
        hi, lo = float(np.max(np.where(w > 0, y, 0))), percentile(y, 50, w)
    if not hi > 0:
        return 0.0, 0.0, 2
    x = _aces_x()
    start = float(np.log2(x / hi))
    stop = float(np.log2(x / lo)) if lo > 0 else start + 24.0
    stop = max(stop, start)
    return start, stop, int(max(2, np.ceil(stop - start)))


def flip(test, ref, mask=None):
    """Mean HDR-FLIP error in [0, 1] over the pixels of ``mask`` (all by default), its
    exposure range from the reference's luminance there (:func:`flip_exposures`)."""
    import flip_evaluator
    test, ref = _check(test, ref)
    w = weights(mask, ref.shape)
    params = {}
    if w is not None:
        start, stop, count = flip_exposures(ref, w)
        params = {"startExposure": start, "stopExposure": stop, "numExposures": count}
    err, _, _ = flip_evaluator.evaluate(np.clip(ref, 0, None).astype(np.float32),
                                        np.clip(test, 0, None).astype(np.float32), "HDR",
                                        applyMagma=False, parameters=params)
    return mean(np.asarray(err, np.float64).reshape(ref.shape[:2]), w)


def delta_e_without_noise(raw, noise):
    """A mean ΔE2000 with its noise floor taken out: sqrt(max(raw^2 - noise^2, 0)) (ΔE
    is not additive; good when bias or noise dominates).

    >>> delta_e_without_noise(5.0, 3.0), delta_e_without_noise(1.0, 2.0)
    (4.0, 0.0)
    """
    return float(np.sqrt(max(float(raw) ** 2 - float(noise) ** 2, 0.0)))


def denoised(test, ref, var_test, var_ref, noise_test, noise_ref, mask=None,
             delta_e_map=None):
    """The errors of ``test`` against ``ref`` with the noise of both taken out (the
    images independent; ``var_*`` each one's per-pixel variance, ``noise_*`` one
    noise-only image of it, :attr:`brdfkit.render.RenderResult.variance`):

    * relMSE: E[(t - r)^2] = bias^2 + v_t + v_r, so the estimate is the mean of
      ((t - r)^2 - v_t - v_r) / (r^2 + eps) (``relmse``, clipped at 0; ``_estimate``
      unclipped; ``_raw`` and ``_noise`` the two terms; ``_stderr`` over pixels);
    * mean ΔE2000 is not additive: sqrt(max(0, ΔE^2 - ΔE_noise^2)) of the image means,
      ΔE_noise the mean ΔE2000 of r against r plus a noise-only image of both
      variances (``delta_e2000_noise``, the *noise floor*: what two renders of the same
      BSDF at these sample counts differ by); good when bias or noise dominates,
      as :mod:`brdfkit.studies.convergence` does for its bias floors.

    All over the pixels of ``mask`` (all by default), each weighted by its share;
    ``delta_e_map``: the raw ΔE2000 map where the caller has it (same mask)."""
    test, ref = _check(test, ref)
    w = weights(mask, ref.shape)
    norm = ref ** 2 + RELMSE_EPS
    raw = ((test - ref) ** 2 / norm).mean(axis=-1)
    noise = ((np.asarray(var_test, np.float64) + np.asarray(var_ref, np.float64))
             / norm).mean(axis=-1)
    est, stderr = mean_stderr(raw - noise, w)
    de_raw = (mean(delta_e_map, w) if delta_e_map is not None
              else delta_e2000_mean(test, ref, mask))
    de_noise = delta_e2000_mean(ref + np.asarray(noise_test, np.float64)
                                + np.asarray(noise_ref, np.float64), ref, mask)
    return {"relmse": max(est, 0.0), "relmse_estimate": est, "relmse_raw": mean(raw, w),
            "relmse_noise": mean(noise, w), "relmse_stderr": stderr,
            "delta_e2000_mean": delta_e_without_noise(de_raw, de_noise),
            "delta_e2000_mean_raw": de_raw, "delta_e2000_noise": de_noise}


METRICS = {"relmse": relmse, "rmse": rmse, "delta_e2000_mean": delta_e2000_mean,
           "delta_e2000_p95": delta_e2000_p95, "flip": flip}


def compare(test, ref, metrics=tuple(METRICS), delta_e_map=None, mask=None):
    """``{metric name: value}`` for ``test`` against ``ref``, over the pixels of
    ``mask`` (all by default).  The CIEDE2000 map is computed once for both of its
    statistics (or given, as ``delta_e_map``, computed with the same mask)."""
    out = {}
    w = weights(mask, np.shape(ref))
    for name in metrics:
        if name in ("delta_e2000_mean", "delta_e2000_p95"):
            if delta_e_map is None:
                delta_e_map = delta_e2000_map(test, ref, mask)
            out[name] = (mean(delta_e_map, w) if name.endswith("mean")
                         else percentile(delta_e_map, 95, w))
        else:
            out[name] = METRICS[name](test, ref, mask=mask)
    return out
