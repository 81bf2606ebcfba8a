"""Lobe objects the plugins share (pbrt-v4's pattern, ``bxdfs.h``: one distribution
object that several BxDFs use): each knows its value, its density and how to sample
itself about its axis, the local +z.

* :class:`CosPowerLobe`: cos^n about an axis, density (n+1)/(2 pi) cos^n.  Phong's
  lobe about the mirror direction, Blinn-Phong's half-vector distribution.
* :class:`BeckmannLobe`: the (anisotropic) Beckmann distribution of normals
  D(h) = exp(-tan^2(theta) (cos^2(phi)/ax^2 + sin^2(phi)/ay^2)) / (pi ax ay cos^4(theta)),
  sampled with density D(h) cos(theta_h) (Walter 2005).  Ward's model and
  Cook-Torrance's use it.
* :class:`AnisoPowerLobe`: Ashikhmin & Shirley's cos^(nu cos^2 phi + nv sin^2 phi)
  half-vector lobe with its own sampling routine.

A half-vector lobe becomes a density of the reflected direction by
:func:`reflect` / :func:`reflected_pdf` (pdf(wo) = pdf(h) / (4 |wo . h|)).  The lobes
take Dr.Jit values (``mi.Float``) for their parameters, so a traversed parameter stays
differentiable and opaque.

References: M. Pharr, W. Jakob, G. Humphreys, *Physically Based Rendering* 4th ed.,
``src/pbrt/bxdfs.h`` and ``util/scattering.h`` (TrowbridgeReitzDistribution).
B. Walter, "Notes on the Ward BRDF", Cornell PCG TR-2005-06.
M. Ashikhmin, P. Shirley, "An anisotropic Phong BRDF model", JGT 5(2), 2000.
"""

import drjit as dr
import mitsuba as mi

#: The largest float32: densities are clamped there rather than overflowing to inf.
FLOAT_MAX = 3.4028234663852886e38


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


def half_vector(wi, wo):
    """(h, |wi + wo|, 1 - cos(theta_h), defined) for local directions wi, wo.

    wi . h = wo . h = |wi + wo| / 2 for unit wi, wo: callers use that rather than a dot
    product, which loses every digit when wi and wo are nearly opposite.

    1 - cos(theta_h) = (sx^2 + sy^2) / (|s| (|s| + sz)), s = wi + wo, keeps its digits
    for sharp lobes; where s = 0 or points below the surface h is undefined (``defined``
    false, h = +z)."""
    s = wi + wo
    len2 = dr.squared_norm(s)
    defined = (len2 > 0) & (s.z > 0)
    length = dr.sqrt(dr.select(defined, len2, 1.0))
    d = dr.select(defined, (dr.square(s.x) + dr.square(s.y)) /
                  (length * (length + dr.select(defined, s.z, 1.0))), 1.0)
    h = dr.select(defined, s / length, mi.Vector3f(0, 0, 1))
    return h, dr.select(defined, length, 2.0), d, defined


def reflect(wi, h):
    """wi reflected about the normal h: 2 (wi . h) h - wi."""
    return 2 * dr.dot(wi, h) * h - wi


def reflected_pdf(pdf_h, length):
    """The density of wo = reflect(wi, h) from h's density: pdf(h) / (4 |wo . h|), with
    4 |wo . h| = 2 |wi + wo| (``length`` from :func:`half_vector`); clamped to the
    largest float where it would overflow."""
    return dr.minimum(pdf_h / (2 * length), FLOAT_MAX)


class CosPowerLobe:
    """cos^n(theta) about +z, sampled exactly: density (n+1)/(2 pi) cos^n(theta).

    ``value(d)`` and ``pdf(d)`` take d = 1 - cos(theta) (:func:`cos_power`);
    ``sample(u)`` is accurate for n up to 1e5 and beyond (log-space inversion)."""

    def __init__(self, n):
        self.n = n

    def value(self, one_minus_cos):
        return cos_power(one_minus_cos, self.n)

    def pdf(self, one_minus_cos):
        return (self.n + 1) * dr.inv_two_pi * self.value(one_minus_cos)

    def sample(self, sample2):
        t = dr.log(1.0 - sample2.x) / (self.n + 1)        # log cos(theta) <= 0
        x = 2 * t
        sin2 = dr.select(x > -1e-2, -x * (1 + x * (0.5 + x / 6)), 1 - dr.exp(x))
        sin_t = dr.safe_sqrt(sin2)
        s, c = dr.sincos(dr.two_pi * sample2.y)
        return mi.Vector3f(sin_t * c, sin_t * s, dr.exp(t))


def _tan2_and_phi(h):
    """tan^2(theta_h), cos^2(phi_h), sin^2(phi_h) of a local h (phi from +x)."""
    xy2 = dr.square(h.x) + dr.square(h.y)
    cos2 = dr.select(xy2 > 0, dr.square(h.x) / dr.select(xy2 > 0, xy2, 1.0), 1.0)
    tan2 = xy2 / dr.maximum(dr.square(h.z), 1e-30)
    return tan2, cos2, 1 - cos2


class BeckmannLobe:
    """Anisotropic Beckmann distribution D(h) with roughnesses (ax, ay) along the
    local x and y axes; sampled with density D(h) cos(theta_h) (Walter 2005, eq. 6-7):
    phi = atan(ay/ax tan(2 pi u2)) (in u2's quadrant), tan^2(theta) = -log(u1) /
    (cos^2(phi)/ax^2 + sin^2(phi)/ay^2)."""

    def __init__(self, ax, ay):
        self.ax, self.ay = ax, ay

    def exponent(self, h):
        """tan^2(theta_h) (cos^2(phi)/ax^2 + sin^2(phi)/ay^2) (0 for h = +z)."""
        tan2, c2, s2 = _tan2_and_phi(h)
        return tan2 * (c2 / dr.square(self.ax) + s2 / dr.square(self.ay))

    def D(self, h):
        """exp(-exponent) / (pi ax ay cos^4), as exp(-exponent - 4 log cos) so that a
        grazing h (cos^4 below the smallest float) gives 0, not 0/0."""
        up = h.z > 0
        log_cos = dr.log(dr.select(up, h.z, 1.0))
        value = dr.exp(-self.exponent(h) - 4 * log_cos) / (dr.pi * self.ax * self.ay)
        return dr.select(up, dr.minimum(value, FLOAT_MAX), 0.0)

    def pdf(self, h):
        return dr.minimum(self.D(h) * dr.maximum(h.z, 0.0), FLOAT_MAX)

    def sample(self, sample2):
        phi = dr.atan2(self.ay * dr.sin(dr.two_pi * sample2.y),
                       self.ax * dr.cos(dr.two_pi * sample2.y))
        s, c = dr.sincos(phi)
        k = dr.maximum(dr.square(c / self.ax) + dr.square(s / self.ay), 1e-30)
        tan2 = -dr.log(dr.maximum(1.0 - sample2.x, 1e-30)) / k
        cos_t = dr.rsqrt(1 + tan2)
        sin_t = dr.sqrt(tan2) * cos_t           # not sqrt(1 - cos^2): no cancellation
        return mi.Vector3f(sin_t * c, sin_t * s, cos_t)


class AnisoPowerLobe:
    """Ashikhmin & Shirley's half-vector lobe: density
    sqrt((nu+1)(nv+1))/(2 pi) cos^e(theta_h), e = nu cos^2(phi) + nv sin^2(phi); its
    sampling routine (their eq. 9): phi = atan(sqrt((nu+1)/(nv+1)) tan(pi u1 / 2)) in
    each quadrant, cos(theta) = (1 - u2)^(1/(e+1))."""

    def __init__(self, nu, nv):
        self.nu, self.nv = nu, nv

    def exponent(self, h):
        _, c2, s2 = _tan2_and_phi(h)
        return self.nu * c2 + self.nv * s2

    def value(self, h, one_minus_cos):
        return cos_power(one_minus_cos, self.exponent(h))

    def pdf(self, h, one_minus_cos):
        norm = dr.sqrt(self.nu + 1) * dr.sqrt(self.nv + 1) * dr.inv_two_pi   # no overflow
        return dr.minimum(norm * self.value(h, one_minus_cos), FLOAT_MAX)

    def sample(self, sample2):
        u = 4 * sample2.x                         # quadrant q = floor(u), u - q in [0, 1)
        q = dr.minimum(dr.floor(u), 3.0)
        f = u - q
        base = dr.atan(dr.sqrt((self.nu + 1) / (self.nv + 1)) * dr.tan(dr.pi / 2 * f))
        phi = dr.select(q == 0, base, dr.select(q == 1, dr.pi - base,
                        dr.select(q == 2, dr.pi + base, dr.two_pi - base)))
        s, c = dr.sincos(phi)
        e = self.nu * dr.square(c) + self.nv * dr.square(s)
        t = dr.log(1.0 - sample2.y) / (e + 1)            # log cos(theta) <= 0
        x = 2 * t
        sin2 = dr.select(x > -1e-2, -x * (1 + x * (0.5 + x / 6)), 1 - dr.exp(x))
        sin_t = dr.safe_sqrt(sin2)
        return mi.Vector3f(sin_t * c, sin_t * s, dr.exp(t))
