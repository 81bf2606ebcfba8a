"""The material catalog, and turning what a user typed into a Mitsuba BSDF.

A material is named three ways (:func:`resolve`):

* a catalog name, e.g. ``phong-normalized`` (``brdfkit materials`` lists them);
* an inline JSON dict in ``mi.load_dict`` form, e.g. ``'{"type": "phong", "exponent": 100}'``;
* a path to an XML file holding one ``<bsdf>``.

Catalog decisions, each measured with ``brdfkit check`` on Mitsuba 3.9.1:

* microfacet presets use ``material="none"`` (Fresnel = 1), so that their
  energy loss is the masking-shadowing loss alone;
* Beckmann presets use ``sample_visible=false``: Mitsuba 3.9.1's Beckmann
  visible-normal sampler is approximate, and at incidence >= 77 degrees its
  samples disagree with its ``pdf()`` by many standard errors (brdfkit's energy
  check flags it); GGX's visible-normal sampler is exact and is kept;
* ``roughplastic`` uses GGX for the same reason.
"""

import json
import os

from .errors import ParameterError

CATALOG = {
    "lambert": ({"type": "lambert", "reflectance": 0.8},
                "Lambert (brdfkit plugin), reflectance 0.8"),
    "phong-normalized": ({"type": "phong", "form": "normalized", "exponent": 40,
                          "diffuse_reflectance": 0.5, "specular_reflectance": 0.3},
                         "Phong, Lafortune-Willems normalised, n = 40, kd 0.5, ks 0.3"),
    "phong-brdf": ({"type": "phong", "form": "brdf", "exponent": 40,
                    "diffuse_reflectance": 0.5, "specular_reflectance": 0.3},
                   "Phong, naive BRDF transcription, n = 40, kd 0.5, ks 0.3"),
    "phong-lighting": ({"type": "phong", "form": "lighting", "exponent": 40,
                        "diffuse_reflectance": 0.5, "specular_reflectance": 0.3},
                       "Phong, the lecture's lighting equation, n = 40, kd 0.5, ks 0.3"),
    "diffuse": ({"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.8, 0.8]}},
                "Mitsuba's diffuse, reflectance 0.8"),
    "ggx-0.1": ({"type": "roughconductor", "distribution": "ggx", "alpha": 0.1,
                 "material": "none"}, "Mitsuba roughconductor, GGX, alpha 0.1, F = 1"),
    "ggx-0.3": ({"type": "roughconductor", "distribution": "ggx", "alpha": 0.3,
                 "material": "none"}, "Mitsuba roughconductor, GGX, alpha 0.3, F = 1"),
    "beckmann-0.1": ({"type": "roughconductor", "distribution": "beckmann", "alpha": 0.1,
                      "material": "none", "sample_visible": False},
                     "Mitsuba roughconductor, Beckmann, alpha 0.1, F = 1"),
    "beckmann-0.3": ({"type": "roughconductor", "distribution": "beckmann", "alpha": 0.3,
                      "material": "none", "sample_visible": False},
                     "Mitsuba roughconductor, Beckmann, alpha 0.3, F = 1"),
    "roughplastic": ({"type": "roughplastic", "distribution": "ggx", "alpha": 0.1},
                     "Mitsuba roughplastic, GGX, alpha 0.1 (default colours)"),
}


def catalog():
    """``{name: (dict, description)}``, copies safe to modify."""
    return {k: (json.loads(json.dumps(d)), text) for k, (d, text) in CATALOG.items()}


class Material:
    """A resolved material: a display ``name``, its ``spec`` and how to load it.

    ``spec`` is a ``mi.load_dict`` dict, or ``{"xml": path}`` for an XML file.
    """

    def __init__(self, name, spec):
        self.name, self.spec = name, spec

    def load(self):
        """The Mitsuba BSDF (needs the variant set and plugins registered)."""
        import mitsuba as mi
        try:
            if "xml" in self.spec:
                return mi.load_file(self.spec["xml"])
            return mi.load_dict(self.spec)
        except Exception as exc:        # Mitsuba wraps plugin errors in RuntimeError
            raise ParameterError("material", self.name, _load_error_hint(exc)) from None

    def __repr__(self):
        return f"Material({self.name!r}, {self.spec!r})"


def _load_error_hint(exc):
    text = str(exc).strip().splitlines()
    last = [t for t in text if t.strip()][-1] if text else str(exc)
    return f"a loadable BSDF; Mitsuba said: {last.strip()}"


def resolve(text):
    """A :class:`Material` from a catalog name, inline JSON dict or XML path.

    >>> resolve("phong-brdf").spec["form"]
    'brdf'
    >>> resolve('{"type": "phong", "exponent": 5}').name
    'phong(exponent=5)'
    >>> resolve("no-such-thing")
    Traceback (most recent call last):
    ...
    brdfkit.errors.ParameterError: material='no-such-thing' is not allowed: material must be \
a catalog name (lambert, phong-normalized, phong-brdf, phong-lighting, diffuse, ggx-0.1, \
ggx-0.3, beckmann-0.1, beckmann-0.3, roughplastic), an inline JSON dict with a "type", or \
a path to an XML file with one <bsdf>
    """
    if isinstance(text, dict):
        return _from_dict(text)
    text = str(text).strip()
    if text in CATALOG:
        return Material(text, catalog()[text][0])
    if text.startswith("{"):
        try:
            spec = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError("material", text, f"valid JSON ({exc})") from None
        return _from_dict(spec)
    if text.lower().endswith(".xml"):
        if not os.path.isfile(text):
            raise ParameterError("material", text, "an existing XML file")
        return Material(os.path.splitext(os.path.basename(text))[0],
                        {"xml": os.path.abspath(text)})
    raise ParameterError("material", text, "a catalog name (" + ", ".join(CATALOG) +
                         "), an inline JSON dict with a \"type\", or a path to an XML "
                         "file with one <bsdf>")


def _from_dict(spec):
    if not isinstance(spec, dict) or not isinstance(spec.get("type"), str):
        raise ParameterError("material", spec, "a dict with a string \"type\" key")
    args = ", ".join(f"{k}={v}" for k, v in spec.items() if k != "type" and
                     not isinstance(v, dict))
    return Material(f"{spec['type']}({args})" if args else spec["type"], spec)
