"""The plugins as full Mitsuba citizens (issues 9 and 11): attributes, Python-API
arguments, checked and rolled-back ``mi.traverse`` updates, warnings, stored precision,
and docs/plugins.md's figures for the ``lighting`` form and the lobe-selection weights."""

import os
import subprocess
import sys
import warnings

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import brdfkit
from brdfkit import materials, scenes
from brdfkit.validate import finite

from mitsuba_plugins import EnergyWarning, PluginParameterError

COLOR = [0.5, 0.6, 0.7]
ROOT = os.path.join(os.path.dirname(__file__), "..")


def interaction(theta_deg=30.0):
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.uv = mi.Point2f(0.5, 0.5)
    t = np.radians(theta_deg)
    si.wi = mi.Vector3f(float(np.sin(t)), 0.0, float(np.cos(t)))
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(450.0, 500.0, 550.0, 600.0)
    return si


def flat(x):
    return np.array(x, dtype=np.float64).ravel()


# -- 1. has_attribute / eval_attribute (port of Mitsuba's test03_bsdf_attributes) ---------

ATTRIBUTE_CASES = [
    ({"type": "diffuse", "reflectance": {"type": "rgb", "value": COLOR}}, "reflectance"),
    ({"type": "lambert", "reflectance": {"type": "rgb", "value": COLOR}}, "reflectance"),
    ({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": COLOR},
      "specular_reflectance": 0.25}, "diffuse_reflectance"),
]


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
@pytest.mark.parametrize("spec, name", ATTRIBUTE_CASES, ids=["diffuse", "lambert", "phong"])
def test_bsdf_attributes(variant, spec, name):
    brdfkit.set_variant(variant)
    si = interaction()
    bsdf = mi.load_dict(spec)
    assert dr.all(bsdf.has_attribute(name))
    assert not dr.all(bsdf.has_attribute("foo"))
    assert dr.allclose(COLOR, bsdf.eval_attribute(name, si))
    assert dr.allclose(COLOR, bsdf.eval_attribute_3(name, si))
    assert dr.allclose(np.mean(COLOR), bsdf.eval_attribute_1(name, si))
    # an unknown name: whatever Mitsuba's diffuse does (0 in JIT variants, an error in
    # scalar ones), the plugins do too
    diffuse = mi.load_dict(ATTRIBUTE_CASES[0][0])
    for method in ("eval_attribute", "eval_attribute_1", "eval_attribute_3"):
        outcomes = []
        for b in (diffuse, bsdf):
            try:
                outcomes.append(("value", flat(getattr(b, method)("foo", si)).tolist()))
            except RuntimeError as exc:
                outcomes.append(("error", "Invalid attribute" in str(exc)))
        assert outcomes[0] == outcomes[1], method
    if mi.variant().startswith("llvm_"):
        assert dr.allclose(0.0, bsdf.eval_attribute("foo", si))


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb", "llvm_ad_spectral",
                                     "scalar_spectral"])
def test_phong_float_attributes_and_every_traversed_name(variant):
    brdfkit.set_variant(variant)
    si = interaction()
    ph = mi.load_dict({"type": "phong", "specular_reflectance": 0.25, "exponent": 12})
    for name in ("diffuse_reflectance", "specular_reflectance", "exponent", "form",
                 "sampling"):
        assert dr.all(ph.has_attribute(name)), name
    assert dr.allclose(0.25, ph.eval_attribute_1("specular_reflectance", si))
    assert dr.allclose(0.5, ph.eval_attribute_1("diffuse_reflectance", si))
    lam = mi.load_dict({"type": "lambert", "reflectance": 0.3})
    assert dr.allclose(0.3, lam.eval_attribute_1("reflectance", si))
    assert dr.all(lam.has_attribute("sampling")) and not dr.all(lam.has_attribute("form"))


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
def test_form_and_sampling_stay_visible_by_name_and_as_read_only_codes(variant):
    brdfkit.set_variant(variant)
    from mitsuba_plugins.lambert import SAMPLINGS as LAMBERT_SAMPLINGS
    from mitsuba_plugins.phong import FORMS, SAMPLINGS
    ph = mi.load_dict({"type": "phong", "form": "lighting", "sampling": "cosine"})
    assert (ph.form, ph.sampling) == ("lighting", "cosine")
    params = mi.traverse(ph)
    assert FORMS[int(params["form"][0])] == "lighting"
    assert SAMPLINGS[int(params["sampling"][0])] == "cosine"
    for key in ("form", "sampling"):
        assert params.flags(key) & mi.ParamFlags.ReadOnly
        assert params.flags(key) & mi.ParamFlags.NonDifferentiable
        with pytest.raises(Exception, match="Read-Only"):
            params[key] = mi.UInt32(0)
    assert "form = lighting" in str(ph) and "sampling = cosine" in str(ph)
    lam = mi.load_dict({"type": "lambert", "sampling": "uniform"})
    assert lam.sampling == "uniform"
    assert LAMBERT_SAMPLINGS[int(mi.traverse(lam)["sampling"][0])] == "uniform"
    assert "sampling = uniform" in str(lam)


# -- 2. sample() takes what Mitsuba's Python API takes ---------------------------------

@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb", "scalar_spectral"])
@pytest.mark.parametrize("spec", [{"type": "phong", "exponent": 20}, {"type": "lambert"}])
def test_sample_accepts_lists_tuples_points_and_python_floats(variant, spec):
    brdfkit.set_variant(variant)
    bsdf, ctx, si = mi.load_dict(spec), mi.BSDFContext(), interaction(40)
    results = []
    for s1 in (0.2, 0.8):
        for s2 in ([0.3, 0.6], (0.3, 0.6), mi.Point2f(0.3, 0.6)):
            for u in (s1, mi.Float(s1)):
                bs, weight = bsdf.sample(ctx, si, u, s2)
                results.append((s1, flat(bs.wo).tolist(), float(flat(bs.pdf)[0]),
                                flat(weight).tolist()))
    for s1 in (0.2, 0.8):
        same = [r[1:] for r in results if r[0] == s1]
        assert all(r == same[0] for r in same)
        assert same[0][1] > 0 and np.all(np.isfinite(same[0][2]))
    # eval takes a list for wo too
    wo = [0.0, 0.0, 1.0]
    assert np.array_equal(flat(bsdf.eval(ctx, si, wo)),
                          flat(bsdf.eval(ctx, si, mi.Vector3f(*wo))))


def test_plugins_sample_inside_mitsubas_blendbsdf_with_python_arguments():
    """Mitsuba's blendbsdf test calls sample(ctx, si, 0.3, [0.5, 0.5]); a Python plugin
    nested in the C++ blendbsdf gets called back with Mitsuba's own types."""
    ctx, si = mi.BSDFContext(), interaction(30)
    for inner in ({"type": "phong", "exponent": 10}, {"type": "lambert"}):
        blend = mi.load_dict({"type": "blendbsdf", "weight": 0.5, "bsdf_0": inner,
                              "bsdf_1": {"type": "diffuse"}})
        bs, weight = blend.sample(ctx, si, 0.3, [0.5, 0.5])
        assert float(flat(bs.pdf)[0]) > 0 and np.all(np.isfinite(flat(weight)))
        assert flat(weight).max() > 0


# -- 3. traverse updates are checked, and a bad one keeps the previous value -------------

def evaluate(bsdf, ctx=None):
    si = interaction(35)
    wo = mi.Vector3f(float(-np.sin(np.radians(30))), 0.05, float(np.cos(np.radians(30))))
    return flat(bsdf.eval(ctx or mi.BSDFContext(), si, wo))


NAN, INF = float("nan"), float("inf")
PHONG = {"type": "phong", "exponent": 20,
         "diffuse_reflectance": {"type": "rgb", "value": [0.2, 0.3, 0.4]},
         "specular_reflectance": 0.3}
LAMBERT = {"type": "lambert", "reflectance": {"type": "rgb", "value": [0.2, 0.3, 0.4]}}
BAD_UPDATES = [
    (PHONG, "exponent", -1.0), (PHONG, "exponent", NAN), (PHONG, "exponent", INF),
    (PHONG, "exponent", 1e40),
    (PHONG, "diffuse_reflectance.value", [-0.1, 0.2, 0.3]),
    (PHONG, "diffuse_reflectance.value", [NAN, 0.2, 0.3]),
    (PHONG, "specular_reflectance.value", -0.5), (PHONG, "specular_reflectance.value", NAN),
    (PHONG, "specular_reflectance.value", INF),
    (LAMBERT, "reflectance.value", [0.1, -0.2, 0.1]),
    (LAMBERT, "reflectance.value", [0.1, NAN, 0.1]),
    (LAMBERT, "reflectance.value", [0.1, 0.2, 1e39]),
]


def as_param(like, value):
    return type(like)(*value) if isinstance(value, list) else type(like)(value)


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
@pytest.mark.parametrize("spec, key, bad", BAD_UPDATES)
def test_a_bad_update_raises_and_keeps_the_previous_value(variant, spec, key, bad):
    brdfkit.set_variant(variant)
    bsdf = mi.load_dict(spec)
    params = mi.traverse(bsdf)
    before, value_before = evaluate(bsdf), flat(params[key]).tolist()
    params[key] = as_param(params[key], bad)
    with pytest.raises(PluginParameterError) as err:
        params.update()
    name = key.split(".")[0]
    assert f"parameter {name}=" in str(err.value) and "must be" in str(err.value)
    assert "previous value" in str(err.value) and "is kept" in str(err.value)
    assert flat(params[key]).tolist() == value_before
    assert np.array_equal(evaluate(bsdf), before)
    assert np.all(np.isfinite(evaluate(bsdf)))
    # and the BSDF still takes good updates
    good = 5.0 if key == "exponent" else 0.1
    params[key] = as_param(params[key], [good] * len(value_before) if isinstance(bad, list)
                           else good)
    params.update()
    assert not np.array_equal(evaluate(bsdf), before)


def test_a_bad_update_rolls_back_everything_that_update_changed():
    bsdf = mi.load_dict(PHONG)
    params = mi.traverse(bsdf)
    before = evaluate(bsdf)
    params["exponent"] = 7.0                                   # fine on its own
    params["diffuse_reflectance.value"] = mi.Color3f(-1, 0, 0)  # not fine
    with pytest.raises(PluginParameterError, match="diffuse_reflectance"):
        params.update()
    assert params["exponent"][0] == 20
    assert np.array_equal(evaluate(bsdf), before)


def test_a_bad_update_of_a_textured_reflectance_restores_the_texture():
    tex = {"type": "checkerboard", "color0": 0.1, "color1": 0.6}
    bsdf = mi.load_dict({"type": "lambert", "reflectance": tex})
    params = mi.traverse(bsdf)
    si = interaction(20)
    si.uv = mi.Point2f([0.25, 0.75], [0.25, 0.25])
    wo = mi.Vector3f([0.0, 0.0], [0.0, 0.0], [1.0, 1.0])
    before = flat(bsdf.eval(mi.BSDFContext(), si, wo))
    params["reflectance.color1.value"] = mi.Float(-2.0)
    with pytest.raises(PluginParameterError, match="reflectance"):
        params.update()
    assert params["reflectance.color1.value"][0] == pytest.approx(0.6)
    assert np.array_equal(flat(bsdf.eval(mi.BSDFContext(), si, wo)), before)


def test_after_a_bad_update_the_scene_renders_as_before_without_recompiling():
    scene = scenes.load("directional", materials.resolve("phong-normalized"), spp=4, res=16)
    params = mi.traverse(scene)
    key = "material.exponent"
    params[key] = 50.0
    params.update()
    reference = np.array(mi.render(scene, seed=2))
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        for bad in (-3.0, 1e40):
            params[key] = bad
            with pytest.raises(PluginParameterError):
                params.update()
        dr.kernel_history()                                 # clear
        again = np.array(mi.render(scene, seed=2))
        jit = [h for h in dr.kernel_history() if h["type"] == dr.KernelType.JIT]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert np.array_equal(again, reference)
    assert jit and all(h.get("cache_hit", 0) for h in jit)


def test_gradients_still_flow_through_a_checked_exponent():
    bsdf = mi.load_dict({"type": "phong", "exponent": 10, "form": "brdf"})
    params = mi.traverse(bsdf)
    params["exponent"] = mi.Float(12.0)
    dr.enable_grad(params["exponent"])
    params.update()
    si = interaction(30)
    wo = mi.Vector3f(float(-np.sin(np.radians(35))), 0.0, float(np.cos(np.radians(35))))
    value = bsdf.eval(mi.BSDFContext(), si, wo)
    dr.backward(value[0])
    cos_phi, cos_o = np.cos(np.radians(5)), np.cos(np.radians(35))
    expected = 0.2 * cos_phi ** 12 * np.log(cos_phi) * cos_o       # d/dn ks cos^n cos_o
    assert float(dr.grad(params["exponent"])[0]) == pytest.approx(expected, rel=1e-3)


# -- 4. warnings: Python warnings, each once, one plain line -----------------------------

def test_lambert_above_one_warns_and_below_does_not():
    with pytest.warns(EnergyWarning, match=r"lambert: reflectance reaches 1\.5 > 1"):
        mi.load_dict({"type": "lambert", "reflectance": 1.5})
    with warnings.catch_warnings():
        warnings.simplefilter("error", EnergyWarning)
        mi.load_dict({"type": "lambert", "reflectance": 1.0})
        mi.load_dict({"type": "lambert", "reflectance": {"type": "rgb",
                                                          "value": [1.0, 1.0, 1.0]}})


def test_an_update_that_gains_energy_warns():
    bsdf = mi.load_dict({"type": "phong", "diffuse_reflectance": 0.5,
                         "specular_reflectance": 0.2})
    params = mi.traverse(bsdf)
    params["specular_reflectance.value"] = 0.9
    with pytest.warns(EnergyWarning, match=r"reaches 1\.4 > 1"):
        params.update()


WARN_SCRIPT = """
import brdfkit, mitsuba as mi
brdfkit.set_variant({variant!r})
for _ in range(3):                 # brdfkit's check command loads each material twice
    mi.load_dict({spec!r})
"""


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
@pytest.mark.slow
@pytest.mark.parametrize("spec, needle", [
    ({"type": "phong", "diffuse_reflectance": 0.8, "specular_reflectance": 0.5},
     "phong: diffuse_reflectance + specular_reflectance reaches 1.3 > 1"),
    ({"type": "lambert", "reflectance": 1.2}, "lambert: reflectance reaches 1.2 > 1")])
def test_each_warning_is_one_plain_line_on_a_piped_stderr(variant, spec, needle):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    proc = subprocess.run([sys.executable, "-c", WARN_SCRIPT.format(variant=variant,
                                                                       spec=spec)],
                          cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0] and "EnergyWarning" in lines[0] and needle not in proc.stdout
    assert "\x1b[" not in proc.stderr + proc.stdout


# -- 5. parameters are checked in the precision they are stored in ------------------------

@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
@pytest.mark.parametrize("n", [1e40, 3.5e38])
def test_an_exponent_beyond_float32_fails_at_load_time_saying_the_range(variant, n):
    brdfkit.set_variant(variant)
    with pytest.raises(RuntimeError) as err:
        mi.load_dict({"type": "phong", "exponent": n})
    msg = str(err.value)
    assert "parameter exponent=" in msg
    assert "a finite float >= 0 representable in float32 (<= 3.4e38)" in msg


@pytest.mark.parametrize("form", ["normalized", "brdf", "lighting"])
def test_the_largest_float32_exponent_keeps_eval_and_sampling_finite(form):
    top = float(np.finfo(np.float32).max)
    bsdf = mi.load_dict({"type": "phong", "form": form, "exponent": top})
    assert mi.traverse(bsdf)["exponent"][0] == top
    rec = finite.finite(bsdf)
    assert rec.passed, rec.figures["first_bad"]
    si = interaction(0)
    peak = flat(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1)))
    assert np.all(np.isfinite(peak))
    if form == "normalized":              # ks (n+2)/(2 pi) at the mirror direction
        assert peak[0] == pytest.approx(0.5 / np.pi + 0.2 * (top + 2) / (2 * np.pi),
                                        rel=1e-5)
    for u in (0.01, 0.99):                # lobe and cosine strategies
        bs, weight = bsdf.sample(mi.BSDFContext(), si, u, [0.3, 0.7])
        assert np.all(np.isfinite(flat(weight))) and np.all(np.isfinite(flat(bs.pdf)))


# -- 7. docs/plugins.md's figures, from an independent quadrature -----------------------------

def lighting_albedo_closed_form(theta, kd, ks):
    """n = 1, light along wi: int (r.w)+ (n.w) dw = (2/3)((pi - t) cos t + sin t) for
    unit vectors at angle t (r = mirror of wi, at theta_i from the normal)."""
    return kd + ks * (2 / 3) * ((np.pi - theta) * np.cos(theta) + np.sin(theta)) / (
        np.pi * np.cos(theta))


def lighting_albedo_dblquad(theta, kd, ks):
    """The same integral by adaptive quadrature (nested scipy quad): over phi in
    [0, pi] (the integrand is even in phi) split where (r.w) crosses 0, where it has a
    kink, then over theta_o."""
    from scipy import integrate
    st, ct = np.sin(theta), np.cos(theta)

    def inner(t):
        a, b = -st * np.sin(t), ct * np.cos(t)          # r.w = a cos(phi) + b
        kink = [float(np.arccos(-b / a))] if a != 0 and abs(b / a) < 1 else None
        v, _ = integrate.quad(lambda phi: max(0.0, a * np.cos(phi) + b), 0.0, np.pi,
                              points=kink, epsabs=1e-13, epsrel=1e-12, limit=200)
        return 2 * v * np.cos(t) * np.sin(t)

    val, _ = integrate.quad(inner, 0.0, np.pi / 2, epsabs=1e-12, epsrel=1e-11, limit=200)
    return kd + ks * val / (np.pi * np.cos(theta))


@pytest.mark.slow
@pytest.mark.parametrize("kd, crossing", [(0.2, 70.3357), (0.0, 76.2261)])
def test_lighting_albedo_crosses_one_where_the_readme_says(kd, crossing):
    from scipy.optimize import brentq
    ks = 0.8
    root = np.degrees(brentq(lambda t: lighting_albedo_closed_form(t, kd, ks) - 1,
                             np.radians(30), np.radians(89.9), xtol=1e-12))
    assert root == pytest.approx(crossing, abs=1e-3)
    # the closed form agrees with a direct quadrature of the integral
    for t in (0.0, 45.0, crossing, 85.0):
        assert lighting_albedo_dblquad(np.radians(t), kd, ks) == pytest.approx(
            lighting_albedo_closed_form(np.radians(t), kd, ks), rel=1e-6)
    # and the plugin, integrated on a midpoint grid, crosses 1 at that angle
    bsdf = mi.load_dict({"type": "phong", "form": "lighting", "exponent": 1,
                         "diffuse_reflectance": kd, "specular_reflectance": ks})
    ctx = mi.BSDFContext(mi.TransportMode.Importance)
    nt, nphi = 600, 1200
    t = (np.arange(nt) + 0.5) * (np.pi / 2) / nt
    phi = (np.arange(nphi) + 0.5) * 2 * np.pi / nphi
    T, P = [a.ravel() for a in np.meshgrid(t, phi, indexing="ij")]
    wo = mi.Vector3f(np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T))
    area = np.sin(T) * (np.pi / 2 / nt) * (2 * np.pi / nphi)
    albedos = []
    for theta in (60.0, crossing - 0.3, crossing + 0.3):
        si = dr.zeros(mi.SurfaceInteraction3f, len(T))
        th = np.radians(theta)
        si.wi = mi.Vector3f(float(np.sin(th)), 0.0, float(np.cos(th)))
        albedos.append(float(np.sum(np.array(bsdf.eval(ctx, si, wo))[0] * area)))
        assert albedos[-1] == pytest.approx(lighting_albedo_closed_form(th, kd, ks),
                                            abs=1e-3)
    assert albedos[1] < 1 - 4e-3 and albedos[2] > 1 + 4e-3   # beyond the grid's error


def test_lobe_selection_weights_are_channel_means_not_luminance():
    kd, ks, n = np.array([0.7, 0.2, 0.1]), np.array([0.1, 0.3, 0.6]), 10
    bsdf = mi.load_dict({"type": "phong", "exponent": n,
                         "diffuse_reflectance": {"type": "rgb", "value": kd.tolist()},
                         "specular_reflectance": {"type": "rgb", "value": ks.tolist()}})
    theta_i, theta_o = np.radians(20), np.radians([20, 25, 40, 70])
    si = dr.zeros(mi.SurfaceInteraction3f, len(theta_o))
    si.wi = mi.Vector3f(float(np.sin(theta_i)), 0.0, float(np.cos(theta_i)))
    wo = mi.Vector3f(-np.sin(theta_o), np.zeros(4), np.cos(theta_o))
    pdf = np.array(bsdf.pdf(mi.BSDFContext(), si, wo))
    lobe = (n + 1) / (2 * np.pi) * np.cos(theta_o - theta_i) ** n
    mixture = lambda p: (1 - p) * np.cos(theta_o) / np.pi + p * lobe
    p_mean = ks.mean() / (kd.mean() + ks.mean())
    y = np.array([0.212671, 0.715160, 0.072169])      # Mitsuba 0.6's getLuminance()
    p_lum = ks @ y / (kd @ y + ks @ y)
    assert p_mean == pytest.approx(0.5) and p_lum == pytest.approx(0.483, abs=5e-4)
    assert np.allclose(pdf, mixture(p_mean), rtol=1e-5)
    assert not np.allclose(pdf, mixture(p_lum), rtol=1e-2)
    # the two pdfs differ by at most the ratio of the lobe probabilities, 3.6 %,
    # approached where the lobe dominates (it does at 20 degrees: 2.5 % there)
    ratio = mixture(p_mean) / mixture(p_lum)
    assert p_mean / p_lum - 1 == pytest.approx(0.036, abs=5e-4)
    assert (1 - p_mean) / (1 - p_lum) <= ratio.min() and ratio.max() <= p_mean / p_lum
    assert ratio.max() - 1 > 0.02


@pytest.mark.parametrize("spec, name", [
    ({"type": "phong", "exponent": True}, "exponent"),
    ({"type": "blinnphong", "exponent": False}, "exponent"),
    ({"type": "orennayar", "sigma": True}, "sigma")])
def test_a_boolean_where_a_float_is_expected_is_refused(spec, name):
    """Mitsuba's own plugins refuse a bool for a float; True is not 1.0."""
    with pytest.raises(Exception, match=f"{name}=.*not a boolean"):
        mi.load_dict(spec)
