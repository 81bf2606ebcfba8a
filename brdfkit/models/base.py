"""What a model is: the records one registry entry is made of.

A :class:`Model` says, for one Mitsuba BSDF plugin, everything the rest of
brdfkit asks of it: its parameters (types, ranges, the values a sweep uses),
its sampling strategies, the stability study's sweeps, its catalog presets, how
to fit it to a reference (:class:`FitSpec`) and how its albedo relates to its
parameters.  Entries live one per module in this package; see
:mod:`brdfkit.models`.
"""

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

FAMILIES = ("empirical", "physically based", "measured")
#: The key of a spec dict holding what replaces its parameters in RGB variants
#: (``None``: removed), e.g. a metal's RGB F0 where spectral variants take its
#: spectrum (:mod:`.metals`); :func:`brdfkit.materials.for_variant` applies it.
RGB_VARIANTS_KEY = "rgb_variants"
LOBES = ("diffuse", "mirror-lobe", "half-vector", "microfacet", "tabulated")


@dataclass(frozen=True)
class Parameter:
    """One parameter of a model's plugin.

    ``kind`` is ``"float"`` (a number), ``"color"`` (a float, an RGB triple, a
    spectrum or a texture), ``"string"`` (one of ``choices``), ``"boolean"`` or
    ``"file"`` (a path, resolved as Mitsuba resolves files; not traversed);
    ``low`` / ``high`` bound a number (``None``: unbounded), and ``sweep`` lists
    the values a parameter sweep uses (the stability study's axis).
    """
    name: str
    kind: str
    default: object
    doc: str
    low: Optional[float] = None
    high: Optional[float] = None
    choices: tuple = ()
    sweep: tuple = ()
    #: The parameter this one is given instead of (``sigma_prime`` for ``sigma``,
    #: ``alpha_u`` for ``alpha``): the plugin then takes and traverses this one.
    instead_of: str = ""

    @property
    def is_number(self):
        return self.kind in ("float", "color")

    def allowed(self):
        """The allowed values, in words (for messages and listings).

        >>> Parameter("alpha", "float", 0.1, "", low=0.0).allowed()
        'a number >= 0'
        >>> Parameter("form", "string", "a", "", choices=("a", "b")).allowed()
        'one of a, b'
        """
        if self.kind == "string":
            return "one of " + ", ".join(self.choices)
        if self.kind == "boolean":
            return "true or false"
        if self.kind == "file":
            return "the path of a file"
        what = "a number" if self.kind == "float" else "a number, RGB or texture"
        if self.low is not None and self.high is not None:
            return f"{what} in [{self.low:g}, {self.high:g}]"
        if self.low is not None:
            return f"{what} >= {self.low:g}"
        return what


@dataclass(frozen=True)
class Sweep:
    """One row group of the stability study: the model's BSDF with ``base``
    parameters, swept along the parameter ``axis``; ``label`` names it in
    figures and JSON (e.g. ``"phong normalized / lobe"``)."""
    label: str
    axis: str
    base: dict


@dataclass(frozen=True)
class Preset:
    """A catalog entry: ``name`` (what a user types), the parameters it sets
    (the plugin's defaults for the rest) and a one-line description."""
    name: str
    params: dict
    description: str


@dataclass(frozen=True)
class FitParam:
    """A free parameter of a fit.  ``scale`` is ``"log"`` (positive; the
    optimiser works on its logarithm) or ``"linear"``; ``low`` / ``high`` bound
    it; ``key`` is its ``mi.traverse`` key."""
    name: str
    key: str
    low: float
    high: float
    scale: str = "linear"
    initial: float = 0.5


@dataclass(frozen=True)
class FitSpec:
    """How to fit a model to a reference BSDF.

    ``fixed`` parameters are set on the fitted plugin and not fitted; ``free``
    are fitted; ``optional`` names free parameters fitted only when asked
    (``--fit-kd``) and otherwise held at 0.  ``budget`` names two free
    reflectances whose sum is kept <= 1 (energy conservation): the optimiser
    works on (s, t) in [0, 1]^2 with first = s t and second = s (1 - t).
    ``from_roughness(alpha)`` gives the parameters that correspond to a
    microfacet roughness (the starting guess, and the prediction a report shows
    beside the fitted values); ``prediction`` names that correspondence.
    """
    free: tuple
    fixed: dict = field(default_factory=dict)
    optional: tuple = ()
    budget: Optional[tuple] = None
    from_roughness: Optional[Callable] = None
    prediction: str = ""

    def param(self, name):
        return next(p for p in self.free if p.name == name)


@dataclass(frozen=True)
class Model:
    """One registry entry (see :mod:`brdfkit.models`).

    ``strategies`` maps a convergence strategy name (``lobe``, ``cosine``,
    ``uniform``) to the plugin parameters that select it; ``roughness`` names
    the parameter that is a microfacet roughness (``alpha``), if any;
    ``albedo(params)`` is the albedo at normal incidence (channel mean) in closed
    form and ``from_albedo(albedo, params)`` the parameters with that albedo
    (``None`` where the model has no closed form); ``equivalents(params)`` lists
    ``(label, params)`` of the same lobe written in the model's other forms.
    """
    name: str
    plugin: str
    family: str
    lobe: str
    description: str
    references: str = ""
    parameters: tuple = ()
    strategies: dict = field(default_factory=dict)
    sweeps: tuple = ()
    presets: tuple = ()
    fit: Optional[FitSpec] = None
    roughness: Optional[str] = None
    albedo: Optional[Callable] = None
    from_albedo: Optional[Callable] = None
    equivalents: Optional[Callable] = None
    builtin: bool = False
    layered: bool = False
    #: A spec that loads, for the contract suite, where the plugin's defaults alone do not
    #: (one that needs a file: ``example()`` writes it and returns the dict).
    example: Optional[Callable] = None
    #: The Mitsuba variants its plugin runs in (empty: every one), e.g. RGB only.
    variants: tuple = ()
    #: The file name endings its plugin reads (a measured model: ``(".binary",)``), so
    #: that a study given a file or a folder knows which model takes it.
    file_extensions: tuple = ()

    def __post_init__(self):
        if self.family not in FAMILIES:
            raise ValueError(f"model {self.name}: family must be one of {FAMILIES}")
        if self.lobe not in LOBES:
            raise ValueError(f"model {self.name}: lobe must be one of {LOBES}")

    @property
    def complexity(self):
        """The model's complexity rank, for "the simplest model that is enough":

        0. a constant BRDF, one albedo (Lambert, Mitsuba's ``diffuse``);
        1. an albedo and one lobe-shape parameter, no Fresnel: Oren-Nayar (roughness
           of a diffuse surface), Phong and Blinn-Phong (an exponent), the empirical
           lobes with a diffuse base;
        2. a microfacet model: a roughness, masking-shadowing and a Fresnel term of a
           (complex) index of refraction, layered ones included.

        The order is what a user pays in parameters to set and physics to trust, not
        render time (which ``select`` measures separately)."""
        if self.lobe == "tabulated":
            return 3          # measured data: a reference, never the simplest model
        if self.lobe == "microfacet":
            return 2
        return 0 if self.lobe == "diffuse" and self.family == "empirical" else 1

    def parameter(self, name):
        """The :class:`Parameter` called ``name`` (KeyError if there is none)."""
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(name)

    def spec(self, **params):
        """A ``mi.load_dict`` dict of this model with ``params``."""
        return {"type": self.plugin, **params}

    def float_names(self):
        """The names of its numeric parameters (floats in XML even when written
        as integers)."""
        return {p.name for p in self.parameters if p.is_number}


def mean(value):
    """The channel mean of a float or an RGB list (a dict texture: None)."""
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, dict) and value.get("type") == "rgb":
        value = value.get("value")
        return mean(value)
    if isinstance(value, (list, tuple)) and value:
        return sum(float(v) for v in value) / len(value)
    return None


def scaled(value, factor):
    """``value`` (a float, an RGB list or an ``rgb`` dict) times ``factor``."""
    if isinstance(value, dict) and value.get("type") == "rgb":
        return {**value, "value": scaled(value["value"], factor)}
    if isinstance(value, (list, tuple)):
        return [float(v) * factor for v in value]
    return float(value) * factor


def rgb(*values):
    """An ``rgb`` texture dict (a colour in presets)."""
    return {"type": "rgb", "value": [float(v) for v in values]}


LOG_FLOAT_MAX = math.log(3.4028234663852886e38)
