"""Oren-Nayar rough diffuse reflection (brdfkit's ``orennayar`` plugin), Fujii's
energy-bounded form by default, Oren & Nayar's qualitative model as ``form``.

The albedo at normal incidence is rho A(sigma) in both forms (the B term
vanishes there), which :attr:`MODEL.albedo` and its inverse use.

References: M. Oren, S. K. Nayar, "Generalization of Lambert's reflectance
model", SIGGRAPH 1994.  Y. Fujii, "A tiny improvement of Oren-Nayar reflectance
model", 2013.
"""

import math

from .base import FitParam, FitSpec, Model, Parameter, Preset, Sweep, mean, scaled

#: Fujii's normalisation constant (1/2 - 2/(3 pi)).
FUJII_K = 0.5 - 2 / (3 * math.pi)


def coefficients(sigma, form="fujii"):
    """(A, B) of the plugin's form at slope deviation ``sigma`` (radians).

    >>> coefficients(0.0)
    (1.0, 0.0)
    >>> [round(c, 4) for c in coefficients(0.3, "qualitative")]
    [0.8929, 0.225]
    """
    x = min(float(sigma), 1e15) ** 2
    a_on, b_on = 1 - 0.5 * x / (x + 0.33), 0.45 * x / (x + 0.09)
    if form == "qualitative":
        return a_on, b_on
    ratio = b_on / a_on
    a = 1 / (1 + FUJII_K * ratio)
    return a, ratio * a


def fujii_coefficients(sigma_prime):
    """(A, B) of the Fujii form given Fujii's sigma' = B/A directly.

    >>> fujii_coefficients(0.0)
    (1.0, 0.0)
    """
    a = 1 / (1 + FUJII_K * float(sigma_prime))
    return a, float(sigma_prime) * a


def _a(p):
    if "sigma_prime" in p:
        return fujii_coefficients(p["sigma_prime"])[0]
    return coefficients(p.get("sigma", 0.3), p.get("form", "fujii"))[0]


def _albedo(p):
    rho = mean(p.get("reflectance", 0.5))
    return None if rho is None else rho * _a(p)


def _from_albedo(albedo, p=None):
    p = dict(p or {})
    a = _a(p)
    return {**p, "reflectance": scaled(albedo, 1 / a)}


MODEL = Model(
    name="orennayar", plugin="orennayar", family="physically based", lobe="diffuse",
    description="Oren-Nayar rough diffuse, V-cavity facets (brdfkit plugin)",
    references="Oren & Nayar, SIGGRAPH 1994; Fujii 2013",
    parameters=(
        Parameter("reflectance", "color", 0.5, "rho", low=0.0),
        Parameter("sigma", "float", 0.3, "standard deviation of the facet slope angle "
                  "(radians)", low=0.0, high=3.4e38,
                  sweep=(0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 1.5)),
        Parameter("sigma_prime", "float", 0.0, "Fujii's sigma' = B/A itself (fujii form, "
                  "instead of sigma; sigma reaches only sigma' < 0.9)", low=0.0, high=1.0,
                  instead_of="sigma"),
        Parameter("form", "string", "fujii", "the model's form",
                  choices=("fujii", "qualitative")),
        Parameter("sampling", "string", "cosine", "the sampling strategy",
                  choices=("cosine", "uniform")),
    ),
    strategies={"lobe": {"sampling": "cosine"}, "cosine": {"sampling": "cosine"},
                "uniform": {"sampling": "uniform"}},
    sweeps=(Sweep("orennayar fujii / cosine", "sigma", {"reflectance": 0.8}),),
    presets=(
        Preset("orennayar-0.3", {"reflectance": 0.8, "sigma": 0.3},
               "Oren-Nayar (Fujii), reflectance 0.8, sigma 0.3 rad (17 deg)"),
        Preset("orennayar-0.6", {"reflectance": 0.8, "sigma": 0.6},
               "Oren-Nayar (Fujii), reflectance 0.8, sigma 0.6 rad (34 deg)"),
    ),
    fit=FitSpec(free=(FitParam("sigma", "sigma", 0.0, 1.5, initial=0.3),
                      FitParam("reflectance", "reflectance.value", 0.0, 1.0))),
    albedo=_albedo, from_albedo=_from_albedo,
)
