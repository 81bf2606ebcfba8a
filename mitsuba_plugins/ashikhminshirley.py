"""Ashikhmin & Shirley's anisotropic Phong model as a Mitsuba BSDF,
``type="ashikhminshirley"``.

With h = (wi + wo)/|wi + wo| at angles (theta_h, phi_h) in the local frame, nu and nv
the exponents along the local x and y axes, Rs and Rd the specular and diffuse
reflectances (``specular_reflectance``, ``diffuse_reflectance``),

    f_s = sqrt((nu+1)(nv+1)) / (8 pi) cos^e(theta_h) F(wi . h)
          / ((wi . h) max(cos(theta_i), cos(theta_o))),
    e = nu cos^2(phi_h) + nv sin^2(phi_h),   F(c) = Rs + (1 - Rs)(1 - c)^5,
    f_d = 28 Rd / (23 pi) (1 - Rs) (1 - (1 - cos(theta_i)/2)^5) (1 - (1 - cos(theta_o)/2)^5),

f = f_d + f_s (their eqs. 2-5): the diffuse term is coupled to the specular one
through (1 - Rs) and the two Fresnel-like factors, so that the sum conserves energy
(for Rd, Rs <= 1; this plugin warns above 1), and it is reciprocal.  The specular
lobe's albedo at normal incidence tends to Rs as the exponents grow.

Sampling (``sampling=...``): ``mixture`` (default) picks the cosine warp or the lobe
in proportion to the channel means of Rd and Rs; the lobe uses the paper's own
routine (eq. 9): phi_h = atan(sqrt((nu+1)/(nv+1)) tan(pi u / 2)) in each quadrant,
cos(theta_h) = (1 - u')^(1/(e+1)), wo = wi reflected about h, so that
pdf(wo) = sqrt((nu+1)(nv+1))/(2 pi) cos^e(theta_h) / (4 wo . h), exact.  ``cosine``
and ``uniform`` sample the whole hemisphere that way.

The tangent frame is Mitsuba's shading frame: nu is the exponent along the local x
axis, ``si.sh_frame.s`` (from dp/du; on Mitsuba's ``sphere`` the direction of
increasing longitude).  A larger exponent is a narrower lobe: nu < nv stretches the
highlight along x.

Parameters
----------
diffuse_reflectance : float, rgb or texture, default 0.5
    Rd, finite and >= 0 in every channel.
specular_reflectance : float, rgb or texture, default 0.2
    Rs, finite and >= 0 in every channel.
exponent : float, default 30
    nu = nv of an isotropic lobe, >= 0 and finite as stored.
nu, nv : float, default 30
    The exponents of an anisotropic lobe, in place of ``exponent`` (not both);
    ``mi.traverse`` then holds these two.  Differentiable, and changing them
    through ``mi.traverse`` recompiles no kernel.
sampling : {'mixture', 'cosine', 'uniform'}, default 'mixture'
    Fixed at load time; a read-only integer code in ``mi.traverse``.

References
----------
M. Ashikhmin, P. Shirley, "An anisotropic Phong BRDF model", Journal of Graphics
Tools 5(2), 2000.  A. Ngan, F. Durand, W. Matusik, "Experimental analysis of BRDF
models", EGSR 2005.
"""

import drjit as dr
import mitsuba as mi

from ._bases import FloatParam, lobe_base
from ._common import check_exponent, exponent_check
from ._lobes import FLOAT_MAX, AnisoPowerLobe, half_vector, reflect, reflected_pdf

NAME = "ashikhminshirley"
VARIANT = mi.variant()

SAMPLINGS = ("mixture", "cosine", "uniform")


def _pow5(x):
    return dr.square(dr.square(x)) * x


class AshikhminShirley(lobe_base()):
    """Ashikhmin-Shirley BSDF; see the module docstring."""

    _PLUGIN = NAME
    _FLOATS = {"exponent": FloatParam("m_exponent", 30.0, check_exponent, exponent_check)}
    _CHOICES = {"sampling": (SAMPLINGS, "mixture")}
    _ANISOTROPIC = ("exponent", ("nu", "nv"))

    def _energy(self, values):
        tops = {n: max(values[n][1]) for n in ("diffuse_reflectance", "specular_reflectance")}
        return [f"{n} reaches {v:.6g} > 1 in some channel: the BSDF then reflects more "
                f"energy than it receives" for n, v in tops.items() if v > 1 + 1e-6]

    def _diffuse(self, ctx, si, wo, kd, ks, cos_i, cos_o, active):
        """28 Rd/(23 pi) (1 - Rs)(1 - (1 - cos_i/2)^5)(1 - (1 - cos_o/2)^5) cos_o, with
        the texture's Rs even where the context leaves the glossy component out."""
        rs = self.m_ks.eval(si, active)
        shape = (1 - _pow5(1 - 0.5 * cos_i)) * (1 - _pow5(1 - 0.5 * cos_o))
        return kd * (1.0 - rs) * (28 / (23 * dr.pi) * shape * cos_o)

    def _lobe(self, ctx, si, wo, ks, cos_i, cos_o, active):
        lobe = AnisoPowerLobe(*self._pair())
        h, length, d, defined = half_vector(si.wi, wo)
        pdf_h = dr.select(defined, lobe.pdf(h, d), 0.0)
        cos_d = 0.5 * length                           # wi . h
        fresnel = ks + (1.0 - ks) * _pow5(dr.clip(1 - cos_d, 0.0, 1.0))
        # sqrt((nu+1)(nv+1))/(8 pi) cos^e / ((wi.h) max(cos_i, cos_o)) cos_o, with the
        # lobe's pdf_h = sqrt((nu+1)(nv+1))/(2 pi) cos^e; cos_o/max <= 1 keeps it finite
        ratio = cos_o / dr.select(active, dr.maximum(cos_i, cos_o), 1.0)
        spec = dr.minimum(pdf_h / (4 * cos_d), FLOAT_MAX) * ratio
        return fresnel * spec, reflected_pdf(pdf_h, length)

    def _sample_lobe(self, si, sample2):
        return reflect(si.wi, AnisoPowerLobe(*self._pair()).sample(sample2))


BSDF = AshikhminShirley
