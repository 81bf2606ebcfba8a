"""Lambertian reflection, ``type="lambert"``.

f(wi, wo) = R / pi for wi and wo above the surface, 0 otherwise (one-sided,
like Mitsuba's ``diffuse``).  Sampling draws wo from the cosine-weighted
hemisphere with the same warp as ``diffuse``
(:func:`mitsuba.warp.square_to_cosine_hemisphere`), so that at the same seed the
two render the same image to float precision.

Parameters
----------
reflectance : float, rgb or texture, default 0.5
    The albedo R, >= 0 in every channel (values above 1 create energy; allowed,
    as in ``diffuse``, for studies).
sampling : {'cosine', 'uniform'}, default 'cosine'
    ``uniform`` samples the hemisphere uniformly (pdf 1/(2 pi)), for convergence
    studies; it renders the same image in expectation with more noise.

References
----------
J. H. Lambert, *Photometria*, 1760.  Mitsuba 3, ``src/bsdfs/diffuse.cpp``.
"""

import drjit as dr
import mitsuba as mi

from ._common import bsdf_base, choice, get_reflectance, sample_weight

SAMPLINGS = ("cosine", "uniform")

VARIANT = mi.variant()


class Lambert(bsdf_base()):
    """Lambertian BSDF with a textured ``reflectance``; see the module docstring."""

    def __init__(self, props):
        super().__init__(props)
        self.m_reflectance, _ = get_reflectance(props, "lambert", "reflectance", 0.5)
        self.m_sampling = choice(props, "lambert", "sampling", SAMPLINGS, "cosine")
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def _eval_pdf(self, ctx, si, wo, active):
        """(f cos(theta_o), pdf) with the hemisphere masking every method shares."""
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        active = active & (cos_i > 0) & (cos_o > 0)
        if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0):
            active = active & False
        value = self.m_reflectance.eval(si, active) * dr.inv_pi * cos_o
        if self.m_sampling == "cosine":
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
        else:
            pdf = mi.Float(dr.inv_two_pi)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = (mi.warp.square_to_cosine_hemisphere(sample2) if self.m_sampling == "cosine"
                 else mi.warp.square_to_uniform_hemisphere(sample2))
        value, bs.pdf = self._eval_pdf(ctx, si, bs.wo, active)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        return bs, sample_weight(value, bs.pdf)

    def eval_diffuse_reflectance(self, si, active=True):
        return self.m_reflectance.eval(si, active)

    def traverse(self, callback):
        callback.put("reflectance", self.m_reflectance, mi.ParamFlags.Differentiable)
        callback.put("sampling", self.m_sampling, mi.ParamFlags.ReadOnly)

    def parameters_changed(self, keys):
        pass

    def to_string(self):
        return (f"Lambert[\n  sampling = {self.m_sampling},\n"
                f"  reflectance = {self.m_reflectance}\n]")
