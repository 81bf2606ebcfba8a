"""Known answers, and what the validator finds in Mitsuba 3.9.1's own BSDFs."""

import math

import mitsuba as mi
import numpy as np
import pytest

from brdfkit.validate import energy, query, sampling, validate


def test_ggx_alpha_1_white_furnace_albedo_is_one_minus_ln2():
    """GGX, alpha = 1, F = 1, separable Smith masking, normal incidence:
    rho = 1 - ln 2 (Heitz 2014's closed form for this case)."""
    b = mi.load_dict({"type": "roughconductor", "distribution": "ggx", "alpha": 1.0,
                      "material": "none"})
    rec = energy.energy(b, angles=[0.0], samples=1 << 18)
    row = rec.figures["albedo"][0]
    assert abs(row["quadrature"] - (1 - math.log(2))) <= row["quadrature_error"] + 1e-5
    assert abs(row["monte_carlo"] - (1 - math.log(2))) <= 4 * row["stderr"]


def test_lambert_albedo_equals_reflectance_through_validate():
    rec = validate(mi.load_dict({"type": "lambert", "reflectance": 0.37}))
    albedo = [a["quadrature"] for a in rec["energy"].figures["albedo"]]
    assert np.allclose(albedo, 0.37, rtol=2e-5)


def test_normalized_phong_albedo_at_normal_incidence_through_validate():
    rec = validate(mi.load_dict({"type": "phong", "exponent": 100, "diffuse_reflectance": 0.25,
                                 "specular_reflectance": 0.5}), checks=["energy"])
    first = rec["energy"].figures["albedo"][0]
    assert first["theta_deg"] == 0
    assert abs(first["quadrature"] - 0.75) <= first["quadrature_error"] + 1e-5


def test_lighting_form_fails_reciprocity_and_at_grazing_light_energy():
    spec = {"type": "phong", "form": "lighting", "exponent": 1, "diffuse_reflectance": 0.2,
            "specular_reflectance": 0.8}
    rec = validate(mi.load_dict(spec), checks=["energy", "reciprocity"],
                   options={"energy": {"angles": [0, 45, 80, 89, 89.9]}})
    assert not rec["reciprocity"].passed
    rows = rec["energy"].figures["albedo"]
    assert not rec["energy"].passed
    gains = [r["gains_energy"] for r in rows]
    assert gains[:2] == [False, False] and gains[-2:] == [True, True]
    # at normal incidence: kd + ks 2/(n+2) (light along wi = normal)
    assert abs(rows[0]["quadrature"] - (0.2 + 0.8 * 2 / 3)) <= rows[0]["quadrature_error"] + 1e-5
    assert np.all(np.diff([r["quadrature"] for r in rows[1:]]) > 0)


def test_samples_below_the_horizon_with_zero_weight_are_not_a_pdf_mismatch():
    """Mitsuba's roughplastic reports pdf() > 0 below the horizon, where its sampler
    puts zero-weight samples: over the whole sphere its pdf integrates to more than
    the valid samples' mass, over the upper hemisphere it does not; the sampling
    check compares on the upper hemisphere and passes it."""
    b = mi.load_dict({"type": "roughplastic", "distribution": "ggx", "alpha": 0.1})
    gen = np.random.default_rng(0)
    n = 1 << 20
    z = 1 - 2 * gen.random(n)
    wo = query.spherical(np.arccos(z), 2 * np.pi * gen.random(n))
    _, pdf = query.eval_pdf(b, np.repeat(query.incident([80]), n, axis=0), wo)
    below = pdf[z < 0].sum() * 4 * np.pi / n
    assert below > 0.01
    assert sampling.sampling(b, angles=[80], seed=0).passed


def test_beckmann_visible_normal_sampling_is_flagged_at_grazing_incidence():
    """Finding: Mitsuba 3.9.1's Beckmann visible-normal sampler is approximate; at
    80-89 deg its samples disagree with its pdf() (the Monte Carlo albedo is off by
    many standard errors).  With sample_visible=false (the catalog's choice) it passes."""
    spec = {"type": "roughconductor", "distribution": "beckmann", "alpha": 0.1,
            "material": "none"}
    bad = energy.energy(mi.load_dict(spec), angles=[83, 89], samples=1 << 20)
    assert not bad.passed
    good = energy.energy(mi.load_dict({**spec, "sample_visible": False}), angles=[83, 89],
                         samples=1 << 20)
    assert good.passed


def test_validation_needs_a_vectorised_variant():
    import brdfkit
    brdfkit.set_variant("scalar_rgb")
    with pytest.raises(brdfkit.EnvironmentProblem, match="vectorised"):
        validate(mi.load_dict({"type": "lambert"}))


def test_validate_rejects_bad_arguments():
    import brdfkit
    b = mi.load_dict({"type": "lambert"})
    with pytest.raises(brdfkit.ParameterError, match="checks"):
        validate(b, checks=["energy", "beauty"])
    with pytest.raises(brdfkit.ParameterError, match="significance"):
        validate(b, significance=1.5)
