"""Lambert's diffuse reflection (brdfkit's ``lambert`` plugin): f = R / pi.

References: J. H. Lambert, *Photometria*, 1760.
"""

from .base import FitParam, FitSpec, Model, Parameter, Preset, scaled

MODEL = Model(
    name="lambert", plugin="lambert", family="empirical", lobe="diffuse",
    description="Lambert: constant f = R/pi (brdfkit plugin)",
    references="J. H. Lambert, Photometria, 1760",
    parameters=(
        Parameter("reflectance", "color", 0.5, "the albedo R", low=0.0),
        Parameter("sampling", "string", "cosine", "the sampling strategy",
                  choices=("cosine", "uniform")),
    ),
    strategies={"lobe": {"sampling": "cosine"}, "cosine": {"sampling": "cosine"},
                "uniform": {"sampling": "uniform"}},
    presets=(Preset("lambert", {"reflectance": 0.8}, "Lambert, reflectance 0.8"),),
    fit=FitSpec(free=(FitParam("reflectance", "reflectance.value", 0.0, 1.0),)),
    albedo=lambda p: float(p.get("reflectance", 0.5)) if isinstance(
        p.get("reflectance", 0.5), (int, float)) else None,
    from_albedo=lambda albedo, p=None: {"reflectance": scaled(albedo, 1.0)},
)
