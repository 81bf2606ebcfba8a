"""Studies: the theory their results must reproduce, their CLI and JSON, and reports."""

import json
import os

import numpy as np
import pytest

import brdfkit
from brdfkit import models
from brdfkit.cli import main
from brdfkit.materials import resolve
from brdfkit.studies import convergence, fit, select, stability

SHARP = {"type": "phong", "exponent": 1000, "diffuse_reflectance": 0.1,
         "specular_reflectance": 0.8}


# The convergence study's own tests are in tests/test_convergence.py.


@pytest.mark.slow
def test_fitted_exponent_falls_as_roughness_grows():
    refs = [resolve({"type": "roughconductor", "distribution": "ggx", "alpha": a,
                     "material": "none"}) for a in (0.05, 0.1, 0.2, 0.4)]
    fits = fit.run(fit.Config(references=tuple(refs)))["fits"]
    n = [f["params"]["exponent"] for f in fits]
    assert all(a > b for a, b in zip(n, n[1:])), n
    # and follows the mirror-lobe correspondence n = (alpha^-2 - 1)/2 within a factor 2
    for f in fits:
        assert 0.5 < f["params"]["exponent"] / f["walter_mirror_exponent"] < 2
    # the residual grows toward grazing, where the microfacet lobe leaves the mirror
    for f in fits:
        r = f["residual"]["relative_l2"]
        assert r[-1] > 2 * min(r)


@pytest.mark.slow
def test_stability_marks_the_lighting_form_at_grazing_and_not_a_correct_sharp_lobe():
    d = stability.run(stability.Config(models=("phong lighting / lobe",
                                               "phong normalized / lobe"),
                                       exponents=(1, 1e3, 1e5), angles=(0.0, 60.0, 89.9)))
    state = {(p["model"], p["value"], p["theta_deg"]): p["state"] for p in d["points"]}
    assert state[("phong lighting / lobe", 1.0, 89.9)] == "energy"
    assert state[("phong lighting / lobe", 1.0, 0.0)] == "ok"
    assert all(s == "ok" for (m, _, _), s in state.items() if m == "phong normalized / lobe")


def test_stability_marks_variance_blow_up_of_uniform_sampling():
    d = stability.run(stability.Config(models=("phong normalized / uniform",),
                                       exponents=(1, 1e4), angles=(0.0,)))
    state = {p["value"]: p["state"] for p in d["points"]}
    assert state[1.0] == "ok" and state[1e4] == "variance"
    # the exact relative standard error at 4096 samples, from the second moment:
    # uniform sampling of f = kd/pi + ks (n+2)/(2 pi) cos^n at normal incidence has
    # E[w^2] = 2 pi integral f^2 cos^2 = kd^2 4/3 + 2 kd ks (n+2)/(n+3) 2 + ks^2 (n+2)^2/(2n+3)
    kd, ks = 0.5, 0.2                               # phong's defaults
    for p in d["points"]:
        n = p["value"]
        m2 = kd ** 2 * 4 / 3 + 4 * kd * ks * (n + 2) / (n + 3) + ks ** 2 * (n + 2) ** 2 / (2 * n + 3)
        exact = np.sqrt((m2 / (kd + ks) ** 2 - 1) / 4096)
        assert p["relative_stderr_exact"] == pytest.approx(exact, rel=0.02)


def test_a_stability_part_leaves_its_variant_set_and_the_sweep_restores_the_callers(llvm_rgb):
    """Parts of one variant run one after another without switching back (a switch
    re-imports Mitsuba's Python integrators); run() leaves the caller's variant."""
    import mitsuba as mi
    cfg = stability.Config(models=("phong normalized / uniform",), exponents=(1, 10),
                           angles=(0.0, 30.0), plugin_variants=("llvm_ad_spectral",))
    spectral = [p for p in stability.parts(cfg) if p["variant"] == "llvm_ad_spectral"]
    assert len(spectral) == 1 and mi.variant() == "llvm_ad_rgb"
    part = stability.run_part(cfg, spectral[0])
    assert mi.variant() == "llvm_ad_spectral" and part["points"]
    brdfkit.set_variant("llvm_ad_rgb")
    d = stability.run(cfg)
    assert mi.variant() == "llvm_ad_rgb"
    assert {p["variant"] for p in d["points"]} == {"llvm_ad_rgb", "llvm_ad_spectral"}
    again = [p for p in d["points"] if p["variant"] == "llvm_ad_spectral"]
    assert again == part["points"]            # the same part, whichever process ran it


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_stability_never_calls_cosine_or_uniform_sampling_of_a_sharp_lobe_ok(seed):
    """n >= 1e5 below 89 degrees: the sampler misses the lobe (bias) or hits it
    rarely with huge weights (variance), whatever its luck."""
    d = stability.run(stability.Config(
        models=("phong normalized / cosine", "phong normalized / uniform"), exponents=(1e5,),
        angles=(0.0, 30.0, 60.0, 75.0, 85.0), seed=seed))
    states = [p["state"] for p in d["points"]]
    assert "ok" not in states and set(states) <= {"bias", "variance"}


def run_cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr()


@pytest.mark.slow
def test_cli_study_json_shapes(tmp_path, capsys):
    j = tmp_path / "c.json"
    code, _ = run_cli(["study", "convergence", "--scene", "studio", "--res", "16",
                       "--reference-spp", "256", "--strategies", "lobe", "uniform",
                       "--min-seconds", "0.05", "--out", str(tmp_path / "c"), "--json", str(j), "phong-normalized"],
                      capsys)
    assert code == 0
    s = json.loads(j.read_text())["series"][0]
    assert set(s) >= {"material", "strategy", "spp", "seconds", "relmse", "seconds_per_spp",
                      "time_to_error", "noise_constant", "target"}
    assert os.path.exists(tmp_path / "c" / "convergence-error-time.png")
    j = tmp_path / "f.json"
    code, _ = run_cli(["study", "fit", "--max-theta", "45", "--json", str(j), "--out",
                       str(tmp_path / "f"), "ggx-0.3"], capsys)
    f = json.loads(j.read_text())["fits"][0]
    assert code == 0 and set(f) >= {"reference", "reference_alpha", "params", "error"}
    assert set(f["params"]) == {"exponent", "specular_reflectance", "diffuse_reflectance"}


@pytest.mark.parametrize("args, needle", [
    (["study", "convergence", "--scene", "moon", "lambert"], "--scene"),
    (["study", "convergence", "--scene", "point", "lambert", "--strategies", "magic"],
     "--strategies"),
    (["study", "fit", "--max-theta", "90", "ggx-0.1"], "--max-theta"),
    (["study", "dance"], "invalid choice"),
])
def test_cli_study_bad_input_exits_2(args, needle, capsys):
    code, cap = run_cli(args, capsys)
    assert code == 2 and needle in cap.err and "Traceback" not in cap.err


@pytest.mark.slow
def test_a_report_renders_its_studies(tmp_path):
    from brdfkit.report import load_spec, run_report
    spec = tmp_path / "s.toml"
    spec.write_text('name = "st"\nmaterials = ["lambert", "ggx-0.3"]\nscenes = ["point"]\n'
                    'checks = ["finite"]\nstudies = ["fit", "convergence"]\n'
                    '[render]\nspp = 4\nres = 16\nreference_spp = 16\n')
    out = str(tmp_path / "out")
    doc = run_report(load_spec(str(spec)), out=out, workers=1, progress=False)
    assert not doc["failures"], doc["failures"]
    assert doc["studies"]["fit"]["fits"][0]["reference"] == "ggx-0.3"
    html = open(os.path.join(out, "index.html")).read()
    assert "Study: phong fitted" in html and "Study: convergence" in html
    for rel in doc["studies"]["fit"]["files"].values():
        assert os.path.exists(os.path.join(out, rel))


# -- the studies' interface: typed configs, report settings, no import cycle ------------------

@pytest.mark.parametrize("make, prefix, name", [
    (lambda: convergence.Config(materials=(resolve("lambert"),), res=2), "--", "--res"),
    (lambda: convergence.Config(materials=(resolve("lambert"),), reference_spp=0), "--",
     "--reference-spp"),
    (lambda: convergence.Config(materials=(resolve("lambert"),), strategies=("magic",)),
     "studies.convergence", "studies.convergence.strategies"),
    (lambda: convergence.Config(materials=(resolve("ggx-0.1"),), strategies=("lobe",)), "--",
     "--strategies"),
    (lambda: convergence.Config(scene="moon", materials=(resolve("lambert"),)), "--",
     "--scene"),
    (lambda: convergence.Config(), None, "materials"),
    (lambda: fit.Config(references=(resolve("ggx-0.1"),), max_theta=90), "--", "--max-theta"),
    (lambda: fit.Config(), "studies.fit", "studies.fit.references"),
    (lambda: stability.Config(models=("nope",)), None, "models"),
    (lambda: stability.Config(angles=(0.0, 90.0)), "studies.stability",
     "studies.stability.angles"),
    (lambda: stability.Config(variants=("scalar_rgb",)), "--", "--variants"),
    (lambda: stability.Config(significance=1.5), None, "significance"),
])
def test_config_check_errors_name_the_parameter(make, prefix, name):
    from brdfkit.errors import ParameterError
    with pytest.raises(ParameterError) as info:
        make().check(prefix)
    assert info.value.name == name
    assert str(info.value).startswith(f"{name}=") and "\n" not in str(info.value)


def test_default_configs_check():
    for c in (convergence.Config(materials=(resolve("lambert"),)), stability.Config(),
              fit.Config(references=(resolve("ggx-0.1"),)),
              select.Config(references=(resolve("diffuse"),))):
        assert c.check() is c


def test_an_empty_settings_table_is_the_reports_defaults():
    mats = [resolve(m) for m in ("lambert", "phong-brdf", "ggx-0.3", "diffuse", "ggx-0.1")]
    c = convergence.Config.from_settings({}, mats, 3)
    assert (c.scene, c.spp, c.res, c.reference_spp, c.seed, c.target, c.repeats,
            c.references) == ("studio", (8, 16, 32, 64, 128), 64, 3072, 3, 1e-3, 3, {})
    assert c.materials == tuple(mats)
    assert [c.wanted(m) for m in mats] == [("lobe",), ("lobe", "uniform"), ("mis",),
                                          ("mis",), ("mis",)]
    s = stability.Config.from_settings({}, mats, 3)
    assert s == stability.Config(plugin_variants=("llvm_ad_spectral",), seed=3)
    f = fit.Config.from_settings({}, mats, 3)
    assert [r.name for r in f.references] == ["ggx-0.3", "ggx-0.1"]
    assert (f.max_theta, f.fit_kd, f.model, f.seed) == (60.0, False, "phong", 3)
    f = fit.Config.from_settings({}, [resolve("lambert")], 0)        # no microfacet: catalog's
    from brdfkit import models
    from brdfkit.materials import CATALOG
    assert [r.name for r in f.references] == [n for n, (spec, _) in CATALOG.items()
                                              if models.is_microfacet(spec)]
    assert {r.spec["type"] for r in f.references} == {"roughconductor", "cooktorrance"}


def test_settings_are_converted_to_the_fields_types():
    mats = [resolve("lambert")]
    c = select.Config.from_settings({"references": ["ggx-0.1"], "tolerance": 3, "res": 8},
                                    mats, 0)
    assert c.references[0].name == "ggx-0.1" and c.tolerance == 3.0 and c.res == 8
    c = convergence.Config.from_settings({"strategies": {"lambert": ["mis"]}, "spp": [2, 4]},
                                         mats, 0)
    assert c.wanted(mats[0]) == ("mis",) and c.spp == (2, 4)
    c = fit.Config.from_settings({"references": ["ggx-0.1", {"name": "mine", "bsdf": {
        "type": "roughconductor", "alpha": 0.2}}]}, mats, 0)
    assert [r.name for r in c.references] == ["ggx-0.1", "mine"]
    assert c.portable_settings({"references": []})["references"][1] == {
        "name": "mine", "bsdf": {"type": "roughconductor", "alpha": 0.2}}


def spec_file(tmp_path, studies):
    path = tmp_path / "s.toml"
    path.write_text('name = "st"\nmaterials = ["lambert", "ggx-0.3"]\nscenes = ["point"]\n'
                    f'checks = ["finite"]\n{studies}\n')
    return str(path)


@pytest.mark.parametrize("studies, name, needle", [
    ("[studies.select]\ntolerance = -1", "studies.select.tolerance", "> 0"),
    ("[studies.select]\ntolerence = 2.0", "studies.select.tolerence",
     "one of the keys references, scenes, tolerance"),
    ('[studies.convergence]\nres = "big"', "studies.convergence.res", "an integer"),
    ('[studies.convergence]\nstrategies = ["lobe"]', "studies.convergence.strategies",
     "ggx-0.3"),
    ('[studies.fit]\nreferences = ["no-such-thing"]', "studies.fit.references",
     "catalog name"),
    ("[studies.dance]", "studies", "names from convergence, stability, fit, select"),
    ('studies = ["dance"]', "studies", "names from convergence"),
    ("studies = 3", "studies", "a list of study names"),
])
def test_bad_study_settings_are_one_line_spec_errors(tmp_path, studies, name, needle):
    from brdfkit.errors import ParameterError
    from brdfkit.report import load_spec
    with pytest.raises(ParameterError) as info:
        load_spec(spec_file(tmp_path, studies))
    assert info.value.name == name and needle in str(info.value)
    assert "\n" not in str(info.value)


def test_study_lists_and_tables_normalise_to_settings(tmp_path):
    from brdfkit.report import load_spec
    spec = load_spec(spec_file(tmp_path, 'studies = ["fit", "select"]'))
    assert spec["studies"] == {"fit": {}, "select": {}}
    spec = load_spec(spec_file(tmp_path, '[studies.stability]\n[studies.select]\n'
                                         'references = ["diffuse"]\ntolerance = 3.0'))
    assert spec["studies"] == {"stability": {}, "select": {
        "references": [{"name": "diffuse", "bsdf": resolve("diffuse").spec}], "tolerance": 3.0}}
    assert list(load_spec()["studies"]) == ["convergence", "stability", "fit", "select"]


def test_a_changed_study_setting_changes_only_the_study_jobs_hash(tmp_path):
    from brdfkit.report import jobs, load_spec
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = jobs.plan(load_spec(spec_file(tmp_path / "a", "[studies.select]\ntolerance = 2.0")))
    b = jobs.plan(load_spec(spec_file(tmp_path / "b", "[studies.select]\ntolerance = 3.0")))
    study = [(x["hash"], y["hash"]) for x, y in zip(a, b) if x["kind"] == "study"]
    assert len(study) == 1 and study[0][0] != study[0][1]
    assert [x["hash"] for x in a if x["kind"] != "study"] == \
        [y["hash"] for y in b if y["kind"] != "study"]
    assert next(x for x in b if x["kind"] == "study")["params"]["settings"] == {"tolerance": 3.0}


def test_an_edited_scene_file_changes_the_hash_of_the_study_that_renders_it(tmp_path):
    """A study's job carries the text of the scenes its configuration renders (defaults
    included: select runs the report's scenes), as a render job does."""
    import shutil
    from brdfkit import scenes
    from brdfkit.report import jobs, load_spec
    mine = tmp_path / "mine.xml"
    shutil.copy(scenes.path_of("point"), mine)
    path = tmp_path / "s.toml"
    path.write_text(f'materials = ["ggx-0.1"]\nscenes = ["{mine}"]\nchecks = []\n'
                    f'[studies.select]\ntolerance = 2.0\n')

    def study_hash():
        return next(j["hash"] for j in jobs.plan(load_spec(str(path))) if j["kind"] == "study")

    before = study_hash()
    mine.write_text(mine.read_text().replace('<float name="fov" value="30"/>',
                                             '<float name="fov" value="31"/>'))
    assert '"31"' in mine.read_text()
    assert study_hash() != before


def test_fit_passes_its_model_to_fit_one_and_a_bad_model_is_bad_input(monkeypatch):
    from brdfkit.errors import ParameterError
    seen = []

    def fake(reference, max_theta, fit_kd, seed=0, model="phong"):
        seen.append(model)
        if model == "nope":
            raise ParameterError("model", model, "a registered model")
        return {"reference": reference.name, "converged": True}

    monkeypatch.setattr(fit, "fit_one", fake)
    data = fit.run(fit.Config(references=(resolve("ggx-0.1"),), model="blinnphong"))
    assert seen == ["blinnphong"] and data["fits"][0]["reference"] == "ggx-0.1"
    with pytest.raises(ParameterError, match="model.*a fit description: lambert, orennayar"):
        fit.run(fit.Config(references=(resolve("ggx-0.1"),), model="nope"))
    assert seen == ["blinnphong"]           # refused by the config, before any fit


def test_cli_study_fit_builds_its_config_with_model(monkeypatch, tmp_path, capsys):
    got = []

    def fake_run(config):
        got.append(config)
        return {"fits": [], "max_theta": config.max_theta, "fit_kd": config.fit_kd,
                "failures": [], "errors": []}

    monkeypatch.setattr(fit, "run", fake_run)
    monkeypatch.setattr(fit, "figures", lambda data, out: {})
    code, _ = run_cli(["study", "fit", "--model", "blinnphong", "--max-theta", "45", "--fit-kd",
                       "--seed", "4", "--out", str(tmp_path / "f"), "ggx-0.1"], capsys)
    assert code == 0
    (c,) = got
    assert (c.model, c.max_theta, c.fit_kd, c.seed) == ("blinnphong", 45.0, True, 4)
    assert [r.name for r in c.references] == ["ggx-0.1"]
    code, _ = run_cli(["study", "fit", "--out", str(tmp_path / "f"), "ggx-0.1"], capsys)
    assert got[-1].model == "phong"


@pytest.mark.slow
def test_studies_do_not_import_the_report():
    import subprocess
    import sys
    code = ("import sys\nimport brdfkit.studies as s\nfor n in s.NAMES:\n    s.module(n)\n"
            "import brdfkit.studies.base\n"
            "bad = [m for m in sys.modules if m.startswith('brdfkit.report')]\n"
            "assert not bad, bad\nprint('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_no_study_module_imports_the_report():
    import ast

    import brdfkit.studies
    folder = os.path.dirname(brdfkit.studies.__file__)
    offenders = []
    for name in sorted(os.listdir(folder)):
        if not name.endswith(".py"):
            continue
        tree = ast.parse(open(os.path.join(folder, name), encoding="utf-8").read())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                mod = "." * node.level + (node.module or "")
                names = [mod] + [f"{mod}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            if any(n.startswith(("brdfkit.report", "..report", "...report")) or
                   n in ("...report", "..report") or (n.startswith("..") and
                                                      n.lstrip(".").startswith("report"))
                   for n in names):
                offenders.append(f"{name}:{node.lineno}")
    assert offenders == []


def test_the_report_has_a_page_for_every_study():
    from brdfkit.report.study_pages import PAGES
    from brdfkit.studies import MODULES, NAMES
    assert set(PAGES) == set(NAMES) == set(MODULES)
    for name, mod in MODULES.items():
        assert callable(mod.run) and callable(mod.figures) and callable(mod.summary)
        assert not hasattr(mod, "report") and not hasattr(mod, "html")
    html = PAGES["select"]({"recommended": None, "candidates": [], "reference": "r<1>",
                            "scene": "point", "tolerance": 2.0, "spp": 64}, ".")
    assert "Study: model selection for r&lt;1&gt;" in html and "No candidate" in html


def test_convergence_default_strategies_follow_the_tables_materials():
    c = convergence.Config.from_settings({"materials": ["ggx-0.1", "phong-brdf"]},
                                         [resolve("lambert")], 0)
    assert [c.wanted(m) for m in c.materials] == [("mis",), ("lobe", "uniform")]


def test_stability_heat_map_axes_are_the_points_own():
    """A sub-grid sweep (the spectral pass: every other value and angle) is drawn on
    its own axes, not on the full grid's with unmeasured cells shown as "ok"."""
    pts = [{"value": v, "theta_deg": a, "state": "variance" if v > 100 else "ok"}
           for v in (1.0, 150.0) for a in (0.0, 85.0)]
    values, angles, grid = stability.state_grid(pts)
    assert values == [1.0, 150.0] and angles == [0.0, 85.0]
    assert grid.tolist() == [[0, STATES_VARIANCE], [0, STATES_VARIANCE]]
    _, _, sparse = stability.state_grid(pts[:3])
    assert np.isnan(sparse[1, 1]) and sparse[0, 1] == STATES_VARIANCE


STATES_VARIANCE = stability.STATES.index("variance")


@pytest.mark.slow
def test_an_image_fit_never_loses_to_its_brdf_space_start():
    """Over two seeds and two scenes, the image-space fit's image error is at most the
    BRDF-space fit's (the start is kept where the image fit cannot lower it), and a gain
    comes with its standard error and a significance flag."""
    from brdfkit.materials import resolve
    from brdfkit.studies import fit
    for seed in (0, 1):
        d = fit.run(fit.Config(references=(resolve("beckmann-0.1"),), space="both",
                               scene=("sky", "furnace"), res=16, spp=8, iterations=6,
                               reference_spp=64, seed=seed))
        assert len(d["disagreements"]) == 2, d["errors"]
        for dis in d["disagreements"]:
            assert dis["image_image_error"] <= dis["brdf_image_error"] + 1e-12, dis
            assert dis["image_error_gain"] >= 0 and dis["image_error_gain_stderr"] >= 0
            assert dis["significant"] == (dis["image_error_gain"]
                                          > 2 * dis["image_error_gain_stderr"])


def test_stability_sweeps_every_registered_axis_with_each_models_own_values():
    """Every registry sweep is a stability model (Oren-Nayar's sigma too), its values are
    its own model's, and ``exponents`` overrides the exponent axes only."""
    on, ph = "orennayar fujii / cosine", "phong normalized / lobe"
    assert stability.MODELS[on][0] == "sigma"
    assert set(stability.MODELS) == set(models.sweeps())
    parts = stability.parts(stability.Config(models=(on, ph), exponents=(1.0, 10.0)))
    values = {p["model"]: p["values"] for p in parts}
    assert values[ph] == [1.0, 10.0]
    assert values[on] == [float(v) for v in models.get("orennayar").parameter("sigma").sweep]


@pytest.mark.slow
def test_stability_of_oren_nayar_over_sigma_is_ok_everywhere():
    """Fujii's Oren-Nayar with cosine sampling: no state but ok over its sigma range
    (its albedo is at most rho, its sampler the cosine warp: nothing to go wrong)."""
    d = stability.run(stability.Config(models=("orennayar fujii / cosine",),
                                       angles=(0.0, 60.0, 89.0)))
    assert len(d["points"]) == 3 * len(models.get("orennayar").parameter("sigma").sweep)
    assert {p["state"] for p in d["points"]} == {"ok"}


def test_a_fit_record_keeps_its_fitted_values_under_params_only(tmp_path):
    """A model's parameter can share a name with a record key (a Ward or microfacet
    model's ``alpha``): the fitted values live under ``params`` only, the reference's
    roughness under ``reference_alpha``; the figure plots each fitted parameter."""
    from brdfkit.studies.fit_brdf import fit_one
    rec = fit_one(resolve("ggx-0.1"), model="phong", fit_kd=True)
    assert rec["reference_alpha"] == 0.1 and "alpha" not in rec
    assert set(rec["params"]) == {"exponent", "specular_reflectance", "diffuse_reflectance"}
    assert not set(rec["params"]) & set(rec)
    data = {"fits": [rec], "max_theta": 60.0, "references": ["ggx-0.1"]}
    data["renders"] = fit.renders(data, scene="point", spp=2, res=8)
    files = fit.figures(data, str(tmp_path))
    assert os.path.getsize(tmp_path / files["params_alpha"]) > 1000


def test_the_fit_figures_are_drawn_from_the_data_alone(tmp_path, monkeypatch):
    """Computing is split from drawing: ``run`` keeps the renders in its data (PNG text),
    ``figures`` draws from that data with rendering switched off, and the panel shows
    what was rendered."""
    import json

    import brdfkit.render
    from brdfkit import plots
    d = fit.run(fit.Config(references=(resolve("ggx-0.3"),), scene=("point",), res=8,
                           reference_spp=4))
    d = json.loads(json.dumps(d))                  # as results.json keeps it
    assert [r["label"] for r in d["renders"]["panel"]] == ["ggx-0.3", "phong fit to ggx-0.3"]
    first = plots.from_png_text(d["renders"]["panel"][0]["png"])
    assert first.shape == (96, 96, 3) and first.max() > 100       # the lit sphere

    def no_render(*a, **k):
        raise AssertionError("figures rendered")
    monkeypatch.setattr(brdfkit.render, "render", no_render)
    files = fit.figures(d, str(tmp_path))
    assert os.path.getsize(tmp_path / files["renders"]) > 1000


def test_fit_image_errors_are_given_with_the_noise_removed_too():
    """Every fit with an image error keeps the raw value and its noise floor and adds the
    noise-free one, sqrt(raw^2 - floor^2): the floor is the reference against a second
    render of itself at the same spp, the noise of both images."""
    from brdfkit.metrics import delta_e_without_noise
    d = fit.run(fit.Config(references=(resolve("ggx-0.3"),), scene=("point",), res=16,
                           reference_spp=32))
    (f,) = [f for f in d["fits"] if f.get("scene")]
    assert f["image_error_floor"] > 0
    assert f["image_error_noise_free"] == pytest.approx(
        delta_e_without_noise(f["image_error"], f["image_error_floor"]))
    assert f["image_error_noise_free"] < f["image_error"]


def test_an_optimiser_failure_is_said_in_words():
    """SciPy 1.17's L-BFGS-B reports a failed line search as "ABNORMAL: " alone: the
    reason says what happened, never an empty message in parentheses."""
    from types import SimpleNamespace
    from brdfkit.studies.fit_brdf import not_converged_reason
    res = SimpleNamespace(fun=0.1, x=np.array([0.5]), nit=4, success=False,
                          message="ABNORMAL: ")
    why = not_converged_reason(res, np.array([0.2]), 1.0)
    assert "line search" in why and "ABNORMAL" not in why and ": )" not in why
    res.message = "STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT"
    assert "TOTAL NO. OF ITERATIONS" in not_converged_reason(res, np.array([0.2]), 1.0)
    res.success = True
    assert not_converged_reason(res, np.array([0.2]), 1.0) is None
