"""The select study: per reference and scene, the cheapest adequate model; its dedup,
its matrix JSON, its command line and its report page."""

import json
import os

import numpy as np
import pytest

from brdfkit.cli import main
from brdfkit.errors import ParameterError
from brdfkit.materials import Material, resolve
from brdfkit.studies import select

SHARP_METALS = ("ggx-0.1", {"type": "roughconductor", "distribution": "ggx", "alpha": 0.05,
                            "material": "none"})
#: A quick measurement: tiny images, timed renders of 20 ms (shape tests only).
QUICK = dict(res=16, reference_spp=32, min_seconds=0.02, presets=False)


@pytest.fixture(autouse=True)
def _variant():
    import brdfkit
    brdfkit.set_variant("llvm_ad_rgb")


def run_cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr()


def names(cell):
    return [r["model"] for r in cell["candidates"]]


@pytest.mark.slow
def test_lambert_for_a_diffuse_reference_in_every_scene():
    from brdfkit.scenes import available
    scenes = tuple(s for s in ("point", "furnace", "studio") if s in available())
    d = select.run(select.Config(references=(resolve("diffuse"),), scenes=scenes,
                                 tolerance=2.0, res=24, reference_spp=128, presets=False,
                                 min_seconds=0.05))
    assert [c["scene"] for c in d["matrix"]] == list(scenes) and not d["errors"]
    for cell in d["matrix"]:
        assert cell["recommended"]["model"] == "lambert", (cell["scene"], cell["candidates"])
        lam = cell["candidates"][0]
        # Lambert at the reference's albedo is Mitsuba's diffuse BRDF: found equal, and kept
        # (another model's code, not the reference itself); its error is the noise alone
        assert lam["model"] == "lambert" and lam["exact"] and lam["error"] < 1.0
        assert lam["seconds"] > 0 and lam["seconds_per_spp"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("metal", SHARP_METALS)
def test_never_lambert_for_a_sharp_metal_under_a_point_light(metal):
    d = select.run(select.Config(references=(resolve(metal),), scenes=("point",),
                                 tolerance=2.0, res=24, reference_spp=128,
                                 min_seconds=0.05, presets=False))
    assert d["recommended"] is None or d["recommended"]["model"] != "lambert"
    lam = next(c for c in d["candidates"] if c["model"] == "lambert")
    assert lam["error"] > 2.0


@pytest.mark.slow
def test_dedup_folds_the_brdf_form_into_the_normalised_fit_and_keeps_the_lighting_form():
    ref = resolve("ggx-0.1")
    cands = select.candidates(ref, presets=False)
    before = [c.name for c in cands]
    assert {"phong-normalized (fitted)", "phong-brdf (fitted)",
            "phong-lighting (fitted)"} <= set(before)
    kept, same_ref, refused = select.dedup(ref, cands)
    after = {m.name: same for m, same, _ in kept}
    assert "phong-brdf (fitted)" not in after
    assert after["phong-normalized (fitted)"] == ["phong-brdf (fitted)"]
    # 1/cos(theta_l) away from normal incidence: another BRDF, so it stays
    assert "phong-lighting (fitted)" in after and after["phong-lighting (fitted)"] == []
    assert same_ref == [] and refused == []
    assert [n for n in before if n in after] == list(after)        # the order is kept


def test_dedup_keeps_an_equal_brdf_of_another_model_and_drops_the_reference_itself():
    ref = Material("grey diffuse", {"type": "diffuse", "reflectance": 0.5})
    lam = Material("lam", {"type": "lambert", "reflectance": 0.5})
    same = Material("same", {"type": "diffuse", "reflectance": 0.5})
    darker = Material("darker", {"type": "lambert", "reflectance": 0.4})
    twin = Material("twin", {"type": "lambert", "reflectance": 0.5})
    kept, same_ref, _ = select.dedup(ref, [lam, same, darker, twin])
    assert [(m.name, s, exact) for m, s, exact in kept] == \
        [("lam", ["twin"], True), ("darker", [], False)]
    assert same_ref == ["same"]


@pytest.mark.slow
def test_the_matrix_json_has_a_cell_per_reference_and_scene():
    refs = (resolve("diffuse"), resolve("ggx-0.3"))
    d = select.run(select.Config(references=refs, scenes=("point", "furnace"), **QUICK))
    assert [(c["reference"], c["scene"]) for c in d["matrix"]] == \
        [("diffuse", "point"), ("ggx-0.3", "point"), ("diffuse", "furnace"),
         ("ggx-0.3", "furnace")]
    assert "recommended" not in d and "candidates" not in d        # several cells: matrix only
    json.dumps(d)                                                    # JSON-able
    for cell in d["matrix"]:
        assert set(cell) >= {"reference", "scene", "recommended", "candidates", "noise_floor",
                             "same_as_reference", "not_loadable"}
        rec = cell["recommended"]
        assert rec is None or (set(rec) >= {"model", "params", "error", "seconds"} and
                               rec["error"] <= d["tolerance"] and rec["seconds"] > 0)
        for r in cell["candidates"]:
            assert set(r) >= {"model", "params", "error", "seconds", "seconds_spread",
                              "seconds_per_spp", "noise_constant", "code_path", "same_as"}
            # within the tolerance -> timed (its code path, in this scene)
            assert r["error"] > d["tolerance"] or r["seconds"] is not None
    # the timing is per code path and scene: one record each, shared by the references
    keys = [(t["scene"], t["code_path"]) for t in d["timings"]]
    assert len(keys) == len(set(keys))
    assert all(t["seconds_per_spp"] > 0 for t in d["timings"])


@pytest.mark.slow
def test_one_reference_and_one_scene_keep_the_top_level_recommended_and_candidates(
        tmp_path, capsys):
    j = tmp_path / "s.json"
    code, out = run_cli(["study", "select", "--scene", "point", "--tolerance", "3", "--res",
                         "16", "--reference-spp", "64", "--json", str(j), "--out",
                         str(tmp_path / "s"), "diffuse"], capsys)
    d = json.loads(j.read_text())
    assert code == 0 and set(d["recommended"]) >= {"model", "params", "error", "seconds"}
    assert d["scene"] == "point" and d["reference"] == "diffuse"
    assert len(d["matrix"]) == 1 and d["matrix"][0]["recommended"] == d["recommended"]
    assert d["candidates"] == d["matrix"][0]["candidates"] and len(d["candidates"]) >= 6
    assert "recommended (simplest): lambert" in out.out
    assert os.path.exists(tmp_path / "s" / d["files"]["cost_error"])


@pytest.mark.parametrize("args, needle", [
    (["--scene", "point", "--scene", "moon", "--tolerance", "2", "diffuse"], "--scene='moon'"),
    (["--scene", "nope/x.xml", "--tolerance", "2", "diffuse"], "--scene"),
    (["--scene", "point", "--tolerance", "0", "diffuse"], "--tolerance"),
    (["--scene", "point", "--tolerance", "1", "--target", "2", "diffuse"], "--target"),
    (["--scene", "point", "--tolerance", "1", "nope"], "catalog name"),
])
def test_bad_input_fails_before_work_with_one_line(args, needle, capsys, monkeypatch):
    def no_work(*a, **k):
        raise AssertionError("work started")
    monkeypatch.setattr(select, "run", no_work)
    code, cap = run_cli(["study", "select", *args], capsys)
    assert code == 2 and needle in cap.err and "Traceback" not in cap.err
    assert len(cap.err.strip().splitlines()) == 1


@pytest.mark.parametrize("make, prefix, name", [
    (lambda: select.Config(references=(resolve("diffuse"),), tolerance=-1), "studies.select",
     "studies.select.tolerance"),
    (lambda: select.Config(references=(resolve("diffuse"),), tolerance=0), "--",
     "--tolerance"),
    (lambda: select.Config(references=(resolve("diffuse"),), repeats=0), None, "repeats"),
    (lambda: select.Config(references=(resolve("diffuse"),), target=0), None, "target"),
    (lambda: select.Config(references=(resolve("diffuse"),), min_seconds=0), None,
     "min_seconds"),
    (lambda: select.Config(references=(resolve("diffuse"),), scenes=()), "studies.select",
     "studies.select.scenes"),
    (lambda: select.Config(references=(resolve("diffuse"),), scenes=("point", "moon")),
     "studies.select", "studies.select.scenes"),
    (lambda: select.Config(), "studies.select", "studies.select.references"),
])
def test_config_errors_name_the_parameter(make, prefix, name):
    with pytest.raises(ParameterError) as info:
        make().check(prefix)
    assert info.value.name == name
    assert str(info.value).startswith(f"{name}=") and "\n" not in str(info.value)


def test_report_defaults_and_the_reports_scenes(tmp_path):
    from brdfkit.report import jobs, load_spec
    mats = [resolve(m) for m in ("lambert", "phong-brdf", "ggx-0.3", "orennayar-0.3",
                                 "ggx-0.1")]
    c = select.Config.from_settings({}, mats, 3)
    assert [r.name for r in c.references] == ["orennayar-0.3", "ggx-0.3"]
    assert (c.scenes, c.tolerance, c.reference_spp, c.res, c.repeats, c.seed) == \
        (("point",), 2.0, 256, 32, 2, 3)
    c = select.Config.from_settings({}, [resolve("diffuse")], 0)
    assert [r.name for r in c.references] == ["diffuse"]
    spec = tmp_path / "s.toml"
    spec.write_text('name = "st"\nmaterials = ["lambert", "ggx-0.3"]\n'
                    'scenes = ["point", "furnace"]\nchecks = ["finite"]\nstudies = ["select"]\n')
    job = next(j for j in jobs.plan(load_spec(str(spec))) if j["kind"] == "study")
    assert job["params"]["scenes"] == ["point", "furnace"]        # the report's scenes
    spec.write_text(spec.read_text().replace('studies = ["select"]\n',
                                             '[studies.select]\nscenes = ["point"]\n'))
    job = next(j for j in jobs.plan(load_spec(str(spec))) if j["kind"] == "study")
    assert "scenes" not in job["params"] and job["params"]["settings"]["scenes"] == ["point"]


def test_the_page_draws_the_matrix_and_the_cells_candidates():
    from brdfkit.report.study_pages import PAGES
    row = {"model": "lambert", "params": {}, "error": 0.5, "seconds": 0.002,
           "seconds_spread": 0.0005, "seconds_per_spp": 5e-5, "seconds_per_spp_spread": 1e-6,
           "noise_constant": 0.04, "noise_constant_se": 0.01, "code_path": "lambert",
           "same_as": ["phong-brdf (fitted)"], "exact": False}
    far = {**row, "model": "m<2>", "error": 9.0, "seconds": None, "seconds_spread": None,
           "seconds_per_spp": None, "same_as": []}
    data = {"references": ["r<1>"], "scenes": ["point", "sky"], "tolerance": 2.0,
            "target": 1e-3, "res": 32, "min_seconds": 0.25, "errors": [],
            "files": {"cost_error": "select-cost-error.png"},
            "matrix": [{"reference": "r<1>", "scene": "point", "recommended": row,
                        "candidates": [row, far], "noise_floor": 0.1},
                       {"reference": "r<1>", "scene": "sky", "recommended": None,
                        "candidates": [far], "noise_floor": 0.2}]}
    html = PAGES["select"](data, ".")
    assert "Study: model selection for r&lt;1&gt;" in html and "m&lt;2&gt;" in html
    assert html.count("<details>") == 2 and "none within tolerance" in html
    assert "No candidate is within the tolerance" in html and "not timed" in html
    # 2 ms ± 0.5 ms, to the digits its spread supports (never "2.00 ms")
    assert "2.0 ± 0.5 ms" in html and "2.00" not in html
    assert "same BSDF as: phong-brdf (fitted)" in html
    assert "select-cost-error.png" in html


@pytest.mark.slow
def test_the_figure_holds_every_candidate_in_its_legend_and_is_drawn_once(tmp_path,
                                                                          monkeypatch):
    """The legend of the whole figure is held by an axes, so that the PNG is written from
    one draw (brdfkit.plots.save; a figure legend takes matplotlib's two-draw tight box)."""
    import matplotlib.figure
    from PIL import Image
    from brdfkit import plots
    row = {"model": "lambert", "error": 0.5, "seconds": 0.002}
    scenes = ["point", "studio", "sky", "interreflection", "furnace"]   # the default report's
    data = {"references": ["r"], "scenes": scenes, "tolerance": 2.0, "target": 1e-3,
            "res": 32,
            "matrix": [{"reference": "r", "scene": s, "recommended": row,
                        "candidates": [row, {"model": "m", "error": 9.0, "seconds": None}]}
                       for s in scenes]}
    legends, draws = [], []
    save, draw = plots.save, matplotlib.figure.Figure.draw
    monkeypatch.setattr(plots, "save", lambda fig, path: (
        legends.extend(t.get_text() for ax in fig.axes if ax.get_legend()
                       for t in ax.get_legend().get_texts()), save(fig, path))[1])
    monkeypatch.setattr(matplotlib.figure.Figure, "draw",
                        lambda self, r: (draws.append(1), draw(self, r))[1])
    files = select.figures(data, str(tmp_path))
    assert sorted(legends) == ["lambert", "m"] and len(draws) == 1, draws
    png = np.asarray(Image.open(tmp_path / files["cost_error"]).convert("L"))
    assert (png[-15:] < 128).any()          # the legend's markers and text, under the axes


def test_a_fit_that_did_not_converge_or_sits_at_a_bound_is_never_recommended():
    from brdfkit.studies import select as sel
    from brdfkit.studies.fit_brdf import at_bound

    def row(model, error, seconds, fit=None):
        return {"model": model, "error": error, "seconds": seconds, "seconds_spread": 0.0,
                "fit": fit, "complexity": 1}
    bad = sel.fit_status({"converged": False, "not_converged_reason": "relative loss 0.9"})
    edge = sel.fit_status({"converged": True, "at_bound": ["exponent"]})
    good = sel.fit_status({"converged": True, "at_bound": []})
    assert bad["why"] == "relative loss 0.9" and "exponent" in edge["why"] and good["why"] is None
    rows = [row("phong (fitted)", 0.1, 0.001, bad), row("blinnphong (fitted)", 0.2, 0.002, edge),
            row("ggx-0.1", 0.5, 0.01, None), row("phong-2 (fitted)", 0.3, 0.02, good)]
    assert sel._simplest(rows, 2.0)["model"] == "ggx-0.1"
    assert sel._simplest(rows[:2], 2.0) is None
    # at_bound: in the optimiser's coordinates, relative to the bound
    assert at_bound([np.log(1e5), 0.3], [(0.0, np.log(1e5)), (0.0, 1.0)], ["n", "ks"]) == ["n"]
    assert at_bound([2.0, 0.3], [(0.0, np.log(1e5)), (0.0, 1.0)], ["n", "ks"]) == []


def test_simplest_is_the_lowest_rank_within_tolerance_and_fastest_says_its_speedup():
    def row(model, rank, error, seconds, spread=0.0):
        return {"model": model, "complexity": rank, "error": error, "seconds": seconds,
                "seconds_spread": spread, "fit": None}
    rows = [row("lambert", 0, 1.5, 0.004, 0.001), row("phong (fitted)", 1, 0.5, 0.002),
            row("beckmann-0.1", 2, 0.2, 0.001, 0.0002), row("ggx-0.3", 2, 3.0, 0.0005)]
    simplest = select._simplest(rows, 2.0)
    assert simplest["model"] == "lambert"                 # slower, but the simplest
    fastest = select.fastest_row(rows, 2.0, simplest)
    assert fastest["model"] == "beckmann-0.1"             # ggx-0.3 is beyond tolerance
    assert fastest["speedup_over_simplest"] == pytest.approx(4.0)
    assert fastest["speedup_spread"] == pytest.approx(4.0 * np.hypot(0.25, 0.2))
    assert select._simplest(rows, 0.1) is None and select.fastest_row(rows, 0.1, None) is None
    # below the noise target one spp is enough: the cost's spread is the timing's alone
    cheap = {"noise_constant": 1e-5, "noise_constant_se": 1e-5, "noise_relmse": 1e-7}
    select.fill_cost(cheap, {"seconds_per_spp": 2e-6, "spread": 2e-7, "spp": 64}, 1e-3)
    assert cheap["seconds"] == pytest.approx(2e-6)
    assert cheap["seconds_spread"] == pytest.approx(2e-7)
    # faster than the simplest only within the ratio's error bar: no claim, the simplest
    tied = [row("lambert", 0, 1.5, 0.004, 0.001), row("phong (fitted)", 1, 0.5, 0.0035)]
    fast = select.fastest_row(tied, 2.0, tied[0])
    assert fast["model"] == "lambert" and fast["speedup_over_simplest"] == 1.0
    assert fast["faster_within_noise"] == "phong (fitted)"
    # the simplest being the fastest: one measurement, a speed-up of exactly 1
    alone = select.fastest_row(rows[:1], 2.0, rows[0])
    assert alone["speedup_over_simplest"] == 1.0 and alone["speedup_spread"] == 0.0
    assert [m.complexity for m in map(__import__("brdfkit.models", fromlist=["get"]).get,
                                      ("lambert", "orennayar", "phong", "roughconductor"))] \
        == [0, 1, 1, 2]


@pytest.mark.slow
@pytest.mark.parametrize("metal", ['{"type": "roughconductor", "distribution": "ggx", '
                                   '"alpha": 0.08, "material": "none"}', "gold-ggx-0.2"])
def test_the_furnace_gives_lambert_as_the_simplest_and_says_it_ranks_albedo_only(metal):
    d = select.run(select.Config(references=(resolve(metal),), scenes=("furnace",),
                                 tolerance=2.0, res=24, reference_spp=128, min_seconds=0.05,
                                 presets=False))
    cell = d["matrix"][0]
    assert cell["albedo_only"] is True
    assert cell["simplest"]["model"] == "lambert" == cell["recommended"]["model"]
