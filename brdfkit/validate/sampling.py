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

import re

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
        return mi.Vector3f(self.lobe.forward(mi.Vector2d(p)))

    def map_backward(self, w):
        return mi.Vector2f(self.lobe.backward(mi.Vector3d(w)))


def _incident_jit(theta, n):
    t = np.radians(theta)
    wi = mi.Vector3f(dr.opaque(mi.Float, np.sin(t)), 0.0, dr.opaque(mi.Float, np.cos(t)))
    return dr.zeros(mi.Vector3f, n) + wi


def _live(weight, pdf):
    return (query.channel_max(dr.abs(weight)) > 0) & (pdf > 0) & dr.isfinite(pdf)


def fit_domain(bsdf, theta, gen, probes=1 << 16):
    """The LobeDomain centred where the sampled pdf peaks at incidence ``theta``."""
    seed = int(gen.integers(1 << 31))
    u1, u2x, u2y = query.uniforms(probes, 3, seed, stream=2)
    bs, weight = query.sample_jit(bsdf, _incident_jit(theta, probes), u1,
                                  mi.Point2f(u2x, u2y))
    pdf = dr.select(_live(weight, bs.pdf), bs.pdf, 0.0)
    best = int(dr.argmax(pdf)[0])
    if not float(pdf[best]) > 0:
        return domain.LobeDomain()
    center = np.array([float(bs.wo.x[best]), float(bs.wo.y[best]), float(bs.wo.z[best])])
    pts = domain.probe_points(center)
    wi = np.repeat(query.incident([theta]), len(pts) + 1, axis=0)
    _, probed = query.eval_pdf(bsdf, wi, np.vstack([center, pts]))
    return domain.fit(center, probed[0], probed[1:])


def chi_square(bsdf, theta, lobe, samples, res, ires, seed, alpha=0.01):
    """p-value of the chi-square test at incidence ``theta`` (and the test object)."""
    dom = _ChiSquareDomain(lobe)
    ctx = mi.BSDFContext()

    def sample_func(u):
        si = query.interaction(_incident_jit(theta, dr.width(u)))
        with query.timed(dr.width(u)):
            bs, weight = bsdf.sample(ctx, si, u[0], mi.Point2f(u[1], u[2]))
            dr.eval(bs.wo, weight)
        dead = dr.all(weight == 0)
        # A zero-weight sample is no sample: its direction may be anything (Mitsuba's
        # samplers return NaN there), so park it at the normal with weight 0.
        wo = dr.select(dead, mi.Vector3f(0, 0, 1), bs.wo)
        return wo, dr.select(dead, 0.0, 1.0)

    reflection_only = not bsdf.m_flags & int(mi.BSDFFlags.Transmission)

    def pdf_func(wo):
        n = dr.width(wo)
        si = query.interaction(_incident_jit(theta, n))
        with query.timed(n):
            pdf = bsdf.pdf(ctx, si, wo)
            dr.eval(pdf)
        if reflection_only:     # see the module docstring: valid samples only
            pdf = dr.select(wo.z > 0, pdf, 0.0)
        return pdf * mi.Float(lobe.jacobian(lobe.backward(mi.Vector3d(wo))))

    test = ChiSquareTest(domain=dom, sample_func=sample_func, pdf_func=pdf_func,
                         sample_dim=3, sample_count=samples, res=res, ires=ires, seed=seed)
    test.run(significance_level=alpha, test_count=1, quiet=True)
    p = float(test.p_value[0]) if dr.is_array_v(test.p_value) else float(test.p_value)
    return (0.0 if test.fail else p), test


def consistency(bsdf, theta, gen, count=1 << 16):
    """Fractions of samples whose pdf, and whose weight, disagree with pdf() and eval()."""
    seed = int(gen.integers(1 << 31))
    wi = _incident_jit(theta, count)
    u1, u2x, u2y = query.uniforms(count, 3, seed, stream=3)
    bs, weight = query.sample_jit(bsdf, wi, u1, mi.Point2f(u2x, u2y))
    value, pdf = query.eval_pdf_jit(bsdf, wi, bs.wo)
    live = _live(weight, bs.pdf)
    n = max(int(dr.count(live)[0]), 1)

    def mismatch(a, b):
        return ~(dr.abs(a - b) <= REL_TOL * dr.maximum(dr.abs(a), dr.abs(b)) + 1e-30)

    safe_pdf = dr.select(bs.pdf > 0, bs.pdf, 1.0)
    weight_bad = mi.Bool(False)
    for c in range(len(weight)):
        weight_bad |= mismatch(weight[c], value[c] / safe_pdf)
    pdf_bad = mismatch(bs.pdf, pdf) & live
    return (float(dr.count(pdf_bad)[0]) / n, float(dr.count(weight_bad & live)[0]) / n)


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
                     "messages": [re.sub(r" \(\d+\.\d+ ms\)", "", m)   # no timings
                                  for m in test.messages.strip().splitlines()[-3:]]})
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
