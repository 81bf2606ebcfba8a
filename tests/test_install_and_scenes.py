"""Any Mitsuba scene with a ``<bsdf id="material">``, clear errors for broken ones, and
a wheel and sdist that hold every package, the scenes, the template and the spec."""

import os
import shutil
import subprocess
import sys
import tarfile
import zipfile

import numpy as np
import pytest

import brdfkit
from brdfkit import materials, scenes
from brdfkit.render import render

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SENSOR = """
    <sensor type="perspective">
        <float name="fov" value="30"/>
        <transform name="to_world"><lookat origin="0, 0, 4.5" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="{spp}"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="{width}"/><integer name="height" value="{height}"/>
        </film>
    </sensor>"""

#: No <default>, no integrator, a non-square film: the scene's own values must stand.
USER_SCENE = f"""<scene version="3.0.0">{SENSOR.format(spp=3, width=24, height=16)}
    <shape type="sphere"><bsdf type="diffuse" id="material"/></shape>
    <emitter type="constant"/>
</scene>
"""


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return str(path)


def test_user_scene_without_defaults_renders_with_its_own_film(tmp_path):
    path = write(tmp_path / "user.xml", USER_SCENE)
    r = render(path, materials.resolve("lambert"), spp=4, res=64, progress=False)
    assert r.image.shape == (16, 24, 3)
    assert np.all(np.isfinite(r.image)) and r.image.max() > 0
    assert r.record()["res"] == 24 and r.extra["height"] == 16 and r.spp == 4


def test_declared_defaults_take_brdfkit_values(tmp_path):
    text = USER_SCENE.replace('<scene version="3.0.0">', '<scene version="3.0.0">'
                              '<default name="spp" value="999"/><default name="res" value="20"/>')
    text = text.replace('value="24"', 'value="$res"').replace('value="16"', 'value="$res"')
    path = write(tmp_path / "declared.xml", text)
    r = render(path, materials.resolve("lambert"), spp=2, res=8, progress=False)
    assert r.image.shape == (8, 8, 3) and r.extra["spp_per_pass"] == 2


def test_relative_mesh_resolves_against_the_scene_folder(tmp_path, monkeypatch):
    write(tmp_path / "s" / "meshes" / "quad.obj",
          "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n")
    text = USER_SCENE.replace('<shape type="sphere"><bsdf type="diffuse" id="material"/></shape>',
                              '<bsdf type="diffuse" id="material"/><shape type="obj">'
                              '<string name="filename" value="meshes/quad.obj"/>'
                              '<ref id="material"/></shape>')
    path = write(tmp_path / "s" / "mesh.xml", text)
    monkeypatch.chdir(tmp_path)
    r = render(path, materials.resolve("lambert"), spp=1, progress=False)
    assert r.image.max() > 0


def test_malformed_xml_names_line_and_column(tmp_path):
    path = write(tmp_path / "bad.xml", '<scene version="3.0.0">\n  <bsdf id="material">\n'
                                       '</scene>\n')
    with pytest.raises(brdfkit.ParameterError, match=r"line 3, column 3: mismatched tag"):
        scenes.path_of(path)
    with pytest.raises(brdfkit.ParameterError, match="well-formed XML"):
        render(path, materials.resolve("lambert"), spp=1)


@pytest.mark.parametrize("text, message", [
    ('<scene version="3.0.0"><bsdf type="diffuse" id="other"/></scene>',
     r'declares <bsdf id="material">'),
    ('<bsdf type="diffuse" id="material"/>', "root element is <scene>, not <bsdf>"),
    ("not xml at all", r"line 1, column 1"),
])
def test_unusable_scenes_are_refused_clearly(tmp_path, text, message):
    with pytest.raises(brdfkit.ParameterError, match=message):
        scenes.path_of(write(tmp_path / "scene.txt", text))


def test_undeclared_parameter_says_the_scene_declares_none(tmp_path):
    path = write(tmp_path / "user.xml", USER_SCENE)
    with pytest.raises(brdfkit.ParameterError, match=r"declares none"):
        scenes.load(path, materials.resolve("lambert"), intensity=3)


def brdfkit_command():
    script = os.path.join(os.path.dirname(sys.executable), "brdfkit")
    if os.path.isfile(script):
        return [script]
    return [sys.executable, "-c", "import sys; from brdfkit.cli import main; sys.exit(main())"]


@pytest.mark.slow
def test_cli_malformed_scene_exits_2_with_one_line(tmp_path):
    write(tmp_path / "bad.xml", '<scene version="3.0.0">\n  <bsdf id="material">\n</scene>\n')
    r = subprocess.run(brdfkit_command() + ["render", "--scene", "bad.xml", "lambert"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("brdfkit: error: --scene="), r.stderr
    assert "line 3, column 3" in lines[0] and "Traceback" not in r.stderr


@pytest.mark.slow
def test_cli_renders_a_user_scene(tmp_path):
    write(tmp_path / "user.xml", USER_SCENE)
    r = subprocess.run(brdfkit_command() + ["render", "--scene", "user.xml", "--spp", "2",
                                            "--out", "out", "lambert"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    for f in ("panel.png", "comparison.json", "lambert/image.exr", "lambert/render.json"):
        assert (tmp_path / "out" / f).is_file(), f


def expected_members():
    """Wheel paths the source tree says must be there: every module of every package,
    the scenes (as brdfkit/data/scenes), the report template and the default spec."""
    out = {"brdfkit/report/template.html", "brdfkit/data/default.toml",
           "brdfkit/data/scenes/__init__.py"}
    for top in ("brdfkit", "mitsuba_plugins"):
        for folder, dirs, files in os.walk(os.path.join(ROOT, top)):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            rel = os.path.relpath(folder, ROOT).replace(os.sep, "/")
            out.update(f"{rel}/{f}" for f in files if f.endswith(".py"))
    scene_files = [f for f in os.listdir(os.path.join(ROOT, "scenes"))
                   if f.endswith((".xml", ".exr"))]        # the scenes and sky.xml's map
    assert scene_files
    out.update(f"brdfkit/data/scenes/{f}" for f in scene_files)
    return out


@pytest.mark.slow
def test_wheel_and_sdist_hold_every_package_scene_template_and_spec(tmp_path):
    pytest.importorskip("build", reason="python -m build (the test extra) is not installed")
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", ".gl", ".whl", ".pytest_cache", "build", "dist", "*.egg-info",
        "reports", "__pycache__"))
    r = subprocess.run([sys.executable, "-m", "build", "--outdir", str(tmp_path / "dist"),
                        str(src)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    warnings = [t for t in (r.stdout + r.stderr).splitlines() if "warn" in t.lower() and
                "byte-compiling is disabled" not in t]     # (PYTHONDONTWRITEBYTECODE)
    assert not warnings, warnings
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    (sdist,) = (tmp_path / "dist").glob("*.tar.gz")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert not expected_members() - names, sorted(expected_members() - names)
    with tarfile.open(sdist) as t:
        members = {m.split("/", 1)[1] for m in t.getnames() if "/" in m}
    needed = {"pyproject.toml", "README.md", "brdfkit/report/template.html",
              "brdfkit/data/default.toml", "scenes/__init__.py"}
    needed |= {f"scenes/{f}" for f in os.listdir(os.path.join(ROOT, "scenes"))
               if f.endswith(".xml")}
    assert not needed - members, sorted(needed - members)
