"""Deliberately broken BSDFs, each breaking one law alone (the others hold exactly).

All are Lambertian variants with reflectance R = 0.5 and cosine sampling unless
said otherwise:

``broken_nonreciprocal``  f = R/pi (1 + 0.5 (cos(theta_i) - cos(theta_o))): albedo
                          stays below 1, sampling and weights are consistent.
``broken_energy_gain``    f = 1.3/pi: albedo 1.3, everything else correct.
``broken_pdf``            samples cosine-distributed with the correct weight and
                          bs.pdf, but ``pdf()`` reports the uniform 1/(2 pi).
``broken_pdf_with_delta``  ``broken_pdf`` with a declared (never sampled, zero)
                          delta reflection component: sampling tests the diffuse
                          component alone and fails it.
``broken_weight``         the sample weight is 1.1 x eval/pdf.
``broken_nan_grazing``    eval returns NaN for cos(theta_o) < 1e-3 (every check
                          whose own queries meet it fails, saying so; only
                          ``finite`` fails on its own law).
``broken_hidden_lobe``    eval adds a retro-reflective lobe 0.8 (n+2)/(2 pi)
                          cos^200(wi . wo) (reciprocal, albedo up to 1.3), which
                          the sampler never visits: it draws cosine directions on
                          the half of the hemisphere facing away from wi (pdf
                          2 cos/pi there, 0 on wi's side), consistently with its
                          pdf and weights.  Only the eval-only quadrature sees
                          the lobe; it is neither at the mirror direction nor at
                          the normal, so only the search over the sphere finds it.
``broken_transmission_gain``  Lambertian reflection R = 0.5 and Lambertian
                          transmission T = 0.7 on both sides (R + T = 1.2),
                          sampled half and half; sampling, pdf and weights are
                          consistent and it is reciprocal.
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
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            return self._record(ctx, si, wo, active & self._mask(si, wo),
                                +mi.BSDFFlags.DiffuseReflection)

        def _record(self, ctx, si, wo, active, sampled_type):
            """The (BSDFSample3f, weight) of direction ``wo`` drawn with true_pdf."""
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = wo
            bs.pdf = dr.select(active, self.true_pdf(wo), 0.0)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(sampled_type)
            bs.sampled_component = mi.UInt32(0)
            value = self.eval(ctx, si, wo, active)
            w = value / dr.select(bs.pdf > 0, bs.pdf, 1.0) * self.weight_factor()
            return bs, dr.select(active & (bs.pdf > 0), w, 0.0)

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

    class NegativeAlbedo(Base):
        """f = -R / pi: a sign error.  Its albedo is -R at every angle; its samples are
        drawn exactly from its pdf with weight eval / pdf (negative), and it is
        reciprocal: energy (albedo < 0) and finite (negative values) catch it."""
        reflectance = -R

    class WrongPdfWithDelta(WrongPdf):
        """``broken_pdf`` that also declares a delta reflection component (which it
        never samples and whose value is 0): a delta component must not switch the
        sampling check off; its non-delta component is tested alone."""

        def __init__(self, props):
            WrongPdf.__init__(self, props)
            self.m_components = [mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide,
                                 mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.FrontSide]
            self.m_flags = self.m_components[0] | self.m_components[1]

    class HiddenLobe(Base):
        n = 200.0

        def f(self, si, wo):
            lobe = dr.power(dr.maximum(dr.dot(si.wi, wo), 0.0), self.n)
            return R * dr.inv_pi + 0.8 * (self.n + 2) * dr.inv_two_pi * lobe

        def _away(self, si, wo):
            """wo on the half of the hemisphere facing away from wi (x < 0 at the normal)."""
            t = si.wi.x * wo.x + si.wi.y * wo.y
            flat = (si.wi.x * si.wi.x + si.wi.y * si.wi.y) < 1e-12
            return dr.select(flat, wo.x < 0, t < 0)

        def true_pdf(self, wo):
            return 2 * mi.warp.square_to_cosine_hemisphere_pdf(wo)

        def pdf(self, ctx, si, wo, active=True):
            ok = active & self._mask(si, wo) & self._away(si, wo)
            return dr.select(ok, self.true_pdf(wo), 0.0)

        def sample(self, ctx, si, sample1, sample2, active=True):
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            flip = ~self._away(si, wo)
            wo = mi.Vector3f(dr.select(flip, -wo.x, wo.x), dr.select(flip, -wo.y, wo.y), wo.z)
            return self._record(ctx, si, wo, active & self._mask(si, wo),
                                +mi.BSDFFlags.DiffuseReflection)

    class TransmissionGain(Base):
        T = 0.7

        def __init__(self, props):
            Base.__init__(self, props)
            self.m_flags = (mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.DiffuseTransmission
                            | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide)
            self.m_components = [self.m_flags]

        def _value(self, si, wo):
            ci, co = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
            same = ci * co > 0
            f = dr.select(same, R, self.T) * dr.inv_pi
            return dr.select((ci != 0) & (co != 0), f * dr.abs(co), 0.0)

        def eval(self, ctx, si, wo, active=True):
            return dr.select(active, mi.UnpolarizedSpectrum(self._value(si, wo)), 0.0)

        def pdf(self, ctx, si, wo, active=True):
            return dr.select(active & (mi.Frame3f.cos_theta(si.wi) != 0), self.true_pdf(wo), 0.0)

        def true_pdf(self, wo):
            return 0.5 * dr.abs(mi.Frame3f.cos_theta(wo)) * dr.inv_pi

        def sample(self, ctx, si, sample1, sample2, active=True):
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            ci = mi.Frame3f.cos_theta(si.wi)
            reflect = sample1 < 0.5
            side = dr.select(reflect, dr.sign(ci), -dr.sign(ci))
            return self._record(ctx, si, mi.Vector3f(wo.x, wo.y, wo.z * side),
                                active & (ci != 0),
                                dr.select(reflect, +mi.BSDFFlags.DiffuseReflection,
                                          +mi.BSDFFlags.DiffuseTransmission))

    return {"broken_nonreciprocal": NonReciprocal, "broken_energy_gain": EnergyGain,
            "broken_pdf": WrongPdf, "broken_pdf_with_delta": WrongPdfWithDelta,
            "broken_weight": WrongWeight,
            "broken_nan_grazing": NanGrazing, "broken_hidden_lobe": HiddenLobe,
            "broken_negative_albedo": NegativeAlbedo,
            "broken_transmission_gain": TransmissionGain}


#: Which checks must flag each fault; the others must pass.
EXPECTED_FAILURES = {
    "broken_nonreciprocal": {"reciprocity"},
    "broken_energy_gain": {"energy"},
    "broken_pdf": {"sampling"},
    "broken_pdf_with_delta": {"sampling"},
    "broken_weight": {"energy", "sampling"},
    "broken_nan_grazing": {"finite", "energy", "reciprocity", "sampling"},
    "broken_hidden_lobe": {"energy"},
    "broken_negative_albedo": {"energy", "finite"},
    "broken_transmission_gain": {"energy"},
}

#: Checks that fail only because their own queries met non-finite values (their
#: laws hold): they must say so, and have no failing finding of their own.
NON_FINITE_ONLY = {"broken_nan_grazing": {"energy", "reciprocity", "sampling"}}


#: A plugin file (its source) registering ``aborting_bsdf``, whose every query calls
#: ``os.abort()``, and ``hanging_bsdf``, whose every query sleeps for an hour: faults
#: that take a process down or hold it, which a report and ``check`` must survive.
CRASHING_PLUGINS = '''
import os, time
import mitsuba as mi

class Aborting(mi.BSDF):
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]
    def eval(self, ctx, si, wo, active=True):
        os.abort()
    pdf = eval_pdf = sample = eval
    def traverse(self, callback):
        pass

class Hanging(Aborting):
    def eval(self, ctx, si, wo, active=True):
        time.sleep(3600)
    eval_pdf = sample = pdf = eval

mi.register_bsdf("aborting_bsdf", lambda props: Aborting(props))
mi.register_bsdf("hanging_bsdf", lambda props: Hanging(props))
'''


def register():
    """Register the broken BSDFs for the current variant; returns their names."""
    for name, cls in _classes().items():
        mi.register_bsdf(name, cls)
    return list(EXPECTED_FAILURES)


if __name__ == "__brdfkit_import__":      # `brdfkit check --import tests/broken_bsdfs.py`
    register()
