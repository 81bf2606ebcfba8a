"""Phong's mirror-direction lobe (brdfkit's ``phong`` plugin) in three forms:
``normalized`` (Lafortune & Willems 1994), ``brdf`` (the naive transcription),
``lighting`` (the lecture's lighting equation).

Fitting.  Walter et al. (2007) map a Blinn-Phong exponent n_h to Beckmann
roughness, alpha = sqrt(2 / (n_h + 2)); a lobe about the mirror direction is
about four times narrower in exponent (near normal incidence the deviation from
the mirror direction is twice the half-vector's angle), so n = n_h / 4 =
(alpha^-2 - 1) / 2 (see :mod:`brdfkit.studies.fit`).

References: B. T. Phong, "Illumination for computer generated pictures",
CACM 1975.  E. Lafortune, Y. Willems, "Using the modified Phong reflectance
model for physically based rendering", 1994.
"""

import math

from .base import (RGB_VARIANTS_KEY, FitParam, FitSpec, Model, Parameter, Preset, Sweep, mean,
                   rgb, scaled)
from .metals import F0_RGB, f0_texture

EXPONENTS = (1.0, 5.0, 30.0, 150.0, 1e3, 5e3, 3e4, 1e5)


def gold_ks():
    """ks of the gold presets: Au's F0 spectrum, its RGB in RGB variants
    (:mod:`.metals`)."""
    return {"specular_reflectance": f0_texture("Au"),
            RGB_VARIANTS_KEY: {"specular_reflectance": rgb(*F0_RGB["Au"])}}


def mirror_exponent(alpha):
    """Phong (mirror-lobe) exponent for microfacet roughness ``alpha``.

    >>> round(mirror_exponent(0.1), 3)
    49.5
    """
    return (alpha ** -2 - 1) / 2


def specular_factor(form, n):
    """The specular albedo at normal incidence per unit ks of ``form``, relative to
    ``normalized`` (whose is 1): ks in that form is ks_normalized / factor.

    >>> round(specular_factor("brdf", 0.0), 6) == round(math.pi, 6)
    True
    """
    return {"normalized": 1.0, "brdf": 2 * math.pi / (n + 2),
            "lighting": 2 / (n + 2)}[form]


def _albedo(p):
    kd, ks = mean(p.get("diffuse_reflectance", 0.5)), mean(p.get("specular_reflectance", 0.2))
    if kd is None or ks is None:
        return None
    return kd + ks * specular_factor(p.get("form", "normalized"), float(p.get("exponent", 30)))


def _equivalents(p):
    """The same lobe in the other two forms, ks rescaled so that the specular term
    equals this form's at normal incidence (the ``lighting`` form only there: it is
    another BRDF elsewhere)."""
    form, n = p.get("form", "normalized"), float(p.get("exponent", 30))
    out = []
    for other in ("normalized", "brdf", "lighting"):
        if other != form:
            k = specular_factor(form, n) / specular_factor(other, n)
            out.append((other, {**p, "form": other, "specular_reflectance":
                                scaled(p.get("specular_reflectance", 0.2), k)}))
    return out


_PHONG = {"exponent": 40, "diffuse_reflectance": 0.5, "specular_reflectance": 0.3}

#: The parameters, strategies and fit that Phong and Blinn-Phong share: a diffuse term
#: plus a cos^n lobe (about the mirror direction or the half vector).
REFLECTANCES = (Parameter("diffuse_reflectance", "color", 0.5, "kd", low=0.0),
                Parameter("specular_reflectance", "color", 0.2, "ks", low=0.0))
EXPONENT = Parameter("exponent", "float", 30.0, "n", low=0.0, high=3.4e38, sweep=EXPONENTS)
SAMPLING = Parameter("sampling", "string", "mixture", "the sampling strategy",
                     choices=("mixture", "cosine", "uniform"))
STRATEGIES = {"lobe": {"sampling": "mixture"}, "cosine": {"sampling": "cosine"},
              "uniform": {"sampling": "uniform"}}


def lobe_fit(initial_exponent, from_roughness, prediction, fixed=None):
    """The fit of a diffuse + cos^n lobe model: (n, ks, kd), n on a log scale in
    [1, 1e5], kd + ks <= 1, kd fitted only when asked."""
    return FitSpec(
        free=(FitParam("exponent", "exponent", 1.0, 1e5, "log", initial_exponent),
              FitParam("specular_reflectance", "specular_reflectance.value", 0.0, 1.0),
              FitParam("diffuse_reflectance", "diffuse_reflectance.value", 0.0, 1.0)),
        fixed=fixed or {}, optional=("diffuse_reflectance",),
        budget=("specular_reflectance", "diffuse_reflectance"),
        from_roughness=from_roughness, prediction=prediction)


MODEL = Model(
    name="phong", plugin="phong", family="empirical", lobe="mirror-lobe",
    description="Phong: cos^n lobe about the mirror direction (brdfkit plugin)",
    references="Phong, CACM 1975; Lafortune & Willems 1994",
    parameters=(*REFLECTANCES, EXPONENT,
                Parameter("form", "string", "normalized", "normalisation",
                          choices=("normalized", "brdf", "lighting")),
                SAMPLING),
    strategies=STRATEGIES,
    sweeps=tuple(Sweep(f"phong {form} / {name}", "exponent",
                       {"form": form, "sampling": sampling})
                 for form, name, sampling in (
                     ("normalized", "lobe", "mixture"), ("normalized", "cosine", "cosine"),
                     ("normalized", "uniform", "uniform"), ("brdf", "lobe", "mixture"),
                     ("lighting", "lobe", "mixture"))),
    presets=(
        Preset("phong-normalized", {"form": "normalized", **_PHONG},
               "Phong, Lafortune-Willems normalised, n = 40, kd 0.5, ks 0.3"),
        Preset("phong-brdf", {"form": "brdf", **_PHONG},
               "Phong, naive BRDF transcription, n = 40, kd 0.5, ks 0.3"),
        Preset("phong-lighting", {"form": "lighting", **_PHONG},
               "Phong, the lecture's lighting equation, n = 40, kd 0.5, ks 0.3"),
        Preset("phong-gold", {"form": "normalized", "exponent": mirror_exponent(0.2),
                              "diffuse_reflectance": 0.0, **gold_ks()},
               "Phong normalised in gold's colour: ks = Au's F0 (spectral), n = 12 "
               "(mirror-lobe match of alpha 0.2)"),
    ),
    fit=lobe_fit(30.0, lambda alpha: {"exponent": mirror_exponent(alpha)},
                 "n = (alpha^-2 - 1)/2 (Walter's mapping for a mirror lobe)",
                 fixed={"form": "normalized"}),
    albedo=_albedo, equivalents=_equivalents,
)
