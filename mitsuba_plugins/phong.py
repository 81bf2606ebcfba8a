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

from ._bases import FloatParam, lobe_base
from ._common import check_exponent
from ._lobes import CosPowerLobe

NAME = "phong"
VARIANT = mi.variant()

FORMS = ("normalized", "brdf", "lighting")
SAMPLINGS = ("mixture", "cosine", "uniform")


class Phong(lobe_base()):
    """Phong BSDF (normalized, brdf or lighting form); see the module docstring."""

    _PLUGIN = NAME
    _FLOATS = {"exponent": FloatParam("m_exponent", 30.0, check_exponent)}
    _CHOICES = {"form": (FORMS, "normalized"), "sampling": (SAMPLINGS, "mixture")}

    @property
    def _ENERGY_SUBJECT(self):
        # only the normalized form is energy-bounded by design
        return "the normalized form" if self.m_form == "normalized" else None

    def _specular_albedo_factor(self):
        n = self._float("exponent")
        return {"normalized": 1.0, "brdf": dr.two_pi / (n + 2),
                "lighting": 2.0 / (n + 1)}[self.m_form]

    def _lobe(self, ctx, si, wo, ks, cos_i, cos_o, active):
        """ks cos^n(phi) times the form's factor, and the lobe's density about r(wi)."""
        n = self._float("exponent")
        lobe = CosPowerLobe(n)
        mirror = mi.Vector3f(-si.wi.x, -si.wi.y, si.wi.z)
        d = 0.5 * dr.squared_norm(mirror - wo)
        if self.m_form == "normalized":
            spec_cos = (n + 2) * dr.inv_two_pi * cos_o
        elif self.m_form == "brdf":
            spec_cos = cos_o
        elif ctx.mode == mi.TransportMode.Radiance:   # lighting, light along wo
            spec_cos = mi.Float(dr.inv_pi)
        else:                                         # lighting, light along wi
            spec_cos = dr.inv_pi * cos_o / dr.select(active, cos_i, 1.0)
        value = lobe.value(d)
        return ks * (value * spec_cos), (n + 1) * dr.inv_two_pi * value

    def _sample_lobe(self, si, sample2):
        """A direction with density (n+1)/(2 pi) cos^n about r(wi), accurate for n -> 1e5."""
        local = CosPowerLobe(self._float("exponent")).sample(sample2)
        return mi.Frame3f(mi.Vector3f(-si.wi.x, -si.wi.y, si.wi.z)).to_world(local)


BSDF = Phong
