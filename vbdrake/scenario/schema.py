"""The scenario schema: robot x scene x perception x tasks (x constraints), one YAML file each.

A scenario is loaded with ``pydrake.common.yaml.yaml_load_typed``; the robot, each perception
item, each task and each constraint is a tagged union member (``!Humanoid``, ``!StereoTsdf``,
``!Planner`` ...), as Drake's HardwareStation scenarios tag their model drivers::

    robot: !Humanoid {}
    scene:
      terrain: stairs
      stairs: {count: 3, rise: 0.08, run: 0.35, start: 1.2}
    perception:
      - !StereoTsdf {camera_period: 0.2, heightmap_cell: 0.01}
    tasks:
      - !Velocity {commands: [{t: 0, v: [0.2, 0, 0]}, {t: 15, v: [0, 0, 0]}]}
    constraints:
      - !Footholds {edge_margin: 0.015, sample_spacing: 0.01}

:func:`vbdrake.scenario.build.build` turns one into a Drake diagram: the robot's station
(:mod:`vbdrake.stations`) in its scene, the perception chain on its cameras, the pattern
generator with a piece per task and constraint, the loggers.
"""


import dataclasses as dc
import math
import typing

from vbdrake import validation as check
from vbdrake.locomotion.footholds import FootholdParameters
from vbdrake.mission.config import MissionTarget, Pillar
from vbdrake.mission.localizer import LocalizerConfig
from vbdrake.mission.supervisor import MissionConfig
from vbdrake.parameters import CameraParameters, WalkingParameters
from vbdrake.planning.config import Obstacle, PlannerConfig
from vbdrake.perception.config import ReconstructionConfig, SceneObject, StairsConfig
from vbdrake.servo.config import PosterConfig
from vbdrake.servo.config import ServoConfig


# ----------------------------------------------------------------------------------------
# The robot
# ----------------------------------------------------------------------------------------
@dc.dataclass
class Reduced:
    """The cart-table robot (``CartTablePlant``) with, when perception asks for them, cameras on
    a head frame that follows its CoM and trunk yaw."""

    closed_loop: bool = True  # the generator reads the measured CoM (False: its own plan)
    # The head camera (the one camera model: intrinsics, the stereo baseline, pitch and mount on
    # the head frame, for the servo's camera and the stereo pair alike).
    camera: CameraParameters = dc.field(default_factory=CameraParameters)
    # Fell: CoM farther than this from the support feet (the reduced model has no ground).
    fall_distance: float = 0.6


@dc.dataclass
class Humanoid:
    """The MultibodyPlant humanoid held by the whole-body controller."""

    plant_time_step: float = 0.001  # s, MultibodyPlant discrete step (SAP)
    # The head cameras' intrinsics (the one camera model); where they sit, their baseline and
    # pitch are the model's camera frames (made from the same model's defaults).
    camera: CameraParameters = dc.field(default_factory=CameraParameters)
    controller_period: float = 0.001  # s, whole-body QP rate (1 ms or 2 ms)
    # The neck tilts the head down (deg) so that the stereo pair sees the ground from about
    # 0.3 m ahead of the feet (the cameras' own 32 deg pitch alone starts the view 1 m ahead).
    neck_tilt_deg: float = 0.0
    # The run stops as fallen once the estimated CoM is farther than this from the feet
    # (metrics.json's ``fell`` also counts the pelvis below 0.5 m or a contact off the soles).
    fall_distance: float = 0.6


Robot = typing.Union[Reduced, Humanoid]


# ----------------------------------------------------------------------------------------
# The scene
# ----------------------------------------------------------------------------------------
TERRAINS = ("flat", "floor-objects", "stairs")


@dc.dataclass
class Scene:
    """What the robot walks in and looks at.

    ``terrain``: ``flat`` (the bare ground), ``floor-objects`` (a textured floor with the
    ``objects``: books, boxes, boards) or ``stairs`` (the floor, the ``stairs`` and the
    ``objects``). ``posters``: marker posters (the servo's target is the first). ``occlusions``:
    [[t0, t1]] intervals a panel hides the first poster. ``obstacles``: discs the planner keeps
    away from (the thesis's global planner; not drawn)."""

    terrain: str = "flat"
    objects: list[SceneObject] = dc.field(default_factory=list)
    stairs: StairsConfig = dc.field(default_factory=StairsConfig)
    posters: list[PosterConfig] = dc.field(default_factory=list)
    occlusions: list[list[float]] = dc.field(default_factory=list)
    obstacles: list[Obstacle] = dc.field(default_factory=list)


# ----------------------------------------------------------------------------------------
# Perception
# ----------------------------------------------------------------------------------------
@dc.dataclass
class MarkerFeatures:
    """The head camera and the marker detector: the first poster's corners as normalized image
    features (thesis ch. 4), every ``camera_period``."""

    camera_period: float = 0.1  # s, rendering and detection rate (the MPC's)

    def validate(self) -> None:
        check.number("camera_period", self.camera_period, 0.01, 10.0, unit="s")


@dc.dataclass
class StereoTsdf(ReconstructionConfig):
    """The stereo pair, disparity, the TSDF (ICP on the kinematic odometry) and the height map
    (thesis ch. 6). ``evaluate``: the reconstruction's own metrics and files (surface error,
    completeness, ATE, ``surface.ply``; the ``reconstruct-*`` scenarios)."""

    evaluate: bool = False
    # The map's extent ahead of the initial CoM (m) and to each side.
    map_length: float = 4.0
    map_half_width: float = 1.0

    def validate(self) -> None:
        super().validate()
        check.boolean("evaluate", self.evaluate)
        check.positive("map_length", self.map_length, 100.0, unit="m")
        check.positive("map_half_width", self.map_half_width, 20.0, unit="m")


Perception = typing.Union[MarkerFeatures, StereoTsdf]


# ----------------------------------------------------------------------------------------
# Tasks
# ----------------------------------------------------------------------------------------
@dc.dataclass
class VelocityCommand:
    """From time ``t`` on, the reference velocity is ``v`` = (vx, vy, yaw rate), robot frame."""

    t: float = 0.0
    v: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dc.dataclass
class Velocity:
    """Track a reference velocity (eq. 3.14): ``reference_velocity`` until ``stop_time`` (then
    zero), or the piecewise-constant ``commands``."""

    reference_velocity: list[float] = dc.field(default_factory=lambda: [0.2, 0.0, 0.0])
    stop_time: float = math.inf
    commands: list[VelocityCommand] = dc.field(default_factory=list)

    def validate(self) -> None:
        for label, vel in [("reference_velocity", self.reference_velocity)] + [
                (f"commands[{i}].v", c.v) for i, c in enumerate(self.commands)]:
            check.numbers(label, vel, 3, -MAX_VELOCITY, MAX_VELOCITY,
                          what="vx, vy in m/s, yaw rate in rad/s")
        check.number("stop_time", self.stop_time, 0.0, check.MAX_DURATION, lo_open=True,
                     unit="s", inf_ok=True)
        check.length("commands", self.commands, MAX_COMMANDS)
        times = {}
        for i, c in enumerate(self.commands):
            check.number(f"commands[{i}].t", c.t, 0.0, check.MAX_DURATION, unit="s")
            if c.t in times:
                raise ValueError(f"commands[{times[c.t]}] and commands[{i}] both start at "
                                 f"t = {c.t!r}")
            times[c.t] = i


MAX_VELOCITY = 10.0  # m/s, rad/s: a reference velocity's components
MAX_COMMANDS = 10_000


# The walking envelope a driven robot is held in (vbdrake drive): (min, max) of the reference
# velocity's vx (m/s), vy (m/s) and yaw rate (rad/s), robot frame.
DRIVE_ENVELOPE = {"vx": (-0.15, 0.3), "vy": (-0.1, 0.1), "yaw_rate": (-0.3, 0.3)}


@dc.dataclass
class Drive:
    """Track the reference velocity the user sets live (``vbdrake drive``, :mod:`vbdrake.drive`):
    the velocity task with its source, the ``commands``, replaced by Meshcat sliders (vx, vy,
    yaw rate) read every ``period`` s. Each slider spans its range (min, max), within
    :data:`DRIVE_ENVELOPE`; zero on every slider is a stop (in double support)."""

    vx: list[float] = dc.field(default_factory=lambda: list(DRIVE_ENVELOPE["vx"]))
    vy: list[float] = dc.field(default_factory=lambda: list(DRIVE_ENVELOPE["vy"]))
    yaw_rate: list[float] = dc.field(default_factory=lambda: list(DRIVE_ENVELOPE["yaw_rate"]))
    period: float = 0.05  # s, how often the sliders are read

    def validate(self) -> None:
        for name, (lo, hi) in DRIVE_ENVELOPE.items():
            unit = "rad/s" if name == "yaw_rate" else "m/s"
            r = check.numbers(name, getattr(self, name), 2, lo, hi, unit=unit,
                              what="the slider's min, max, within the walking envelope")
            if not r[0] <= 0.0 <= r[1]:
                raise ValueError(f"{name} must be (min, max) with min <= 0 <= max (zero is the "
                                 f"stop), in {check.interval(lo, hi)} {unit}, got {r!r}")
        check.number("period", self.period, 0.005, 1.0, unit="s")


@dc.dataclass
class Planner(PlannerConfig):
    """Walk the vector field of the shortest paths that keep the landmark in view (ch. 5)."""


@dc.dataclass
class Servo(ServoConfig):
    """Visual servoing to where the desired features were seen (ch. 4): coupled (in the MPC),
    decoupled (Dune et al.) or both compared."""




# ----------------------------------------------------------------------------------------
# Constraints
# ----------------------------------------------------------------------------------------
@dc.dataclass
class Footholds(FootholdParameters):
    """The footholds of the reconstructed height map (ch. 6.1): no sole across an edge or on
    unknown ground, landing heights and swing apexes from the map."""

    # The ground the robot is placed on, (x0, x1, y0, y1) in its initial frame: taken as known
    # at the soles' height where the map has nothing (the cameras never see it).
    known_start: list[float] = dc.field(default_factory=lambda: [-0.3, 0.45, -0.4, 0.4])
    # m added to every reconstructed height before the generator reads it: a miscalibrated map.
    map_height_bias: float = 0.0

    def validate(self) -> None:
        FootholdParameters(**{f.name: getattr(self, f.name)
                              for f in dc.fields(FootholdParameters)}).validate()
        big = check.MAX_COORDINATE
        k = check.numbers("known_start", self.known_start, 4, -big, big, unit="m",
                          what="x0, x1, y0, y1")
        if not (k[0] < k[1] and k[2] < k[3]):
            raise ValueError(f"known_start must be (x0, x1, y0, y1) with x0 < x1 and y0 < y1, "
                             f"got {k}")
        check.number("map_height_bias", self.map_height_bias, -0.1, 0.1, lo_open=True,
                     hi_open=True, unit="m")


Constraint = typing.Union[Footholds]


# ----------------------------------------------------------------------------------------
# The mission: every chapter in one task
# ----------------------------------------------------------------------------------------
def _mission_planner() -> PlannerConfig:
    # phi_max: the pillar's marker whole in the image along the default layout's path with the
    # trunk's bearing 0.05 rad off the synthesis' (0.5 rad, the camera's half field of view,
    # lost the marker at the image's edge; the layout check refuses 0.35 there);
    # lost_turn_rate: a lost landmark is looked for; footstep_velocity_weight: the humanoid
    # walks the holonomic correction's lateral reference only with the footsteps' velocity
    # term (without it, 0.1 m/s asked, it stepped in place for 26 s and the plan timed out)
    return PlannerConfig(phi_max=0.3, holonomic=True, landmark_clearance=0.0,
                         lost_turn_rate=0.3, grid_extent=3.0, footstep_velocity_weight=10.0)


def _mission_servo() -> ServoConfig:
    # vs-humanoid's (the humanoid's sway, the lurch of the first steps: see that scenario)
    return ServoConfig(scheme="coupled", vx_max=0.2, vy_max=0.45, damping_weight=0.03,
                       ramp=3.2)


def _mission_stereo() -> StereoTsdf:
    return StereoTsdf(heightmap_cell=0.01, camera_period=0.2)


def _mission_footholds() -> Footholds:
    return Footholds(edge_margin=0.015, sample_spacing=0.01)


@dc.dataclass
class Mission:
    """The whole thesis as one mission (issue 15), on the humanoid, from rendered pixels:
    plan (ch. 5) from the start to ``goal`` keeping the ``landmark`` pillar in view, localized
    from its markers; cross the scene's stairs (ch. 6) from the stereo reconstruction that
    runs the whole mission; servo (ch. 4) to the ``target`` pose in front of its poster. A
    :class:`~vbdrake.mission.supervisor.MissionSupervisor` switches the phases
    (:mod:`vbdrake.mission.task`).

    The layout: the start is the scenario's ``initial_com``/``initial_yaw``, the stairs its
    ``scene.stairs`` (``scene.terrain: stairs``; along +x); ``goal`` (x, y) the planner's
    goal region (empty: on the stairs' axis, ``approach`` m before the first riser); the
    landmark (:class:`~vbdrake.mission.config.Pillar`) and the target
    (:class:`~vbdrake.mission.config.MissionTarget`) are the mission's own.

    The blocks of the chapters: ``planner`` (how the field is followed; its ``landmark`` and
    ``goal`` are the mission's), ``localizer``, ``supervisor`` (timeouts, ramps, the terrain
    phase's speed; its piece lists are the mission's), ``servo`` (coupled; its ``goal`` is
    the target pose), ``stereo`` (the stereo head and TSDF; the map's box is the layout's) and
    ``footholds``. ``marker_period`` (s): the marker detection's rate (landmark and target,
    one image; at the stereo's ``camera_period`` the two read the left camera's one render;
    the localizer runs at the MPC's rate between images); ``marker_refinement``: its
    corners' (:func:`~vbdrake.servo.features.detect_markers`: ``subpix`` is 4 times faster
    than ``apriltag`` on the textured floor, its corners 0.6 px off where ``apriltag``'s are
    0.1 px, the localization's median error still 2 cm)."""

    landmark: Pillar = dc.field(default_factory=Pillar)
    goal: list[float] = dc.field(default_factory=list)
    approach: float = 1.2
    target: MissionTarget = dc.field(default_factory=MissionTarget)
    marker_period: float = 0.2  # s: the stereo's (the left camera's renders are shared)
    marker_refinement: str = "subpix"
    planner: PlannerConfig = dc.field(default_factory=_mission_planner)
    localizer: LocalizerConfig = dc.field(default_factory=LocalizerConfig)
    supervisor: MissionConfig = dc.field(default_factory=MissionConfig)
    servo: ServoConfig = dc.field(default_factory=_mission_servo)
    stereo: StereoTsdf = dc.field(default_factory=_mission_stereo)
    footholds: Footholds = dc.field(default_factory=_mission_footholds)

    def validate(self) -> None:
        self.landmark.validate()
        self.target.validate()
        if self.goal and (len(self.goal) != 2 or not all(math.isfinite(x) for x in self.goal)):
            raise ValueError(f"goal must be empty or (x, y), got {self.goal!r}")
        for name in ("approach", "marker_period"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        from vbdrake.servo.features import CORNER_REFINEMENTS

        if self.marker_refinement not in CORNER_REFINEMENTS:
            raise ValueError(f"marker_refinement must be one of {', '.join(CORNER_REFINEMENTS)}, "
                             f"got {self.marker_refinement!r}")
        self.localizer.validate()
        self.supervisor.validate()
        self.stereo.validate()
        self.footholds.validate()
        if self.servo.scheme != "coupled":
            raise ValueError(f"servo.scheme: the mission's servo is coupled (the humanoid's), "
                             f"got {self.servo.scheme!r}")


Task = typing.Union[Velocity, Planner, Servo, Drive, Mission]


# ----------------------------------------------------------------------------------------
# The scenario
# ----------------------------------------------------------------------------------------
@dc.dataclass
class Push:
    """A force on the CoM (reduced) or the pelvis (humanoid), ``force`` = (fx, fy) in N
    (world), from ``t`` for ``duration`` s."""

    t: float = 5.0
    duration: float = 0.1
    force: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])


@dc.dataclass
class Scenario:
    name: str = ""
    description: str = ""
    duration: float = 12.0  # simulated seconds
    control_period: float = 0.005  # logging rate (and the cart-table plant's step), s
    seed: int = 0
    initial_com: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    initial_yaw: float = 0.0
    walking: WalkingParameters = dc.field(default_factory=WalkingParameters)
    robot: Robot = dc.field(default_factory=Reduced)
    scene: Scene = dc.field(default_factory=Scene)
    perception: list[Perception] = dc.field(default_factory=list)
    tasks: list[Task] = dc.field(default_factory=lambda: [Velocity()])
    constraints: list[Constraint] = dc.field(default_factory=list)
    pushes: list[Push] = dc.field(default_factory=list)

    # -- what is in it -------------------------------------------------------------------
    def find(self, kind):
        """The first item of that type among the robot, perception, tasks and constraints,
        or None."""
        for item in [self.robot, *self.perception, *self.tasks, *self.constraints]:
            if isinstance(item, kind):
                return item
        return None

    @property
    def is_humanoid(self) -> bool:
        return isinstance(self.robot, Humanoid)

    @property
    def kind(self) -> str:
        """What the scenario is mainly about (the campaign's default plots, the README's
        table): mission, planner, servo, rough, reconstruct, humanoid or walking."""
        if self.find(Mission) is not None:
            return "mission"
        if self.find(Planner) is not None:
            return "planner"
        if self.find(Servo) is not None:
            return "servo"
        if self.is_humanoid and self.scene.terrain != "flat":
            return "rough"
        stereo = self.find(StereoTsdf)
        if stereo is not None and stereo.evaluate:
            return "reconstruct"
        return "humanoid" if self.is_humanoid else "walking"

    @property
    def fall_distance(self) -> float:
        """The run stops as fallen once the CoM is farther than this from the feet."""
        return self.robot.fall_distance

    def command_schedule(self) -> list:
        """[(t, v)] of the velocity task (sorted, piecewise constant from each t on); zero
        without one."""
        task = self.find(Velocity)
        if task is None:
            import numpy as np

            return [(0.0, np.zeros(3))]
        from vbdrake.scenario.build import command_schedule

        return command_schedule(task)

    def commanded_path(self, dt: float = 0.1):
        """The CoM path (x, y) the command schedule asks for, every ``dt`` s from the initial CoM
        and yaw to ``duration``: each command's (vx, vy) in the robot's frame and its yaw rate,
        integrated. The walk a replay's camera frames (what the robot does may differ: the
        footsteps' lag, a push, a fall; another task may drive the reference)."""
        import numpy as np

        sched = self.command_schedule()
        p = np.array(self.initial_com, float)
        yaw = float(self.initial_yaw)
        path = [p.copy()]
        t = 0.0
        while t < self.duration - 1e-9:
            h = min(dt, self.duration - t)
            v = next(v for ts, v in reversed(sched) if ts <= t + 1e-9)  # sched starts at 0
            c, s_ = math.cos(yaw + 0.5 * h * v[2]), math.sin(yaw + 0.5 * h * v[2])
            p = p + h * np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1]])
            yaw += h * v[2]
            t += h
            path.append(p.copy())
        return np.array(path)

    # -- the chapters' configurations, where the scenario has them (views, not copies) -----
    @property
    def planner(self) -> Planner:
        return self._need(Planner, "a !Planner task")

    @property
    def servo(self) -> Servo:
        return self._need(Servo, "a !Servo task")

    @property
    def reconstruction(self) -> StereoTsdf:
        return self._need(StereoTsdf, "!StereoTsdf perception")

    @property
    def footholds(self) -> Footholds:
        return self._need(Footholds, "a !Footholds constraint")

    def _need(self, kind, what):
        item = self.find(kind)
        if item is None:
            raise ValueError(f"scenario {self.name!r} has no {what}")
        return item
