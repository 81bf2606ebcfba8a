"""Directional albedo rho(theta_i) = integral of f cos(theta_o) d(omega_o), two ways.

* **quadrature** of ``eval`` over the sphere on a midpoint grid of a
  :class:`~brdfkit.validate.domain.LobeDomain` fitted to the lobe (so exponent
  10^4 Phong and alpha = 0.01 GGX are resolved), with the cells the horizon
  cuts subdivided, at two resolutions h and 2h.  The midpoint error is then
  O(h^2), so the estimate is their Richardson extrapolation, and the stated
  quadrature error is their whole difference (about 3x the fine grid's error
  and far more than the extrapolation's).
* **Monte Carlo** mean of ``sample`` weights, with its standard error.

The check fails where rho exceeds 1 beyond the stated error in any channel, or
where the two estimates disagree beyond z * stderr + quadrature error (z from
the Šidák-corrected significance): that is how a wrong sample weight or a wrong
``eval`` shows.  The energy loss 1 - rho is reported too.  BSDFs with delta
components have no ``eval`` to integrate: for them only the Monte Carlo curve is
reported and checked against 1.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from . import domain, query
from .record import CheckResult, one_sided_z, sidak, two_sided_z

DEFAULT_ANGLES = tuple(np.linspace(0.0, 89.0, 16))

#: Transport mode of the queries.  In importance transport Mitsuba's ``wi`` is
#: the direction toward the light, so the integral over ``wo`` is the fraction of
#: the light arriving from ``wi`` that leaves the surface: energy conservation.
#: (In radiance transport ``wi`` is the viewer; for a reciprocal BSDF the two
#: agree, for a non-reciprocal one only this one is the energy balance.)
MODE = "importance"


def tests_in(angles=DEFAULT_ANGLES):
    """Number of statistical tests this check runs (for the material's Šidák split)."""
    return 2 * len(angles)


def _has_delta(bsdf):
    return bool(bsdf.m_flags & int(mi.BSDFFlags.Delta))


def _finite_or_zero(spectrum):
    """(spectrum with non-finite channels set to 0, count of non-finite values)."""
    bad = 0
    out = []
    for c in range(len(spectrum)):
        ok = dr.isfinite(spectrum[c])
        bad += int(dr.count(~ok)[0]) if dr.is_array_v(dr.count(~ok)) else int(dr.count(~ok))
        out.append(dr.select(ok, spectrum[c], 0.0))
    return out, bad


def monte_carlo(bsdf, angles, samples, seed, mode=MODE):
    """Per angle: mean weight (A, C), its standard error (A, C), and the samples.

    The samples are kept in Dr.Jit: ``{"wo", "pdf", "value", "non_finite"}`` with
    ``value`` the largest channel of weight * pdf (= f cos, where the pdf is right).
    """
    n_a = len(angles)
    idx = dr.arange(mi.UInt32, n_a * samples)
    theta = dr.gather(mi.Float, mi.Float(np.radians(angles)), idx // samples)
    wi = query.spherical_jit(theta, mi.Float(0.0))
    u1, u2x, u2y = query.uniforms(n_a * samples, 3, seed, stream=1)
    bs, weight = query.sample_jit(bsdf, wi, u1, mi.Point2f(u2x, u2y), mode)
    w, bad = _finite_or_zero(weight)
    mean = np.stack([np.array(dr.block_sum(mi.Float64(x), samples)) for x in w], -1) / samples
    sq = np.stack([np.array(dr.block_sum(mi.Float64(x) * mi.Float64(x), samples)) for x in w],
                  -1) / samples
    var = np.maximum(sq - mean ** 2, 0) * samples / (samples - 1)
    value = query.channel_max(mi.Spectrum(*w) if mi.is_spectral else mi.Color3f(*w)) * bs.pdf
    value = dr.select(dr.isfinite(value), value, 0.0)
    return mean, np.sqrt(var / samples), {"wo": bs.wo, "value": value, "non_finite": bad}


def fitted_domains(bsdf, angles, s, samples, mode=MODE):
    """A LobeDomain per angle, centred where the sampled ``eval`` peaks."""
    n_a = len(angles)
    peak = dr.block_reduce(dr.ReduceOp.Max, s["value"], samples)
    idx = dr.arange(mi.UInt32, n_a * samples)
    is_peak = s["value"] == dr.gather(mi.Float, peak, idx // samples)
    first = dr.block_reduce(dr.ReduceOp.Min, dr.select(is_peak, idx, 0xFFFFFFFF), samples)
    wo = np.array(dr.gather(mi.Vector3f, s["wo"], first), dtype=np.float64).T.reshape(-1, 3)
    peak = np.array(peak)
    centers = [wo[a] if peak[a] > 0 else np.array([0.0, 0, 1]) for a in range(n_a)]
    pts = [domain.probe_points(c) for c in centers]
    wi = np.repeat(query.incident(angles), len(pts[0]) + 1, axis=0)
    wo_probe = np.concatenate([np.vstack([c, p]) for c, p in zip(centers, pts)])
    f = query.evaluate(bsdf, wi, wo_probe, mode).max(axis=0).reshape(n_a, -1)
    return [domain.fit(c, f[a, 0], f[a, 1:]) for a, c in enumerate(centers)]


def quadrature(bsdf, angles, domains, n_s, mode=MODE, counts=None):
    """Per angle, the integral of eval over the sphere on an n_s x 2 n_s grid, (A, C).

    Non-finite values count as 0 (and are counted in ``counts["non_finite"]``):
    they are the finite check's business, and would otherwise hide the energy.
    """
    out = []
    for theta, dom in zip(angles, domains):
        p, area = dom.quadrature_points(n_s)
        wo = mi.Vector3f(dom.forward(p))
        t = np.radians(theta)
        wi = mi.Vector3f(dr.opaque(mi.Float, np.sin(t)), 0.0, dr.opaque(mi.Float, np.cos(t)))
        wi = dr.zeros(mi.Vector3f, dr.width(wo)) + wi
        f, bad = _finite_or_zero(query.evaluate_jit(bsdf, wi, wo, mode))
        if counts is not None:
            counts["non_finite"] = counts.get("non_finite", 0) + bad
        weight = dom.jacobian(p) * area
        out.append([float(dr.sum(mi.Float64(x) * weight)[0]) for x in f])
    return np.array(out)


def energy(bsdf, angles=DEFAULT_ANGLES, samples=1 << 16, resolution=256, seed=0,
           significance=0.01, mode=MODE):
    """Check that albedo <= 1 and that ``eval`` and ``sample`` agree on it.

    Parameters
    ----------
    bsdf : mitsuba.BSDF
    angles : sequence of float
        Incident polar angles in degrees, each in [0, 90).
    samples : int
        Monte Carlo samples per angle.
    resolution : int
        Quadrature rows (the fine grid is ``resolution`` x 2 ``resolution``).
    seed : int
    significance : float
        For all of this check's tests together (Šidák-split over them).
    mode : {"importance", "radiance"}
        Transport mode of the queries; see :data:`MODE`.

    Returns
    -------
    CheckResult
        ``figures["albedo"]`` is a list of ``{"theta_deg", "quadrature",
        "monte_carlo", "stderr", "quadrature_error", "energy_loss"}`` for the
        channel with the largest albedo, ``"channels"`` has all channels.
    """
    query.require_jit()
    angles = [float(a) for a in angles]
    mc, se, s = monte_carlo(bsdf, angles, samples, seed, mode)
    alpha = sidak(significance, tests_in(angles))
    z_two, z_one = two_sided_z(alpha), one_sided_z(alpha)
    delta = _has_delta(bsdf)
    counts = {}
    if delta:
        quad, qerr = np.full_like(mc, np.nan), np.zeros_like(mc)
    else:
        doms = fitted_domains(bsdf, angles, s, samples, mode)
        fine = quadrature(bsdf, angles, doms, resolution, mode, counts)
        coarse = quadrature(bsdf, angles, doms, resolution // 2, mode, counts)
        # Midpoint error is O(h^2) once the horizon cells are refined: Richardson.
        quad = fine + (fine - coarse) / 3
        qerr = np.abs(fine - coarse) + 1e-6 * np.abs(fine) + 1e-7
    # Float noise floor: float32 values (relative 6e-8 each) and the cells the
    # horizon cuts give relative errors of a few 1e-6; allow 2e-5.
    floor = 2e-5 * np.abs(mc) + 1e-6
    gain_mc = mc - 1 > z_one * se + floor
    gain_q = np.zeros_like(mc, bool) if delta else quad - 1 > qerr
    disagree = np.zeros_like(mc, bool) if delta else \
        np.abs(quad - mc) > z_two * se + qerr + floor
    bad = gain_mc | gain_q | disagree
    ch = np.nanargmax(np.where(np.isnan(quad), mc, quad), axis=1)
    rows = []
    for a, theta in enumerate(angles):
        c = ch[a]
        rho = mc[a, c] if delta else quad[a, c]
        rows.append({"theta_deg": theta, "quadrature": None if delta else float(quad[a, c]),
                     "monte_carlo": float(mc[a, c]), "stderr": float(se[a, c]),
                     "quadrature_error": float(qerr[a, c]), "energy_loss": float(1 - rho),
                     "gains_energy": bool(gain_mc[a].any() or gain_q[a].any()),
                     "estimates_disagree": bool(disagree[a].any())})
    worst = max(rows, key=lambda r: r["quadrature"] if r["quadrature"] is not None
                else r["monte_carlo"])
    passed = not bad.any()
    reasons = []
    if (gain_mc | gain_q).any():
        reasons.append("albedo > 1 at " + ", ".join(
            f"{r['theta_deg']:.0f}" for r in rows if r["gains_energy"]) + " deg")
    if disagree.any():
        reasons.append("eval and sample disagree at " + ", ".join(
            f"{r['theta_deg']:.0f}" for r in rows if r["estimates_disagree"]) + " deg")
    non_finite = s["non_finite"] + counts.get("non_finite", 0)
    if non_finite:
        reasons.append(f"{non_finite} non-finite values ignored (see the finite check)")
    summary = (f"max albedo {worst['quadrature'] if not delta else worst['monte_carlo']:.4f}"
               f" at {worst['theta_deg']:.0f} deg") + ("; " + "; ".join(reasons) if reasons else "")
    return CheckResult(
        "energy", passed, summary,
        threshold={"significance_per_test": alpha, "z_two_sided": z_two, "z_one_sided": z_one,
                   "why": "albedo must not exceed 1 by more than z*stderr (Monte Carlo) or "
                          "the quadrature error; quadrature and Monte Carlo must agree within "
                          "z*stderr + quadrature error; z from the Šidák-corrected significance"},
        figures={"albedo": rows, "max_albedo": float(worst["quadrature"] if not delta
                                                     else worst["monte_carlo"]),
                 "channels": {"quadrature": quad.tolist(), "monte_carlo": mc.tolist(),
                              "stderr": se.tolist(), "quadrature_error": qerr.tolist()},
                 "samples_per_angle": samples, "mode": mode, "resolution": resolution,
                 "non_finite_values": non_finite,
                 "delta_components": delta,
                 "domains": [] if delta else [repr(d) for d in doms]})
