"""A parameterisation of the sphere that zooms in on a sharp lobe (for histograms).

Cells of equal solid angle in (phi, cos theta) about the normal are wider than
a Phong lobe of exponent 10^4 or a GGX lobe of alpha = 0.01: a chi-square test
binned that way puts the whole lobe into one cell and tests nothing of its
shape.  :class:`LobeDomain` keeps phi but measures the polar angle about the
lobe's centre c and stretches it near c: with s in [-1, 1], q = (1 - s)/2 and
1 - c.w = 2 q^k, a lobe whose width in 1 - cos is d occupies q < (d/2)^(1/k).
:func:`from_width` picks k so that the lobe fills about the first
``TARGET_Q`` of the s axis (k = 1, the plain solid-angle domain about the
normal, for broad lobes).  The map is not area-preserving: integrals over it
carry the Jacobian d(omega)/(d phi ds) = k q^(k-1).  :class:`Domains` holds
several (one per incident direction) and maps points and directions of all of
them at once, in Dr.Jit.
"""

import numpy as np

from .peaks import frame
from .query import to_jit, to_numpy

TARGET_Q = 0.15
MIN_STRETCH = 1.5
MAX_STRETCH = 8.0


class LobeDomain:
    """Sphere parameterised by (phi, s) in [-pi, pi] x [-1, 1] about ``center``."""

    def __init__(self, center=(0.0, 0.0, 1.0), k=1.0):
        c = np.asarray(center, float)
        self.center = c / np.linalg.norm(c)
        s, t = frame(self.center[None])
        self.axes = np.stack([s[0], t[0], self.center])      # rows: local x, y, z
        self.k = float(k)

    def __repr__(self):
        c = ", ".join(f"{v:.4f}" for v in self.center)
        return f"LobeDomain(center=({c}), k={self.k:.3f})"


def from_width(center, half_width):
    """The domain for a lobe at ``center`` of half-width ``half_width`` (rad)."""
    d = max(1 - np.cos(min(half_width, np.pi / 2)), 1e-12)
    k = np.log(d / 2) / np.log(TARGET_Q)
    if k < MIN_STRETCH:
        return LobeDomain()
    return LobeDomain(center, float(min(k, MAX_STRETCH)))


class Domains:
    """Several :class:`LobeDomain`, mapped together in Dr.Jit: domain ``r[m]`` for
    point or direction m."""

    def __init__(self, doms):
        self.doms = list(doms)
        axes = np.stack([d.axes for d in self.doms])             # (R, 3, 3)
        self.table = np.concatenate([axes.reshape(len(self.doms), 9),
                                     np.array([[d.k] for d in self.doms])], 1)
        self._table_jit = None

    def _columns(self, r):
        """The 9 axis entries and k of domain ``r`` per lane (mi.Float64 each)."""
        import drjit as dr
        import mitsuba as mi
        if self._table_jit is None:        # once: an adaptive cubature maps every round
            self._table_jit = [to_jit(mi.Float64, self.table[:, j]) for j in range(10)]
        r = r if isinstance(r, mi.UInt32) else to_jit(mi.UInt32, r)
        return [dr.gather(mi.Float64, column, r) for column in self._table_jit]

    def forward_jit(self, p, r):
        """(directions mi.Vector3f, Jacobians d(omega)/(d phi ds) mi.Float64) of
        numpy parameters ``p`` (M, 2) in domains ``r`` (M,)."""
        import drjit as dr
        import mitsuba as mi
        col = self._columns(r)
        x, y = to_jit(mi.Float64, p[:, 0]), to_jit(mi.Float64, p[:, 1])
        q = dr.clip((1 - y) * 0.5, 0.0, 1.0)
        d = 2 * dr.power(q, col[9])
        sin_t = dr.safe_sqrt(d * (2 - d))
        sp, cp = dr.sincos(x)
        lx, ly, lz = sin_t * cp, sin_t * sp, 1 - d
        w = mi.Vector3f(lx * col[0] + ly * col[3] + lz * col[6],
                        lx * col[1] + ly * col[4] + lz * col[7],
                        lx * col[2] + ly * col[5] + lz * col[8])
        # q^(k - 1) as exp((k - 1) log q): guard q = 0 (k = 1 would give 0 * inf)
        return w, col[9] * dr.power(dr.maximum(q, 1e-300), col[9] - 1)

    def forward(self, p, r):
        """Parameters (M, 2) of domains ``r`` (M,) -> unit directions (M, 3), numpy."""
        w, _ = self.forward_jit(p, r)
        return to_numpy(w).T.reshape(-1, 3)

    def cell_index_jit(self, wo, r, res):
        """Histogram cell (row * 2 res + column) of Dr.Jit directions ``wo`` in
        domains ``r`` (mi.UInt32); 1 - cos from the chord, which keeps its digits
        near the centre."""
        import drjit as dr
        import mitsuba as mi
        col = self._columns(r)
        w = mi.Vector3d(wo)
        x = w.x * col[0] + w.y * col[1] + w.z * col[2]
        y = w.x * col[3] + w.y * col[4] + w.z * col[5]
        z = w.x * col[6] + w.y * col[7] + w.z * col[8]
        norm = dr.maximum(x * x + y * y + z * z, 1e-300)
        d = dr.clip(0.5 * (x * x + y * y + (z - 1) * (z - 1)) / norm, 0.0, 2.0)
        s = 1 - 2 * dr.power(d * 0.5, 1 / col[9])
        c = mi.UInt32(dr.clip(dr.floor((dr.atan2(y, x) + np.pi) / (2 * np.pi) * (2 * res)),
                              0, 2 * res - 1))
        row = mi.UInt32(dr.clip(dr.floor((s + 1) / 2 * res), 0, res - 1))
        return row * (2 * res) + c
