"""Cook & Torrance's microfacet model (brdfkit's ``cooktorrance`` plugin): Beckmann D,
their V-cavity masking-shadowing G and Schlick's Fresnel of ks, plus kd/pi.

Beside Mitsuba's ``roughconductor`` with Beckmann roughness alpha and F = 1
(``beckmann-0.3``), ``cooktorrance-0.3`` (ks = 1, so F = 1) differs in G alone: V-cavity
here, Smith there.  No preset has a diffuse term: with kd > 0 the model reflects
more than it receives near grazing incidence (Schlick's F tends to 1 there), and a
catalog preset passes ``brdfkit check``.

References: R. L. Cook, K. E. Torrance, "A reflectance model for computer
graphics", ACM TOG 1982.  C. Schlick, CGF 1994.  A. Ngan et al., EGSR 2005.
"""

from .base import Model, Parameter, Preset, Sweep
from .phong import STRATEGIES
from .ward import ROUGHNESS, roughness_fit

MODEL = Model(
    name="cooktorrance", plugin="cooktorrance", family="physically based",
    lobe="microfacet",
    description="Cook-Torrance: Beckmann microfacets, V-cavity G, Schlick F "
                "(brdfkit plugin)",
    references="Cook & Torrance, ACM TOG 1982; Schlick 1994",
    parameters=(
        Parameter("diffuse_reflectance", "color", 0.0, "kd", low=0.0),
        Parameter("specular_reflectance", "color", 0.2, "ks, Schlick's F0", low=0.0),
        Parameter("alpha", "float", 0.1, "Beckmann roughness (RMS slope)", low=1e-3,
                  high=1e3, sweep=ROUGHNESS),
        Parameter("sampling", "string", "mixture", "the sampling strategy",
                  choices=("mixture", "cosine", "uniform"))),
    strategies=STRATEGIES,
    sweeps=(Sweep("cooktorrance / lobe", "alpha", {"specular_reflectance": 1.0}),),
    presets=(
        Preset("cooktorrance-0.3", {"alpha": 0.3, "specular_reflectance": 1.0},
               "Cook-Torrance, Beckmann alpha 0.3, F = 1 (beckmann-0.3 with the V-cavity G)"),
    ),
    fit=roughness_fit(0.2, "alpha = the reference's (Beckmann's D)"),
    roughness="alpha",
)
