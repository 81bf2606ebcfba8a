"""One MATERIAL syntax for every command, and the user's own plugins everywhere.

Every form (catalog name, registered plugin name, inline JSON, XML ``<bsdf>`` with and
without ``version``, XML ``<scene>`` with one ``<bsdf>``, ``FILE.xml#id``, a name that
a user's plugin file registers) through ``check``, ``render``, ``study convergence``
and a report spec; every bad form is exit 2 with a one-line message.  Settings are
tiny (``finite`` check only in the report, 4 spp at 16x16, 8x8 for the study).
"""

import json
import os

import pytest

from brdfkit.cli import main
from brdfkit.errors import ParameterError
from brdfkit.materials import resolve
from brdfkit.report import jobs as report_jobs
from brdfkit.report import load_spec, run_report

PLUGIN = '''
import drjit as dr
import mitsuba as mi


class Scaled(mi.BSDF):
    """Lambert with albedo SCALE (a user's plugin)."""

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.scale = props.get("scale", {scale})
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def _ok(self, si, wo, active):
        return active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs = mi.BSDFSample3f()
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = 0
        ok = self._ok(si, bs.wo, active) & (bs.pdf > 0)
        return bs, dr.select(ok, mi.Color3f(self.scale), mi.Color3f(0))

    def eval(self, ctx, si, wo, active=True):
        value = self.scale * dr.inv_pi * mi.Frame3f.cos_theta(wo)
        return dr.select(self._ok(si, wo, active), mi.Color3f(value), mi.Color3f(0))

    def pdf(self, ctx, si, wo, active=True):
        return dr.select(self._ok(si, wo, active),
                         mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def traverse(self, callback):
        pass

    def to_string(self):
        return "Scaled"


mi.register_bsdf("{name}", lambda props: Scaled(props))
'''

BARE = '<bsdf version="3.0.0" type="phong"><float name="exponent" value="80"/></bsdf>\n'
NO_VERSION = ('<bsdf type="roughconductor"><float name="alpha" value="0.2"/>'
              '<string name="material" value="none"/></bsdf>\n')
ONE = """<scene version="3.0.0">
    <bsdf type="diffuse" id="wall"><rgb name="reflectance" value="0.5, 0.2, 0.2"/></bsdf>
    <shape type="sphere"><ref id="wall"/></shape>
</scene>
"""
TWO = """<scene version="3.0.0">
    <bsdf type="diffuse" id="matte"/>
    <bsdf type="roughconductor" id="metal"><string name="material" value="none"/></bsdf>
</scene>
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The XML files and two user plugin files, in one folder; {key: path}."""
    d = tmp_path_factory.mktemp("forms")
    out = {}
    for key, text in (("bare", BARE), ("noversion", NO_VERSION), ("one", ONE), ("two", TWO),
                      ("broken", '<scene version="3.0.0">\n  <bsdf type="diffuse">\n</scene>\n'),
                      ("old", '<bsdf version="0.6.0" type="phong">'
                              '<float name="specularReflectance" value="0.2"/></bsdf>'),
                      ("shape", '<shape version="3.0.0" type="sphere"/>'),
                      ("typo", '<bsdf type="phong"><float name="exponnt" value="3"/>'
                               '<float name="foo" value="1"/></bsdf>')):
        out[key] = str(d / f"{key}.xml")
        with open(out[key], "w") as f:
            f.write(text)
    for key, name, scale in (("plugin", "user_scaled", 0.5), ("plugin2", "user_quarter", 0.25)):
        out[key] = str(d / f"{name}.py")
        with open(out[key], "w") as f:
            f.write(PLUGIN.replace("{name}", name).replace("{scale}", str(scale)))
    out["dir"] = str(d)
    return out


def forms(f):
    """(MATERIAL as typed, the name brdfkit gives it): one of every form."""
    return [("lambert", "lambert"),                                   # catalog
            ("roughconductor", "roughconductor"),                     # C++ plugin, defaults
            ("phong", "phong"),                                       # Python plugin, defaults
            ('{"type": "phong", "exponent": 20}', "phong(exponent=20)"),
            (f["bare"], "bare"), (f["noversion"], "noversion"),       # <bsdf>, +/- version
            (f["one"], "one"),                                        # <scene> with one
            (f["two"] + "#metal", "two#metal"),                       # FILE.xml#id
            ("user_scaled", "user_scaled"),                           # --import file 1
            ('{"type": "user_quarter", "scale": 0.2}', "user_quarter(scale=0.2)")]  # file 2


def imports(f):
    return ["--import", f["plugin"], "--import", f["plugin2"]]


def run(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


# ---------------------------------------------------------------- every form, every command

@pytest.mark.slow
def test_check_accepts_every_form(files, tmp_path, capsys):
    path = tmp_path / "r.json"
    typed = [t for t, _ in forms(files)]
    code, out, err = run(["check", *imports(files), *typed, "--json", str(path)], capsys)
    assert code in (0, 1) and not err, out + err      # 1: a check failed, not bad input
    results = json.loads(path.read_text())["results"]
    assert [r["material"] for r in results] == [n for _, n in forms(files)]
    assert all(r["checks"]["finite"]["passed"] for r in results)
    lambertian = ("lambert", "one", "user_scaled", "user_quarter(scale=0.2)")
    assert all(r["passed"] for r in results if r["material"] in lambertian)
    energy = {r["material"]: r["checks"]["energy"]["albedo"][0]["quadrature"] for r in results}
    assert energy["user_scaled"] == pytest.approx(0.5, abs=1e-3)     # the user's plugin ran
    assert energy["user_quarter(scale=0.2)"] == pytest.approx(0.2, abs=1e-3)
    xml = next(r for r in results if r["material"] == "two#metal")["bsdf"]
    assert "roughconductor" in xml["bsdf_xml"] and "version" not in xml["bsdf_xml"]


@pytest.mark.slow
def test_render_accepts_every_form(files, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BRDFKIT_CACHE", str(tmp_path / "cache"))
    out_dir = tmp_path / "r"
    typed = [t for t, _ in forms(files)]
    code, out, err = run(["render", "--scene", "point", "--spp", "4", "--res", "16", "--out",
                          str(out_dir), *imports(files), "--reference", files["two"] + "#matte",
                          "--reference-spp", "16", *typed], capsys)
    assert code == 0, out + err
    summary = json.loads((out_dir / "comparison.json").read_text())
    assert [r["material"] for r in summary["materials"]] == [n for _, n in forms(files)]
    assert summary["reference"]["material"] == "two#matte"
    for r in summary["materials"]:
        assert (out_dir / r["folder"] / "image.exr").exists()
        assert r["metrics"]["relmse"] >= 0
    from brdfkit.render import read_exr
    mean = {r["material"]: read_exr(str(out_dir / r["folder"] / "image.exr")).mean()
            for r in summary["materials"]}
    # the user's plugin ran: its 0.5-albedo Lambert against the catalog's 0.8 one
    assert mean["user_scaled"] / mean["lambert"] == pytest.approx(0.5 / 0.8, rel=0.05)


@pytest.mark.slow
def test_study_convergence_accepts_every_form(files, tmp_path, capsys):
    path = tmp_path / "c.json"
    typed = [t for t, _ in forms(files)]
    code, out, err = run(["study", "convergence", "--scene", "studio", "--res", "8",
                          "--reference-spp", "16", "--strategies", "mis", "--repeats", "2",
                          "--min-seconds", "0.01", *imports(files),
                          "--out", str(tmp_path / "fig"), "--json", str(path), *typed], capsys)
    assert code == 0, out + err
    series = json.loads(path.read_text())["series"]
    assert [s["material"] for s in series] == [n for _, n in forms(files)]
    assert all(s["strategy"] == "mis" and all(e >= 0 for e in s["relmse"]) for s in series)


def _spec_text(files, materials, extra=""):
    entries = ", ".join(json.dumps(m) for m in materials)
    return (f'name = "forms"\nplugins = [{json.dumps(os.path.basename(files["plugin"]))}, '
            f'{json.dumps(os.path.basename(files["plugin2"]))}]\n{extra}'
            f'materials = [{entries}, {{name = "renamed", bsdf = "two.xml#matte"}}]\n'
            'scenes = ["point"]\nchecks = ["finite"]\nstudies = []\n'
            '[render]\nspp = 4\nres = 16\nreference = "two.xml#metal"\nreference_spp = 16\n')


def _write_spec(files, text, name="forms.toml"):
    path = os.path.join(files["dir"], name)
    with open(path, "w") as f:
        f.write(text)
    return path


@pytest.mark.slow
def test_a_report_spec_accepts_every_form_and_runs_plugins_in_its_workers(files, tmp_path):
    # XML paths and plugins relative to the spec file; run from elsewhere
    typed = [os.path.basename(t) if t.startswith(files["dir"]) else t
             for t, _ in forms(files)]
    spec = load_spec(_write_spec(files, _spec_text(files, typed)))
    assert [m.name for m in spec["materials"]] == [n for _, n in forms(files)] + ["renamed"]
    assert [p["name"] for p in spec["plugins"]] == ["user_scaled.py", "user_quarter.py"]
    doc = run_report(spec, out=str(tmp_path / "out"), workers=2, progress=False)
    assert not doc["failures"], doc["failures"]
    assert doc["run"]["jobs"]["computed"] == doc["run"]["jobs"]["total"]
    assert all(r["result"] == "pass" for r in doc["summary"])
    assert {m["name"] for m in doc["materials"]} == {n for _, n in forms(files)} | {"renamed"}
    assert all("point" in m["renders"] for m in doc["materials"])
    assert [p["name"] for p in doc["spec"]["plugins"]] == ["user_scaled.py", "user_quarter.py"]
    assert "source" not in doc["spec"]["plugins"][0]


@pytest.mark.slow
def test_a_report_runs_plugins_in_dask_worker_processes(files, tmp_path):
    pytest.importorskip("distributed")
    text = ('plugins = ["user_scaled.py"]\nmaterials = ["user_scaled"]\nscenes = ["point"]\n'
            'checks = ["finite"]\nstudies = []\n[render]\nspp = 4\nres = 16\nreference = ""\n')
    spec = load_spec(_write_spec(files, text, "dask.toml"))
    doc = run_report(spec, out=str(tmp_path / "out"), executor="dask", workers=1,
                     dask_processes=True, progress=False)
    assert not doc["failures"], doc["failures"]
    assert doc["run"]["jobs"]["computed"] == 3       # finite check, profile, render


def test_changing_a_plugin_file_changes_every_job_hash(files, tmp_path):
    d = tmp_path / "spec"
    d.mkdir()
    plugin = d / "mine.py"
    plugin.write_text(PLUGIN.replace("{name}", "user_scaled").replace("{scale}", "0.5"))
    text = ('plugins = ["mine.py"]\nmaterials = ["user_scaled", "lambert"]\n'
            'scenes = ["point"]\nchecks = ["finite"]\nstudies = ["fit"]\n')
    (d / "s.toml").write_text(text)
    before = report_jobs.plan(load_spec(str(d / "s.toml")))
    assert all(j["params"]["plugins"][0]["name"] == "mine.py" for j in before)
    plugin.write_text(plugin.read_text() + "\n# a comment changes the contents\n")
    after = report_jobs.plan(load_spec(str(d / "s.toml")))
    assert len(before) == len(after)
    assert not {j["hash"] for j in before} & {j["hash"] for j in after}
    # without plugins, jobs carry no plugin key (their hashes are as before this feature)
    (d / "plain.toml").write_text('materials = ["lambert"]\nscenes = ["point"]\n')
    assert all("plugins" not in j["params"] for j in report_jobs.plan(
        load_spec(str(d / "plain.toml"))))


# ---------------------------------------------------------------- bad forms: exit 2, one line

def bad_forms(f):
    """(MATERIAL, needles the message must hold)."""
    return [
        ("no_such_bsdf", ["catalog name (lambert, orennayar-0.3", "registered Mitsuba BSDF "
                          "plugin"]),
        ("no-such-thing", ["catalog name (lambert", "registered Mitsuba BSDF plugin"]),
        ("sphere", ["'sphere' is a Mitsuba Shape plugin, not a BSDF"]),
        ('{"type": "phong", "exponnt": 5, "foo": 1}', ["2 parameters", "exponnt (integer 5)",
                                                       "foo (integer 1)"]),
        (f["typo"], ["exponnt (float 3)", "foo (float 1)"]),
        (f["two"], ["FILE.xml#id", "has 2, ids matte, metal"]),
        (f["two"] + "#nope", ["matte, metal"]),
        (f["broken"], ["well-formed XML", "line 3, column"]),
        (f["old"], ['version="0.6.0"']),
        (f["shape"], ["root is <bsdf> or <scene>"]),
        (os.path.join(f["dir"], "missing.xml"), ["an existing XML file"]),
    ]


@pytest.mark.parametrize("command", [
    ["check"],
    ["render", "--scene", "point", "--spp", "4", "--res", "8"],
    ["study", "convergence", "--scene", "studio", "--res", "8"],
    ["study", "fit"],
])
def test_every_command_refuses_bad_materials_with_exit_2_and_one_line(command, files, tmp_path,
                                                                     capsys):
    for material, needles in bad_forms(files):
        extra = ["--out", str(tmp_path / "never")] if command[0] != "check" else []
        code, out, err = run([*command, *extra, material], capsys)
        assert code == 2, (material, out, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert "material=" in err
        for needle in needles:
            assert needle in err, (material, needle, err)
    assert not (tmp_path / "never").exists()


def test_a_report_spec_refuses_the_same_bad_materials(files, tmp_path):
    for material, needles in bad_forms(files):
        path = _write_spec(files, f"materials = [{json.dumps(material)}]\nchecks = "
                                  f'["finite"]\n', "bad.toml")
        # every form, parameter problems included, is refused when the spec is read
        with pytest.raises(ParameterError) as info:
            load_spec(path)
        message = str(info.value)
        for needle in needles:
            assert needle in message, (material, needle, message)


def test_the_plugin_name_form_needs_the_plugin_imported(files, capsys):
    code, _, err = run(["check", "user_unregistered"], capsys)
    assert code == 2 and "registered Mitsuba BSDF plugin" in err


# ---------------------------------------------------------------- specs checked at load

@pytest.mark.parametrize("variant", ["scalar_rgb", "scalar_spectral", "llvm_ad_mono",
                                     "no_such_variant"])
def test_a_spec_variant_the_report_cannot_run_in_is_a_spec_error(variant, tmp_path):
    path = tmp_path / "v.toml"
    path.write_text(f'variant = "{variant}"\nmaterials = ["lambert"]\n')
    with pytest.raises(ParameterError, match=r"variant=.*llvm_ad_rgb, llvm_ad_spectral"):
        load_spec(str(path))


@pytest.mark.parametrize("plugins, needle", [
    ('["missing.py"]', "an existing Python file"),
    ('"user_scaled.py"', "a list of paths"),
    ('["raises.py"]', "ZeroDivisionError"),
])
def test_bad_plugin_entries_are_spec_errors(plugins, needle, files):
    with open(os.path.join(files["dir"], "raises.py"), "w") as f:
        f.write("1 / 0\n")
    path = _write_spec(files, f'plugins = {plugins}\nmaterials = ["lambert"]\n', "p.toml")
    with pytest.raises(ParameterError, match="plugins") as info:
        load_spec(path)
    assert needle in str(info.value)


def test_report_import_option_adds_plugins_relative_to_the_working_directory(files,
                                                                            monkeypatch):
    monkeypatch.chdir(files["dir"])
    path = _write_spec(files, 'materials = ["user_quarter"]\n', "imp.toml")
    spec = load_spec(path, plugins=[os.path.basename(files["plugin2"])])
    assert [p["path"] for p in spec["plugins"]] == [files["plugin2"]]
    with pytest.raises(ParameterError, match="--import"):
        load_spec(path, plugins=["nope.py"])


# ---------------------------------------------------------------- XML details

def test_xml_texture_paths_are_relative_to_the_xml_file(tmp_path, monkeypatch):
    import mitsuba as mi
    import numpy as np
    d = tmp_path / "mat"
    d.mkdir()
    from brdfkit.render import write_exr
    write_exr(str(d / "tex.exr"), np.full((2, 2, 3), 0.5, np.float32))
    (d / "textured.xml").write_text(
        '<bsdf type="diffuse"><texture type="bitmap" name="reflectance">'
        '<string name="filename" value="tex.exr"/></texture></bsdf>')
    monkeypatch.chdir(tmp_path)
    m = resolve("mat/textured.xml")
    assert str(d / "tex.exr") in m.spec["bsdf_xml"]
    assert isinstance(m.load(), mi.BSDF)


def test_a_material_spec_round_trips_through_resolve(files):
    m = resolve(files["two"] + "#metal")
    again = resolve(m.spec)
    assert again.spec == m.spec and again.kind == "roughconductor"


@pytest.mark.parametrize("body, needle", [
    ("import sys\nsys.exit(0)\n", "sys.exit(0)"),
    ("import sys\nsys.exit(3)\n", "sys.exit(3)"),
    ("import mitsuba as mi\nmi.register_bsdf('phong', lambda props: None)\n",
     "'phong' is already brdfkit's own plugin"),
    ("import mitsuba as mi\nmi.register_bsdf('diffuse', lambda props: None)\n",
     "'diffuse' is already a Mitsuba plugin")])
def test_a_plugin_file_that_exits_or_takes_a_name_is_exit_2_naming_it(tmp_path, capsys,
                                                                      body, needle):
    from brdfkit.cli import main
    plugin = tmp_path / "bad_plugin.py"
    plugin.write_text(body)
    assert main(["check", "--import", str(plugin), "lambert"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad_plugin.py" in err[0] and needle in err[0], err
    import mitsuba as mi                 # and nothing was replaced
    assert type(mi.load_dict({"type": "phong"})).__name__ == "Phong"
