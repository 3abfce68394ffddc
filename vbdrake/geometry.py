"""Geometry shared by the chapters: the rotations about z and planar polygons.

The one place for a rotation by a yaw angle: :func:`rot2` (2x2, in the plane) and :func:`rot_z`
(3x3, about the world's or a body's z axis).

Angles in radians, counter-clockwise; a planar pose is ``(x, y, yaw)``; polygons are ``(k, 2)``
arrays of vertices.
"""

from __future__ import annotations

import math

import numpy as np


def rot2(theta: float) -> np.ndarray:
    """R(theta), 2x2: a planar vector turned by theta (counter-clockwise)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def rot_z(theta: float) -> np.ndarray:
    """Rz(theta), 3x3: the rotation by theta about z."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def convex_hull(points) -> np.ndarray:
    """The convex hull of planar points (k, 2), counter-clockwise from the lowest-x (then
    lowest-y) point, no repeated or collinear vertices (Andrew's monotone chain, exact for
    duplicates and collinear points; no SciPy: it runs at every MPC tick). k < 3 only for
    degenerate input (one point, or points on a segment: its two ends)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if p.shape[0] == 0:
        raise ValueError("convex_hull needs at least one point")
    pts = sorted(set(map(tuple, p.tolist())))
    if len(pts) <= 2:
        return np.array(pts)

    def chain(seq):
        out = []
        for q in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])) <= 0.0:
                out.pop()
            out.append(q)
        return out[:-1]

    return np.array(chain(pts) + chain(reversed(pts)))


def polygon_halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals (k, 2), offsets (k,)) with n . p <= d inside the convex hull of ``poly``, one
    row per edge of :func:`convex_hull`, n the unit outward normal."""
    h = convex_hull(poly)
    if len(h) < 3:
        raise ValueError("polygon_halfplanes: the points are collinear (no polygon)")
    e = np.roll(h, -1, axis=0) - h
    n = np.column_stack([e[:, 1], -e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]
    return n, np.einsum("ij,ij->i", n, h)


def place(poly_local: np.ndarray, pose) -> np.ndarray:
    x, y, yaw = pose
    return poly_local @ rot2(yaw).T + np.array([x, y])
