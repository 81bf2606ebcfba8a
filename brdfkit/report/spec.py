"""The report spec: a TOML file naming materials, scenes, settings and checks.

Keys (all optional but ``materials``; defaults from the shipped ``default.toml``)::

    name = "my-report"                 # output folder reports/<name>/
    variant = "llvm_ad_rgb"
    seeds = [0]                        # checks run once per seed; renders use the first
    materials = ["lambert", {name = "sharp", bsdf = {type = "phong", exponent = 500}}]
    scenes = ["directional", "point"]  # names or XML paths
    checks = ["energy", "reciprocity", "sampling", "finite"]
    studies = []                       # study names (see brdfkit.studies)
    [render]
    spp = 64
    res = 128
    reference = "ggx-0.1"              # compared against in every scene ("" for none)
    reference_spp = 1024
    [tolerances]
    significance = 0.01

A material is a catalog name, an inline JSON string, an XML path, or a table with
``name`` and ``bsdf`` (a ``mi.load_dict`` dict).
"""

import copy
import os

try:
    import tomllib
except ImportError:              # Python < 3.11
    import tomli as tomllib

from ..errors import ParameterError
from ..materials import resolve
from ..render import MAX_SPP, RES_RANGE
from ..variant import SUPPORTED_VARIANTS

DEFAULT_SPEC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            "data", "default.toml")
KNOWN = {"name", "variant", "seeds", "materials", "scenes", "checks", "studies", "render",
         "tolerances"}


def _defaults():
    with open(DEFAULT_SPEC, "rb") as f:
        return tomllib.load(f)


def load_spec(path=None):
    """Read and check a spec (the default one when ``path`` is None); returns a dict
    with ``materials`` resolved to :class:`~brdfkit.materials.Material` objects and
    ``text``, the TOML as written."""
    path = path or DEFAULT_SPEC
    if not os.path.isfile(path):
        raise ParameterError("SPEC", path, "an existing TOML file")
    with open(path, "rb") as f:
        raw = f.read()
    try:
        user = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError("SPEC", path, f"valid TOML ({exc})") from None
    return check_spec(user, text=raw.decode("utf-8"),
                      default_name=os.path.splitext(os.path.basename(path))[0])


def check_spec(user, text="", default_name="report"):
    """Merge ``user`` over the defaults and validate every field."""
    unknown = sorted(set(user) - KNOWN)
    if unknown:
        raise ParameterError("spec key", unknown[0], "one of " + ", ".join(sorted(KNOWN)))
    spec = copy.deepcopy(_defaults())
    spec["name"] = default_name if "name" not in user else user["name"]
    for key in ("variant", "seeds", "materials", "scenes", "checks", "studies"):
        if key in user:
            spec[key] = user[key]
    for table in ("render", "tolerances"):
        extra = user.get(table, {})
        if not isinstance(extra, dict):
            raise ParameterError(table, extra, "a TOML table")
        bad = sorted(set(extra) - set(spec[table]))
        if bad:
            raise ParameterError(f"{table}.{bad[0]}", extra[bad[0]],
                                 f"one of the keys {', '.join(spec[table])}")
        spec[table].update(extra)
    _validate(spec)
    spec["text"] = text
    return spec


def _material(entry):
    if isinstance(entry, dict):
        if set(entry) != {"name", "bsdf"}:
            raise ParameterError("materials entry", entry, 'a table {name = "...", bsdf = {...}}')
        m = resolve(entry["bsdf"])
        m.name = str(entry["name"])
        return m
    return resolve(entry)


def _validate(spec):
    from ..studies import STUDIES
    from ..validate import CHECKS
    from .. import scenes
    if not isinstance(spec["name"], str) or not spec["name"] or "/" in spec["name"]:
        raise ParameterError("name", spec["name"], "a non-empty string without '/'")
    if spec["variant"] not in SUPPORTED_VARIANTS:
        raise ParameterError("variant", spec["variant"], "one of " + ", ".join(SUPPORTED_VARIANTS))
    seeds = spec["seeds"]
    if not isinstance(seeds, list) or not seeds or \
            not all(isinstance(s, int) and s >= 0 for s in seeds):
        raise ParameterError("seeds", seeds, "a non-empty list of integers >= 0")
    if not isinstance(spec["materials"], list) or not spec["materials"]:
        raise ParameterError("materials", spec["materials"], "a non-empty list")
    spec["materials"] = [_material(m) for m in spec["materials"]]
    names = [m.name for m in spec["materials"]]
    if len(set(names)) != len(names):
        raise ParameterError("materials", names, "materials with distinct names")
    for s in spec["scenes"]:
        scenes.path_of(s)
    for c in spec["checks"]:
        if c not in CHECKS:
            raise ParameterError("checks", c, "names from " + ", ".join(CHECKS))
    for s in spec["studies"]:
        if s not in STUDIES:
            raise ParameterError("studies", s, "names from " + (", ".join(STUDIES) or "(none yet)"))
    r = spec["render"]
    if not isinstance(r["spp"], int) or not 1 <= r["spp"] <= MAX_SPP:
        raise ParameterError("render.spp", r["spp"], f"an integer in [1, {MAX_SPP}]")
    if not isinstance(r["res"], int) or not RES_RANGE[0] <= r["res"] <= RES_RANGE[1]:
        raise ParameterError("render.res", r["res"], f"an integer in {list(RES_RANGE)}")
    if not isinstance(r["reference_spp"], int) or not 1 <= r["reference_spp"] <= MAX_SPP:
        raise ParameterError("render.reference_spp", r["reference_spp"],
                             f"an integer in [1, {MAX_SPP}]")
    r["reference"] = _material(r["reference"]) if r.get("reference") else None
    sig = spec["tolerances"]["significance"]
    if not isinstance(sig, (int, float)) or not 0 < sig < 1:
        raise ParameterError("tolerances.significance", sig, "a probability in (0, 1)")
