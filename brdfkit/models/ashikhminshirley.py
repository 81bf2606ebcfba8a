"""Ashikhmin & Shirley's anisotropic Phong model (brdfkit's ``ashikhminshirley``
plugin): a half-vector cos^(nu cos^2 phi + nv sin^2 phi) lobe with Schlick's Fresnel
of Rs, and a diffuse term coupled to it; isotropic (``exponent``) or anisotropic
(``nu``, ``nv``: along the shading frame's first tangent, dp/du, and the second).

Fitting.  The lobe's density of h is Blinn-Phong's, (n+1)/(2 pi) cos^n(theta_h) for
nu = nv = n, so Walter's mapping n = 2/alpha^2 - 2 predicts it.

References: M. Ashikhmin, P. Shirley, "An anisotropic Phong BRDF model", JGT 2000.
A. Ngan et al., "Experimental analysis of BRDF models", EGSR 2005.
"""

from .base import Model, Parameter, Preset, Sweep
from .blinnphong import walter_exponent
from .phong import EXPONENT, REFLECTANCES, STRATEGIES, lobe_fit

_DOC = {"nu": "exponent along the first tangent (dp/du)", "nv": "exponent along the second"}

MODEL = Model(
    name="ashikhminshirley", plugin="ashikhminshirley", family="empirical",
    lobe="half-vector",
    description="Ashikhmin-Shirley: anisotropic Phong lobe with Fresnel, coupled diffuse "
                "(brdfkit plugin)",
    references="Ashikhmin & Shirley, JGT 2000",
    parameters=(*REFLECTANCES, EXPONENT,
                *(Parameter(n, "float", 30.0, doc, low=0.0, high=3.4e38, sweep=EXPONENT.sweep,
                            instead_of="exponent") for n, doc in _DOC.items()),
                Parameter("sampling", "string", "mixture", "the sampling strategy",
                          choices=("mixture", "cosine", "uniform"))),
    strategies=STRATEGIES,
    sweeps=(Sweep("ashikhminshirley / lobe", "exponent", {"sampling": "mixture"}),),
    presets=(
        Preset("ashikhminshirley-100", {"exponent": 100, "diffuse_reflectance": 0.5,
                                        "specular_reflectance": 0.3},
               "Ashikhmin-Shirley, n = 100, Rd 0.5, Rs 0.3"),
        Preset("ashikhminshirley-aniso", {"nu": 1000, "nv": 10, "diffuse_reflectance": 0.2,
                                          "specular_reflectance": 0.6},
               "Ashikhmin-Shirley, anisotropic: nu 1000 (along dp/du), nv 10, Rd 0.2, "
               "Rs 0.6"),
    ),
    fit=lobe_fit(100.0, lambda alpha: {"exponent": walter_exponent(alpha)},
                 "n = 2/alpha^2 - 2 (Walter's mapping: the lobe is Blinn-Phong's)"),
)
