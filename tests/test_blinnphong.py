"""The blinnphong plugin: its normalisation, albedos, validator checks, sampling,
its parameter messages and the Walter et al. mapping to Beckmann.  The contract
(weights, labels, bad updates, variants, gradients) is tests/test_contract.py's.  Expected values are derived in closed form or by an independent
quadrature written here, never copied from a run of the plugin."""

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
TEST_SIGNIFICANCE = 1e-4          # as in tests/test_plugins_laws.py


def C(n):
    """C(n) = (n+2)(n+4) / (8 pi (n + 2^(-n/2))), the closed form under test."""
    return (n + 2) * (n + 4) / (8 * np.pi * (n + 2.0 ** (-n / 2)))


def eval_at(bsdf, wi, wo, ctx=None):
    return np.array(bsdf.eval(ctx or mi.BSDFContext(), query.interaction(wi),
                              query.directions(wo)))


def reference_f_cos(wi, wo, kd, ks, n):
    """f cos(theta_o) from the formula, in float64."""
    h = wi + wo
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    return (kd / np.pi + ks * C(n) * np.maximum(h[:, 2], 0) ** n) * wo[:, 2]


# -- the normalisation ---------------------------------------------------------------

@pytest.mark.parametrize("n", [0, 0.5, 1, 10, 100, 1000, 1e4])
def test_normalisation_gives_specular_albedo_ks_at_normal_incidence_by_quadrature(n):
    """At wi = normal, h is at theta_o/2: albedo/C = 2 pi int cos^n(t/2) cos t sin t dt."""
    from scipy import integrate
    # the lobe has width ~ 2/sqrt(n) in t: give quad the scale
    points = [min(np.pi / 2, k * 2 / np.sqrt(max(n, 1))) for k in (1, 4, 16)]
    val, err = integrate.quad(lambda t: np.cos(t / 2) ** n * np.cos(t) * np.sin(t),
                              0, np.pi / 2, points=points, epsabs=1e-15, epsrel=1e-12,
                              limit=200)
    assert 2 * np.pi * val * C(n) == pytest.approx(1.0, rel=1e-9)


def test_normalisation_by_a_two_dimensional_quadrature_over_wo():
    """The same, integrating over the hemisphere of wo with h = normalize(n + wo)."""
    from scipy import integrate
    for n in (3.0, 40.0):
        def integrand(phi, t):
            wo = np.array([np.sin(t) * np.cos(phi), np.sin(t) * np.sin(phi), np.cos(t)])
            h = (wo + [0, 0, 1]) / np.linalg.norm(wo + [0, 0, 1])
            return C(n) * h[2] ** n * np.cos(t) * np.sin(t)
        val, _ = integrate.dblquad(integrand, 0, np.pi / 2, 0, 2 * np.pi,
                                   epsabs=1e-11, epsrel=1e-10)
        assert val == pytest.approx(1.0, rel=1e-8)


@pytest.mark.parametrize("n, factor", [(1, 1.02426), (10, 1.07478), (100, 1.01810),
                                       (1000, 1.00198)])
def test_the_popular_approximation_is_off_by_what_the_docstring_says(n, factor):
    assert (n + 8) / (8 * np.pi) / C(n) == pytest.approx(factor, abs=5e-6)


def test_the_plugin_uses_the_closed_form():
    from mitsuba_plugins.blinnphong import normalization
    for n in (0.0, 1.0, 30.0, 1e4, 3e38):
        assert float(normalization(mi.Float(n))[0]) == pytest.approx(C(n), rel=2e-6)


# -- albedos -------------------------------------------------------------------------------

def albedo(bsdf, angles, seed=0):
    rec = energy.energy(bsdf, angles=angles, seed=seed)
    ch = rec.figures["channels"]
    return (np.array(ch["quadrature"]), np.array(ch["monte_carlo"]), np.array(ch["stderr"]),
            np.array(ch["quadrature_error"]), rec)


@pytest.mark.parametrize("n", [0, 1, 10, 100, 1000, 10000])
@pytest.mark.parametrize("kd, ks", [(0.5, 0.5), (0.0, 1.0), (0.7, 0.2)])
def test_albedo_at_normal_incidence_is_kd_plus_ks(load, n, kd, ks):
    b = load({"type": "blinnphong", "exponent": n, "diffuse_reflectance": kd,
              "specular_reflectance": ks})
    quad, mc, se, qerr, _ = albedo(b, [0.0])
    assert abs(quad[0, 0] - (kd + ks)) <= qerr[0, 0] + 1e-5
    assert qerr[0, 0] < 1e-3
    assert abs(mc[0, 0] - (kd + ks)) <= 4.0 * se[0, 0] + 2e-5


@pytest.mark.parametrize("n", [0, 1, 30, 1000])
def test_albedo_never_exceeds_kd_plus_ks(load, n):
    b = load({"type": "blinnphong", "exponent": n, "diffuse_reflectance": 0.3,
              "specular_reflectance": 0.7})
    quad, *_ = albedo(b, np.linspace(0, 89, 16))
    assert quad.max() <= 1.0 + 1e-4
    if n > 0:
        assert quad[-1, 0] < quad[0, 0]


def test_n_zero_is_lambertian():
    """C(0) = 1/pi: the specular term is then ks/pi, so f = (kd + ks)/pi."""
    b = mi.load_dict({"type": "blinnphong", "exponent": 0, "diffuse_reflectance": 0.3,
                      "specular_reflectance": 0.2})
    wi, wo = local_dirs([0, 40, 80]), local_dirs([70, 10, 85], [0, 100, 200])
    assert np.allclose(eval_at(b, wi, wo)[0], 0.5 / np.pi * wo[:, 2], rtol=1e-6)


@pytest.mark.parametrize("n", [100, 1000])
def test_sharp_lobe_albedo_falls_as_cos_squared_of_incidence(load, n):
    """Without the microfacet 1/(4 cos_i cos_o), a sharp lobe reflects ~ ks cos^2(theta_i)
    (4 cos_i cos_o |wo.h| C(n) 2pi/(n+1) -> cos_i^2 at the mirror direction).  The
    O(1/n) correction is measured, not derived: rho/cos^2(theta_i) - 1 = 0.0067 and
    0.060 at n = 100, 0.00067 and 0.0060 at n = 1000 (30 and 60 degrees), i.e. about
    2 tan^2(theta_i)/n; asserted to lie in (0, 4 tan^2(theta_i)/n)."""
    b = load({"type": "blinnphong", "exponent": n, "diffuse_reflectance": 0.0,
              "specular_reflectance": 1.0})
    angles = np.radians([30.0, 60.0])
    quad, *_ = albedo(b, np.degrees(angles))
    excess = quad[:, 0] / np.cos(angles) ** 2 - 1
    assert np.all(excess > 0) and np.all(excess < 4 * np.tan(angles) ** 2 / n)


# -- the validator, as for phong -----------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["mixture", "cosine", "uniform"])
@pytest.mark.parametrize("n", [1, 30, 1000, 1e4])
@pytest.mark.parametrize("seed", SEEDS)
def test_validator_passes_every_strategy_and_exponent(load, strategy, n, seed):
    b = load({"type": "blinnphong", "exponent": n, "sampling": strategy,
              "diffuse_reflectance": 0.3, "specular_reflectance": 0.6})
    # Cosine or uniform sampling of an n = 1e4 lobe hits it rarely at grazing incidence,
    # and the sample standard error of 2^16 weights is then unreliable (seed 2 at
    # 71-89 degrees: a 12 % disagreement); 2^20 samples, as for any sharp lobe.
    rare = strategy != "mixture" and n >= 1e4
    options = {"energy": {"samples": 1 << 20}} if rare else None
    results = validate(b, seed=seed, significance=TEST_SIGNIFICANCE, options=options)
    failed = {k: r.summary for k, r in results.items() if r.verdict == "fail"}
    assert not failed


@pytest.mark.parametrize("n", [1, 100, 1e4, 1e5])
def test_reciprocity_is_exact(load, n):
    rec = reciprocity.reciprocity(load({"type": "blinnphong", "exponent": n,
                                        "diffuse_reflectance": 0.1}), pairs=300_000)
    assert rec.passed, rec.summary
    assert rec.figures["max_rel_error"] < 1e-5


@pytest.mark.parametrize("n", [0, 1, 1e3, 1e5])
@pytest.mark.parametrize("strategy", ["mixture", "cosine", "uniform"])
def test_no_nan_at_grazing_angles_or_huge_exponents(n, strategy):
    rec = finite.finite(mi.load_dict({"type": "blinnphong", "exponent": n,
                                      "sampling": strategy}))
    assert rec.passed, rec.figures["first_bad"]


def test_the_largest_float32_exponent_keeps_eval_and_sampling_finite():
    top = float(np.finfo(np.float32).max)
    bsdf = mi.load_dict({"type": "blinnphong", "exponent": top})
    rec = finite.finite(bsdf)
    assert rec.passed, rec.figures["first_bad"]
    si = query.interaction(local_dirs([0]))
    peak = np.array(bsdf.eval(mi.BSDFContext(), si, query.directions(local_dirs([0]))))
    assert np.all(np.isfinite(peak))
    assert peak[0, 0] == pytest.approx(0.5 / np.pi + 0.2 * C(top), rel=1e-5)


def test_wo_opposite_wi_and_below_the_horizon_give_zero(load):
    b = load({"type": "blinnphong", "exponent": 1e5})
    wi = local_dirs([0, 45, 89.999, 90, 120])
    value, pdf = query.eval_pdf(b, wi, -wi)
    assert np.all(value == 0) and np.all(pdf == 0)


# -- eval, pdf and sample against the formulas -------------------------------------------

XML = """<bsdf version="3.0.0" type="blinnphong">
    <float name="exponent" value="25"/>
    <rgb name="diffuse_reflectance" value="0.1, 0.2, 0.3"/>
    <float name="specular_reflectance" value="0.4"/>
</bsdf>"""


def test_xml_and_dict_give_the_formula():
    a = mi.load_string(XML)
    b = mi.load_dict({"type": "blinnphong", "exponent": 25,
                      "diffuse_reflectance": {"type": "rgb", "value": [0.1, 0.2, 0.3]},
                      "specular_reflectance": 0.4})
    wi, wo = local_dirs([30, 60, 5, 80]), local_dirs([40, 10, 50, 85], [180, 180, 30, 270])
    assert np.array_equal(eval_at(a, wi, wo), eval_at(b, wi, wo))
    for c, kd in enumerate([0.1, 0.2, 0.3]):
        assert np.allclose(eval_at(a, wi, wo)[c], reference_f_cos(wi, wo, kd, 0.4, 25),
                           rtol=1e-5)


def test_pdf_is_the_exact_mixture():
    kd, ks, n = np.array([0.7, 0.2, 0.1]), np.array([0.1, 0.3, 0.6]), 40
    b = mi.load_dict({"type": "blinnphong", "exponent": n,
                      "diffuse_reflectance": {"type": "rgb", "value": kd.tolist()},
                      "specular_reflectance": {"type": "rgb", "value": ks.tolist()}})
    wi, wo = local_dirs([20] * 4), local_dirs([20, 25, 40, 70], [180, 170, 180, 90])
    _, pdf = query.eval_pdf(b, wi, wo)
    h = (wi + wo) / np.linalg.norm(wi + wo, axis=-1, keepdims=True)
    lobe = (n + 1) / (2 * np.pi) * h[:, 2] ** n / (4 * np.sum(wo * h, axis=-1))
    p = ks.mean() / (kd.mean() + ks.mean())
    assert np.allclose(pdf, (1 - p) * wo[:, 2] / np.pi + p * lobe, rtol=1e-5)


def test_lobe_samples_reflect_wi_about_h():
    """Specular-only: every sample is wo = 2 (wi.h) h - wi, so h = normalize(wi + wo)
    is the sampled half vector, whose cos(theta_h) has density (n+1) cos^n sin in
    theta_h: P(cos theta_h > c) = 1 - c^(n+1)."""
    n = 50
    b = mi.load_dict({"type": "blinnphong", "exponent": n, "diffuse_reflectance": 0.0,
                      "specular_reflectance": 1.0})
    gen = np.random.default_rng(5)
    m = 200_000
    u2 = gen.random((m, 2)).astype(np.float32).astype(np.float64)   # as the plugin sees it
    s = query.sample(b, local_dirs([0] * m), gen.random(m), u2)
    h = s["wo"] + [0, 0, 1]
    cos_h = h[:, 2] / np.linalg.norm(h, axis=-1)
    live = s["pdf"] > 0                      # wo above the horizon
    assert live.mean() > 0.99
    assert np.allclose(cos_h[live], (1 - u2[live, 0]) ** (1 / (n + 1)), rtol=1e-5)


def test_textured_reflectances_vary_over_the_surface():
    tex = {"type": "checkerboard", "color0": 0.1, "color1": 0.9}
    b = mi.load_dict({"type": "blinnphong", "diffuse_reflectance": tex,
                      "specular_reflectance": tex})
    si = query.interaction(local_dirs([0, 0]))
    si.uv = mi.Point2f([0.25, 0.75], [0.25, 0.25])
    value = np.array(b.eval(mi.BSDFContext(), si, query.directions(local_dirs([0, 0]))))
    assert value[0, 0] != pytest.approx(value[0, 1], rel=0.1)


def interaction(theta_deg=30.0):
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.uv = mi.Point2f(0.5, 0.5)
    t = np.radians(theta_deg)
    si.wi = mi.Vector3f(float(np.sin(t)), 0.0, float(np.cos(t)))
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(450.0, 500.0, 550.0, 600.0)
    return si


def test_energy_gain_warns_and_kd_plus_ks_one_does_not():
    with pytest.warns(EnergyWarning, match=r"blinnphong: .*reaches 1\.3 > 1"):
        mi.load_dict({"type": "blinnphong", "diffuse_reflectance": 0.8,
                      "specular_reflectance": 0.5})
    with warnings.catch_warnings():
        warnings.simplefilter("error", EnergyWarning)
        mi.load_dict({"type": "blinnphong", "diffuse_reflectance": 0.5,
                      "specular_reflectance": 0.5})


def test_gradient_of_eval_with_respect_to_the_exponent_is_analytic():
    n = 12.0
    b = mi.load_dict({"type": "blinnphong", "exponent": 10, "diffuse_reflectance": 0.0})
    params = mi.traverse(b)
    params["exponent"] = mi.Float(n)
    dr.enable_grad(params["exponent"])
    params.update()
    si = interaction(30)
    t = np.radians(40)
    wo = mi.Vector3f(float(-np.sin(t)), 0.0, float(np.cos(t)))
    dr.backward(b.eval(mi.BSDFContext(), si, wo)[0])
    cos_h, cos_o = np.cos(np.radians(5)), np.cos(t)
    dC = (C(n + 1e-5) - C(n - 1e-5)) / 2e-5
    expected = 0.2 * cos_o * (dC * cos_h ** n + C(n) * cos_h ** n * np.log(cos_h))
    assert float(dr.grad(params["exponent"])[0]) == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("variant", ["scalar_rgb", "scalar_spectral", "llvm_ad_spectral"])
def test_every_variant_evaluates_samples_and_renders(variant):
    spec = {"type": "blinnphong", "exponent": 20, "diffuse_reflectance": 0.2,
            "specular_reflectance": 0.6}
    wi, wo = local_dirs([0, 30, 70, 89.9]), local_dirs([10, 30, 60, 89.9], 180)
    expected = reference_f_cos(wi, wo, 0.2, 0.6, 20)
    brdfkit.set_variant(variant)
    b = mi.load_dict(spec)
    for i in range(len(wi)):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*map(float, wi[i]))
        if mi.is_spectral:
            si.wavelengths = mi.Spectrum(450.0, 500.0, 550.0, 600.0)
        value = np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(*map(float, wo[i])))).ravel()
        assert np.allclose(value, expected[i], rtol=1e-5, atol=1e-7), i
        bs, weight = b.sample(mi.BSDFContext(), si, 0.3, mi.Point2f(0.6, 0.2))
        assert np.all(np.isfinite(np.array(weight)))
    scene = scenes.load("directional", materials.resolve(spec),
                        spp=1 if variant.startswith("scalar") else 4, res=8)
    img = np.array(mi.render(scene))
    assert np.all(np.isfinite(img)) and img.max() > 0


# -- Walter et al.'s mapping to Beckmann ---------------------------------------------------

@pytest.mark.parametrize("alpha", [0.05, 0.1])
def test_walter_mapping_tracks_beckmann_near_the_specular_peak(alpha):
    """n = 2/alpha^2 - 2 makes D_BP = (n+2)/(2 pi) cos^n(theta_h) equal Beckmann's D at
    h = normal (both 1/(pi alpha^2)).  Against roughconductor (beckmann, F = 1), in the
    plane of incidence at 30 degrees:

    * the peak ratio is 4 cos_i cos_o C(n) / (D(0) G) = cos^2(30) (n+4)/(n + 2^(-n/2)),
      since G = 1 there (Smith's G1 argument 1/(alpha tan 30) >= 17, where Mitsuba's
      rational G1 is exactly 1) and F = 1 for both: the plugin is normalised at normal
      incidence and lacks the microfacet 1/(4 cos_i cos_o).  Asserted to float32 (1e-4).
    * after dividing out that factor, what remains is D_BP/D_Beckmann, whose log is
      -t^2 + t^4 (1/(2 alpha^2) - 1/6) + t^6 (1/(3 alpha^2) - 2/45) + ... in t = theta_h;
      at the lobe's edge t = 2 alpha (D down to e^-4) that is 4 alpha^2 + 18.7 alpha^4,
      its largest deviation, so max |D_BP/D_B - 1| over |t| <= 2 alpha lies in
      [4 alpha^2, 4 alpha^2 + 40 alpha^4] (the exp adds 8 alpha^4; 40 leaves room for
      O(alpha^6)).  Measured: 0.0102 (alpha 0.05), 0.0428 (alpha 0.1).
    * the albedo at normal incidence agrees (1 for both within 1e-3; Beckmann's
      shadowing loss is below that at these alpha)."""
    n = 2 / alpha ** 2 - 2
    bp = mi.load_dict({"type": "blinnphong", "exponent": n, "diffuse_reflectance": 0.0,
                       "specular_reflectance": 1.0})
    bk = mi.load_dict({"type": "roughconductor", "distribution": "beckmann", "alpha": alpha,
                       "material": "none"})
    ti = np.radians(30)
    to = ti + np.linspace(-4 * alpha, 4 * alpha, 401)       # theta_h in [-2a, 2a]
    wi = np.tile([[np.sin(ti), 0, np.cos(ti)]], (len(to), 1))
    wo = np.stack([-np.sin(to), 0 * to, np.cos(to)], -1)
    f_bp, f_bk = eval_at(bp, wi, wo)[0], eval_at(bk, wi, wo)[0]
    mid = len(to) // 2
    assert f_bp[mid] / f_bk[mid] == pytest.approx(np.cos(ti) ** 2 * (n + 4) /
                                                  (n + 2 ** (-n / 2)), rel=1e-4)
    d_ratio = f_bp / f_bk / (4 * np.cos(ti) * np.cos(to) * C(n) * 2 * np.pi / (n + 2))
    deviation = np.abs(d_ratio - 1).max()
    assert 4 * alpha ** 2 * (1 - 1e-3) <= deviation <= 4 * alpha ** 2 + 40 * alpha ** 4
    quad_bp, *_ = albedo(bp, [0.0])
    quad_bk, *_ = albedo(bk, [0.0])
    assert abs(quad_bp[0, 0] - 1) < 1e-3 and abs(quad_bk[0, 0] - 1) < 1e-3
