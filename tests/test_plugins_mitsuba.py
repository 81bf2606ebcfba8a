"""The plugins as Mitsuba citizens: loading, textures, traverse, AD, variants, errors."""

import os

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import brdfkit
from brdfkit import materials, scenes
from brdfkit.validate import finite, query

from conftest import local_dirs

XML = """<bsdf version="3.0.0" type="phong">
    <float name="exponent" value="25"/>
    <string name="form" value="brdf"/>
    <rgb name="diffuse_reflectance" value="0.1, 0.2, 0.3"/>
    <float name="specular_reflectance" value="0.4"/>
</bsdf>"""


def eval_at(bsdf, wi, wo, ctx=None):
    si = query.interaction(wi)
    return np.array(bsdf.eval(ctx or mi.BSDFContext(), si, query.directions(wo)))


def test_xml_and_dict_give_the_same_bsdf():
    a = mi.load_string(XML)
    b = mi.load_dict({"type": "phong", "exponent": 25, "form": "brdf",
                      "diffuse_reflectance": {"type": "rgb", "value": [0.1, 0.2, 0.3]},
                      "specular_reflectance": 0.4})
    wi, wo = local_dirs([30, 60]), local_dirs([40, 10], 180)
    assert np.array_equal(eval_at(a, wi, wo), eval_at(b, wi, wo))
    kd, ks, n = [0.1, 0.2, 0.3], 0.4, 25
    cos_phi = np.cos(np.radians([10, 50]))     # angle between mirror(wi) and wo
    expected = (np.array(kd)[:, None] / np.pi + ks * cos_phi ** n) * np.cos(np.radians([40, 10]))
    assert np.allclose(eval_at(a, wi, wo), expected, rtol=1e-5)


def test_flags_and_components():
    lam, ph = mi.load_dict({"type": "lambert"}), mi.load_dict({"type": "phong"})
    F = mi.BSDFFlags
    assert lam.m_flags == mi.load_dict({"type": "diffuse"}).m_flags
    assert lam.component_count() == 1
    assert ph.component_count() == 2
    assert ph.flags(0) == F.DiffuseReflection | F.FrontSide
    assert ph.flags(1) == F.GlossyReflection | F.FrontSide
    assert mi.has_flag(ph.m_flags, F.Glossy) and not mi.has_flag(ph.m_flags, F.Delta)


def test_component_selection_through_the_context():
    ph = mi.load_dict({"type": "phong", "diffuse_reflectance": 0.5, "specular_reflectance": 0.2,
                       "exponent": 10})
    wi, wo = local_dirs([30]), local_dirs([30], 180)
    whole = eval_at(ph, wi, wo)
    parts = []
    for comp in (0, 1):
        ctx = mi.BSDFContext()
        ctx.component = comp
        parts.append(eval_at(ph, wi, wo, ctx))
    assert np.allclose(parts[0], 0.5 / np.pi * np.cos(np.radians(30)), rtol=1e-6)
    assert np.allclose(parts[0] + parts[1], whole, rtol=1e-6)
    ctx = mi.BSDFContext()
    ctx.component = 1
    gen = np.random.default_rng(0)
    s = query.interaction(np.repeat(wi, 1000, axis=0))
    bs, _ = ph.sample(ctx, s, mi.Float(gen.random(1000)), mi.Point2f(gen.random(1000),
                                                                      gen.random(1000)))
    assert np.all(np.array(bs.sampled_component) == 1)


@pytest.mark.parametrize("plugin", ["phong", "blinnphong"])
@pytest.mark.parametrize("sampling", ["mixture", "cosine", "uniform"])
def test_a_sample_is_labelled_with_the_component_the_context_allows(plugin, sampling):
    """With ctx.component = 1 (glossy only) every sample is component 1, glossy, whatever
    the strategy (cosine and uniform choose no lobe: they used to say 0, diffuse); with
    component 0 every sample is 0, diffuse."""
    b = mi.load_dict({"type": plugin, "exponent": 10, "sampling": sampling})
    gen = np.random.default_rng(1)
    si = query.interaction(np.repeat(local_dirs([30]), 512, axis=0))
    F = mi.BSDFFlags
    for comp, flag in ((1, F.GlossyReflection), (0, F.DiffuseReflection)):
        ctx = mi.BSDFContext()
        ctx.component = comp
        bs, _ = b.sample(ctx, si, mi.Float(gen.random(512)),
                         mi.Point2f(gen.random(512), gen.random(512)))
        assert np.all(np.array(bs.sampled_component) == comp), (plugin, sampling, comp)
        assert np.all(np.array(bs.sampled_type) == int(flag)), (plugin, sampling, comp)


def test_textured_parameters_vary_over_the_surface():
    tex = {"type": "checkerboard", "color0": {"type": "rgb", "value": [0.1, 0.1, 0.1]},
           "color1": {"type": "rgb", "value": [0.9, 0.9, 0.9]}}
    for spec in ({"type": "lambert", "reflectance": tex},
                 {"type": "phong", "diffuse_reflectance": tex, "specular_reflectance": tex}):
        b = mi.load_dict(spec)
        si = query.interaction(local_dirs([0, 0]))
        si.uv = mi.Point2f([0.25, 0.75], [0.25, 0.25])
        value = np.array(b.eval(mi.BSDFContext(), si, query.directions(local_dirs([0, 0]))))
        assert value[0, 0] != pytest.approx(value[0, 1], rel=0.1)


def test_traverse_exposes_every_parameter_and_updates_without_recompiling():
    scene = scenes.load("directional", materials.resolve("phong-normalized"), spp=4, res=16)
    params = mi.traverse(scene)
    keys = set(params.keys())
    for name in ("exponent", "diffuse_reflectance.value", "specular_reflectance.value",
                 "form", "sampling"):
        assert f"material.{name}" in keys
    from mitsuba_plugins.phong import FORMS, SAMPLINGS
    assert FORMS[int(params["material.form"][0])] == "normalized"
    assert SAMPLINGS[int(params["material.sampling"][0])] == "mixture"
    assert params.flags("material.form") & mi.ParamFlags.ReadOnly
    key = "material.exponent"
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    means, hits = [], []
    for n in (40, 400, 4000):
        params[key] = n
        params.update()
        dr.kernel_history()                  # clear
        img = mi.render(scene, seed=1)
        means.append(float(np.mean(np.array(img))))
        jit = [h for h in dr.kernel_history() if h["type"] == dr.KernelType.JIT]
        hits.append(all(h.get("cache_hit", 0) for h in jit))
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert len(set(means)) == 3                  # the new exponent took effect
    assert hits[1] and hits[2]                   # and no kernel was compiled again


def test_traverse_rejects_a_bad_exponent():
    b = mi.load_dict({"type": "phong"})
    params = mi.traverse(b)
    params["exponent"] = -1.0
    with pytest.raises(Exception, match="exponent"):
        params.update()


@pytest.mark.parametrize("form, key, value, step", [
    ("brdf", "exponent", 10.0, 0.5),
    ("normalized", "diffuse_reflectance.value", 0.4, 0.02),
    ("normalized", "specular_reflectance.value", 0.3, 0.02)])
def test_gradient_of_a_render_matches_finite_differences(form, key, value, step):
    """d(mean image)/d(parameter): reverse-mode AD through the plugin (prb) against
    central differences.  Under a directional light only camera rays are random.
    prb's adjoint pass draws its own camera samples, so the two agree in
    expectation; at 256 spp their Monte Carlo difference is below 1% (Mitsuba's
    own ``diffuse`` shows the same), and the test allows 3%."""
    mat = materials.resolve({"type": "phong", "form": form, "exponent": 10,
                             "diffuse_reflectance": 0.4, "specular_reflectance": 0.3})
    scene = scenes.load("directional", mat, spp=256, res=32)
    integrator = mi.load_dict({"type": "prb", "max_depth": 2})
    params = mi.traverse(scene)
    full = "material." + key

    def render(v):
        params[full] = mi.Float(v)
        params.update()
        return dr.mean(mi.render(scene, params, integrator=integrator, seed=3), axis=None)

    plus, minus = float(render(value + step).array[0]), float(render(value - step).array[0])
    fd = (plus - minus) / (2 * step)
    params[full] = mi.Float(value)
    dr.enable_grad(params[full])
    params.update()
    loss = dr.mean(mi.render(scene, params, integrator=integrator, seed=3), axis=None)
    dr.backward(loss)
    ad = float(dr.grad(params[full])[0])
    assert abs(fd) > 1e-3
    assert ad == pytest.approx(fd, rel=3e-2)


def test_lambert_and_diffuse_render_the_same_image_at_the_same_seed():
    imgs = []
    for name in ("lambert", "diffuse"):
        scene = scenes.load("point", materials.resolve(name), spp=16, res=32)
        imgs.append(np.array(mi.render(scene, seed=11)))
    assert imgs[0].max() > 0.1
    assert np.allclose(imgs[0], imgs[1], rtol=1e-5, atol=1e-6)


def test_to_string_names_the_parameters():
    text = str(mi.load_dict({"type": "phong", "form": "lighting", "exponent": 7}))
    assert "lighting" in text and "exponent" in text and "7" in text
    assert "reflectance" in str(mi.load_dict({"type": "lambert"}))


@pytest.mark.parametrize("spec, param", [
    ({"type": "phong", "exponent": -1.0}, "exponent"),
    ({"type": "phong", "exponent": float("nan")}, "exponent"),
    ({"type": "phong", "exponent": float("inf")}, "exponent"),
    ({"type": "phong", "exponent": 1e40}, "exponent"),
    ({"type": "phong", "specular_reflectance": float("inf")}, "specular_reflectance"),
    ({"type": "lambert", "reflectance": float("nan")}, "reflectance"),
    ({"type": "phong", "exponent": "thirty"}, "exponent"),
    ({"type": "phong", "form": "blinn"}, "form"),
    ({"type": "phong", "sampling": "stratified"}, "sampling"),
    ({"type": "phong", "diffuse_reflectance": -0.1}, "diffuse_reflectance"),
    ({"type": "phong", "specular_reflectance": {"type": "rgb", "value": [0.1, -0.2, 0.1]}},
     "specular_reflectance"),
    ({"type": "lambert", "reflectance": -0.5}, "reflectance"),
    ({"type": "lambert", "sampling": "magic"}, "sampling"),
])
def test_bad_parameters_fail_at_load_time_naming_the_parameter(spec, param):
    with pytest.raises(RuntimeError) as err:
        mi.load_dict(spec)
    msg = str(err.value)
    assert f"parameter {param}=" in msg and "must be" in msg


def test_bad_material_through_brdfkit_is_a_parameter_error():
    with pytest.raises(brdfkit.ParameterError, match="exponent"):
        materials.resolve('{"type": "phong", "exponent": -2}').load()


def test_normalized_above_one_warns_and_other_forms_do_not():
    import warnings
    from mitsuba_plugins import EnergyWarning
    with pytest.warns(EnergyWarning, match=r"reaches 1\.3 > 1.*more energy"):
        mi.load_dict({"type": "phong", "diffuse_reflectance": 0.8, "specular_reflectance": 0.5})
    with warnings.catch_warnings():
        warnings.simplefilter("error", EnergyWarning)
        mi.load_dict({"type": "phong", "form": "brdf", "diffuse_reflectance": 0.8,
                      "specular_reflectance": 0.5})
        mi.load_dict({"type": "phong", "diffuse_reflectance": 0.5, "specular_reflectance": 0.5})


@pytest.mark.parametrize("n", [0, 1, 1e3, 1e5])
@pytest.mark.parametrize("form", ["normalized", "brdf", "lighting"])
def test_no_nan_at_grazing_angles_or_huge_exponents(n, form):
    rec = finite.finite(mi.load_dict({"type": "phong", "form": form, "exponent": n}))
    assert rec.passed, rec.figures["first_bad"]


def test_lambert_passes_the_finite_check():
    assert finite.finite(mi.load_dict({"type": "lambert"})).passed


def test_register_is_idempotent_and_needs_a_variant():
    import mitsuba_plugins
    assert mitsuba_plugins.register() == mitsuba_plugins.register() == \
        list(mitsuba_plugins.PLUGINS)
    # found by their modules: every public module of the package, the original four first
    import pkgutil
    modules = {m.name for m in pkgutil.iter_modules(mitsuba_plugins.__path__)
               if not m.name.startswith("_")}
    assert set(mitsuba_plugins.PLUGINS) == modules
    assert mitsuba_plugins.PLUGINS[:4] == ("lambert", "phong", "blinnphong", "orennayar")


def _reference_values():
    brdfkit.set_variant("llvm_ad_rgb")
    wi, wo = local_dirs([0, 30, 70, 89.9]), local_dirs([10, 30, 60, 89.9], 180)
    out = {}
    for spec in ({"type": "lambert", "reflectance": 0.3},
                 {"type": "phong", "exponent": 20, "diffuse_reflectance": 0.2,
                  "specular_reflectance": 0.6}):
        out[spec["type"]] = (spec, eval_at(mi.load_dict(spec), wi, wo)[0])
    return wi, wo, out


@pytest.mark.parametrize("variant", ["scalar_rgb", "scalar_spectral", "llvm_ad_spectral",
                                     "cuda_ad_rgb"])
def test_every_variant_evaluates_samples_and_renders(variant):
    wi, wo, ref = _reference_values()
    try:
        brdfkit.set_variant(variant)
    except brdfkit.EnvironmentProblem as exc:
        if variant.startswith("cuda_"):
            pytest.skip(f"no CUDA here: {exc}")
        raise
    for kind, (spec, expected) in ref.items():
        b = mi.load_dict(spec)
        ctx = mi.BSDFContext()
        for i in range(len(wi)):
            si = mi.SurfaceInteraction3f()
            si.wi = mi.Vector3f(*map(float, wi[i]))
            if mi.is_spectral:
                si.wavelengths = mi.Spectrum(450.0, 500.0, 550.0, 600.0)
            value = np.array(b.eval(ctx, si, mi.Vector3f(*map(float, wo[i])))).ravel()
            assert np.allclose(value, expected[i], rtol=1e-5, atol=1e-7), (kind, i)
            bs, weight = b.sample(ctx, si, 0.3, mi.Point2f(0.6, 0.2))
            assert np.all(np.isfinite(np.array(weight)))
    scene = scenes.load("directional", materials.resolve("phong-normalized"),
                        spp=1 if variant.startswith("scalar") else 4, res=8)
    img = np.array(mi.render(scene))
    assert np.all(np.isfinite(img)) and img.max() > 0


def test_the_readme_xml_example_loads_and_renders():
    import re
    with open(os.path.join(os.path.dirname(__file__), "..", "README.md")) as f:
        xml = re.search(r"```xml\n(.*?)```", f.read(), re.S).group(1)
    scene = mi.load_string(xml)
    assert "Phong" in str(scene.shapes()[0].bsdf())
