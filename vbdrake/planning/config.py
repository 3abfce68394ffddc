"""Scenario configuration of the planner experiments (thesis ch. 5).

Plain dataclasses (no Drake import) so that :class:`vbdrake.scenarios.Scenario` can hold them
and ``--set planner.goal=[-3,0]`` reaches them. :meth:`PlannerConfig.validate` raises a
``ValueError`` naming the first bad value.
"""

import dataclasses as dc
import math


@dc.dataclass
class Obstacle:
    """A disk-shaped obstacle on the floor, ``center`` (x, y) in the world frame, ``radius`` m.

    It blocks the robot and hides the landmark: the points whose line of sight to the
    landmark crosses the disk are its *shadow* (Hayet et al. 2012).
    """

    center: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    radius: float = 0.3


# Budgets of one plan: the field's grid (its nodes are solved one by one: 200 x 200 takes a
# few s) and the global planner's roadmap.
MAX_GRID_RESOLUTION = 500
MAX_ROADMAP_NODES = 250_000


@dc.dataclass
class PlannerConfig:
    """Landmark, goal and bearing limit of the visibility-constrained planner, and how the
    pattern generator follows its vector field."""

    landmark: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    goal: list[float] = dc.field(default_factory=lambda: [-3.0, 0.0])
    phi_max: float = 0.5  # rad, the camera's bearing limit
    # rad: the synthesis is computed for phi_max - planning_margin, so that on its spirals
    # (bearing at the limit) the trunk keeps room to turn ahead of the path
    planning_margin: float = 0.05
    # m: the planned path must keep this far from the landmark (the CoM cuts 0.1 m inside it
    # near the in-place rotation; with phi_max 0.35 the path passes 0.13 m from it and the
    # robot walks onto the landmark's point, where the field is singular)
    landmark_clearance: float = 0.2

    # Following the field (thesis §5.2.2): |v_ref| = nominal_speed, tapered linearly to
    # min_speed inside slow_radius of the final goal; arrived (command zero, the generator
    # stops) once the estimated CoM is within goal_tolerance of it.
    nominal_speed: float = 0.2  # m/s
    lateral_speed: float = 0.1  # m/s of the lateral (holonomic) motion, §5.3
    slow_radius: float = 0.3  # m
    min_speed: float = 0.05  # m/s
    # m/s^2: > 0 replaces the linear taper by a constant deceleration to min_speed at the
    # stop (the goal; the in-place rotation, rotation_depth past its locus)
    braking_deceleration: float = 0.0
    max_acceleration: float = 0.15  # m/s^2 of the reference velocity (world)
    goal_tolerance: float = 0.05  # m
    capture_radius: float = 0.15  # m: the final approach goes straight to the goal
    # rad: full speed while |yaw - theta*| <= align_full, none beyond align_stop (v* = 0: the
    # unicycle's in-place rotation), linear in between
    align_full: float = 0.5
    align_stop: float = 1.0
    max_heading_rate: float = 0.1  # rad/s the field's heading may turn at the speed chosen
    turn_gain: float = 1.0  # 1/s: the yaw-rate command turns the trunk towards theta*...
    max_turn_rate: float = 0.4  # rad/s ... at most this fast (plus the field's own rate)
    # rad/s: > 0, while the localization estimate is not valid (localization="estimate": the
    # landmark lost) the robot stops and turns in place towards the landmark where the
    # estimate, moved by the odometry, places it, at most this fast (0: it stops, no turn)
    lost_turn_rate: float = 0.0
    # m: a switch against the synthesis' order (forward, lateral, backward) waits this far
    # past the discontinuity (the CoM sways a few cm across the rotation locus)
    mode_hysteresis: float = 0.2
    mode_dwell: float = 3.0  # s a mode is kept after a switch (anti-chattering)
    rotation_depth: float = 0.08  # m past the locus at which the in-place rotation starts
    subgoal_tolerance: float = 0.25  # m: switch to the next sub-goal q^s within this radius
    field_weight: float = 1.0  # weight of the vector-field term (eq. 5.1), replaces beta
    # weight of the velocity the footsteps carry (FieldFootstepVelocityTerm; 0: eq. 5.1 alone)
    footstep_velocity_weight: float = 0.0
    heading_weight: float = 1.0  # weight of the yaw QP's heading term (§5.2.3)
    heading_lead: float = 1.0  # s: the heading targets look this far ahead along the field
    yaw_rate_weight: float = 0.3  # the yaw QP's damping (yaw rate towards zero)
    max_gradient: float = 4.0  # rad/m, |grad theta*| clipped to this in the linearization
    visibility_margin: float = 0.03  # rad kept inside phi_max by the trunk's visibility limit

    # Localization noise on the position where the field is read (0.2 m, 10 deg in the
    # thesis §5.4), white, one draw per MPC sample, seeded by Scenario.seed.
    noise_position_std: float = 0.0  # m per coordinate
    noise_yaw_std_deg: float = 0.0  # deg

    # Holonomic correction (§5.3): lateral motion facing the landmark within
    # holonomic_band m of the in-place rotation locus.
    holonomic: bool = False
    holonomic_band: float = 0.35  # m

    # Grid of theta*(x, y) (§5.2.2): grid_resolution^2 nodes on a square of half-side
    # grid_extent centred at grid_center (empty: midway between landmark and goal).
    grid_extent: float = 4.5  # m
    grid_resolution: int = 200
    grid_center: list[float] = dc.field(default_factory=list)

    # Global planner (Hayet et al. 2012), used when the scene has obstacles
    # (scene.obstacles, vbdrake.scenario.schema.Scene).
    obstacle_margin: float = 0.35  # m the robot keeps from an obstacle (planning inflation)
    shadow_margin: float = 0.1  # m the line of sight keeps from an obstacle
    roadmap_spacing: float = 0.2  # m between roadmap nodes
    max_subdivision_depth: int = 6

    def validate(self) -> None:
        """Raise ValueError (one line: the key ``planner.*`` and its allowed range) for a value
        that cannot run or is past a run's budgets (the grid's nodes, the roadmap's)."""
        from vbdrake import validation as v

        big = v.MAX_COORDINATE
        for name in ("landmark", "goal"):
            v.numbers(f"planner.{name}", getattr(self, name), 2, -big, big, unit="m",
                      what="x, y")
        if math.hypot(self.goal[0] - self.landmark[0], self.goal[1] - self.landmark[1]) <= 0:
            raise ValueError(f"planner.goal {self.goal} coincides with the landmark")
        v.number("planner.phi_max", self.phi_max, 0.0, 0.5 * math.pi, lo_open=True,
                 hi_open=True, unit="rad")
        speeds = {"nominal_speed": 2.0, "lateral_speed": 2.0, "max_acceleration": 10.0,
                  "max_heading_rate": 10.0, "turn_gain": 100.0, "max_turn_rate": 10.0}
        for name, hi in speeds.items():
            v.positive(f"planner.{name}", getattr(self, name), hi)
        lengths = ("slow_radius", "goal_tolerance", "subgoal_tolerance", "holonomic_band")
        for name in lengths:
            v.positive(f"planner.{name}", getattr(self, name), 100.0, unit="m")
        for name in ("field_weight", "heading_weight"):
            v.positive(f"planner.{name}", getattr(self, name), 1e6)
        v.positive("planner.max_gradient", self.max_gradient, 1e3, unit="rad/m")
        v.positive("planner.grid_extent", self.grid_extent, 100.0, unit="m")
        v.positive("planner.roadmap_spacing", self.roadmap_spacing, 10.0, unit="m")
        nonneg = {"lost_turn_rate": 10.0, "landmark_clearance": 100.0, "capture_radius": 100.0,
                  "min_speed": 2.0,
                  "braking_deceleration": 10.0, "footstep_velocity_weight": 1e6,
                  "mode_dwell": 1e4, "rotation_depth": 100.0, "planning_margin": math.pi,
                  "mode_hysteresis": 100.0, "heading_lead": 100.0, "yaw_rate_weight": 1e6,
                  "visibility_margin": math.pi, "noise_position_std": 10.0,
                  "noise_yaw_std_deg": 180.0, "obstacle_margin": 100.0, "shadow_margin": 100.0}
        for name, hi in nonneg.items():
            v.nonnegative(f"planner.{name}", getattr(self, name), hi)
        for name in ("align_full", "align_stop"):
            v.number(f"planner.{name}", getattr(self, name), 0.0, math.pi, unit="rad")
        if not self.align_full < self.align_stop:
            raise ValueError(f"planner.align_full {self.align_full} and align_stop "
                             f"{self.align_stop} must satisfy 0 <= align_full < align_stop <= pi")
        if self.min_speed > self.nominal_speed:
            raise ValueError(f"planner.min_speed {self.min_speed} exceeds nominal_speed "
                             f"{self.nominal_speed}")
        if self.planning_margin >= self.phi_max:
            raise ValueError(f"planner.planning_margin {self.planning_margin} must be below "
                             f"phi_max {self.phi_max}")
        if self.visibility_margin >= self.phi_max:
            raise ValueError(f"planner.visibility_margin {self.visibility_margin} must be below "
                             f"phi_max {self.phi_max}")
        v.boolean("planner.holonomic", self.holonomic)
        v.integer("planner.grid_resolution", self.grid_resolution, 10, MAX_GRID_RESOLUTION,
                  unit="nodes per side")
        if self.grid_center:
            v.numbers("planner.grid_center", self.grid_center, 2, -big, big, unit="m",
                      what="x, y; or empty: midway between landmark and goal")
        nodes = (2 * self.grid_extent / self.roadmap_spacing + 1) ** 2
        if nodes > MAX_ROADMAP_NODES:
            raise ValueError(f"planner.roadmap_spacing {self.roadmap_spacing:g} m on the grid of "
                             f"half-side planner.grid_extent {self.grid_extent:g} m makes "
                             f"{nodes:.3g} roadmap nodes, more than {MAX_ROADMAP_NODES:.3g}: "
                             f"widen the spacing (at least "
                             f"{2 * self.grid_extent / (math.sqrt(MAX_ROADMAP_NODES) - 1):.3g} m)")
        v.integer("planner.max_subdivision_depth", self.max_subdivision_depth, 0, 12)

    @property
    def phi_plan(self) -> float:
        """The bearing limit of the synthesis the field is built from."""
        return self.phi_max - self.planning_margin

    @property
    def noise_yaw_std(self) -> float:
        """The yaw noise in radians."""
        return math.radians(self.noise_yaw_std_deg)

    def center(self) -> tuple[float, float]:
        if self.grid_center:
            return float(self.grid_center[0]), float(self.grid_center[1])
        return (0.5 * (self.landmark[0] + self.goal[0]), 0.5 * (self.landmark[1] + self.goal[1]))
