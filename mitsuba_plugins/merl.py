"""A measured BRDF from the MERL database's binary format, ``type="merl"``.

f(wi, wo) is looked up in the file's table (:mod:`._merl`: 90 x 90 x 180 bins in
Rusinkiewicz's half/difference angles, theta_h indexed by sqrt(theta_h / 90 degrees))
with trilinear interpolation between bin centres (a Dr.Jit texture, mirrored at the
table's ends: f is even in phi_d for an isotropic material, and the table's phi_d
range [0, pi) is a period of it by reciprocity).  The half/difference angles are
symmetric in wi and wo, so the lookup is reciprocal by construction.  Unmeasured
entries (negative in the file) are 0.  One glossy-reflection component.

Parameters
----------
filename : str
    A MERL ``.binary`` file, relative to the scene's folder as Mitsuba resolves files
    (``mi.file_resolver``).  A file of the wrong size or sizes, a truncated one, one
    with NaN entries or one with no measured entry is refused with a one-line message
    naming it.
sampling : {'cosine', 'uniform', 'importance'}, default 'cosine'
    The cosine-weighted or the uniform hemisphere, or ``importance``: a tabulated
    density of the measured lobe, f cos(theta_o) from the table (nearest bin, channel
    mean) plus a tenth of the cosine density's, on a grid of 32 incident angles x 64
    theta_o x 64 (phi_o - phi_i folded into [0, pi], the sign drawn from the first
    random number), sampled by Mitsuba's ``MarginalContinuous2D1`` (bilinear in each
    grid, linear in theta_i).  Its pdf is that of the sampler itself, exactly, so the
    weight f cos / pdf is unbiased whatever the fit of density to lobe.

Every variant.  In spectral ones each texel's RGB is upsampled at load time
(:mod:`._srgb`): scale = max(rgb), the Jakob-Hanika coefficients of rgb / scale (so the
spectrum never exceeds the texel's largest component), and a lookup
evaluates the eight neighbouring texels' spectra at the path's wavelengths and
interpolates those, as Mitsuba's ``bitmap`` texture does (the upsampling is not linear:
interpolating RGB first would be another spectrum).

References: W. Matusik, H. Pfister, M. Brand, L. McMillan, "A data-driven reflectance
model", SIGGRAPH 2003 (the MERL database and ``BRDFRead.cpp``).
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from . import _merl, _srgb
from ._bases import bsdf_base
from ._common import PluginParameterError, hemisphere_direction, hemisphere_pdf, sample_record

NAME = "merl"
VARIANT = mi.variant()

SAMPLINGS = ("cosine", "uniform", "importance")


def _resolve(props):
    if "filename" not in props:
        raise PluginParameterError(NAME, "filename", None, "the path of a MERL .binary file")
    name = props["filename"]
    path = str(mi.file_resolver().resolve(name))
    return name, path


def polar(x, y, z):
    """The polar angle of (x, y, z) by atan2, which keeps the digits that acos loses near 0
    in float32 (where the sqrt index of theta_h is most sensitive)."""
    return dr.atan2(dr.sqrt(dr.square(x) + dr.square(y)), z)


def half_diff(wi, wo):
    """(theta_h, theta_d, phi_d in [0, pi)) of local directions, in Dr.Jit (as
    :func:`._merl.half_diff`, the polar angles by :func:`polar`)."""
    s = wi + wo
    length = dr.norm(s)
    h = s / dr.select(length > 0, length, 1.0)
    th = polar(h.x, h.y, h.z)
    ph = dr.atan2(h.y, h.x)
    sp, cp = dr.sincos(ph)
    x = cp * wi.x + sp * wi.y
    y = -sp * wi.x + cp * wi.y
    st, ct = dr.sincos(th)
    dx, dz = ct * x - st * wi.z, st * x + ct * wi.z
    td = polar(dx, y, dz)
    pd = dr.atan2(y, dx)
    pd = dr.select(pd < 0, pd + dr.pi, pd)
    return th, td, dr.minimum(pd, dr.pi)


def _solid_angle(pdf_uv, theta_o):
    """A density over (u, v) = (folded phi / pi, theta_o / (pi/2)) as one over solid
    angle: / (pi * pi/2 * sin(theta_o) * 2 sides), clamped where sin(theta_o) -> 0."""
    return dr.minimum(pdf_uv / (dr.square(dr.pi) * dr.maximum(dr.sin(theta_o), 1e-7)),
                      3.4028234663852886e38)


class Merl(bsdf_base()):
    """A MERL measured BRDF; see the module docstring."""

    _PLUGIN = NAME
    _CHOICES = {"sampling": (SAMPLINGS, "cosine")}

    def _load(self, props):
        self.m_filename, path = _resolve(props)
        try:
            table = _merl.read(path)
        except _merl.MerlFormatError as exc:
            raise PluginParameterError(NAME, "filename", self.m_filename,
                                       f"a MERL .binary file ({exc.reason})") from None
        super()._load(props)
        if self.m_sampling == "importance":
            density, nodes = _merl.sampler_density(table)
            self.m_sampler = mi.MarginalContinuous2D1(density, [nodes.tolist()],
                                                      normalize=True)
        data = np.nan_to_num(table, nan=0.0).transpose(1, 2, 3, 0)   # (th, td, pd, rgb)
        if mi.is_spectral:
            coeff, scale = _srgb.fetch_scaled(
                data, str(mi.file_resolver().resolve("data/srgb.coeff")))
            data = np.concatenate([coeff, scale[..., None]], axis=-1)
        self.m_table = mi.Texture3f(mi.TensorXf(np.ascontiguousarray(data, np.float32)),
                                    filter_mode=dr.FilterMode.Linear,
                                    wrap_mode=dr.WrapMode.Mirror)

    def _components(self):
        return [mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide]

    def lookup(self, wi, wo, wavelengths=None):
        """f(wi, wo) (no masking): a Color3f, or in a spectral variant the spectrum at
        ``wavelengths``."""
        th, td, pd = half_diff(wi, wo)
        pos = mi.Point3f(pd * dr.inv_pi, td * (2 * dr.inv_pi), dr.sqrt(th * (2 * dr.inv_pi)))
        if not mi.is_spectral:
            return mi.Color3f(self.m_table.eval(pos))
        if wavelengths is None:
            raise ValueError("merl.lookup: a spectral variant needs the wavelengths")
        # the 8 texels' spectra, weighted by the trilinear weights (texel k has bit 0 of
        # k in x, bit 1 in y, bit 2 in z, as eval_fetch orders them)
        shape = self.m_table.shape
        frac = [dr.fma(p, n, -0.5) for p, n in zip(pos, (shape[2], shape[1], shape[0]))]
        frac = [f - dr.floor(f) for f in frac]
        out = dr.zeros(mi.UnpolarizedSpectrum)
        for k, texel in enumerate(self.m_table.eval_fetch(pos)):
            w = 1.0
            for axis in range(3):
                w = w * (frac[axis] if (k >> axis) & 1 else 1.0 - frac[axis])
            coeff = mi.Vector3f(texel[0], texel[1], texel[2])
            out += (w * texel[3]) * mi.srgb_model_eval(coeff, wavelengths)
        return out

    def _angles(self, wi, wo):
        """theta_i, theta_o and |phi_o - phi_i| folded into [0, pi]."""
        ti, to = polar(wi.x, wi.y, wi.z), polar(wo.x, wo.y, wo.z)
        d = dr.abs(dr.atan2(wo.y, wo.x) - dr.atan2(wi.y, wi.x))
        return ti, to, dr.select(d > dr.pi, dr.two_pi - d, d)

    def _importance_pdf(self, wi, wo):
        """The importance sampler's solid-angle density at wo: its (u, v) density over
        2 pi^2/2 sin(theta_o) (u = folded phi over pi, v = theta_o over pi/2, the
        fold halving it)."""
        ti, to, d = self._angles(wi, wo)
        pdf_uv = self.m_sampler.eval(mi.Point2f(d * dr.inv_pi, to * (2 * dr.inv_pi)), [ti])
        return _solid_angle(pdf_uv, to)

    def _eval_pdf(self, ctx, si, wo, active):
        cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        active = active & (cos_i > 0) & (cos_o > 0)
        if not ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 0):
            active = active & False
        value = mi.Spectrum(self.lookup(si.wi, wo, si.wavelengths)) * cos_o
        if self.m_sampling == "importance":
            pdf = self._importance_pdf(si.wi, wo)
        else:
            pdf = hemisphere_pdf(self.m_sampling, wo)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    def _sample_importance(self, wi, sample1, sample2):
        pt, _ = self.m_sampler.sample(sample2, [polar(wi.x, wi.y, wi.z)])
        to, d = pt.y * (dr.pi / 2), pt.x * dr.pi
        phi = dr.atan2(wi.y, wi.x) + dr.select(sample1 < 0.5, d, -d)
        st, ct = dr.sincos(to)
        sp, cp = dr.sincos(phi)
        return mi.Vector3f(st * cp, st * sp, ct)

    def sample(self, ctx, si, sample1, sample2, active=True):
        if self.m_sampling == "importance":
            wo = self._sample_importance(si.wi, mi.Float(sample1), mi.Point2f(sample2))
        else:
            wo = hemisphere_direction(self.m_sampling, mi.Point2f(sample2))
        bs, weight = sample_record(wo, *self._eval_pdf(ctx, si, wo, active))
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
        return bs, weight

    def to_string(self):
        return f"Merl[\n  filename = {self.m_filename},\n  sampling = {self.m_sampling}\n]"


BSDF = Merl
