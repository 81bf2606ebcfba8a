"""Helpers the plugins share: parameter checks, a NaN-safe power, channel means."""

import drjit as dr
import numpy as np
import mitsuba as mi


class PluginParameterError(ValueError):
    """A plugin parameter outside its allowed range, raised at load time."""

    def __init__(self, plugin, name, value, allowed):
        self.plugin, self.name, self.value, self.allowed = plugin, name, value, allowed
        super().__init__(f"{plugin}: parameter {name}={value!r} is not allowed; "
                         f"{name} must be {allowed}")


class _Given:
    """Stands for a value Mitsuba refused before Python could see it."""

    def __init__(self, text):
        self.text = text

    def __repr__(self):
        return self.text


def texture_range(texture, samples=32):
    """Per-channel (min, max) of a texture, as two lists of floats.

    A spatially constant texture is evaluated once; a varying one on a
    ``samples`` x ``samples`` grid of uv positions (a sample, not a proof).  In
    spectral variants the channels are wavelengths spread over 360-830 nm.
    """
    n = 1 if not texture.is_spatially_varying() else samples * samples
    if mi.variant().startswith("scalar_"):
        n = min(n, 64)
    lo, hi = None, None
    side = max(1, int(round(n ** 0.5)))
    for k in range(side * side):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.uv = mi.Point2f((k % side + 0.5) / side, (k // side + 0.5) / side)
        if mi.is_spectral:
            si.wavelengths = mi.Spectrum([360 + (830 - 360) * (j + 0.5) / len(si.wavelengths)
                                          for j in range(len(si.wavelengths))])
        value = texture.eval(si)
        chans = [float(x) for x in np.asarray(value, dtype=np.float64).ravel()]
        lo = chans if lo is None else [min(a, b) for a, b in zip(lo, chans)]
        hi = chans if hi is None else [max(a, b) for a, b in zip(hi, chans)]
    return lo, hi


def get_reflectance(props, plugin, name, default):
    """``props.get_texture(name, default)``, checked by :func:`check_reflectance`.

    Returns (texture, (per-channel min, per-channel max)).  Mitsuba's own refusal
    (e.g. an rgb value outside [0, 1]) is re-raised naming the parameter.
    """
    try:
        texture = props.get_texture(name, default)
    except RuntimeError as exc:
        reason = str(exc).strip().splitlines()[-1]
        raise PluginParameterError(plugin, name, _Given(f"<refused by Mitsuba: {reason}>"),
                                   "a float >= 0, an rgb with channels in [0, 1], or a "
                                   "texture") from None
    return texture, check_reflectance(plugin, name, texture)


def check_reflectance(plugin, name, texture):
    """Raise :class:`PluginParameterError` if ``texture`` has a negative or NaN channel."""
    lo, hi = texture_range(texture)
    if not all(v >= 0 for v in lo) or not all(v == v for v in hi):
        raise PluginParameterError(plugin, name, lo, "a reflectance >= 0 in every channel "
                                   "(a float, an rgb triple or a texture with values >= 0)")
    return lo, hi


def choice(props, plugin, name, allowed, default):
    """A string parameter that must be one of ``allowed``."""
    value = props.get(name, default)
    if value not in allowed:
        raise PluginParameterError(plugin, name, value, "one of " + ", ".join(allowed))
    return value


def check_exponent(plugin, value):
    """The Phong exponent as a float, or :class:`PluginParameterError`."""
    try:
        n = float(value)
    except (TypeError, ValueError):
        raise PluginParameterError(plugin, "exponent", value, "a float >= 0") from None
    if not n >= 0 or n == float("inf"):
        raise PluginParameterError(plugin, "exponent", value, "a finite float >= 0")
    return n


def cos_power(one_minus_cos, n):
    """max(0, cos)^n from d = 1 - cos, accurate for sharp lobes and never NaN.

    Directions within a lobe of exponent n lie about 1/sqrt(n) from its axis,
    where float32 ``dot(a, b)`` has lost most digits of 1 - cos; callers pass
    d = |a - b|^2 / 2 instead, which keeps them.  (1 - d)^n is evaluated as
    exp(n log1p(-d)), with a series for small d.  Directions at or beyond 90
    degrees from the axis give 0 for every n (so the value matches the lobe's
    sampling density, which covers only that hemisphere).  No NaN for d in
    [0, 2] and n >= 0: the log's argument is guarded before use, since
    ``dr.maximum(NaN, 0)`` is NaN in Dr.Jit 1.5.
    """
    inside = one_minus_cos < 1
    d = dr.select(inside, one_minus_cos, 0.0)
    series = -d * (1 + d * (0.5 + d * (1 / 3 + d * 0.25)))
    log1m = dr.select(d < 1e-2, series, dr.log(dr.maximum(1 - d, 1e-30)))
    return dr.select(inside, dr.exp(n * log1m), 0.0)


def channel_mean(spectrum):
    """Mean over colour channels (or wavelengths) of a Spectrum, as a Float."""
    total = spectrum[0]
    for c in range(1, len(spectrum)):
        total = total + spectrum[c]
    return total / len(spectrum)


def opaque_float(value):
    """A Float the JIT keeps as a variable, so changing it recompiles no kernel."""
    return dr.opaque(mi.Float, value) if dr.is_jit_v(mi.Float) else mi.Float(value)


_BASES = {}


def bsdf_base():
    """The current variant's ``mi.BSDF`` with ``eval``, ``pdf`` and ``eval_pdf`` derived
    from a plugin's one helper ``_eval_pdf(ctx, si, wo, active) -> (f cos, pdf)``, so
    that hemisphere masking and component selection live in one place.  (nanobind
    types take one base, so this is a per-variant base class, not a mixin.)"""
    variant = mi.variant()
    if variant not in _BASES:
        class EvalPdfBSDF(mi.BSDF):
            def eval(self, ctx, si, wo, active=True):
                return self._eval_pdf(ctx, si, wo, active)[0]

            def pdf(self, ctx, si, wo, active=True):
                return self._eval_pdf(ctx, si, wo, active)[1]

            def eval_pdf(self, ctx, si, wo, active=True):
                return self._eval_pdf(ctx, si, wo, active)

        _BASES[variant] = EvalPdfBSDF
    return _BASES[variant]


def sample_weight(value, pdf):
    """value / pdf where pdf > 0, else 0 (the weight ``sample`` returns)."""
    ok = pdf > 0
    return dr.select(ok, value / dr.select(ok, pdf, 1.0), 0.0)
