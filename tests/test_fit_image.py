"""Fits in image space (brdfkit.studies.fit: fit_image, space/scene/image_error).

Workloads are tiny (32 x 32 pixels, 16 spp per iteration, converged renders of 256 spp);
the claims are about the fits, with their noise stated."""

import json

import numpy as np
import pytest

from brdfkit.cli import main
from brdfkit.errors import ParameterError
from brdfkit.materials import resolve
from brdfkit.studies import fit


def run_cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr()


def test_layout_point_is_the_inverse_of_values():
    m = fit.fit_model("phong")
    layout = fit._Layout(m.fit, ["exponent", "specular_reflectance", "diffuse_reflectance"], {})
    want = {"exponent": 40.0, "specular_reflectance": 0.3, "diffuse_reflectance": 0.5}
    got = layout.values(layout.point(want))
    assert got == pytest.approx(want, rel=1e-12)
    held = fit._Layout(m.fit, ["exponent", "specular_reflectance"], {})
    assert held.values(held.point({"exponent": 1e9, "specular_reflectance": 0.2})) == \
        pytest.approx({"exponent": 1e5, "specular_reflectance": 0.2})     # clipped to bounds


@pytest.mark.slow
def test_image_fit_error_is_no_larger_than_the_brdf_fits_in_its_scene():
    """GGX alpha 0.1 under the point light: the BRDF-space fit (L2 up to 60 degrees)
    follows the peak, the image-space fit the image the eye sees, long tail included.
    Both image errors are of converged renders with one seed (common random numbers),
    against a reference rendered with another; the noise under them is the reference's
    own error against a second render of itself, ``image_error_floor`` (measured here:
    about 0.05 ΔE2000, against a difference of about 0.9), the margin of the claim."""
    data = fit.run(fit.Config(references=(resolve("ggx-0.1"),), space="both", scene="point",
                              res=32, spp=16, iterations=10, reference_spp=256))
    assert not data["errors"] and not data["failures"], data
    brdf, image = data["fits"]
    assert (brdf["space"], brdf["scene"], image["space"], image["scene"]) == \
        ("brdf", "point", "image", "point")
    floor = image["image_error_floor"]
    assert 0 < floor < 0.5
    assert image["image_error"] <= brdf["image_error"] + floor
    # and for GGX's tail the gain is real, well above that noise
    assert brdf["image_error"] - image["image_error"] > 3 * floor
    assert image["start"]["from"] == "brdf fit"
    assert image["start"]["exponent"] == pytest.approx(brdf["params"]["exponent"])
    (d,) = data["disagreements"]
    assert d["image_error_gain"] == pytest.approx(brdf["image_error"] - image["image_error"])


@pytest.mark.slow
def test_image_fit_recovers_a_models_own_preset():
    """phong-normalized (n 40, ks 0.3, kd 0.5) fitted in image space from the
    registry's starting guess (n 30, ks = kd = 0.25).  Over seeds 0-8 at these settings
    the largest deviations measured were 3.4 % (n), 4.4 % (ks) and 0.5 % (kd): the
    highlight covers few of the 32 x 32 pixels; 6 % bounds them."""
    f = fit.fit_image(resolve("phong-normalized"), "point", start=None, fit_kd=True,
                      model="phong", spp=16, res=32, iterations=30, reference_spp=256)
    assert f["converged"], f["not_converged_reason"]
    assert f["start"]["from"] == "registry"
    assert f["params"]["exponent"] == pytest.approx(40.0, rel=0.06)
    assert f["params"]["specular_reflectance"] == pytest.approx(0.3, rel=0.06)
    assert f["params"]["diffuse_reflectance"] == pytest.approx(0.5, rel=0.06)
    assert f["error"] < f["image_fit"]["start_loss"]


@pytest.mark.slow
def test_json_has_space_and_image_error(tmp_path, capsys):
    j = tmp_path / "f.json"
    code, cap = run_cli(["study", "fit", "--space", "both", "--scene", "point", "--res", "16",
                         "--spp", "4", "--iterations", "3", "--reference-spp", "32",
                         "--json", str(j), "--out", str(tmp_path / "f"), "ggx-0.3"], capsys)
    assert code in (0, 1), cap.err
    data = json.loads(j.read_text())
    assert [(f["space"], f["scene"]) for f in data["fits"]] == [("brdf", "point"),
                                                                ("image", "point")]
    for f in data["fits"]:
        assert np.isfinite(f["image_error"]) and f["image_error"] >= 0
    for kind in ("reference", "brdf") + (("image",) if data["fits"][1]["converged"] else ()):
        assert (tmp_path / "f" / data["files"][fit.IMAGE_RENDER.format(i=0, kind=kind)]).exists()
    j2 = tmp_path / "g.json"
    code, _ = run_cli(["study", "fit", "--json", str(j2), "--out", str(tmp_path / "g"),
                       "ggx-0.3"], capsys)
    (f,) = json.loads(j2.read_text())["fits"]
    assert code == 0 and f["space"] == "brdf" and f["scene"] is None and f["image_error"] is None


def test_image_space_without_a_scene_is_a_one_line_error_naming_scene(capsys):
    code, cap = run_cli(["study", "fit", "--space", "image", "ggx-0.1"], capsys)
    lines = cap.err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "--scene" in lines[0]
    assert "Traceback" not in cap.err


@pytest.mark.parametrize("settings, name", [
    ({"space": "image"}, "studies.fit.scene"),
    ({"space": "sideways", "scene": "point"}, "studies.fit.space"),
    ({"space": "both", "scene": "moon"}, "studies.fit.scene"),
    ({"space": "both", "scene": "point", "image_references": ["ggx-0.3"]},
     "studies.fit.image_references"),
    ({"space": "both", "scene": "point", "spp": 0}, "studies.fit.spp"),
    ({"space": "both", "scene": "point", "iterations": 0}, "studies.fit.iterations"),
])
def test_bad_image_fit_settings_name_the_key(settings, name):
    with pytest.raises(ParameterError) as info:
        fit.Config.from_settings(settings, [resolve("ggx-0.1")], 0)
    assert info.value.name == name and "\n" not in str(info.value)
