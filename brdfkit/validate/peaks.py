"""Where a function on the sphere has its lobes, found by evaluating it alone.

The quadrature of ``eval`` must not trust ``sample``: a sampler that misses a
lobe would hide it from both estimates.  :func:`find` looks for lobes of any
non-negative function of a direction (``eval`` or ``pdf`` of a BSDF, for each
of several incident directions at once), coarse to fine:

1. a (phi, cos theta) grid of ``GRID`` cells over the sphere (or hemisphere):
   its local maxima, the best ``CANDIDATES`` per incident direction, are
   candidates, and so are the caller's seeds (the normal, the mirror
   direction, straight transmission, the sampled peak);
2. every candidate climbs (pattern search): to the best of a 5 x 5 stencil in
   its tangent plane, whose spacing halves where the centre is best, from the
   grid's cell size down to 1e-6 rad (a lobe of Phong exponent 10^5 is 4e-3 rad
   wide, GGX of alpha 10^-3 about 1e-3);
3. each peak's half-width is where the function first drops below half the
   peak along any of 8 azimuths (geometric steps from 1e-7 rad to pi), and its
   median half-width the median over the azimuths;
4. peaks within each other's half-widths are the same lobe.

Lobes narrower than a grid cell are still found when one of the seeds lies on
their flank; the adaptive quadrature then refines around every lobe found.
"""

import numpy as np

#: The narrowest lobe (half-width, rad) that float32 directions resolve: 300 steps of
#: 2^-24, about the spacing of float32 unit vectors away from the axes.  A narrower
#: lobe is a handful of representable directions: a quadrature or a histogram of it
#: measures the rounding, not the BSDF (Phong's exponent 10^10 has half-width 1.2e-5).
FLOAT32_RESOLVED = 300 * 2.0 ** -24
#: The smallest peak (f cos, per steradian) of such a lobe that counts: one that
#: narrow needs it to carry 0.1 % of an albedo.  A narrower "lobe" with a lower peak is
#: an edge (a step, values a BSDF returns as NaN and the search reads as 0), not a lobe.
MIN_UNRESOLVED_PEAK = 1e-3 / (np.pi * FLOAT32_RESOLVED ** 2)

GRID = (32, 64)                  # (rows in cos theta, columns in phi) per hemisphere
CANDIDATES = 4
STEPS = 60
MIN_STEP = 1e-6
WIDTH_DELTAS = np.geomspace(1e-7, np.pi, 120)
WIDTH_AZIMUTHS = 8


def frame(c):
    """Orthonormal tangents (s, t) of unit vectors ``c`` (N, 3) (Duff et al. 2017)."""
    sign = np.where(c[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + c[:, 2])
    b = c[:, 0] * c[:, 1] * a
    s = np.stack([1 + sign * c[:, 0] ** 2 * a, sign * b, -sign * c[:, 0]], -1)
    t = np.stack([b, sign + c[:, 1] ** 2 * a, -c[:, 1]], -1)
    return s, t


def chart(p):
    """(phi, cos theta) parameters (M, 2) -> unit directions (M, 3)."""
    z = np.clip(p[:, 1], -1.0, 1.0)
    r = np.sqrt(np.maximum(1 - z * z, 0.0))
    return np.stack([r * np.cos(p[:, 0]), r * np.sin(p[:, 0]), z], -1)


def chart_grid(xs, ys):
    """:func:`chart` of every point (xs[n, i], ys[n, j]) of each row's tensor grid, as
    (N * I * J, 3) in the order n, i, j: the same numbers, with I + J sines, cosines
    and roots per row instead of I * J (the cubature's 5 x 5 rule points of a box)."""
    z = np.clip(ys, -1.0, 1.0)
    r = np.sqrt(np.maximum(1 - z * z, 0.0))
    c, s = np.cos(xs), np.sin(xs)
    out = np.empty(xs.shape + ys.shape[1:] + (3,))
    np.multiply(r[:, None, :], c[:, :, None], out=out[..., 0])
    np.multiply(r[:, None, :], s[:, :, None], out=out[..., 1])
    out[..., 2] = z[:, None, :]
    return out.reshape(-1, 3)


def _normalise(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _grid_maxima(func, regions, z_range):
    """The best local maxima of ``func`` on the coarse grid, per incident direction.

    The grid is uniform in (phi, theta), so that a lobe near the pole is not
    coarser than one at the horizon; returns them and the grid spacing (rad).
    """
    t_lo, t_hi = np.arccos(z_range[1]), np.arccos(z_range[0])
    rows = int(round(GRID[0] * (t_hi - t_lo) / (np.pi / 2)))
    cols = GRID[1]
    theta = t_lo + (np.arange(rows) + 0.5) * (t_hi - t_lo) / rows
    phi = -np.pi + (np.arange(cols) + 0.5) * 2 * np.pi / cols
    pt, pp = np.meshgrid(theta, phi, indexing="ij")
    dirs = chart(np.stack([pp.ravel(), np.cos(pt).ravel()], -1))
    n = regions
    v = func(np.repeat(np.arange(n), len(dirs)), np.tile(dirs, (n, 1))).reshape(n, rows, cols)
    padded = np.pad(v, ((0, 0), (1, 1), (0, 0)), constant_values=-np.inf)
    is_max = v > 0
    for dr_ in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr_ or dc:
                is_max &= v >= np.roll(padded, dc, axis=2)[:, 1 + dr_:1 + dr_ + rows]
    out = []
    for r in range(n):
        idx = np.flatnonzero(is_max[r].ravel())
        best = idx[np.argsort(-v[r].ravel()[idx])][:CANDIDATES]
        out.append(dirs[best])
    return out, max(2 * np.pi / cols, (t_hi - t_lo) / rows)


def _climb(func, owner, start, step):
    """Pattern search from each start direction (N, 3) of region ``owner`` (N,):
    move to the best of a 5 x 5 stencil of spacing step/2; halve the step
    where the centre is best, until it is below ``MIN_STEP``."""
    off = np.arange(-2, 3) / 2.0
    a, b = [x.ravel() for x in np.meshgrid(off, off)]
    n = len(start)
    cur = start.copy()
    best = func(owner, cur)
    step = np.full(n, float(step))
    for _ in range(STEPS):
        live = step > MIN_STEP
        if not live.any():
            break
        i = np.flatnonzero(live)
        s, t = frame(cur[i])
        cand = _normalise(cur[i, None] + step[i, None, None] * (
            a[None, :, None] * s[:, None] + b[None, :, None] * t[:, None]))
        v = func(np.repeat(owner[i], len(a)), cand.reshape(-1, 3)).reshape(len(i), -1)
        j = np.argmax(v, axis=1)
        vj = v[np.arange(len(i)), j]
        better = vj > best[i]
        cur[i[better]] = cand[np.arange(len(i)), j][better]
        best[i[better]] = vj[better]
        step[i[~better]] *= 0.5
    return cur, best


def _half_widths(func, owner, peak_dir, peak):
    """Smallest and median (over azimuths) angle from each peak at which ``func``
    drops below half the peak."""
    s, t = frame(peak_dir)
    az = 2 * np.pi * np.arange(WIDTH_AZIMUTHS) / WIDTH_AZIMUTHS
    d = WIDTH_DELTAS
    tang = np.cos(az)[:, None, None] * s[None] + np.sin(az)[:, None, None] * t[None]
    # directions (azimuth, delta, peak, 3)
    dirs = (np.cos(d)[None, :, None, None] * peak_dir[None, None]
            + np.sin(d)[None, :, None, None] * tang[:, None])
    n = len(peak_dir)
    own = np.broadcast_to(owner[None, None], dirs.shape[:3]).reshape(-1)
    v = func(own, dirs.reshape(-1, 3)).reshape(len(az), len(d), n)
    below = v < 0.5 * peak[None, None, :]
    first = np.where(below.any(axis=1), below.argmax(axis=1), len(d) - 1)
    return d[first.min(axis=0)], d[np.median(first, axis=0).astype(int)]


def find(func, regions, z_range=(0.0, 1.0), seeds=None):
    """Lobes of ``func`` in each of several regions (an incident direction, or a
    BSDF and an incident direction).

    Parameters
    ----------
    func : callable
        ``func(owner, wo) -> (M,)`` for region indices (M,) and directions
        (M, 3): a non-negative scalar (e.g. the largest channel of ``eval``), 0
        where not finite.
    regions : int
    z_range : (float, float)
        Cos theta range searched: (0, 1) for the upper hemisphere, (-1, 1) for
        the sphere.
    seeds : list of ndarray (K, 3), optional
        Extra starting directions per region.

    Returns
    -------
    list (regions) of list of dict
        ``{"direction": (3,), "value": float, "half_width": rad,
        "median_half_width": rad}``, highest first: the half-width is the
        smallest over azimuths (the scale a quadrature must resolve), the median
        one the lobe's typical extent (a step through the peak, as where a
        density is cut off at a half-plane, makes the two differ).
    """
    starts, cell = _grid_maxima(func, regions, z_range)
    owner, dirs = [], []
    for r in range(regions):
        extra = [] if seeds is None else [np.asarray(seeds[r], float).reshape(-1, 3)]
        d = np.concatenate([starts[r]] + extra)
        d = d[(d[:, 2] >= z_range[0]) & (d[:, 2] <= z_range[1])]
        dirs.append(_normalise(d))
        owner += [r] * len(d)
    owner = np.array(owner, np.int64)
    if not len(owner):
        return [[] for _ in range(regions)]
    peak_dir, peak = _climb(func, owner, np.concatenate(dirs), cell)
    width, typical = _half_widths(func, owner, peak_dir, peak)
    out = []
    for r in range(regions):
        mine = [i for i in np.flatnonzero(owner == r) if peak[i] > 0]
        mine.sort(key=lambda i: -peak[i])
        lobes = []
        for i in mine:
            if any(np.arccos(np.clip(peak_dir[i] @ lb["direction"], -1, 1))
                   <= min(width[i], lb["half_width"]) for lb in lobes):
                continue
            lobes.append({"direction": peak_dir[i], "value": float(peak[i]),
                          "half_width": float(width[i]),
                          "median_half_width": float(typical[i])})
        out.append(lobes)
    return out


def narrowest_unresolved(lobes):
    """The smallest half-width below :data:`FLOAT32_RESOLVED` among the lobes (peak at
    least :data:`MIN_UNRESOLVED_PEAK`) of ``lobes`` (a list of lobes, or a list per
    region, as :func:`find` returns), or None."""
    flat = [lb for group in lobes for lb in (group if isinstance(group, list) else [group])]
    widths = [lb["half_width"] for lb in flat if lb["half_width"] < FLOAT32_RESOLVED
              and lb["value"] >= MIN_UNRESOLVED_PEAK]
    return min(widths) if widths else None


def unresolved_summary(width):
    """The one line a check gives for a lobe float32 cannot resolve."""
    return (f"skipped: lobe narrower than float32 resolution (half-width {width:.2g} rad "
            f"< {FLOAT32_RESOLVED:.2g} rad): its values are a handful of float32 "
            f"directions, not measurable")
