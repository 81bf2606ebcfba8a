"""The measured study (Ngan et al.'s question): a model fitted to a tabulation of itself
comes first and recovers its parameters; ranks and median ranks from known errors; the
command line on a folder; a report runs it as one job per (material, model)."""

import json
import os

import pytest

import brdfkit
from brdfkit import cli
from brdfkit.measured import write_merl
from brdfkit.studies import measured
from brdfkit.studies.measured import Config, measured_materials

WARD = {"type": "ward", "alpha": 0.2, "diffuse_reflectance": 0.3, "specular_reflectance": 0.5}


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    brdfkit.set_variant("llvm_ad_rgb")
    folder = tmp_path_factory.mktemp("tables")
    write_merl(WARD, folder / "ward-0.2.binary")
    write_merl({"type": "orennayar", "sigma": 0.2, "reflectance": 0.7},
               folder / "orennayar-0.2.binary")
    return folder


@pytest.mark.slow
def test_a_model_fitted_to_a_tabulation_of_itself_ranks_first_and_recovers_itself(tables):
    refs = measured_materials([str(tables)])
    assert [r.name for r in refs] == ["orennayar-0.2", "ward-0.2"]
    data = measured.run(Config(references=refs, models=("lambert", "phong", "ward",
                                                        "orennayar")))
    assert data["ranks"]["ward-0.2"][0] == "ward"
    assert data["ranks"]["orennayar-0.2"][0] == "orennayar"
    fit = next(f for f in data["fits"] if f["reference"] == "ward-0.2" and f["model"] == "ward")
    assert fit["params"]["alpha"] == pytest.approx(0.2, rel=0.02)
    assert fit["params"]["specular_reflectance"] == pytest.approx(0.5, rel=0.02)
    assert fit["params"]["diffuse_reflectance"] == pytest.approx(0.3, rel=0.02)
    others = [f["error"] for f in data["fits"] if f["reference"] == "ward-0.2" and
              f["model"] != "ward"]
    assert fit["error"] < 0.1 * min(others)


def test_ranks_and_median_ranks_follow_the_errors_and_a_failed_fit_ranks_last():
    from brdfkit.materials import Material
    refs = tuple(Material(n, {"type": "lambert"}) for n in ("a", "b", "c"))
    config = Config(references=refs, models=("lambert", "phong", "ward"))
    errors = {"a": {"lambert": 0.3, "phong": 0.1, "ward": 0.2},
              "b": {"lambert": 0.5, "phong": None, "ward": 0.05},
              "c": {"lambert": 0.2, "phong": 0.3, "ward": 0.1}}
    results = [{"reference": r, "model": m, "index": i * 1000 + j, "converged": e is not None,
                "error": e, "not_converged_reason": None if e is not None else "x",
                "images": {}}
               for i, (r, row) in enumerate(errors.items()) for j, (m, e) in enumerate(row.items())]
    data = measured.merge(config, results)
    assert data["ranks"] == {"a": ["phong", "ward", "lambert"],
                             "b": ["ward", "lambert", "phong"],
                             "c": ["ward", "lambert", "phong"]}
    assert data["median_rank"] == {"lambert": 2.0, "phong": 3.0, "ward": 1.0}
    assert data["failures"] == ["phong did not converge on b: x"]


def test_the_select_matrix_takes_the_fastest_within_tolerance_with_its_speedups():
    """Known noise constants and timings: time to target = c / target x seconds per spp;
    the fastest is the least of those within the tolerance, its speed-ups over the
    simplest and over the table the ratios, their spreads the relative spreads in
    quadrature."""
    from brdfkit.materials import Material
    config = Config(references=(Material("t", {"type": "lambert"}),),
                    models=("lambert", "phong", "cooktorrance"), scene="point", target=1e-3)

    def fit(j, model, err, c, path):
        return {"reference": "t", "model": model, "index": j, "converged": True,
                "error": 0.1, "not_converged_reason": None, "code_path": path,
                "reference_code_path": "merl",
                "images": {"point": {"noise_free": err, "noise_constant": c,
                                     "noise_constant_se": 0.0, "noise_relmse": c / 64,
                                     "reference_noise_constant": 2.0,
                                     "reference_noise_constant_se": 0.0,
                                     "reference_noise_relmse": 2.0 / 64}}}
    t = lambda sps, spread: {"seconds_per_spp": sps, "spread": spread, "spp": 64}  # noqa
    results = [fit(0, "lambert", 3.0, 0.5, "lambert"),          # beyond the tolerance
               fit(1, "phong", 1.5, 1.0, "phong(form=normalized)"),
               fit(2, "cooktorrance", 0.5, 0.5, "cooktorrance"),
               {"index": measured.TIMING_INDEX, "timing": "point", "errors": {},
                "code_paths": {"lambert": t(1e-6, 0), "phong(form=normalized)": t(2e-6, 0),
                               "cooktorrance": t(2e-6, 2e-7), "merl": t(4e-6, 4e-7)}}]
    cell = measured.merge(config, results)["select"][0]
    # phong: 1.0 / 1e-3 x 2e-6 = 2e-3 s; cooktorrance (less simple, closer): 0.5 / 1e-3 x 2e-6 = 1e-3 s (spread 10 %)
    assert cell["simplest"] == "phong" and cell["closest"] == "cooktorrance"
    assert cell["simplest_seconds"] == pytest.approx(2e-3)
    fast = cell["fastest"]
    assert fast["model"] == "cooktorrance" and fast["seconds"] == pytest.approx(1e-3)
    assert fast["speedup_over_simplest"] == pytest.approx(2.0)
    assert fast["speedup_spread"] == pytest.approx(2.0 * 0.1)
    # the table: 2.0 / 1e-3 x 4e-6 = 8e-3 s, 10 % spread: 8x, spread 8 x sqrt(2) x 10 %
    assert cell["reference_seconds"] == pytest.approx(8e-3)
    assert fast["speedup_over_reference"] == pytest.approx(8.0)
    assert fast["speedup_over_reference_spread"] == pytest.approx(8.0 * 0.1 * 2 ** 0.5)
    assert "0.0010 ± 0.0001 s" in " ".join(measured.select_lines(cell, 2.0, 1e-3))
    # no timing for a code path: no cost, so no fastest (the simplest stays)
    results[-1]["code_paths"] = {}
    cell = measured.merge(config, results)["select"][0]
    assert cell["simplest"] == "phong" and cell["fastest"] is None


@pytest.mark.slow
def test_the_command_on_a_folder_writes_json_figures_and_a_select_matrix(tables, tmp_path,
                                                                         capsys):
    rc = cli.main(["study", "measured", str(tables), "--model", "lambert", "--model", "ward",
                   "--scene", "point", "--res", "32", "--reference-spp", "128",
                   "--min-seconds", "0.05", "--json", str(tmp_path / "m.json"),
                   "--out", str(tmp_path / "figs")])
    assert rc == 0, capsys.readouterr()
    data = json.load(open(tmp_path / "m.json"))
    assert {f["model"] for f in data["fits"]} == {"lambert", "ward"}
    assert [(c["reference"], c["scene"]) for c in data["select"]] == [
        ("orennayar-0.2", "point"), ("ward-0.2", "point")]
    assert os.path.getsize(tmp_path / "figs" / "measured-median-rank.png") > 1000
    # Lambert is enough for the Oren-Nayar table there, not for the Ward one
    sel = {c["reference"]: c for c in data["select"]}
    assert sel["orennayar-0.2"]["simplest"] == "lambert"
    assert sel["ward-0.2"]["closest"] == "ward"
    # every fit's code path and the table's were timed (one timing part per scene)
    assert set(data["timings"]["point"]) == {"lambert", "ward(form=balanced)",
                                             "merl(sampling=importance)"}
    for c in data["select"]:
        assert c["fastest"]["seconds"] > 0 and c["reference_seconds"] > 0
        assert c["fastest"]["speedup_over_reference"] > 0


def test_bad_inputs_are_one_line(tmp_path, capsys):
    assert cli.main(["study", "measured", str(tmp_path)]) == 2        # no .binary in it
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a folder holding MERL .binary files" in err[0]
    assert cli.main(["study", "measured", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "an existing folder of MERL .binary files" in err[0]
    assert cli.main(["study", "measured", "lambert", "--model", "nope"]) == 2
    assert "models with a fit description" in capsys.readouterr().err
    assert cli.main(["study", "measured", "lambert", "--target", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "target" in err[0] and "(0, 1)" in err[0]


@pytest.mark.slow
def test_a_report_runs_the_study_one_job_per_material_and_model(tables, tmp_path):
    from brdfkit.report import load_spec, run_report
    spec = tmp_path / "m.toml"
    spec.write_text(f"""
name = "measured"
materials = ["lambert"]
scenes = ["point"]
checks = ["finite"]
[render]
spp = 4
res = 16
[studies.measured]
references = ["{tables}"]
models = ["lambert", "ward"]
min_seconds = 0.05
""")
    doc = run_report(load_spec(str(spec)), out=str(tmp_path / "out"), workers=2,
                     progress=False)
    assert not doc["failures"], doc["failures"]
    data = doc["studies"]["measured"]
    assert data["ranks"]["ward-0.2"][0] == "ward"
    html = open(tmp_path / "out" / "index.html").read()
    assert "study-measured" in html and "Median rank" in html


def test_a_truncated_table_in_the_folder_is_one_line_naming_it_before_any_work(tables,
                                                                            tmp_path,
                                                                            capsys):
    """A partial download among good tables: the command and a report refuse to start,
    one line naming the field, the file and what is wrong (exit 2)."""
    import shutil
    folder = tmp_path / "tables"
    shutil.copytree(tables, folder)
    (folder / "partial.binary").write_bytes((tables / "ward-0.2.binary").read_bytes()[:1000])
    assert cli.main(["study", "measured", str(folder), "--model", "lambert"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "partial.binary" in err[0] and "truncated" in err[0], err
    spec = tmp_path / "m.toml"
    spec.write_text(f'name = "m"\nmaterials = ["lambert"]\nscenes = []\nchecks = ["finite"]\n'
                    f'[studies.measured]\nreferences = ["{folder}"]\nmodels = ["lambert"]\n')
    assert cli.main(["report", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "studies.measured.references" in err[0] and \
        "partial.binary" in err[0], err
    assert not (tmp_path / "out" / "jobs").exists()
