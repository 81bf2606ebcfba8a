"""The adaptive cubature (brdfkit.validate.cubature): regions integrated together are
integrated as each would be alone, whichever converges first; a box split on demand
is split whatever its region's error."""

import numpy as np
import pytest

from brdfkit.validate import cubature

P = np.array([0.3141, 0.2718])          # the point the forced region refines around
SIZE = 1 / 64


def integrand(p, owner):
    """Region 0: a constant (exact at once); 1: a narrow Gaussian (many rounds);
    2: a constant whose boxes around P are split on demand; 3: a ridge along a
    diagonal (yet other rounds)."""
    x, y = p[:, 0], p[:, 1]
    f = np.select([owner == 0, owner == 1, owner == 2],
                  [np.full(len(p), 2.0), np.exp(-((x - 0.6) ** 2 + (y - 0.4) ** 2) / 2e-3),
                   np.full(len(p), 0.5)],
                  np.exp(-(x - y) ** 2 / 1e-2))
    return np.stack([f, 3 * f])


def force(boxes, owner):
    """Boxes of region 2 holding P and larger than SIZE, split along their longer side."""
    inside = (boxes[:, 0] <= P[0]) & (P[0] < boxes[:, 1]) & \
        (boxes[:, 2] <= P[1]) & (P[1] < boxes[:, 3])
    wide, tall = boxes[:, 1] - boxes[:, 0], boxes[:, 3] - boxes[:, 2]
    split = (owner == 2) & inside & (np.maximum(wide, tall) > SIZE)
    return split, np.where(wide >= tall, 0, 1)


def run(regions):
    boxes = np.tile([0.0, 1.0, 0.0, 1.0], (len(regions), 1))
    kind = np.asarray(regions)      # owner i of this call is integrand region regions[i]
    return cubature.integrate(lambda p, own: integrand(p, kind[own]), boxes,
                              np.arange(len(regions)), len(regions), tol_abs=1e-8,
                              tol_rel=1e-6, force=lambda b, o: force(b, kind[o]))


def test_regions_together_are_integrated_as_each_alone():
    together = run([0, 1, 2, 3])
    alone = [run([r]) for r in range(4)]
    assert together.converged.all() and all(a.converged.all() for a in alone)
    rounds = [a.rounds for a in alone]
    assert len(set(rounds)) >= 3, rounds           # they converge at different rounds
    for r, a in enumerate(alone):
        assert together.value[r] == pytest.approx(a.value[0], rel=1e-12, abs=0)
        # errors as small as rounding (the constant's) round apart in matrix products
        # of other shapes
        assert together.error[r] == pytest.approx(a.error[0], rel=1e-9, abs=1e-14)
    assert together.boxes == sum(a.boxes for a in alone)
    assert together.evaluations == sum(a.evaluations for a in alone)


def test_boxes_split_on_demand_are_split_in_a_region_already_within_tolerance():
    alone = run([2])
    # a constant is integrated exactly at once; the demand halves the box holding P,
    # along its longer side, until it is SIZE across: 2 x 6 halvings, 12 splits
    assert alone.value[0] == pytest.approx([0.5, 1.5], rel=1e-12)
    assert alone.boxes == 1 + 12
    assert run([0]).boxes == 1


def test_a_chart_mapped_per_axis_gives_the_points_own_numbers():
    """sphere's integrand maps a box's 5 x 5 rule points from its 5 phi and 5 cos theta
    values (peaks.chart_grid): the same directions as peaks.chart of the points, bit for
    bit, and so the same integrals as an integrand without the grid."""
    from brdfkit.validate import peaks, sphere
    gen = np.random.default_rng(5)
    xs, ys = gen.uniform(-np.pi, np.pi, (40, 5)), gen.uniform(-1.2, 1.2, (40, 5))
    pts = np.stack([np.repeat(xs, 5, axis=1).ravel(), np.tile(ys, (1, 5)).ravel()], -1)
    assert np.array_equal(peaks.chart_grid(xs, ys), peaks.chart(pts))

    def lobe(owner, wo):
        return np.exp(40 * (wo @ [0.3, 0.1, 0.949] - 1))[None] * (1 + owner)[None]
    with_grid = sphere._ChartIntegrand(lobe)
    plain = lambda p, own: with_grid(p, own)         # noqa: E731 (no grid method)
    boxes, owner = sphere.initial_boxes(2, (-1.0, 1.0))
    a = cubature.integrate(with_grid, boxes, owner, 2, tol_abs=1e-9, tol_rel=1e-7)
    b = cubature.integrate(plain, boxes, owner, 2, tol_abs=1e-9, tol_rel=1e-7)
    assert a.rounds > 3 and np.array_equal(a.value, b.value)
    assert np.array_equal(a.error, b.error) and a.boxes == b.boxes
