"""The shipped scenes: each renders, and each does what its description says.

studio is the sum of its two lights; sky is a structured environment (sun upper left,
black below the horizon), sunsky.xml's sky baked (the map a fresh bake, the renders
sunsky's); interreflection's deep paths carry light, and more of it for an
energy-gaining material.  Where noise enters, each test states its significance or
its margin in standard errors.
"""

import os
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy import stats

from brdfkit import materials, scenes
from brdfkit.cli import main
from brdfkit.render import render

MIRROR = '{"type": "roughconductor", "distribution": "ggx", "alpha": 0.01}'
ALPHA = 0.01          # family-wise significance of each statistical test


def img(scene, material, spp=8, res=16, seed=0, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")        # EnergyWarning of the energy-gaining Lambert
        return render(scene, materials.resolve(material), spp=spp, res=res, seed=seed,
                      progress=False, **params).image.astype(np.float64)


def welch_p(a, b):
    """Two-sided p-values of Welch's t-test per column of the samples ``a`` and ``b``
    (rows: independent renders); a column of no variance in one sample is allowed."""
    na, nb = len(a), len(b)
    va, vb = a.var(0, ddof=1) / na, b.var(0, ddof=1) / nb
    t = (a.mean(0) - b.mean(0)) / np.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va ** 2 / (na - 1) + vb ** 2 / (nb - 1))
    return 2 * stats.t.sf(np.abs(t), dof)


def lambert(albedo):
    return '{"type": "lambert", "reflectance": %s}' % albedo


# ---------------------------------------------------------------------------- all scenes

@pytest.mark.parametrize("scene", sorted(scenes.available()))
def test_every_shipped_scene_renders_finite_non_black_images(scene):
    assert scenes.available()[scene] != "(no description)"
    for name in ("lambert", "ggx-0.1"):
        image = img(scene, name, spp=4, res=16)
        assert image.shape == (16, 16, 3) and np.isfinite(image).all()
        assert image.mean() > 1e-3


def test_the_lectures_four_light_types_are_shipped():
    """directional, point, spot and ambient (a constant environment) each light a scene;
    ambient together with a key light in studio, as in the lecture's lighting equation."""
    types = {}
    for scene in scenes.available():
        root = ET.parse(scenes.path_of(scene)).getroot()
        types[scene] = {e.get("type") for e in root.iter("emitter")}
    shipped = set().union(*types.values())
    assert {"directional", "point", "spot", "constant", "sunsky"} <= shipped
    assert types["studio"] == {"constant", "point"}
    assert "ambient" not in scenes.available()          # merged into studio


def test_brdfkit_scenes_lists_every_scene_with_its_description(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name, text in scenes.available().items():
        assert any(line.split(None, 1) == [name, text] for line in lines), name
    for name in ("studio", "sky", "interreflection", "furnace"):
        assert name in scenes.available()


# ---------------------------------------------------------------------------- studio

def test_studio_is_its_ambient_term_plus_its_key_light_exactly():
    """With the same seed the two parts draw the same random numbers (both lights stay
    in the scene; one has zero power), so the sum holds to rounding."""
    full = img("studio", "lambert", seed=3)
    ambient = img("studio", "lambert", seed=3, intensity=0)
    key = img("studio", "lambert", seed=3, radiance=0)
    assert ambient.mean() > 0.1 and key.mean() > 0.1
    np.testing.assert_allclose(full, ambient + key, rtol=1e-5, atol=1e-6)


def test_studio_equals_point_plus_a_constant_environment_within_noise():
    """studio (a Lambert sphere) against point.xml + furnace.xml at radiance 0.3, from
    independent renders: Welch t-test per pixel over K renders of each, Šidák-corrected
    over the pixels at a family-wise 0.01. Pixels of no variance in all three (the
    background, 0.3 exactly) must agree to rounding."""
    k = 10
    s = np.stack([img("studio", "lambert", spp=16, seed=100 + i).mean(-1) for i in range(k)])
    p = np.stack([img("point", "lambert", spp=16, seed=200 + i).mean(-1) for i in range(k)])
    f = np.stack([img("furnace", "lambert", spp=16, seed=300 + i, radiance=0.3).mean(-1)
                  for i in range(k)])
    total = p + f
    noisy = (s.var(0) > 1e-8) | (total.var(0) > 1e-8)
    np.testing.assert_allclose(s.mean(0)[~noisy], total.mean(0)[~noisy], atol=1e-4)
    per_pixel = 1 - (1 - ALPHA) ** (1 / noisy.sum())
    assert welch_p(s[:, noisy], total[:, noisy]).min() > per_pixel
    # the law has power: studio at the furnace's default radiance would fail it
    wrong = np.stack([img("studio", "lambert", spp=16, seed=400 + i, radiance=0.5).mean(-1)
                      for i in range(k)])
    assert welch_p(wrong[:, noisy], total[:, noisy]).min() < per_pixel


# ---------------------------------------------------------------------------- sky

def _sphere(res):
    y, x = np.mgrid[0:res, 0:res] + 0.5
    r = np.hypot(x - res / 2, y - res / 2) / (res / 2)
    return r < 0.8 * np.tan(np.radians(12.8)) / np.tan(np.radians(15)), x, y


def test_sky_is_a_structured_environment_where_furnace_is_not():
    """A mirror-like sphere (GGX, alpha 0.01) reflects the sky above the horizon and black
    below it: its upper half is far brighter than its lower half, and its pixels vary far
    more than under the furnace (uniform light: a mirror is uniform)."""
    res = 32
    inside, _, y = _sphere(res)
    sky = img("sky", MIRROR, spp=16, res=res).mean(-1)
    furnace = img("furnace", MIRROR, spp=16, res=res).mean(-1)
    upper, lower = inside & (y < res / 2 - 2), inside & (y > res / 2 + 2)
    assert np.median(sky[upper]) > 20 * max(np.median(sky[lower]), 1e-4)
    assert abs(np.median(furnace[upper]) / np.median(furnace[lower]) - 1) < 0.01
    cv = lambda a: np.std(a[inside]) / np.mean(a[inside])       # noqa: E731
    assert cv(sky) > 10 * cv(furnace)


@pytest.mark.parametrize("scene,sun_direction,left", [
    ("sky", None, True), ("sunsky", (-1, 1, 1), True), ("sunsky", (1, 1, 1), False)])
def test_the_suns_reflection_is_on_the_visible_upper_hemisphere(scene, sun_direction, left):
    """The brightest 3x3 block of a GGX 0.1 sphere under sky lies in the upper quadrant on
    the sun's side (the default sun is upper left, in front; sunsky's sun_direction moves
    it)."""
    res = 32
    moved = {} if sun_direction is None else {"sun_direction": sun_direction}
    lum = img(scene, "ggx-0.1", spp=16, res=res, **moved).mean(-1)
    blocks = sum(np.roll(np.roll(lum, i, 0), j, 1) for i in (-1, 0, 1) for j in (-1, 0, 1))
    row, col = np.unravel_index(np.argmax(blocks), blocks.shape)
    assert row < res / 2 and (col < res / 2) == left, (row, col)


@pytest.mark.slow
def test_the_shipped_sky_map_is_sunsky_baked_again():
    """scenes/sky.exr equals a fresh bake of sunsky.xml's emitter at its defaults
    (scripts/bake_sky.py's settings), pixel for pixel within float32 rounding; the map's
    upper half holds the sky and the sun (its brightest pixel 35 degrees above the
    horizon, where sun_direction (-1, 1, 1) points), its lower half is black."""
    from brdfkit.render import read_exr
    shipped = read_exr(os.path.join(scenes.SCENE_DIR, "sky.exr"))
    baked = scenes.bake_environment("sunsky")          # scripts/bake_sky.py's settings
    width = baked.shape[1]
    assert shipped.shape == baked.shape == (width // 2, width, 3) == (256, 512, 3)
    np.testing.assert_allclose(shipped, baked, rtol=1e-4, atol=1e-6)
    half = width // 4
    assert shipped[:half].min() > 0 and not shipped[half:].any()
    row = np.unravel_index(np.argmax(shipped.sum(-1)), shipped.shape[:2])[0]
    elevation = 90 - (row + 0.5) * 180 / (width // 2)
    assert abs(elevation - np.degrees(np.arcsin(1 / np.sqrt(3)))) < 1.0   # 35.3 degrees


@pytest.mark.slow
@pytest.mark.parametrize("material", ["lambert", "ggx-0.1"])
def test_sky_renders_as_sunsky_does(material):
    """The baked sky lights a sphere as the analytic sunsky does: mean ΔE2000 over the
    sphere within 0.3 once the noise of both is removed, the mean radiance within 2 %
    (docs/rendering.md measured 0.00-0.14 and 0.7-1.3 % over eight presets)."""
    from brdfkit import metrics
    m = materials.resolve(material)
    a, b = (render(s, m, spp=256, res=48, seed=k, progress=False, noise=True)
            for k, s in enumerate(("sunsky", "sky")))
    d = metrics.denoised(b.image, a.image, b.variance, a.variance, b.noise, a.noise,
                         mask=a.mask)
    assert d["delta_e2000_mean"] < 0.3, d
    w = a.mask[..., None]
    assert abs((b.image * w).sum() / (a.image * w).sum() - 1) < 0.02


# ---------------------------------------------------------------------------- interreflection

def _means(material, depth, k=4, seed=0):
    return np.array([img("interreflection", material, spp=16, seed=seed + i,
                         max_depth=depth).mean() for i in range(k)])


def test_interreflection_deep_paths_brighten_a_high_albedo_lambert():
    """max_depth 16 against 2 (direct light only) for a Lambert of albedo 0.9: the image
    mean rises by more than 6 standard errors (K = 4 independent renders each)."""
    deep, direct = _means(lambert(0.9), 16), _means(lambert(0.9), 2, seed=50)
    se = np.sqrt(deep.var(ddof=1) / len(deep) + direct.var(ddof=1) / len(direct))
    assert deep.mean() - direct.mean() > 6 * se
    assert deep.mean() > 1.2 * direct.mean()


def test_interreflection_an_energy_gaining_material_gains_more_with_deep_paths():
    """Albedo 1.2 against 0.9, same seeds: at max_depth 2 the ratio of image means is
    1.2/0.9 exactly (direct light is linear in the albedo); at 16 the surplus compounds
    with every bounce and the ratio exceeds it by more than 6 standard errors of the
    per-seed ratios."""
    ratio2 = _means(lambert(1.2), 2) / _means(lambert(0.9), 2)
    np.testing.assert_allclose(ratio2, 1.2 / 0.9, rtol=1e-4)
    ratio16 = _means(lambert(1.2), 16) / _means(lambert(0.9), 16)
    se = ratio16.std(ddof=1) / np.sqrt(len(ratio16))
    assert ratio16.mean() - 1.2 / 0.9 > max(6 * se, 0.1), (ratio16, se)


def test_interreflection_has_no_surface_but_the_material():
    """The ground is the material under study too: a black material leaves the image black
    (the point light is not visible, nothing else reflects)."""
    assert img("interreflection", lambert(0), spp=4).max() == 0
    assert img("interreflection", lambert(0.5), spp=4).max() > 0


def test_a_scene_without_a_sensor_is_exit_2_before_anything_is_written(tmp_path, capsys):
    from brdfkit.cli import main
    scene = tmp_path / "camless.xml"
    scene.write_text('<scene version="3.0.0"><bsdf type="diffuse" id="material"/>'
                     '<shape type="sphere"><ref id="material"/></shape>'
                     '<emitter type="constant"/></scene>')
    out = tmp_path / "out"
    assert main(["render", "--scene", str(scene), "--out", str(out), "lambert"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "<sensor>" in err[0] and "camless.xml" in err[0]
    assert not out.exists() or not any(out.iterdir())
