"""The base of the studies' typed configurations.

A study's ``Config`` is a :func:`dataclasses.dataclass` subclass of :class:`StudyConfig`
with typed fields and defaults.  :meth:`StudyConfig.check` raises
:class:`~brdfkit.errors.ParameterError` naming the parameter for a bad value (each
study adds its ranges in ``_check``); :meth:`StudyConfig.from_settings` builds the
configuration a report runs from its spec's table ``[studies.NAME]``: keys are the
field names, values are converted to the fields' types (a material is written as on
the command line, or as a ``{name = "...", bsdf = ...}`` table), and what the table
leaves out is the study's ``report_defaults(materials)``, then the field's default.

How a message names a parameter: ``studies.NAME.field`` for a report spec (the
``prefix``), ``--field-name`` for the command line (prefix ``"--"``), the bare field
name for the library (no prefix).
"""

import dataclasses
import math
import typing

from ..errors import ParameterError
from ..materials import Material, resolve


def param_name(prefix, field):
    """The name a message gives ``field`` (see the module's docstring)."""
    if not prefix:
        return field
    if prefix == "--":
        return "--" + field.replace("_", "-")
    return f"{prefix}.{field}"


def as_material(value, name="material", base_dir=None):
    """A :class:`~brdfkit.materials.Material` from a setting: a Material, a string for
    :func:`~brdfkit.materials.resolve`, a ``{name, bsdf}`` table (as a report spec's
    ``materials`` entries), or ``{fit = MODEL, to = MATERIAL}`` (optionally with
    ``name``): the model fitted to that material in BRDF space
    (:func:`~.fit_brdf.fitted_material`, named "MODEL fitted to MATERIAL")."""
    if isinstance(value, Material):
        return value
    try:
        if isinstance(value, dict) and set(value) in ({"fit", "to"}, {"fit", "to", "name"}):
            from .fit_brdf import fit_model, fitted_material, need_variant
            fit_model(value["fit"])
            need_variant()
            ref = as_material(value["to"], name, base_dir)
            require_lobe(name, ref)
            return fitted_material(value["fit"], ref, value.get("name"))
        if isinstance(value, dict) and set(value) == {"name", "bsdf"}:
            m = resolve(value["bsdf"], base_dir)
            m.name = str(value["name"])
            return m
        if isinstance(value, str):
            return resolve(value, base_dir)
    except ParameterError as exc:
        raise ParameterError(name, exc.value, exc.allowed) from None
    raise ParameterError(name, value, "a material (as on the command line: a catalog name, "
                                      "plugin name, inline JSON, FILE.xml or FILE.xml#id), "
                                      'a table {name = "...", bsdf = ...} or a table '
                                      '{fit = "model", to = "material"}')


def material_table(material):
    """The self-contained ``{name, bsdf}`` table of a Material (it resolves anywhere)."""
    return {"name": material.name, "bsdf": material.spec}


def _describe(hint):
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union:
        return " or ".join(_describe(a) for a in args if a is not type(None))
    if origin in (tuple, list):
        return f"a list of {_describe(args[0]).replace('a ', '', 1).replace('an ', '', 1)}s"
    if origin is dict:
        return f"a table {{name = {_describe(args[1])}}}"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            Material: "a material"}.get(hint, str(hint))


def coerce(hint, value, name, base_dir=None):
    """``value`` (from TOML) as the type ``hint``; ParameterError naming ``name`` if it
    is not one."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union:
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(a, value, name, base_dir)
            except ParameterError:
                pass
        raise ParameterError(name, value, _describe(hint))
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(name, value, _describe(hint))
        return tuple(coerce(args[0], v, name, base_dir) for v in value)
    if origin is dict:
        if not isinstance(value, dict):
            raise ParameterError(name, value, _describe(hint))
        return {str(k): coerce(args[1], v, f"{name}.{k}", base_dir) for k, v in value.items()}
    if hint is Material:
        return as_material(value, name, base_dir)
    ok = {bool: lambda v: isinstance(v, bool),
          int: lambda v: isinstance(v, int) and not isinstance(v, bool),
          float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
          str: lambda v: isinstance(v, str)}.get(hint, lambda v: True)
    if not ok(value):
        raise ParameterError(name, value, _describe(hint))
    return float(value) if hint is float else value


class StudyConfig:
    """Base of every study's ``Config`` dataclass (see the module's docstring)."""

    #: The study's name (``studies.NAME`` in a report spec).
    NAME = ""

    def check(self, prefix=None):
        """Raise ParameterError, naming the parameter and what is allowed, for the first
        bad value; returns the config."""
        self._check(lambda field: param_name(prefix, field))
        return self

    def _check(self, p):
        """The study's own checks; ``p(field)`` is the name to give a field."""

    @classmethod
    def report_defaults(cls, materials, settings):
        """``{field: value}``: what a report runs when its table leaves a field out,
        chosen from the report's ``materials`` and the table's own ``settings`` (already
        converted; fields not named take their default)."""
        return {}

    @classmethod
    def from_settings(cls, settings, materials, seed, prefix=None, base_dir=None):
        """The config a report runs from its ``[studies.NAME]`` table ``settings``, its
        ``materials`` (Material objects) and ``seed`` (the default of ``seed``); checked.
        Relative XML paths in material settings are relative to ``base_dir``."""
        prefix = prefix or f"studies.{cls.NAME}"
        if not isinstance(settings, dict):
            raise ParameterError(prefix, settings, "a table of the study's settings")
        hints = typing.get_type_hints(cls)
        keys = [f.name for f in dataclasses.fields(cls)]
        for key in settings:
            if key not in keys:
                raise ParameterError(f"{prefix}.{key}", settings[key],
                                     "one of the keys " + ", ".join(keys))
        given = {k: coerce(hints[k], v, f"{prefix}.{k}", base_dir)
                 for k, v in settings.items()}
        values = {"seed": seed, **cls.report_defaults(materials, given), **given}
        return cls(**values).check(prefix)

    #: Fields whose materials must have a lobe (fit and tabulate them): checked when
    #: a report's spec is read (:func:`require_lobe`).
    LOBED = ()

    def lobed_materials(self):
        """``(field, Material)`` of every material that must have a lobe."""
        return [(f, m) for f in self.LOBED for m in getattr(self, f)]

    def material_fields(self):
        """``(field, Material)`` of every Material the config holds, in field order."""
        out = []
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out += [(f.name, v) for v in (value if isinstance(value, tuple) else (value,))
                    if isinstance(v, Material)]
        return out

    def all_materials(self):
        """Every Material the config holds, in field order (to load them first)."""
        return [m for _, m in self.material_fields()]

    def portable_settings(self, settings):
        """``settings`` with every material setting replaced by its self-contained
        ``{name, bsdf}`` table (so that it resolves in any process, and a changed XML
        file changes the report's job hash)."""
        out = dict(settings)
        for key in settings:
            value = getattr(self, key)
            if isinstance(value, Material):
                out[key] = material_table(value)
            elif isinstance(value, tuple) and value and all(isinstance(v, Material)
                                                            for v in value):
                out[key] = [material_table(v) for v in value]
        return out


def check_int(p, field, value, lo, hi=None):
    """ParameterError unless ``value`` is an integer in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int) or value < lo or \
            (hi is not None and value > hi):
        raise ParameterError(p(field), value, f"an integer >= {lo}" if hi is None
                             else f"an integer in [{lo}, {hi}]")


def check_number(p, field, value, lo=0.0, hi=float("inf"), allowed=None):
    """ParameterError unless ``value`` is a real number in the open interval (lo, hi)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not lo < value < hi:
        raise ParameterError(p(field), value, allowed or f"a number in ({lo:g}, {hi:g})")


def require_lobe(field, material):
    """ParameterError naming ``field`` when ``material`` (loaded now) has only delta
    components: a mirror or a smooth dielectric has no lobe to fit or tabulate."""
    import mitsuba as mi
    flags = int(material.load().m_flags)
    if flags & int(mi.BSDFFlags.Delta) and not flags & int(mi.BSDFFlags.Smooth):
        raise ParameterError(field, material.name, "a BSDF with a lobe (this one has only "
                                                   "delta components: no lobe to fit or "
                                                   "tabulate)")


def check_scene(p, field, scene):
    """ParameterError naming ``field`` unless ``scene`` is a scene name or file."""
    from ..scenes import path_of
    if not isinstance(scene, str) or not scene:
        raise ParameterError(p(field), scene, "a scene name (brdfkit scenes) or XML file")
    try:
        path_of(scene)
    except ParameterError as exc:
        raise ParameterError(p(field), scene, exc.allowed) from None


def pm(value, spread, unit=""):
    """``value ± spread`` with the spread to one significant digit and the value to the
    same decimal place (no more digits than the spread supports); the value to two
    significant digits without a spread; "-" for no value.

    >>> pm(0.012345, 0.0021, " s"), pm(3.14159, None), pm(None, 1)
    ('0.012 ± 0.002 s', '3.1', '-')
    >>> pm(1.2345, 0.096), pm(1234, 96), pm(-0.0001, 0.002), pm(234.5, None)
    ('1.2 ± 0.1', '1200 ± 100', '0.000 ± 0.002', '230')
    """
    if value is None or not math.isfinite(value):
        return "-"
    if spread is None or not math.isfinite(spread) or spread <= 0:
        return f"{float(f'{value:.2g}'):g}{unit}"          # 234 -> 230, not 2.3e+02
    place = -int(math.floor(math.log10(spread)))
    if round(spread, place) >= 10.0 ** (1 - place):     # 0.096 rounds to 0.1: one digit less
        place -= 1
    v, s = round(value, place) + 0.0, round(spread, place)      # + 0.0: no "-0"
    return f"{v:.{max(place, 0)}f} ± {s:.{max(place, 0)}f}{unit}"
