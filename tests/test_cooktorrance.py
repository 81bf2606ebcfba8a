"""The cooktorrance plugin's physics: Cook & Torrance's formula (Beckmann D, V-cavity G,
Schlick F), its albedo bound with F = 1, the grazing gain of an added diffuse term (the
docstring's figure), and what separates it from Mitsuba's roughconductor: the ratio of
the two is G_V-cavity / G_Smith, nothing else.  The contract is tests/test_contract.py's."""

import math

import numpy as np
import pytest

import mitsuba as mi

from brdfkit.validate import energy, validate

from ngan_formulas import cook_torrance, local_pairs, plugin_f


@pytest.mark.parametrize("alpha", [0.05, 0.2, 0.6])
def test_eval_is_the_papers_formula(alpha):
    wi, wo = local_pairs(4000, seed=3)
    b = mi.load_dict({"type": "cooktorrance", "alpha": alpha, "diffuse_reflectance": 0.1,
                      "specular_reflectance": 0.3})
    want = cook_torrance(wi, wo, 0.1, 0.3, alpha)
    assert np.allclose(plugin_f(b, wi, wo), want, rtol=2e-4, atol=1e-6 * want.max())


def _albedo(spec, angles):
    ch = energy.energy(mi.load_dict(spec), angles=angles).figures["channels"]
    return np.array(ch["quadrature"])[:, 0], np.array(ch["quadrature_error"])[:, 0]


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.6])
def test_with_f_one_the_albedo_never_exceeds_one(alpha):
    """G <= G1(wi) (V-cavity masking alone), and int D G1 (wi.h)/cos_i dh = 1 (the
    V-cavity G1 is a valid masking function: Heitz 2014), so the albedo is <= 1."""
    quad, err = _albedo({"type": "cooktorrance", "alpha": alpha,
                         "specular_reflectance": 1.0}, [0, 30, 60, 80, 89])
    assert np.all(quad <= 1 + err + 1e-4), quad


def test_a_diffuse_term_gains_energy_at_grazing_incidence():
    """The docstring's figure: kd 0.5, ks 0.2, alpha 0.1 reflect 1.24 at 89 degrees
    (Schlick's F -> 1 there, added to kd), 0.70 = kd + ks at normal incidence."""
    quad, err = _albedo({"type": "cooktorrance", "alpha": 0.1, "diffuse_reflectance": 0.5,
                         "specular_reflectance": 0.2}, [0, 89])
    assert quad[0] == pytest.approx(0.70, abs=0.01)
    assert quad[1] == pytest.approx(1.24, abs=0.01)


def _smith_g1_beckmann(w, alpha):
    """Smith's G1 for Beckmann (exact, with erf): 1 / (1 + Lambda)."""
    tan = np.sqrt(1 - w[:, 2] ** 2) / w[:, 2]
    a = 1 / (alpha * tan)
    lam = (np.vectorize(math.erf)(a) - 1) / 2 + np.exp(-a * a) / (2 * a * np.sqrt(np.pi))
    return 1 / (1 + lam)


def test_against_roughconductor_only_g_differs():
    """With ks = 1 (F = 1) and Mitsuba's roughconductor at Beckmann alpha, material none
    (F = 1): f_CT / f_RC = G_V-cavity / (G1_Smith(wi) G1_Smith(wo)) within 1 % (Mitsuba's
    G1 is a rational approximation, < 0.35 % each)."""
    alpha = 0.3
    wi, wo = local_pairs(3000, seed=4, max_theta=80)
    ct = mi.load_dict({"type": "cooktorrance", "alpha": alpha, "specular_reflectance": 1.0})
    rc = mi.load_dict({"type": "roughconductor", "distribution": "beckmann", "alpha": alpha,
                       "material": "none"})
    f_ct, f_rc = plugin_f(ct, wi, wo), plugin_f(rc, wi, wo)
    h = (wi + wo) / np.linalg.norm(wi + wo, axis=-1, keepdims=True)
    c = np.sum(wi * h, -1)
    g_v = np.minimum(1, 2 * h[:, 2] * np.minimum(wi[:, 2], wo[:, 2]) / c)
    g_s = _smith_g1_beckmann(wi, alpha) * _smith_g1_beckmann(wo, alpha)
    ok = f_rc > 1e-3 * f_rc.max()
    assert np.allclose(f_ct[ok] / f_rc[ok], g_v[ok] / g_s[ok], rtol=0.01)
    assert np.abs(g_v[ok] / g_s[ok] - 1).max() > 0.05      # and G does differ


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.01, 0.1, 0.5])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_beckmann_sampling_matches_the_pdf(alpha, seed):
    b = mi.load_dict({"type": "cooktorrance", "alpha": alpha, "diffuse_reflectance": 0.3,
                      "specular_reflectance": 0.5})
    rec = validate(b, checks=("sampling",), seed=seed, significance=1e-4)["sampling"]
    assert rec.verdict != "fail", rec.summary
