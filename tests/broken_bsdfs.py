"""Deliberately broken BSDFs, each breaking one law alone (the others hold exactly).

All are Lambertian variants with reflectance R = 0.5 and cosine sampling unless
said otherwise:

``broken_nonreciprocal``  f = R/pi (1 + 0.5 (cos(theta_i) - cos(theta_o))): albedo
                          stays below 1, sampling and weights are consistent.
``broken_energy_gain``    f = 1.3/pi: albedo 1.3, everything else correct.
``broken_pdf``            samples cosine-distributed with the correct weight and
                          bs.pdf, but ``pdf()`` reports the uniform 1/(2 pi).
``broken_weight``         the sample weight is 1.1 x eval/pdf.
``broken_nan_grazing``    eval returns NaN for cos(theta_o) < 1e-3.
"""

import drjit as dr
import mitsuba as mi

R = 0.5


def _classes():
    class Base(mi.BSDF):
        reflectance = R

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components = [self.m_flags]

        def f(self, si, wo):
            return mi.Float(self.reflectance * dr.inv_pi)

        def true_pdf(self, wo):
            return mi.warp.square_to_cosine_hemisphere_pdf(wo)

        def reported_pdf(self, wo):
            return self.true_pdf(wo)

        def weight_factor(self):
            return 1.0

        def _mask(self, si, wo):
            return (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)

        def eval(self, ctx, si, wo, active=True):
            active = active & self._mask(si, wo)
            v = self.f(si, wo) * mi.Frame3f.cos_theta(wo)
            return dr.select(active, mi.UnpolarizedSpectrum(v), 0.0)

        def pdf(self, ctx, si, wo, active=True):
            return dr.select(active & self._mask(si, wo), self.reported_pdf(wo), 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
            active = active & self._mask(si, bs.wo)
            bs.pdf = dr.select(active, self.true_pdf(bs.wo), 0.0)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = mi.UInt32(0)
            value = self.eval(ctx, si, bs.wo, active)
            w = value / dr.select(bs.pdf > 0, bs.pdf, 1.0) * self.weight_factor()
            return bs, dr.select(active, w, 0.0)

        def traverse(self, callback):
            pass

        def to_string(self):
            return type(self).__name__

    class NonReciprocal(Base):
        def f(self, si, wo):
            return R * dr.inv_pi * (1 + 0.5 * (mi.Frame3f.cos_theta(si.wi) -
                                               mi.Frame3f.cos_theta(wo)))

    class EnergyGain(Base):
        reflectance = 1.3

    class WrongPdf(Base):
        def reported_pdf(self, wo):
            return mi.Float(dr.inv_two_pi)

    class WrongWeight(Base):
        def weight_factor(self):
            return 1.1

    class NanGrazing(Base):
        def f(self, si, wo):
            return dr.select(mi.Frame3f.cos_theta(wo) < 1e-3, dr.nan, R * dr.inv_pi)

    return {"broken_nonreciprocal": NonReciprocal, "broken_energy_gain": EnergyGain,
            "broken_pdf": WrongPdf, "broken_weight": WrongWeight,
            "broken_nan_grazing": NanGrazing}


#: Which checks must flag each fault; the others must pass.
EXPECTED_FAILURES = {
    "broken_nonreciprocal": {"reciprocity"},
    "broken_energy_gain": {"energy"},
    "broken_pdf": {"sampling"},
    "broken_weight": {"energy", "sampling"},
    "broken_nan_grazing": {"finite"},
}


def register():
    """Register the broken BSDFs for the current variant; returns their names."""
    for name, cls in _classes().items():
        mi.register_bsdf(name, cls)
    return list(EXPECTED_FAILURES)


if __name__ == "__brdfkit_import__":      # `brdfkit check --import tests/broken_bsdfs.py`
    register()
