"""Does ``sample`` draw what ``pdf`` says, and is its weight ``eval / pdf``?

At each incident angle (both sides of the surface for transmissive BSDFs):

* **mass**: the fraction m of samples that are valid (see :func:`_draw`) against
  the integral P of ``pdf`` over the directions where samples are valid (the
  upper hemisphere for a BSDF without transmission, the sphere otherwise),
  computed by the adaptive cubature of :mod:`.sphere` (to 5e-5).  Effect
  |P - m| / m.  A chi-square test sees shape only and cannot see this
  (Mitsuba's Beckmann ``pdf`` integrates to G1_approx / G1_exact of the mass
  its exact sampler draws).
* **chi-square** of the valid samples' histogram against the *shape* of
  ``pdf``: the expected count E of every cell is the cubature of ``pdf`` over
  the cell (to a quarter of its Poisson noise sqrt(E), or 0.1 counts, so no
  sharp lobe at normal incidence is over-counted, as a fixed sub-grid would),
  rescaled to the valid count; within a budget of ``MAX_BOXES`` boxes, whatever
  error remains enters each term's variance (so the test can only become
  conservative).  Cells live on a :class:`~brdfkit.validate.domain.LobeDomain`
  centred on the pdf's highest lobe (found from ``pdf`` alone), so that an
  exponent-10^4 lobe fills many cells; cells expecting fewer than 5 samples are
  pooled, as in ``mitsuba.chi2``.  Effect: w = sqrt(max(X^2 - dof, 0) / N), the
  probability-weighted RMS relative error of the density (Cohen's w less its
  expectation under the null).  Cells whose cubature is 0 but that hold
  samples (a sliver of density that no rule point saw) are pooled like small
  cells; a sampler that draws where ``pdf()`` is 0 is caught by the pdf
  consistency test below.
* **pdf consistency**: ``sample().pdf`` against ``pdf(wo)``; **weight
  consistency**: the weight against ``eval(wo) / sample().pdf``.  Significant
  when more than ``ALLOWED_FRACTION`` of the valid samples differ by more than
  ``REL_TOL`` (float32 arithmetic in another order stays far below that);
  effect: the relative L1 error, sum |a - b| / sum |b|.  (Mitsuba's own
  ``BSDFAdapter`` uses the weight only as a mask, so a wrong weight passes its
  chi-square test; this catches it.)

Some samplers (Mitsuba's ``roughplastic``) draw directions below the horizon,
return them with zero weight and report their density in ``pdf()``; others
report 0 there.  Both are consistent: for a BSDF without transmission ``pdf``
is compared on the upper hemisphere only.
"""

import drjit as dr
import mitsuba as mi
import numpy as np
from scipy.special import chdtrc

from . import cubature, domain, peaks, query, sphere
from .energy import check_angles, has_transmission
from .record import DEFAULT_TOLERANCES, CheckResult, finding, sidak, two_sided_z, worst
from ..lane_index import divide
from ..threads import flushing_denormals

DEFAULT_ANGLES = (0.0, 45.0, 80.0)
REL_TOL = 1e-3
ALLOWED_FRACTION = 1e-3
POOL = 5.0
#: The smallest normal float32.  An ``eval`` below it is black: whether a denormal
#: survives depends on the thread a kernel ran on (nanothread's threads flush
#: denormals to zero, a launch run at once on the caller's thread does not), so a
#: sampler's weight computed in one kernel may be 0 where ``eval``, in another, is
#: 1e-39; that sample is drawn all the same.
FLOAT32_MIN = float(np.finfo(np.float32).tiny)
#: Budget of the chi-square cells' cubature (a density cut off at the horizon
#: near a sharp lobe's centre needs many boxes along the cut; beyond the budget
#: the remaining error enters the statistic, see :func:`chi_square`).
MAX_BOXES = 300_000


def default_angles(bsdf):
    up = list(DEFAULT_ANGLES)
    return up + [180.0 - a for a in up] if has_transmission(bsdf) else up


def tests_in(angles=DEFAULT_ANGLES):
    """Number of statistical tests this check runs (for the material's Šidák split)."""
    return 2 * len(angles)


PROBES = 1 << 16


def _lanes(bsdfs, wi, which, count):
    """``count`` lanes per region: (lane index, region, incident direction, BSDF
    to query) as Dr.Jit values."""
    idx = dr.arange(mi.UInt32, len(wi) * count)
    # the count is no literal of the kernels (lane_index): the stages' and the
    # screen's counts share them
    region = divide(idx, count, len(wi) * count)
    b, w = query.per_region(bsdfs, wi, which)(region)
    return idx, region, w, b


def _draw(bsdfs, wi, which, samples, seed, reflection_only):
    """Samples for each region (an incident direction ``wi[r]`` of BSDF
    ``which[r]``), kept in Dr.Jit: ``{"wo", "valid", "region"}``; the count of
    non-finite values met; and the first ``PROBES`` of each region's samples (wo
    and pdf, numpy) for seeding the lobe search.

    A sample is *valid* (drawn from the density ``pdf()`` describes) when its
    direction is finite, its ``sample().pdf`` and ``pdf()`` at its direction are
    positive (and, without transmission, it lies above the surface), and its
    weight is non-zero or ``eval`` is 0 there.  A zero weight where the BSDF is
    black (Lambert with reflectance 0, a Phong lobe beyond 90 degrees; ``eval``
    below :data:`FLOAT32_MIN`) is still a sample of the distribution; a zero weight where ``eval`` is not 0 is
    Mitsuba's "no sample" (a rejected microfacet configuration), whose
    direction is not drawn from ``pdf()``."""
    n_r = len(wi)
    idx, region, w, b = _lanes(bsdfs, wi, which, samples)
    u1, u2x, u2y = query.uniforms(n_r * samples, 3, seed, stream=2)
    bs, weight = query.sample_jit(b, w, u1, mi.Point2f(u2x, u2y))
    wo_ok = dr.isfinite(bs.wo.x) & dr.isfinite(bs.wo.y) & dr.isfinite(bs.wo.z)
    drawn = wo_ok & dr.isfinite(bs.pdf) & (bs.pdf > 0)
    if reflection_only:
        drawn &= bs.wo.z > 0
    value, density = query.eval_pdf_jit(b, w, dr.select(drawn, bs.wo, mi.Vector3f(0, 0, 1)))
    weight_ok = mi.Bool(True)
    for c in range(len(weight)):
        weight_ok &= dr.isfinite(weight[c])
    bad = int(dr.count(~weight_ok)[0]) + int(dr.count(drawn & ~dr.isfinite(density))[0])
    # a zero weight is a black direction where eval is 0 (or denormal) there, else a
    # rejection
    black = query.channel_max(dr.abs(value)) < FLOAT32_MIN
    live = query.channel_max(dr.abs(weight)) > 0
    valid = drawn & dr.isfinite(density) & (density > 0) & (live | black)
    sel = dr.compress((idx - region * dr.opaque(mi.UInt32, samples)) < PROBES)
    n_p = min(PROBES, samples)
    probe_wo = query.to_numpy(dr.gather(mi.Vector3f, bs.wo, sel)).T
    probe_pdf = np.array(dr.gather(mi.Float, dr.select(valid, bs.pdf, 0.0), sel), np.float64)
    return ({"wo": bs.wo, "valid": valid, "region": region}, bad,
            probe_wo.reshape(n_r, n_p, 3), probe_pdf.reshape(n_r, n_p))


def _pdf_func(bsdfs, wi, which, reflection_only, counter):
    """``pdf(owner, wo)`` for regions ``owner``; 0 below the surface for a BSDF
    without transmission (see the module docstring); non-finite values counted."""
    lanes = query.per_region(bsdfs, wi, which)

    def pdf(own, wo):
        """``wo``: (M, 3) numpy or mi.Vector3f directions."""
        p = query.pdf(*lanes(own), wo)
        bad = ~np.isfinite(p)
        counter[0] += int(bad.sum())
        p = np.where(bad, 0.0, p)
        if reflection_only:
            z = np.array(wo.z) if isinstance(wo, mi.Vector3f) else wo[:, 2]
            p = np.where(z > 0, p, 0.0)
        return p
    return pdf


def histogram_domains(pdf, wi, probe_wo, probe_pdf, z_range):
    """Per region, the LobeDomain centred on the pdf's highest lobe, and the lobes
    found (seeded with the normal, the mirror direction, straight transmission
    and the sampled direction of highest pdf)."""
    seeds = []
    for a in range(len(wi)):
        best = probe_wo[a][np.argmax(probe_pdf[a])] if probe_pdf[a].max() > 0 else wi[a]
        seeds.append(np.vstack([[0, 0, 1.0], [-wi[a, 0], -wi[a, 1], wi[a, 2]], -wi[a], best]))
    lobes = peaks.find(pdf, len(wi), z_range, seeds)
    doms = [domain.from_width(lb[0]["direction"], lb[0]["median_half_width"]) if lb
            else domain.LobeDomain() for lb in lobes]
    return doms, lobes


def expected_probabilities(pdf, doms, lobes, res, samples, max_boxes=None):
    """Cubature of pdf over every cell of every region's domain: probabilities
    (R, res * 2 res), their errors, and the cubature result."""
    n_r, cols = len(doms), 2 * res
    xe = np.linspace(-np.pi, np.pi, cols + 1)
    ye = np.linspace(-1.0, 1.0, res + 1)
    cell = np.array([(xe[i], xe[i + 1], ye[j], ye[j + 1]) for j in range(res)
                     for i in range(cols)])
    boxes = np.tile(cell, (n_r, 1))
    owner = np.arange(n_r * len(cell))
    region_of = owner // len(cell)
    many = domain.Domains(doms)
    refine = sphere.chart_refinement(lobes, many.forward)

    def integrand(p, own):
        r = region_of[own]
        wo, jac = many.forward_jit(p, r)
        return (pdf(r, wo) * np.array(jac))[None]

    def force(b, own):
        return refine(b, region_of[own])

    # each cell's expected count E to a quarter of its Poisson noise sqrt(E) (adding at
    # most 1/16 to its chi-square term, whose expectation is 1), or 0.1
    res_ = cubature.integrate(integrand, boxes, owner, len(owner), tol_abs=0.1 / samples,
                              tol_rel=0.0, tol_sqrt=0.25 / np.sqrt(samples), force=force,
                              max_boxes=max_boxes or MAX_BOXES)
    return res_.value[:, 0].reshape(n_r, -1), res_.error[:, 0].reshape(n_r, -1), res_


def chi_square(observed, expected_p, total, error_p=None):
    """(statistic, dof, p-value, samples in cells of zero cubature) of the valid
    samples' counts against the pdf's shape, pooling cells below ``POOL``.

    Each term is (O - E)^2 / (E + s^2), s the cubature's error of E: a cell whose
    expectation is known less well than its Poisson noise weighs less, so that
    a bounded cubature effort can make the test conservative, never wrong.
    """
    outside = int(observed[expected_p <= 0].sum())
    obs, exp = observed.astype(float), np.maximum(expected_p, 0.0)
    err = np.zeros_like(exp) if error_p is None else np.asarray(error_p, float)
    if exp.sum() <= 0 or total == 0:
        return 0.0, 0, 1.0, outside
    scale = obs.sum() / exp.sum()
    exp, var = exp * scale, (err * scale) ** 2
    order = np.argsort(exp)
    obs, exp, var = obs[order], exp[order], var[order]
    small = exp < POOL
    # pool the small cells in increasing order into groups of expectation >= POOL
    groups = np.floor(np.cumsum(exp[small]) / POOL).astype(int)
    pooled = [np.bincount(groups, x[small]) if small.any() else np.zeros(0)
              for x in (obs, exp, var)]
    keep = pooled[1] > 0
    o = np.concatenate([obs[~small], pooled[0][keep]])
    e = np.concatenate([exp[~small], pooled[1][keep]])
    v = np.concatenate([var[~small], pooled[2][keep]])
    stat = float(((o - e) ** 2 / (e + v)).sum())
    dof = max(len(e) - 1, 1)
    return stat, dof, float(chdtrc(dof, stat)), outside


def consistency(bsdfs, wi, which, seed, count=1 << 16):
    """Per region: (fraction, relative L1 error) of samples whose pdf, and whose
    weight, disagree with pdf() and eval() / pdf; one launch for all regions."""
    n_r = len(wi)
    _, _, w, b = _lanes(bsdfs, wi, which, count)
    u1, u2x, u2y = query.uniforms(n_r * count, 3, seed, stream=3)
    bs, weight = query.sample_jit(b, w, u1, mi.Point2f(u2x, u2y))
    value, pdf = query.eval_pdf_jit(b, w, bs.wo)
    live = (query.channel_max(dr.abs(weight)) > 0) & (bs.pdf > 0) & dr.isfinite(bs.pdf)

    def per_region(x):
        return np.array(dr.block_sum(mi.Float64(x) + dr.zeros(mi.Float64, n_r * count), count))

    def mismatch(a, b_):
        return ~(dr.abs(a - b_) <= REL_TOL * dr.maximum(dr.abs(a), dr.abs(b_)) + 1e-30)

    def l1(a, b_):
        ok = live & dr.isfinite(a) & dr.isfinite(b_)
        return (per_region(dr.select(ok, dr.abs(a - b_), 0.0)),
                per_region(dr.select(ok, dr.abs(b_), 0.0)))

    safe = dr.select(bs.pdf > 0, bs.pdf, 1.0)
    w_bad = mi.Bool(False)
    w_err = np.zeros(n_r)
    for c in range(len(weight)):
        w_bad |= mismatch(weight[c], value[c] / safe)
        num, den = l1(weight[c], value[c] / safe)
        w_err = np.maximum(w_err, num / np.maximum(den, 1e-300))
    num, den = l1(bs.pdf, pdf)
    n = np.maximum(per_region(dr.select(live, 1.0, 0.0)), 1)
    return {"pdf_fraction": per_region(dr.select(mismatch(bs.pdf, pdf) & live, 1.0, 0.0)) / n,
            "pdf_l1": num / np.maximum(den, 1e-300),
            "weight_fraction": per_region(dr.select(w_bad & live, 1.0, 0.0)) / n,
            "weight_l1": w_err}


def sampling_table(bsdfs, angles, samples=1_000_000, res=48, seed=0, chi2_boxes=None,
                   consistency_samples=1 << 16, stop_unresolved=False, **mass_options):
    """The sampling figures of several BSDFs (of one model) at several angles,
    in a few launches: a list (B x A, BSDF-major) of per-region rows, and the
    count of non-finite values met.  ``mass_options`` go to the cubature of the
    pdf's integral (:func:`brdfkit.validate.sphere.integrate`).

    ``stop_unresolved``: where a lobe is narrower than float32 resolves
    (:func:`brdfkit.validate.peaks.narrowest_unresolved`), and neither the samples,
    the lobe search nor the pdf's integral over the sphere met a non-finite value,
    return ``(None, 0, None, lobes)`` before the chi-square's cubature (most of the
    check's time: 2 of 2.5 s for Phong at 1e10), whose figures would not be judged."""
    wi0 = query.spherical(np.radians(angles), 0.0)
    wi = np.tile(wi0, (len(bsdfs), 1))
    which = np.repeat(np.arange(len(bsdfs)), len(angles))
    reflection_only = not has_transmission(bsdfs[0])
    z_range = (0.0, 1.0) if reflection_only else (-1.0, 1.0)
    counter = [0]
    pdf = _pdf_func(bsdfs, wi, which, reflection_only, counter)
    drawn, bad, probe_wo, probe_pdf = _draw(bsdfs, wi, which, samples,
                                            (int(seed) * 7919 + 1) & 0xFFFFFFFF,
                                            reflection_only)
    counter[0] += bad
    doms, lobes = histogram_domains(pdf, wi, probe_wo, probe_pdf, z_range)
    mass, mass_err, _, _ = sphere.integrate(lambda own, wo: pdf(own, wo)[None], pdf, len(wi),
                                            z_range, lobes=lobes, **mass_options)
    if stop_unresolved and not counter[0] and peaks.narrowest_unresolved(lobes) is not None:
        return None, 0, None, lobes
    cells = 2 * res * res
    index = domain.Domains(doms).cell_index_jit(drawn["wo"], drawn["region"], res) + \
        drawn["region"] * cells
    counts = dr.zeros(mi.UInt32, len(wi) * cells)       # the histogram, in Dr.Jit
    dr.scatter_reduce(dr.ReduceOp.Add, counts, mi.UInt32(1), index, active=drawn["valid"])
    observed = np.array(counts).astype(np.int64).reshape(len(wi), cells)
    exp_p, exp_err, cub = expected_probabilities(pdf, doms, lobes, res, samples, chi2_boxes)
    cons = consistency(bsdfs, wi, which, (int(seed) * 7919 + 2) & 0xFFFFFFFF,
                       consistency_samples)
    rows = []
    for r in range(len(wi)):
        n_valid = int(observed[r].sum())
        stat, dof, pval, outside = chi_square(observed[r], exp_p[r], n_valid, exp_err[r])
        m = n_valid / samples
        mass_p = float(mass[r, 0])
        rows.append({"theta_deg": float(angles[r % len(angles)]), "p_value": pval,
                     "chi2": stat, "dof": dof,
                     "chi2_effect": float(np.sqrt(max(stat - dof, 0.0) / max(n_valid, 1))),
                     "domain": repr(doms[r]), "sampled_mass": m,
                     "sampled_mass_stderr": float(np.sqrt(max(m * (1 - m), 0.0) / samples)),
                     "pdf_integral": mass_p,
                     "pdf_integral_error": float(mass_err[r, 0]),
                     "mass_effect": abs(mass_p - m) / max(m, 1e-12),
                     "samples_in_cells_of_zero_cubature": outside,
                     "pdf_mismatch_fraction": float(cons["pdf_fraction"][r]),
                     "pdf_relative_error": float(cons["pdf_l1"][r]),
                     "weight_mismatch_fraction": float(cons["weight_fraction"][r]),
                     "weight_relative_error": float(cons["weight_l1"][r]),
                     "lobes": len(lobes[r])})
    return rows, counter[0], cub, lobes


def judge(row, alpha, tol):
    """The findings (see :func:`record.finding`) of one region's row."""
    z = two_sided_z(alpha)
    theta = row["theta_deg"]
    # a NaN (an integral or a statistic that could not be computed) is significant
    mass_sig = not abs(row["pdf_integral"] - row["sampled_mass"]) <= \
        z * row["sampled_mass_stderr"] + row["pdf_integral_error"]
    return [finding(mass_sig, row["mass_effect"], tol, kind="mass", theta_deg=theta,
                    sampled_mass=row["sampled_mass"], pdf_integral=row["pdf_integral"]),
            finding(not row["p_value"] >= alpha, row["chi2_effect"], tol, kind="chi-square",
                    theta_deg=theta, p_value=row["p_value"]),
            finding(row["pdf_mismatch_fraction"] > ALLOWED_FRACTION, row["pdf_relative_error"],
                    tol, kind="pdf", theta_deg=theta,
                    mismatch_fraction=row["pdf_mismatch_fraction"]),
            finding(row["weight_mismatch_fraction"] > ALLOWED_FRACTION,
                    row["weight_relative_error"], tol, kind="weight", theta_deg=theta,
                    mismatch_fraction=row["weight_mismatch_fraction"])]


@flushing_denormals
def sampling(bsdf, angles=None, samples=1_000_000, res=48, seed=0, significance=0.01,
             tolerance=None):
    """Mass, chi-square, pdf and weight consistency of ``sample`` against ``pdf``.

    Parameters
    ----------
    angles : sequence of float, optional
        Incident polar angles (degrees, 0-180 but not 90); default
        :func:`default_angles`.
    samples : int
        Samples per angle for the histogram.
    res : int
        Histogram rows (cells: res x 2 res).
    tolerance : float, optional
        Practical tolerance on the effects (default 0.01).

    Returns
    -------
    CheckResult
        figures: ``p_values`` (one per angle), ``per_angle`` rows with every
        figure, ``effects`` (the findings).
    """
    query.require_jit()
    tol = DEFAULT_TOLERANCES["sampling"] if tolerance is None else float(tolerance)
    if bsdf.m_flags & int(mi.BSDFFlags.Delta):
        return _non_delta(bsdf, angles, samples, res, seed, significance, tol)
    angles = check_angles(default_angles(bsdf) if angles is None else angles)
    alpha = sidak(significance, tests_in(angles))
    rows, non_finite, cub, lobes = sampling_table([bsdf], angles, samples, res, seed,
                                                  stop_unresolved=True)
    narrow = peaks.narrowest_unresolved(lobes)
    if narrow is not None and not non_finite:
        return CheckResult("sampling", "skipped", peaks.unresolved_summary(narrow),
                           figures={"p_values": [], "skipped": True, "effects": [],
                                    "unresolved_half_width": narrow, "angles": angles})
    findings = []
    for row in rows:
        here = judge(row, alpha, tol)
        row["verdict"] = worst(f["verdict"] for f in here)
        findings += here
    verdict = "fail" if non_finite else worst(f["verdict"] for f in findings)
    labels = {"mass": "pdf integral != sampled mass", "chi-square": "chi-square rejects sampling",
              "pdf": "pdf() != sample().pdf", "weight": "weight != eval/pdf"}
    reasons = []
    for kind, label in labels.items():
        hits = [f for f in findings if f["kind"] == kind and f["significant"]]
        if hits:
            big = max(hits, key=lambda f: f["effect"])
            reasons.append(f"{label} (up to {100 * big['effect']:.2g} %, "
                           f"{'beyond' if big['verdict'] == 'fail' else 'within'} tolerance)")
    if non_finite:
        reasons.append(f"{non_finite} non-finite values in its own queries")
    pmin = min(r["p_value"] for r in rows)
    summary = f"min p-value {pmin:.3g} (level {alpha:.2g})" + \
        ("; " + "; ".join(reasons) if reasons else "")
    return CheckResult(
        "sampling", verdict, summary,
        threshold={"significance_per_test": alpha, "rel_tol": REL_TOL,
                   "allowed_fraction": ALLOWED_FRACTION, "tolerance": tol,
                   "why": "significant: chi-square p-value or mass z-test below the "
                          "Šidák-corrected level, or more than allowed_fraction of the samples "
                          "with pdf or weight off by more than rel_tol; fail when the effect "
                          "(mass: relative; chi-square: w; pdf and weight: relative L1) is "
                          "above the tolerance, else warn; non-finite values fail"},
        figures={"p_values": [r["p_value"] for r in rows], "angles": angles, "per_angle": rows,
                 "effects": findings, "samples": samples, "res": res,
                 "non_finite_values": non_finite,
                 "cubature_evaluations": int(cub.evaluations)})


_NON_DELTA = {}


def _delta_bits():
    return int(mi.BSDFFlags.Delta) | int(mi.BSDFFlags.Delta1D)


def non_delta(bsdf):
    """``bsdf`` without its delta components, as a BSDF: every query runs with the
    context's type mask excluding delta lobes, which Mitsuba's BSDFs honour in
    ``sample``, ``eval`` and ``pdf`` alike (a blend passes the mask to its nested
    BSDFs), so that the rest is sampled, and its pdf reported, as the BSDF does it;
    the delta lobes' share of the samples is then simply not drawn.  The class is
    made once per variant (``mi.BSDF`` is the current variant's)."""
    cls = _NON_DELTA.get(mi.variant())
    if cls is None:
        class NonDelta(mi.BSDF):
            def __init__(self, inner):
                mi.BSDF.__init__(self, mi.Properties())
                self.inner = inner
                self.m_flags = int(inner.m_flags) & ~_delta_bits()
                self.m_components = [inner.flags(i) for i in range(inner.component_count())
                                     if not inner.flags(i) & _delta_bits()]

            def _ctx(self, ctx):
                return mi.BSDFContext(ctx.mode, int(ctx.type_mask) & ~_delta_bits(),
                                      ctx.component)

            def sample(self, ctx, si, sample1, sample2, active=True):
                return self.inner.sample(self._ctx(ctx), si, sample1, sample2, active)

            def eval(self, ctx, si, wo, active=True):
                return self.inner.eval(self._ctx(ctx), si, wo, active)

            def pdf(self, ctx, si, wo, active=True):
                return self.inner.pdf(self._ctx(ctx), si, wo, active)

            def eval_pdf(self, ctx, si, wo, active=True):
                return self.inner.eval_pdf(self._ctx(ctx), si, wo, active)

            def traverse(self, callback):
                pass

            def to_string(self):
                return f"NonDelta[{self.inner}]"
        cls = _NON_DELTA[mi.variant()] = NonDelta
    return cls(bsdf)


def _non_delta(bsdf, angles, samples, res, seed, significance, tol):
    """The sampling check of a BSDF with delta components: its non-delta components
    tested together (:func:`non_delta`); ``skipped`` when every component is a delta
    (nothing has a pdf to test)."""
    delta = _delta_bits()
    parts = [i for i in range(bsdf.component_count()) if not bsdf.flags(i) & delta]
    if not parts:
        return CheckResult("sampling", "skipped", "skipped: only delta components (no pdf "
                           "to test)", figures={"p_values": [], "skipped": True,
                                                "effects": []})
    r = sampling(non_delta(bsdf), angles, samples, res, seed, significance, tol)
    skipped = bsdf.component_count() - len(parts)
    figures = dict(r.figures, tested_components=parts, delta_components=skipped)
    return CheckResult("sampling", r.verdict,
                       f"{r.summary} (non-delta components {', '.join(map(str, parts))}; "
                       f"{skipped} delta component{'s' if skipped > 1 else ''} not tested)",
                       threshold=r.threshold, figures=figures)
