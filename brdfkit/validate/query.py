"""Vectorised queries of a Mitsuba BSDF in its local frame, returning numpy arrays.

Every check goes through these few functions, so that how a BSDF is asked
(surface interaction, context, wavelengths) is decided in one place.  They need
a JIT variant (``llvm_*`` or ``cuda_*``): in ``scalar_*`` variants one query is
one Python call per direction.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import EnvironmentProblem

#: Wavelengths (nm) the spectral variants are queried at, one per channel.
SPECTRAL_WAVELENGTHS = (400.0, 500.0, 600.0, 700.0)


def require_jit():
    """Raise unless the active variant is vectorised."""
    if not dr.is_jit_v(mi.Float):
        raise EnvironmentProblem(
            f"validation needs a vectorised variant (llvm_ad_rgb, cuda_ad_rgb, ...); "
            f"the active variant is {mi.variant()!r}")


def directions(v):
    """An (N, 3) array of local directions as an mi.Vector3f."""
    v = np.asarray(v, dtype=np.float32).reshape(-1, 3)
    return mi.Vector3f(v[:, 0], v[:, 1], v[:, 2])


def interaction(wi):
    """A SurfaceInteraction3f at uv (0.5, 0.5) with a z-up frame and incident ``wi``."""
    wi = directions(wi) if not isinstance(wi, mi.Vector3f) else wi
    n = dr.width(wi)
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = wi
    si.uv = mi.Point2f(0.5, 0.5)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Normal3f(0, 0, 1))
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(*SPECTRAL_WAVELENGTHS)
    return si


def _channels(spectrum):
    return np.atleast_2d(np.array(spectrum, dtype=np.float64))


def context(mode="radiance"):
    ctx = mi.BSDFContext()
    ctx.mode = mi.TransportMode.Radiance if mode == "radiance" else mi.TransportMode.Importance
    return ctx


def eval_pdf(bsdf, wi, wo, mode="radiance"):
    """(f cos(theta_o) as (C, N), pdf as (N,)) through ``eval`` and ``pdf`` separately."""
    si, wo = interaction(wi), directions(wo)
    ctx = context(mode)
    value = bsdf.eval(ctx, si, wo)
    pdf = bsdf.pdf(ctx, si, wo)
    return _channels(value), np.array(pdf, dtype=np.float64)


def evaluate(bsdf, wi, wo, mode="radiance"):
    """f cos(theta_o) as a (C, N) array."""
    si, wo = interaction(wi), directions(wo)
    return _channels(bsdf.eval(context(mode), si, wo))


def sample(bsdf, wi, u1, u2, mode="radiance"):
    """Sample ``bsdf``: dict of numpy arrays wo (N, 3), pdf (N,), weight (C, N)."""
    si = interaction(wi)
    u1 = mi.Float(np.asarray(u1, dtype=np.float32))
    u2 = np.asarray(u2, dtype=np.float32).reshape(-1, 2)
    bs, weight = bsdf.sample(context(mode), si, u1, mi.Point2f(u2[:, 0], u2[:, 1]))
    return {"wo": np.array(bs.wo, dtype=np.float64).T.reshape(-1, 3),
            "pdf": np.array(bs.pdf, dtype=np.float64).ravel(),
            "weight": _channels(weight)}


def spherical(theta, phi):
    """Unit vectors for polar angle ``theta`` and azimuth ``phi`` (radians), (N, 3)."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    s = np.sin(theta)
    return np.stack([s * np.cos(phi), s * np.sin(phi), np.cos(theta)], axis=-1)


def incident(theta_deg):
    """Incident directions in the xz-plane for polar angles in degrees, (N, 3)."""
    return spherical(np.radians(np.asarray(theta_deg, float)), 0.0)


def rng(seed):
    """The numpy generator every check draws its random numbers from."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0xB2DF]))
