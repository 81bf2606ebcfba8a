"""The model registry: what each reflectance model is, in one entry.

An entry (:class:`~.base.Model`, one module each: :mod:`.lambert`,
:mod:`.orennayar`, :mod:`.phong`, :mod:`.blinnphong`, :mod:`.ward`,
:mod:`.ashikhminshirley`, :mod:`.cooktorrance`, :mod:`.mitsuba_builtin`)
says everything brdfkit asks of a model: its plugin, family (empirical /
physically based) and lobe (diffuse / mirror-lobe / half-vector / microfacet);
its parameters with types, ranges and sweep axes; its sampling strategies; its
stability sweeps; its catalog presets; how to fit it; how its albedo relates to
its parameters.  The catalog (:mod:`brdfkit.materials`), the XML writer and the
studies ask the registry and never name a model.  Adding a model is a plugin
module, an entry here (a module of this package with ``MODEL``, found by its name;
or :func:`register` from elsewhere) and its physics tests.

>>> get("blinnphong").lobe
'half-vector'
>>> [m.name for m in models(family="physically based")]
['orennayar', 'roughconductor', 'roughplastic', 'cooktorrance']
>>> model_of({"type": "roughconductor", "alpha": 0.2}).name
'roughconductor'
>>> model_of({"type": "conductor"}) is None
True
"""

import importlib
import pkgutil
import xml.etree.ElementTree as ET

from ..errors import ParameterError
from . import blinnphong, lambert, mitsuba_builtin, orennayar, phong
from .base import (FAMILIES, LOBES, RGB_VARIANTS_KEY, FitParam, FitSpec, Model, Parameter,
                   Preset, Sweep)

__all__ = ["Model", "Parameter", "Preset", "Sweep", "FitSpec", "FitParam", "FAMILIES",
           "LOBES", "register", "get", "models", "model_of", "params_of", "presets",
           "fittable", "is_microfacet", "DEFAULT_FIT", "float_names", "strategies", "sweeps"]

_REGISTRY = {}
#: The model ``brdfkit study fit`` fits when no ``--model`` is given.
DEFAULT_FIT = "phong"


def register(model):
    """Add ``model`` (a :class:`~.base.Model`); its name and its presets' names must be
    new.  Returns it."""
    if model.name in _REGISTRY:
        raise ValueError(f"model {model.name!r} is already registered")
    taken = {p.name for m in _REGISTRY.values() for p in m.presets}
    clash = [p.name for p in model.presets if p.name in taken]
    if clash:
        raise ValueError(f"preset {clash[0]!r} of model {model.name!r} is already a preset")
    _REGISTRY[model.name] = model
    return model


def _discovered():
    """The entries of this package's other modules (``MODEL`` or ``MODELS``), in module
    name order: a new model is a new module here, and nothing else to edit."""
    known = {"base", "metals", "lambert", "orennayar", "mitsuba_builtin", "phong",
             "blinnphong"}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name not in known and not info.name.startswith("_"):
            module = importlib.import_module(f"{__name__}.{info.name}")
            yield from getattr(module, "MODELS", (getattr(module, "MODEL", None),))


# the first entries in the order the catalog has always listed them, then the rest
for _m in (lambert.MODEL, orennayar.MODEL, mitsuba_builtin.DIFFUSE, phong.MODEL,
           blinnphong.MODEL, *mitsuba_builtin.MODELS[1:], *_discovered()):
    if _m is not None:
        register(_m)


def get(name):
    """The registered model called ``name``, or ParameterError listing them."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ParameterError("model", name, "a registered model: " +
                             ", ".join(_REGISTRY)) from None


def models(family=None, lobe=None):
    """Registered models in registry order, optionally of one family / lobe."""
    return [m for m in _REGISTRY.values()
            if (family is None or m.family == family) and (lobe is None or m.lobe == lobe)]


def fittable(family=None):
    """Models (of ``family``, if given) with a fit description: what ``brdfkit study fit
    --model`` and a spec's ``[pairs] models`` accept."""
    return [m for m in models(family) if m.fit is not None]


def _plugin_type(spec):
    if isinstance(spec, dict) and "type" in spec:
        return spec["type"]
    if isinstance(spec, dict) and "bsdf_xml" in spec:
        return ET.fromstring(spec["bsdf_xml"]).get("type")
    return None


def model_of(material):
    """The model of a :class:`~brdfkit.materials.Material` or spec dict (by its plugin
    type), or None for a BSDF the registry does not describe."""
    spec = getattr(material, "spec", material)
    kind = _plugin_type(spec)
    return next((m for m in _REGISTRY.values() if m.plugin == kind), None)


def params_of(material):
    """The parameters a material sets, as a dict (numbers, strings, nested dicts):
    the dict form's keys, or the XML form's ``float``/``string``/``boolean``/``rgb``
    children (nested plugins left out)."""
    spec = getattr(material, "spec", material)
    if not (isinstance(spec, dict) and "bsdf_xml" in spec and "type" not in spec):
        return {k: v for k, v in spec.items() if k not in ("type", RGB_VARIANTS_KEY)}
    out = {}
    for el in ET.fromstring(spec["bsdf_xml"]):
        name, value = el.get("name"), el.get("value")
        if name is None or value is None:
            continue
        if el.tag in ("float", "integer"):
            out[name] = float(value)
        elif el.tag == "boolean":
            out[name] = value.lower() == "true"
        elif el.tag == "string":
            out[name] = value
        elif el.tag == "rgb":
            out[name] = {"type": "rgb", "value": [float(v) for v in
                                                   value.replace(",", " ").split()]}
    return out


def roughness_of(material):
    """The microfacet roughness of a material whose model has one (``alpha``), else
    None."""
    model = model_of(material)
    if model is None or model.roughness is None:
        return None
    value = params_of(material).get(model.roughness)
    if value is None:
        value = model.parameter(model.roughness).default
    return float(value) if isinstance(value, (int, float)) else None


def is_microfacet(material, layered=False):
    """Whether a material's model is a physically based microfacet model (with
    ``layered``: also one with a diffuse base under its lobe, like roughplastic)."""
    m = model_of(material)
    return bool(m and m.family == "physically based" and m.lobe == "microfacet" and
                (layered or not m.layered))


def model_for_file(path):
    """``(model, parameter name)`` of the registered model whose plugin reads ``path`` (by
    its ending, :attr:`~.base.Model.file_extensions`), or None."""
    for m in _REGISTRY.values():
        if any(str(path).endswith(e) for e in m.file_extensions):
            name = next(p.name for p in m.parameters if p.kind == "file")
            return m, name
    return None


def presets():
    """Every model's presets in registry order: ``[(model, preset)]``."""
    return [(m, p) for m in _REGISTRY.values() for p in m.presets]


def float_names():
    """Numeric parameter names of every model (written as XML ``<float>``)."""
    return set().union(*(m.float_names() for m in _REGISTRY.values()))


def strategies():
    """``{plugin: {strategy: {parameter: value}}}`` for the models whose plugins take
    their own sampling strategy."""
    return {m.plugin: dict(m.strategies) for m in _REGISTRY.values() if m.strategies}


def sweeps():
    """``{label: (model, sweep)}`` of every model's stability sweeps."""
    return {s.label: (m, s) for m in _REGISTRY.values() for s in m.sweeps}
