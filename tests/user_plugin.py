"""A user's BSDF plugin file, as text: what the contract suite's user-facing tests run
(tests/test_contract.py, and scripts/wheel_smoke.sh against the installed wheel)."""

SOURCE = '''
import drjit as dr
import mitsuba as mi


class Halfway(mi.BSDF):
    """A user's Lambertian BSDF with a traversed, checked reflectance."""

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.m_r = dr.opaque(mi.Float, props.get("reflectance", 0.5))
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def _ok(self):
        return dr.all((self.m_r >= 0) & (self.m_r <= 1))

    def eval(self, ctx, si, wo, active=True):
        c = mi.Frame3f.cos_theta(wo)
        ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (c > 0)
        return dr.select(ok, mi.Spectrum(self.m_r * dr.inv_pi * c), 0.0)

    def pdf(self, ctx, si, wo, active=True):
        ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
        return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def sample(self, ctx, si, s1, s2, active=True):
        wo = mi.warp.square_to_cosine_hemisphere(mi.Point2f(s2))
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo, bs.eta = wo, 1.0
        bs.pdf = self.pdf(ctx, si, wo, active)
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        value = self.eval(ctx, si, wo, active)
        return bs, dr.select(bs.pdf > 0, value / dr.select(bs.pdf > 0, bs.pdf, 1.0), 0.0)

    def traverse(self, callback):
        callback.put("reflectance", self.m_r, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=[]):
        if not self._ok():
            self.m_r = dr.opaque(mi.Float, 0.5)
            raise ValueError("halfway: reflectance must be in [0, 1]")
        dr.make_opaque(self.m_r)


mi.register_bsdf("halfway", Halfway)
'''
