"""The report spec: a TOML file naming materials, scenes, settings and checks.

Keys (all optional but ``materials``; defaults from the shipped ``default.toml``)::

    name = "my-report"                 # output folder reports/<name>/
    variant = "llvm_ad_rgb"            # a JIT variant: llvm_ad_* or cuda_ad_*
    plugins = ["my_bsdf.py"]           # your Python plugin files (relative to this file)
    seeds = [0]                        # checks run once per seed; renders use the first
    job_timeout = 3600                 # seconds; a job past it is killed and fails alone
    materials = ["lambert", {name = "sharp", bsdf = {type = "phong", exponent = 500}}]
    scenes = ["directional", "point"]  # names or XML paths
    checks = ["energy", "reciprocity", "sampling", "finite"]
    studies = ["fit", "select"]        # study names, or [studies.NAME] tables (below)
    [expected_failures]                # checks a material fails by design (like xfail)
    "phong-lighting" = ["reciprocity"]
    [render]
    spp = 64
    res = 128
    reference = "ggx-0.1"              # compared against in every scene ("" for none)
    reference_spp = 1024
    [references]                       # per material, overrides [render] reference
    "lambert" = "orennayar-0.3"
    "phong-normalized" = "ggx-0.1"
    "sharp" = ""                       # no comparison
    [pairs]                            # each model fitted to each reference, compared
    models = ["lambert", "phong", "blinnphong"]
    references = ["orennayar-0.3", "ggx-0.1"]
    fit_kd = true                      # fit the diffuse term too (Phong, Blinn-Phong)
    max_theta = 60.0                   # incidences fitted: 0 to max_theta degrees
    [tolerances]
    significance = 0.01

A material is written as on the command line (:func:`brdfkit.materials.resolve`): a
catalog name, a registered BSDF plugin's name, an inline JSON string, ``FILE.xml`` or
``FILE.xml#id`` (relative to the spec file); or a table with ``name`` and ``bsdf`` (a
``mi.load_dict`` dict, or any of those strings) to name it yourself.

``plugins`` are run in every worker process after the variant is set (and once
at load, in this process, to check them); their names and contents go into the
job hashes, so a changed plugin file recomputes its jobs.  Checked at load: every
key, the variant (validation needs a JIT variant of this Mitsuba build), the
plugin files, and material names that are neither catalog nor registered plugin
names.

``name`` is a plain name (the folder ``reports/<name>/``): no ``/`` or ``\\``, not
``.`` or ``..``, no leading ``.``.  Material names must map to distinct file names
and page anchors (:func:`brdfkit.comparison.folder_name`, compared without case):
``"gloss y"`` and ``"gloss_y"`` are an error naming both.

``[expected_failures]`` maps a material name to the checks it is expected to fail,
like pytest's ``xfail(strict=True)``: such a failure is reported as ``xfail`` and
does not fail the report; a check that passes (or only warns) although it is
expected to fail is ``XPASS`` and fails the report (the expectation is out of
date).  Every name must be one of the spec's materials and every check a check
name.  The shipped defaults' table (``phong-lighting`` is non-reciprocal by
design) applies to those of its materials a spec has, by name; a spec's own
table adds to it and overrides it per material (``"phong-lighting" = []`` expects
nothing).

``studies`` is a list of study names (:data:`brdfkit.studies.NAMES`: convergence,
stability, fit, select), each run with the report's defaults, or a table of tables,
one per study to run, holding its settings.  A spec without ``studies`` runs none:
the shipped tables are the default report's and name its materials (as ``[pairs]``)::

    [studies.select]
    scenes = ["point", "furnace"]
    tolerance = 2.0
    [studies.stability]                # no keys: the report's defaults

A table's keys are the fields of the study's ``Config`` (:mod:`brdfkit.studies`;
any other key is an error naming it), with values of the fields' types (lists for
tuples; a material as in ``materials``: a string or a ``{name, bsdf}`` table):

* ``convergence``: ``scene`` ("studio"), ``materials`` (the report's), ``strategies``
  (a list for every material, or a table ``{material name = [...]}``; default per
  material: the plugin's own ``lobe`` (and ``uniform`` for a lobe that is not
  diffuse) where the registry gives the plugin strategies, ``["mis"]`` otherwise),
  ``references`` (a table ``{material name = exact reference}``: the bias floors and
  crossovers), ``spp`` ([8, 16, 32, 64, 128]), ``res`` (64), ``reference_spp`` (4096),
  ``target`` (1e-3, relMSE), ``repeats`` (3 timed renders), ``min_seconds`` (0.25,
  each timed render's least duration), ``seed``;
* ``stability``: ``models`` (every one of ``stability.MODELS``), ``exponents``,
  ``roughness``, ``angles``, ``variants`` (["llvm_ad_rgb"]), ``plugin_variants``
  (["llvm_ad_spectral"]: brdfkit's own plugins on a 4 x 4 sub-grid), ``samples``,
  ``chi2_samples``, ``chi2_res``, ``significance``, ``seed``;
* ``fit``: ``references`` (the report's microfacet materials, else the catalog's),
  ``max_theta`` (60), ``fit_kd`` (false), ``model`` ("phong"), ``space`` ("brdf",
  "image" or "both"), ``scene`` (a scene or a list: image errors, and image-space
  fits there), ``image_references`` (which references get an image-space fit; all
  when empty), ``spp`` (16), ``res`` (32), ``iterations`` (20), ``reference_spp``
  (256), ``seed``;
* ``select``: ``references`` (the report's first physically based diffuse material
  and its first microfacet material, else its first), ``scenes`` (the report's
  ``scenes``), ``tolerance`` (2.0, mean ΔE2000), ``target`` (1e-3, relMSE),
  ``reference_spp`` (256), ``res`` (32), ``repeats`` (2), ``min_seconds`` (0.25),
  ``presets`` (true), ``seed``.

A study whose ``Config`` has a ``scenes`` field and whose table leaves it out runs
the report's ``scenes`` (the job's params carry them, so a changed scene list
recomputes that study).

``seed`` defaults to the spec's first seed.  Every table is checked at load (by
building the study's configuration against the spec's materials): a bad value is a
spec error naming ``studies.NAME.key``.  A study's settings go into its job's hash:
a changed setting recomputes the study.

``[pairs]`` is how a report compares like with like: each of ``models`` (models with
a fit description in the registry) is fitted in BRDF space
(:func:`brdfkit.studies.fit_brdf.fit_one`: cos-weighted L2 of f cos(theta_o) over
incidences 0 to ``max_theta``; ``fit_kd`` frees the diffuse term) to each of
``references``, and the fitted material, named ``"MODEL fitted to REFERENCE"``, is
rendered in every scene and compared with the reference's converged render.  Its
fitted parameters, and whether the fit converged or stopped at a bound, go with it.
``models = []`` makes no pairs; a spec without a ``[pairs]`` table has none (the
shipped table is the default report's); one that gives some of its keys takes the
rest from the shipped table.

``[references]`` declares comparisons of the spec's own materials: it maps a material
name (one of the spec's) to the material its renders are compared with (difference
image and metrics against that material's converged render, ``reference_spp``),
written like any material;
a value that is one of the spec's material names is that material.  ``""`` means
no comparison; materials without an entry use ``[render] reference`` (which may
also name one of the spec's materials).  A material whose reference is itself is
not compared (its page section says whose reference it is).  Each distinct
reference (by BSDF, not by name) is rendered once per scene.  The defaults'
table applies to those of its materials a spec has, by name; a spec's own table
adds to it and overrides it per material.  The checked spec's ``references`` is
``{material name: Material or None}`` for every material (see :func:`reference_of`).
"""

import copy
import os

try:
    import tomllib
except ImportError:              # Python < 3.11
    import tomli as tomllib

from ..comparison import check_distinct_names
from ..errors import EnvironmentProblem, ParameterError
from ..materials import resolve
from ..plugins import ensure_variant, plugin_record
from ..render import MAX_SPP, RES_RANGE
from ..studies.base import as_material
from ..variant import SUPPORTED_VARIANTS

#: Variants a report runs in: its checks need a JIT (vectorised) variant.
REPORT_VARIANTS = tuple(v for v in SUPPORTED_VARIANTS if not v.startswith("scalar_"))

DEFAULT_SPEC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            "data", "default.toml")
#: The longest job timeout a spec or --job-timeout may set: a week.
MAX_JOB_TIMEOUT = 7 * 24 * 3600
KNOWN = {"name", "variant", "plugins", "seeds", "job_timeout", "materials", "scenes", "checks",
         "studies", "render", "tolerances", "expected_failures", "references", "pairs"}


def _defaults():
    with open(DEFAULT_SPEC, "rb") as f:
        return tomllib.load(f)


def load_spec(path=None, plugins=()):
    """Read and check a spec (the default one when ``path`` is None); returns a dict
    with ``materials`` resolved to :class:`~brdfkit.materials.Material` objects,
    ``plugins`` as :func:`~brdfkit.plugins.plugin_record` dicts and ``text``, the TOML
    as written.  ``plugins``: more plugin files (``--import``; relative to the working
    directory), run after the spec's own."""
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
                      default_name=os.path.splitext(os.path.basename(path))[0],
                      base_dir=os.path.dirname(os.path.abspath(path)), extra_plugins=plugins)


def check_spec(user, text="", default_name="report", base_dir=None, extra_plugins=()):
    """Merge ``user`` over the defaults and validate every field.  Relative paths of
    XML materials and ``plugins`` are relative to ``base_dir`` (the spec's folder;
    default the working directory); ``extra_plugins`` are relative to the working
    directory."""
    unknown = sorted(set(user) - KNOWN)
    if unknown:
        raise ParameterError("spec key", unknown[0], "one of " + ", ".join(sorted(KNOWN)))
    spec = copy.deepcopy(_defaults())
    spec["name"] = default_name if "name" not in user else user["name"]
    spec.setdefault("plugins", [])
    default_xfail = spec.pop("expected_failures", {})
    spec["expected_failures"] = user.get("expected_failures", {})
    default_refs = spec.pop("references", {})
    spec["references"] = user.get("references", {})
    for key in ("variant", "plugins", "seeds", "job_timeout", "materials", "scenes", "checks",
                "studies"):
        if key in user:
            spec[key] = user[key]
    if "pairs" not in user:                # the shipped pairs are the default report's
        spec["pairs"]["models"] = []
    if "studies" not in user:              # so are its study tables (they name its materials)
        spec["studies"] = []
    for table in ("render", "tolerances", "pairs"):
        extra = user.get(table, {})
        if not isinstance(extra, dict):
            raise ParameterError(table, extra, "a TOML table")
        bad = sorted(set(extra) - set(spec[table]))
        if bad:
            raise ParameterError(f"{table}.{bad[0]}", extra[bad[0]],
                                 f"one of the keys {', '.join(spec[table])}")
        spec[table].update(extra)
    _validate(spec, base_dir, extra_plugins, default_xfail, default_refs)
    spec["text"] = text
    return spec


def _material(entry, base_dir=None):
    if isinstance(entry, dict) and "fit" in entry:
        return as_material(entry, "materials entry", base_dir)
    if isinstance(entry, dict):
        if set(entry) != {"name", "bsdf"}:
            raise ParameterError("materials entry", entry, 'a table {name = "...", bsdf = '
                                 '{...}} or {fit = "model", to = "material"}')
        m = resolve(entry["bsdf"], base_dir)
        m.name = str(entry["name"])
        return m
    return resolve(entry, base_dir)


def _plugins(spec, base_dir, extra):
    entries = spec["plugins"]
    if not isinstance(entries, list) or not all(isinstance(p, str) for p in entries):
        raise ParameterError("plugins", entries, "a list of paths to Python files")
    records = [plugin_record(p, base_dir, param="plugins") for p in entries]
    records += [plugin_record(p, param="--import") for p in extra or ()]
    seen, out = set(), []
    for rec in records:
        if rec["path"] not in seen:
            seen.add(rec["path"])
            out.append(rec)
    return out


def _probe(spec, study_materials=()):
    """Run the plugin files, check bare plugin names and load every material the spec
    names (its materials, references and the studies' materials) in this process
    (variant set), so that a broken plugin file, an unknown name or a misspelt
    parameter is a spec error naming where it is written, not a failure of every job.
    ``study_materials``: ``(key, Material, needs a lobe)``, as :func:`_studies` returns
    them.
    Skipped where the variant cannot start here (a remote Dask cluster may have what
    this machine lacks): the jobs then report it."""
    from ..materials import check_bsdf_type
    from ..plugins import ensure_imported
    from ..studies.base import require_lobe
    named = [("materials", m, False) for m in spec["materials"]]
    named += [("render.reference", spec["render"]["reference"], False)]
    named += [("references", m, False) for m in spec.get("references", {}).values()]
    named += [("pairs.references", m, True) for m in spec["pairs"]["references"]]
    named = [(key, m, lobed) for key, m, lobed in named + list(study_materials)
             if m is not None]
    try:
        ensure_variant(spec["variant"])
    except EnvironmentProblem:
        return
    ensure_imported(spec["plugins"], param="plugins")
    for key, m, lobed in named:
        try:
            if m.plugin_name:
                check_bsdf_type(m.spec["type"], m.name, plugin_name=True)
            m.load()
        except ParameterError as exc:
            raise ParameterError(key, m.name, exc.allowed) from None
        if lobed:
            require_lobe(key, m)


def _studies(spec, base_dir=None):
    """Normalise ``studies`` to ``{name: settings}`` and check every study's settings by
    building its ``Config`` against the spec's materials (a bad value is a spec error
    naming ``studies.NAME.key``, before any work).  Material settings are stored as
    self-contained ``{name, bsdf}`` tables, so that jobs resolve them anywhere.  Returns
    the studies' materials as ``(key, Material, needs a lobe)``, for :func:`_probe` to
    load (a delta-only reference of fit or select is a spec error: no lobe to fit)."""
    from ..studies import NAMES, module
    given = spec["studies"]
    if isinstance(given, list):
        for s in given:
            if not isinstance(s, str):
                raise ParameterError("studies", s, "names from " + ", ".join(NAMES))
        given = {s: {} for s in given}
    elif not isinstance(given, dict):
        raise ParameterError("studies", given, "a list of study names or [studies.NAME] "
                                               "tables of settings")
    out, materials = {}, []
    for name, settings in given.items():
        if name not in NAMES:
            raise ParameterError("studies", name, "names from " + ", ".join(NAMES))
        if not isinstance(settings, dict):
            raise ParameterError(f"studies.{name}", settings, "a table of the study's settings")
        cfg = module(name).Config.from_settings(settings, spec["materials"], spec["seeds"][0],
                                                prefix=f"studies.{name}", base_dir=base_dir)
        out[name] = cfg.portable_settings(settings)
        lobed = {id(m) for _, m in cfg.lobed_materials()}
        materials += [(f"studies.{name}.{field}", m, id(m) in lobed)
                      for field, m in cfg.material_fields()]
    spec["studies"] = out
    return materials


def check_name(name):
    """Raise ParameterError unless ``name`` is a plain folder name."""
    if not isinstance(name, str) or not name.strip() or name != name.strip() or \
            any(c in name for c in "/\\\0") or name.startswith(".") or \
            any(ord(c) < 32 for c in name):
        raise ParameterError("name", name, "a plain name for the folder reports/<name>/: "
                             "not empty, no '/' or '\\', no leading '.' (so not '.' or "
                             "'..'), no control characters or surrounding spaces")
    return name


def _per_material(spec, key, default, shape):
    """``(material name, value, shipped)`` of a per-material table ``spec[key]``: first
    the shipped defaults' entries for the materials the spec has (``shipped``), then
    the spec's own, which must be keyed by its material names (ParameterError naming
    ``key.name`` otherwise; ``shape`` says what the table must be)."""
    names = {m.name for m in spec["materials"]}
    table = spec[key]
    if not isinstance(table, dict):
        raise ParameterError(key, table, shape)
    out = [(name, value, True) for name, value in default.items() if name in names]
    for name, value in table.items():
        if name not in names:
            raise ParameterError(f"{key}.{name}", value, "keyed by one of the spec's "
                                 "material names: " + ", ".join(sorted(names)))
        out.append((name, value, False))
    return out


def _expected_failures(spec, default):
    from ..validate import CHECKS
    out = {}
    for name, checks, shipped in _per_material(spec, "expected_failures", default,
                                               'a table {"material name" = ["check", ...]}'):
        if shipped:
            out[name] = [c for c in checks if c in CHECKS]
            continue
        if not isinstance(checks, list) or not all(isinstance(c, str) for c in checks):
            raise ParameterError(f"expected_failures.{name}", checks, "a list of check names")
        for c in checks:
            if c not in CHECKS:
                raise ParameterError(f"expected_failures.{name}", c,
                                     "check names from " + ", ".join(CHECKS))
        out[name] = list(dict.fromkeys(checks))
    spec["expected_failures"] = {k: v for k, v in out.items() if v}


def _references(spec, default, base_dir=None):
    """Resolve ``[references]`` (after ``[render] reference``) into ``spec["references"]``:
    ``{material name: Material or None}`` for every material, in order: its entry in
    the spec's table, else in the defaults' table, else ``[render] reference`` (None:
    no comparison).  A value naming one of the spec's materials is that material; a
    reference with the same BSDF as a spec material (or as another reference) is that
    Material object, so that equal references share their renders."""
    mats = {m.name: m for m in spec["materials"]}
    chosen = {}
    for name, value, shipped in _per_material(spec, "references", default,
                                              'a table {"material name" = "reference '
                                              'material"}'):
        if shipped:
            if isinstance(value, str):
                chosen[name] = (value, os.path.dirname(DEFAULT_SPEC))
            continue
        if not isinstance(value, str):
            raise ParameterError(f"references.{name}", value,
                                 "a material written as a string (one of the spec's "
                                 "material names, a catalog or plugin name, inline JSON or "
                                 'FILE.xml), or "" for no comparison')
        chosen[name] = (value, base_dir)
    pool = list(spec["materials"])

    def canonical(m):
        if m is None:
            return None
        for other in pool:
            if other.key == m.key:
                return other
        pool.append(m)
        return m

    r = spec["render"]
    r["reference"] = canonical(r["reference"])
    out = {}
    for m in spec["materials"]:
        ref = r["reference"]
        if m.name in chosen:
            value, where = chosen[m.name]
            if value in mats:
                ref = mats[value]
            elif not value:
                ref = None
            else:
                try:
                    ref = canonical(_material(value, where))
                except ParameterError as exc:
                    raise ParameterError(f"references.{m.name}", value, exc.allowed) from None
        out[m.name] = ref
    check_distinct_names(pool, "references")
    spec["references"] = out


def _pairs(spec, base_dir=None):
    """Check ``[pairs]``: ``models`` (registered models with a fit description),
    ``references`` (materials, written as in ``materials``; one with the BSDF of a spec
    material is that material), ``fit_kd`` (a boolean) and ``max_theta`` (degrees in
    (0, 89]).  ``spec["pairs"]["references"]`` becomes a list of Materials."""
    from .. import models
    p = spec["pairs"]
    fittable = [m.name for m in models.fittable()]
    if not isinstance(p["models"], list) or any(m not in fittable for m in p["models"]):
        raise ParameterError("pairs.models", p["models"], "a list of models with a fit "
                             "description: " + ", ".join(fittable))
    if not isinstance(p["references"], list):
        raise ParameterError("pairs.references", p["references"], "a list of materials")
    own = {m.key: m for m in spec["materials"]}
    names = {m.name: m for m in spec["materials"]}
    refs = []
    for entry in p["references"]:
        try:
            m = (names[entry] if isinstance(entry, str) and entry in names
                 else _material(entry, base_dir))
        except ParameterError as exc:
            raise ParameterError("pairs.references", entry, exc.allowed) from None
        refs.append(own.get(m.key, m))
    check_distinct_names(refs, "pairs.references")
    p["references"] = refs
    p["models"] = list(dict.fromkeys(p["models"]))
    if not isinstance(p["fit_kd"], bool):
        raise ParameterError("pairs.fit_kd", p["fit_kd"], "true or false")
    t = p["max_theta"]
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t <= 89:
        raise ParameterError("pairs.max_theta", t, "degrees in (0, 89]")
    p["max_theta"] = float(t)


def reference_of(spec, material):
    """The Material that ``material``'s renders are compared with, or None (none, or
    the material is its own reference)."""
    ref = spec.get("references", {}).get(material.name, spec["render"]["reference"])
    return None if ref is None or ref.name == material.name else ref


def _validate(spec, base_dir=None, extra_plugins=(), default_xfail=None, default_refs=None):
    from ..validate import CHECKS
    from .. import scenes
    check_name(spec["name"])
    if spec["variant"] not in REPORT_VARIANTS or spec["variant"] not in _built_variants():
        built = [v for v in REPORT_VARIANTS if v in _built_variants()]
        raise ParameterError("variant", spec["variant"], "one of " + ", ".join(built) +
                             " (the report's checks need a JIT variant: not scalar_*)")
    spec["plugins"] = _plugins(spec, base_dir, extra_plugins)
    try:            # the spec's variant and plugins first: {fit, to} materials fit in them
        ensure_variant(spec["variant"], spec["plugins"], param="plugins")
    except EnvironmentProblem:      # checked again (and reported by the jobs) in _probe
        pass
    seeds = spec["seeds"]
    if not isinstance(seeds, list) or not seeds or \
            not all(isinstance(s, int) and s >= 0 for s in seeds):
        raise ParameterError("seeds", seeds, "a non-empty list of integers >= 0")
    check_job_timeout(spec["job_timeout"], "job_timeout")
    if not isinstance(spec["materials"], list) or not spec["materials"]:
        raise ParameterError("materials", spec["materials"], "a non-empty list")
    spec["materials"] = [_material(m, base_dir) for m in spec["materials"]]
    check_distinct_names(spec["materials"], "materials")
    _expected_failures(spec, default_xfail or {})
    for s in spec["scenes"]:
        scenes.path_of(s)
    for c in spec["checks"]:
        if c not in CHECKS:
            raise ParameterError("checks", c, "names from " + ", ".join(CHECKS))
    study_materials = _studies(spec, base_dir)
    r = spec["render"]
    if not isinstance(r["spp"], int) or not 1 <= r["spp"] <= MAX_SPP:
        raise ParameterError("render.spp", r["spp"], f"an integer in [1, {MAX_SPP}]")
    if not isinstance(r["res"], int) or not RES_RANGE[0] <= r["res"] <= RES_RANGE[1]:
        raise ParameterError("render.res", r["res"], f"an integer in {list(RES_RANGE)}")
    if not isinstance(r["reference_spp"], int) or not 1 <= r["reference_spp"] <= MAX_SPP:
        raise ParameterError("render.reference_spp", r["reference_spp"],
                             f"an integer in [1, {MAX_SPP}]")
    own = {m.name: m for m in spec["materials"]}
    ref = r.get("reference")
    r["reference"] = (own[ref] if isinstance(ref, str) and ref in own else
                      _material(ref, base_dir)) if ref else None
    _references(spec, default_refs or {}, base_dir)
    _pairs(spec, base_dir)
    sig = spec["tolerances"]["significance"]
    if not isinstance(sig, (int, float)) or not 0 < sig < 1:
        raise ParameterError("tolerances.significance", sig, "a probability in (0, 1)")
    _probe(spec, study_materials)


def check_job_timeout(value, param="--job-timeout"):
    """Raise ParameterError unless ``value`` is a number of seconds in (0, a week]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not 0 < value <= MAX_JOB_TIMEOUT:
        raise ParameterError(param, value, f"a number of seconds in (0, {MAX_JOB_TIMEOUT}] "
                                           "(a week)")
    return float(value)


def _built_variants():
    import mitsuba as mi
    return mi.variants()
