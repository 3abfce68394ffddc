"""The one place for the robot's and the walking generator's facts.

Every other module (the pattern generator, the reduced plant, the humanoid model, the plots)
reads foot size, CoM height, timing and weights from here, so that a scenario can change them
with ``--set walking.com_height=0.8`` and everything stays consistent.

Defaults are those of the Herdt-style generators for HRP-2 (thesis ch. 3; REFERENCE.md §1).
"""


import dataclasses as dc
import math

import numpy as np

GRAVITY = 9.81  # m/s^2


@dc.dataclass
class FootGeometry:
    """The sole, a rectangle centred on the foot frame's origin (x forward)."""

    length: float = 0.2172  # m (HRP-2)
    width: float = 0.138  # m
    lateral_separation: float = 0.20  # m between the two foot centres when standing

    def corners(self) -> np.ndarray:
        """The sole's corners in the foot frame, counter-clockwise, shape (4, 2)."""
        a, b = 0.5 * self.length, 0.5 * self.width
        return np.array([[a, b], [-a, b], [-a, -b], [a, -b]])


@dc.dataclass
class WalkingParameters:
    """Cart-table model, timing, weights and limits of the Herdt MPC."""

    # Cart-table (LIPM) model.
    com_height: float = 0.814  # c_z, m
    gravity: float = GRAVITY
    mass: float = 58.0  # kg; only the push force -> acceleration conversion uses it

    # MPC sampling and horizon.
    sampling_period: float = 0.1  # T, s
    horizon: int = 16  # N samples (1.6 s preview)

    # Support-phase timing.
    single_support: float = 0.7  # s
    double_support: float = 0.1  # s
    initial_double_support: float = 0.8  # s standing before the first lift-off
    stop_velocity_threshold: float = 1e-3  # |reference| below this is a stop request

    # Foot and margins.
    foot: FootGeometry = dc.field(default_factory=FootGeometry)
    zmp_margin_x: float = 0.04  # m security margin along the foot
    zmp_margin_y: float = 0.04  # m across the foot

    # Objective weights (eq. 3.14): jerk alpha, velocity beta, ZMP centring gamma.
    jerk_weight: float = 1e-5
    velocity_weight: float = 1.0
    zmp_weight: float = 1e-6
    # The velocity the footsteps carry over a stride (FootstepVelocityTerm; 0: off, as in
    # eq. 3.14). Walking sideways needs it: the instantaneous term penalizes the sway.
    footstep_velocity_weight: float = 0.0

    # Orientation QP (Herdt 2010b, eq. 4.17).
    yaw_rate_weight: float = 1.0
    yaw_jerk_weight: float = 1e-5
    foot_yaw_weight: float = 1.0  # landing yaw of a foot tracks the trunk's
    max_trunk_foot_yaw: float = 0.5  # rad, |trunk - support foot| (eq. 4.18; hip yaw)
    max_relative_foot_yaw: float = 0.3  # rad between successive footsteps (eq. 4.19)

    # Swing foot reachability, relative to the support foot, for the RIGHT foot when the
    # LEFT foot supports (mirror y for the other side); a convex polygon, vertices in order.
    reachability_x: list[float] = dc.field(
        default_factory=lambda: [-0.28, -0.2, 0.0, 0.2, 0.28]
    )
    reachability_y: list[float] = dc.field(
        default_factory=lambda: [-0.2, -0.3, -0.4, -0.3, -0.2]
    )

    # Swing foot.
    step_height: float = 0.05  # m apex of the swing foot above the ground
    landing_freeze: float = 0.2  # s before landing after which the target is frozen

    # QP solver: "daqp" (dense active set on the program's matrices), "clarabel" or "osqp"
    # (through Drake's Solve on the MathematicalProgram).
    solver: str = "daqp"

    @property
    def omega(self) -> float:
        """LIPM natural frequency sqrt(g / c_z), 1/s."""
        return math.sqrt(self.gravity / self.com_height)

    @property
    def step_period(self) -> float:
        return self.single_support + self.double_support

    def samples(self, duration: float) -> int:
        """A duration as a whole number of MPC samples (raises if it is not one)."""
        n = round(duration / self.sampling_period)
        if abs(n * self.sampling_period - duration) > 1e-9:
            raise ValueError(
                f"duration {duration} s is not a multiple of the sampling period "
                f"{self.sampling_period} s"
            )
        return n

    def reachability_polygon(self, support_side: str) -> np.ndarray:
        """Reachable swing-foot positions in the support foot frame, shape (5, 2)."""
        poly = np.column_stack([self.reachability_x, self.reachability_y])
        if support_side == "right":  # the left foot swings: mirror
            poly = poly[::-1] * np.array([1.0, -1.0])
        elif support_side != "left":
            raise ValueError(f"support_side must be 'left' or 'right', got {support_side!r}")
        return poly

    def validate(self) -> None:
        """Raise ValueError (one line: the key ``walking.*`` and its allowed range) naming the
        first unphysical value, or one past the budgets of a run (a horizon of at most
        ``MAX_HORIZON`` samples)."""
        from vbdrake import validation as v

        v.number("walking.com_height", self.com_height, 0.1, 3.0, unit="m")
        v.number("walking.gravity", self.gravity, 0.1, 100.0, unit="m/s^2")
        v.number("walking.mass", self.mass, 0.1, 1e4, unit="kg")
        v.number("walking.sampling_period", self.sampling_period, 0.005, 1.0, unit="s")
        v.integer("walking.horizon", self.horizon, 2, MAX_HORIZON, unit="samples")
        v.positive("walking.single_support", self.single_support, 10.0, unit="s")
        v.positive("walking.double_support", self.double_support, 10.0, unit="s")
        v.nonnegative("walking.initial_double_support", self.initial_double_support, 60.0,
                      unit="s")
        for name in ("single_support", "double_support", "initial_double_support"):
            duration = getattr(self, name)
            n = round(duration / self.sampling_period)
            if abs(n * self.sampling_period - duration) > 1e-9 or (duration > 0 and n < 1):
                raise ValueError(f"walking.{name} {duration:g} s must be a whole number of "
                                 f"walking.sampling_period {self.sampling_period:g} s")
        v.nonnegative("walking.stop_velocity_threshold", self.stop_velocity_threshold, 1.0,
                      unit="m/s")
        v.number("walking.foot.length", self.foot.length, 0.01, 1.0, unit="m")
        v.number("walking.foot.width", self.foot.width, 0.01, 1.0, unit="m")
        v.positive("walking.foot.lateral_separation", self.foot.lateral_separation, 2.0,
                   unit="m")
        if not self.foot.lateral_separation > self.foot.width:
            raise ValueError(f"walking.foot.lateral_separation {self.foot.lateral_separation:g} "
                             f"m must exceed walking.foot.width {self.foot.width:g} m (two "
                             f"separate soles)")
        for axis, size in (("x", "length"), ("y", "width")):
            margin, extent = getattr(self, f"zmp_margin_{axis}"), getattr(self.foot, size)
            v.nonnegative(f"walking.zmp_margin_{axis}", margin, 1.0, unit="m")
            if not 2 * margin < extent:
                raise ValueError(f"walking.zmp_margin_{axis} {margin:g} m leaves no room inside "
                                 f"the foot: it must be under half of walking.foot.{size} "
                                 f"{extent:g} m")
        for name in ("jerk_weight", "velocity_weight", "zmp_weight", "footstep_velocity_weight",
                     "yaw_rate_weight", "yaw_jerk_weight", "foot_yaw_weight"):
            v.nonnegative(f"walking.{name}", getattr(self, name), MAX_WEIGHT)
        v.positive("walking.max_trunk_foot_yaw", self.max_trunk_foot_yaw, math.pi, unit="rad")
        v.positive("walking.max_relative_foot_yaw", self.max_relative_foot_yaw, math.pi,
                   unit="rad")
        for name in ("reachability_x", "reachability_y"):
            v.numbers(f"walking.{name}", getattr(self, name), None, -2.0, 2.0, unit="m",
                      what="the polygon's vertices", min_len=3, max_len=32)
        if len(self.reachability_x) != len(self.reachability_y):
            raise ValueError(f"walking.reachability_x and reachability_y must have as many "
                             f"vertices, got {len(self.reachability_x)} and "
                             f"{len(self.reachability_y)}")
        poly = np.column_stack([self.reachability_x, self.reachability_y])
        edges = np.roll(poly, -1, axis=0) - poly
        after = np.roll(edges, -1, axis=0)
        turns = edges[:, 0] * after[:, 1] - edges[:, 1] * after[:, 0]
        area = 0.5 * abs(float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1)
                                      - np.roll(poly[:, 0], -1) * poly[:, 1])))
        if area < 1e-4 or not (np.all(turns >= -1e-12) or np.all(turns <= 1e-12)):
            raise ValueError(f"walking.reachability_x, reachability_y must be the vertices of a "
                             f"convex polygon, in order, of at least 1 cm^2, got x "
                             f"{self.reachability_x}, y {self.reachability_y}")
        v.nonnegative("walking.step_height", self.step_height, 1.0, unit="m")
        v.number("walking.landing_freeze", self.landing_freeze, 0.0, self.single_support,
                 unit="s (at most walking.single_support)")
        v.choice("walking.solver", self.solver, ("daqp", "clarabel", "osqp"))


MAX_HORIZON = 200  # MPC samples (the QPs are dense: their cost grows as N^3)
MAX_WEIGHT = 1e6  # the objective's weights (beyond, the QPs are ill-conditioned)


@dc.dataclass
class CameraParameters:
    """The head camera (thesis ch. 4 and 6): intrinsics and its mount on the trunk.

    Drake's camera convention: +z the optical axis, +x right and +y down in the image. The
    mount is the midpoint of the stereo pair relative to the CoM in the robot (trunk) frame,
    x forward, y left, z up, measured on the humanoid in its standing posture.
    """

    width: int = 640
    height: int = 480
    fov_y: float = math.radians(45.0)
    baseline: float = 0.14  # m between the two optical centres
    pitch: float = math.radians(32.0)  # optical axis below the horizontal
    mount_x: float = 0.093  # m ahead of the CoM
    mount_y: float = 0.0
    mount_z: float = 0.585  # m above the CoM

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels)."""
        return 0.5 * self.height / math.tan(0.5 * self.fov_y)

    def K(self) -> np.ndarray:
        f = self.focal
        return np.array([[f, 0.0, 0.5 * self.width], [0.0, f, 0.5 * self.height], [0.0, 0.0, 1.0]])

    def R_MC(self) -> np.ndarray:
        """The camera's axes (columns) in the trunk frame: looking forward, pitched down."""
        c, s = math.cos(self.pitch), math.sin(self.pitch)
        return np.array([[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]])

    def validate(self) -> None:
        """Raise ValueError (one line: the key ``robot.camera.*`` and its allowed range) for a
        camera that cannot render or is past a run's budgets (the images' pixels); the stereo
        matcher's disparities against the width are judged with the scenario
        (:func:`vbdrake.scenario.load.validate`)."""
        from vbdrake import validation as v

        v.integer("robot.camera.width", self.width, MIN_IMAGE, MAX_IMAGE, unit="px")
        v.integer("robot.camera.height", self.height, MIN_IMAGE, MAX_IMAGE, unit="px")
        v.number("robot.camera.fov_y", self.fov_y, math.radians(10.0), math.radians(120.0),
                 unit="rad (10 to 120 deg)")
        v.positive("robot.camera.baseline", self.baseline, 1.0, unit="m")
        v.number("robot.camera.pitch", self.pitch, 0.0, 0.5 * math.pi,
                 unit="rad (below the horizontal)")
        v.number("robot.camera.mount_x", self.mount_x, -1.0, 1.0, unit="m (ahead of the CoM)")
        v.number("robot.camera.mount_y", self.mount_y, -1.0, 1.0, unit="m")
        v.number("robot.camera.mount_z", self.mount_z, -1.0, 2.0, unit="m (above the CoM)")


MIN_IMAGE, MAX_IMAGE = 32, 2048  # px, each side of the camera's images
