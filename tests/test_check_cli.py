"""`brdfkit check` verdicts through the command line: warn is exit 0, --strict
makes it 1, --tolerance moves the line, a bad tolerance is exit 2."""

import json

import broken_bsdfs
import pytest

from brdfkit.cli import main

BECKMANN = '{"type": "roughconductor", "distribution": "beckmann", "alpha": 0.1, ' \
           '"material": "none"}'


@pytest.mark.slow
def test_a_warning_exits_0_and_strict_makes_it_1(tmp_path, capsys):
    out = tmp_path / "c.json"
    assert main(["check", "--json", str(out), BECKMANN]) == 0
    table = capsys.readouterr().out
    assert "warn" in table and "FAIL" not in table
    rec = json.loads(out.read_text())["results"][0]
    assert rec["verdict"] == "warn" and rec["passed"]
    energy = rec["checks"]["energy"]
    assert energy["verdict"] == "warn" and energy["passed"] is True
    assert any(f["significant"] and f["verdict"] == "warn" for f in energy["effects"])
    assert main(["check", "--strict", BECKMANN]) == 1


@pytest.mark.slow
def test_tolerance_moves_the_line_and_is_checked(capsys):
    assert main(["check", "--tolerance", "energy=0.001", "--tolerance", "sampling=0.001",
                 BECKMANN]) == 1
    assert "FAIL" in capsys.readouterr().out
    for bad in ("energy", "energy=-1", "beauty=0.1", "energy=abc"):
        assert main(["check", "--tolerance", bad, "lambert"]) == 2
        err = capsys.readouterr().err
        assert "--tolerance" in err and "Traceback" not in err


def test_ctrl_c_during_check_writes_the_finished_materials_to_the_json(tmp_path, capsys,
                                                                        monkeypatch):
    """The README's promise: what finished is written (exit 130)."""
    import brdfkit.check
    real = brdfkit.check.check_material_alone
    calls = []

    def interrupted_on_the_second(m, **kwargs):
        calls.append(m.name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(m, **kwargs)
    monkeypatch.setattr(brdfkit.check, "check_material_alone", interrupted_on_the_second)
    out = tmp_path / "c.json"
    assert main(["check", "--json", str(out), "lambert", "phong-brdf"]) == 130
    doc = json.loads(out.read_text())
    assert doc["interrupted"] is True
    assert [r["material"] for r in doc["results"]] == ["lambert"]
    assert "1 of 2 materials checked" in capsys.readouterr().err


@pytest.mark.slow
def test_a_plugin_that_aborts_fails_its_material_alone_and_the_rest_is_written(tmp_path,
                                                                               capsys):
    """An imported plugin's material is checked in a child process: its os.abort()
    is its own material's error (naming the signal), the others are printed and
    written."""
    plug = tmp_path / "abort_plug.py"
    plug.write_text(broken_bsdfs.CRASHING_PLUGINS)
    js = tmp_path / "out.json"
    code = main(["check", "--import", str(plug), "lambert", "aborting_bsdf", "phong-brdf",
                 "--json", str(js)])
    out = capsys.readouterr()
    assert code == 3
    results = json.loads(js.read_text())["results"]
    assert [r["material"] for r in results] == ["lambert", "aborting_bsdf", "phong-brdf"]
    assert [r["verdict"] for r in results] == ["pass", "error", "pass"]
    err = results[1]["checks"]["process"]["error"]
    assert "aborting_bsdf" in err and "SIGABRT" in err
    assert "lambert" in out.out and "phong-brdf" in out.out
