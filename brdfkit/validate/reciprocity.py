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
exceeds ``SAFETY`` times the larger change plus ``RELATIVE_FLOOR`` times f.
"""

import numpy as np

from . import query
from .record import CheckResult

#: Rotation applied to probe float32 sensitivity: 64 ulp of 1.0 in float32.
PERTURBATION = 64 * 2.0 ** -24
#: Factor on the measured float sensitivity.
SAFETY = 8.0
#: Relative error allowed everywhere: about 100 float32 roundings.
RELATIVE_FLOOR = 100 * 2.0 ** -24


def random_pairs(count, gen):
    """(wi, wo) arrays of ``count`` upper-hemisphere directions, with near-grazing ones."""
    def hemisphere(n):
        z = gen.random(n)
        phi = 2 * np.pi * gen.random(n)
        return query.spherical(np.arccos(z), phi)

    wi, wo = hemisphere(count), hemisphere(count)
    k = count // 30
    for arr, sl in ((wi, slice(0, k)), (wo, slice(k, 2 * k)), (wi, slice(2 * k, 3 * k)),
                    (wo, slice(2 * k, 3 * k))):
        n = sl.stop - sl.start
        arr[sl] = query.spherical(np.pi / 2 - 1e-3 * gen.random(n), 2 * np.pi * gen.random(n))
    sl = slice(3 * k, 4 * k)
    mirror = wi[sl] * np.array([-1.0, -1.0, 1.0])
    angle = np.exp(gen.uniform(np.log(1e-4), np.log(0.3), k))
    wo[sl] = _rotate(mirror, angle, gen)
    wo[sl, 2] = np.abs(wo[sl, 2])
    return wi, wo


def _rotate(w, angle, gen):
    """``w`` rotated by ``angle`` (rad) toward random tangent directions."""
    t = gen.normal(size=w.shape)
    t -= np.einsum("ij,ij->i", t, w)[:, None] * w
    t /= np.maximum(np.linalg.norm(t, axis=1), 1e-30)[:, None]
    angle = np.broadcast_to(angle, len(w))[:, None]
    return w * np.cos(angle) + t * np.sin(angle)


def _nudge(w, gen):
    out = _rotate(w, PERTURBATION, gen)
    out[:, 2] = np.abs(out[:, 2])
    return out


def brdf(bsdf, wi, wo, mode="radiance"):
    """f(wi, wo) = eval / cos(theta_o) as (C, N); 0 where cos(theta_o) <= 0."""
    f = query.evaluate(bsdf, wi, wo, mode)
    cos_o = np.asarray(wo, np.float32)[:, 2].astype(np.float64)
    return np.where(cos_o > 0, f / np.where(cos_o > 0, cos_o, 1), 0.0)


def reciprocity(bsdf, pairs=1_000_000, seed=0, batch=250_000):
    """Check f(wi, wo) = f(wo, wi) over ``pairs`` random direction pairs.

    Returns
    -------
    CheckResult
        figures: ``max_rel_error`` and ``rms_rel_error`` of |f(wi,wo) - f(wo,wi)| /
        max(f(wi,wo), f(wo,wi)); ``worst_pair`` (theta/phi in degrees and both
        values); ``violations`` (pairs beyond the float32 threshold).
    """
    query.require_jit()
    gen = query.rng(seed)
    max_rel, sum_sq, count, violations, non_finite = 0.0, 0.0, 0, 0, 0
    worst = None
    worst_excess = -np.inf
    for start in range(0, pairs, batch):
        n = min(batch, pairs - start)
        wi, wo = random_pairs(n, gen)
        a, b = brdf(bsdf, wi, wo), brdf(bsdf, wo, wi)
        sensitivity = np.maximum(np.abs(brdf(bsdf, _nudge(wi, gen), _nudge(wo, gen)) - a),
                                 np.abs(brdf(bsdf, _nudge(wi, gen), _nudge(wo, gen)) - a))
        scale = np.maximum(np.abs(a), np.abs(b))
        diff = np.abs(a - b)
        finite = np.isfinite(diff) & np.isfinite(scale)
        non_finite += int((~finite.all(axis=0)).sum())
        rel = np.where(finite & (scale > 0), diff / np.where(scale > 0, scale, 1), 0.0)
        allowed = SAFETY * sensitivity + RELATIVE_FLOOR * scale + 1e-30
        excess = np.where(finite, diff / allowed, 0.0).max(axis=0)
        rel = rel.max(axis=0)
        violations += int((excess > 1).sum())
        max_rel = max(max_rel, float(rel.max()))
        sum_sq += float((rel ** 2).sum())
        count += n
        i = int(np.argmax(excess))
        if excess[i] > worst_excess:
            worst_excess = excess[i]
            worst = {"wi_theta_deg": float(np.degrees(np.arccos(np.clip(wi[i, 2], -1, 1)))),
                     "wi_phi_deg": float(np.degrees(np.arctan2(wi[i, 1], wi[i, 0]))),
                     "wo_theta_deg": float(np.degrees(np.arccos(np.clip(wo[i, 2], -1, 1)))),
                     "wo_phi_deg": float(np.degrees(np.arctan2(wo[i, 1], wo[i, 0]))),
                     "f_wi_wo": float(a[:, i].max()), "f_wo_wi": float(b[:, i].max()),
                     "rel_error": float(rel[i]), "allowed_ratio": float(excess[i])}
    rms = (sum_sq / max(count, 1)) ** 0.5
    passed = violations == 0
    summary = f"max rel. asymmetry {max_rel:.2e}, {violations} of {count} pairs beyond float32"
    if non_finite:
        summary += f"; {non_finite} non-finite pairs skipped (see the finite check)"
    return CheckResult(
        "reciprocity", passed, summary,
        threshold={"perturbation_rad": PERTURBATION, "safety": SAFETY,
                   "relative_floor": RELATIVE_FLOOR,
                   "why": "per pair: asymmetry <= safety * (largest f change of two random "
                          "rotations of both directions by 64 float32 ulp) + relative_floor * f; the floor is about "
                          "100 float32 roundings"},
        figures={"max_rel_error": max_rel, "rms_rel_error": rms, "violations": violations,
                 "pairs": count, "non_finite_pairs": non_finite, "worst_pair": worst})
