"""The brdfkit command: exit codes, outputs, and the errors a user reads."""

import json
import os
import subprocess
import sys

import pytest

from brdfkit.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BROKEN = os.path.join(ROOT, "tests", "broken_bsdfs.py")


def run(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_check_passing_material_writes_the_documented_json(tmp_path, capsys):
    path = tmp_path / "r.json"
    code, out, _ = run(["check", "lambert", "--json", str(path)], capsys)
    assert code == 0
    assert "lambert" in out and "pass" in out and "FAIL" not in out
    doc = json.loads(path.read_text())
    (res,) = doc["results"]
    assert res["material"] == "lambert" and res["passed"] is True
    assert res["bsdf"] == {"type": "lambert", "reflectance": 0.8}
    checks = res["checks"]
    row = checks["energy"]["albedo"][0]
    assert set(row) >= {"theta_deg", "quadrature", "monte_carlo", "stderr"}
    assert len(checks["energy"]["albedo"]) >= 16
    assert checks["reciprocity"]["max_rel_error"] < 1e-5
    assert len(checks["sampling"]["p_values"]) >= 3
    assert checks["finite"]["bad_count"] == 0


@pytest.mark.slow
def test_check_failing_material_exits_1(capsys):
    code, out, _ = run(["check", "phong-lighting"], capsys)
    assert code == 1 and "FAIL" in out


@pytest.mark.slow
def test_check_imports_a_plugin_authors_file(tmp_path, capsys):
    path = tmp_path / "r.json"
    code, out, _ = run(["check", "--import", BROKEN, '{"type": "broken_pdf"}',
                        "--json", str(path)], capsys)
    assert code == 1
    checks = json.loads(path.read_text())["results"][0]["checks"]
    assert not checks["sampling"]["passed"] and checks["energy"]["passed"]


@pytest.mark.slow
def test_check_accepts_an_xml_bsdf_file(tmp_path, capsys):
    xml = tmp_path / "glossy.xml"
    xml.write_text('<bsdf version="3.0.0" type="phong"><float name="exponent" value="80"/>'
                   '</bsdf>')
    code, out, _ = run(["check", str(xml)], capsys)
    assert code == 0 and "glossy" in out


@pytest.mark.parametrize("args, needle", [
    (["check", "no-such-material"], "catalog name"),
    (["check", '{"type": "phong", "exponent": -1}'], "exponent"),
    (["check", '{"type": phong}'], "valid JSON"),
    (["check", "missing.xml"], "existing XML file"),
    (["check", "--seed", "-1", "lambert"], "--seed must be >= 0"),
    (["check", "--significance", "2", "lambert"], "--significance must be in (0, 1)"),
    (["check", "--variant", "llvm_ad_mono", "lambert"], "invalid choice"),
    (["check", "--import", "nope.py", "lambert"], "--import"),
    (["check", "--variant", "scalar_rgb", "lambert"], "vectorised variant"),
    (["render", "--scene", "moon", "lambert"], "--scene"),
    (["render", "--scene", "point", "--spp", "0", "lambert"], "--spp must be in"),
    (["render", "--scene", "point", "--res", "99999", "lambert"], "--res must be in"),
    (["render", "--scene", "point", "unknown-material"], "catalog name"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_input_exits_2_with_a_message_and_writes_nothing(args, needle, tmp_path, capsys):
    path = tmp_path / "never.json"
    extra = ["--json", str(path)] if args[0] == "check" else []
    code, out, err = run(args + extra, capsys)
    assert code == 2
    assert needle in err and "Traceback" not in err
    assert not path.exists()


@pytest.mark.slow
def test_doctor_reports_the_machine(capsys):
    code, out, _ = run(["doctor"], capsys)
    assert code == 0
    for needle in ("mitsuba", "drjit", "libLLVM in use", "variants working", "CUDA available",
                   "vector width"):
        assert needle in out
    code, out, _ = run(["doctor", "--json"], capsys)
    facts = json.loads(out)
    assert "llvm_ad_rgb" in facts["variants_working"]


def test_materials_and_scenes_list_their_entries(capsys):
    code, out, _ = run(["materials"], capsys)
    assert code == 0
    for name in ("lambert", "phong-normalized", "phong-brdf", "phong-lighting", "diffuse",
                 "ggx-0.1", "beckmann-0.3", "roughplastic"):
        assert name in out
    code, out, _ = run(["scenes"], capsys)
    for name in ("directional", "point", "spot", "studio", "sky", "interreflection", "furnace"):
        assert name in out
    assert not any(line.split()[:1] == ["ambient"] for line in out.splitlines())  # in studio


@pytest.mark.slow
def test_render_writes_images_panel_and_metrics(tmp_path, capsys):
    out_dir = tmp_path / "r"
    code, out, _ = run(["render", "--scene", "spot", "--spp", "4", "--res", "16", "--out",
                        str(out_dir), "--reference", "ggx-0.1", "--reference-spp", "16",
                        "lambert", "phong-brdf"], capsys)
    assert code == 0 and "relMSE" in out
    for m in ("lambert", "phong-brdf"):
        for f in ("image.exr", "image.png", "render.json", "difference.png"):
            assert (out_dir / m / f).exists()
    summary = json.loads((out_dir / "comparison.json").read_text())
    assert {r["material"] for r in summary["materials"]} == {"lambert", "phong-brdf"}
    assert all("flip" in r["metrics"] for r in summary["materials"])


def test_console_script_is_installed():
    exe = os.path.join(os.path.dirname(sys.executable), "brdfkit")
    r = subprocess.run([exe, "materials"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "lambert" in r.stdout


@pytest.mark.parametrize("value", ["inf", "nan", "-1"])
def test_a_non_finite_select_tolerance_is_exit_2_before_any_work(value, capsys):
    assert main(["study", "select", "--scene", "furnace", "--tolerance", value,
                 "orennayar-0.3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--tolerance" in err[0] and "finite" in err[0]


def test_a_non_finite_select_tolerance_in_a_spec_is_a_spec_error(tmp_path):
    from brdfkit.errors import ParameterError
    from brdfkit.report import load_spec
    spec = tmp_path / "s.toml"
    spec.write_text('materials = ["lambert"]\nscenes = ["furnace"]\n'
                    '[studies.select]\nreferences = ["orennayar-0.3"]\ntolerance = inf\n')
    with pytest.raises(ParameterError, match="studies.select.tolerance"):
        load_spec(str(spec))


def test_a_study_writes_its_json_before_its_figures(tmp_path, monkeypatch, capsys):
    """A figure that fails (exit 3) loses no data: the JSON is already written."""
    from brdfkit.studies import fit

    def broken_figures(data, out):
        raise RuntimeError("figure failed")
    monkeypatch.setattr(fit, "run", lambda config: {"fits": [], "marker": 42})
    monkeypatch.setattr(fit, "figures", broken_figures)
    out = tmp_path / "fit.json"
    assert main(["study", "fit", "--out", str(tmp_path / "figs"), "--json", str(out),
                 "ggx-0.1"]) == 3
    assert json.loads(out.read_text())["marker"] == 42


@pytest.mark.parametrize("argv", [["study", "fit", "ggx-0.1"],
                                  ["study", "select", "--scene", "furnace", "--tolerance", "2",
                                   "orennayar-0.3"]])
def test_studies_that_need_a_jit_variant_refuse_a_scalar_one_with_exit_2(argv, capsys):
    assert main([*argv[:2], "--variant", "scalar_rgb", *argv[2:]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--variant" in err[0] and "JIT variant" in err[0]


@pytest.mark.parametrize("argv", [["study", "fit"],
                                  ["study", "select", "--scene", "furnace", "--tolerance", "2"]])
def test_a_delta_only_reference_is_exit_2_saying_it_has_no_lobe(argv, capsys):
    assert main([*argv, '{"type": "conductor"}']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "only delta components" in err[0] and "references" in err[0]


@pytest.mark.parametrize("argv", [
    ["study", "convergence", "--scene", "point", "lambert"],
    ["study", "select", "--scene", "point", "--tolerance", "2", "lambert"],
    ["study", "measured", "lambert"],
])
def test_min_seconds_reaches_each_study_that_times_renders(argv):
    """``--min-seconds`` sets the Config's field; left out, the Config keeps its default."""
    from brdfkit.cli import _study_settings, build_parser
    assert _study_settings(build_parser().parse_args(argv + ["--min-seconds", "0.5"])
                           )["min_seconds"] == 0.5
    assert "min_seconds" not in _study_settings(build_parser().parse_args(argv))
