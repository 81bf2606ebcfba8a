"""Blinn's half-vector lobe (brdfkit's ``blinnphong`` plugin): f = kd/pi + ks C(n)
cos^n(theta_h), C(n) = (n+2)(n+4) / (8 pi (n + 2^(-n/2))), the specular albedo at
normal incidence exactly ks.

Fitting.  Walter et al. (2007): n = 2 / alpha^2 - 2 makes (n+2)/(2 pi) cos^n(theta_h)
a stand-in for Beckmann's distribution of roughness alpha.

References: J. F. Blinn, "Models of light reflection for computer synthesized
pictures", SIGGRAPH 1977.  B. Walter et al., "Microfacet models for refraction
through rough surfaces", EGSR 2007.
"""

from .base import Model, Preset, Sweep, mean
from .phong import EXPONENT, REFLECTANCES, SAMPLING, STRATEGIES, gold_ks, lobe_fit


def walter_exponent(alpha):
    """Walter et al.'s Blinn-Phong exponent for Beckmann roughness ``alpha``.

    >>> walter_exponent(0.1)
    198.0
    """
    return round(2 / alpha ** 2 - 2, 12)


def _albedo(p):
    kd, ks = mean(p.get("diffuse_reflectance", 0.5)), mean(p.get("specular_reflectance", 0.2))
    return None if kd is None or ks is None else kd + ks


MODEL = Model(
    name="blinnphong", plugin="blinnphong", family="empirical", lobe="half-vector",
    description="Blinn-Phong: cos^n lobe of the half vector (brdfkit plugin)",
    references="Blinn, SIGGRAPH 1977; Walter et al., EGSR 2007",
    parameters=(*REFLECTANCES, EXPONENT, SAMPLING),
    strategies=STRATEGIES,
    sweeps=(Sweep("blinnphong / lobe", "exponent", {"sampling": "mixture"}),),
    presets=(
        Preset("blinnphong-160", {"exponent": 160, "diffuse_reflectance": 0.5,
                                  "specular_reflectance": 0.3},
               "Blinn-Phong, n = 160 (the half-vector match of phong-normalized's "
               "n = 40), kd 0.5, ks 0.3"),
        Preset("blinnphong-gold", {"exponent": walter_exponent(0.2),
                                   "diffuse_reflectance": 0.0, **gold_ks()},
               "Blinn-Phong in gold's colour: ks = Au's F0 (spectral), n = 48 "
               "(Walter's match of alpha 0.2)"),
    ),
    fit=lobe_fit(100.0, lambda alpha: {"exponent": walter_exponent(alpha)},
                 "n = 2/alpha^2 - 2 (Walter et al. 2007)"),
    albedo=_albedo,
)
