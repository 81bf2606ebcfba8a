"""Helmholtz reciprocity: f(wi, wo) = f(wo, wi), with f = eval / cos(theta_o).

Pairs are drawn uniformly over the upper hemisphere; a tenth have wi, wo or
both within 1e-3 rad of grazing, and a thirtieth have wo within 1e-4 to 0.3 rad
of the mirror direction of wi, where glossy lobes peak.  The threshold is set by float32
precision at each pair, not by any BSDF's results: a reciprocal BSDF evaluated
in float32 may differ from itself by as much as its value changes when both
directions move by a few float32 ulps.  That local noise floor is measured by
evaluating f twice more at directions rotated by ``PERTURBATION`` rad in random
directions (this also exposes cancellation inside the BSDF, such as a half
vector of nearly opposite directions), and a pair fails when its asymmetry
exceeds ``SAFETY`` times the larger change plus ``RELATIVE_FLOOR`` times f plus
``COSINE_ULPS`` ulps of 1 relative to the smaller cosine, times f: a cosine
computed as a dot product of unit vectors carries an absolute error of a few
ulps, so a factor of f that depends on a cosine c near grazing is known only to
a relative eps/c.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from . import query
from .record import CheckResult

#: Rotation applied to probe float32 sensitivity: 64 ulp of 1.0 in float32.
PERTURBATION = 64 * 2.0 ** -24
#: Factor on the measured float sensitivity.
SAFETY = 8.0
#: Relative error allowed everywhere: about 100 float32 roundings.
RELATIVE_FLOOR = 100 * 2.0 ** -24

#: Absolute error, in ulps of 1, of a cosine computed inside a BSDF.
COSINE_ULPS = 8.0

TWO_PI = float(2 * np.pi)


def _hemisphere(u, v):
    return query.spherical_jit(dr.acos(u), TWO_PI * v)


def _grazing(u, v):
    return query.spherical_jit(float(np.pi / 2) - 1e-3 * u, TWO_PI * v)


def _rotate(w, angle, u):
    """``w`` rotated by ``angle`` (rad) toward the tangent direction at azimuth 2 pi u."""
    frame = mi.Frame3f(w)
    s, c = dr.sincos(TWO_PI * u)
    sa, ca = dr.sincos(angle)
    return w * ca + (frame.s * c + frame.t * s) * sa


def _upper(w):
    return mi.Vector3f(w.x, w.y, dr.abs(w.z))


def random_pairs(count, seed, batch):
    """(wi, wo) as mi.Vector3f for ``count`` pairs (see the module docstring)."""
    u = query.uniforms(count, 8, seed, stream=100 + batch)
    idx = dr.arange(mi.UInt32, count)
    k = count // 30
    wi, wo = _hemisphere(u[0], u[1]), _hemisphere(u[2], u[3])
    graze_i = (idx < k) | ((idx >= 2 * k) & (idx < 3 * k))
    graze_o = (idx >= k) & (idx < 3 * k)
    wi = dr.select(graze_i, _grazing(u[4], u[5]), wi)
    wo = dr.select(graze_o, _grazing(u[6], u[7]), wo)
    near_mirror = (idx >= 3 * k) & (idx < 4 * k)
    lo, hi = float(np.log(1e-4)), float(np.log(0.3))
    angle = dr.exp(lo + (hi - lo) * u[4])
    mirrored = _upper(_rotate(mi.Vector3f(-wi.x, -wi.y, wi.z), angle, u[5]))
    return wi, dr.select(near_mirror, mirrored, wo)


def brdf(bsdf, wi, wo, mode="radiance"):
    """f(wi, wo) = eval / cos(theta_o) per channel (Dr.Jit); 0 where cos(theta_o) <= 0."""
    f = query.evaluate_jit(bsdf, wi, wo, mode)
    cos_o = wo.z
    return [dr.select(cos_o > 0, f[c] / dr.select(cos_o > 0, cos_o, 1.0), 0.0)
            for c in range(len(f))]


def reciprocity(bsdf, pairs=1_000_000, seed=0, batch=1 << 20):
    """Check f(wi, wo) = f(wo, wi) over ``pairs`` random direction pairs.

    Returns
    -------
    CheckResult
        figures: ``max_rel_error`` and ``rms_rel_error`` of |f(wi,wo) - f(wo,wi)| /
        max(f(wi,wo), f(wo,wi)); ``worst_pair`` (theta/phi in degrees and both
        values); ``violations`` (pairs beyond the float32 threshold).
    """
    query.require_jit()
    max_rel, sum_sq, count, violations, non_finite = 0.0, 0.0, 0, 0, 0
    worst, worst_excess = None, -np.inf
    for b, start in enumerate(range(0, pairs, batch)):
        n = min(batch, pairs - start)
        wi, wo = random_pairs(n, seed, b)
        u = query.uniforms(n, 4, seed, stream=200 + b)
        a, r = brdf(bsdf, wi, wo), brdf(bsdf, wo, wi)
        n1 = brdf(bsdf, _upper(_rotate(wi, PERTURBATION, u[0])),
                  _upper(_rotate(wo, PERTURBATION, u[1])))
        n2 = brdf(bsdf, _upper(_rotate(wi, PERTURBATION, u[2])),
                  _upper(_rotate(wo, PERTURBATION, u[3])))
        rel, excess, finite = mi.Float(0.0), mi.Float(0.0), mi.Bool(True)
        cos_min = dr.maximum(dr.minimum(wi.z, wo.z), 1e-7)
        floor = RELATIVE_FLOOR + COSINE_ULPS * 2.0 ** -24 / cos_min
        for c in range(len(a)):
            scale = dr.maximum(dr.abs(a[c]), dr.abs(r[c]))
            diff = dr.abs(a[c] - r[c])
            ok = dr.isfinite(diff) & dr.isfinite(scale)
            finite &= ok
            sensitivity = dr.maximum(dr.abs(n1[c] - a[c]), dr.abs(n2[c] - a[c]))
            allowed = SAFETY * sensitivity + floor * scale + 1e-30
            rel = dr.maximum(rel, dr.select(ok & (scale > 0), diff / scale, 0.0))
            excess = dr.maximum(excess, dr.select(ok & dr.isfinite(allowed),
                                                  diff / allowed, 0.0))
        dr.eval(rel, excess, finite)
        non_finite += int(dr.count(~finite)[0])
        violations += int(dr.count(excess > 1)[0])
        max_rel = max(max_rel, float(dr.max(rel)[0]))
        sum_sq += float(dr.sum(mi.Float64(rel) * mi.Float64(rel))[0])
        count += n
        i = int(dr.argmax(excess)[0])
        if float(excess[i]) > worst_excess:
            worst_excess = float(excess[i])
            vi = [float(x[i]) for x in (wi.x, wi.y, wi.z)]
            vo = [float(x[i]) for x in (wo.x, wo.y, wo.z)]
            worst = {"wi_theta_deg": float(np.degrees(np.arccos(np.clip(vi[2], -1, 1)))),
                     "wi_phi_deg": float(np.degrees(np.arctan2(vi[1], vi[0]))),
                     "wo_theta_deg": float(np.degrees(np.arccos(np.clip(vo[2], -1, 1)))),
                     "wo_phi_deg": float(np.degrees(np.arctan2(vo[1], vo[0]))),
                     "f_wi_wo": max(float(x[i]) for x in a),
                     "f_wo_wi": max(float(x[i]) for x in r),
                     "rel_error": float(rel[i]), "allowed_ratio": worst_excess}
    rms = (sum_sq / max(count, 1)) ** 0.5
    passed = violations == 0
    summary = f"max rel. asymmetry {max_rel:.2e}, {violations} of {count} pairs beyond float32"
    if non_finite:
        summary += f"; {non_finite} non-finite pairs skipped (see the finite check)"
    return CheckResult(
        "reciprocity", passed, summary,
        threshold={"perturbation_rad": PERTURBATION, "safety": SAFETY,
                   "relative_floor": RELATIVE_FLOOR, "cosine_ulps": COSINE_ULPS,
                   "why": "per pair: asymmetry <= safety * (largest f change of two random "
                          "rotations of both directions by 64 float32 ulp) + (relative_floor + "
                          "cosine_ulps * eps / min(cos_i, cos_o)) * f, eps = 2^-24"},
        figures={"max_rel_error": max_rel, "rms_rel_error": rms, "violations": violations,
                 "pairs": count, "non_finite_pairs": non_finite, "worst_pair": worst})
