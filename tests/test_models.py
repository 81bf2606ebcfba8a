"""The model registry (brdfkit.models): every entry is consistent with its plugin, and
every catalog entry loads, validates and renders."""

import ast
import math
import os

import numpy as np
import pytest

from brdfkit import models
from brdfkit.materials import CATALOG, resolve

STUDIES = os.path.join(os.path.dirname(__file__), "..", "brdfkit", "studies")
#: Checks a catalog entry fails by design (as the default report's expected failures).
EXPECTED_FAILURES = {"phong-lighting": {"reciprocity"}}


def test_catalog_is_the_registry_presets_in_order():
    names = [p.name for _, p in models.presets()]
    assert list(CATALOG) == names
    assert len(set(names)) == len(names)
    for model, preset in models.presets():
        assert CATALOG[preset.name][0]["type"] == model.plugin
        for key in preset.params:               # every preset key is a declared parameter
            for k in (preset.params[key] if key == models.RGB_VARIANTS_KEY else [key]):
                model.parameter(k)


def test_every_entry_is_well_formed():
    for m in models.models():
        assert m.family in models.FAMILIES and m.lobe in models.LOBES
        names = [p.name for p in m.parameters]
        assert len(names) == len(set(names))
        for s in m.sweeps:
            assert m.parameter(s.axis).sweep, f"{m.name}: sweep axis {s.axis} has no values"
        for strategy, params in m.strategies.items():
            for k, v in params.items():
                assert v in m.parameter(k).choices
        if m.fit:
            for p in m.fit.free:
                assert p.name in names and p.low < p.high
            assert all(n in [p.name for p in m.fit.free] for n in m.fit.optional)


def test_families_and_lobes_of_the_paired_models():
    lobe = {m.name: (m.family, m.lobe) for m in models.models()}
    assert lobe["lambert"] == ("empirical", "diffuse")
    assert lobe["orennayar"] == ("physically based", "diffuse")
    assert lobe["phong"] == ("empirical", "mirror-lobe")
    assert lobe["blinnphong"] == ("empirical", "half-vector")
    assert lobe["roughconductor"] == ("physically based", "microfacet")


def test_register_refuses_a_second_entry_of_a_name_or_preset():
    with pytest.raises(ValueError, match="already registered"):
        models.register(models.get("phong"))
    clash = models.Model("other", "other", "empirical", "diffuse", "x",
                         presets=(models.Preset("lambert", {}, "x"),))
    with pytest.raises(ValueError, match="already a preset"):
        models.register(clash)
    with pytest.raises(ValueError, match="family"):
        models.Model("x", "x", "semi-empirical", "diffuse", "x")


def test_unknown_model_is_a_parameter_error_listing_them():
    from brdfkit.errors import ParameterError
    with pytest.raises(ParameterError, match="blinnphong"):
        models.get("cook-torrance")


def test_params_of_reads_dict_and_xml_forms():
    xml = resolve({"bsdf_xml": '<bsdf type="roughconductor"><float name="alpha" '
                               'value="0.25"/><string name="distribution" value="ggx"/>'
                               '<rgb name="specular_reflectance" value="0.5, 0.6, 0.7"/>'
                               '</bsdf>'})
    assert models.params_of(xml) == {"alpha": 0.25, "distribution": "ggx",
                                     "specular_reflectance": {"type": "rgb",
                                                              "value": [0.5, 0.6, 0.7]}}
    assert models.roughness_of(xml) == 0.25
    assert models.roughness_of(resolve("gold-ggx-0.2")) == 0.2
    assert models.roughness_of(resolve("lambert")) is None
    assert models.roughness_of(resolve("roughconductor")) == 0.1    # the plugin default


# -- every catalog entry loads, validates, renders --------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", list(CATALOG))
def test_catalog_entry_loads_validates_and_renders(name):
    from brdfkit.check import check_material
    from brdfkit.render import render
    m = resolve(name)
    record = check_material(m, seed=3)
    for check, r in record["checks"].items():
        if check in EXPECTED_FAILURES.get(name, ()):
            assert r["verdict"] == "fail", f"{name}: {check} was expected to fail"
        else:
            assert r["verdict"] != "fail", f"{name}: {check}: {r['summary']}"
    img = render("point", m, spp=4, res=16, progress=False).image
    assert np.isfinite(img).all() and img.mean() > 0


def test_metal_presets_are_coloured_like_the_metal():
    """Gold reflects red more than blue, aluminium is nearly grey: the albedo of each
    preset at normal incidence by quadrature."""
    from brdfkit.validate import energy
    albedo = {n: energy.quadrature(resolve(n).load(), [0.0])[0][0]
              for n in ("gold-ggx-0.2", "copper-ggx-0.2", "aluminium-ggx-0.2", "ggx-0.1")}
    r, g, b = albedo["gold-ggx-0.2"]
    assert r > g > b and r - b > 0.4
    assert albedo["copper-ggx-0.2"][0] > albedo["copper-ggx-0.2"][2] + 0.2
    assert np.ptp(albedo["aluminium-ggx-0.2"]) < 0.02
    assert np.ptp(albedo["ggx-0.1"]) < 1e-6


def test_gold_is_spectral_in_a_spectral_variant():
    import mitsuba as mi
    import brdfkit
    if "llvm_ad_spectral" not in mi.variants():
        pytest.skip("no llvm_ad_spectral in this Mitsuba build")
    brdfkit.set_variant("llvm_ad_spectral")
    import drjit as dr
    b = resolve("gold-ggx-0.2").load()
    si = dr.zeros(mi.SurfaceInteraction3f, 2)
    si.wi = mi.Vector3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Normal3f(0, 0, 1))
    si.wavelengths = mi.Spectrum([450.0, 650.0], [450.0, 650.0], [450.0, 650.0],
                                 [450.0, 650.0])
    value = b.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1))
    blue, red = np.array(value)[0]
    assert red > 2 * blue > 0          # Au reflects ~0.95 at 650 nm, ~0.4 at 450 nm


# -- closed-form albedos, their inverses, Phong's equivalent forms ----------------------

@pytest.mark.parametrize("name", [n for n in CATALOG
                                  if models.model_of(resolve(n)).albedo is not None])
def test_closed_form_albedo_agrees_with_quadrature(name):
    from brdfkit.validate import energy
    m = resolve(name)
    model = models.model_of(m)
    predicted = model.albedo(models.params_of(m))
    if predicted is None:
        pytest.skip("a coloured preset: the closed form is per channel mean")
    measured = energy.quadrature(m.load(), [0.0])[0][0].mean()
    assert measured == pytest.approx(predicted, rel=2e-4, abs=2e-5)


@pytest.mark.parametrize("model_name", ["lambert", "orennayar", "diffuse"])
def test_from_albedo_inverts_albedo(model_name):
    model = models.get(model_name)
    for sigma in (0.0, 0.3, 1.0):
        params = {"sigma": sigma} if model_name == "orennayar" else {}
        p = model.from_albedo(0.37, params)
        assert model.albedo(p) == pytest.approx(0.37, rel=1e-12)


def test_phong_equivalent_forms_have_the_same_albedo_at_normal_incidence():
    """Phong's brdf and lighting forms with ks rescaled by the registry reflect what
    the normalised form does at normal incidence (independent quadrature)."""
    from brdfkit.validate import energy
    model = models.get("phong")
    base = {"form": "normalized", "exponent": 25.0, "diffuse_reflectance": 0.2,
            "specular_reflectance": 0.6}
    want = energy.quadrature(resolve(model.spec(**base)).load(), [0.0])[0][0].mean()
    forms = model.equivalents(base)
    assert [f for f, _ in forms] == ["brdf", "lighting"]
    for _, params in forms:
        got = energy.quadrature(resolve(model.spec(**params)).load(), [0.0])[0][0].mean()
        assert got == pytest.approx(want, rel=1e-4)


# -- strategies and sweeps are what the plugins take -----------------------------------

def test_every_strategy_and_sweep_loads_with_its_plugin():
    import mitsuba as mi
    for m in models.models():
        base = m.example() if m.example else m.spec()     # a plugin that needs a file
        for strategy, params in m.strategies.items():
            b = mi.load_dict({**base, **params})
            assert getattr(b, "sampling", None) == params["sampling"]
        for s in m.sweeps:
            for value in m.parameter(s.axis).sweep:
                mi.load_dict(m.spec(**s.base, **{s.axis: value}))


# -- fitting through the registry ------------------------------------------------------

def test_fit_layout_gradient_matches_finite_differences():
    from brdfkit.studies.fit import _Layout
    fit = models.get("phong").fit
    layout = _Layout(fit, ["exponent", "specular_reflectance", "diffuse_reflectance"], {})
    x = np.array([np.log(40.0), 0.7, 0.3])

    def loss(xv):                       # a smooth function of the three values
        v = layout.values(xv)
        return (v["exponent"] / 50) ** 2 + 3 * v["specular_reflectance"] ** 2 \
            + v["diffuse_reflectance"] * v["specular_reflectance"]

    v = layout.values(x)
    d = {"exponent": 2 * v["exponent"] / 2500,
         "specular_reflectance": 6 * v["specular_reflectance"] + v["diffuse_reflectance"],
         "diffuse_reflectance": v["specular_reflectance"]}
    h = 1e-6
    numeric = [(loss(x + h * e) - loss(x - h * e)) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(layout.gradient(x, d), numeric, rtol=1e-6)
    assert v["specular_reflectance"] + v["diffuse_reflectance"] <= 1 + 1e-12


@pytest.mark.parametrize("preset,model,want", [
    ("phong-normalized", "phong", {"exponent": 40, "specular_reflectance": 0.3,
                                   "diffuse_reflectance": 0.5}),
    ("blinnphong-160", "blinnphong", {"exponent": 160, "specular_reflectance": 0.3,
                                      "diffuse_reflectance": 0.5}),
    ("lambert", "lambert", {"reflectance": 0.8}),
])
def test_fitting_a_model_to_its_own_preset_recovers_the_preset(preset, model, want):
    from brdfkit.studies.fit import fit_one
    f = fit_one(resolve(preset), fit_kd=True, model=model, max_theta=80)
    assert f["converged"], f["not_converged_reason"]
    assert f["error"] < 1e-4
    for k, v in want.items():
        assert f["params"][k] == pytest.approx(v, rel=0.02), k
        assert k not in f                          # under params only


def test_fit_of_a_coloured_reference_is_tinted_by_its_colour():
    from brdfkit.studies.fit import fit_one
    f = fit_one(resolve("gold-ggx-0.2"), model="blinnphong")
    assert f["converged"] and f["tint"] is not None
    r, g, b = f["fitted_bsdf"]["specular_reflectance"]["value"]
    assert r > g > b
    assert np.mean(f["tint"]) == pytest.approx(1.0, rel=1e-6)
    # Walter's mapping predicts n = 2/alpha^2 - 2 = 48 for alpha 0.2
    assert f["predicted"] == {"exponent": pytest.approx(48.0)}
    assert 0.5 < f["params"]["exponent"] / 48 < 2


def test_fit_refuses_models_without_a_fit():
    from brdfkit.errors import ParameterError
    from brdfkit.studies.fit import fit_one
    with pytest.raises(ParameterError,
                       match="--model.*a fit description: lambert, orennayar, phong"):
        fit_one(resolve("ggx-0.1"), model="roughconductor")


# -- no study names a model ------------------------------------------------------------

def _string_constants(path):
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read())
    doc_nodes = {id(n.body[0].value) for n in ast.walk(tree)
                 if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef))
                 and n.body and isinstance(n.body[0], ast.Expr)
                 and isinstance(n.body[0].value, ast.Constant)}
    return [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
            and isinstance(n.value, str) and id(n) not in doc_nodes]


def test_no_study_names_a_model_or_plugin():
    names = {m.name for m in models.models()} | {m.plugin for m in models.models()}
    names |= {p.name for _, p in models.presets()}
    names -= set(models.LOBES)          # "diffuse" the lobe is registry vocabulary
    found = {}
    for f in sorted(os.listdir(STUDIES)):
        if f.endswith(".py"):
            hits = [s for s in _string_constants(os.path.join(STUDIES, f)) if s in names]
            if hits:
                found[f] = hits
    assert not found, f"studies name models (ask brdfkit.models instead): {found}"


def test_xml_writer_asks_the_registry_for_float_parameters():
    from xml.etree.ElementTree import tostring
    from brdfkit.mitsuba_xml import bsdf_element
    for name in ("exponent", "sigma", "alpha"):
        assert name in models.float_names()
    el = bsdf_element({"type": "orennayar", "sigma": 1})
    assert tostring(el).decode() == '<bsdf type="orennayar"><float name="sigma" value="1" /></bsdf>'
    assert math.isclose(models.get("blinnphong").fit.from_roughness(0.2)["exponent"], 48.0)
