"""Support polygons and the ZMP's distance to their boundary (thesis §3.1-3.2).

The ZMP must stay inside the support polygon: the sole of the support foot in single support,
the convex hull of both soles in double support. The pattern generator's metrics and the plots
both measure it with :func:`signed_distance_to_polygon`, positive inside.

Poses are planar, in world W: a foot pose is ``(x, y, yaw)`` of the foot frame F (``p_WF`` and
the yaw of ``R_WF``); a 4-vector ``(x, y, z, yaw)`` is also accepted and its z ignored.
Polygons are ``(k, 2)`` arrays of vertices in counter-clockwise order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from vbdrake.geometry import convex_hull, rot2
from vbdrake.parameters import FootGeometry

SUPPORT_PHASES = ("left", "right", "double")


def _planar_pose(pose) -> tuple[float, float, float]:
    """(x, y, yaw) from a 3-vector (x, y, yaw) or a 4-vector (x, y, z, yaw)."""
    pose = np.asarray(pose, dtype=float).ravel()
    if pose.size == 3:
        return float(pose[0]), float(pose[1]), float(pose[2])
    if pose.size == 4:
        return float(pose[0]), float(pose[1]), float(pose[3])
    raise ValueError(f"a foot pose is (x, y, yaw) or (x, y, z, yaw), got {pose!r}")


def sole_polygon(x: float, y: float, yaw: float, foot: FootGeometry) -> np.ndarray:
    """The sole's corners in world, counter-clockwise, shape (4, 2): p_WC = p_WF + R_WF p_FC."""
    R_WF = rot2(yaw)
    p_FC = foot.corners()  # (4, 2), ccw in the foot frame; a rotation keeps the order
    return p_FC @ R_WF.T + np.array([x, y])


def polygon_area(poly: np.ndarray) -> float:
    """Signed area (shoelace), positive for counter-clockwise vertices."""
    poly = np.asarray(poly, dtype=float)
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def signed_distance_to_polygon(p, poly) -> np.ndarray | float:
    """Euclidean distance of point(s) to a convex polygon's boundary, positive inside.

    ``p`` is (2,) or (n, 2); ``poly`` is (k, 2), counter-clockwise and convex. The magnitude is
    the exact distance to the nearest edge segment (so outside a corner it is the distance to
    the vertex); the sign comes from the edge half-planes (inside iff on the left of every
    edge). Returns a float for one point, an (n,) array for n points.
    """
    pts = np.asarray(p, dtype=float)
    single = pts.ndim == 1
    pts = pts.reshape(-1, 2)
    poly = np.asarray(poly, dtype=float).reshape(-1, 2)
    a = poly  # edge starts (k, 2)
    b = np.roll(poly, -1, axis=0)  # edge ends
    e = b - a  # (k, 2)
    d = pts[:, None, :] - a[None, :, :]  # (n, k, 2)
    len2 = np.einsum("kj,kj->k", e, e)
    safe = np.where(len2 > 0.0, len2, 1.0)
    u = np.clip(np.einsum("nkj,kj->nk", d, e) / safe, 0.0, 1.0)  # foot of the perpendicular
    nearest = a[None, :, :] + u[..., None] * e[None, :, :]
    dist = np.min(np.linalg.norm(pts[:, None, :] - nearest, axis=2), axis=1)
    if poly.shape[0] >= 3:
        cross = e[None, :, 0] * d[..., 1] - e[None, :, 1] * d[..., 0]  # > 0: left of edge
        inside = np.all(cross >= 0.0, axis=1)
    else:  # a point or a segment has no interior
        inside = np.zeros(pts.shape[0], dtype=bool)
    out = np.where(inside, dist, -dist)
    return float(out[0]) if single else out


def zmp_margin(points, polygon) -> np.ndarray | float:
    """The ZMP's stability margin: its signed distance to the support polygon's boundary."""
    return signed_distance_to_polygon(points, polygon)


def support_polygon(support: str, left_pose, right_pose, foot: FootGeometry) -> np.ndarray:
    """The support polygon, ccw: the support sole, or the hull of both soles in double support.

    ``support`` is ``"left"``, ``"right"`` or ``"double"``; the poses are (x, y, yaw) or
    (x, y, z, yaw) of each foot in world.
    """
    if support == "left":
        return sole_polygon(*_planar_pose(left_pose), foot)
    if support == "right":
        return sole_polygon(*_planar_pose(right_pose), foot)
    if support == "double":
        both = np.vstack(
            [sole_polygon(*_planar_pose(left_pose), foot),
             sole_polygon(*_planar_pose(right_pose), foot)]
        )
        return convex_hull(both)
    raise ValueError(f"support must be one of {SUPPORT_PHASES}, got {support!r}")


def trajectory_support_polygons(
    traj: Mapping[str, Sequence], foot: FootGeometry
) -> list[np.ndarray]:
    """The support polygon at every tick of a trajectory table.

    ``traj`` maps column names to arrays, with ``support`` and the foot poses
    ``left_x, left_y, left_yaw, right_x, right_y, right_yaw`` (as in ``trajectory.csv``).
    """
    support = np.asarray(traj["support"]).astype(str)
    left = np.column_stack([traj["left_x"], traj["left_y"], traj["left_yaw"]]).astype(float)
    right = np.column_stack([traj["right_x"], traj["right_y"], traj["right_yaw"]]).astype(float)
    return [support_polygon(s, l, r, foot) for s, l, r in zip(support, left, right)]


def trajectory_zmp_margins(traj: Mapping[str, Sequence], foot: FootGeometry) -> np.ndarray:
    """Signed distance of the ZMP (``zmp_x, zmp_y``) to the support polygon at every tick."""
    polys = trajectory_support_polygons(traj, foot)
    zmp = np.column_stack([traj["zmp_x"], traj["zmp_y"]]).astype(float)
    return np.array([signed_distance_to_polygon(z, poly) for z, poly in zip(zmp, polys)])
