"""Mitsuba 3.9.1's own BSDFs through the validator: none fails, over three seeds, and
what it finds in them is what an independent analysis predicts.

Findings (docs/validation.md, "What the validator found in Mitsuba 3.9.1"):

* Beckmann: ``eval``, ``pdf`` and the weight use Mitsuba's rational approximation
  of Smith's G1 ("< 0.35 %"), while ``sample_visible`` draws from the exact
  visible-normal distribution; so Monte Carlo / quadrature = G1_exact(wi) /
  G1_approx(wi), a significant effect of at most 0.33 %: ``warn``.
* ``blendbsdf`` of one-sided BSDFs queried from below the surface: its sample
  weight is NaN where it picks ``roughconductor``, which itself returns weight 0
  (with a NaN pdf, allowed for "no sample"): ``finite`` fails, nothing else.
"""

import math

import mitsuba as mi
import numpy as np
import pytest

from brdfkit.validate import energy, query, validate

from test_plugins_laws import TEST_SIGNIFICANCE

DIELECTRICS = [{"type": "roughdielectric", "distribution": d, "alpha": a,
                "int_ior": i, "ext_ior": e}
               for d in ("ggx", "beckmann") for a in (0.1, 0.5)
               for i, e in ((1.5, 1.0), (1.0, 1.5))]

BUILTINS = [
    {"type": "dielectric"},
    {"type": "thindielectric"},
    *DIELECTRICS,
    {"type": "plastic"},
    {"type": "roughplastic"},
    {"type": "conductor"},
    {"type": "roughconductor"},
    {"type": "roughconductor", "distribution": "ggx", "alpha": 0.05},
    {"type": "principled"},
    {"type": "principled", "spec_trans": 0.5, "roughness": 0.3},
    {"type": "twosided", "b": {"type": "roughconductor", "distribution": "ggx"}},
    {"type": "twosided", "b": {"type": "blendbsdf", "weight": 0.3, "a": {"type": "diffuse"},
                               "b": {"type": "roughconductor"}}},
    {"type": "blendbsdf", "weight": 0.3, "a": {"type": "diffuse"}, "b": {"type": "plastic"}},
    {"type": "blendbsdf", "weight": 0.5, "a": {"type": "roughdielectric"},
     "b": {"type": "dielectric"}},
    # one-sided, queried from below: samples with NaN weight and NaN pdf ("no sample",
    # test_a_no_sample_with_nan_weight_never_reaches_an_integrators_result)
    {"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"},
     "b": {"type": "roughconductor", "alpha": 0.3}},
]


def _id(spec):
    return "-".join(str(v) if not isinstance(v, dict) else v["type"] for v in spec.values())


@pytest.mark.slow
@pytest.mark.parametrize("spec", BUILTINS, ids=_id)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mitsuba_builtins_pass_or_warn(llvm_rgb, spec, seed):
    results = validate(mi.load_dict(spec), seed=seed, significance=TEST_SIGNIFICANCE)
    failed = {k: r.summary for k, r in results.items() if r.verdict == "fail"}
    assert not failed


def _g1_exact(theta, alpha):
    a = 1 / (alpha * math.tan(theta))
    return 2 / (1 + math.erf(a) + math.exp(-a * a) / (a * math.sqrt(math.pi)))


def _g1_mitsuba(theta, alpha):
    """Mitsuba's rational approximation (Walter et al. 2007, eq. 27)."""
    a = 1 / (alpha * math.tan(theta))
    return 1.0 if a >= 1.6 else (3.535 * a + 2.181 * a * a) / (1 + 2.276 * a + 2.577 * a * a)


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.1, 0.5, 1.0])
def test_beckmann_monte_carlo_over_quadrature_is_the_g1_ratio(llvm_rgb, alpha):
    """The prediction, against the validator's own figures: at every angle, Monte
    Carlo / quadrature = G1_exact / G1_approx within 4 standard errors; the effect
    is significant somewhere and below 0.35 %, so the verdict is warn; with
    sample_visible=false (weights from the approximate pdf) the ratio is 1."""
    angles = [0.0, 30.0, 50.0, 60.0, 70.0, 80.0, 85.0, 89.0]
    spec = {"type": "roughconductor", "distribution": "beckmann", "alpha": alpha,
            "material": "none"}
    rec = energy.energy(mi.load_dict(spec), angles=angles, samples=1 << 20)
    for row in rec.figures["albedo"]:
        q, mc = row["quadrature"], row["monte_carlo"]
        theta = math.radians(row["theta_deg"])
        predicted = _g1_exact(theta, alpha) / _g1_mitsuba(theta, alpha) if theta > 0 else 1.0
        assert abs(mc / q - predicted) <= (4 * row["stderr"] + row["quadrature_error"]) / q, row
    assert rec.verdict == "warn"
    assert max(f["effect"] for f in rec.figures["effects"] if f["significant"]) < 0.0035
    off = energy.energy(mi.load_dict({**spec, "sample_visible": False}), angles=angles,
                        samples=1 << 20)
    for row in off.figures["albedo"]:
        assert abs(row["monte_carlo"] - row["quadrature"]) <= \
            4 * row["stderr"] + row["quadrature_error"], row


@pytest.mark.slow
def test_blendbsdf_of_one_sided_bsdfs_gives_no_samples_with_nan_weights_below_the_surface(
        llvm_rgb):
    """Raw Mitsuba first (no validator): below the surface the blend's samples that pick
    the conductor have weight NaN and pdf NaN ("no sample", which no integrator uses:
    test_a_no_sample_with_nan_weight_never_reaches_an_integrators_result); then the
    validator's verdicts: nothing fails."""
    spec = {"type": "blendbsdf", "weight": 0.3, "a": {"type": "diffuse"},
            "b": {"type": "roughconductor"}}
    b = mi.load_dict(spec)
    wi = np.repeat(query.incident([135.0]), 4, axis=0)
    u = np.array([0.05, 0.17, 0.5, 0.9])           # the first two pick roughconductor
    s = query.sample(b, wi, u, np.stack([u, u[::-1]], -1))
    assert np.isnan(s["weight"][:, :2]).all() and (s["weight"][:, 2:] == 0).all()
    assert np.isnan(s["pdf"][:2]).all()
    alone = query.sample(mi.load_dict(spec["b"]), wi, u / 0.3, np.stack([u, u[::-1]], -1))
    assert (alone["weight"] == 0).all()            # roughconductor alone: no sample, weight 0
    results = validate(b, significance=TEST_SIGNIFICANCE)
    assert not {k for k, r in results.items() if r.verdict == "fail"}
    assert results["finite"].figures["bad_count"] == 0


def test_region_lanes_query_each_lane_s_own_bsdf_and_incidence(llvm_rgb):
    """query.per_region (the quadratures' integrands): lane i gets BSDF which[own[i]] at
    incidence wi[own[i]], the values each BSDF gives queried alone at those directions."""
    bsdfs = [mi.load_dict({"type": "roughconductor", "alpha": a}) for a in (0.05, 0.3, 0.8)]
    wi = query.incident([0.0, 40.0, 70.0, 85.0])
    which = np.array([2, 0, 1, 0])
    gen = np.random.default_rng(3)
    own = gen.integers(0, len(wi), 5000)
    wo = query.spherical(np.arccos(gen.random(len(own))), 2 * np.pi * gen.random(len(own)))
    lanes = query.per_region(bsdfs, wi, which)
    got = query.evaluate(*lanes(own), wo)
    assert np.array_equal(query.evaluate(*lanes(mi.UInt32(own.astype(np.uint32))), wo), got)
    want = np.zeros_like(got)
    for r in range(len(wi)):
        lane = own == r
        want[:, lane] = query.evaluate(bsdfs[which[r]], wi[own[lane]], wo[lane])
    assert (want > 0).mean() > 0.3 and np.array_equal(got, want)


def test_mitsuba_eta_squared_convention_in_each_transport_mode(llvm_rgb):
    """Raw Mitsuba, no validator: across air -> glass (eta = 1.5),
    radiance f(wi, wo) / f(wo, wi) = 1/eta^2, importance = eta^2, and
    f_importance(wi, wo) = f_radiance(wo, wi)."""
    b = mi.load_dict({"type": "roughdielectric", "distribution": "ggx", "alpha": 0.4,
                      "int_ior": 1.5, "ext_ior": 1.0})
    gen = np.random.default_rng(5)
    n = 4096
    wi = query.spherical(np.arccos(gen.uniform(0.3, 1, n)), 2 * np.pi * gen.random(n))
    wo = query.spherical(np.pi - np.arccos(gen.uniform(0.3, 1, n)), 2 * np.pi * gen.random(n))

    def f(mode, a, c):
        return query.evaluate(b, a, c, mode)[0] / np.abs(c[:, 2])

    ok = f("radiance", wi, wo) > 1e-3
    ratio = f("radiance", wi, wo)[ok] / f("radiance", wo, wi)[ok]
    assert np.median(ratio) == pytest.approx(1 / 1.5 ** 2, rel=1e-4)
    ratio = f("importance", wi, wo)[ok] / f("importance", wo, wi)[ok]
    assert np.median(ratio) == pytest.approx(1.5 ** 2, rel=1e-4)
    adjoint = f("importance", wi, wo)[ok] / f("radiance", wo, wi)[ok]
    assert np.percentile(np.abs(adjoint - 1), 90) < 1e-4


@pytest.mark.slow
def test_a_no_sample_with_nan_weight_never_reaches_an_integrators_result(llvm_rgb):
    """Why ``finite`` counts a sample with a NaN (or 0) pdf as "no sample", whatever its
    weight: the one-sided blend returns weight NaN and pdf NaN for the conductor's
    samples when wi is far below the surface, and Mitsuba's integrators, which call
    it there when a ray meets the blend from behind, give no NaN."""
    import numpy as np

    from brdfkit.validate import query
    blend = {"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"},
             "b": {"type": "roughconductor", "alpha": 0.3}}
    bsdf = mi.load_dict(blend)
    rng = np.random.default_rng(0)
    n = 4096
    s = query.sample(bsdf, query.spherical(np.full(n, np.radians(170.0)),
                                           rng.uniform(0, 2 * np.pi, n)),
                     rng.random(n), rng.random((n, 2)))
    nan = ~np.isfinite(s["weight"]).all(axis=0)
    assert nan.mean() > 0.3                          # the conductor's half, about
    assert np.isnan(s["pdf"][nan]).all()             # always with a NaN pdf
    for integrator in ("path", "direct", "prb"):
        scene = mi.load_dict({
            "type": "scene", "integrator": {"type": integrator},
            "sensor": {"type": "perspective", "fov": 40,
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, -3],
                                                                  target=[0, 0, 0],
                                                                  up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 24, "height": 24},
                       "sampler": {"type": "independent", "sample_count": 32}},
            "rect": {"type": "rectangle", "bsdf": blend},
            "light": {"type": "point", "position": [0, 0, -2], "intensity": 5.0},
            "env": {"type": "constant", "radiance": 1.0}})
        image = np.array(mi.render(scene))
        assert np.isfinite(image).all(), integrator
