"""Comparison rendering: scenes, statistical image equality, furnace laws, metrics."""

import json
import os

import mitsuba as mi
import numpy as np
import pytest

import brdfkit
from brdfkit import materials, metrics, scenes
from brdfkit.render import render
from brdfkit.validate import energy


def passes(name, scene, spp_per_pass, count, res, seed0):
    """``count`` independent renders: per-pixel mean and per-render variance."""
    imgs = np.stack([render(scene, materials.resolve(name), spp=spp_per_pass, res=res,
                            seed=seed0 + k, progress=False).image for k in range(count)])
    return imgs.mean(axis=0), imgs.var(axis=0, ddof=1)


@pytest.mark.slow
def test_lambert_and_diffuse_are_statistically_indistinguishable_per_pixel():
    """Z-test per pixel and channel (as mitsuba.testing's RenderingRegressionTest),
    independent seeds, 32 renders of 8 spp each, pooled variance (equal under H0),
    Šidák-corrected over all pixels at a family-wise 0.01."""
    from statistics import NormalDist
    k, res = 32, 24
    ma, va = passes("lambert", "point", 8, k, res, 100)
    mb, vb = passes("diffuse", "point", 8, k, res, 500)
    var = np.maximum((va + vb) / 2, 1e-6)
    z = np.abs(ma - mb) / np.sqrt(2 * var / k)
    alpha = 1 - (1 - 0.01) ** (1 / z.size)
    assert z.max() < NormalDist().inv_cdf(1 - alpha / 2)
    assert ma.max() > 0.5                           # the sphere is lit


def _view_cosines(res, fov_deg=30.0, distance=4.5):
    """cos(theta_view) at each pixel centre for the scenes' camera and unit sphere
    (NaN where the pixel's central ray misses or grazes the silhouette)."""
    t = np.tan(np.radians(fov_deg) / 2)
    u = (np.arange(res) + 0.5) / res * 2 - 1
    x, y = np.meshgrid(u * t, -u * t)
    d = np.stack([x, y, -np.ones_like(x)], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = np.array([0, 0, distance])
    b = d @ o
    disc = b ** 2 - (o @ o - 1)
    hit = disc > 0
    s = -b - np.sqrt(np.where(hit, disc, 0))
    n = o + s[..., None] * d
    cos = -(d * n).sum(-1)
    return np.where(hit & (cos > 0.3), cos, np.nan)   # away from the silhouette


@pytest.mark.slow
@pytest.mark.parametrize("spec, far_from_one", [
    ({"type": "lambert", "reflectance": 1.0}, False),
    ({"type": "roughconductor", "distribution": "ggx", "alpha": 1.0, "material": "none"}, True),
    ({"type": "phong", "form": "brdf", "exponent": 1, "diffuse_reflectance": 0.0,
      "specular_reflectance": 0.8}, True),
])
def test_furnace_pixels_equal_the_directional_albedo(spec, far_from_one):
    """In the unit furnace a convex object's pixel is its albedo at the view angle:
    Lambert (R = 1) is invisible, roughconductor (F = 1) is darker than the
    background by its energy loss, Phong's brdf form (n = 1, ks = 0.8) glows."""
    from statistics import NormalDist
    res, k = 32, 16
    mean, var = passes(spec, "furnace", 64, k, res, 1)
    img, se = mean.mean(axis=2), np.sqrt(var.mean(axis=2) / k)
    cos = _view_cosines(res)
    inside = np.isfinite(cos)
    angles = np.linspace(0, 73, 30)
    rec = energy.energy(mi.load_dict(spec), angles=angles, mode="radiance")
    albedo = np.array([a["quadrature"] for a in rec.figures["albedo"]])
    expected = np.interp(np.degrees(np.arccos(cos[inside])), angles, albedo)
    # per pixel: Monte Carlo error (z Šidák-corrected over the pixels) plus 0.003 for
    # the albedo varying over a pixel's footprint and the interpolation in angle
    z = NormalDist().inv_cdf(1 - (1 - (1 - 0.01) ** (1 / inside.sum())) / 2)
    assert np.all(np.abs(img[inside] - expected) <= z * se[inside] + 0.003)
    corners = img[[0, 0, -1, -1], [0, -1, 0, -1]]
    assert np.allclose(corners, 1.0, atol=1e-6)     # the background is the furnace
    if far_from_one:
        assert np.abs(img[inside].mean() - 1) > 0.2
    else:
        assert abs(img[inside].mean() - 1) < 2e-3
    if spec["type"] == "phong":
        assert img[inside].max() > 1.5


@pytest.mark.parametrize("variant", ["scalar_rgb", "llvm_ad_rgb"])
@pytest.mark.parametrize("scene", ["directional", "point", "spot", "studio", "sky",
                                   "interreflection", "furnace"])
def test_every_scene_loads_and_renders(variant, scene):
    brdfkit.set_variant(variant)
    for name in ("lambert", "phong-normalized"):
        img = render(scene, materials.resolve(name), spp=1, res=8, progress=False).image
        assert img.shape == (8, 8, 3) and np.all(np.isfinite(img)) and img.max() > 0


def test_scenes_open_in_plain_mitsuba_with_their_default_material():
    from brdfkit.threads import exr_safe
    for scene in scenes.available():
        # sky.xml reads an EXR, which Mitsuba cannot with one Dr.Jit thread (the test
        # workers' setting; plain Mitsuba runs a thread per core): brdfkit.threads
        with exr_safe():
            s = mi.load_file(scenes.path_of(scene), spp=1, res=8)
        assert "diffuse" in str(s.shapes()[0].bsdf()).lower()


def test_scene_parameters_are_substitutable_and_checked():
    a = render("spot", materials.resolve("lambert"), spp=4, res=16, progress=False).image
    b = render("spot", materials.resolve("lambert"), spp=4, res=16, progress=False,
               cutoff_angle=30).image
    assert b.sum() > a.sum()             # a wider cone lights more of the sphere
    with pytest.raises(brdfkit.ParameterError, match="cutoff_angle"):
        render("spot", materials.resolve("lambert"), spp=4, res=16, cutof_angle=30)


@pytest.mark.slow
def test_metrics_are_zero_against_itself_and_grow_with_noise():
    img = render("point", materials.resolve("phong-normalized"), spp=16, res=32,
                 progress=False).image
    assert all(v == 0 for v in metrics.compare(img, img).values())
    gen = np.random.default_rng(0)
    previous = None
    for sigma in (0.01, 0.03, 0.1, 0.3):
        noisy = np.clip(img + sigma * gen.normal(size=img.shape), 0, None)
        values = metrics.compare(noisy, img)
        if previous:
            assert all(values[k] > previous[k] for k in values), (values, previous)
        previous = values


def test_render_rejects_nonsense_settings():
    m = materials.resolve("lambert")
    for kwargs, name in (({"spp": 0}, "spp"), ({"res": 100000}, "res"), ({"spp": 2.5}, "spp")):
        with pytest.raises(brdfkit.ParameterError, match=name):
            render("point", m, **kwargs)
    with pytest.raises(brdfkit.ParameterError, match="--scene"):
        render("moon", m)


@pytest.mark.slow
def test_render_outputs_and_reference_cache(tmp_path):
    from brdfkit.comparison import run_comparison
    mats = [materials.resolve(n) for n in ("lambert", "ggx-0.1")]
    out = tmp_path / "out"
    kw = dict(spp=4, res=16, reference_material=materials.resolve("ggx-0.1"),
              reference_spp=64, cache_dir=str(tmp_path / "cache"), progress=False)
    first = run_comparison("point", mats, str(out), **kw)
    second = run_comparison("point", mats, str(out), **kw)
    assert not first["reference"]["cached"] and second["reference"]["cached"]
    rec = json.loads((out / "lambert" / "render.json").read_text())
    assert rec["spp"] == 4 and rec["seconds"] >= 0 and rec["compile_seconds"] >= 0
    from brdfkit.render import read_exr
    img = read_exr(str(out / "lambert" / "image.exr"))
    assert img.shape == (16, 16, 3)
    assert (out / "panel.png").stat().st_size > 1000
    m = {r["material"]: r["metrics"] for r in second["materials"]}
    assert m["lambert"]["relmse"] > 10 * m["ggx-0.1"]["relmse"]   # closer to itself
    third = run_comparison("point", mats, str(out), **{**kw, "reference_spp": 32})
    assert not third["reference"]["cached"]                       # spp is in the key
    assert os.path.exists(out / "ggx-0.1" / "difference.png")
    # the cached reference keeps its noise: the same BSDF at two sample counts has a
    # noise-free relMSE of 0 within 3 standard errors, the other BSDF one far above it
    dn = {r["material"]: r["metrics"]["denoised"] for r in second["materials"]}
    assert abs(dn["ggx-0.1"]["relmse_estimate"]) <= 3 * dn["ggx-0.1"]["relmse_stderr"], dn
    assert dn["ggx-0.1"]["relmse_raw"] > 1.5 * dn["ggx-0.1"]["relmse_estimate"]
    assert dn["lambert"]["relmse_estimate"] > 5 * dn["lambert"]["relmse_stderr"]
    assert dn["lambert"]["delta_e2000_mean"] > dn["lambert"]["delta_e2000_noise"]
    from brdfkit.comparison import format_summary
    assert "noise floor" in format_summary(second).splitlines()[0]
    # a damaged noise file: the comparison goes on without the noise-free errors
    from brdfkit.render import reference_noise
    path = second["reference"]["cache"]
    assert all(x is not None for x in reference_noise(path))
    with open(path[:-4] + ".noise.exr", "r+b") as f:
        f.truncate(100)
    assert reference_noise(path) == (None, None)
    fourth = run_comparison("point", mats[:1], str(tmp_path / "out4"), **kw)
    assert fourth["reference"]["cached"] and "denoised" not in fourth["materials"][0]["metrics"]


def test_material_mask_covers_the_spheres_projected_disk(llvm_rgb):
    """The point scene's sphere (radius 1, seen from 4.5 with a 30 degree field of
    view) covers pi rho^2 / (2 tan 15deg)^2 of the image, rho = 1 / sqrt(4.5^2 - 1)
    (the tangent cone's radius on the image plane): 0.5683."""
    from brdfkit import materials, scenes
    from brdfkit.render import material_mask
    loaded = scenes.load("point", materials.resolve("lambert"), spp=1, res=64)
    mask = material_mask(loaded)
    rho = 1 / np.sqrt(4.5 ** 2 - 1)
    assert mask.shape == (64, 64)
    assert mask.mean() == pytest.approx(np.pi * rho ** 2 / (2 * np.tan(np.radians(15))) ** 2,
                                        abs=0.005)
    assert mask[32, 32] == 1.0 and mask[0, 0] == 0.0
    # In interreflection the ground carries the material too: more of the image.
    ground = material_mask(scenes.load("interreflection", materials.resolve("lambert"),
                                       spp=1, res=64))
    assert ground.mean() > mask.mean() + 0.1


# --- errors with the noise of both images removed -------------------------------------

@pytest.mark.slow
def test_the_same_bsdf_at_two_sample_counts_has_no_error_once_noise_is_removed(llvm_rgb):
    """Lambert against itself (64 spp against 1024 spp, independent seeds) in the
    studio: the raw errors are noise; the noise-corrected relMSE is 0 within 3
    standard errors, and the noise-corrected mean ΔE a small part of the raw one."""
    from brdfkit.render import render_reference
    m = materials.resolve("lambert")
    test = render("studio", m, spp=64, res=64, seed=3, progress=False, noise=True)
    ref = render_reference("studio", m, spp=1024, res=64, seed=3, progress=False, noise=True)
    d = metrics.denoised(test.image, ref.image, test.variance, ref.variance, test.noise,
                         ref.noise, mask=test.mask)
    assert d["relmse_raw"] > 10 * d["relmse_stderr"]            # the raw error is noise
    assert abs(d["relmse_estimate"]) <= 3 * d["relmse_stderr"], d
    assert d["delta_e2000_mean"] < 0.35 * d["delta_e2000_mean_raw"], d


@pytest.mark.slow
def test_a_known_albedo_difference_gives_its_own_delta_e(llvm_rgb):
    """In the furnace (uniform radiance 1, a convex sphere) a Lambertian of albedo a
    shows radiance a on every pixel it covers: 0.5 against 0.6 is the CIEDE2000 of
    those two greys (exposure: the reference's 99th percentile at Y = 1), computed
    here with colour-science, whatever the renders' noise."""
    colour = pytest.importorskip("colour")
    a = render("furnace", materials.resolve('{"type": "diffuse", "reflectance": 0.5}'),
               spp=64, res=48, seed=1, progress=False, noise=True)
    b = render("furnace", materials.resolve('{"type": "diffuse", "reflectance": 0.6}'),
               spp=256, res=48, seed=2, progress=False, noise=True)
    inside = (a.mask == 1.0).astype(float)          # edge pixels mix in the background
    d = metrics.denoised(a.image, b.image, a.variance, b.variance, a.noise, b.noise,
                         mask=inside)

    def lab(v):
        return colour.XYZ_to_Lab(colour.sRGB_to_XYZ(np.full(3, v), apply_cctf_decoding=False))
    expected = float(colour.delta_E(lab(0.5 / 0.6), lab(1.0), method="CIE 2000"))
    assert d["delta_e2000_mean"] == pytest.approx(expected, abs=0.05), (d, expected)


def _render_kernels(monkeypatch, material, scene="point"):
    """(image, hashes of the render's large kernels) of a 4-spp 16² render."""
    import drjit as dr
    seen, original = [], dr.kernel_history

    def tee(*args, **kwargs):
        history = original(*args, **kwargs)
        seen.extend(history)
        return history
    monkeypatch.setattr(dr, "kernel_history", tee)
    image = render(scene, material, spp=4, res=16, seed=3, progress=False).image
    monkeypatch.setattr(dr, "kernel_history", original)
    return image, {k["hash"] for k in seen
                   if k["type"] == dr.KernelType.JIT and k.get("operation_count", 0) > 300}


@pytest.mark.parametrize("plugin,colour", [("lambert", "reflectance"),
                                           ("phong", "specular_reflectance")])
def test_grey_and_coloured_parameters_render_with_one_kernel_and_the_same_values(
        llvm_rgb, monkeypatch, plugin, colour):
    """A number in [0, 1] is rendered as its grey RGB triple: one kernel for a grey and a
    gold material (Mitsuba compiles a `uniform` and an `srgb` texture apart), and the
    grey image is the one the number gives; above 1 (Mitsuba's RGB range) it stays."""
    grey = materials.Material("grey", {"type": plugin, colour: 0.3})
    gold = materials.Material("gold", {"type": plugin, colour: {"type": "rgb",
                                                                "value": [0.45, 0.3, 0.1]}})
    image, kernels = _render_kernels(monkeypatch, grey)
    _, kernels_gold = _render_kernels(monkeypatch, gold)
    assert kernels and kernels == kernels_gold
    as_number = scenes.load("point", grey, spp=4, res=16)     # Mitsuba's uniform texture
    direct = np.array(mi.render(as_number, seed=(3 * 7919) & 0xFFFFFFFF, spp=4))
    np.testing.assert_allclose(image, direct[..., :3], rtol=1e-5, atol=1e-7)
    assert grey.with_rgb_colours().spec[colour] == {"type": "rgb", "value": [0.3] * 3}
    hot = materials.Material("hot", {"type": plugin, colour: 1.2})
    assert hot.with_rgb_colours() is hot
    assert grey.with_rgb_colours("llvm_ad_spectral") is grey
