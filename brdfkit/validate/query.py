"""Vectorised queries of a Mitsuba BSDF in its local frame.

Every check goes through these few functions, so that how a BSDF is asked
(surface interaction, context, wavelengths) is decided in one place.  The
``*_jit`` functions take and return Dr.Jit arrays and are what the checks' hot
paths use (data stays in the JIT; only reductions come back); the plain ones
take and return numpy arrays, for small query sets and for tests.  They need a
JIT variant (``llvm_*`` or ``cuda_*``): in ``scalar_*`` variants one query is one
Python call per direction.
"""

import time

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import EnvironmentProblem

#: Wavelengths (nm) the spectral variants are queried at, one per channel.
SPECTRAL_WAVELENGTHS = (400.0, 500.0, 600.0, 700.0)

#: Directions queried (eval, pdf or sample: one each) and seconds spent in the calls,
#: since the last :func:`reset_stats`; the check-speed benchmark reads them.
STATS = {"queries": 0, "seconds": 0.0}


def reset_stats():
    STATS.update(queries=0, seconds=0.0)


class timed:
    """Context manager adding ``count`` queries and the time taken to :data:`STATS`."""

    def __init__(self, count):
        self.count = count

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        dr.sync_thread()        # kernels run asynchronously: wait for them
        STATS["queries"] += self.count
        STATS["seconds"] += time.perf_counter() - self.t0
        return False


def require_jit():
    """Raise unless the active variant is vectorised."""
    if not dr.is_jit_v(mi.Float):
        raise EnvironmentProblem(
            f"validation needs a vectorised variant (llvm_ad_rgb, cuda_ad_rgb, ...); "
            f"the active variant is {mi.variant()!r}")


_ALIGN = 64
_DTYPES = {dr.VarType.Float32: np.float32, dr.VarType.Float64: np.float64,
           dr.VarType.UInt32: np.uint32, dr.VarType.Int32: np.int32}


def to_jit(cls, x):
    """A flat Dr.Jit array of type ``cls`` (mi.Float, mi.Float64, mi.UInt32, ...) holding
    a fresh 64-byte-aligned copy of the numpy data ``x``.

    Every numpy array the validator gives Dr.Jit goes through here.  Dr.Jit maps
    contiguous numpy memory without copying it, and compiles each kernel for the
    alignment of the memory it reads: arrays that numpy happened to allocate at other
    alignments make the same kernel compile again (one variant per combination of
    aligned inputs, at tens of milliseconds each), and a later write into a mapped
    numpy array would change values Dr.Jit has not computed with yet.
    """
    dtype = np.dtype(_DTYPES[dr.type_v(cls)])
    x = np.asarray(x)
    n, size = x.size, dtype.itemsize
    buf = np.empty(n + _ALIGN // size, dtype)
    start = (-buf.__array_interface__["data"][0] % _ALIGN) // size
    out = buf[start:start + n]
    np.copyto(out.reshape(x.shape), x, casting="unsafe")   # one copy, cast included
    return cls(out)


def to_numpy(x, dtype=np.float64):
    """A Dr.Jit array as numpy: (C, N) for a nested one (a Spectrum, a Vector3f), (N,)
    for a flat one.

    A nested array is evaluated once and copied channel by channel: numpy's own
    conversion of a nested array runs a kernel that scatters the channels into one
    buffer at offsets of the array's width, a literal, so that every new width (every
    round of an adaptive quadrature) compiles that kernel again.  Each channel is
    converted straight into its row of one array (a channel of width 1 broadcast):
    converting each into an array of its own and stacking them took 12 times as long
    for a (3, 50 000) spectrum, measured."""
    if dr.depth_v(x) > 1:
        dr.eval(x)
        out = np.empty((len(x), dr.width(x)), dtype)
        for i in range(len(x)):
            out[i] = np.asarray(x[i])
        return out
    return np.array(x, dtype)


def directions(v):
    """An mi.Vector3f from an (N, 3) array (or an mi.Vector3f/Vector3d, converted)."""
    if isinstance(v, (mi.Vector3f, mi.Vector3d)):
        return mi.Vector3f(v)
    v = np.asarray(v, dtype=np.float32).reshape(-1, 3)
    return mi.Vector3f(*(to_jit(mi.Float, v[:, c]) for c in range(3)))


def interaction(wi):
    """A SurfaceInteraction3f at uv (0.5, 0.5) with a z-up frame and incident ``wi``."""
    wi = directions(wi)
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(wi))
    si.wi = wi
    si.uv = mi.Point2f(0.5, 0.5)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Normal3f(0, 0, 1))
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(*SPECTRAL_WAVELENGTHS)
    return si


def context(mode="radiance"):
    ctx = mi.BSDFContext()
    ctx.mode = mi.TransportMode.Radiance if mode == "radiance" else mi.TransportMode.Importance
    return ctx


def channels(spectrum):
    """A Dr.Jit Spectrum as a (C, N) float64 numpy array."""
    return np.atleast_2d(to_numpy(spectrum))


def channel_max(spectrum):
    """Largest channel of a Dr.Jit Spectrum, as a Float."""
    out = spectrum[0]
    for c in range(1, len(spectrum)):
        out = dr.maximum(out, spectrum[c])
    return out


def evaluate_jit(bsdf, wi, wo, mode="radiance"):
    """f cos(theta_o) (Dr.Jit Spectrum) for Dr.Jit or numpy directions."""
    si, wo = interaction(wi), directions(wo)
    with timed(dr.width(wo)):
        value = bsdf.eval(context(mode), si, wo)
        dr.eval(value)
    return value


def eval_pdf_jit(bsdf, wi, wo, mode="radiance"):
    """(f cos(theta_o), pdf) through ``eval`` and ``pdf`` separately (Dr.Jit)."""
    si, wo = interaction(wi), directions(wo)
    ctx = context(mode)
    with timed(2 * dr.width(wo)):
        value, pdf = bsdf.eval(ctx, si, wo), bsdf.pdf(ctx, si, wo)
        dr.eval(value, pdf)
    return value, pdf


def pdf_jit(bsdf, wi, wo, mode="radiance"):
    """``pdf`` alone (Dr.Jit), for integrals of the density that need no ``eval``."""
    si, wo = interaction(wi), directions(wo)
    with timed(dr.width(wo)):
        pdf = bsdf.pdf(context(mode), si, wo)
        dr.eval(pdf)
    return pdf


def sample_jit(bsdf, wi, u1, u2, mode="radiance"):
    """``bsdf.sample`` for Dr.Jit inputs; returns (BSDFSample3f, weight)."""
    si = interaction(wi)
    with timed(dr.width(u1)):
        bs, weight = bsdf.sample(context(mode), si, u1, u2)
        dr.eval(bs, weight)
    return bs, weight


def evaluate(bsdf, wi, wo, mode="radiance"):
    """f cos(theta_o) as a (C, N) numpy array."""
    return channels(evaluate_jit(bsdf, wi, wo, mode))


def eval_pdf(bsdf, wi, wo, mode="radiance"):
    """(f cos(theta_o) as (C, N), pdf as (N,)), numpy."""
    value, pdf = eval_pdf_jit(bsdf, wi, wo, mode)
    return channels(value), np.array(pdf, dtype=np.float64)


def pdf(bsdf, wi, wo, mode="radiance"):
    """``pdf`` as an (N,) numpy array."""
    return np.array(pdf_jit(bsdf, wi, wo, mode), dtype=np.float64)


def sample(bsdf, wi, u1, u2, mode="radiance"):
    """Sample ``bsdf``: dict of numpy arrays wo (N, 3), pdf (N,), weight (C, N)."""
    u1 = to_jit(mi.Float, u1)
    u2 = np.asarray(u2, dtype=np.float32).reshape(-1, 2)
    bs, weight = sample_jit(bsdf, wi, u1, mi.Point2f(to_jit(mi.Float, u2[:, 0]),
                                                     to_jit(mi.Float, u2[:, 1])), mode)
    dr.eval(bs.wo, bs.pdf, weight)           # one kernel for all three
    return {"wo": to_numpy(bs.wo).T.reshape(-1, 3),
            "pdf": np.array(bs.pdf, dtype=np.float64).ravel(),
            "weight": channels(weight)}


def uniforms(count, dims, seed, stream=0):
    """``dims`` arrays of ``count`` uniform float32 numbers in [0, 1) (Dr.Jit PCG32)."""
    idx = dr.arange(mi.UInt64, count)
    # The seed enters as an opaque value: one kernel for every seed, not one each.
    key = dr.opaque(mi.UInt32, (int(seed) * 1_000_003 + stream) & 0xFFFFFFFF)
    v0, v1 = mi.sample_tea_32(mi.UInt32(idx), key)
    gen = mi.PCG32(initstate=v0, initseq=v1)
    return [gen.next_float32() for _ in range(dims)]


def spherical(theta, phi):
    """Unit vectors for polar angle ``theta`` and azimuth ``phi`` (radians), (N, 3)."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    s = np.sin(theta)
    return np.stack([s * np.cos(phi), s * np.sin(phi), np.cos(theta)], axis=-1)


def spherical_jit(theta, phi):
    """mi.Vector3f for Dr.Jit polar and azimuth angles."""
    st, ct = dr.sincos(theta)
    sp, cp = dr.sincos(phi)
    return mi.Vector3f(st * cp, st * sp, ct)


def incident(theta_deg):
    """Incident directions in the xz-plane for polar angles in degrees, (N, 3)."""
    return spherical(np.radians(np.asarray(theta_deg, float)), 0.0)


def rng(seed):
    """The numpy generator the checks draw their small random sets from."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0xB2DF]))


def per_region(bsdfs, wi, which):
    """``lanes(own) -> (BSDF, incident directions)`` for lanes of regions ``own``
    (numpy ints or mi.UInt32), region r being BSDF ``bsdfs[which[r]]`` at incidence
    ``wi[r]``.

    The regions' directions and BSDF indices go to Dr.Jit once; each call sends only
    ``own`` and gathers from them inside the query's own kernel, instead of copying
    and converting an (M, 3) numpy array of ``wi[own]`` per call of a quadrature's
    integrand (a few percent of a check).  The values are the same float32 numbers."""
    wi = np.asarray(wi, np.float32).reshape(-1, 3)
    cols = [to_jit(mi.Float, wi[:, c]) for c in range(3)]
    index = to_jit(mi.UInt32, which)

    def lanes(own):
        o = own if isinstance(own, mi.UInt32) else to_jit(mi.UInt32, own)
        w = mi.Vector3f(*(dr.gather(mi.Float, c, o) for c in cols))
        return select(bsdfs, dr.gather(mi.UInt32, index, o)), w
    return lanes


def select(bsdfs, which):
    """The BSDF to query per lane: ``bsdfs[0]`` when there is one, else a vectorised
    virtual call over ``bsdfs`` (``mi.BSDFPtr``) picking ``bsdfs[which[i]]`` in
    lane i (``which``: numpy ints or mi.UInt32).  Several BSDFs (one model at
    several parameter values) are then queried in one launch."""
    if len(bsdfs) == 1:
        return bsdfs[0]
    which = which if isinstance(which, mi.UInt32) else to_jit(mi.UInt32, which)
    return dr.gather(mi.BSDFPtr, mi.BSDFPtr(list(bsdfs)), which)
