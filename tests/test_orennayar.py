"""The orennayar plugin: Lambert at sigma = 0, albedos against closed forms and an
independent quadrature written here, validator checks, the formula in every variant and
Fujii's sigma'.  The contract (bad updates, updates without recompiling, weights,
gradients, ranges) is tests/test_contract.py's."""

import json
import warnings

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import brdfkit
from brdfkit import materials, scenes
from brdfkit.validate import energy, finite, query, reciprocity, validate

from conftest import local_dirs
from mitsuba_plugins import EnergyWarning

SEEDS = (0, 1, 2)
TEST_SIGNIFICANCE = 1e-4
K = 0.5 - 2 / (3 * np.pi)


def coefficients(form, sigma):
    x = sigma ** 2
    a, b = 1 - 0.5 * x / (x + 0.33), 0.45 * x / (x + 0.09)
    if form == "qualitative":
        return a, b
    r = b / a
    return 1 / (1 + K * r), r / (1 + K * r)


def reference_f(form, sigma, rho, wi, wo):
    """f (not times cos) from the papers' formulas, in float64."""
    a, b = coefficients(form, sigma)
    ci, co = wi[..., 2], wo[..., 2]
    s = np.sum(wi * wo, axis=-1) - ci * co
    t = np.maximum(ci, co)
    if form == "fujii":
        term = np.where(s > 0, s / np.maximum(t, 1e-300), s)
    else:
        term = np.maximum(s, 0) / np.maximum(t, 1e-300)
    return rho / np.pi * (a + b * term)


def g_closed(form, t):
    """(1/1) int over the hemisphere of (s/t) cos(theta_o): see the module docstring."""
    g = np.sin(t) * (t - np.sin(t) * np.cos(t)) + 2 / 3 * np.tan(t) * (1 - np.sin(t) ** 3)
    return g - 2 / 3 * np.sin(t) if form == "fujii" else g


def albedo_closed(form, sigma, rho, t):
    a, b = coefficients(form, sigma)
    return rho * (a + b * g_closed(form, t) / np.pi)


def albedo_dblquad(form, sigma, rho, t):
    from scipy import integrate
    wi = np.array([np.sin(t), 0.0, np.cos(t)])

    def integrand(phi, th):
        wo = np.array([np.sin(th) * np.cos(phi), np.sin(th) * np.sin(phi), np.cos(th)])
        return reference_f(form, sigma, rho, wi, wo) * np.cos(th) * np.sin(th)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # the s > 0 / s <= 0 kink is at phi = +-pi/2: split there
        val = sum(integrate.dblquad(integrand, 0, np.pi / 2, lo, hi, epsabs=1e-11,
                                    epsrel=1e-10)[0]
                  for lo, hi in ((-np.pi / 2, np.pi / 2), (np.pi / 2, 3 * np.pi / 2)))
    return val


def eval_at(bsdf, wi, wo, ctx=None):
    return np.array(bsdf.eval(ctx or mi.BSDFContext(), query.interaction(wi),
                              query.directions(wo)))


def interaction(theta_deg=30.0):
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.uv = mi.Point2f(0.5, 0.5)
    t = np.radians(theta_deg)
    si.wi = mi.Vector3f(float(np.sin(t)), 0.0, float(np.cos(t)))
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(450.0, 500.0, 550.0, 600.0)
    return si


GEN = np.random.default_rng(11)
WI = query.spherical(np.arccos(GEN.random(4096)), 2 * np.pi * GEN.random(4096))
WO = query.spherical(np.arccos(GEN.random(4096)), 2 * np.pi * GEN.random(4096))


# -- sigma = 0 is Lambert ------------------------------------------------------------

@pytest.mark.parametrize("form", ["fujii", "qualitative"])
@pytest.mark.parametrize("sampling", ["cosine", "uniform"])
def test_sigma_zero_equals_lambert_to_float_precision(form, sampling):
    rho = {"type": "rgb", "value": [0.2, 0.5, 0.8]}
    on = mi.load_dict({"type": "orennayar", "sigma": 0.0, "form": form,
                       "sampling": sampling, "reflectance": rho})
    lam = mi.load_dict({"type": "lambert", "sampling": sampling, "reflectance": rho})
    wi = np.concatenate([WI, local_dirs([0, 89.9999, 45])])
    wo = np.concatenate([WO, local_dirs([89.9999, 0, 45], 180)])
    a, pa = query.eval_pdf(on, wi, wo)
    b, pb = query.eval_pdf(lam, wi, wo)
    assert np.array_equal(a, b) and np.array_equal(pa, pb)
    u1, u2 = GEN.random(len(wi)), GEN.random((len(wi), 2))
    sa, sb = query.sample(on, wi, u1, u2), query.sample(lam, wi, u1, u2)
    assert np.array_equal(sa["wo"], sb["wo"]) and np.array_equal(sa["weight"], sb["weight"])


# -- eval against the formulas -------------------------------------------------------------

@pytest.mark.parametrize("form", ["fujii", "qualitative"])
@pytest.mark.parametrize("sigma", [0.1, 0.3, 1.0, 5.0])
def test_eval_is_the_formula(form, sigma):
    b = mi.load_dict({"type": "orennayar", "sigma": sigma, "form": form,
                      "reflectance": 0.7})
    up = (WI[:, 2] > 1e-3) & (WO[:, 2] > 1e-3)
    expected = reference_f(form, sigma, 0.7, WI, WO) * WO[:, 2]
    got = eval_at(b, WI, WO)[0]
    assert np.allclose(got[up], expected[up], rtol=2e-5, atol=1e-7)


def test_xml_loads_and_the_default_form_is_fujii():
    xml = """<bsdf version="3.0.0" type="orennayar">
        <float name="sigma" value="0.5"/><rgb name="reflectance" value="0.1, 0.2, 0.3"/>
    </bsdf>"""
    b = mi.load_string(xml)
    assert b.form == "fujii" and b.sampling == "cosine"
    wi, wo = local_dirs([30, 70]), local_dirs([60, 20], [0, 90])
    for c, rho in enumerate([0.1, 0.2, 0.3]):
        assert np.allclose(eval_at(b, wi, wo)[c],
                           reference_f("fujii", 0.5, rho, wi, wo) * wo[:, 2], rtol=1e-5)


def test_fujii_ratio_is_below_one_so_f_is_positive():
    sig = np.linspace(0, 100, 100001)
    a, b = coefficients("fujii", sig)
    assert np.all(np.diff(b / a) >= 0) and (b / a).max() < 0.9 and np.all(a - b > 0)


# -- albedos: closed forms vs quadrature vs the plugin ---------------------------------------

@pytest.mark.parametrize("form", ["fujii", "qualitative"])
@pytest.mark.parametrize("sigma", [0.3, 1.0])
def test_closed_form_albedo_agrees_with_an_independent_quadrature(form, sigma):
    for deg in (0.0, 30.0, 60.0, 85.0):
        t = np.radians(deg)
        assert albedo_dblquad(form, sigma, 1.0, t) == pytest.approx(
            albedo_closed(form, sigma, 1.0, t), rel=1e-7, abs=1e-9)


def test_fujii_albedo_is_a_at_normal_incidence_and_one_times_rho_at_grazing():
    for sigma in (0.3, 1.0, 10.0):
        a, _ = coefficients("fujii", sigma)
        assert albedo_closed("fujii", sigma, 0.8, 0.0) == pytest.approx(0.8 * a, rel=1e-12)
        assert albedo_closed("fujii", sigma, 0.8, np.pi / 2 - 1e-9) == pytest.approx(0.8,
                                                                                    rel=1e-7)
    t = np.linspace(0, np.pi / 2 - 1e-6, 10001)
    assert np.all(np.diff(g_closed("fujii", t)) >= 0)          # rises to its maximum


@pytest.mark.parametrize("form", ["fujii", "qualitative"])
@pytest.mark.parametrize("sigma", [0.3, 1.0, 3.0])
def test_plugin_albedo_is_the_closed_form(load, form, sigma):
    rho = 0.9
    b = load({"type": "orennayar", "sigma": sigma, "form": form, "reflectance": rho})
    angles = [0.0, 30.0, 60.0, 80.0, 89.0]
    rec = energy.energy(b, angles=angles, seed=0)
    ch = rec.figures["channels"]
    quad, qerr = np.array(ch["quadrature"])[:, 0], np.array(ch["quadrature_error"])[:, 0]
    mc, se = np.array(ch["monte_carlo"])[:, 0], np.array(ch["stderr"])[:, 0]
    expected = albedo_closed(form, sigma, rho, np.radians(angles))
    assert np.all(np.abs(quad - expected) <= qerr + 2e-5)
    assert np.all(np.abs(mc - expected) <= 4 * se + 2e-5)
    assert rec.verdict != "fail"


def test_qualitative_gains_energy_at_grazing_for_small_sigma_as_documented():
    from scipy.optimize import brentq, minimize_scalar
    g = lambda s: sum(coefficients("qualitative", s) * np.array([1, 0.5]))
    assert brentq(lambda s: g(s) - 1, 0.25, 2) == pytest.approx(0.326, abs=1e-3)
    best = minimize_scalar(lambda s: -g(s), bounds=(0.01, 1), method="bounded")
    assert best.x == pytest.approx(0.199, abs=1e-3) and -best.fun == pytest.approx(1.0152,
                                                                                  abs=1e-4)
    with pytest.warns(EnergyWarning, match=r"orennayar: reflectance reaches 1: .* 1\.015"):
        mi.load_dict({"type": "orennayar", "form": "qualitative", "sigma": 0.2,
                      "reflectance": 1.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error", EnergyWarning)
        mi.load_dict({"type": "orennayar", "sigma": 0.2, "reflectance": 1.0})


# -- the validator ---------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("form", ["fujii", "qualitative"])
@pytest.mark.parametrize("sampling", ["cosine", "uniform"])
@pytest.mark.parametrize("sigma", [0.0, 0.3, 1.0, 10.0])
@pytest.mark.parametrize("seed", SEEDS)
def test_validator_passes(load, form, sampling, sigma, seed):
    b = load({"type": "orennayar", "form": form, "sampling": sampling, "sigma": sigma,
              "reflectance": 0.8})
    results = validate(b, seed=seed, significance=TEST_SIGNIFICANCE)
    failed = {k: r.summary for k, r in results.items() if r.verdict == "fail"}
    assert not failed


@pytest.mark.parametrize("form", ["fujii", "qualitative"])
def test_reciprocity_is_exact(load, form):
    rec = reciprocity.reciprocity(load({"type": "orennayar", "form": form, "sigma": 0.8}),
                                  pairs=300_000)
    assert rec.passed and rec.figures["max_rel_error"] < 1e-5


@pytest.mark.parametrize("form", ["fujii", "qualitative"])
@pytest.mark.parametrize("sigma", [0.0, 0.3, 1e3, 3.4e38])
def test_no_nan_anywhere(form, sigma):
    rec = finite.finite(mi.load_dict({"type": "orennayar", "form": form, "sigma": sigma}))
    assert rec.passed, rec.figures["first_bad"]


# -- Mitsuba citizenship ----------------------------------------------------------------------

@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb", "llvm_ad_spectral",
                                     "scalar_spectral"])
def test_every_variant_evaluates_samples_renders_and_has_attributes(variant):
    wi, wo = local_dirs([0, 30, 70, 89.9]), local_dirs([10, 30, 60, 89.9], [180, 0, 90, 0])
    expected = reference_f("fujii", 0.6, 0.4, wi, wo) * wo[:, 2]
    brdfkit.set_variant(variant)
    spec = {"type": "orennayar", "sigma": 0.6, "reflectance": 0.4}
    b = mi.load_dict(spec)
    for i in range(len(wi)):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*map(float, wi[i]))
        if mi.is_spectral:
            si.wavelengths = mi.Spectrum(450.0, 500.0, 550.0, 600.0)
        value = np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(*map(float, wo[i])))).ravel()
        assert np.allclose(value, expected[i], rtol=1e-5, atol=1e-7), i
        bs, weight = b.sample(mi.BSDFContext(), si, 0.3, [0.6, 0.2])
        assert np.all(np.isfinite(np.array(weight))) and np.array(weight).max() > 0
    si = interaction()
    for name in ("reflectance", "sigma", "form", "sampling"):
        assert dr.all(b.has_attribute(name)), name
    assert not dr.all(b.has_attribute("foo"))
    assert dr.allclose(0.4, b.eval_attribute_1("reflectance", si))
    scene = scenes.load("directional", materials.resolve(spec),
                        spp=1 if variant.startswith("scalar") else 4, res=8)
    img = np.array(mi.render(scene))
    assert np.all(np.isfinite(img)) and img.max() > 0


def test_textured_reflectance_and_read_only_codes():
    from mitsuba_plugins.orennayar import FORMS, SAMPLINGS
    tex = {"type": "checkerboard", "color0": 0.1, "color1": 0.9}
    b = mi.load_dict({"type": "orennayar", "reflectance": tex, "form": "qualitative",
                      "sampling": "uniform"})
    si = query.interaction(local_dirs([0, 0]))
    si.uv = mi.Point2f([0.25, 0.75], [0.25, 0.25])
    value = np.array(b.eval(mi.BSDFContext(), si, query.directions(local_dirs([0, 0]))))
    assert value[0, 0] != pytest.approx(value[0, 1], rel=0.1)
    params = mi.traverse(b)
    assert FORMS[int(params["form"][0])] == "qualitative"
    assert SAMPLINGS[int(params["sampling"][0])] == "uniform"
    for key in ("form", "sampling"):
        assert params.flags(key) & mi.ParamFlags.ReadOnly
        with pytest.raises(Exception, match="Read-Only"):
            params[key] = mi.UInt32(0)
    assert "form = qualitative" in str(b) and "sigma" in str(b)


@pytest.mark.parametrize("form", ["fujii", "qualitative"])
def test_gradient_of_eval_with_respect_to_sigma_matches_the_formula(form):
    sigma, rho = 0.5, 0.6
    b = mi.load_dict({"type": "orennayar", "form": form, "reflectance": rho})
    params = mi.traverse(b)
    params["sigma"] = mi.Float(sigma)
    dr.enable_grad(params["sigma"])
    params.update()
    wi, wo = local_dirs([50]), local_dirs([60], 20)
    dr.backward(b.eval(mi.BSDFContext(), query.interaction(wi), query.directions(wo))[0])
    h = 1e-6
    fd = (reference_f(form, sigma + h, rho, wi, wo) -
          reference_f(form, sigma - h, rho, wi, wo))[0] / (2 * h) * wo[0, 2]
    assert abs(fd) > 1e-3
    assert float(dr.grad(params["sigma"])[0]) == pytest.approx(fd, rel=1e-3)


def test_fujii_sigma_prime_is_offered_directly_and_reaches_one(llvm_rgb):
    """sigma_prime is Fujii's sigma' (B/A): at normal incidence s = 0, so the albedo is
    rho A = rho / (1 + (1/2 - 2/(3 pi)) sigma'), reachable at sigma' = 1, which no
    sigma gives (its map stops at 0.9); the same sigma' as a sigma's map is the same
    BSDF; bad or conflicting inputs are refused naming sigma_prime."""
    import math

    from mitsuba_plugins.orennayar import fujii_coefficients
    b = mi.load_dict({"type": "orennayar", "sigma_prime": 1.0, "reflectance": 0.8})
    expected = 0.8 / (1 + 0.5 - 2 / (3 * math.pi))
    albedo = float(energy.albedo_table([b], [0.0])["quadrature"].max())
    assert albedo == pytest.approx(expected, rel=1e-4)
    a_on, b_on = fujii_coefficients(0.3)
    prime = float(b_on / a_on)
    one = mi.load_dict({"type": "orennayar", "sigma": 0.3})
    two = mi.load_dict({"type": "orennayar", "sigma_prime": prime})
    rng = np.random.default_rng(0)
    wi = query.spherical(np.arccos(rng.random(64)), 2 * np.pi * rng.random(64))
    wo = query.spherical(np.arccos(rng.random(64)), 2 * np.pi * rng.random(64))
    assert np.allclose(query.evaluate(one, wi, wo), query.evaluate(two, wi, wo), rtol=1e-5)
    params = mi.traverse(two)
    assert "sigma_prime" in params and "sigma" not in params
    for bad in ({"sigma_prime": 0.5, "sigma": 0.3}, {"sigma_prime": 0.5, "form": "qualitative"},
                {"sigma_prime": 1.5}, {"sigma_prime": -0.1}):
        with pytest.raises(Exception, match="sigma_prime"):
            mi.load_dict({"type": "orennayar", **bad})


@pytest.mark.parametrize("sigma_prime", [0.25, 1.0])
def test_the_registry_albedo_of_sigma_prime_is_the_quadrature(sigma_prime):
    """The registry's closed form rho A(sigma') (brdfkit.models.orennayar) against the
    quadrature of the plugin's eval at normal incidence; sigma' = 1 is reachable."""
    from brdfkit import models
    from brdfkit.materials import resolve
    p = {"reflectance": 0.8, "sigma_prime": sigma_prime}
    b = resolve(json.dumps({"type": "orennayar", **p})).load()
    q = energy.quadrature(b, [0.0])[0][0][0]
    assert models.get("orennayar").albedo(p) == pytest.approx(q, abs=2e-4)
