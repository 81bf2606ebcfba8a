"""Oren-Nayar rough diffuse reflection as a Mitsuba BSDF, ``type="orennayar"``.

With wi, wo the local directions, mu_i = cos(theta_i), mu_o = cos(theta_o),
s = wi . wo - mu_i mu_o = sin(theta_i) sin(theta_o) cos(phi_i - phi_o) and
sigma the standard deviation of the facet slope angle (radians), the forms
(``form=...``) are

``fujii`` (default; Y. Fujii, "A tiny improvement of Oren-Nayar reflectance
model", 2013, in the energy-bounded parameterisation of that note)
    f = rho/pi (A + B s/t),  t = 1 if s <= 0 else max(mu_i, mu_o),
    A = 1 / (1 + (1/2 - 2/(3 pi)) sigma'),  B = sigma' A.
    Fujii's sigma' in [0, 1] is not Oren-Nayar's sigma but the ratio B/A of the
    non-diffuse to the diffuse term; this plugin takes Oren-Nayar's sigma and
    uses the ratio of the qualitative model's coefficients,
    sigma' = B_ON(sigma) / A_ON(sigma) = 0.45 x (x + 0.33) / ((x + 0.09)(0.5 x + 0.33)),
    x = sigma^2, which grows from 0 to 0.9 (so f > 0 everywhere: A - B > 0).
    The normalisation (1/2 - 2/(3 pi)) makes the albedo exactly rho at grazing
    incidence, its maximum: the directional albedo is
    rho (A + B G(theta_i)/pi),
    G(t) = sin t (t - sin t cos t) + (2/3) tan t (1 - sin^3 t) - (2/3) sin t,
    rising from rho A at normal incidence (G(0) = 0) to rho at 90 degrees
    (G = pi/2 - 2/3): never above rho.  (Fujii's other fit, matched to the full
    Oren-Nayar model, puts rho into A and exceeds albedo 1 for rho > 0.97; it is
    not implemented.)
``qualitative`` (Oren & Nayar 1994)
    f = rho/pi (A + B max(0, cos(phi_i - phi_o)) sin(alpha) tan(beta))
      = rho/pi (A + B max(0, s) / max(mu_i, mu_o)),
    A = 1 - 0.5 x/(x + 0.33),  B = 0.45 x/(x + 0.09),  alpha = max(theta_i, theta_o),
    beta = min(theta_i, theta_o).  Directional albedo rho (A + B G_q(theta_i)/pi),
    G_q(t) = sin t (t - sin t cos t) + (2/3) tan t (1 - sin^3 t), which reaches
    rho (A + B/2) at grazing incidence: above rho for 0 < sigma < 0.326 rad
    (by up to 1.52 %, at sigma = 0.199 rad), so rho = 1 gains energy there.

Both equal ``lambert`` at sigma = 0 (A = 1, B = 0) and are reciprocal.  Sampling:
``cosine`` (default, the cosine-weighted hemisphere, weight rho (A + B s/t)) or
``uniform`` (pdf 1/(2 pi), for convergence studies).

Parameters
----------
reflectance : float, rgb or texture, default 0.5
    rho, finite and >= 0 in every channel.
sigma : float, default 0.3
    Oren-Nayar's facet slope standard deviation in radians, finite and >= 0
    (representable in float32).  The coefficients saturate: x = sigma^2 is
    computed from min(sigma, 1e15).  Differentiable, and changing it through
    ``mi.traverse`` recompiles no kernel.
sigma_prime : float, optional
    Fujii's own parameter sigma' in [0, 1] (the ratio B/A), in place of ``sigma``
    (``form='fujii'`` only; not both): A = 1 / (1 + (1/2 - 2/(3 pi)) sigma'),
    B = sigma' A, so that sigma' = 1, which no ``sigma`` reaches (its map stops at
    0.9), is available.  ``mi.traverse`` then holds ``sigma_prime`` instead of
    ``sigma``.
form : {'fujii', 'qualitative'}, default 'fujii'
sampling : {'cosine', 'uniform'}, default 'cosine'
    ``form`` and ``sampling`` are fixed at load time; ``mi.traverse`` shows them
    as read-only integer codes (indices in :data:`FORMS` and :data:`SAMPLINGS`),
    the properties ``.form`` and ``.sampling`` and ``str(bsdf)`` by name.

Updates through ``mi.traverse`` are checked by ``params.update()`` with the
load-time rule and rolled back when they fail.  An albedo that can exceed 1
(rho > 1 for ``fujii``; rho (A + B/2) > 1 for ``qualitative``) issues an
:class:`~mitsuba_plugins.EnergyWarning`.

References
----------
M. Oren and S. K. Nayar, "Generalization of Lambert's reflectance model",
SIGGRAPH 1994.  Y. Fujii, https://mimosa-pudica.net/improved-oren-nayar.html.
"""

import math

import drjit as dr
import mitsuba as mi

from ._bases import FloatParam, hemisphere_base
from ._common import PluginParameterError, check_stored_float, stored_rule, value_of

NAME = "orennayar"
VARIANT = mi.variant()

FORMS = ("fujii", "qualitative")
SAMPLINGS = ("cosine", "uniform")

#: Fujii's normalisation: (1/pi) times the integral of s/t cos(theta_o) over the
#: hemisphere at grazing incidence, (pi/2 - 2/3)/pi.
FUJII_K = 0.5 - 2.0 / (3.0 * math.pi)

SIGMA_CAP = 1e15


def sigma_rule():
    return stored_rule(" in radians")


def check_sigma(plugin, value):
    """sigma as a float, or :class:`PluginParameterError`."""
    return check_stored_float(plugin, "sigma", value, sigma_rule())


def check_sigma_prime(plugin, value):
    """Fujii's sigma' as a float in [0, 1], or :class:`PluginParameterError`."""
    v = check_stored_float(plugin, "sigma_prime", value, "a float in [0, 1] (Fujii's sigma')")
    if v > 1:
        raise PluginParameterError(plugin, "sigma_prime", value,
                                   "a float in [0, 1] (Fujii's sigma')")
    return v


def fujii_from_prime(prime):
    """Fujii's (A, B) from his sigma' directly."""
    a = 1 / (1 + FUJII_K * prime)
    return a, prime * a


def qualitative_coefficients(sigma):
    """Oren & Nayar's (A, B) for slope deviation ``sigma`` (Float or float)."""
    x = dr.square(dr.minimum(sigma, SIGMA_CAP))
    return 1 - 0.5 * x / (x + 0.33), 0.45 * x / (x + 0.09)


def fujii_coefficients(sigma):
    """Fujii's (A, B) with sigma' = B_ON/A_ON (see the module docstring)."""
    a_on, b_on = qualitative_coefficients(sigma)
    ratio = b_on / a_on                          # a_on >= 0.5
    a = 1 / (1 + FUJII_K * ratio)
    return a, ratio * a


class OrenNayar(hemisphere_base()):
    """Oren-Nayar BSDF (Fujii's or the qualitative form); see the module docstring."""

    _PLUGIN = NAME
    _FLOATS = {"sigma": FloatParam("m_sigma", 0.3, check_sigma)}
    _CHOICES = {"form": (FORMS, "fujii"), "sampling": (SAMPLINGS, "cosine")}

    def _load(self, props):
        """As the base reads parameters, with ``sigma_prime`` in place of ``sigma``."""
        self.m_prime = "sigma_prime" in props
        if not self.m_prime:
            return super()._load(props)
        if "sigma" in props:
            raise PluginParameterError(NAME, "sigma_prime", props["sigma_prime"],
                                       "either sigma or sigma_prime, not both")
        if props.get("form", "fujii") != "fujii":
            raise PluginParameterError(NAME, "sigma_prime", props["sigma_prime"],
                                       "used with form='fujii' only (Fujii's sigma')")
        self._FLOATS = {"sigma_prime": FloatParam("m_sigma", None, check_sigma_prime)}
        super()._load(props)

    def _energy(self, values):
        hi = values["reflectance"][1]
        if self.m_form == "fujii":
            factor = 1.0
        else:
            a, b = qualitative_coefficients(values["sigma"])
            factor = a + b / 2                   # the albedo per unit rho at grazing
        top = max(hi) * factor
        if top > 1 + 1e-6:
            return [f"reflectance reaches {max(hi):.6g}: the directional albedo then "
                    f"reaches {top:.6g} > 1, more energy than it receives"]
        return []

    def _coefficients(self):
        sigma = value_of(self.m_sigma)
        if self.m_prime:
            return fujii_from_prime(sigma)
        return (fujii_coefficients if self.m_form == "fujii" else
                qualitative_coefficients)(sigma)

    def _shape(self, si, wo, cos_i, cos_o, active):
        """A cos(theta_o) + B s/t cos(theta_o) (the form's t and clamping)."""
        a, b = self._coefficients()
        s = dr.dot(si.wi, wo) - cos_i * cos_o
        t = dr.maximum(cos_i, cos_o)
        if self.m_form == "fujii":
            # s/t cos_o with t = 1 for s <= 0; cos_o/t <= 1 keeps it bounded at grazing
            ratio = dr.select(s > 0, cos_o / dr.select(active & (t > 0), t, 1.0), cos_o)
            return a * cos_o + b * s * ratio
        ratio = cos_o / dr.select(active & (t > 0), t, 1.0)
        return a * cos_o + b * dr.maximum(s, 0.0) * ratio


BSDF = OrenNayar
