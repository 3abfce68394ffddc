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
        """Raise ValueError naming the first unphysical value."""
        checks = {
            "com_height": self.com_height,
            "gravity": self.gravity,
            "mass": self.mass,
            "sampling_period": self.sampling_period,
            "single_support": self.single_support,
            "double_support": self.double_support,
            "foot.length": self.foot.length,
            "foot.width": self.foot.width,
        }
        for name, value in checks.items():
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"walking.{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.footstep_velocity_weight) and self.footstep_velocity_weight >= 0):
            raise ValueError(f"walking.footstep_velocity_weight must be a number >= 0, got "
                             f"{self.footstep_velocity_weight!r}")
        if self.horizon < 2:
            raise ValueError(f"walking.horizon must be at least 2, got {self.horizon!r}")
        for name in ("single_support", "double_support", "initial_double_support"):
            self.samples(getattr(self, name))
        if 2 * self.zmp_margin_x >= self.foot.length or 2 * self.zmp_margin_y >= self.foot.width:
            raise ValueError("walking ZMP margins leave no room inside the foot")
        if self.solver not in ("daqp", "clarabel", "osqp"):
            raise ValueError(f"walking.solver must be daqp, clarabel or osqp, got {self.solver!r}")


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
