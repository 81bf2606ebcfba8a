"""Phong's empirical specular model as a Mitsuba BSDF, ``type="phong"``, in three forms.

With cos(phi) = max(0, r(wi) . wo), r(w) = (-x, -y, z) the mirror direction in
the local frame, and kd, ks, n the diffuse and specular reflectances and the
exponent, the forms (``form=...``) are

``normalized`` (default; Lafortune & Willems 1994)
    f = kd/pi + ks (n+2)/(2 pi) cos^n(phi).  Reciprocal; the directional albedo at
    normal incidence is exactly kd + ks and never above it elsewhere.
``brdf``
    f = kd/pi + ks cos^n(phi): the naive transcription of Phong's term as a BRDF.
    Reciprocal, not normalised (its specular albedo is ks 2 pi/(n+2) at normal
    incidence).
``lighting``
    The lecture's lighting equation I = kd I_L (n.l) + ks I_L cos^n(phi), read with
    I_L = E/pi so that its diffuse term is Lambert's:
    f = kd/pi + ks cos^n(phi) / (pi cos(theta_l)), theta_l the angle of the
    direction toward the light (wo in radiance transport, wi in importance
    transport).  Not reciprocal, and its albedo grows without bound toward
    grazing light.  It exists to be studied, not to render with.

Sampling (``sampling=...``): ``mixture`` (default) picks the cosine-hemisphere
warp or a cos^n lobe about r(wi) (pdf (n+1)/(2 pi) cos^n(phi)) with probabilities
proportional to the two terms' albedos at normal incidence (channel means of kd
and of ks times the form's specular albedo factor, evaluated at the hit point),
and reports the exact mixture pdf; lobe samples below the horizon carry zero
weight.  ``cosine`` and ``uniform`` sample the whole hemisphere that way (for
convergence studies).  This is the scheme of Mitsuba 0.6's ``phong`` plugin.

Parameters
----------
diffuse_reflectance : float, rgb or texture, default 0.5
    kd, >= 0 in every channel.
specular_reflectance : float, rgb or texture, default 0.2
    ks, >= 0 in every channel.
exponent : float, default 30
    n >= 0 (finite).  Differentiable, and changing it through ``mi.traverse``
    recompiles no kernel.
form : {'normalized', 'brdf', 'lighting'}, default 'normalized'
sampling : {'mixture', 'cosine', 'uniform'}, default 'mixture'
    ``form`` and ``sampling`` select code paths; ``mi.traverse`` shows them
    read-only (change them by loading a new BSDF).

``normalized`` with kd + ks > 1 in some channel logs a warning (energy gain);
the other forms are not energy-bounded by design and do not warn.

References
----------
B. T. Phong, "Illumination for computer generated pictures", CACM 18(6), 1975.
E. P. Lafortune and Y. D. Willems, "Using the modified Phong reflectance model
for physically based rendering", KU Leuven CW 197, 1994.
W. Jakob, Mitsuba 0.6 ``src/bsdfs/phong.cpp``.
"""

import drjit as dr
import mitsuba as mi

from ._common import (bsdf_base, channel_mean, check_exponent, choice, cos_power,
                      get_reflectance, opaque_float, sample_weight)

VARIANT = mi.variant()

FORMS = ("normalized", "brdf", "lighting")
SAMPLINGS = ("mixture", "cosine", "uniform")


class Phong(bsdf_base()):
    """Phong BSDF (normalized, brdf or lighting form); see the module docstring."""

    def __init__(self, props):
        super().__init__(props)
        self.m_kd, kd_range = get_reflectance(props, "phong", "diffuse_reflectance", 0.5)
        self.m_ks, ks_range = get_reflectance(props, "phong", "specular_reflectance", 0.2)
        self.m_form = choice(props, "phong", "form", FORMS, "normalized")
        self.m_sampling = choice(props, "phong", "sampling", SAMPLINGS, "mixture")
        n = props.get("exponent", 30.0)
        self.m_exponent = opaque_float(check_exponent("phong", n))
        if self.m_form == "normalized":
            sums = [a + b for a, b in zip(kd_range[1], ks_range[1])]
            if max(sums) > 1 + 1e-6:           # float32 rounding of kd + ks = 1 is fine
                mi.Log(mi.LogLevel.Warn,
                       f"phong: diffuse_reflectance + specular_reflectance reaches "
                       f"{max(sums):.3g} > 1 in some channel: the normalized form then "
                       f"reflects more energy than it receives")
        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse, glossy]
        self.m_flags = diffuse | glossy

    # -- the physics, in one place -------------------------------------------------

    def _specular_albedo_factor(self):
        """Specular albedo per unit ks at normal incidence, for lobe selection."""
        n = self.m_exponent
        return {"normalized": 1.0, "brdf": dr.two_pi / (n + 2),
                "lighting": 2.0 / (n + 1)}[self.m_form]

    def _terms(self, ctx, si, active):
        """(kd, ks, probability of sampling the lobe), honouring ctx's components."""
        use_d = ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0)
        use_s = ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1)
        kd = self.m_kd.eval(si, active) if use_d else dr.zeros(mi.UnpolarizedSpectrum)
        ks = self.m_ks.eval(si, active) if use_s else dr.zeros(mi.UnpolarizedSpectrum)
        if self.m_sampling != "mixture" or not use_s:
            return kd, ks, mi.Float(0.0)
        if not use_d:
            return kd, ks, mi.Float(1.0)
        wd = channel_mean(kd)
        ws = channel_mean(ks) * self._specular_albedo_factor()
        return kd, ks, dr.select(wd + ws > 0, ws / (wd + ws), 0.5)

    def _eval_pdf(self, ctx, si, wo, active, terms=None):
        """(f cos(theta_o), pdf): the hemisphere masking every method shares."""
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        active = active & (cos_i > 0) & (cos_o > 0)
        kd, ks, p_lobe = self._terms(ctx, si, active) if terms is None else terms
        n = self.m_exponent
        mirror = mi.Vector3f(-si.wi.x, -si.wi.y, si.wi.z)
        lobe = cos_power(0.5 * dr.squared_norm(mirror - wo), n)
        if self.m_form == "normalized":
            spec_cos = (n + 2) * dr.inv_two_pi * cos_o
        elif self.m_form == "brdf":
            spec_cos = cos_o
        elif ctx.mode == mi.TransportMode.Radiance:   # lighting, light along wo
            spec_cos = mi.Float(dr.inv_pi)
        else:                                         # lighting, light along wi
            spec_cos = dr.inv_pi * cos_o / dr.select(active, cos_i, 1.0)
        value = kd * (dr.inv_pi * cos_o) + ks * (lobe * spec_cos)
        if self.m_sampling == "uniform":
            pdf = mi.Float(dr.inv_two_pi)
        else:
            pdf = dr.lerp(mi.warp.square_to_cosine_hemisphere_pdf(wo),
                          (n + 1) * dr.inv_two_pi * lobe, p_lobe)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    def _sample_lobe(self, wi, sample2):
        """A direction with density (n+1)/(2 pi) cos^n about r(wi), accurate for n -> 1e5."""
        t = dr.log(1.0 - sample2.x) / (self.m_exponent + 1)     # log cos(alpha) <= 0
        x = 2 * t
        sin2 = dr.select(x > -1e-2, -x * (1 + x * (0.5 + x / 6)), 1 - dr.exp(x))
        sin_a = dr.safe_sqrt(sin2)
        s, c = dr.sincos(dr.two_pi * sample2.y)
        local = mi.Vector3f(sin_a * c, sin_a * s, dr.exp(t))
        return mi.Frame3f(mi.Vector3f(-wi.x, -wi.y, wi.z)).to_world(local)

    # -- the mi.BSDF interface ---------------------------------------------------------

    def sample(self, ctx, si, sample1, sample2, active=True):
        terms = self._terms(ctx, si, active)
        choose_lobe = sample1 < terms[2]
        if self.m_sampling == "uniform":
            wo = mi.warp.square_to_uniform_hemisphere(sample2)
        else:
            wo = dr.select(choose_lobe, self._sample_lobe(si.wi, sample2),
                           mi.warp.square_to_cosine_hemisphere(sample2))
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = wo
        value, bs.pdf = self._eval_pdf(ctx, si, wo, active, terms)
        bs.eta = 1.0
        bs.sampled_component = dr.select(choose_lobe, mi.UInt32(1), mi.UInt32(0))
        bs.sampled_type = dr.select(choose_lobe, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                    mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
        return bs, sample_weight(value, bs.pdf)

    def eval_diffuse_reflectance(self, si, active=True):
        return self.m_kd.eval(si, active)

    def traverse(self, callback):
        callback.put("diffuse_reflectance", self.m_kd, mi.ParamFlags.Differentiable)
        callback.put("specular_reflectance", self.m_ks, mi.ParamFlags.Differentiable)
        callback.put("exponent", self.m_exponent, mi.ParamFlags.Differentiable)
        # form and sampling choose the code path: visible, read-only (load a new BSDF)
        callback.put("form", self.m_form, mi.ParamFlags.ReadOnly)
        callback.put("sampling", self.m_sampling, mi.ParamFlags.ReadOnly)

    def parameters_changed(self, keys):
        if "exponent" in keys or not keys:
            if dr.is_jit_v(mi.Float):
                if not dr.grad_enabled(self.m_exponent):
                    check_exponent("phong", self.m_exponent[0])
                # A value set through mi.traverse arrives as a literal; keep it a
                # variable so that the kernels need not be compiled again.
                dr.make_opaque(self.m_exponent)
            else:
                check_exponent("phong", self.m_exponent)

    def to_string(self):
        return (f"Phong[\n  form = {self.m_form},\n  sampling = {self.m_sampling},\n"
                f"  exponent = {self.m_exponent},\n  diffuse_reflectance = {self.m_kd},\n"
                f"  specular_reflectance = {self.m_ks}\n]")
