"""vbdrake.geometry: rotations and the convex polygons of the support constraints."""

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from vbdrake.geometry import convex_hull, place, polygon_halfplanes, rot2, rot_z


def test_halfplanes_of_a_square_are_its_four_sides():
    sq = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [0.0, 0.0], [1.0, 0.0]])
    n, d = polygon_halfplanes(sq)
    rows = sorted(zip(map(tuple, np.round(n, 12)), np.round(d, 12)))
    assert rows == sorted([((1.0, 0.0), 1.0), ((-1.0, 0.0), 1.0), ((0.0, 1.0), 1.0),
                           ((0.0, -1.0), 1.0)])


@pytest.mark.parametrize("seed", range(20))
def test_halfplanes_are_qhulls_facets(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(rng.integers(3, 30), 2)) * [0.2, 0.1]
    n, d = polygon_halfplanes(pts)
    eq = ConvexHull(pts).equations
    ours = np.array(sorted(np.column_stack([n, d]).round(10).tolist()))
    ref = np.array(sorted(np.column_stack([eq[:, :2], -eq[:, 2]]).round(10).tolist()))
    np.testing.assert_allclose(ours, ref, atol=1e-9)
    assert np.all(pts @ n.T <= d + 1e-12)  # every point inside
    h = convex_hull(pts)
    a, b = np.roll(h, -1, 0) - h, np.roll(h, -2, 0) - np.roll(h, -1, 0)
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    assert np.all(cross > 0)  # counter-clockwise, strictly convex


def test_two_soles_hull_drops_the_inner_corners():
    sole = np.array([[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]])
    pts = np.vstack([place(sole, (0.0, 0.1, 0.0)), place(sole, (0.0, -0.1, 0.0))])
    h = convex_hull(pts)
    assert len(h) == 4 and np.allclose(sorted(np.abs(h[:, 1])), [0.15] * 4)


def test_collinear_points_are_refused():
    with pytest.raises(ValueError, match="collinear"):
        polygon_halfplanes(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))
    # the hull of points on a segment: its two ends
    np.testing.assert_array_equal(convex_hull([[1.0, 1.0], [0.0, 0.0], [2.0, 2.0]]),
                                  [[0.0, 0.0], [2.0, 2.0]])


def test_rotations_agree():
    for th in (0.0, 0.3, -2.0, math.pi):
        np.testing.assert_allclose(rot_z(th)[:2, :2], rot2(th))
        np.testing.assert_allclose(rot2(th) @ rot2(-th), np.eye(2), atol=1e-15)
