"""The merl plugin and the MERL writer: the format read back from a file written here
from its specification (not by the project's writer), tabulated analytic models against
their own eval (the table's interpolation error, measured), albedo and reciprocity
through the round trip, bad files, and paths relative to the scene."""

import struct

import numpy as np
import pytest

import brdfkit
import mitsuba as mi

from brdfkit.measured import write_merl
from brdfkit.validate import energy, reciprocity, validate

from ngan_formulas import local_pairs, plugin_f

SCALES = (1.0 / 1500, 1.15 / 1500, 1.66 / 1500)


def write_from_the_spec(path, stored):
    """The format from its specification alone: int32 90, 90, 180, then the stored
    (unscaled) float64 values, red, green, blue, phi_d fastest."""
    with open(path, "wb") as f:
        f.write(struct.pack("<3i", 90, 90, 180))
        for c in range(3):
            f.write(np.asarray(stored[c], "<f8").tobytes())


def centre_directions(i, j, k):
    """wi, wo at the centre of bin (i, j, k), from the format's index definitions."""
    th = ((i + 0.5) / 90) ** 2 * np.pi / 2
    td = (j + 0.5) / 90 * np.pi / 2
    pd = (k + 0.5) / 180 * np.pi
    diff = np.array([np.sin(td) * np.cos(pd), np.sin(td) * np.sin(pd), np.cos(td)])
    # rotate diff by theta_h about y (phi_h = 0): wi; wo = reflect(wi, h)
    wi = np.array([np.cos(th) * diff[0] + np.sin(th) * diff[2], diff[1],
                   -np.sin(th) * diff[0] + np.cos(th) * diff[2]])
    h = np.array([np.sin(th), 0.0, np.cos(th)])
    return wi, 2 * wi.dot(h) * h - wi


def test_a_file_written_from_the_specification_reads_back_bin_by_bin(tmp_path):
    i, j, k = np.meshgrid(np.arange(90), np.arange(90), np.arange(180), indexing="ij")
    stored = np.stack([1 + i + 0.5 * j + 0.25 * k + 40 * c for c in range(3)])
    path = tmp_path / "spec.binary"
    write_from_the_spec(path, stored)
    b = mi.load_dict({"type": "merl", "filename": str(path)})
    rng = np.random.default_rng(0)
    picks = [(int(rng.integers(0, 40)), int(rng.integers(1, 40)), int(rng.integers(1, 179)))
             for _ in range(200)]
    wi, wo = map(np.array, zip(*(centre_directions(*p) for p in picks)))
    ok = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)
    got = np.array(b.lookup(mi.Vector3f(wi[ok].T.astype(np.float32)),
                            mi.Vector3f(wo[ok].T.astype(np.float32))))
    want = np.array([[stored[c][tuple(p)] * SCALES[c] for p in np.array(picks)[ok]]
                     for c in range(3)])
    # at a bin centre trilinear interpolation returns the bin; float32 directions move
    # the lookup by ~1e-5 of a bin, and the table changes by at most 1 per bin
    assert np.allclose(got, want, rtol=1e-4)


REFERENCES = {
    "ggx-0.3": {"type": "roughconductor", "distribution": "ggx", "alpha": 0.3,
                "material": "none"},
    "blinnphong-30": {"type": "blinnphong", "exponent": 30, "diffuse_reflectance": 0.3,
                      "specular_reflectance": 0.5},
    "orennayar-0.3": {"type": "orennayar", "sigma": 0.3, "reflectance": 0.8},
}
#: The relative, cos-weighted L2 error of the table's interpolation over directions up to
#: 70 degrees, the bound asserted: measured 4e-4 (GGX alpha 0.3), 4e-4 (Blinn-Phong
#: n 30) and 1e-4 (Oren-Nayar sigma 0.3) on 2026-12-21; the bound leaves 5x.
INTERPOLATION_RTOL = {"ggx-0.3": 2e-3, "blinnphong-30": 2e-3, "orennayar-0.3": 5e-4}


@pytest.fixture(scope="module")
def tabulated(tmp_path_factory):
    brdfkit.set_variant("llvm_ad_rgb")
    folder = tmp_path_factory.mktemp("merl")
    out = {}
    for name, spec in REFERENCES.items():
        path = folder / f"{name}.binary"
        write_merl(spec, path)
        out[name] = str(path)
    out["tinted"] = str(folder / "tinted.binary")     # coloured: for the spectral variant
    write_merl({"type": "blinnphong", "exponent": 30, "specular_reflectance": 0.4,
                "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.3, 0.1]}},
               out["tinted"])
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REFERENCES))
def test_a_tabulated_model_agrees_with_its_eval_to_the_tables_interpolation_error(
        tabulated, name):
    ref = mi.load_dict(REFERENCES[name])
    merl = mi.load_dict({"type": "merl", "filename": tabulated[name]})
    wi, wo = local_pairs(20000, seed=7, max_theta=70)
    f_ref, f_merl = plugin_f(ref, wi, wo), plugin_f(merl, wi, wo)
    w = wo[:, 2]
    err = np.sqrt(np.sum(w * (f_merl - f_ref) ** 2) / np.sum(w * f_ref ** 2))
    assert err < INTERPOLATION_RTOL[name], err
    # reciprocal by construction: (wo, wi) has the same half/difference angles, phi_d
    # turned by pi and folded back
    assert np.allclose(plugin_f(merl, wi, wo), plugin_f(merl, wo, wi), rtol=1e-4, atol=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REFERENCES))
def test_albedo_and_reciprocity_survive_the_round_trip(tabulated, name):
    angles = [0, 20, 40, 60]
    ref = energy.energy(mi.load_dict(REFERENCES[name]), angles=angles)
    merl = mi.load_dict({"type": "merl", "filename": tabulated[name]})
    got = energy.energy(merl, angles=angles)
    a = np.array(ref.figures["channels"]["quadrature"])[:, 0]
    b = np.array(got.figures["channels"]["quadrature"])[:, 0]
    assert np.allclose(b, a, rtol=2e-3), (a, b)       # measured: within 5e-4
    rec = reciprocity.reciprocity(merl)
    assert rec.verdict != "fail", rec.summary


@pytest.mark.slow
@pytest.mark.parametrize("sampling, seed", [("cosine", 0), ("cosine", 1), ("importance", 0),
                                            ("importance", 1), ("importance", 2),
                                            ("uniform", 0)])
def test_the_validator_passes_the_merl_plugin_in_every_sampling(tabulated, sampling, seed):
    b = mi.load_dict({"type": "merl", "filename": tabulated["blinnphong-30"],
                      "sampling": sampling})
    results = validate(b, seed=seed, significance=1e-4)
    assert not {k: r.summary for k, r in results.items() if r.verdict == "fail"}


@pytest.mark.parametrize("damage, needle", [
    (lambda raw: raw[:8], "shorter than its 12-byte header"),
    (lambda raw: struct.pack("<3i", 90, 90, 360) + raw[12:], "sizes (90, 90, 360)"),
    (lambda raw: raw[:-8], "truncated"),
    (lambda raw: raw + b"\0" * 8, "longer than its table"),
    (lambda raw: raw[:12] + np.full(3 * 90 * 90 * 180, -1.0, "<f8").tobytes(),
     "no measured entry"),
    (lambda raw: raw[:12] + np.full(3 * 90 * 90 * 180, np.nan, "<f8").tobytes(), "NaN"),
])
def test_a_bad_file_is_one_line_naming_the_file_and_what_is_wrong(tmp_path, damage, needle):
    good = tmp_path / "good.binary"
    write_from_the_spec(good, np.ones((3, 90, 90, 180)))
    bad = tmp_path / "bad.binary"
    bad.write_bytes(damage(good.read_bytes()))
    with pytest.raises(RuntimeError) as err:
        mi.load_dict({"type": "merl", "filename": str(bad)})
    msg = str(err.value).strip().splitlines()[-1]
    assert "merl: parameter filename=" in msg and "bad.binary" in msg and needle in msg, msg


def test_a_missing_file_and_no_filename_are_refused():
    with pytest.raises(RuntimeError, match="filename.*no-such"):
        mi.load_dict({"type": "merl", "filename": "no-such.binary"})
    with pytest.raises(RuntimeError, match="merl: parameter filename"):
        mi.load_dict({"type": "merl"})


def test_filename_is_relative_to_the_scenes_folder(tmp_path, monkeypatch):
    write_from_the_spec(tmp_path / "m.binary", np.full((3, 90, 90, 180), 150.0))
    (tmp_path / "m.xml").write_text('<bsdf version="3.0.0" type="merl">'
                                    '<string name="filename" value="m.binary"/></bsdf>')
    monkeypatch.chdir("/")
    bsdf = mi.load_file(str(tmp_path / "m.xml"))
    f = np.array(bsdf.lookup(mi.Vector3f(0, 0, 1), mi.Vector3f(0.6, 0, 0.8))).ravel()
    assert np.allclose(f, [150 * s for s in SCALES], rtol=1e-6)


def test_the_vectorised_upsampling_is_mitsubas_own():
    """mitsuba_plugins._srgb.fetch (numpy) against mi.srgb_model_fetch colour by colour:
    random colours, greys (the closed form), black, white, dark and saturated ones."""
    from mitsuba_plugins import _srgb
    brdfkit.set_variant("scalar_rgb")
    rng = np.random.default_rng(3)
    c = rng.random((1500, 3)).astype(np.float32)
    c[:50] = c[:50, :1]
    c[50:150] *= (rng.random((100, 1)) ** 4).astype(np.float32)
    c[150:154] = [[0, 0, 0], [1, 1, 1], [0, 0.5, 0], [1, 1, 0.2]]
    c[154:254, rng.integers(0, 3, 100)] = 1.0
    got = _srgb.fetch(c, str(mi.file_resolver().resolve("data/srgb.coeff")))
    want = np.array([list(mi.srgb_model_fetch(mi.ScalarColor3f(*map(float, x)))) for x in c])
    assert np.allclose(got, want, rtol=1e-5, atol=1e-6)


#: Linear sRGB from CIE XYZ (IEC 61966-2-1, D65 white).
XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])


def spectral_to_srgb(merl, wi, wo, lam):
    """The linear sRGB of merl's spectra at pairs (wi, wo) under D65: the spectra at the
    wavelengths ``lam`` (a 1 nm grid), XYZ by the CIE 1931 functions, normalised so that
    a spectrum of 1 has Y = 1 (a quadrature written here, not Mitsuba's film)."""
    import drjit as dr
    n, m = len(wi), len(lam) // 4
    rep = lambda a: np.repeat(a, m, axis=0).T.astype(np.float32)     # noqa: E731
    wl = np.tile(lam.reshape(m, 4), (n, 1)).T.astype(np.float32)
    spec = np.array(merl.lookup(mi.Vector3f(rep(wi)), mi.Vector3f(rep(wo)),
                                mi.Spectrum(wl))).T.reshape(n, m * 4)
    si = dr.zeros(mi.SurfaceInteraction3f, m)
    si.wavelengths = mi.Spectrum(lam.reshape(m, 4).T.astype(np.float32))
    d65 = np.array(mi.load_dict({"type": "d65"}).eval(si)).T.ravel()
    xyz = np.array(mi.cie1931_xyz(mi.Float(lam.astype(np.float32))))      # (3, len)
    XYZ = (spec * d65) @ xyz.T / np.sum(d65 * xyz[1])
    return XYZ @ XYZ_TO_SRGB.T


def test_in_a_spectral_variant_the_table_s_spectra_give_back_its_rgb(tabulated):
    """Per lookup, the spectral variant's spectrum, projected back to linear sRGB, is the
    RGB variant's value: at bin centres (each texel's upsampled spectrum) and between
    them (the eight spectra's weights).  Measured 2026-12-21 on a tinted Blinn-Phong
    table: 0.12 % at most, relative (the upsampling's own round trip); the bound 1 %."""
    path = tabulated["tinted"]
    wi, wo = local_pairs(48, seed=5, max_theta=75)
    wi_c, wo_c = map(np.array, zip(*(centre_directions(3 + 7 * q, 10 + q, 5 + 11 * q)
                                     for q in range(12))))
    wi, wo = np.concatenate([wi, wi_c]), np.concatenate([wo, wo_c])
    brdfkit.set_variant("llvm_ad_rgb")
    rgb = np.array(mi.load_dict({"type": "merl", "filename": path}).lookup(
        mi.Vector3f(wi.T.astype(np.float32)), mi.Vector3f(wo.T.astype(np.float32)))).T
    brdfkit.set_variant("llvm_ad_spectral")
    merl = mi.load_dict({"type": "merl", "filename": path})
    got = spectral_to_srgb(merl, wi, wo, np.arange(360.0, 832.0, 1.0))
    assert np.allclose(got, rgb, rtol=1e-2, atol=1e-2 * rgb.max()), np.abs(got / rgb - 1).max()


@pytest.mark.slow
@pytest.mark.parametrize("sampling", ["cosine", "importance"])
def test_the_validator_passes_the_merl_plugin_in_a_spectral_variant(tabulated, sampling):
    brdfkit.set_variant("llvm_ad_spectral")
    b = mi.load_dict({"type": "merl", "filename": tabulated["tinted"], "sampling": sampling})
    results = validate(b, seed=0, significance=1e-4)
    assert not {k: r.summary for k, r in results.items() if r.verdict == "fail"}


@pytest.mark.slow
def test_the_importance_sampler_beats_cosine_sampling_on_a_glossy_table(tabulated):
    """Monte Carlo albedo of the energy check (same sample count): the tabulated density
    gives a standard error several times smaller than the cosine warp's on GGX alpha 0.3
    at 0-60 degrees, and both agree with the quadrature of eval."""
    se = {}
    for sampling in ("cosine", "importance"):
        b = mi.load_dict({"type": "merl", "filename": tabulated["ggx-0.3"],
                          "sampling": sampling})
        ch = energy.energy(b, angles=[0, 30, 60]).figures["channels"]
        quad, mc = np.array(ch["quadrature"])[:, 0], np.array(ch["monte_carlo"])[:, 0]
        se[sampling] = np.array(ch["stderr"])[:, 0]
        assert np.all(np.abs(mc - quad) < 5 * se[sampling] + 1e-4)
    assert np.all(se["importance"] < se["cosine"] / 2), se


def small_spec(materials, tail):
    """A report spec of ``materials`` in the point scene at a few samples, then ``tail``."""
    return f"""
name = "measured"
materials = {materials}
scenes = ["point"]
checks = ["finite"]
studies = []
[render]
spp = 4
res = 16
reference_spp = 16
{tail}"""


def run_from(spec_path, out):
    from brdfkit.report import load_spec, run_report
    return run_report(load_spec(spec_path), out=out, workers=1, progress=False)


@pytest.mark.slow
def test_a_report_fits_models_to_a_measured_reference_and_follows_its_file(tmp_path,
                                                                          monkeypatch):
    """A spec names a measured file as a pairs reference (relative to the spec): the
    model is fitted to it, rendered beside it; an edited file recomputes exactly the jobs
    that use it (the fit, the reference's render, the pair's render)."""
    folder = tmp_path / "spec"
    folder.mkdir()
    write_merl(REFERENCES["blinnphong-30"], folder / "bp.binary")
    (folder / "measured.toml").write_text(small_spec('["lambert"]', """[pairs]
models = ["phong"]
references = [{ name = "measured-bp", bsdf = { type = "merl", filename = "bp.binary" } }]
"""))
    out = str(tmp_path / "out")
    monkeypatch.chdir(tmp_path)            # not the spec's folder
    doc = run_from("spec/measured.toml", out)
    assert not doc["failures"], doc["failures"]
    (pair,) = doc["pairs"]
    assert pair["name"] == "phong fitted to measured-bp" and pair["fit"]["converged"]
    assert pair["renders"]["point"]["status"] == "ok"
    assert pair["bsdf"]["type"] == "phong"
    write_merl({"type": "lambert", "reflectance": 0.4}, folder / "bp.binary")
    again = run_from("spec/measured.toml", out)
    assert again["run"]["jobs"]["computed"] == 3, again["run"]["jobs"]


@pytest.mark.slow
def test_a_preset_is_compared_with_a_measured_reference_named_in_references(tmp_path,
                                                                           monkeypatch):
    """``[references]`` takes a measured file as inline JSON, relative to the spec."""
    write_merl(REFERENCES["ggx-0.3"], tmp_path / "ggx.binary")
    (tmp_path / "r.toml").write_text(small_spec('["blinnphong-160"]', """[references]
"blinnphong-160" = '{"type": "merl", "filename": "ggx.binary"}'
"""))
    monkeypatch.chdir("/")
    doc = run_from(str(tmp_path / "r.toml"), str(tmp_path / "out"))
    assert not doc["failures"], doc["failures"]
    (m,) = doc["materials"]
    assert m["reference"] == "merl(filename=ggx.binary)"
    assert m["renders"]["point"]["metrics"]["delta_e2000_mean"] > 0
