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
    """Sphere parameterised by (phi, s) about ``center`` with stretch ``k`` >= 1."""

    def __init__(self, center=(0.0, 0.0, 1.0), k=1.0):
        self.frame = _frame(center)
        self.center = self.frame[2]
        self.k = float(k)

    bounds = ((-np.pi, -1.0), (np.pi, 1.0))

    def forward(self, p):
        """(N, 2) parameters -> (N, 3) unit directions."""
        p = np.asarray(p, float).reshape(-1, 2)
        q = np.clip((1 - p[:, 1]) / 2, 0, 1)
        d = 2 * q ** self.k
        sin_t = np.sqrt(np.maximum(d * (2 - d), 0))
        local = np.stack([sin_t * np.cos(p[:, 0]), sin_t * np.sin(p[:, 0]), 1 - d], -1)
        return local @ self.frame

    def backward(self, w):
        """(N, 3) directions -> (N, 2) parameters (1 - cos from the chord, for precision)."""
        local = np.asarray(w, float).reshape(-1, 3) @ self.frame.T
        d = 0.5 * (local[:, 0] ** 2 + local[:, 1] ** 2 + (local[:, 2] - 1) ** 2)
        norm = np.maximum(np.einsum("ij,ij->i", local, local), 1e-300)
        d = np.clip(d / norm, 0, 2)
        q = (d / 2) ** (1 / self.k)
        return np.stack([np.arctan2(local[:, 1], local[:, 0]), 1 - 2 * q], -1)

    def jacobian(self, p):
        """d(solid angle) / (d phi d s) at parameters ``p``."""
        q = np.clip((1 - np.asarray(p, float).reshape(-1, 2)[:, 1]) / 2, 0, 1)
        return self.k * q ** (self.k - 1)

    def grid(self, n_s):
        """Midpoints of an n_s x 2 n_s grid and the parameter area of one cell."""
        (x0, y0), (x1, y1) = self.bounds
        n_phi = 2 * n_s
        xs = x0 + (np.arange(n_phi) + 0.5) * (x1 - x0) / n_phi
        ys = y0 + (np.arange(n_s) + 0.5) * (y1 - y0) / n_s
        px, py = np.meshgrid(xs, ys)
        return np.stack([px.ravel(), py.ravel()], -1), (x1 - x0) * (y1 - y0) / (n_phi * n_s)

    def quadrature_points(self, n_s, sub=8):
        """Midpoint-rule points and parameter areas on an n_s x 2 n_s grid.

        Cells that the horizon (z = 0) cuts are split into sub x sub cells: the
        integrand of a one-sided BSDF has a kink or a jump there, which would
        otherwise dominate the error (and make it erratic in n_s).
        """
        p, area = self.grid(n_s)
        (x0, y0), (x1, y1) = self.bounds
        hx, hy = (x1 - x0) / (2 * n_s), (y1 - y0) / n_s
        corners = [self.forward(p + np.array([dx * hx / 2, dy * hy / 2]))[:, 2]
                   for dx in (-1, 1) for dy in (-1, 1)]
        corners = np.stack(corners + [self.forward(p)[:, 2]])
        cut = (corners.max(axis=0) > 0) & (corners.min(axis=0) <= 0)
        offsets = (np.arange(sub) + 0.5) / sub - 0.5
        ox, oy = np.meshgrid(offsets * hx, offsets * hy)
        fine = (p[cut][:, None, :] + np.stack([ox.ravel(), oy.ravel()], -1)[None]).reshape(-1, 2)
        points = np.concatenate([p[~cut], fine])
        weights = np.concatenate([np.full((~cut).sum(), area),
                                  np.full(len(fine), area / sub ** 2)])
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
