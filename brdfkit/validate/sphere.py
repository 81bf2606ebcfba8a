"""Integrals of a function of direction over the sphere, trusting only its values.

:func:`integrate` finds the function's lobes (:mod:`.peaks`), then integrates
it in (phi, cos theta) about the normal (a chart of constant Jacobian 1, whose
row z = 0 is the horizon, where one-sided BSDFs have their kink) with the
adaptive cubature of :mod:`.cubature`.  Boxes near a lobe are split until they
are no larger than its half-width, so that no lobe is narrower than the rule's
point spacing; from there the cubature's error estimate is trusted.  The stated
error is that estimate plus ``FLOAT_FLOOR`` of the value (float32 evaluations).
"""

import numpy as np

from . import cubature, peaks

FLOAT_FLOOR = 1e-6
NEAR = 2.0           # boxes within NEAR half-widths of a lobe are refined...
FINE = 1.0           # ...until they are FINE half-widths across


def initial_boxes(regions, z_range, cols=8, rows=4):
    """Boxes (N, 4) and owners covering phi in [-pi, pi] x z_range, split at z = 0."""
    edges_phi = np.linspace(-np.pi, np.pi, cols + 1)
    spans = [(z_range[0], 0.0), (0.0, z_range[1])] if z_range[0] < 0 < z_range[1] \
        else [z_range]
    boxes = []
    for z0, z1 in spans:
        edges_z = np.linspace(z0, z1, rows + 1)
        for i in range(cols):
            for j in range(rows):
                boxes.append((edges_phi[i], edges_phi[i + 1], edges_z[j], edges_z[j + 1]))
    boxes = np.array(boxes)
    return np.tile(boxes, (regions, 1)), np.repeat(np.arange(regions), len(boxes))


def _box_size(boxes):
    """(angular extent along phi, along theta) of each box, radians."""
    t0, t1 = np.arccos(np.clip(boxes[:, 3], -1, 1)), np.arccos(np.clip(boxes[:, 2], -1, 1))
    straddles = (boxes[:, 2] <= 0) & (boxes[:, 3] >= 0)
    zmin = np.minimum(np.abs(boxes[:, 2]), np.abs(boxes[:, 3]))
    sin_max = np.where(straddles, 1.0, np.sqrt(np.maximum(1 - zmin ** 2, 0)))
    return (boxes[:, 1] - boxes[:, 0]) * sin_max, np.abs(t1 - t0)


def _lobe_table(lobes):
    """(centres (R, L, 3), half-widths (R, L), L) of regions' lobes, padded with
    infinite widths.  A half-width below :data:`peaks.FLOAT32_RESOLVED` counts as that:
    boxes finer than float32 directions resolve measure the rounding (and a step, whose
    "half-width" is the search's smallest delta, would be refined without end)."""
    most = max([len(x) for x in lobes] + [1])
    centre = np.zeros((len(lobes), most, 3))
    width = np.full((len(lobes), most), np.inf)
    for r, found in enumerate(lobes):
        for k, lb in enumerate(found):
            centre[r, k] = lb["direction"]
            width[r, k] = max(lb["half_width"], peaks.FLOAT32_RESOLVED)
    return centre, width, most


#: A lobe's centre and its images a period of phi away (phi is periodic).
_WRAPS = np.array([-2 * np.pi, 0.0, 2 * np.pi])


def lobe_refinement(lobes):
    """The ``force`` callable of :func:`cubature.integrate` for these lobes."""
    centre, width, most = _lobe_table(lobes)
    phi_c = np.arctan2(centre[..., 1], centre[..., 0])

    def force(boxes, owner):
        along_phi, along_theta = _box_size(boxes)
        size = np.maximum(along_phi, along_theta)
        n = len(boxes)
        split = np.zeros(n, bool)
        phi_lo, phi_hi = np.tile(boxes[:, 0], 3), np.tile(boxes[:, 1], 3)
        for k in range(most):
            c, w = centre[owner, k], width[owner, k]
            # the box's nearest point to the lobe's centre and to its two images a
            # period away in phi, in one call each
            phi = (phi_c[owner, k][None] + _WRAPS[:, None]).ravel()
            p = np.stack([np.clip(phi, phi_lo, phi_hi),
                          np.tile(np.clip(c[:, 2], boxes[:, 2], boxes[:, 3]), 3)], -1)
            dist = _angle(peaks.chart(p), np.tile(c, (3, 1))).reshape(3, n).min(axis=0)
            split |= np.isfinite(w) & (dist < NEAR * w) & (size > FINE * w)
        return split, np.where(along_phi > along_theta, 0, 1)
    return force


def integrate(func, scalar, regions, z_range, seeds=None, tol_abs=5e-6, tol_rel=5e-5,
              lobes=None, **kwargs):
    """Integrals over directions of ``func(owner, wo) -> (C, M)``, for each region.

    Parameters
    ----------
    func : callable
        The integrand's channels at directions (M, 3) of regions ``owner``
        (M,); non-finite values passed as 0.
    scalar : callable
        ``scalar(owner, wo) -> (M,)``, the non-negative function whose lobes are
        searched (e.g. the largest channel of ``func``).
    regions : int
        Number of integrals (e.g. incident directions).
    z_range : (float, float)
        (0, 1): upper hemisphere; (-1, 1): sphere.
    seeds : list of (K, 3) arrays, optional
    lobes : list of lists, optional
        Lobes already found (:func:`peaks.find`) to refine around, instead of
        searching ``scalar`` for them.

    Returns
    -------
    (value (R, C), error (R, C), lobes, cubature.Result)
    """
    if lobes is None:
        lobes = peaks.find(scalar, regions, z_range, seeds)
    boxes, owner = initial_boxes(regions, z_range)
    res = cubature.integrate(_ChartIntegrand(func), boxes, owner, regions, tol_abs=tol_abs,
                             tol_rel=tol_rel, force=lobe_refinement(lobes), **kwargs)
    error = res.error + FLOAT_FLOOR * np.abs(res.value) + 1e-9
    return res.value, error, lobes, res


class _ChartIntegrand:
    """``func(owner, wo)`` on the (phi, cos theta) chart, for :func:`cubature.integrate`:
    a box's 25 rule points map from its 5 phi and 5 cos theta values
    (:func:`peaks.chart_grid`, the same directions as :func:`peaks.chart`)."""

    def __init__(self, func):
        self.func = func

    def __call__(self, p, own):
        return self.func(own, peaks.chart(p))

    def grid(self, xs, ys, own):
        return self.func(own, peaks.chart_grid(xs, ys))


def _dot(a, b):
    """Row-wise dot products of (..., 3) arrays, summed in the order ``(a * b).sum(-1)``
    sums them (the same numbers), without numpy's slow reduction over a length-3 axis."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _angle(a, b):
    """Angles between rows of (..., 3) arrays, not necessarily of unit length, as
    atan2(|a x b|, a . b): accurate at small angles, where arccos of the dot product of
    float32 unit vectors resolves no angle below about 3e-4 rad (it reads 0 or 3e-4)."""
    cx = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    cy = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    cz = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), _dot(a, b))


def chart_refinement(lobes, forward):
    """Like :func:`lobe_refinement` for any chart ``forward(params (M, 2), owner (M,))
    -> (M, 3)``: a box's size is its diameter through its corners, its distance to
    a lobe that of its centre less half the diameter.  ``lobes[r]``: the lobes
    of region r."""
    centre, width, most = _lobe_table(lobes)

    def force(boxes, owner):
        x0, x1, y0, y1 = boxes.T
        xm, ym = (x0 + x1) / 2, (y0 + y1) / 2
        # the centre, the four corners and the four edge midpoints, mapped in one call
        xs = (xm, x0, x0, x1, x1, x0, x1, xm, xm)
        ys = (ym, y0, y1, y0, y1, ym, ym, y0, y1)
        dirs = forward(np.stack([np.concatenate(xs), np.concatenate(ys)], -1),
                       np.tile(owner, len(xs))).reshape(len(xs), len(boxes), 3)
        mid = dirs[0]
        size = 2 * np.max([_angle(mid, dirs[k]) for k in range(1, 5)], axis=0)
        along_x = _angle(dirs[5], dirs[6])
        along_y = _angle(dirs[7], dirs[8])
        split = np.zeros(len(boxes), bool)
        for k in range(most):
            w = width[owner, k]
            dist = _angle(mid, centre[owner, k]) - size / 2
            split |= np.isfinite(w) & (dist < NEAR * w) & (size > FINE * w)
        return split, np.where(along_x > along_y, 0, 1)
    return force
