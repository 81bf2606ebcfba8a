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
    grazing light: with light along wi and n = 1 it is
    kd + ks (2/3) ((pi - theta) cos(theta) + sin(theta)) / (pi cos(theta)), which
    for ks = 0.8 exceeds 1 from theta = 70.3 degrees with kd = 0.2 and from 76.2
    degrees with kd = 0.  It exists to be studied, not to render with.

Sampling (``sampling=...``): ``mixture`` (default) picks the cosine-hemisphere
warp or a cos^n lobe about r(wi) (pdf (n+1)/(2 pi) cos^n(phi)) with probabilities
proportional to the two terms' albedos at normal incidence: the channel means of
kd and of ks (times the form's specular albedo factor) at the hit point.  It
reports the exact mixture pdf; lobe samples below the horizon carry zero weight.
``cosine`` and ``uniform`` sample the whole hemisphere that way (for convergence
studies).  Mitsuba 0.6's ``phong`` has the same two-strategy structure, but picks
the lobe with one constant probability computed at load time from the luminance
of each texture's average (and rescales kd + ks > 1 down to 1, where this plugin
warns).  Channel means are used here because they mean the same thing in RGB and
spectral variants (a luminance of four sampled wavelengths would need their CIE Y
weights); the choice changes only the variance, never the expected value.  For
kd = (0.7, 0.2, 0.1), ks = (0.1, 0.3, 0.6) the lobe probability is 0.5 here and
0.483 with luminance, so the pdfs differ by up to 3.6 %.

Parameters
----------
diffuse_reflectance : float, rgb or texture, default 0.5
    kd, finite and >= 0 in every channel.
specular_reflectance : float, rgb or texture, default 0.2
    ks, finite and >= 0 in every channel.
exponent : float, default 30
    n >= 0, finite in the precision it is stored in (float32: n <= 3.4e38; 1e40
    is refused).  That bound keeps evaluation finite: the peak (n+2)/(2 pi) and
    the lobe pdf stay below 5.5e37, so f overflows only for ks > 2 pi at that n.
    Differentiable, and changing it through ``mi.traverse`` recompiles no kernel.
form : {'normalized', 'brdf', 'lighting'}, default 'normalized'
sampling : {'mixture', 'cosine', 'uniform'}, default 'mixture'
    ``form`` and ``sampling`` select code paths, fixed at load time (load a new
    BSDF to change them).  ``mi.traverse`` shows them as read-only integer codes,
    the index in :data:`FORMS` and :data:`SAMPLINGS` (the C++ traversal behind
    ``has_attribute`` takes Dr.Jit types only, not strings); the properties
    ``.form`` and ``.sampling`` and ``str(bsdf)`` give the names.

Every parameter set through ``mi.traverse`` is checked by ``params.update()`` with
the load-time rule; a bad value raises :class:`~mitsuba_plugins.PluginParameterError`
and the previous values of everything that update changed are put back.

``normalized`` with kd + ks > 1 in some channel issues an
:class:`~mitsuba_plugins.EnergyWarning` (energy gain; once per distinct message);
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

from ._common import (bsdf_base, channel_mean, check_exponent, check_range, choice, cos_power,
                      get_reflectance, glossy_label, sample_record, stored_code, stored_float,
                      value_of)

VARIANT = mi.variant()

FORMS = ("normalized", "brdf", "lighting")
SAMPLINGS = ("mixture", "cosine", "uniform")


class Phong(bsdf_base()):
    """Phong BSDF (normalized, brdf or lighting form); see the module docstring."""

    _PLUGIN = "phong"
    _TEXTURES = {"diffuse_reflectance": "m_kd", "specular_reflectance": "m_ks"}
    _FLOATS = {"exponent": "m_exponent"}

    def __init__(self, props):
        super().__init__(props)
        self.m_kd = get_reflectance(props, "phong", "diffuse_reflectance", 0.5)
        self.m_ks = get_reflectance(props, "phong", "specular_reflectance", 0.2)
        self.m_form = choice(props, "phong", "form", FORMS, "normalized")
        self.m_sampling = choice(props, "phong", "sampling", SAMPLINGS, "mixture")
        self.m_form_code = stored_code(FORMS.index(self.m_form))
        self.m_sampling_code = stored_code(SAMPLINGS.index(self.m_sampling))
        self.m_exponent = stored_float(check_exponent("phong", props.get("exponent", 30.0)))
        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse, glossy]
        self.m_flags = diffuse | glossy
        self._settle(load=True)

    @property
    def form(self):
        """The form's name (``mi.traverse`` holds its code, the index in FORMS)."""
        return self.m_form

    @property
    def sampling(self):
        """The sampling strategy's name (``mi.traverse`` holds its index in SAMPLINGS)."""
        return self.m_sampling

    def _check(self, values):
        """Raise for a bad parameter; return the warnings to issue."""
        for name in self._TEXTURES:
            check_range("phong", name, *values[name])
        check_exponent("phong", values["exponent"])
        if self.m_form != "normalized":
            return []
        top = max(a + b for a, b in zip(values["diffuse_reflectance"][1],
                                        values["specular_reflectance"][1]))
        if top > 1 + 1e-6:                    # float32 rounding of kd + ks = 1 is fine
            return [f"diffuse_reflectance + specular_reflectance reaches {top:.6g} > 1 in "
                    f"some channel: the normalized form then reflects more energy than it "
                    f"receives"]
        return []

    # -- the physics, in one place -------------------------------------------------

    def _specular_albedo_factor(self):
        """Specular albedo per unit ks at normal incidence, for lobe selection."""
        n = value_of(self.m_exponent)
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
        n = value_of(self.m_exponent)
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
        t = dr.log(1.0 - sample2.x) / (value_of(self.m_exponent) + 1)   # log cos(alpha) <= 0
        x = 2 * t
        sin2 = dr.select(x > -1e-2, -x * (1 + x * (0.5 + x / 6)), 1 - dr.exp(x))
        sin_a = dr.safe_sqrt(sin2)
        s, c = dr.sincos(dr.two_pi * sample2.y)
        local = mi.Vector3f(sin_a * c, sin_a * s, dr.exp(t))
        return mi.Frame3f(mi.Vector3f(-wi.x, -wi.y, wi.z)).to_world(local)

    # -- the mi.BSDF interface ---------------------------------------------------------

    def sample(self, ctx, si, sample1, sample2, active=True):
        sample1, sample2 = mi.Float(sample1), mi.Point2f(sample2)   # lists, floats, ...
        terms = self._terms(ctx, si, active)
        choose_lobe = sample1 < terms[2]
        if self.m_sampling == "uniform":
            wo = mi.warp.square_to_uniform_hemisphere(sample2)
        else:
            wo = dr.select(choose_lobe, self._sample_lobe(si.wi, sample2),
                           mi.warp.square_to_cosine_hemisphere(sample2))
        return sample_record(wo, *self._eval_pdf(ctx, si, wo, active, terms),
                             glossy_label(ctx, choose_lobe))

    def eval_diffuse_reflectance(self, si, active=True):
        return self.m_kd.eval(si, active)

    def traverse(self, callback):
        callback.put("diffuse_reflectance", self.m_kd, mi.ParamFlags.Differentiable)
        callback.put("specular_reflectance", self.m_ks, mi.ParamFlags.Differentiable)
        callback.put("exponent", self.m_exponent, mi.ParamFlags.Differentiable)
        # form and sampling choose the code path: read-only codes (load a new BSDF)
        fixed = mi.ParamFlags.ReadOnly | mi.ParamFlags.NonDifferentiable
        callback.put("form", self.m_form_code, fixed)
        callback.put("sampling", self.m_sampling_code, fixed)

    def to_string(self):
        return (f"Phong[\n  form = {self.m_form},\n  sampling = {self.m_sampling},\n"
                f"  exponent = {value_of(self.m_exponent)},\n"
                f"  diffuse_reflectance = {self.m_kd},\n"
                f"  specular_reflectance = {self.m_ks}\n]")
