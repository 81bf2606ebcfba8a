"""A parameterisation of the sphere that zooms in on a sharp lobe.

Mitsuba's ``SphericalDomain`` cuts the sphere into cells of equal solid angle in
(phi, cos theta) about the surface normal.  A Phong lobe of exponent 10^4 or a
GGX lobe of alpha = 0.01 is then narrower than one cell, and both the
chi-square test's pdf integration and a quadrature of ``eval`` lose it.

:class:`LobeDomain` keeps phi but measures the polar angle about the lobe's
centre c and stretches it near c: with s in [-1, 1], q = (1 - s)/2 and
1 - c.w = 2 q^k, a lobe whose width in 1 - cos is d occupies q < (d/2)^(1/k).
:func:`fit` picks c (the sampled direction where the probed function peaks) and
k (so the lobe fills about the first 15% of the s axis; k = 1 keeps the plain
solid-angle domain).  The parameterisation is not area-preserving, so integrals
over it carry :meth:`LobeDomain.jacobian` = d(omega)/(d phi ds) = k q^(k-1).
"""

import numpy as np

TARGET_Q = 0.15
MAX_STRETCH = 8.0


def _frame(c):
    c = np.asarray(c, float) / np.linalg.norm(c)
    # Duff et al. 2017 orthonormal basis, as in Mitsuba's Frame3f.
    sign = 1.0 if c[2] >= 0 else -1.0
    a = -1.0 / (sign + c[2])
    b = c[0] * c[1] * a
    s = np.array([1 + sign * c[0] ** 2 * a, sign * b, -sign * c[0]])
    t = np.array([b, sign + c[1] ** 2 * a, -c[1]])
    return np.stack([s, t, c])          # rows: local x, y, z axes in world space


class LobeDomain:
    """Sphere parameterised by (phi, s) about ``center`` with stretch ``k`` >= 1.

    The maps work on Dr.Jit double-precision arrays (``mi.Vector2d``,
    ``mi.Vector3d``) of the active variant; the frame and k enter the kernels as
    opaque variables, so a new domain compiles no new kernel.
    """

    bounds = ((-np.pi, -1.0), (np.pi, 1.0))

    def __init__(self, center=(0.0, 0.0, 1.0), k=1.0):
        self.frame = _frame(center)
        self.center = self.frame[2]
        self.k = float(k)

    def _opaque(self):
        import drjit as dr
        import mitsuba as mi
        rows = [mi.Vector3d(*[dr.opaque(mi.Float64, float(v)) for v in row])
                for row in self.frame]
        return rows, dr.opaque(mi.Float64, self.k)

    def forward(self, p):
        """Parameters (mi.Vector2d) -> unit directions (mi.Vector3d)."""
        import drjit as dr
        (sx, ty, cz), k = self._opaque()
        q = dr.clip((1 - p.y) * 0.5, 0.0, 1.0)
        d = 2 * dr.power(q, k)
        sin_t = dr.safe_sqrt(d * (2 - d))
        sp, cp = dr.sincos(p.x)
        return sx * (sin_t * cp) + ty * (sin_t * sp) + cz * (1 - d)

    def backward(self, w):
        """Directions (mi.Vector3d) -> parameters (mi.Vector2d); 1 - cos from the chord."""
        import drjit as dr
        import mitsuba as mi
        (sx, ty, cz), k = self._opaque()
        x, y, z = dr.dot(w, sx), dr.dot(w, ty), dr.dot(w, cz)
        norm = dr.maximum(x * x + y * y + z * z, 1e-300)
        d = dr.clip(0.5 * (x * x + y * y + (z - 1) * (z - 1)) / norm, 0.0, 2.0)
        q = dr.power(d * 0.5, 1 / k)
        return mi.Vector2d(dr.atan2(y, x), 1 - 2 * q)

    def jacobian(self, p):
        """d(solid angle) / (d phi d s) at parameters ``p`` (mi.Float64)."""
        import drjit as dr
        _, k = self._opaque()
        q = dr.clip((1 - p.y) * 0.5, 0.0, 1.0)
        return k * dr.power(q, k - 1)

    def grid(self, n_s):
        """Midpoints (mi.Vector2d) of an n_s x 2 n_s grid and one cell's parameter area."""
        import drjit as dr
        import mitsuba as mi
        (x0, y0), (x1, y1) = self.bounds
        n_phi = 2 * n_s
        i = dr.arange(mi.UInt32, n_phi * n_s)
        row = i // n_phi
        col = i - row * n_phi
        p = mi.Vector2d(x0 + (mi.Float64(col) + 0.5) * ((x1 - x0) / n_phi),
                        y0 + (mi.Float64(row) + 0.5) * ((y1 - y0) / n_s))
        return p, (x1 - x0) * (y1 - y0) / (n_phi * n_s)

    def quadrature_points(self, n_s, sub=8):
        """Midpoint-rule points (mi.Vector2d) and parameter areas (mi.Float64).

        Cells that the horizon (z = 0) cuts are split into sub x sub cells: the
        integrand of a one-sided BSDF has a kink or a jump there, which would
        otherwise dominate the error (and make it erratic in n_s).
        """
        import drjit as dr
        import mitsuba as mi
        p, area = self.grid(n_s)
        (x0, y0), (x1, y1) = self.bounds
        hx, hy = (x1 - x0) / (2 * n_s), (y1 - y0) / n_s
        zs = [self.forward(mi.Vector2d(p.x + dx * hx / 2, p.y + dy * hy / 2)).z
              for dx in (-1, 1) for dy in (-1, 1)] + [self.forward(p).z]
        zmax, zmin = zs[0], zs[0]
        for z in zs[1:]:
            zmax, zmin = dr.maximum(zmax, z), dr.minimum(zmin, z)
        cut = (zmax > 0) & (zmin <= 0)
        keep = dr.gather(mi.Vector2d, p, dr.compress(~cut))
        cut_idx = dr.compress(cut)
        n_cut = dr.width(cut_idx)
        if n_cut == 0:
            return keep, dr.full(mi.Float64, area, dr.width(keep))
        j = dr.arange(mi.UInt32, n_cut * sub * sub)
        cell = dr.gather(mi.Vector2d, p, dr.gather(mi.UInt32, cut_idx, j // (sub * sub)))
        r = j % (sub * sub)
        ox = (mi.Float64(r % sub) + 0.5) / sub - 0.5
        oy = (mi.Float64(r // sub) + 0.5) / sub - 0.5
        fine = mi.Vector2d(cell.x + ox * hx, cell.y + oy * hy)
        points = mi.Vector2d(dr.concat([keep.x, fine.x]), dr.concat([keep.y, fine.y]))
        weights = dr.concat([dr.full(mi.Float64, area, dr.width(keep)),
                             dr.full(mi.Float64, area / sub ** 2, dr.width(fine))])
        return points, weights

    def __repr__(self):
        c = ", ".join(f"{v:.4f}" for v in self.center)
        return f"LobeDomain(center=({c}), k={self.k:.3f})"


def rotate_away(c, delta, azimuth):
    """Directions at angle ``delta`` (array) from ``c`` at the given azimuth."""
    frame = _frame(c)
    delta = np.asarray(delta, float)
    local = np.stack([np.sin(delta) * np.cos(azimuth), np.sin(delta) * np.sin(azimuth),
                      np.cos(delta)], -1)
    return local @ frame


PROBE_DELTAS = np.geomspace(1e-5, np.pi / 2, 96)
PROBE_AZIMUTHS = (0.0, np.pi / 2, np.pi, 3 * np.pi / 2)


def probe_points(center):
    """Directions :func:`fit` needs the probed function at, (4 * 96, 3)."""
    return np.concatenate([rotate_away(center, PROBE_DELTAS, a) for a in PROBE_AZIMUTHS])


MIN_STRETCH = 1.5


def fit(center, peak, probed):
    """The :class:`LobeDomain` for a function peaking at ``center``.

    ``peak`` is the function's value at ``center`` and ``probed`` its values at
    :func:`probe_points`.  The lobe's half-width is where the function first
    drops below half its peak, the smallest over the probed azimuths; probes
    below the horizon do not count (a one-sided BSDF drops to zero there
    whatever its width).  A lobe too broad to need stretching (k < 1.5) gets the
    plain solid-angle domain about the normal, whose equator is the horizon.
    """
    probed = np.asarray(probed, float).reshape(len(PROBE_AZIMUTHS), -1)
    above = probe_points(center)[:, 2].reshape(probed.shape) > 0
    if not peak > 0:
        return LobeDomain()
    below = (probed < 0.5 * peak) & above
    if not below.any():
        return LobeDomain()
    first = np.where(below.any(axis=1), below.argmax(axis=1), len(PROBE_DELTAS) - 1)
    delta = PROBE_DELTAS[first.min()]
    d = max(1 - np.cos(delta), 1e-12)
    k = np.log(d / 2) / np.log(TARGET_Q)
    if k < MIN_STRETCH:
        return LobeDomain()
    return LobeDomain(center, float(min(k, MAX_STRETCH)))
