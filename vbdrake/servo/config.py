"""Scenario configuration of the visual servoing experiments (thesis ch. 4): no Drake, no
OpenCV."""

import dataclasses as dc
import math

import numpy as np


@dc.dataclass
class ServoConfig:
    scheme: str = "coupled"  # coupled (features in the MPC) | decoupled (Dune et al.) | compare
    goal: list[float] = dc.field(default_factory=lambda: [2.0, 1.0, 0.0])  # x, y, yaw: s* seen from here
    visual_weight: float = 0.1  # beta of the visual term (eq. 4.17)
    # A velocity term towards zero while servoing. Eq. 4.17 has none, and straight ahead
    # (vs-compare) none is needed; towards a goal to the side (vs-coupled) the visual term alone
    # pulls the CoM sideways at every sample, also during the step that must first sway it the
    # other way, and the QP goes infeasible in the first steps (the robot falls). 0.04: the
    # least of 0, 0.02, 0.04 with which vs-coupled converges (0.02: falls at 4.8 s). Its price:
    # the robot approaches the goal as a first-order lag, and near it walks in place a few cm
    # short (vs-compare: 23 steps instead of 14, so it sets 0; vs-rotation sets 0.02).
    damping_weight: float = 0.04
    standing_damping: float = 0.1  # velocity term with the visual one in the final double support
    # The stop once converged (VisualServoPiece): the last two footsteps placed by the
    # error of the final stance, a terminal cost stop_gain times the horizon's weight; then,
    # standing, the ZMP held standing_margin (m) further inside the support polygon than the
    # walking margins while the visual term leans the CoM within the stance; the servo walks
    # again only if the error, at rest, is above restart_error (default 2 x converged_error).
    stop_gain: float = 10.0
    standing_margin: float = 0.025
    restart_error: float | None = None
    ramp: float = 1.6  # s over which the visual weight rises from zero
    # Walking speed limits. Forward, both schemes: 0.3 m/s mean over a step (0.24 m per 0.8 s
    # step, under the 0.28 m reach), the coupled MPC's MeanVelocityLimit and the clip of the
    # decoupled reference. Sideways the mean is bounded by the reach (the feet 0.2-0.4 m apart:
    # 0.2 m per two steps, 0.125 m/s); the coupled MPC bounds the instantaneous lateral
    # velocity (the sway peaks at about 0.25 m/s) by vy_max, the decoupled reference is
    # clipped to the mean vy_mean_max.
    vx_max: float = 0.3  # m/s, forward mean (trunk frame)
    # m/s, lateral, instantaneous (coupled); .inf: no such bound. Soft: a tick infeasible with
    # it (and the ZMP) is solved once more without it (ComVelocityLimit, HerdtMpc's relax_soft).
    vy_max: float = 0.35
    vy_mean_max: float = 0.15  # m/s, lateral mean (the decoupled reference)
    wz_max: float = 0.3  # rad/s, the decoupled reference's yaw rate
    # ZMP constraint tightening (m, TightenedZmpSupportConstraint): from the second sample on
    # the soles shrunk by this much, the tightening dropped for a tick that is infeasible
    # with it. 0: the plain soles. vs-coupled-beta needs it (a plan on the edge of the soles at
    # every sample that the next tick cannot follow); 0.008 was not enough there,
    # 0.01-0.02 all converged in 15 steps.
    zmp_tightening: float = 0.0
    image_constraints: bool = True  # eq. 4.21: predicted features stay in the image
    converged_error: float = 0.02  # feature-error norm (normalized coordinates) to stop
    # lambda of the decoupled IBVS law (eq. 4.5): the fastest to converge (error below the
    # threshold to the end) of 0.5, 0.75, 1.0, 1.5 on vs-compare (21 steps; 0.5 and 0.75 had not
    # converged after 30 s, 1.5 took 29 steps)
    decoupled_gain: float = 1.0
    # The decoupled scheme's velocity-controlled pattern generator: the weight of the velocity
    # its footsteps carry (FootstepVelocityTerm; 0: eq. 3.14 alone) and of the instantaneous
    # velocity term (None: walking.velocity_weight). Eq. 3.14's instantaneous term cannot
    # track a lateral reference (0.012 m/s of 0.1): it penalizes the sway along it.
    decoupled_footstep_velocity_weight: float = 0.0
    decoupled_velocity_weight: float | None = None
    decoupled_interaction: str = "desired"  # L_e^ of eq. 4.5: desired | current | mean

    def validate(self) -> None:
        """Raise ValueError (one line: the key ``servo.*`` and its allowed range) for a value
        that cannot run."""
        from vbdrake import validation as v

        v.choice("servo.scheme", self.scheme, SCHEMES)
        big = v.MAX_COORDINATE
        v.numbers("servo.goal", self.goal, 3, -big, big, what="x, y in m, yaw in rad")
        v.number("servo.goal[2]", self.goal[2], -2 * math.pi, 2 * math.pi, unit="rad (the yaw)")
        for name in ("visual_weight", "damping_weight", "standing_damping", "stop_gain",
                     "decoupled_footstep_velocity_weight"):
            v.nonnegative(f"servo.{name}", getattr(self, name), MAX_WEIGHT)
        if self.decoupled_velocity_weight is not None:
            v.nonnegative("servo.decoupled_velocity_weight", self.decoupled_velocity_weight,
                          MAX_WEIGHT)
        v.nonnegative("servo.standing_margin", self.standing_margin, 0.1, unit="m")
        v.nonnegative("servo.zmp_tightening", self.zmp_tightening, 0.1, unit="m")
        v.nonnegative("servo.ramp", self.ramp, 1e4, unit="s")
        v.positive("servo.vx_max", self.vx_max, 2.0, unit="m/s")
        v.number("servo.vy_max", self.vy_max, 0.0, 2.0, lo_open=True, unit="m/s", inf_ok=True)
        v.positive("servo.vy_mean_max", self.vy_mean_max, 2.0, unit="m/s")
        v.positive("servo.wz_max", self.wz_max, 10.0, unit="rad/s")
        v.boolean("servo.image_constraints", self.image_constraints)
        v.positive("servo.converged_error", self.converged_error, 10.0)
        if self.restart_error is not None:
            v.positive("servo.restart_error", self.restart_error, 10.0)
        v.positive("servo.decoupled_gain", self.decoupled_gain, 100.0, unit="1/s")
        v.choice("servo.decoupled_interaction", self.decoupled_interaction, INTERACTIONS)


SCHEMES = ("coupled", "decoupled", "compare")
INTERACTIONS = ("desired", "current", "mean")
MAX_WEIGHT = 1e6  # the objective's weights (as walking's)


@dc.dataclass
class PosterConfig:
    """A square poster carrying one ArUco marker, standing vertical and facing ``yaw``."""

    center: list[float] = dc.field(default_factory=lambda: [4.0, 0.5, 0.3])  # m, world
    yaw: float = math.pi  # the poster's normal points along yaw (pi: facing -x)
    size: float = 0.30  # m, poster side
    marker_fraction: float = 0.75  # marker side / poster side (the rest: white border)
    marker_id: int = 0
    thickness: float = 0.01  # m: a board, the marker printed on both faces

    @property
    def marker_size(self) -> float:
        return self.size * self.marker_fraction

    def marker_corners_W(self) -> np.ndarray:
        """The marker's corners in the world (4, 3) in the detector's order as seen from the
        front: top-left, top-right, bottom-right, bottom-left. They lie on the front face,
        ``thickness / 2`` in front of ``center`` (on the centre plane they project up to
        0.4 px off at 2-4 m)."""
        n = np.array([math.cos(self.yaw), math.sin(self.yaw), 0.0])  # outward normal
        right = np.cross([0.0, 0.0, 1.0], n)  # the viewer's right, facing the poster (up x n)
        up = np.array([0.0, 0.0, 1.0])
        h = 0.5 * self.marker_size
        c = np.asarray(self.center, float) + 0.5 * self.thickness * n
        return np.array([c - h * right + h * up, c + h * right + h * up,
                         c + h * right - h * up, c - h * right - h * up])
