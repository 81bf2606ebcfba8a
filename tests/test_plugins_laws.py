"""Analytic albedos, reciprocity and sampling of the lambert and phong plugins.

Expected values are derived in closed form, never copied from a run:

* Lambert: rho(theta) = R at every incidence.
* Phong at normal incidence (mirror direction = normal, so cos(phi) = cos(theta_o)
  and the lobe is never clipped):
  normalized rho = kd + ks;  brdf rho = kd + ks 2 pi/(n+2);
  lighting, radiance transport (light along wo): rho = kd + ks 2/(n+1);
  lighting, importance transport (light along wi = normal): rho = kd + ks 2/(n+2).
"""

import numpy as np
import pytest

from brdfkit.validate import energy, reciprocity, sampling
from brdfkit.validate.record import sidak

SEEDS = (0, 1, 2)

#: Per-material significance in tests that assert a correct BSDF passes.  The suite
#: makes about 60 such assertions (materials x seeds), so at 1e-4 each a correct
#: BSDF fails somewhere with probability about 0.006 (fixed seeds make each outcome
#: deterministic).  Broken BSDFs give p-values far below it (tests/test_validate_faults.py).
TEST_SIGNIFICANCE = 1e-4


def albedo(bsdf, angles, mode="importance", seed=0):
    rec = energy.energy(bsdf, angles=angles, seed=seed, mode=mode)
    ch = rec.figures["channels"]
    return (np.array(ch["quadrature"]), np.array(ch["monte_carlo"]), np.array(ch["stderr"]),
            np.array(ch["quadrature_error"]), rec)


@pytest.mark.parametrize("reflectance", [0.0, 0.3, 1.0])
def test_lambert_albedo_is_its_reflectance_at_every_angle(load, reflectance):
    b = load({"type": "lambert", "reflectance": reflectance})
    angles = np.linspace(0, 89, 16)
    quad, mc, se, qerr, rec = albedo(b, angles)
    assert rec.passed
    assert np.allclose(quad, reflectance, rtol=2e-5, atol=1e-6)
    # cosine sampling of a Lambertian has weight == R exactly: zero variance
    assert np.allclose(mc, reflectance, rtol=1e-6, atol=1e-7)


def test_lambert_rgb_albedo_per_channel(load):
    b = load({"type": "lambert", "reflectance": {"type": "rgb", "value": [0.1, 0.5, 0.9]}})
    quad, *_ = albedo(b, [0, 60, 85])
    assert np.allclose(quad, [[0.1, 0.5, 0.9]] * 3, rtol=2e-5)


@pytest.mark.parametrize("n", [0, 1, 10, 100, 1000, 10000])
@pytest.mark.parametrize("kd, ks", [(0.5, 0.5), (0.0, 1.0), (0.7, 0.2)])
def test_normalized_phong_albedo_at_normal_incidence_is_kd_plus_ks(load, n, kd, ks):
    b = load({"type": "phong", "exponent": n, "diffuse_reflectance": kd,
              "specular_reflectance": ks})
    quad, mc, se, qerr, _ = albedo(b, [0.0])
    # within the quadrature error the check states (and that error is small)
    assert abs(quad[0, 0] - (kd + ks)) <= qerr[0, 0] + 1e-5
    assert qerr[0, 0] < 1e-3
    z = 4.0   # two-sided p = 6e-5 per comparison
    assert abs(mc[0, 0] - (kd + ks)) <= z * se[0, 0] + 2e-5


@pytest.mark.parametrize("n", [1, 30, 1000])
def test_normalized_phong_never_exceeds_kd_plus_ks(load, n):
    b = load({"type": "phong", "exponent": n, "diffuse_reflectance": 0.3,
              "specular_reflectance": 0.7})
    quad, *_ = albedo(b, np.linspace(0, 89, 16))
    assert quad.max() <= 1.0 + 1e-4
    # grazing incidence loses lobe energy below the horizon
    assert quad[-1, 0] < quad[0, 0]


@pytest.mark.parametrize("n", [1, 10, 100, 1000])
def test_brdf_form_albedo_at_normal_incidence(load, n):
    kd, ks = 0.2, 0.5
    b = load({"type": "phong", "form": "brdf", "exponent": n,
              "diffuse_reflectance": kd, "specular_reflectance": ks})
    quad, mc, se, qerr, _ = albedo(b, [0.0])
    assert abs(quad[0, 0] - (kd + ks * 2 * np.pi / (n + 2))) <= qerr[0, 0] + 1e-5


@pytest.mark.parametrize("n", [1, 10, 100])
def test_lighting_form_albedo_at_normal_incidence_in_both_transport_modes(load, n):
    kd, ks = 0.2, 0.5
    b = load({"type": "phong", "form": "lighting", "exponent": n,
              "diffuse_reflectance": kd, "specular_reflectance": ks})
    rad, _, _, rerr, _ = albedo(b, [0.0], mode="radiance")
    imp, _, _, ierr, _ = albedo(b, [0.0], mode="importance")
    assert abs(rad[0, 0] - (kd + ks * 2 / (n + 1))) <= rerr[0, 0] + 1e-5
    assert abs(imp[0, 0] - (kd + ks * 2 / (n + 2))) <= ierr[0, 0] + 1e-5


def test_lighting_form_gains_energy_at_grazing_light(load):
    b = load({"type": "phong", "form": "lighting", "exponent": 1,
              "diffuse_reflectance": 0.2, "specular_reflectance": 0.8})
    quad, mc, se, qerr, rec = albedo(b, [0.0, 60.0, 89.0, 89.9])
    assert quad[-1, 0] > 1.0 + 10 * qerr[-1, 0]
    assert np.all(np.diff(quad[:, 0]) > 0)       # grows toward grazing
    assert not rec.passed


@pytest.mark.parametrize("spec", [
    {"type": "lambert", "reflectance": 0.6},
    {"type": "phong", "exponent": 1},
    {"type": "phong", "exponent": 1e4, "diffuse_reflectance": 0.1},
    {"type": "phong", "form": "brdf", "exponent": 100},
    {"type": "phong", "form": "brdf", "exponent": 1e5},
])
def test_reciprocal_forms_are_reciprocal(load, spec):
    rec = reciprocity.reciprocity(load(spec), pairs=300_000)
    assert rec.passed, rec.summary
    assert rec.figures["max_rel_error"] < 1e-5


def test_lighting_form_is_not_reciprocal(load):
    rec = reciprocity.reciprocity(load({"type": "phong", "form": "lighting"}), pairs=100_000)
    assert not rec.passed
    assert rec.figures["rms_rel_error"] > 0.01


CHI2_EXPONENTS, CHI2_ANGLES = (1, 10, 100, 1000, 10000), (0, 45, 70, 85)


@pytest.mark.slow
def test_phong_sampling_chi2_across_exponents_and_angles(load):
    """20 chi-square tests at a family-wise significance of 0.01 (Šidák-corrected),
    each on a histogram whose expected counts are the cubature of pdf() per cell."""
    alpha = sidak(0.01, len(CHI2_EXPONENTS) * len(CHI2_ANGLES))
    failures = []
    for n in CHI2_EXPONENTS:
        b = load({"type": "phong", "exponent": n, "diffuse_reflectance": 0.3,
                  "specular_reflectance": 0.6})
        rec = sampling.sampling(b, angles=CHI2_ANGLES, samples=500_000, seed=n)
        failures += [(n, r["theta_deg"], r["p_value"]) for r in rec.figures["per_angle"]
                     if not r["p_value"] >= alpha]
    assert not failures


@pytest.mark.parametrize("form", ["normalized", "brdf", "lighting"])
@pytest.mark.parametrize("strategy", ["mixture", "cosine", "uniform"])
@pytest.mark.parametrize("seed", SEEDS)
def test_sampling_check_passes_every_form_and_strategy(load, form, strategy, seed):
    b = load({"type": "phong", "form": form, "sampling": strategy, "exponent": 50})
    rec = sampling.sampling(b, angles=(0, 45, 80), samples=300_000, seed=seed,
                            significance=TEST_SIGNIFICANCE)
    assert rec.passed, rec.summary


@pytest.mark.parametrize("spec", [
    {"type": "lambert"},
    {"type": "phong", "exponent": 1e4},
    {"type": "phong", "form": "lighting", "exponent": 3},
])
@pytest.mark.parametrize("mode", ["radiance", "importance"])
def test_sample_weight_is_eval_over_pdf(load, spec, mode):
    from brdfkit.validate import query
    b = load(spec)
    gen = np.random.default_rng(3)
    n = 1 << 16
    wi = query.spherical(np.arccos(gen.random(n)), 2 * np.pi * gen.random(n))
    s = query.sample(b, wi, gen.random(n), gen.random((n, 2)), mode)
    value, pdf = query.eval_pdf(b, wi, s["wo"], mode)
    live = s["pdf"] > 0
    assert live.mean() > 0.5
    assert np.allclose(s["pdf"][live], pdf[live], rtol=1e-5)
    assert np.allclose(s["weight"][:, live], value[:, live] / s["pdf"][live], rtol=1e-4,
                       atol=1e-7)
    # a zero weight exactly where the sample is invalid (pdf 0)
    assert np.all(s["weight"][:, ~live] == 0)
