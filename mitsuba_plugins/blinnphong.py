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

from ._common import (bsdf_base, channel_mean, check_exponent, check_range, choice, cos_power,
                      get_reflectance, glossy_label, sample_record, stored_code, stored_float,
                      value_of)

VARIANT = mi.variant()

SAMPLINGS = ("mixture", "cosine", "uniform")

_FLOAT_MAX = 3.4028234663852886e38


def normalization(n):
    """C(n) = (n+2)(n+4) / (8 pi (n + 2^(-n/2))), written so that it stays finite
    for every float32 n: (n+2)/(8 pi) <= 1.4e37, and (n+4)/(n + 2^(-n/2)) lies in
    [1, 4] (its denominator is >= 1)."""
    return (n + 2) * (dr.inv_pi / 8) * ((n + 4) / (n + dr.exp2(-0.5 * n)))


class BlinnPhong(bsdf_base()):
    """Normalised Blinn-Phong BSDF; see the module docstring."""

    _PLUGIN = "blinnphong"
    _TEXTURES = {"diffuse_reflectance": "m_kd", "specular_reflectance": "m_ks"}
    _FLOATS = {"exponent": "m_exponent"}

    def __init__(self, props):
        super().__init__(props)
        self.m_kd = get_reflectance(props, "blinnphong", "diffuse_reflectance", 0.5)
        self.m_ks = get_reflectance(props, "blinnphong", "specular_reflectance", 0.2)
        self.m_sampling = choice(props, "blinnphong", "sampling", SAMPLINGS, "mixture")
        self.m_sampling_code = stored_code(SAMPLINGS.index(self.m_sampling))
        self.m_exponent = stored_float(check_exponent("blinnphong",
                                                      props.get("exponent", 30.0)))
        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse, glossy]
        self.m_flags = diffuse | glossy
        self._settle(load=True)

    @property
    def sampling(self):
        """The sampling strategy's name (``mi.traverse`` holds its index in SAMPLINGS)."""
        return self.m_sampling

    def _check(self, values):
        """Raise for a bad parameter; return the warnings to issue."""
        for name in self._TEXTURES:
            check_range("blinnphong", name, *values[name])
        check_exponent("blinnphong", values["exponent"])
        top = max(a + b for a, b in zip(values["diffuse_reflectance"][1],
                                        values["specular_reflectance"][1]))
        if top > 1 + 1e-6:                    # float32 rounding of kd + ks = 1 is fine
            return [f"diffuse_reflectance + specular_reflectance reaches {top:.6g} > 1 in "
                    f"some channel: the BSDF then reflects more energy than it receives"]
        return []

    # -- the physics, in one place -------------------------------------------------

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
        wd, ws = channel_mean(kd), channel_mean(ks)   # albedos at normal incidence
        return kd, ks, dr.select(wd + ws > 0, ws / (wd + ws), 0.5)

    def _eval_pdf(self, ctx, si, wo, active, terms=None):
        """(f cos(theta_o), pdf): the hemisphere masking every method shares."""
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        active = active & (cos_i > 0) & (cos_o > 0)
        kd, ks, p_lobe = self._terms(ctx, si, active) if terms is None else terms
        n = value_of(self.m_exponent)
        # h = s/|s|, s = wi + wo; 1 - cos(theta_h) = (sx^2 + sy^2) / (|s| (|s| + sz)),
        # which keeps its digits for sharp lobes.  s = 0 (wo = -wi): h undefined, f = 0.
        s = si.wi + wo
        len2 = dr.squared_norm(s)
        defined = (len2 > 0) & (s.z > 0)
        length = dr.sqrt(dr.select(defined, len2, 1.0))
        d = dr.select(defined, (dr.square(s.x) + dr.square(s.y)) /
                      (length * (length + dr.select(defined, s.z, 1.0))), 1.0)
        lobe = dr.select(defined, cos_power(d, n), 0.0)
        value = kd * (dr.inv_pi * cos_o) + ks * (normalization(n) * lobe * cos_o)
        if self.m_sampling == "uniform":
            pdf = mi.Float(dr.inv_two_pi)
        else:
            # 4 |wo . h| = 2 |s|; the density is clamped where it would overflow
            lobe_pdf = dr.minimum((n + 1) * dr.inv_two_pi * lobe / (2 * length), _FLOAT_MAX)
            pdf = dr.lerp(mi.warp.square_to_cosine_hemisphere_pdf(wo), lobe_pdf, p_lobe)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    def _sample_half_vector(self, sample2):
        """h with density (n+1)/(2 pi) cos^n(theta_h) about the normal, for n -> 1e5."""
        t = dr.log(1.0 - sample2.x) / (value_of(self.m_exponent) + 1)   # log cos <= 0
        x = 2 * t
        sin2 = dr.select(x > -1e-2, -x * (1 + x * (0.5 + x / 6)), 1 - dr.exp(x))
        sin_t = dr.safe_sqrt(sin2)
        s, c = dr.sincos(dr.two_pi * sample2.y)
        return mi.Vector3f(sin_t * c, sin_t * s, dr.exp(t))

    # -- the mi.BSDF interface ---------------------------------------------------------

    def sample(self, ctx, si, sample1, sample2, active=True):
        sample1, sample2 = mi.Float(sample1), mi.Point2f(sample2)   # lists, floats, ...
        terms = self._terms(ctx, si, active)
        choose_lobe = sample1 < terms[2]
        if self.m_sampling == "uniform":
            wo = mi.warp.square_to_uniform_hemisphere(sample2)
        else:
            h = self._sample_half_vector(sample2)
            reflected = 2 * dr.dot(si.wi, h) * h - si.wi
            wo = dr.select(choose_lobe, reflected,
                           mi.warp.square_to_cosine_hemisphere(sample2))
        return sample_record(wo, *self._eval_pdf(ctx, si, wo, active, terms),
                             glossy_label(ctx, choose_lobe))

    def eval_diffuse_reflectance(self, si, active=True):
        return self.m_kd.eval(si, active)

    def traverse(self, callback):
        callback.put("diffuse_reflectance", self.m_kd, mi.ParamFlags.Differentiable)
        callback.put("specular_reflectance", self.m_ks, mi.ParamFlags.Differentiable)
        callback.put("exponent", self.m_exponent, mi.ParamFlags.Differentiable)
        # sampling chooses the code path: a read-only code (load a new BSDF to change it)
        callback.put("sampling", self.m_sampling_code,
                     mi.ParamFlags.ReadOnly | mi.ParamFlags.NonDifferentiable)

    def to_string(self):
        return (f"BlinnPhong[\n  sampling = {self.m_sampling},\n"
                f"  exponent = {value_of(self.m_exponent)},\n"
                f"  diffuse_reflectance = {self.m_kd},\n"
                f"  specular_reflectance = {self.m_ks}\n]")
