"""Mitsuba 3's own BSDFs that brdfkit compares against: ``diffuse``,
``roughconductor`` (Beckmann and GGX microfacets, F = 1 or a real metal through
``material``) and ``roughplastic``.

Catalog decisions, each measured with ``brdfkit check`` on Mitsuba 3.9.1:

* the grey microfacet presets use ``material="none"`` (Fresnel = 1), so that their
  energy loss is the masking-shadowing loss alone;
* the metal presets name Mitsuba's measured conductors (``material="Au"``, ``"Cu"``,
  ``"Al"``): their spectra in spectral variants; in RGB variants Mitsuba's RGB eta
  with the k whose Fresnel at normal incidence is the spectral F0 integrated to
  linear sRGB (:mod:`.metals`: Mitsuba's own RGB conversion is 5 % off for gold);
* Beckmann presets use Mitsuba's default sampling (``sample_visible=true``): its
  visible-normal sampler is exact, while ``eval``, ``pdf`` and the weight use
  Mitsuba's rational approximation of Smith's G1; the two disagree by at most
  0.33 % (significant, within the energy tolerance: ``brdfkit check`` warns);
* ``roughplastic`` uses GGX (Mitsuba's default is Beckmann).

References: B. Walter et al., "Microfacet models for refraction through rough
surfaces", EGSR 2007; E. Heitz, "Understanding the masking-shadowing function",
JCGT 2014; Mitsuba 3, ``src/bsdfs/roughconductor.cpp``, ``roughplastic.cpp``.
"""

from .base import RGB_VARIANTS_KEY, Model, Parameter, Preset, Sweep, mean, scaled
from .metals import METALS, conductor_rgb

ROUGHNESS = (1e-3, 3e-3, 1e-2, 0.03, 0.08, 0.2, 0.5, 1.0)
_ALPHA = Parameter("alpha", "float", 0.1, "microfacet roughness (RMS slope)", low=0.0,
                   sweep=ROUGHNESS)
_DISTRIBUTION = Parameter("distribution", "string", "beckmann", "microfacet distribution",
                          choices=("beckmann", "ggx"))
_VISIBLE = Parameter("sample_visible", "boolean", True, "sample visible normals")

DIFFUSE = Model(
    name="diffuse", plugin="diffuse", family="empirical", lobe="diffuse",
    description="Mitsuba's diffuse (Lambertian)",
    references="Mitsuba 3, src/bsdfs/diffuse.cpp",
    parameters=(Parameter("reflectance", "color", 0.5, "the albedo", low=0.0),),
    presets=(Preset("diffuse", {"reflectance": {"type": "rgb", "value": [0.8, 0.8, 0.8]}},
                    "Mitsuba's diffuse, reflectance 0.8"),),
    albedo=lambda p: mean(p.get("reflectance", 0.5)),
    from_albedo=lambda albedo, p=None: {"reflectance": scaled(albedo, 1.0)}, builtin=True,
)


def _conductor(name, distribution, alpha, material, what):
    label = {"ggx": "GGX", "beckmann": "Beckmann"}[distribution]
    params = {"distribution": distribution, "alpha": alpha, "material": material}
    if material in METALS:
        params[RGB_VARIANTS_KEY] = conductor_rgb(material)
    return Preset(name, params, f"Mitsuba roughconductor, {label}, alpha {alpha}, {what}")


ROUGHCONDUCTOR = Model(
    name="roughconductor", plugin="roughconductor", family="physically based",
    lobe="microfacet",
    description="Mitsuba's rough conductor: Beckmann or GGX microfacets, Smith masking",
    references="Walter et al., EGSR 2007; Mitsuba 3 roughconductor.cpp",
    parameters=(
        _DISTRIBUTION, _ALPHA,
        Parameter("alpha_u", "float", 0.1, "anisotropic roughness along u", low=0.0),
        Parameter("alpha_v", "float", 0.1, "anisotropic roughness along v", low=0.0),
        Parameter("material", "string", "Cu", "a measured conductor of Mitsuba's, or "
                  "none (F = 1)", choices=("none", "Au", "Cu", "Al", "Ag", "Cr")),
        Parameter("eta", "color", 0.0, "real part of the index of refraction", low=0.0),
        Parameter("k", "color", 1.0, "imaginary part of the index of refraction",
                  low=0.0),
        Parameter("specular_reflectance", "color", 1.0, "a factor on the Fresnel term",
                  low=0.0),
        _VISIBLE,
    ),
    sweeps=(Sweep("ggx / visible normals", "alpha",
                  {"distribution": "ggx", "material": "none"}),
            Sweep("beckmann / visible normals", "alpha",
                  {"distribution": "beckmann", "material": "none"})),
    presets=(
        _conductor("ggx-0.1", "ggx", 0.1, "none", "F = 1"),
        _conductor("ggx-0.3", "ggx", 0.3, "none", "F = 1"),
        _conductor("beckmann-0.1", "beckmann", 0.1, "none", "F = 1"),
        _conductor("beckmann-0.3", "beckmann", 0.3, "none", "F = 1"),
        _conductor("gold-ggx-0.2", "ggx", 0.2, "Au", "gold (Mitsuba's Au)"),
        _conductor("gold-beckmann-0.2", "beckmann", 0.2, "Au", "gold (Mitsuba's Au)"),
        _conductor("copper-ggx-0.2", "ggx", 0.2, "Cu", "copper (Mitsuba's Cu)"),
        _conductor("aluminium-ggx-0.2", "ggx", 0.2, "Al", "aluminium (Mitsuba's Al)"),
    ),
    roughness="alpha", builtin=True,
)

ROUGHPLASTIC = Model(
    name="roughplastic", plugin="roughplastic", family="physically based",
    lobe="microfacet",
    description="Mitsuba's rough plastic: a microfacet dielectric coat over a diffuse base",
    references="Weidlich & Wilkie 2007; Mitsuba 3 roughplastic.cpp",
    parameters=(
        _DISTRIBUTION, _ALPHA,
        Parameter("diffuse_reflectance", "color", 0.5, "the base's albedo", low=0.0),
        Parameter("specular_reflectance", "color", 1.0, "a factor on the coat's Fresnel "
                  "term", low=0.0),
        Parameter("int_ior", "float", 1.49, "interior index of refraction", low=1.0),
        Parameter("ext_ior", "float", 1.000277, "exterior index of refraction", low=1.0),
        Parameter("nonlinear", "boolean", False, "account for internal scattering's "
                  "colour shift"),
        _VISIBLE,
    ),
    presets=(Preset("roughplastic", {"distribution": "ggx", "alpha": 0.1},
                    "Mitsuba roughplastic, GGX, alpha 0.1 (default colours)"),),
    roughness="alpha", builtin=True, layered=True,
)

MODELS = (DIFFUSE, ROUGHCONDUCTOR, ROUGHPLASTIC)
