"""brdfkit.wavefront: its render passes are Mitsuba's samples, with one kernel for
every image size and spp."""

import numpy as np
import pytest

import brdfkit
from brdfkit import materials, render, scenes, wavefront


def _both(monkeypatch, scene, material, **kw):
    """The same render through brdfkit.wavefront and through mi.render."""
    ours = render.render(scene, material, progress=False, **kw)
    monkeypatch.setenv(render.MI_RENDER_VAR, "1")
    theirs = render.render(scene, material, progress=False, **kw)
    monkeypatch.delenv(render.MI_RENDER_VAR)
    return ours, theirs


def _same_samples(a, b):
    """Equal to float rounding: the same samples summed in another order (at most a
    few parts in 10^6 of the pixel, or of 1e-3 where the pixel is darker)."""
    assert a.shape == b.shape
    rel = np.abs(a - b) / np.maximum(np.abs(b), 1e-3)
    assert rel.max() < 1e-5, rel.max()


@pytest.mark.parametrize("scene, name, spp, res", [
    ("studio", "ggx-0.1", 16, 32),          # a Mitsuba built-in, a power-of-two spp
    ("sky", "phong-normalized", 7, 24),     # brdfkit's plugin, an environment map
    ("interreflection", "orennayar-0.3", 12, 40),   # the ground: two bounces
    ("point", "lambert", 2, 136),           # more pixels than the one-size buffer holds
])
def test_the_image_is_mitsubas_own_to_float_rounding(monkeypatch, scene, name, spp, res):
    ours, theirs = _both(monkeypatch, scene, materials.resolve(name), spp=spp, res=res,
                         seed=4)
    assert ours.image.shape == (res, res, 3)
    _same_samples(ours.image, theirs.image)
    np.testing.assert_array_equal(ours.mask, theirs.mask)
    # the samples are a render's: another seed gives another image
    other = render.render(scene, materials.resolve(name), spp=spp, res=res, seed=5,
                          progress=False)
    assert np.abs(other.image - ours.image).max() > 1e-3


def test_spectral_and_a_direct_integrator_too(monkeypatch):
    brdfkit.set_variant("llvm_ad_spectral")
    ours, theirs = _both(monkeypatch, "point", materials.resolve("gold-ggx-0.2"), spp=8,
                         res=24, seed=2,
                         integrator={"type": "direct", "emitter_samples": 1,
                                     "bsdf_samples": 1})
    _same_samples(ours.image, theirs.image)


def test_one_render_kernel_for_every_image_size_and_spp(monkeypatch, launched_kernels):
    launched = launched_kernels
    mat = materials.resolve("ggx-0.3")
    render.render("point", mat, spp=4, res=32, progress=False)
    big = max(ops for ops, _ in launched) // 2
    kernels = {k for ops, k in launched if ops >= big}
    assert len(kernels) == 1
    for spp, res in ((100, 32), (16, 64), (7, 128)):
        launched.clear()
        render.render("point", mat, spp=spp, res=res, progress=False)
        assert {k for ops, k in launched if ops >= big} == kernels, (spp, res)
    # through mi.render another size launches another kernel: the test can fail
    monkeypatch.setenv(render.MI_RENDER_VAR, "1")
    launched.clear()
    render.render("point", mat, spp=4, res=48, progress=False)
    assert {k for ops, k in launched if ops >= big} - kernels


def test_a_film_sized_otherwise_renders_at_its_own_size(monkeypatch, tmp_path):
    """A scene whose film height is not ``$res`` is loaded at the size asked for (the
    nominal size would change its aspect), and still renders as Mitsuba does."""
    text = scenes.scene_xml("point").replace('name="height" value="$res"',
                                             'name="height" value="20"')
    assert not wavefront.nominal_res(text) and wavefront.nominal_res(scenes.scene_xml("point"))
    path = tmp_path / "wide.xml"
    path.write_text(text)
    ours, theirs = _both(monkeypatch, str(path), materials.resolve("lambert"), spp=8,
                         res=36, seed=1)
    assert ours.image.shape == (20, 36, 3)
    _same_samples(ours.image, theirs.image)


def test_what_it_does_not_render_goes_to_mitsuba(monkeypatch, tmp_path):
    """A Gaussian film filter spreads samples over neighbouring pixels: render_pass's
    box sum would be another image, so such a scene renders through mi.render."""
    import mitsuba as mi
    text = scenes.scene_xml("point").replace('type="box"', 'type="gaussian"')
    assert 'type="gaussian"' in text
    path = tmp_path / "gauss.xml"
    path.write_text(text)
    loaded = scenes.load(str(path), materials.resolve("lambert"), spp=4, res=16)
    assert "film" in wavefront.supported(loaded, loaded.integrator(), 4)
    assert "integrator" in wavefront.supported(
        loaded, mi.load_dict({"type": "aov", "aovs": "dd.y:depth"}), 4)
    calls = []
    real = mi.render
    monkeypatch.setattr(mi, "render", lambda *a, **k: calls.append(1) or real(*a, **k))
    r = render.render(str(path), materials.resolve("lambert"), spp=8, res=16, seed=3,
                      progress=False)
    assert calls and r.image.shape == (16, 16, 3)


NAN_LAMBERT = """
import drjit as dr
import mitsuba as mi


class NanNearNormal(mi.BSDF):
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def eval(self, ctx, si, wo, active=True):
        c = mi.Frame3f.cos_theta(wo)
        ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (c > 0)
        return dr.select(ok, dr.select(c > 0.95, dr.nan, 0.5 * dr.inv_pi * c), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        return mi.warp.square_to_cosine_hemisphere_pdf(wo)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        return bs, self.eval(ctx, si, bs.wo, active) / bs.pdf

    def traverse(self, callback):
        pass


mi.register_bsdf("nan_near_normal", lambda props: NanNearNormal(props))
"""


def test_a_nan_sample_makes_its_pixel_nan_as_in_mitsuba(monkeypatch, tmp_path):
    """A BSDF that returns NaN near the normal: the same pixels are NaN as in
    mi.render's image (a per-channel scatter in Dr.Jit's local reduction mode kept
    only some of them), and the rest agree."""
    from brdfkit.plugins import import_plugin_file
    path = tmp_path / "nan_bsdf.py"
    path.write_text(NAN_LAMBERT)
    import_plugin_file(str(path))
    mat = materials.Material("nan_near_normal", {"type": "nan_near_normal"})
    ours, theirs = _both(monkeypatch, "point", mat, spp=16, res=32, seed=1)
    bad = ~np.isfinite(ours.image).all(-1)
    assert bad.sum() > 10
    np.testing.assert_array_equal(bad, ~np.isfinite(theirs.image).all(-1))
    _same_samples(np.where(bad[..., None], 0, ours.image),
                  np.where(bad[..., None], 0, theirs.image))


@pytest.mark.parametrize("edit, why", [
    # a stratified sampler rounds 2 spp up to 4 in mi.render: another image
    (lambda t: t.replace('type="independent"', 'type="stratified"'), "sampler"),
    # a crop window of a $res film: the nominal size would crop another part
    (lambda t: t.replace('<rfilter type="box" />', '<rfilter type="box" /><integer '
                         'name="crop_width" value="12" /><integer name="crop_height" '
                         'value="12" />'), "film"),
])
def test_samplers_that_round_and_cropped_films_render_through_mitsuba(monkeypatch, tmp_path,
                                                                      edit, why):
    """Found by an independent review: both gave images other than mi.render's."""
    text = edit(scenes.scene_xml("point"))
    assert text != scenes.scene_xml("point")
    path = tmp_path / "scene.xml"
    path.write_text(text)
    loaded = scenes.load(str(path), materials.resolve("lambert"), spp=2, res=16)
    assert why in wavefront.supported(loaded, loaded.integrator(), 2)
    ours, theirs = _both(monkeypatch, str(path), materials.resolve("lambert"), spp=2,
                         res=16, seed=3)
    np.testing.assert_array_equal(ours.image, theirs.image)
