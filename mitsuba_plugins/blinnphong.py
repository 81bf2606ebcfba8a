"""Blinn's half-vector variant of Phong's model as a Mitsuba BSDF, ``type="blinnphong"``.

With h = normalize(wi + wo) the half vector, cos(theta_h) = h . n, and kd, ks, n the
diffuse and specular reflectances and the exponent,

    f = kd/pi + ks C(n) cos^n(theta_h),

    C(n) = (n + 2)(n + 4) / (8 pi (n + 2^(-n/2))),

the constant that makes the specular albedo at normal incidence exactly ks.
Derivation: at wi = n the half vector is at theta_h = theta_o/2 from the normal,
so the albedo per unit ks C is 2 pi int_0^(pi/2) cos^n(t/2) cos(t) sin(t) dt;
with u = cos(t/2), cos t = 2u^2 - 1 and sin t dt = -4u du, that is
8 pi int_(1/sqrt 2)^1 (2u^(n+3) - u^(n+1)) du = 8 pi (n + 2^(-n/2)) / ((n+2)(n+4)).
C(0) = 1/pi (then the specular term is Lambertian); C(n) -> (n+6)/(8 pi) for
large n.  Reciprocal (h is symmetric in wi and wo).  Off normal incidence the
specular albedo is below ks: a sharp lobe reflects about ks cos^2(theta_i),
since this f lacks the microfacet factor 1/(4 cos(theta_i) cos(theta_o)).

The popular approximation C(n) ~ (n + 8)/(8 pi) (e.g. Akenine-Moeller et al.,
*Real-Time Rendering*) gives the specular albedo at normal incidence
(n+8)(n + 2^(-n/2)) / ((n+2)(n+4)) times ks: 1.02426 at n = 1, 1.07478 at n = 10,
1.01810 at n = 100 and 1.00198 at n = 1000 (2.4 %, 7.5 %, 1.8 % and 0.2 % too
much; the largest, 7.52 %, is near n = 8.8).

With Walter et al.'s mapping n = 2/alpha^2 - 2 the lobe D(h) = (n+2)/(2 pi) cos^n(theta_h)
is a stand-in for Beckmann's distribution of roughness alpha: equal at h = n,
ln(D_BP / D_Beckmann) = -theta_h^2 + theta_h^4/(2 alpha^2) + ... across the lobe
(docs/plugins.md lists the measured agreement for alpha = 0.05 ... 0.4).

Sampling (``sampling=...``): ``mixture`` (default) picks the cosine-hemisphere
warp or the half-vector lobe with probabilities proportional to the two terms'
albedos at normal incidence, the channel means of kd and ks at the hit point
(as ``phong`` does).  The lobe draws h with density (n+1)/(2 pi) cos^n(theta_h)
about the normal and reflects wi about it, wo = 2 (wi . h) h - wi, so that
pdf(wo) = (n+1)/(2 pi) cos^n(theta_h) / (4 |wo . h|).  The reported pdf is the
exact mixture (1 - p) cos(theta_o)/pi + p (n+1) cos^n(theta_h) / (8 pi |wo . h|);
lobe samples below the horizon carry zero weight.  (Where that density exceeds
the largest float, possible only for n > 1e30 with wi and wo both grazing, it is
reported as the largest float.)  ``cosine`` and ``uniform`` sample the whole
hemisphere that way (for convergence studies).

Parameters
----------
diffuse_reflectance : float, rgb or texture, default 0.5
    kd, finite and >= 0 in every channel.
specular_reflectance : float, rgb or texture, default 0.2
    ks, finite and >= 0 in every channel.
exponent : float, default 30
    n >= 0, finite in the precision it is stored in (float32: n <= 3.4e38).
    Differentiable, and changing it through ``mi.traverse`` recompiles no kernel.
sampling : {'mixture', 'cosine', 'uniform'}, default 'mixture'
    Fixed at load time; ``mi.traverse`` shows it as a read-only integer code (its
    index in :data:`SAMPLINGS`), the property ``.sampling`` and ``str(bsdf)`` by name.

Every parameter set through ``mi.traverse`` is checked by ``params.update()`` with
the load-time rule; a bad value raises :class:`~mitsuba_plugins.PluginParameterError`
and the previous values of everything that update changed are put back.
kd + ks > 1 in some channel issues an :class:`~mitsuba_plugins.EnergyWarning`.
At wo = -wi, where h is undefined, f = 0 (wo is then below the horizon anyway).

References
----------
J. F. Blinn, "Models of light reflection for computer synthesized pictures",
SIGGRAPH 1977.  B. Walter, S. Marschner, H. Li, K. Torrance, "Microfacet models
for refraction through rough surfaces", EGSR 2007.
"""

import drjit as dr
import mitsuba as mi

from ._bases import FloatParam, lobe_base
from ._common import check_exponent
from ._lobes import CosPowerLobe, half_vector, reflect, reflected_pdf

NAME = "blinnphong"
VARIANT = mi.variant()

SAMPLINGS = ("mixture", "cosine", "uniform")


def normalization(n):
    """C(n) = (n+2)(n+4) / (8 pi (n + 2^(-n/2))), written so that it stays finite
    for every float32 n: (n+2)/(8 pi) <= 1.4e37, and (n+4)/(n + 2^(-n/2)) lies in
    [1, 4] (its denominator is >= 1)."""
    return (n + 2) * (dr.inv_pi / 8) * ((n + 4) / (n + dr.exp2(-0.5 * n)))


class BlinnPhong(lobe_base()):
    """Normalised Blinn-Phong BSDF; see the module docstring."""

    _PLUGIN = NAME
    _FLOATS = {"exponent": FloatParam("m_exponent", 30.0, check_exponent)}
    _CHOICES = {"sampling": (SAMPLINGS, "mixture")}

    def _lobe(self, ctx, si, wo, ks, cos_i, cos_o, active):
        """ks C(n) cos^n(theta_h) cos(theta_o), and the reflected density of h's lobe."""
        n = self._float("exponent")
        lobe = CosPowerLobe(n)
        _, length, d, defined = half_vector(si.wi, wo)
        value = dr.select(defined, lobe.value(d), 0.0)
        pdf = reflected_pdf((n + 1) * dr.inv_two_pi * value, length)
        return ks * (normalization(n) * value * cos_o), pdf

    def _sample_lobe(self, si, sample2):
        """h from the cos^n lobe about the normal, wi reflected about it."""
        return reflect(si.wi, CosPowerLobe(self._float("exponent")).sample(sample2))


BSDF = BlinnPhong
