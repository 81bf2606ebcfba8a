"""The comparison scenes: one sphere, one light, a camera.

The scenes are Mitsuba XML files in the repository's ``scenes/`` folder and open
in plain Mitsuba (``mitsuba scenes/point.xml``) with a default ``diffuse``
material.  Each declares ``<bsdf id="material">``, which brdfkit replaces with
the material under study, and ``<default>`` parameters (``spp``, ``res``,
``max_depth`` and the light's placement) that may be overridden.  A user's own
XML scene works the same way if it declares a ``<bsdf id="material">``.
"""

import os
import re
import xml.etree.ElementTree as ET

from .errors import ParameterError
from .mitsuba_xml import bsdf_element

SCENE_DIR = os.environ.get("BRDFKIT_SCENES",
                           os.path.join(os.path.dirname(os.path.dirname(
                               os.path.abspath(__file__))), "scenes"))

MATERIAL_ID = "material"


def available():
    """``{name: one-line description}`` of the scenes shipped in ``scenes/``."""
    out = {}
    if os.path.isdir(SCENE_DIR):
        for f in sorted(os.listdir(SCENE_DIR)):
            if f.endswith(".xml"):
                out[f[:-4]] = describe(os.path.join(SCENE_DIR, f))
    return out


def describe(path):
    """The description in a scene file's leading ``<!-- brdfkit: ... -->`` comment."""
    with open(path, encoding="utf-8") as f:
        m = re.search(r"<!--\s*brdfkit:\s*(.*?)\s*-->", f.read(), re.S)
    return m.group(1) if m else "(no description)"


def path_of(scene):
    """The XML path for a scene name or a path to a user's XML file."""
    if scene in available():
        return os.path.join(SCENE_DIR, scene + ".xml")
    if str(scene).lower().endswith(".xml"):
        if not os.path.isfile(scene):
            raise ParameterError("--scene", scene, "an existing XML scene file")
        return os.path.abspath(scene)
    raise ParameterError("--scene", scene, "one of " + ", ".join(available()) +
                         " or a path to an XML scene file")


def defaults(scene):
    """The ``<default>`` parameters a scene declares, ``{name: value}``."""
    root = ET.parse(path_of(scene)).getroot()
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
    return bsdf_element(material.spec, id=MATERIAL_ID)


def scene_xml(scene, material=None):
    """The scene's XML text with ``material`` in place of ``<bsdf id="material">``."""
    path = path_of(scene)
    tree = ET.parse(path)
    root = tree.getroot()
    if material is not None:
        for i, child in enumerate(list(root)):
            if child.tag == "bsdf" and child.get("id") == MATERIAL_ID:
                root.remove(child)
                root.insert(i, material_element(material))
                break
        else:
            raise ParameterError("--scene", path, 'a scene that declares <bsdf id="material">')
    return ET.tostring(root, encoding="unicode")


def load(scene, material=None, **params):
    """Load ``scene`` with ``material`` and ``<default>`` overrides (e.g. spp=16, res=64).

    Raises ParameterError for an unknown parameter name.
    """
    import mitsuba as mi
    known = defaults(scene)
    unknown = [k for k in params if k not in known]
    if unknown:
        raise ParameterError("scene parameter", unknown[0],
                             "one of " + ", ".join(known) + f" (declared by {scene})")
    text = scene_xml(scene, material)
    args = {k: ", ".join(str(x) for x in v) if isinstance(v, (list, tuple)) else str(v)
            for k, v in params.items()}
    try:
        return mi.load_string(text, **args)
    except Exception as exc:
        lines = [t for t in str(exc).splitlines() if t.strip()]
        raise ParameterError("scene", scene, "loadable by Mitsuba with these parameters; "
                             f"Mitsuba said: {lines[-1].strip() if lines else exc}") from None
