"""The comparison scenes: a sphere, its lights, a camera (see docs/rendering.md); or yours.

The shipped scenes are Mitsuba XML files in the repository's ``scenes/`` folder,
installed as the data package ``brdfkit.data.scenes`` and found through
:mod:`importlib.resources` (editable install and wheel alike; the environment
variable ``BRDFKIT_SCENES`` names another folder).  They open in plain Mitsuba
(``mitsuba scenes/point.xml``) with a default ``diffuse`` material.

A scene works with brdfkit if it is a Mitsuba ``<scene>`` that declares a
``<bsdf id="material">`` (at any depth), which brdfkit replaces with the
material under study.  brdfkit's own settings (:data:`SETTINGS`: ``spp`` and
``res``) reach the scene only as load parameters for the names the scene
declares as ``<default>`` and uses; elsewhere the scene's literal values stand
(samples per pixel are brdfkit's in any case: :func:`brdfkit.render.render`
renders in passes).  Other ``<default>`` parameters (the shipped scenes'
``max_depth`` and light placement) may be overridden by name.
"""

import os
import re
import xml.etree.ElementTree as ET
from importlib import resources

from . import inputs
from .errors import ParameterError
from .materials import for_variant
from .mitsuba_xml import bsdf_element
from .threads import exr_safe

MATERIAL_ID = "material"

#: brdfkit's render settings, passed to a scene only where it declares them as <default>.
SETTINGS = ("spp", "res")


def _shipped_dir():
    """The folder of the package data ``brdfkit.data.scenes`` (installed packages are
    folders, never zip files)."""
    try:
        return str(resources.files("brdfkit.data.scenes"))
    except ModuleNotFoundError:     # a source checkout on sys.path, never installed
        return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            "scenes")


#: The folder of the shipped scenes.
SCENE_DIR = os.environ.get("BRDFKIT_SCENES") or _shipped_dir()


def available():
    """``{name: one-line description}`` of the shipped scenes (in :data:`SCENE_DIR`)."""
    out = {}
    if os.path.isdir(SCENE_DIR):
        for f in sorted(os.listdir(SCENE_DIR)):
            if f.endswith(".xml"):
                out[f[:-4]] = describe(os.path.join(SCENE_DIR, f))
    return out


def describe(path):
    """The description in a scene file's leading ``<!-- brdfkit: ... -->`` comment."""
    with open(path, encoding="utf-8", errors="replace") as f:
        m = re.search(r"<!--\s*brdfkit:\s*(.*?)\s*-->", f.read(), re.S)
    return m.group(1) if m else "(no description)"


def _resolve(scene):
    scene = os.fspath(scene)
    shipped = os.path.join(SCENE_DIR, scene + ".xml")
    if scene and "/" not in scene and os.sep not in scene and os.path.isfile(shipped):
        return shipped
    if os.path.isfile(scene):
        return os.path.abspath(scene)
    if scene.lower().endswith(".xml") or "/" in scene or os.sep in scene:
        raise ParameterError("--scene", scene, "an existing XML scene file")
    raise ParameterError("--scene", scene, "one of " + ", ".join(available()) +
                         " or a path to an XML scene file")


def _material_slot(root):
    """``(parent, index)`` of the first ``<bsdf id="material">``, or None."""
    for parent in root.iter():
        for i, child in enumerate(parent):
            if child.tag == "bsdf" and child.get("id") == MATERIAL_ID:
                return parent, i
    return None


def _parse(path):
    """The root element of the scene file ``path``, checked to be usable by brdfkit."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line, column = exc.position
        reason = str(exc).rsplit(": line ", 1)[0]
        raise ParameterError("--scene", path, "a well-formed XML file (the XML parser "
                             f"stopped at line {line}, column {column + 1}: {reason})") from None
    except OSError as exc:
        raise ParameterError("--scene", path, f"a readable file ({exc.strerror})") from None
    if root.tag != "scene":
        raise ParameterError("--scene", path, "a Mitsuba scene (an XML file whose root "
                             f"element is <scene>, not <{root.tag}>)")
    if _material_slot(root) is None:
        raise ParameterError("--scene", path, f'a scene that declares <bsdf id="{MATERIAL_ID}">'
                             " (the material brdfkit replaces)")
    if next(root.iter("sensor"), None) is None and next(root.iter("include"), None) is None:
        raise ParameterError("--scene", path, "a scene with a <sensor> (the camera brdfkit "
                             "renders from)")
    return root


def path_of(scene):
    """The XML path of a shipped scene's name, or of a user's scene file.

    Parameters
    ----------
    scene : str or os.PathLike
        A name from :func:`available` or a path to a Mitsuba XML scene.

    Returns
    -------
    str
        An absolute path.

    Raises
    ------
    ParameterError
        For an unknown name, a missing file, a file that is not well-formed XML
        (naming the parser's line and column, counted from 1), a root element
        other than ``<scene>``, a scene without ``<bsdf id="material">``, or one
        without a ``<sensor>`` (unless it ``<include>``s files, which may hold it),
        or one naming a damaged file (:func:`brdfkit.inputs.damaged`).
    """
    path = _resolve(scene)
    root = _parse(path)
    bad = inputs.damaged(ET.tostring(root, encoding="unicode"), inputs.search_dirs(path))
    if bad:
        raise ParameterError("--scene", scene, f"a scene whose files are readable; "
                                               f"{bad[0]}: {bad[1]}")
    return path


def defaults(scene):
    """The ``<default>`` parameters a scene declares, ``{name: value}``."""
    root = _parse(_resolve(scene))
    return {d.get("name"): d.get("value") for d in root.iter("default")}


def material_element(material):
    """The ``<bsdf id="material">`` element for a :class:`~brdfkit.materials.Material`."""
    if "xml" in material.spec:
        root = ET.parse(material.spec["xml"]).getroot()
        el = root if root.tag == "bsdf" else root.find("bsdf")
        if el is None:
            raise ParameterError("material", material.spec["xml"],
                                 "an XML file whose root (or first child) is a <bsdf>")
        el.set("id", MATERIAL_ID)
        return el
    return bsdf_element(for_variant(material.spec), id=MATERIAL_ID)


def scene_xml(scene, material=None):
    """The scene's XML text with ``material`` in place of ``<bsdf id="material">``."""
    root = _parse(_resolve(scene))
    if material is not None:
        parent, i = _material_slot(root)
        parent.remove(parent[i])
        parent.insert(i, material_element(material))
    return ET.tostring(root, encoding="unicode")


def load(scene, material=None, **params):
    """Load ``scene`` with ``material`` and ``<default>`` parameters (e.g. spp=16, res=64).

    ``spp`` and ``res`` (:data:`SETTINGS`) are passed only where the scene declares
    them as ``<default>`` and uses them (``$spp``), and are dropped otherwise; any
    other name must be declared.
    Relative file names in the scene (meshes, textures) resolve against the scene
    file's folder first, as with ``mitsuba.load_file``.

    Raises
    ------
    ParameterError
        For an undeclared parameter name, a damaged file the scene or material
        names (:func:`brdfkit.inputs.damaged`), or when Mitsuba cannot load the
        scene (with Mitsuba's last message).
    """
    import mitsuba as mi
    path = _resolve(scene)
    known = defaults(scene)
    text = scene_xml(scene, material)
    params = {k: v for k, v in params.items() if k not in SETTINGS or
              (k in known and re.search(rf"\${k}\b", text))}
    unknown = [k for k in params if k not in known]
    if unknown:
        allowed = (f"one of {', '.join(known)} (the <default>s of {scene})" if known else
                   f"a <default> of {scene} (it declares none)")
        raise ParameterError("scene parameter", unknown[0], allowed)
    args = {k: ", ".join(str(x) for x in v) if isinstance(v, (list, tuple)) else str(v)
            for k, v in params.items()}
    bad = inputs.damaged(text, inputs.search_dirs(path))
    if bad:
        raise ParameterError("scene", scene, f"made of readable files; {bad[0]}: {bad[1]}")
    resolver = mi.file_resolver()
    search_path = list(resolver)
    resolver.prepend(os.path.dirname(path))
    try:
        with exr_safe():                # an environment map or texture may be an EXR
            return mi.load_string(text, **args)
    except Exception as exc:
        lines = [t.strip() for t in str(exc).splitlines() if t.strip()] or [str(exc)]
        last = max([i for i, t in enumerate(lines) if t.startswith("[")] or [len(lines) - 1])
        raise ParameterError("scene", scene, "loadable by Mitsuba with these parameters; "
                             f"Mitsuba said: {' '.join(lines[last:])}") from None
    finally:
        resolver.clear()
        for p in search_path:
            resolver.append(p)


def bake_environment(scene, width=512, ss=8, **params):
    """The radiance of ``scene``'s first emitter (an environment: ``sunsky``) on a
    ``width`` x ``width / 2`` latitude-longitude grid in the convention of Mitsuba's
    ``envmap`` (y up: u = atan2(d.x, -d.z) / 2 pi, v = acos(d.y) / pi), each pixel the
    mean of ``ss`` x ``ss`` directions on a regular sub-grid; a float32 array
    (height, width, 3) of the current (RGB) variant.  ``params``: the scene's
    ``<default>`` overrides.  ``scenes/sky.exr`` is ``sunsky`` baked so
    (``scripts/bake_sky.py``): an ``envmap`` renders it at about half the cost of
    the analytic emitter (docs/rendering.md), the way pbrt-v4's ``imgtool makesky`` bakes
    its Hosek-Wilkie skies.

    >>> import brdfkit; _ = brdfkit.set_variant("llvm_ad_rgb")
    >>> sky = bake_environment("sunsky", width=16, ss=2)
    >>> sky.shape, bool(sky[:4].min() > 0), float(abs(sky[4:]).max())   # black below
    ((8, 16, 3), True, 0.0)
    """
    import drjit as dr
    import mitsuba as mi
    import numpy as np
    emitter = load(scene, **params).emitters()[0]
    height = width // 2
    j, i = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
    total = np.zeros((height, width, 3))
    for a in range(ss):
        for b in range(ss):
            phi = (i + (b + 0.5) / ss) / width * 2 * np.pi
            theta = (j + (a + 0.5) / ss) / height * np.pi
            d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta),
                          -np.sin(theta) * np.cos(phi)], -1).reshape(-1, 3)
            si = dr.zeros(mi.SurfaceInteraction3f, len(d))
            si.wi = mi.Vector3f(-d[:, 0], -d[:, 1], -d[:, 2])     # towards the viewer
            total += np.array(emitter.eval(si)).T.reshape(height, width, 3)
    return (total / ss ** 2).astype(np.float32)
