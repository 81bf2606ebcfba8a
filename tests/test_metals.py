"""Real metals' colours (brdfkit.models.metals): the presets carry the spectral Fresnel
reflectance at normal incidence, integrated here independently of the code that makes
them (numpy trapezoid at 1 nm over Mitsuba's CIE 1931 and D65 tables, the IEC
61966-2-1 XYZ -> linear sRGB matrix, Fresnel from Mitsuba's eta/k files read with
numpy)."""

import os

import numpy as np
import pytest

import brdfkit
from brdfkit.materials import CATALOG, for_variant, resolve
from brdfkit.models import metals

#: IEC 61966-2-1: CIE XYZ (D65 white) to linear sRGB.
XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])
#: Issue 18's values, from a spectral integration written outside the project.
PUBLISHED = {"Au": (1.022, 0.783, 0.343), "Cu": (0.955, 0.638, 0.538),
             "Al": (0.913, 0.922, 0.924)}


def _f0_from_files(metal, wl):
    import mitsuba as mi
    folder = os.path.join(os.path.dirname(mi.__file__), "data", "ior")
    eta = np.loadtxt(os.path.join(folder, f"{metal}.eta.spd"), comments="#")
    k = np.loadtxt(os.path.join(folder, f"{metal}.k.spd"), comments="#")
    n, kk = np.interp(wl, eta[:, 0], eta[:, 1]), np.interp(wl, k[:, 0], k[:, 1])
    return ((n - 1) ** 2 + kk ** 2) / ((n + 1) ** 2 + kk ** 2)


def _srgb_by_trapezoid(metal):
    import mitsuba as mi
    wl = np.arange(360.0, 831.0)
    xyz = np.array([mi.cie1931_xyz(float(w)) for w in wl]).reshape(len(wl), 3)
    d65 = np.array([mi.cie_d65(float(w)) for w in wl]).ravel()
    r = _f0_from_files(metal, wl)
    weights = np.trapezoid(xyz * (r * d65)[:, None], wl, axis=0)
    return XYZ_TO_SRGB @ (weights / np.trapezoid(xyz[:, 1] * d65, wl))


@pytest.mark.parametrize("metal", metals.METALS)
def test_f0_srgb_is_the_spectral_integral(metal):
    """Within 0.005 of an independent trapezoid integral and of the published values."""
    ours = np.array(metals.F0_SRGB[metal])
    np.testing.assert_allclose(ours, _srgb_by_trapezoid(metal), atol=0.005)
    np.testing.assert_allclose(ours, PUBLISHED[metal], atol=0.005)


@pytest.mark.parametrize("metal", metals.METALS)
def test_constants_are_mitsubas_current_conversion(metal):
    import mitsuba as mi
    w, v = metals.f0_spectrum(metal)
    np.testing.assert_allclose(mi.spectrum_list_to_srgb(w, v, bounded=False, d65=True),
                               metals.F0_SRGB[metal], atol=1e-5)
    p = mi.traverse(mi.load_dict({"type": "conductor", "material": metal}))
    np.testing.assert_allclose(np.array(p["eta.value"]).ravel(), metals.ETA_RGB[metal],
                               rtol=1e-5)


def _smooth_f0(spec):
    """The sampled weight of a smooth conductor at normal incidence: its F0."""
    import drjit as dr
    import mitsuba as mi
    b = mi.load_dict({"type": "conductor", **{k: v for k, v in spec.items()
                                              if k in ("material", "eta", "k")}})
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = mi.Vector3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Normal3f(0, 0, 1))
    _, w = b.sample(mi.BSDFContext(), si, 0.5, mi.Point2f(0.5, 0.5))
    return np.array(w).ravel()


def test_rgb_presets_carry_the_integral_passively():
    """In llvm_ad_rgb: copper and aluminium conductors have F0 = the integral; gold the
    integral at a largest channel of 1 (its chromaticity kept; no channel a gain), and
    the empirical gold presets the same ks as the gold conductor they are compared with."""
    for name, metal in (("gold-ggx-0.2", "Au"), ("copper-ggx-0.2", "Cu"),
                        ("aluminium-ggx-0.2", "Al"), ("gold-beckmann-0.2", "Au")):
        f0 = _smooth_f0(for_variant(CATALOG[name][0], "llvm_ad_rgb"))
        truth = np.array(_srgb_by_trapezoid(metal))
        assert f0.max() <= 1.0
        np.testing.assert_allclose(f0 / f0.max(), truth / truth.max(), atol=0.005)
        if truth.max() <= 1:
            np.testing.assert_allclose(f0, truth, atol=0.005)
    gold = _smooth_f0(for_variant(CATALOG["gold-ggx-0.2"][0], "llvm_ad_rgb"))
    for name in ("phong-gold", "blinnphong-gold"):
        ks = for_variant(CATALOG[name][0], "llvm_ad_rgb")["specular_reflectance"]["value"]
        np.testing.assert_allclose(ks, gold, atol=2e-4)       # k at F0 1 - 1e-4


def test_mitsubas_own_rgb_gold_is_five_percent_off():
    """Why the presets do not let Mitsuba convert: its RGB-first Fresnel for Au."""
    f0 = _smooth_f0({"material": "Au"})
    truth = _srgb_by_trapezoid("Au")
    assert truth[0] / f0[0] > 1.04 and truth[2] / f0[2] > 1.04


@pytest.mark.slow
def test_spectral_presets_use_the_spectrum_itself():
    """In llvm_ad_spectral the empirical gold presets' ks and the gold conductor's F0
    are Au's F0 spectrum at the sampled wavelengths (Fresnel of the data files)."""
    import mitsuba as mi
    if "llvm_ad_spectral" not in mi.variants():
        pytest.skip("no llvm_ad_spectral in this Mitsuba build")
    brdfkit.set_variant("llvm_ad_spectral")
    import drjit as dr
    wl = [420.0, 500.0, 580.0, 660.0]
    truth = _f0_from_files("Au", np.array(wl))
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = mi.Vector3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Normal3f(0, 0, 1))
    si.wavelengths = mi.Spectrum(*wl)
    up = mi.Vector3f(0, 0, 1)
    n = CATALOG["phong-gold"][0]["exponent"]
    f = np.array(resolve("phong-gold").load().eval(mi.BSDFContext(), si, up)).ravel()
    np.testing.assert_allclose(f * 2 * np.pi / (n + 2), truth, rtol=5e-3)   # F0 interpolated
    _, w = mi.load_dict({"type": "conductor", "material": "Au"}).sample(
        mi.BSDFContext(), si, 0.5, mi.Point2f(0.5, 0.5))
    # Mitsuba interpolates eta and k, not F0
    np.testing.assert_allclose(np.array(w).ravel(), truth, rtol=5e-3)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["phong-gold", "gold-ggx-0.2"])
def test_the_gold_presets_render_alike_in_spectral_and_rgb_variants(name):
    """Written into a scene (XML: the F0 spectrum as an ``irregular`` texture) and rendered
    in llvm_ad_spectral, a gold preset has the colour of its RGB form: the red / green and
    blue / green ratios of the lit sphere within 5 % (gold carried at red 1 in RGB: 2 %)."""
    import mitsuba as mi
    from brdfkit.render import render
    if "llvm_ad_spectral" not in mi.variants():
        pytest.skip("no llvm_ad_spectral in this Mitsuba build")
    means = []
    for variant in ("llvm_ad_spectral", "llvm_ad_rgb"):
        brdfkit.set_variant(variant)
        r = render("studio", resolve(name), spp=64, res=24, seed=2, progress=False)
        w = r.mask[..., None]
        means.append((r.image * w).sum(axis=(0, 1)) / w.sum())
    (sr, sg, sb), (rr, rg, rb) = means
    assert sr / sg == pytest.approx(rr / rg, rel=0.05)
    assert sb / sg == pytest.approx(rb / rg, rel=0.05)


@pytest.mark.slow
def test_a_coloured_reference_is_not_fitted_in_a_spectral_variant():
    """A fit's colour is an RGB tint: in a spectral variant, where a BSDF's channels are
    sampled wavelengths, fitting gold is a clear error naming the reference (it made a
    four-value "rgb" before); a grey reference still fits."""
    import mitsuba as mi
    from brdfkit.errors import ParameterError
    from brdfkit.studies.fit_brdf import fit_one
    if "llvm_ad_spectral" not in mi.variants():
        pytest.skip("no llvm_ad_spectral in this Mitsuba build")
    brdfkit.set_variant("llvm_ad_spectral")
    with pytest.raises(ParameterError, match="reference='gold-ggx-0.2'.*RGB variant"):
        fit_one(resolve("gold-ggx-0.2"), model="phong")
    assert fit_one(resolve("ggx-0.1"), model="phong")["tint"] is None
