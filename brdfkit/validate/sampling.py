"""Does ``sample`` draw what ``pdf`` says, and is its weight ``eval / pdf``?

* **chi-square**: :class:`mitsuba.chi2.ChiSquareTest` at each incident angle,
  on a :class:`~brdfkit.validate.domain.LobeDomain` fitted to the sampled pdf's
  peak (with its Jacobian folded into the pdf) so that a correct exponent-10^4
  lobe fills many histogram cells instead of one, and with ``ires`` trapezoid
  points per cell side.  p-values are judged at the Šidák-corrected level.
* **pdf consistency**: ``sample().pdf`` against ``pdf(wo)``.
* **weight consistency**: the sample weight against ``eval(wo) / sample().pdf``.
  Mitsuba's own ``BSDFAdapter`` uses the weight only as a mask, so a wrong
  weight passes its chi-square test; this catches it.

The histogram counts valid samples (non-zero weight).  Some samplers (Mitsuba's
``roughplastic``) draw directions below the horizon, return them with zero
weight and report their density in ``pdf()``; others (``roughconductor``, the
brdfkit plugins) report 0 there.  Both are consistent, so for a BSDF without
transmission the chi-square test compares valid samples against ``pdf()`` on
the upper hemisphere only.

A sample "mismatches" when the two values differ by more than ``REL_TOL`` of
the larger (float32 arithmetic done in another order, with cancellation near
grazing, stays far below that); the check fails when more than
``ALLOWED_FRACTION`` of the samples with non-zero weight mismatch.
"""

import drjit as dr
import mitsuba as mi
import numpy as np
from mitsuba.chi2 import ChiSquareTest

from . import domain, query
from .record import CheckResult, sidak

DEFAULT_ANGLES = (0.0, 45.0, 80.0)
REL_TOL = 1e-3
ALLOWED_FRACTION = 1e-3


def tests_in(angles=DEFAULT_ANGLES):
    """Number of statistical tests this check runs (for the material's Šidák split)."""
    return len(angles)


class _ChiSquareDomain:
    """A LobeDomain in the interface ``mitsuba.chi2.ChiSquareTest`` expects."""

    def __init__(self, lobe):
        self.lobe = lobe

    def bounds(self):
        (x0, y0), (x1, y1) = self.lobe.bounds
        return mi.ScalarBoundingBox2f([x0, y0], [x1, y1])

    def aspect(self):
        return 2

    def map_forward(self, p):
        w = self.lobe.forward(np.array(p, dtype=np.float64).T)
        return query.directions(w)

    def map_backward(self, w):
        p = self.lobe.backward(np.array(w, dtype=np.float64).T).astype(np.float32)
        return mi.Vector2f(p[:, 0], p[:, 1])


def fit_domain(bsdf, theta, gen, probes=1 << 16):
    """The LobeDomain centred where the sampled pdf peaks at incidence ``theta``."""
    wi = np.repeat(query.incident([theta]), probes, axis=0)
    s = query.sample(bsdf, wi, gen.random(probes), gen.random((probes, 2)))
    ok = np.isfinite(s["pdf"]) & (np.abs(s["weight"]).max(axis=0) > 0)
    if not ok.any():
        return domain.LobeDomain()
    pdf = np.where(ok, s["pdf"], 0)
    center = s["wo"][int(np.argmax(pdf))]
    pts = domain.probe_points(center)
    wi = np.repeat(query.incident([theta]), len(pts) + 1, axis=0)
    _, probed = query.eval_pdf(bsdf, wi, np.vstack([center, pts]))
    return domain.fit(center, probed[0], probed[1:])


def chi_square(bsdf, theta, lobe, samples, res, ires, seed, alpha=0.01):
    """p-value of the chi-square test at incidence ``theta`` (and the test object)."""
    dom = _ChiSquareDomain(lobe)
    ctx = mi.BSDFContext()
    wi = query.incident([theta])[0]

    def sample_func(u):
        si = query.interaction(mi.Vector3f(*[dr.full(mi.Float, float(c), dr.width(u))
                                             for c in wi]))
        bs, weight = bsdf.sample(ctx, si, u[0], mi.Point2f(u[1], u[2]))
        dead = dr.all(weight == 0)
        # A zero-weight sample is no sample: its direction may be anything (Mitsuba's
        # samplers return NaN there), so park it at the normal with weight 0.
        wo = dr.select(dead, mi.Vector3f(0, 0, 1), bs.wo)
        return wo, dr.select(dead, 0.0, 1.0)

    reflection_only = not bsdf.m_flags & int(mi.BSDFFlags.Transmission)

    def pdf_func(wo):
        n = dr.width(wo)
        si = query.interaction(mi.Vector3f(*[dr.full(mi.Float, float(c), n) for c in wi]))
        pdf = np.array(bsdf.pdf(ctx, si, wo), dtype=np.float64)
        if reflection_only:     # see the module docstring: valid samples only
            pdf = np.where(np.array(wo.z) > 0, pdf, 0.0)
        jac = lobe.jacobian(lobe.backward(np.array(wo, dtype=np.float64).T))
        return mi.Float((pdf * jac).astype(np.float32))

    test = ChiSquareTest(domain=dom, sample_func=sample_func, pdf_func=pdf_func,
                         sample_dim=3, sample_count=samples, res=res, ires=ires, seed=seed)
    test.run(significance_level=alpha, test_count=1, quiet=True)
    p = float(test.p_value[0]) if dr.is_array_v(test.p_value) else float(test.p_value)
    return (0.0 if test.fail else p), test


def consistency(bsdf, theta, gen, count=1 << 16):
    """Fractions of samples whose pdf, and whose weight, disagree with pdf() and eval()."""
    wi = np.repeat(query.incident([theta]), count, axis=0)
    s = query.sample(bsdf, wi, gen.random(count), gen.random((count, 2)))
    value, pdf = query.eval_pdf(bsdf, wi, s["wo"])
    live = (np.abs(s["weight"]).max(axis=0) > 0) & (s["pdf"] > 0)
    n = max(int(live.sum()), 1)

    def mismatch(a, b):
        scale = np.maximum(np.abs(a), np.abs(b))
        bad = ~(np.abs(a - b) <= REL_TOL * scale + 1e-30)
        return bad if bad.ndim == 1 else bad.any(axis=0)

    expected_weight = value / np.where(s["pdf"] > 0, s["pdf"], 1)
    pdf_bad = mismatch(s["pdf"], pdf) & live
    weight_bad = mismatch(s["weight"], expected_weight) & live
    return float(pdf_bad.sum() / n), float(weight_bad.sum() / n)


def sampling(bsdf, angles=DEFAULT_ANGLES, samples=1_000_000, res=101, ires=12, seed=0,
             significance=0.01):
    """Chi-square test of ``sample`` against ``pdf``, and pdf/weight consistency.

    Returns
    -------
    CheckResult
        figures: ``p_values`` (one per angle), ``significance_per_test``,
        ``pdf_mismatch_fraction`` and ``weight_mismatch_fraction`` per angle,
        the fitted ``domains``.
    """
    query.require_jit()
    angles = [float(a) for a in angles]
    if bsdf.m_flags & int(mi.BSDFFlags.Delta):
        return CheckResult("sampling", True, "skipped: delta components have no pdf to test",
                           figures={"p_values": [], "skipped": True})
    gen = query.rng(seed)
    alpha = sidak(significance, tests_in(angles))
    rows = []
    for i, theta in enumerate(angles):
        lobe = fit_domain(bsdf, theta, gen)
        p, test = chi_square(bsdf, theta, lobe, samples, res, ires,
                             seed=(int(seed) * 7919 + i) & 0xFFFFFFFF, alpha=alpha)
        pdf_bad, weight_bad = consistency(bsdf, theta, gen)
        rows.append({"theta_deg": theta, "p_value": p, "domain": repr(lobe),
                     "chi2_failed_sanity": bool(test.fail),
                     "pdf_mismatch_fraction": pdf_bad, "weight_mismatch_fraction": weight_bad,
                     "messages": test.messages.strip().splitlines()[-3:]})
    chi_ok = all(r["p_value"] >= alpha for r in rows)
    pdf_ok = all(r["pdf_mismatch_fraction"] <= ALLOWED_FRACTION for r in rows)
    weight_ok = all(r["weight_mismatch_fraction"] <= ALLOWED_FRACTION for r in rows)
    reasons = ([] if chi_ok else ["chi-square rejects sampling"]) + \
        ([] if pdf_ok else ["pdf() != sample().pdf"]) + \
        ([] if weight_ok else ["weight != eval/pdf"])
    pmin = min(r["p_value"] for r in rows)
    summary = f"min p-value {pmin:.3g} (level {alpha:.2g})" + \
        ("; " + "; ".join(reasons) if reasons else "")
    return CheckResult(
        "sampling", chi_ok and pdf_ok and weight_ok, summary,
        threshold={"significance_per_test": alpha, "rel_tol": REL_TOL,
                   "allowed_fraction": ALLOWED_FRACTION,
                   "why": "chi-square at the Šidák-corrected level; pdf and weight may differ "
                          "from pdf() and eval()/pdf by float32 rounding (rel_tol) in at most "
                          "allowed_fraction of the samples"},
        figures={"p_values": [r["p_value"] for r in rows], "angles": angles, "per_angle": rows,
                 "samples": samples, "res": res, "ires": ires})
