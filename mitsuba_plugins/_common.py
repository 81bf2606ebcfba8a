"""Helpers the plugins share: parameter checks and their roll-back, traverse-safe
storage, warnings, channel means (the NaN-safe power is in _lobes)."""

import math
import warnings

import drjit as dr
import numpy as np
import mitsuba as mi


class PluginParameterError(ValueError):
    """A plugin parameter outside its allowed range, raised at load time or by
    ``params.update()`` (which then keeps the previous value: ``kept``)."""

    def __init__(self, plugin, name, value, allowed, kept=None):
        self.plugin, self.name, self.value, self.allowed = plugin, name, value, allowed
        self.kept = kept
        tail = "" if kept is None else f"; the previous value {kept} is kept"
        super().__init__(f"{plugin}: parameter {name}={value!r} is not allowed; "
                         f"{name} must be {allowed}{tail}")


class EnergyWarning(UserWarning):
    """Parameters that reflect more energy than they receive (allowed, for studies)."""


_WARNED = {}


def warn_energy(plugin, message):
    """Warn ``plugin: message`` as an :class:`EnergyWarning`: one plain line on stderr,
    once per distinct message and process (Python's ``default`` action), and subject
    to ``-W`` and :func:`warnings.filterwarnings` like any Python warning.  The
    location ``<mitsuba_plugins.plugin>`` names no source file, so that no source
    line is printed under the message."""
    warnings.warn_explicit(f"{plugin}: {message}", EnergyWarning,
                           f"<mitsuba_plugins.{plugin}>", 0,
                           module=f"mitsuba_plugins.{plugin}", registry=_WARNED)


class _Given:
    """Stands for a value Mitsuba refused before Python could see it."""

    def __init__(self, text):
        self.text = text

    def __repr__(self):
        return self.text


# -- storage the C++ traverse callback accepts -----------------------------------------
#
# Mitsuba's own TraversalCallback (behind has_attribute, eval_attribute, ...) takes
# Mitsuba objects and Dr.Jit arrays only: no str, and in scalar variants no Python
# float either.  Plugins therefore store what they traverse as 1-wide Dr.Jit arrays.

def _jit():
    return dr.is_jit_v(mi.Float)


def stored_float(value):
    """A parameter the JIT keeps as a variable (an opaque mi.Float, so that changing it
    recompiles no kernel), or a 1-element ``dr.scalar.Array1f`` in scalar variants."""
    return dr.opaque(mi.Float, value) if _jit() else dr.scalar.Array1f(value)


def stored_code(index):
    """A read-only integer code (mi.UInt32, or ``dr.scalar.Array1u`` in scalar variants)."""
    return mi.UInt32(index) if _jit() else dr.scalar.Array1u(index)


def value_of(stored):
    """The Float to compute with from :func:`stored_float` storage."""
    return stored if _jit() else stored[0]


def scalar_of(stored):
    """The stored parameter as a Python float (its first entry; no gradient)."""
    return float(dr.detach(stored)[0])


def float_storage():
    """(name, largest finite value) of the floating-point type the variant stores in."""
    if dr.type_v(mi.Color3f) == dr.VarType.Float64:
        return "float64", float(np.finfo(np.float64).max)
    return "float32", float(np.finfo(np.float32).max)


def _keep(value):
    """A detached copy of a traversed value that later in-place writes leave alone."""
    if isinstance(value, (bool, int, float)):
        return value
    value = dr.detach(value)
    return type(value)(value)


def snapshot(obj):
    """The writable parameters of ``obj`` (``mi.traverse``), to restore later."""
    params = mi.traverse(obj)
    return {k: _keep(params[k]) for k in params.keys()
            if not params.flags(k) & mi.ParamFlags.ReadOnly}


def restore(obj, snap):
    """Write a :func:`snapshot` back into ``obj`` and let it update itself."""
    params = mi.traverse(obj)
    for k, v in snap.items():
        params[k] = v
    params.update()


# -- parameter checks ------------------------------------------------------------------

def texture_range(texture, samples=32):
    """Per-channel (min, max) of a texture, as two lists of floats.

    A spatially constant texture is evaluated once; a varying one on a
    ``samples`` x ``samples`` grid of uv positions (a sample, not a proof), in one
    vectorised call (at most 8 x 8 positions in scalar variants).  In spectral
    variants the channels are wavelengths spread over 360-830 nm.  Values are the
    texture's own, in the precision it stores them.
    """
    side = 1 if not texture.is_spatially_varying() else samples
    if not _jit():
        side = min(side, 8)
    k = np.arange(side * side)
    u, v = (k % side + 0.5) / side, (k // side + 0.5) / side
    with dr.suspend_grad():
        if _jit():
            si = dr.zeros(mi.SurfaceInteraction3f, len(k))
            points = [mi.Point2f(u, v)]
        else:
            si = dr.zeros(mi.SurfaceInteraction3f)
            points = [mi.Point2f(a, b) for a, b in zip(u, v)]
        if mi.is_spectral:
            m = len(si.wavelengths)
            si.wavelengths = mi.Spectrum([360 + (830 - 360) * (j + 0.5) / m for j in range(m)])
        chans = []
        for p in points:
            si.uv = p
            value = np.asarray(texture.eval(si), dtype=np.float64)
            chans.append(value.reshape(len(value), -1) if value.ndim else value.reshape(1, 1))
    chans = np.concatenate(chans, axis=1)
    # np.min / np.max propagate NaN, so a NaN channel reaches the check
    return [float(x) for x in chans.min(axis=1)], [float(x) for x in chans.max(axis=1)]


REFLECTANCE_RULE = ("a finite reflectance >= 0 in every channel (a float, an rgb triple "
                    "or a texture with values >= 0)")


def get_reflectance(props, plugin, name, default):
    """``props.get_texture(name, default)``; Mitsuba's own refusal (e.g. an rgb value
    outside [0, 1]) is re-raised naming the parameter.  The range is checked by the
    plugin's ``_check`` (:func:`check_range`), at load and on every update."""
    try:
        return props.get_texture(name, default)
    except RuntimeError as exc:
        reason = str(exc).strip().splitlines()[-1]
        raise PluginParameterError(plugin, name, _Given(f"<refused by Mitsuba: {reason}>"),
                                   "a float >= 0, an rgb with channels in [0, 1], or a "
                                   "texture") from None


def describe_range(lo, hi):
    """A texture's per-channel range for messages: ``[0.2, 0.3, 0.4]`` if constant."""
    short = lambda vs: "[" + ", ".join(f"{v:.6g}" for v in vs) + "]"
    return _Given(short(lo) if np.array_equal(lo, hi, equal_nan=True) else
                  f"(per-channel minimum {short(lo)}, maximum {short(hi)})")


def check_range(plugin, name, lo, hi):
    """Raise :class:`PluginParameterError` unless a texture's per-channel range
    (:func:`texture_range`) is finite and >= 0 in every channel."""
    if not all(v >= 0 for v in lo) or not all(math.isfinite(v) for v in hi):
        raise PluginParameterError(plugin, name, describe_range(lo, hi), REFLECTANCE_RULE)


def choice(props, plugin, name, allowed, default):
    """A string parameter that must be one of ``allowed``."""
    value = props.get(name, default)
    if value not in allowed:
        raise PluginParameterError(plugin, name, value, "one of " + ", ".join(allowed))
    return value


def stored_rule(unit=""):
    """The range of a float parameter that must be >= 0 and finite as stored."""
    kind, top = float_storage()
    return f"a finite float >= 0{unit} representable in {kind} (<= {top:.2g})".replace("e+", "e")


def exponent_rule():
    return stored_rule()


def check_stored_float(plugin, name, value, rule=None):
    """``value`` as a float that is >= 0 and finite *as stored* (float32 in the usual
    variants: 1e40 is a finite double but inf in float32), or
    :class:`PluginParameterError` naming ``name`` and ``rule``.  A boolean is refused,
    as Mitsuba's own plugins refuse one where a float is expected (``True`` is not 1.0)."""
    if isinstance(value, (bool, np.bool_)):
        raise PluginParameterError(plugin, name, value, "a float >= 0, not a boolean")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise PluginParameterError(plugin, name, value, "a float >= 0") from None
    kind, _ = float_storage()
    with np.errstate(over="ignore"):
        stored = float(np.float32(x)) if kind == "float32" else x
    if not stored >= 0 or stored == float("inf"):
        raise PluginParameterError(plugin, name, value, rule or stored_rule())
    return stored


def check_exponent(plugin, value):
    """The Phong exponent as a float, or :class:`PluginParameterError`.

    It must be >= 0 and finite as stored (:func:`check_stored_float`).  That bound
    is also the one that keeps evaluation finite: (n + 2)/(2 pi) and the lobe pdf
    (n + 1)/(2 pi) stay below 5.5e37 for n <= 3.4e38, and (1 - d)^n is
    exp(n log1p(-d)) <= 1.
    """
    return check_stored_float(plugin, "exponent", value, exponent_rule())


def channel_mean(spectrum):
    """Mean over colour channels (or wavelengths) of a Spectrum, as a Float."""
    total = spectrum[0]
    for c in range(1, len(spectrum)):
        total = total + spectrum[c]
    return total / len(spectrum)


def sample_weight(value, pdf):
    """value / pdf where pdf > 0, else 0 (the weight ``sample`` returns)."""
    ok = pdf > 0
    return dr.select(ok, value / dr.select(ok, pdf, 1.0), 0.0)


def sample_record(wo, value, pdf, glossy=None):
    """``(BSDFSample3f, weight)`` for direction ``wo`` with ``(value, pdf)`` from the
    plugin's ``_eval_pdf``: component 0 (diffuse reflection), or, where the mask
    ``glossy`` is set, component 1 (glossy reflection)."""
    bs = dr.zeros(mi.BSDFSample3f)
    bs.wo, bs.pdf, bs.eta = wo, pdf, 1.0
    diffuse = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
    if glossy is None:
        bs.sampled_type, bs.sampled_component = diffuse, mi.UInt32(0)
    else:
        bs.sampled_component = dr.select(glossy, mi.UInt32(1), mi.UInt32(0))
        bs.sampled_type = dr.select(glossy, mi.UInt32(+mi.BSDFFlags.GlossyReflection), diffuse)
    return bs, sample_weight(value, pdf)


def glossy_label(ctx, chose_lobe):
    """Where a diffuse-plus-lobe BSDF's sample is labelled component 1 (glossy): where it
    chose the lobe, and everywhere when ``ctx`` disables the diffuse component (with
    ``cosine`` or ``uniform`` sampling no lobe is chosen, yet the sample is the lobe's)."""
    return chose_lobe | mi.Bool(not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0))


def hemisphere_direction(sampling, sample2):
    """A direction from the ``cosine`` or ``uniform`` hemisphere warp."""
    if sampling == "cosine":
        return mi.warp.square_to_cosine_hemisphere(sample2)
    return mi.warp.square_to_uniform_hemisphere(sample2)


def hemisphere_pdf(sampling, wo):
    """The density of :func:`hemisphere_direction` (for wo above the surface)."""
    if sampling == "cosine":
        return mi.warp.square_to_cosine_hemisphere_pdf(wo)
    return mi.Float(dr.inv_two_pi)


ROUGHNESS_RANGE = (1e-3, 1e3)


def roughness_check(name):
    """``check(plugin, value) -> float`` of a microfacet roughness called ``name``: a
    float in :data:`ROUGHNESS_RANGE` (below 1e-3 the lobe is a mirror that float32
    directions cannot resolve; above 1e3 it is flat to float precision)."""
    lo, hi = ROUGHNESS_RANGE
    rule = f"a float in [{lo:g}, {hi:g}]"

    def check(plugin, value):
        v = check_stored_float(plugin, name, value, rule)
        if not lo <= v <= hi:
            raise PluginParameterError(plugin, name, value, rule)
        return v
    return check


def exponent_check(name):
    """``check(plugin, value) -> float`` of a cos-power exponent called ``name`` (the rule
    of :func:`check_exponent`)."""
    return lambda plugin, value: check_stored_float(plugin, name, value, exponent_rule())
