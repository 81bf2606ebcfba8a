"""Cook & Torrance's microfacet model as a Mitsuba BSDF, ``type="cooktorrance"``.

With h = (wi + wo)/|wi + wo|, D Beckmann's distribution of roughness alpha (the rms
slope m of Cook & Torrance), G their V-cavity masking-shadowing term and F Schlick's
approximation of the Fresnel factor with normal-incidence reflectance ks,

    f = kd/pi + F(wi . h) D(h) G(wi, wo) / (4 cos(theta_i) cos(theta_o)),

    D(h) = exp(-tan^2(theta_h)/alpha^2) / (pi alpha^2 cos^4(theta_h)),
    G = min(1, 2 cos(theta_h) cos(theta_o) / (wo . h), 2 cos(theta_h) cos(theta_i) / (wi . h)),
    F(c) = ks + (1 - ks)(1 - c)^5.

Decisions.  Cook & Torrance (1982) write the specular term F D G / (pi (n.l)(n.v))
with a D lacking the 1/pi of a normalised distribution; with D normalised
(int D cos(theta_h) = 1) the factor that makes the term a microfacet BRDF is 1/4
(Walter et al. 2007, footnote on the pi), used here.  Their spectral Fresnel factor
of a complex index is replaced by Schlick's, coloured by ks (as Ngan et al. 2005 and
real-time renderers do), so the model differs from Mitsuba's ``roughconductor``
with Beckmann roughness alpha in its G (V-cavity here, Smith there) and its Fresnel
(Schlick of ks here, the conductor's own there): the report shows what Smith's G
changes.  kd and ks are independent (no energy coupling, as in the paper): toward
grazing incidence F tends to 1, so any kd > 0 reflects more than it receives there
(kd 0.5, ks 0.2: albedo 1.24 at 89 degrees), which the energy check shows; the
default kd is therefore 0 (the specular term alone), and kd + ks > 1, the albedo at
normal incidence, warns.

Sampling (``sampling=...``): ``mixture`` (default) picks the cosine warp or the lobe
in proportion to the channel means of kd and ks; the lobe draws h with density
D(h) cos(theta_h) and reflects wi about it: pdf(wo) = D(h) cos(theta_h)/(4 wo . h),
exact.  ``cosine`` and ``uniform`` sample the whole hemisphere that way.

Parameters
----------
diffuse_reflectance : float, rgb or texture, default 0
    kd, finite and >= 0 in every channel.
specular_reflectance : float, rgb or texture, default 0.2
    ks, Schlick's reflectance at normal incidence, finite and >= 0 in every channel.
alpha : float, default 0.1
    Beckmann roughness (rms slope) in [0.001, 1000].  Differentiable, and changing it
    through ``mi.traverse`` recompiles no kernel.
sampling : {'mixture', 'cosine', 'uniform'}, default 'mixture'
    Fixed at load time; a read-only integer code in ``mi.traverse``.

References
----------
R. L. Cook, K. E. Torrance, "A reflectance model for computer graphics", ACM TOG
1(1), 1982.  C. Schlick, "An inexpensive BRDF model for physically-based rendering",
CGF 13(3), 1994.  B. Walter, S. Marschner, H. Li, K. Torrance, "Microfacet models for
refraction through rough surfaces", EGSR 2007.  A. Ngan, F. Durand, W. Matusik,
"Experimental analysis of BRDF models", EGSR 2005.
"""

import drjit as dr
import mitsuba as mi

from ._bases import FloatParam, lobe_base
from ._common import roughness_check
from ._lobes import FLOAT_MAX, BeckmannLobe, half_vector, reflect, reflected_pdf

NAME = "cooktorrance"
VARIANT = mi.variant()

SAMPLINGS = ("mixture", "cosine", "uniform")


def v_cavity(h, cos_d, cos_i, cos_o):
    """Cook & Torrance's G = min(1, 2 (n.h)(n.wo)/(wo.h), 2 (n.h)(n.wi)/(wi.h)), with
    cos_d = wi . h = wo . h > 0."""
    return dr.minimum(1.0, 2 * h.z * dr.minimum(cos_i, cos_o) / cos_d)


def schlick(ks, cos_d):
    """Schlick's Fresnel factor ks + (1 - ks)(1 - cos_d)^5."""
    m = dr.clip(1.0 - cos_d, 0.0, 1.0)
    m5 = dr.square(dr.square(m)) * m
    return ks + (1.0 - ks) * m5


class CookTorrance(lobe_base()):
    """Cook-Torrance BSDF (Beckmann D, V-cavity G, Schlick F); see the module docstring."""

    _PLUGIN = NAME
    _TEXTURES = {"diffuse_reflectance": ("m_kd", 0.0), "specular_reflectance": ("m_ks", 0.2)}
    _FLOATS = {"alpha": FloatParam("m_alpha", 0.1, roughness_check("alpha"))}
    _CHOICES = {"sampling": (SAMPLINGS, "mixture")}

    def _lobe(self, ctx, si, wo, ks, cos_i, cos_o, active):
        alpha = self._float("alpha")
        lobe = BeckmannLobe(alpha, alpha)
        h, length, _, defined = half_vector(si.wi, wo)
        d = dr.select(defined, lobe.D(h), 0.0)
        cos_d = 0.5 * length                           # wi . h = wo . h
        g = v_cavity(h, cos_d, cos_i, cos_o)
        # F D G / (4 cos_i cos_o) times cos_o; G <= 2 cos_h cos_i / cos_d bounds it
        spec = dr.minimum(d * g / (4 * dr.select(active, cos_i, 1.0)), FLOAT_MAX)
        return schlick(ks, cos_d) * spec, reflected_pdf(d * h.z, length)

    def _sample_lobe(self, si, sample2):
        alpha = self._float("alpha")
        return reflect(si.wi, BeckmannLobe(alpha, alpha).sample(sample2))


BSDF = CookTorrance
