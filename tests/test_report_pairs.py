"""Report pairs: ``[pairs]`` fits each model to each reference and compares them;
``[references]`` compares a material with a reference declared for it."""

import csv
import json
import os

import pytest

from brdfkit.errors import ParameterError
from brdfkit.materials import resolve
from brdfkit.report import load_spec, run_report
from brdfkit.report import jobs as report_jobs
from brdfkit.report import spec as report_spec
from brdfkit.report.html import write_html
from brdfkit.report.spec import check_spec, reference_of

SHIPPED_DEFAULTS = report_spec._defaults
BASE = {"materials": ["lambert", "diffuse", "phong-normalized"], "scenes": ["point"],
        "checks": ["finite"], "studies": []}


@pytest.fixture(autouse=True)
def no_default_pairs(monkeypatch):
    """These tests state every comparison they expect: the shipped defaults' tables are
    left out, and ``[render] reference`` is ggx-0.1 (one test puts a table of its own
    in; the ``[pairs]`` tests give their own)."""
    def defaults():
        d = SHIPPED_DEFAULTS()
        d.pop("references", None)
        d["render"]["reference"] = "ggx-0.1"
        d["pairs"]["models"] = []
        return d
    monkeypatch.setattr(report_spec, "_defaults", defaults)


def spec_with(**kw):
    return check_spec({**BASE, **kw})


def names(spec):
    """{material: name of the material it is compared with, or None}."""
    return {m.name: (lambda r: r and r.name)(reference_of(spec, m)) for m in spec["materials"]}


# -- the spec ----------------------------------------------------------------------------

@pytest.mark.parametrize("table, key", [
    ({"nope": "ggx-0.1"}, r"references\.nope"),
    ({"lambert": 3}, r"references\.lambert"),
    ({"lambert": ["ggx-0.1"]}, r"references\.lambert"),
    ({"lambert": "no-such-material"}, r"references\.lambert"),
])
def test_bad_references_name_the_key(table, key):
    with pytest.raises(ParameterError, match=key):
        spec_with(references=table)


def test_an_unknown_key_lists_the_spec_materials():
    with pytest.raises(ParameterError) as exc:
        spec_with(references={"nope": "ggx-0.1"})
    assert exc.value.name == "references.nope"
    assert "keyed by one of the spec's material names: diffuse, lambert, phong-normalized" \
        in str(exc.value)
    assert "\n" not in str(exc.value)


def test_references_must_be_a_table():
    with pytest.raises(ParameterError, match="references"):
        spec_with(references="ggx-0.1")


def test_the_table_overrides_render_reference_and_empty_means_none():
    spec = spec_with(references={"lambert": "beckmann-0.1", "diffuse": ""})
    assert names(spec) == {"lambert": "beckmann-0.1", "diffuse": None,
                           "phong-normalized": "ggx-0.1"}
    none = spec_with(render={"reference": ""}, references={"lambert": "ggx-0.3"})
    assert names(none) == {"lambert": "ggx-0.3", "diffuse": None, "phong-normalized": None}


def test_a_reference_naming_a_spec_material_is_that_material():
    grey = {"name": "grey", "bsdf": {"type": "diffuse", "reflectance": 0.5}}
    spec = check_spec({**BASE, "materials": ["lambert", grey],
                       "references": {"lambert": "grey"}, "render": {"reference": "grey"}})
    g = spec["materials"][1]
    assert spec["references"]["lambert"] is g
    assert reference_of(spec, g) is None                  # its own reference: not compared
    assert spec["render"]["reference"] is g


def test_a_material_that_is_its_own_reference_is_not_compared():
    spec = check_spec({**BASE, "materials": ["ggx-0.1", "lambert"]})   # reference ggx-0.1
    assert names(spec) == {"ggx-0.1": None, "lambert": "ggx-0.1"}


def test_the_default_spec_fits_empirical_models_to_physical_references(monkeypatch):
    """The shipped spec compares no preset with anything (like with like): its pairs are
    Lambert, Phong, Blinn-Phong and Ngan et al.'s Ward, Ashikhmin-Shirley and
    Cook-Torrance fitted to Oren-Nayar, grey GGX and Beckmann, and gold, each rendered in
    every scene against the reference's converged render."""
    monkeypatch.setattr(report_spec, "_defaults", SHIPPED_DEFAULTS)
    spec = load_spec()
    assert all(v is None for v in names(spec).values())
    assert spec["pairs"]["models"] == ["lambert", "phong", "blinnphong", "ward",
                                       "ashikhminshirley", "cooktorrance"]
    refs = [m.name for m in spec["pairs"]["references"]]
    assert refs == ["orennayar-0.3", "ggx-0.1", "beckmann-0.3", "gold-ggx-0.2"]
    job_list = report_jobs.plan(spec)
    fits = by_kind(job_list, "fit")
    assert len(fits) == 24 and len(by_kind(job_list, "pair")) == 24 * len(spec["scenes"])
    assert len(by_kind(job_list, "reference")) == 4 * len(spec["scenes"])
    assert all(j["deps"] == [] for j in by_kind(job_list, "render"))


@pytest.mark.parametrize("pairs, key", [
    ({"models": ["ggx"]}, r"pairs\.models"),
    ({"models": "phong"}, r"pairs\.models"),
    ({"references": ["no-such-material"]}, r"pairs\.references"),
    ({"references": "ggx-0.1"}, r"pairs\.references"),
    ({"fit_kd": "yes"}, r"pairs\.fit_kd"),
    ({"max_theta": 90}, r"pairs\.max_theta"),
    ({"nope": 1}, r"pairs\.nope"),
])
def test_bad_pairs_name_the_key(pairs, key):
    with pytest.raises(ParameterError, match=key):
        spec_with(pairs={"models": ["phong"], "references": ["ggx-0.1"], **pairs})


def test_pair_jobs_depend_on_their_reference_and_their_fit():
    spec = spec_with(scenes=["point", "furnace"],
                     pairs={"models": ["lambert", "phong"], "references": ["ggx-0.3"]})
    job_list = report_jobs.plan(spec)
    fits = {j["params"]["model"]: j["hash"] for j in by_kind(job_list, "fit")}
    refs = {(j["params"]["material"]["name"], j["params"]["scene"]["scene"]): j["hash"]
            for j in by_kind(job_list, "reference")}
    pairs = by_kind(job_list, "pair")
    assert sorted(j["label"] for j in pairs) == [
        "lambert fitted to ggx-0.3 in furnace", "lambert fitted to ggx-0.3 in point",
        "phong fitted to ggx-0.3 in furnace", "phong fitted to ggx-0.3 in point"]
    for j in pairs:
        assert j["deps"] == [refs["ggx-0.3", j["params"]["scene"]["scene"]],
                             fits[j["params"]["model"]]]
    # the reference a declared comparison also uses is rendered once per scene
    spec = spec_with(pairs={"models": ["phong"], "references": ["ggx-0.1"]})
    assert [j["label"] for j in by_kind(report_jobs.plan(spec), "reference")] == \
        ["reference ggx-0.1 in point"]


def test_the_user_table_adds_to_and_overrides_the_defaults(monkeypatch):
    defaults = report_spec._defaults()
    defaults["references"] = {"lambert": "diffuse", "phong-normalized": "ggx-0.1",
                              "beckmann-0.3": "ggx-0.3"}     # not in the spec: ignored
    monkeypatch.setattr(report_spec, "_defaults", lambda: defaults)
    spec = spec_with(references={"phong-normalized": "beckmann-0.1"})
    assert names(spec) == {"lambert": "diffuse", "diffuse": "ggx-0.1",
                           "phong-normalized": "beckmann-0.1"}
    spec = spec_with(references={"lambert": ""})
    assert names(spec)["lambert"] is None


def test_a_reference_file_is_relative_to_the_spec(tmp_path):
    (tmp_path / "m.xml").write_text('<bsdf type="roughconductor" id="metal">'
                                    '<float name="alpha" value="0.2"/></bsdf>')
    (tmp_path / "s.toml").write_text(
        'materials = ["lambert"]\nscenes = ["point"]\nchecks = []\nstudies = []\n'
        '[references]\n"lambert" = "m.xml#metal"\n')
    spec = load_spec(str(tmp_path / "s.toml"))
    assert "roughconductor" in json.dumps(spec["references"]["lambert"].spec)


# -- the job graph ---------------------------------------------------------------------

def by_kind(job_list, kind):
    return [j for j in job_list if j["kind"] == kind]


def test_one_reference_job_per_distinct_reference_and_scene():
    ggx3 = json.dumps(resolve("ggx-0.3").spec)          # the same BSDF, another name
    spec = check_spec({**BASE, "scenes": ["point", "furnace"],
                       "references": {"lambert": "ggx-0.3", "phong-normalized": ggx3}})
    job_list = report_jobs.plan(spec)
    refs = by_kind(job_list, "reference")
    assert sorted(j["label"] for j in refs) == [
        "reference ggx-0.1 in furnace", "reference ggx-0.1 in point",
        "reference ggx-0.3 in furnace", "reference ggx-0.3 in point"]
    ref_of = {(j["params"]["material"]["name"], j["params"]["scene"]["scene"]): j["hash"]
              for j in refs}
    for job in by_kind(job_list, "render"):
        name, scene = job["params"]["material"]["name"], job["params"]["scene"]["scene"]
        want = "ggx-0.1" if name == "diffuse" else "ggx-0.3"
        assert job["deps"] == [ref_of[want, scene]], job["label"]


def test_no_reference_means_no_dependency():
    spec = check_spec({**BASE, "materials": ["ggx-0.1", "lambert"],
                       "references": {"lambert": ""}})
    job_list = report_jobs.plan(spec)
    assert by_kind(job_list, "reference") == []
    assert all(j["deps"] == [] for j in by_kind(job_list, "render"))


def test_a_changed_reference_changes_only_what_depends_on_it():
    before = report_jobs.plan(spec_with(references={"lambert": "ggx-0.3"}))
    after = report_jobs.plan(spec_with(references={"lambert": "beckmann-0.3"}))
    old, new = {j["hash"] for j in before}, {j["hash"] for j in after}
    assert {j["label"] for j in before if j["hash"] not in new} == \
        {"reference ggx-0.3 in point", "lambert in point"}
    assert {j["label"] for j in after if j["hash"] not in old} == \
        {"reference beckmann-0.3 in point", "lambert in point"}
    assert len(before) == len(after)


def test_without_a_table_the_hashes_are_those_of_a_single_reference():
    # [references] absent: one reference job per scene, as before pairs
    spec = spec_with()
    refs = by_kind(report_jobs.plan(spec), "reference")
    assert [j["label"] for j in refs] == ["reference ggx-0.1 in point"]


# -- end to end --------------------------------------------------------------------------

PAIRS = """
name = "pairs"
materials = ["lambert", "diffuse", "phong-normalized"]
scenes = ["point"]
checks = ["finite"]
studies = []
[render]
spp = 4
res = 16
reference = "diffuse"
reference_spp = 16
[references]
"phong-normalized" = "ggx-0.1"
"lambert" = "diffuse"           # as [render] reference (overrides the shipped pair)
[pairs]
models = ["lambert"]
references = ["ggx-0.1"]
"""


@pytest.fixture(scope="module")
def pairs_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pairs")
    path = tmp / "pairs.toml"
    path.write_text(PAIRS)
    out = str(tmp / "out")
    doc = run_report(load_spec(str(path)), out=out, workers=2, progress=False)
    return out, doc, str(path)


@pytest.mark.slow
def test_results_name_each_material_s_reference(pairs_run):
    out, doc, _ = pairs_run
    assert not doc["failures"], doc["failures"]
    with open(os.path.join(out, "results.json")) as f:
        saved = json.load(f)
    mats = {m["name"]: m for m in saved["materials"]}
    assert {n: m["reference"] for n, m in mats.items()} == {
        "lambert": "diffuse", "diffuse": None, "phong-normalized": "ggx-0.1"}
    assert mats["diffuse"]["reference_of"] == ["lambert", "diffuse"]
    refs = saved["references"]
    assert isinstance(refs, list)
    assert sorted((r["material"], r["scene"]) for r in refs) == [
        ("diffuse", "point"), ("ggx-0.1", "point")]
    for r in refs:
        assert r["status"] == "ok" and os.path.exists(os.path.join(out, r["png"]))
        assert r["spp"] == 16
    assert next(r for r in refs if r["material"] == "ggx-0.1")["reference_of"] == \
        ["phong-normalized", "lambert fitted to ggx-0.1"]
    (pair,) = saved["pairs"]
    assert (pair["name"], pair["model"], pair["reference"], pair["status"]) == \
        ("lambert fitted to ggx-0.1", "lambert", "ggx-0.1", "ok")
    assert pair["bsdf"]["type"] == "lambert"
    assert pair["bsdf"]["reflectance"] == pytest.approx(pair["fit"]["params"]["reflectance"])
    assert isinstance(pair["fit"]["converged"], bool)
    r = pair["renders"]["point"]
    assert r["status"] == "ok" and os.path.exists(os.path.join(out, r["difference"]))
    assert r["metrics"]["denoised"]["delta_e2000_mean"] >= 0
    for name in ("lambert", "phong-normalized"):
        r = mats[name]["renders"]["point"]
        assert r["metrics"]["delta_e2000_mean"] >= 0
        assert os.path.exists(os.path.join(out, r["difference"]))
    own = mats["diffuse"]["renders"]["point"]
    assert own["status"] == "ok" and own["metrics"] is None and "difference" not in own
    assert saved["spec"]["references"]["phong-normalized"]["name"] == "ggx-0.1"
    with open(os.path.join(out, "renders.csv")) as f:
        rows = {r["material"]: r for r in csv.DictReader(f)}
    assert rows["lambert"]["reference"] == "diffuse" and rows["diffuse"]["reference"] == ""
    assert rows["lambert fitted to ggx-0.1"]["reference"] == "ggx-0.1"


@pytest.mark.slow
def test_the_page_shows_the_pairs(pairs_run):
    out, _, _ = pairs_run
    page = open(os.path.join(out, "index.html")).read()
    assert 'id="pairs"' in page and "References (2)" in page
    assert 'compared with <a href="#m-diffuse">diffuse</a>' in page
    assert "compared with ggx-0.1" in page
    assert 'this is the reference of: <a href="#m-lambert">lambert</a>' in page
    assert "difference to ggx-0.1" in page
    assert 'href="#p-lambert_fitted_to_ggx-0.1"' in page
    assert 'id="p-lambert_fitted_to_ggx-0.1"' in page and "fitted parameters" in page
    assert "could not be drawn" not in page


@pytest.mark.slow
def test_the_page_reads_a_results_json_from_before_pairs(pairs_run, tmp_path):
    out, _, _ = pairs_run
    with open(os.path.join(out, "results.json")) as f:
        doc = json.load(f)
    old = str(tmp_path / "old")
    os.makedirs(old)
    for m in doc["materials"]:          # the old shape: one reference, a dict by scene
        m.pop("reference")
        m.pop("reference_of")
    doc["references"] = {r["scene"]: {k: v for k, v in r.items()
                                      if k not in ("scene", "bsdf", "reference_of")}
                         for r in doc["references"] if r["material"] == "diffuse"}
    doc["spec"].pop("references")
    with open(os.path.join(old, "results.json"), "w") as f:
        json.dump(doc, f)
    write_html(old)
    page = open(os.path.join(old, "index.html")).read()
    assert "could not be drawn" not in page
    assert "Reference: diffuse" in page and 'id="pairs"' in page
    assert 'compared with <a href="#m-diffuse">diffuse</a>' in page


@pytest.mark.slow
def test_changing_one_reference_recomputes_only_its_renders(pairs_run, tmp_path):
    out, _, path = pairs_run
    import shutil
    copy = str(tmp_path / "copy")
    shutil.copytree(out, copy)
    text = open(path).read().replace('"phong-normalized" = "ggx-0.1"',
                                     '"phong-normalized" = "ggx-0.3"')
    (tmp_path / "changed.toml").write_text(text)
    doc = run_report(load_spec(str(tmp_path / "changed.toml")), out=copy, workers=1,
                     progress=False)
    assert doc["run"]["jobs"]["computed"] == 2       # the new reference and one render
    assert {m["name"]: m["reference"] for m in doc["materials"]}["phong-normalized"] == \
        "ggx-0.3"


def test_a_fitted_material_table_is_the_model_fitted_to_its_reference():
    """``{fit = MODEL, to = MATERIAL}`` in ``materials`` (and in study settings) is the
    BRDF-space fit of the pairs: the same parameters as fit_one's."""
    from brdfkit.studies.fit_brdf import FITTED_DEFAULTS, fit_one
    spec = check_spec({**BASE, "materials": [{"fit": "lambert", "to": "orennayar-0.3"},
                                             {"fit": "phong", "to": "ggx-0.1", "name": "p"}]})
    lam, p = spec["materials"]
    assert (lam.name, p.name) == ("lambert fitted to orennayar-0.3", "p")
    want = fit_one(resolve("orennayar-0.3"), model="lambert", **FITTED_DEFAULTS)
    assert lam.spec == want["fitted_bsdf"]
    assert p.spec["type"] == "phong" and p.spec["exponent"] > 1
    with pytest.raises(ParameterError, match="materials entry"):
        check_spec({**BASE, "materials": [{"fit": "ggx", "to": "ggx-0.1"}]})
    with pytest.raises(ParameterError, match="materials entry"):
        check_spec({**BASE, "materials": [{"fit": "phong", "to": "no-such"}]})
    # a fit that does not follow its reference, or a reference with no lobe, is no
    # approximation: refused, not reported
    with pytest.raises(ParameterError, match="a fit that converges"):
        check_spec({**BASE, "materials": [{"fit": "lambert", "to": "ggx-0.1"}]})
    with pytest.raises(ParameterError, match="a BSDF with a lobe"):
        check_spec({**BASE, "materials": [{"fit": "phong", "to": '{"type": "conductor"}'}]})


def test_a_spec_without_studies_runs_none_and_names_from_its_own_materials():
    """The README's example spec (its plugin and measured reference left out) has no
    ``studies``: it runs none, rather than the default report's tables, which name
    materials it does not have (``studies.fit.image_references``: gold-ggx-0.2).
    Named studies choose their materials from the spec's own."""
    readme = {"name": "sharp-lobes",
              "materials": ["phong-normalized", {"name": "phong-500",
                                                 "bsdf": {"type": "phong", "exponent": 500}},
                            "ggx-0.1"],
              "scenes": ["point", "furnace"],
              "pairs": {"models": ["lambert", "phong", "ward"], "references": ["ggx-0.1"]},
              "references": {"phong-500": "ggx-0.1"}}
    spec = check_spec(readme)
    assert not spec["studies"] and len(spec["pairs"]["models"]) == 3
    named = check_spec({**readme, "studies": ["fit", "select"]})
    assert set(named["studies"]) == {"fit", "select"}
    # the shipped default keeps its four studies
    assert set(load_spec(None)["studies"]) == {"convergence", "stability", "fit", "select"}
