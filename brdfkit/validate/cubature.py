"""Adaptive cubature of many 2-D integrals at once.

Each integral ("region") starts as one or more boxes in a 2-D parameter space.
Every box is integrated on a 5 x 5 grid that includes its edges and corners:
the composite Simpson rule there (A) and the plain Simpson rule on the 3 x 3
sub-grid (B) give the estimate A + (A - B)/15 (Richardson: exact for
polynomials of degree 5) and the error estimate |A - B|.  Because the grid
includes the box's boundary, a step that crosses a box (a pdf cut off at the
horizon or at a half-plane, total internal reflection) always puts points on
both of its sides and shows in the error, which an interior-only rule such as
Genz-Malik's can miss entirely.  A round splits, in every region whose summed
error is above its tolerance, the boxes that carry the larger half of that
error, each along the axis of larger second differences.  Boxes can also be
split on demand (``force``), so that a lobe narrower than a box, which no grid
point would see, is resolved before the error estimate is trusted.

All regions advance together: a round is one call of the integrand on the
points of every new box, so thousands of small integrals (one per histogram
cell of a chi-square test, or one per incident angle) cost a few large
vectorised launches.

>>> import numpy as np
>>> f = lambda p, owner: np.exp(-p[:, 0] ** 2 - p[:, 1] ** 2)[None]
>>> r = integrate(f, np.array([[-3.0, 3.0, -3.0, 3.0]]), np.array([0]), 1)
>>> bool(abs(r.value[0, 0] - np.pi * 0.999956) < 1e-5), bool(r.error[0, 0] < 1e-4)
(True, True)
>>> corner = lambda p, owner: (p[:, 0] + p[:, 1] > 1.9)[None] * 1.0    # area 0.005
>>> r = integrate(corner, np.array([[0.0, 1.0, 0.0, 1.0]]), np.array([0]), 1, tol_abs=1e-6)
>>> bool(abs(r.value[0, 0] - 0.005) <= r.error[0, 0] + 1e-7), bool(r.error[0, 0] < 1e-5)
(True, True)
"""

from dataclasses import dataclass

import numpy as np

_OFF = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
_POINTS = np.stack([a.ravel() for a in np.meshgrid(_OFF, _OFF, indexing="ij")], -1)
_WA = np.array([1, 4, 2, 4, 1]) / 6.0              # composite Simpson on [-1, 1]
_WB = np.array([1, 0, 4, 0, 1]) / 3.0              # Simpson on the 3 x 3 sub-grid
_A = np.outer(_WA, _WA).ravel()
_B = np.outer(_WB, _WB).ravel()


@dataclass
class Result:
    """Integrals (regions, channels), their error estimates, and what it took."""

    value: np.ndarray
    error: np.ndarray
    boxes: int
    evaluations: int
    rounds: int
    converged: np.ndarray


def _rule(func, boxes, owner):
    """(integral (C, N), error (C, N), split axis (N,)) of each box.

    ``func`` may have a ``grid(xs, ys, owner)`` method taking each box's 5 x and 5 y
    values (N, 5) instead of its 25 points (a chart that maps x and y apart, such as
    :func:`.peaks.chart_grid`); it must return what ``func`` would for the points in the
    order of ``_POINTS`` (x outer, y inner)."""
    centre = np.stack([(boxes[:, 0] + boxes[:, 1]) / 2, (boxes[:, 2] + boxes[:, 3]) / 2], -1)
    half = np.stack([(boxes[:, 1] - boxes[:, 0]) / 2, (boxes[:, 3] - boxes[:, 2]) / 2], -1)
    n = len(boxes)
    own = np.repeat(owner, len(_POINTS))
    grid = getattr(func, "grid", None)
    if grid is not None:
        # the same products and sums as the points below, per axis
        f = grid(_OFF * half[:, 0:1] + centre[:, 0:1], _OFF * half[:, 1:2] + centre[:, 1:2],
                 own)
    else:
        # x and y apart: numpy broadcasts over a last axis of length 2 one pair at a time
        # (five times slower than this; the same numbers)
        pts = np.empty((n, len(_POINTS), 2))
        for a in (0, 1):
            np.multiply(_POINTS[:, a], half[:, a:a + 1], out=pts[:, :, a])
            pts[:, :, a] += centre[:, a:a + 1]
        f = func(pts.reshape(-1, 2), own)
    f = np.asarray(f, dtype=np.float64)
    f = f.reshape(f.shape[0], n, len(_POINTS))
    scale = half[:, 0] * half[:, 1]
    a, b = (f @ _A) * scale, (f @ _B) * scale
    g = f.reshape(f.shape[0], n, 5, 5)
    second = [np.abs(g[:, :, 2:, :] - 2 * g[:, :, 1:-1, :] + g[:, :, :-2, :]).sum(axis=(0, 2, 3)),
              np.abs(g[:, :, :, 2:] - 2 * g[:, :, :, 1:-1] + g[:, :, :, :-2]).sum(axis=(0, 2, 3))]
    axis = (second[1] > second[0]).astype(np.int64)
    return a + (a - b) / 15, np.abs(a - b), axis


def _split(boxes, axis):
    """Both halves of each box along ``axis`` (0: x, 1: y), as (2N, 4)."""
    lo, hi = boxes.copy(), boxes.copy()
    x = axis == 0
    mid_x = (boxes[:, 0] + boxes[:, 1]) / 2
    mid_y = (boxes[:, 2] + boxes[:, 3]) / 2
    lo[x, 1], hi[x, 0] = mid_x[x], mid_x[x]
    lo[~x, 3], hi[~x, 2] = mid_y[~x], mid_y[~x]
    return np.concatenate([lo, hi])


def _largest_half(err, owner, region_err, active):
    """Boxes of active regions that carry the larger half of their region's error."""
    order = np.lexsort((-err, owner))
    e, o = err[order], owner[order]
    cum = np.cumsum(e)
    start = np.searchsorted(o, o)               # first position of each owner
    before = cum - e - np.concatenate([[0.0], cum])[start]
    pick = active[o] & (before < 0.5 * region_err[o])
    out = np.zeros(len(err), bool)
    out[order[pick]] = True
    return out


def _tolerance(value, tol_abs, tol_rel, tol_sqrt):
    return np.maximum(np.maximum(tol_abs, tol_rel * value), tol_sqrt * np.sqrt(value))


def integrate(func, boxes, owner, regions, tol_abs=1e-7, tol_rel=1e-5, force=None,
              max_rounds=60, max_boxes=400_000, tol_sqrt=0.0):
    """Integrate ``func`` over the union of each region's boxes, adaptively.

    Parameters
    ----------
    func : callable
        ``func(points, owner) -> array (C, M)``: the integrand's C channels at
        M points (M, 2), each belonging to region ``owner[m]``.  Non-finite
        values are the caller's business (pass them as 0 and count them).
    boxes : ndarray (N, 4)
        Initial boxes ``x0, x1, y0, y1``.
    owner : ndarray (N,) of int
        Region of each box, in ``range(regions)``.
    regions : int
    tol_abs, tol_rel, tol_sqrt : float
        A region is done when its error estimate (largest channel) is at most
        ``max(tol_abs, tol_rel * |I|, tol_sqrt * sqrt(|I|))`` for its integral I
        (the last for probabilities of histogram cells, whose counts have a
        Poisson noise proportional to the square root).
    force : callable, optional
        ``force(boxes, owner) -> (mask, axis)``: boxes that must be split
        whatever their error, and the axis for each.
    max_rounds, max_boxes : int
        Limits; a region still above its tolerance then is reported with
        ``converged`` False and its (honest) error estimate.
    """
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    owner = np.asarray(owner, np.int64)
    no_force = (lambda b, o: (np.zeros(len(b), bool), np.zeros(len(b), np.int64)))
    force = force or no_force
    val, err, axis = _rule(func, boxes, owner)
    forced, forced_axis = force(boxes, owner)       # a box's own property: computed once
    evaluations = len(boxes) * len(_POINTS)
    # A region within its tolerance that holds no box to be split on demand never changes
    # again: its boxes leave the working arrays and its sums are kept (over the same boxes
    # in the same order: the same numbers), so that a round costs what the regions still
    # being refined need, not what every box does.
    done_val = np.zeros((len(val), regions))
    done_err = np.zeros((len(val), regions))
    done_boxes = 0
    rounds = 0
    for rounds in range(1, max_rounds + 1):
        total = np.stack([np.bincount(owner, v, regions) for v in val]) + done_val
        total_err = np.stack([np.bincount(owner, e, regions) for e in err]) + done_err
        region_err = total_err.max(axis=0)
        tol = _tolerance(np.abs(total).max(axis=0), tol_abs, tol_rel, tol_sqrt)
        active = region_err > tol
        split = _largest_half(err.max(axis=0), owner, region_err, active) \
            if active.any() else np.zeros(len(boxes), bool)
        split |= forced
        split_axis = np.where(forced, forced_axis, axis)
        if not split.any() or done_boxes + len(boxes) + split.sum() > max_boxes:
            break
        settled = ~active & (np.bincount(owner, forced, regions) == 0)
        children = _split(boxes[split], split_axis[split])
        child_owner = np.concatenate([owner[split], owner[split]])
        v, e, a = _rule(func, children, child_owner)
        f, fa = force(children, child_owner)
        evaluations += len(children) * len(_POINTS)
        if settled.any():
            done_val[:, settled], done_err[:, settled] = total[:, settled], total_err[:, settled]
            done_boxes += int(settled[owner].sum())
        keep = ~split & ~settled[owner]
        boxes = np.concatenate([boxes[keep], children])
        owner = np.concatenate([owner[keep], child_owner])
        val = np.concatenate([val[:, keep], v], axis=1)
        err = np.concatenate([err[:, keep], e], axis=1)
        axis = np.concatenate([axis[keep], a])
        forced = np.concatenate([forced[keep], f])
        forced_axis = np.concatenate([forced_axis[keep], fa])
    total = np.stack([np.bincount(owner, v, regions) for v in val], -1) + done_val.T
    total_err = np.stack([np.bincount(owner, e, regions) for e in err], -1) + done_err.T
    tol = _tolerance(np.abs(total).max(axis=1), tol_abs, tol_rel, tol_sqrt)
    return Result(total, total_err, done_boxes + len(boxes), evaluations, rounds,
                  total_err.max(axis=1) <= tol)
