"""Meshcat drawing of the reduced walking model: feet, CoM, ZMP and their traces; the camera
that frames a walk (:func:`frame_walk`).

Poses go through ``Meshcat.SetTransform(path, X_WP, time_in_recording=t)``, so that a run
recorded with ``meshcat.StartRecording()`` replays with :func:`save_replay`. Meshcat animations
hold transforms and properties only: objects (``SetObject``, ``SetLine``) are sent at once and
are not animated, so in a replay the CoM and ZMP traces show their final, complete state.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import LeafSystem

from vbdrake.parameters import FootGeometry

LEFT_RGBA = Rgba(0.15, 0.35, 0.9, 1.0)
RIGHT_RGBA = Rgba(0.9, 0.15, 0.15, 1.0)
COM_RGBA = Rgba(0.1, 0.1, 0.1, 1.0)
ZMP_RGBA = Rgba(1.0, 0.08, 0.58, 1.0)  # pink, as the CoP in the thesis's figures

SOLE_THICKNESS = 0.01  # m, the drawn foot boxes' height


def _X_W_planar(x: float, y: float, z: float, yaw: float) -> RigidTransform:
    return RigidTransform(RollPitchYaw(0.0, 0.0, yaw), [x, y, z])


class WalkingMeshcatVisualizer(LeafSystem):
    """Draws the walking model's feet, CoM and ZMP in Meshcat, with their ground traces.

    .. pydrake_system::

        name: WalkingMeshcatVisualizer
        input_ports:
        - com_position
        - zmp
        - left_foot_pose
        - right_foot_pose

    Inputs, all in world W: ``com_position`` p_WCoM (3); ``zmp`` (x, y) on the ground (2);
    ``left_foot_pose`` and ``right_foot_pose`` (x, y, z, yaw) of each sole's centre, z > 0
    while the foot swings (4).

    Paths under ``prefix`` (default ``/walking``): ``left_foot``, ``right_foot`` (boxes of the
    sole size, left blue, right red), ``com`` (a sphere, with ``com/stem`` a vertical line down
    to the ground), ``zmp`` (a flat pink disc), ``com_trace`` (the CoM projected on the
    ground) and ``zmp_trace``. Drawing happens on a periodic publish event every
    ``publish_period`` seconds, on initialization and on a forced publish; the traces are
    re-sent at most every ``trace_period`` seconds (and on a forced publish), since each
    ``SetLine`` sends the whole point list.
    """

    def __init__(
        self,
        meshcat: Meshcat,
        foot: FootGeometry,
        publish_period: float = 1.0 / 30.0,
        prefix: str = "/walking",
        trace_period: float = 0.2,
        trace_spacing: float = 0.005,
    ):
        super().__init__()
        if not np.isfinite(publish_period) or publish_period <= 0.0:
            raise ValueError(f"publish_period must be positive, got {publish_period!r}")
        self._meshcat = meshcat
        self._foot = foot
        self._prefix = prefix.rstrip("/")
        self._trace_period = float(trace_period)
        self._trace_spacing = float(trace_spacing)

        self._com_position_port = self.DeclareVectorInputPort("com_position", 3)
        self._zmp_port = self.DeclareVectorInputPort("zmp", 2)
        self._left_foot_pose_port = self.DeclareVectorInputPort("left_foot_pose", 4)
        self._right_foot_pose_port = self.DeclareVectorInputPort("right_foot_pose", 4)

        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._on_periodic_publish)
        self.DeclareForcedPublishEvent(self._on_forced_publish)
        self.DeclareInitializationPublishEvent(self._on_initialization)

        # Drawing bookkeeping (not simulation state: it only throttles what goes to Meshcat).
        self._com_trace: list[np.ndarray] = []
        self._zmp_trace: list[np.ndarray] = []
        self._last_trace_send = -np.inf
        self._stem_height = None

    # Ports -------------------------------------------------------------------------------

    def get_com_position_input_port(self):
        return self._com_position_port

    def get_zmp_input_port(self):
        return self._zmp_port

    def get_left_foot_pose_input_port(self):
        return self._left_foot_pose_port

    def get_right_foot_pose_input_port(self):
        return self._right_foot_pose_port

    # Paths -------------------------------------------------------------------------------

    def path(self, name: str) -> str:
        """The Meshcat path of one drawn item, e.g. ``path("com")``."""
        return f"{self._prefix}/{name}"

    # Events ------------------------------------------------------------------------------

    def _on_initialization(self, context):
        mc = self._meshcat
        mc.Delete(self._prefix)
        length, width = self._foot.length, self._foot.width
        sole = Box(length, width, SOLE_THICKNESS)
        mc.SetObject(self.path("left_foot"), sole, LEFT_RGBA)
        mc.SetObject(self.path("right_foot"), sole, RIGHT_RGBA)
        mc.SetObject(self.path("com/sphere"), Sphere(0.03), COM_RGBA)
        mc.SetObject(self.path("zmp"), Cylinder(0.018, 0.002), ZMP_RGBA)
        self._com_trace = []
        self._zmp_trace = []
        self._last_trace_send = -np.inf
        self._stem_height = None
        self._draw(context, force_traces=True)

    def _on_periodic_publish(self, context):
        self._draw(context, force_traces=False)

    def _on_forced_publish(self, context):
        self._draw(context, force_traces=True)

    # Drawing -----------------------------------------------------------------------------

    def _read(self, port, context) -> np.ndarray:
        value = np.asarray(port.Eval(context), dtype=float)
        if not np.all(np.isfinite(value)):
            raise ValueError(
                f"WalkingMeshcatVisualizer input '{port.get_name()}' is not finite: {value}"
            )
        return value

    def _draw(self, context, force_traces: bool) -> None:
        mc = self._meshcat
        t = context.get_time()
        p_WCoM = self._read(self._com_position_port, context)
        zmp = self._read(self._zmp_port, context)
        for name, port in (("left_foot", self._left_foot_pose_port),
                           ("right_foot", self._right_foot_pose_port)):
            x, y, z, yaw = self._read(port, context)
            # The box's centre is half its thickness above the sole.
            X_WF = _X_W_planar(x, y, z + 0.5 * SOLE_THICKNESS, yaw)
            mc.SetTransform(self.path(name), X_WF, time_in_recording=t)

        mc.SetTransform(self.path("com"), RigidTransform(p_WCoM), time_in_recording=t)
        height = float(p_WCoM[2])
        if self._stem_height is None or abs(height - self._stem_height) > 0.005:
            # A child of com: from the CoM straight down to the ground.
            mc.SetLine(
                self.path("com/stem"),
                np.array([[0.0, 0.0], [0.0, 0.0], [0.0, -height]]),
                2.0,
                COM_RGBA,
            )
            self._stem_height = height
        # Drake's Cylinder has its axis along z (Meshcat's y-axis cylinder is rotated for us):
        # a flat disc, lifted just above the ground so it shows.
        mc.SetTransform(
            self.path("zmp"), RigidTransform([zmp[0], zmp[1], 0.002]), time_in_recording=t
        )
        self._extend_trace(self._com_trace, np.array([p_WCoM[0], p_WCoM[1], 0.001]))
        self._extend_trace(self._zmp_trace, np.array([zmp[0], zmp[1], 0.0015]))
        if force_traces or t - self._last_trace_send >= self._trace_period:
            self._send_traces()
            self._last_trace_send = t

    def _extend_trace(self, trace: list[np.ndarray], point: np.ndarray) -> None:
        if not trace or np.linalg.norm(point - trace[-1]) >= self._trace_spacing:
            trace.append(point)

    def _send_traces(self) -> None:
        for name, trace, rgba in (("com_trace", self._com_trace, COM_RGBA),
                                  ("zmp_trace", self._zmp_trace, ZMP_RGBA)):
            if len(trace) >= 2:
                self._meshcat.SetLine(self.path(name), np.array(trace).T, 2.0, rgba)


def draw_footstep_plan(
    meshcat: Meshcat,
    footsteps: Iterable[tuple[str, float, float, float]],
    foot: FootGeometry,
    prefix: str = "/footsteps",
    alpha: float = 0.35,
) -> list[str]:
    """Draw planned footsteps ``(side, x, y, yaw)`` as translucent sole boxes on the ground.

    Replaces whatever was under ``prefix``. Returns the paths drawn, ``{prefix}/{i:03d}_{side}``
    in the order given. Left footsteps blue, right red.
    """
    prefix = prefix.rstrip("/")
    meshcat.Delete(prefix)
    sole = Box(foot.length, foot.width, 0.5 * SOLE_THICKNESS)
    paths = []
    for i, (side, x, y, yaw) in enumerate(footsteps):
        if side == "left":
            base = LEFT_RGBA
        elif side == "right":
            base = RIGHT_RGBA
        else:
            raise ValueError(f"footstep {i}: side must be 'left' or 'right', got {side!r}")
        path = f"{prefix}/{i:03d}_{side}"
        meshcat.SetObject(path, sole, Rgba(base.r(), base.g(), base.b(), alpha))
        meshcat.SetTransform(path, _X_W_planar(float(x), float(y), 0.25 * SOLE_THICKNESS,
                                               float(yaw)))
        paths.append(path)
    return paths


# The absolute Meshcat paths vbdrake draws under, besides Drake's own ``/drake`` (the
# MeshcatVisualizer's and ContactVisualizer's): the walking overlay, footstep plans, the rough
# terrain's landed footsteps, the reconstructed surface.
VBDRAKE_PATHS = ("/walking", "/footsteps", "/rough", "/reconstruction")


def clear_scene(meshcat: Meshcat) -> None:
    """Delete what an earlier run drew in ``meshcat``: ``/drake`` and :data:`VBDRAKE_PATHS`
    (``Meshcat.Delete()`` alone leaves paths outside ``/drake``, which a replay would show)."""
    meshcat.Delete()
    for path in VBDRAKE_PATHS:
        meshcat.Delete(path)


def save_replay(meshcat: Meshcat, path_html) -> Path:
    """Publish the recorded animation and save the scene with it as one static HTML file."""
    meshcat.PublishRecording()
    path = Path(path_html)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml(), encoding="utf-8")
    return path


# Meshcat's default camera (meshcat's viewer.js): a three.js PerspectiveCamera of 75 degrees
# vertical field of view; its aspect is the browser window's.
MESHCAT_FOV_DEG = 75.0


def frame_walk(
    meshcat: Meshcat,
    path_xy,
    top: float = 1.6,
    *,
    pad: float = 0.3,
    azimuth: float = 0.35,
    elevation: float = 0.3,
    fill: float = 0.8,
    aspect: float = 4.0 / 3.0,
    max_length: float = 5.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Point Meshcat's camera at a walk, so that a replay opens with the robot and its path in
    view (``SetCameraPose``: the static HTML of a recording keeps it).

    ``path_xy``: points (x, y) in world W the walk is expected to pass, the start first and the
    expected end last (at most ``max_length`` m of path along the start-to-end direction is
    framed: a longer walk leaves the view, and the robot stays big enough to see). The box
    framed is the points' extent along that direction and across it, grown by ``pad`` m on
    every side, from the ground to ``top`` m (the robot's height). The camera looks at the
    box's centre from the walk's right, ``azimuth`` rad behind the perpendicular and
    ``elevation`` rad above the horizontal, as close as it can with every corner of the box
    within ``fill`` of the half-width and half-height of the view (a 75 degree vertical field
    of view, the window's width ``aspect`` times its height or wider).

    Returns (p_WC, p_WT): the camera's position and its target.
    """
    pts = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise ValueError(f"frame_walk: path_xy must hold finite (x, y) points, got {path_xy!r}")
    if not (np.isfinite(top) and top > 0.0):
        raise ValueError(f"frame_walk: top must be a positive height, got {top!r}")
    start = pts[0]
    span = pts[-1] - start
    d = span / np.linalg.norm(span) if np.linalg.norm(span) > 0.05 else np.array([1.0, 0.0])
    n = np.array([-d[1], d[0]])  # the walk's left
    s = (pts - start) @ d
    lat = ((pts - start) @ n)[s <= max_length]  # across: the points within the length framed
    s = np.minimum(s, max_length)
    s_lo, s_hi = min(s.min(), 0.0) - pad, max(s.max(), 0.0) + pad
    l_lo, l_hi = min(lat.min(), 0.0) - pad, max(lat.max(), 0.0) + pad
    centre = start + 0.5 * (s_lo + s_hi) * d + 0.5 * (l_lo + l_hi) * n
    target = np.array([centre[0], centre[1], 0.5 * top])

    ce, se = np.cos(elevation), np.sin(elevation)
    d3, n3, z3 = np.array([*d, 0.0]), np.array([*n, 0.0]), np.array([0.0, 0.0, 1.0])
    u = -ce * np.cos(azimuth) * n3 - ce * np.sin(azimuth) * d3 + se * z3  # target -> camera
    forward = -u
    right = np.cross(forward, z3)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_v = fill * np.tan(0.5 * np.radians(MESHCAT_FOV_DEG))
    tan_h = aspect * tan_v
    distance = 0.5
    for a in (s_lo, s_hi):
        for b in (l_lo, l_hi):
            for z in (0.0, top):
                q = start + a * d + b * n
                q = np.array([q[0], q[1], z]) - target
                # In view when |q.right| <= tan_h (D - q.u) and |q.up| <= tan_v (D - q.u).
                distance = max(distance, q @ u + abs(q @ right) / tan_h,
                               q @ u + abs(q @ up) / tan_v)
    camera = target + distance * u
    meshcat.SetCameraPose(camera, target)
    return camera, target
