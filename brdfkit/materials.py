"""The material catalog, and turning what a user typed into a Mitsuba BSDF.

One syntax names a material in every command, report spec and study (:func:`resolve`):

* a catalog name, e.g. ``phong-normalized`` (``brdfkit materials`` lists them);
* a registered Mitsuba BSDF plugin's name, e.g. ``roughconductor``, with its defaults;
* an inline JSON dict in ``mi.load_dict`` form, e.g. ``'{"type": "phong", "exponent": 100}'``;
* ``FILE.xml`` holding a ``<bsdf>`` (or a ``<scene>`` with one top-level ``<bsdf>``), or
  ``FILE.xml#id`` to pick one of several by id.

The catalog is every registered model's presets (:mod:`brdfkit.models`, where each
preset's decisions are written down).
"""

import copy
import json
import os
import re
import xml.etree.ElementTree as ET

from . import inputs, models as _models
from .errors import ParameterError
from .io import sha256_file_cached
from .models.base import RGB_VARIANTS_KEY
from .threads import exr_safe
from .variant import DEFAULT_VARIANT

#: The key of a :class:`Material` spec holding a ``<bsdf>`` element as XML text.
XML_KEY = "bsdf_xml"
#: The version a bare ``<bsdf>`` is loaded with (the scenes' version).
XML_VERSION = "3.0.0"

#: ``{name: (mi.load_dict dict, description)}``: every model's presets, in registry order.
CATALOG = {p.name: (m.spec(**p.params), p.description) for m, p in _models.presets()}


def catalog():
    """``{name: (dict, description)}``, copies safe to modify."""
    return {k: (json.loads(json.dumps(d)), text) for k, (d, text) in CATALOG.items()}


class Material:
    """A resolved material: a display ``name``, its ``spec`` and how to load it.

    ``spec`` is a ``mi.load_dict`` dict, or ``{"bsdf_xml": "<bsdf ...>...</bsdf>"}``
    for a ``<bsdf>`` taken from an XML file (the element without ``version`` or
    ``id``; see :func:`is_xml_spec`).  Either form is self-contained: it pickles to
    report workers and goes into scenes as ``<bsdf id="material">`` through
    :func:`brdfkit.mitsuba_xml.bsdf_element`.  ``plugin_name`` marks a material given
    as a bare plugin name (``phong``), checked against the registered plugins on load.
    """

    def __init__(self, name, spec, plugin_name=False):
        self.name, self.spec, self.plugin_name = name, spec, plugin_name

    def load(self):
        """The Mitsuba BSDF (needs the variant set and plugins registered)."""
        import mitsuba as mi
        if is_xml_spec(self.spec):
            el = ET.fromstring(self.spec[XML_KEY])
            el.set("version", XML_VERSION)
            loader, arg = mi.load_string, ET.tostring(el, encoding="unicode")
        else:
            check_bsdf_type(self.spec.get("type"), self.name, self.plugin_name)
            loader, arg = mi.load_dict, for_variant(self.spec)
        bad = inputs.damaged(self.spec, inputs.search_dirs())
        if bad:
            raise ParameterError("material", self.name,
                                 f"made of readable files; {bad[0]}: {bad[1]}")
        try:
            with exr_safe():            # a bitmap texture may be an EXR
                obj = loader(arg)
        except Exception as exc:        # Mitsuba wraps plugin errors in RuntimeError
            raise ParameterError("material", self.name, _load_error_hint(exc)) from None
        if not isinstance(obj, mi.BSDF):
            raise ParameterError("material", self.name,
                                 f"a BSDF (Mitsuba made a {type(obj).__name__} of it)")
        return obj

    def with_string(self, name, value):
        """A copy whose BSDF has the string parameter ``name`` set to ``value`` (e.g.
        ``sampling``), in either spec form."""
        if not is_xml_spec(self.spec):
            return Material(self.name, {**self.spec, name: value}, self.plugin_name)
        el = ET.fromstring(self.spec[XML_KEY])
        for old in [c for c in el if c.tag == "string" and c.get("name") == name]:
            el.remove(old)
        ET.SubElement(el, "string", {"name": name, "value": value})
        return Material(self.name, {XML_KEY: ET.tostring(el, encoding="unicode")},
                        self.plugin_name)

    def with_rgb_colours(self, variant=None):
        """A copy for rendering in ``variant`` (default: the current one), whose colour
        parameters (the registry's kind ``"color"``) given as numbers are written as
        grey RGB triples, in RGB variants only (:func:`rgb_colours`); itself otherwise."""
        spec = rgb_colours(self.spec, variant)
        return self if spec is self.spec else Material(self.name, spec, self.plugin_name)

    @property
    def kind(self):
        """The plugin type (``"phong"``, ``"roughconductor"``, ...) of either spec form."""
        if is_xml_spec(self.spec):
            return ET.fromstring(self.spec[XML_KEY]).get("type")
        return self.spec.get("type")

    @property
    def key(self):
        """:func:`spec_key` of the spec: equal for equal BSDFs, whatever their names."""
        return spec_key(self.spec)

    def __repr__(self):
        return f"Material({self.name!r}, {self.spec!r})"


def _variant_or_current(variant):
    """``variant``, or (None) the current one, else the default."""
    if variant is None:
        import mitsuba as mi
        variant = mi.variant() or DEFAULT_VARIANT
    return variant


def for_variant(spec, variant=None):
    """The spec as the variant ``variant`` (default: the current one, else an RGB
    one) loads it: :data:`RGB_VARIANTS_KEY` applied in RGB variants, dropped in
    spectral ones.

    >>> s = {"type": "phong", "exponent": 5, "rgb_variants": {"exponent": 6}}
    >>> for_variant(s, "llvm_ad_rgb")["exponent"], for_variant(s, "llvm_ad_spectral")
    (6, {'type': 'phong', 'exponent': 5})
    """
    if not isinstance(spec, dict) or RGB_VARIANTS_KEY not in spec:
        return spec
    variant = _variant_or_current(variant)
    out = {k: v for k, v in spec.items() if k != RGB_VARIANTS_KEY}
    if "spectral" not in variant:
        for key, value in spec[RGB_VARIANTS_KEY].items():
            if value is None:
                out.pop(key, None)
            else:
                out[key] = value
    return out


def rgb_colours(spec, variant=None):
    """``spec`` (as :func:`for_variant` gives it) with each colour parameter its model
    declares (kind ``"color"``) that is a plain number in [0, 1] (the range Mitsuba
    takes an RGB reflectance in) written as the grey triple
    ``{"type": "rgb", "value": [v, v, v]}``, in RGB variants (``variant``, default the
    current one); the spec itself where nothing changes (spectral and mono variants,
    XML specs, BSDFs the registry does not describe).

    Mitsuba makes a number a ``uniform`` texture and a triple an ``srgb`` one, which
    compile different render kernels, though both give the same value in every RGB
    channel: renders of a grey and a gold Phong compiled two kernels per scene, and
    now share one (docs/performance.md).

    >>> rgb_colours({"type": "lambert", "reflectance": 0.5}, "llvm_ad_rgb")
    {'type': 'lambert', 'reflectance': {'type': 'rgb', 'value': [0.5, 0.5, 0.5]}}
    >>> s = {"type": "lambert", "reflectance": 0.5}
    >>> rgb_colours(s, "llvm_ad_spectral") is s
    True
    """
    if not isinstance(spec, dict) or is_xml_spec(spec):
        return spec
    variant = _variant_or_current(variant)
    if "_rgb" not in variant:
        return spec
    model = _models.model_of(spec)
    if model is None:
        return spec
    spec_ = for_variant(spec, variant)
    out = dict(spec_)
    for p in model.parameters:
        value = spec_.get(p.name)
        if p.kind == "color" and isinstance(value, (int, float)) and \
                not isinstance(value, bool) and 0 <= value <= 1:   # Mitsuba's RGB range
            out[p.name] = {"type": "rgb", "value": [float(value)] * 3}
    return spec if out == spec else out


def file_parameters(spec):
    """The names of the parameters of ``spec`` (a ``mi.load_dict`` dict) that its model
    declares as files (kind ``"file"``: a measured table, say)."""
    model = _models.model_of(spec) if isinstance(spec, dict) else None
    return [p.name for p in (model.parameters if model else ()) if p.kind == "file"
            and isinstance(spec.get(p.name), str)]


def _absolute_files(spec, base_dir):
    """``spec`` with its file parameters made absolute, relative to ``base_dir`` (default:
    the working directory), so that a report's workers and its scenes' XML (written
    elsewhere) find them.  A file that does not exist is a ParameterError naming it."""
    names = file_parameters(spec)
    if not names:
        return spec
    out = dict(spec)
    for name in names:
        path = out[name]
        if not os.path.isabs(path):
            path = os.path.abspath(os.path.join(base_dir or os.getcwd(), path))
        if not os.path.isfile(path):
            where = f" (relative to {base_dir})" if base_dir else ""
            raise ParameterError(f"{spec['type']}.{name}", spec[name], f"an existing file{where}")
        out[name] = path
    return out


def file_digests(obj):
    """``{path: sha256}`` of every file parameter in the material specs found anywhere in
    ``obj`` (nested dicts and lists: a job's parameters), read once per (path, size,
    mtime) in this process: what makes a report job's hash follow the file's content."""
    found = {}

    def walk(x):
        if isinstance(x, dict):
            for name in file_parameters(x) if isinstance(x.get("type"), str) else ():
                found[x[name]] = None
            for v in x.values():
                walk(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                walk(v)
    walk(obj)
    for path in found:
        try:
            found[path] = sha256_file_cached(path)
        except OSError:
            found[path] = "missing"
    return found


def spec_key(spec):
    """The canonical text of a material spec: equal specs (dicts in any key order, or
    the same XML text) have equal keys.  What deduplicating by BSDF compares.

    >>> spec_key({"type": "phong", "exponent": 5}) == spec_key({"exponent": 5, "type": "phong"})
    True
    """
    return json.dumps(spec, sort_keys=True, default=str)


def is_xml_spec(spec):
    """Whether ``spec`` is the XML form ``{"bsdf_xml": "<bsdf ...>"}`` (not a dict for
    ``mi.load_dict``, which has a ``"type"``)."""
    return isinstance(spec, dict) and XML_KEY in spec and "type" not in spec


def _bsdf_plugin(name):
    """True / False: ``name`` is / is not a registered BSDF plugin; or the
    ``mi.ObjectType`` name of the non-BSDF plugin it is.  Needs the variant set."""
    import mitsuba as mi
    kind = mi.PluginManager.instance().plugin_type(name)
    if kind == mi.ObjectType.BSDF:
        return True
    if kind != mi.ObjectType.Unknown:       # a shape, texture, ... (not loaded: some crash
        return kind.name                    # without their required parameters)
    try:                                    # Python plugins are "Unknown" until loaded
        return isinstance(mi.load_dict({"type": name}), mi.BSDF) or "non-BSDF"
    except Exception as exc:
        return f'Plugin "{name}" not found' not in str(exc)   # registered, needs parameters


def check_bsdf_type(kind, label, plugin_name=False):
    """Raise ParameterError unless plugin ``kind`` may be a BSDF (needs the variant set).

    For a bare plugin name (``plugin_name``) an unregistered name gets the message
    listing the catalog; for a dict it is left to Mitsuba's own message.
    """
    state = _bsdf_plugin(kind)
    if state is True or (state is False and not plugin_name):
        return
    if state is False:
        raise ParameterError("material", label, _ALLOWED)
    raise ParameterError("material", label,
                         f"a BSDF; {kind!r} is a Mitsuba {state} plugin, not a BSDF")


def _load_error_hint(exc):
    """One line from Mitsuba's error: every unused parameter it lists, or the message
    (the exception line of a Python plugin's traceback) without source locations."""
    text = str(exc).strip()
    lines = [t.strip() for t in text.splitlines() if t.strip()]
    if not lines:
        return f"a loadable BSDF; Mitsuba said: {type(exc).__name__}"
    unused = [m.groups() for m in map(_UNUSED_LINE.match, lines[1:]) if m]
    if unused and "unreferenced propert" in lines[0]:
        plugin = re.search(r'plugin of type "([^"]+)"', lines[0])
        node = re.search(r'dictionary node "([^"]+)"', lines[0])
        where = f' (in "{node.group(1)}")' if node and node.group(1) != "root" else ""
        names = ", ".join(f"{name} ({kind} {value})" for kind, name, value in unused)
        return (f"a loadable BSDF; Mitsuba found {len(unused)} parameter"
                f"{'s' if len(unused) > 1 else ''} that "
                f"{plugin.group(1) if plugin else 'the plugin'}{where} does not use "
                f"(misspelt, or not among its parameters): {names}")
    first = _LOCATION.sub("", lines[0])
    if "Traceback (most recent call last)" in text:
        head = first.split("Traceback")[0].rstrip(": ")
        said = f"{head}: {lines[-1]}" if head else lines[-1]
    else:
        said = " ".join(_LOCATION.sub("", t) for t in lines)
    return f"a loadable BSDF; Mitsuba said: {said}"


_UNUSED_LINE = re.compile(r'^-\s*(\S+)\s+"([^"]+)"\s*:\s*(.*)$')
_LOCATION = re.compile(r"\[[\w.]+:\d+\]\s*")
_PLUGIN_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ALLOWED = ("a catalog name (" + ", ".join(CATALOG) + "), the name of a registered Mitsuba "
            "BSDF plugin (e.g. phong, roughconductor, or one your --import file registers), "
            "an inline JSON dict with a \"type\", or an XML file with a <bsdf> "
            "(FILE.xml, or FILE.xml#id to pick one of several)")


def resolve(text, base_dir=None):
    """A :class:`Material` from what a user wrote; the same syntax everywhere (``check``,
    ``render``, report specs, studies):

    * a catalog name, e.g. ``phong-normalized`` (catalog names win over plugin names);
    * a registered Mitsuba BSDF plugin's name, e.g. ``roughconductor``: ``{"type": name}``
      with the plugin's defaults (checked on :meth:`Material.load`, when the variant is
      set and the user's plugins are registered);
    * an inline JSON dict (or a dict) in ``mi.load_dict`` form;
    * ``FILE.xml``: a bare ``<bsdf>`` (with or without ``version``) or a ``<scene>``
      with exactly one top-level ``<bsdf>``; ``FILE.xml#id`` picks the ``<bsdf>`` with
      that id.  Relative XML paths are relative to ``base_dir`` (default: the working
      directory).

    >>> resolve("phong-brdf").spec["form"]
    'brdf'
    >>> resolve('{"type": "phong", "exponent": 5}').name
    'phong(exponent=5)'
    >>> resolve("roughconductor").spec
    {'type': 'roughconductor'}
    >>> resolve("no-such-thing")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    brdfkit.errors.ParameterError: material='no-such-thing' is not allowed: material must be \
a catalog name (lambert, orennayar-0.3, ...), the name of a registered Mitsuba \
BSDF plugin (e.g. phong, roughconductor, or one your --import file registers), an inline \
JSON dict with a "type", or an XML file with a <bsdf> (FILE.xml, or FILE.xml#id to pick one \
of several)
    """
    if isinstance(text, dict):
        return _from_dict(text, base_dir)
    text = str(text).strip()
    if text in CATALOG:
        return Material(text, catalog()[text][0])
    if text.startswith("{"):
        try:
            spec = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError("material", text, f"valid JSON ({exc})") from None
        return _from_dict(spec, base_dir)
    path, _, wanted = text.rpartition("#") if ".xml#" in text.lower() else (text, "", "")
    if path.lower().endswith(".xml"):
        return _from_xml_file(text, path, wanted or None, base_dir)
    if _PLUGIN_NAME.match(text):
        return Material(text, {"type": text}, plugin_name=True)
    raise ParameterError("material", text, _ALLOWED)


def _from_dict(spec, base_dir=None):
    if is_xml_spec(spec) and set(spec) == {XML_KEY}:       # a Material.spec, round-tripped
        el = _parse_xml_text(spec[XML_KEY], "material")
        return Material(el.get("type", "bsdf"), dict(spec))
    if not isinstance(spec, dict) or not isinstance(spec.get("type"), str):
        raise ParameterError("material", spec, "a dict with a string \"type\" key")
    args = ", ".join(f"{k}={v}" for k, v in spec.items() if k != "type" and
                     not isinstance(v, dict))       # named as written (a file as given)
    spec = _absolute_files(spec, base_dir)
    return Material(f"{spec['type']}({args})" if args else spec["type"], spec)


def _parse_xml_text(text, label):
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise ParameterError("material", label, f"well-formed XML (line {line}, column "
                                                f"{col + 1}: {_xml_reason(exc)})") from None


def _xml_reason(exc):
    return re.sub(r":\s*line \d+, column \d+$", "", str(exc))


def _from_xml_file(text, path, wanted, base_dir):
    full = path if os.path.isabs(path) or base_dir is None else os.path.join(base_dir, path)
    if not os.path.isfile(full):
        where = f" (relative to {base_dir})" if base_dir and not os.path.isabs(path) else ""
        raise ParameterError("material", text, f"an existing XML file{where}")
    try:
        root = ET.parse(full).getroot()
    except ET.ParseError as exc:
        line, col = exc.position
        raise ParameterError("material", text, f"a well-formed XML file ({full}, line {line}, "
                                               f"column {col + 1}: {_xml_reason(exc)})") from None
    version = root.get("version")
    if version is not None and _version_tuple(version) < (2,):
        raise ParameterError("material", text, f"Mitsuba 2/3 XML (version >= 2.0.0; this "
                             f"file says version=\"{version}\", whose camelCase parameter "
                             f"names Mitsuba 3 only upgrades in whole scenes: rename them "
                             f"to snake_case and write version=\"3.0.0\")")
    if root.tag == "bsdf":
        tops = [root]
    elif root.tag == "scene":
        tops = [el for el in root if el.tag == "bsdf"]
    else:
        raise ParameterError("material", text, f"an XML file whose root is <bsdf> or <scene> "
                                               f"(this one's is <{root.tag}>)")
    ids = [el.get("id") or "(no id)" for el in tops]
    if wanted is not None:
        found = [el for el in root.iter("bsdf") if el.get("id") == wanted]
        if not found:
            raise ParameterError("material", text, f"FILE.xml#id with the id of a <bsdf> in "
                                                   f"{path}: {', '.join(ids) or '(none)'}")
        el = found[0]
    elif len(tops) == 1:
        el = tops[0]
    elif not tops:
        raise ParameterError("material", text, f"an XML file with a top-level <bsdf> ({path}"
                                               f" has none; name a nested one as FILE.xml#id)")
    else:
        raise ParameterError("material", text, f"one <bsdf>, or FILE.xml#id to pick one: "
                                               f"{path} has {len(tops)}, ids "
                                               f"{', '.join(ids)}")
    el = copy.deepcopy(el)
    for attr in ("version", "id", "name"):
        el.attrib.pop(attr, None)
    folder = os.path.dirname(os.path.abspath(full))
    for node in el.iter("string"):              # texture files, relative to the XML file
        value = node.get("value", "")
        if node.get("name") == "filename" and value and not os.path.isabs(value) \
                and "$" not in value:
            node.set("value", os.path.join(folder, value))
    name = os.path.splitext(os.path.basename(path))[0] + (f"#{wanted}" if wanted else "")
    return Material(name, {XML_KEY: ET.tostring(el, encoding="unicode")})


def _version_tuple(text):
    try:
        return tuple(int(x) for x in text.split("."))
    except ValueError:
        return (3,)
