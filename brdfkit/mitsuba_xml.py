"""Writing ``mi.load_dict`` BSDF dicts as Mitsuba XML elements.

Scenes are XML files (they open in plain Mitsuba), and a material given as a
dict is put into them as XML.  This covers what BSDF dicts hold: nested
plugins (BSDFs and textures), ``rgb`` and ``spectrum`` values, floats,
integers, booleans and strings.

>>> from xml.etree.ElementTree import tostring
>>> tostring(bsdf_element({"type": "phong", "exponent": 40,
...     "diffuse_reflectance": {"type": "rgb", "value": [0.2, 0.4, 0.6]}})).decode()
'<bsdf type="phong"><float name="exponent" value="40" /><rgb name="diffuse_reflectance" \
value="0.2, 0.4, 0.6" /></bsdf>'

A material read from an XML file (``{"bsdf_xml": ...}``) goes in as its own element.
"""

import xml.etree.ElementTree as ET

from .errors import ParameterError

TEXTURE_TYPES = {"bitmap", "checkerboard", "mesh_attribute", "volume", "srgb", "regular",
                 "irregular", "blackbody", "d65", "uniform"}


def _value_element(name, value):
    if isinstance(value, bool):
        return ET.Element("boolean", name=name, value="true" if value else "false")
    if isinstance(value, int):
        return ET.Element("float" if name in _float_names() else "integer", name=name,
                          value=str(value))
    if isinstance(value, float):
        return ET.Element("float", name=name, value=repr(value))
    if isinstance(value, str):
        return ET.Element("string", name=name, value=value)
    if isinstance(value, dict):
        kind = value.get("type")
        if kind == "rgb":
            v = value.get("value")
            v = [v] * 3 if isinstance(v, (int, float)) else list(v)
            return ET.Element("rgb", name=name, value=", ".join(repr(float(x)) for x in v))
        if kind == "spectrum":
            v = value.get("value")
            text = repr(float(v)) if isinstance(v, (int, float)) else \
                ", ".join(f"{w}:{x}" for w, x in v)
            return ET.Element("spectrum", name=name, value=text)
        tag = "texture" if kind in TEXTURE_TYPES else "bsdf"
        return plugin_element(tag, value, name=name)
    raise ParameterError(f"material parameter {name!r}", value,
                         "a number, boolean, string or nested plugin dict")


# Parameters that are floats even when written as integers in a dict: every registered
# model's numeric parameters (brdfkit.models), and those of Mitsuba's plugins that
# nest others (blendbsdf's weight, textures' scale and value, plastics' sampling weight).
_GENERIC_FLOATS = {"weight", "scale", "value", "specular_sampling_weight", "eta", "k",
                   "int_ior", "ext_ior"}


def _float_names():
    from . import models
    return models.float_names() | _GENERIC_FLOATS


def plugin_element(tag, spec, name=None, id=None):
    """An XML element for the plugin dict ``spec`` (which must have a "type")."""
    if not isinstance(spec, dict) or "type" not in spec:
        raise ParameterError("material", spec, "a dict with a \"type\" key")
    attrs = {"type": spec["type"]}
    if name:
        attrs["name"] = name
    if id:
        attrs["id"] = id
    el = ET.Element(tag, attrs)
    for key, value in spec.items():
        if key != "type":
            el.append(_value_element(key, value))
    return el


def bsdf_element(spec, id=None):
    """The ``<bsdf>`` element for a material spec: a BSDF dict, or the XML form
    ``{"bsdf_xml": "<bsdf ...>"}`` of :class:`brdfkit.materials.Material` (the element
    as written, without its ``version`` attribute; ``id`` replaces its id).

    >>> ET.tostring(bsdf_element({"bsdf_xml": '<bsdf type="diffuse" version="3.0.0" '
    ...                        'id="mine"/>'}, id="material")).decode()
    '<bsdf type="diffuse" id="material" />'
    """
    from .materials import XML_KEY, is_xml_spec
    if is_xml_spec(spec):
        el = ET.fromstring(spec[XML_KEY])
        for attr in ("version", "id", "name"):
            el.attrib.pop(attr, None)
        if id:
            el.set("id", id)
        return el
    return plugin_element("bsdf", spec, id=id)
