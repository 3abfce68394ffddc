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


def polygon_halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals (k, 2), offsets (k,)) with n . p <= d inside a convex polygon."""
    from scipy.spatial import ConvexHull  # here: scipy.spatial takes 0.5 s to import

    hull = ConvexHull(np.asarray(poly, float))
    eq = hull.equations  # n . p + e <= 0 inside, n unit
    return eq[:, :2], -eq[:, 2]


def place(poly_local: np.ndarray, pose) -> np.ndarray:
    x, y, yaw = pose
    return poly_local @ rot2(yaw).T + np.array([x, y])
