"""One ``build(scenario)``: the robot's station in its scene, the perception chain on its
cameras, the pattern generator with a piece per task and constraint, sources, loggers, Meshcat.

Each item of the scenario (:mod:`vbdrake.scenario.schema`) is turned into a *component*
(:class:`Component`): the object that knows which cameras the item needs, which pieces it
gives the generator, which systems it adds and how it wires them, and which columns,
metrics and files it adds to the run. The components of the chapters live with their chapters
(:mod:`vbdrake.planning.task`, :mod:`vbdrake.servo.task`, :mod:`vbdrake.perception.task`);
:data:`COMPONENTS` maps each schema type to its component.

The build, in order: every component's cameras; the station (:func:`vbdrake.stations.
MakeReducedStation` or :func:`~vbdrake.stations.MakeHumanoidStation`) with the scene; the
generator with every component's pieces; the sources (the reference velocity, unless a
task drives it; the pushes) and the station's loop; every component's systems
(:meth:`Component.add`); the loggers; Meshcat.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from vbdrake.scenario.schema import Humanoid, Scenario, Velocity
from vbdrake.values import log_output


class Component:
    """What a scenario item adds to the diagram (see the module doc). Every hook is optional.

    ``drives_reference``: the component drives the generator's ``reference_velocity`` input
    (the velocity task's commands, the planner's start/stop, the decoupled servo's IBVS law);
    at most one component may."""

    drives_reference = False

    def __init__(self, config, scenario: Scenario):
        self.config = config
        self.scenario = scenario

    def cameras(self, asm) -> list:
        """CameraMounts the station must carry."""
        return []

    def walking_parameters(self, params):
        """The generator's walking parameters (a task may change them)."""
        return params

    def pieces(self, asm) -> list:
        """Pieces of the generator."""
        return []

    def exclusive(self, asm) -> list:
        """Groups of this component's piece names never active together (a mission's
        phases: they may share the velocity and yaw-target slots; the generator's
        ``exclusive``)."""
        return []

    def add_geometry(self, plant, scene_graph) -> None:
        """Register this component's own scene geometry (the humanoid's station calls it
        before the plant is finalized: collision geometry on ``plant``, what the cameras see
        on ``scene_graph``)."""

    def add(self, asm) -> None:
        """Add and wire this component's systems (the station and the generator exist)."""

    def columns(self, asm, context) -> dict:
        """Columns of trajectory.csv (arrays as long as the logs)."""
        return {}

    def metrics(self, asm, table, context) -> dict:
        """Entries of metrics.json."""
        return {}

    def outputs(self, asm, out, table, context) -> None:
        """Files written into the run folder."""

    def view_path(self, asm):
        """Points (x, y) the walk is expected to pass, start first, for the replay's camera,
        when this component drives the walk (None: the scenario's commanded path)."""
        return None

    def run(self, out, run_scenario, **kw):
        """A component that runs several diagrams (a comparison: ``run_scenario(scenario,
        out_dir, **kw)`` each, the runner's) returns their merged metrics; None: the ordinary
        run."""
        return None


@dc.dataclass
class Assembly:
    """The diagram under construction, and after ``Build()`` the built one: what the runner,
    the metrics and the components read."""

    scenario: Scenario
    builder: DiagramBuilder | None
    meshcat: object
    components: list
    station: object = None  # vbdrake.stations.Station
    station_system: object = None  # the station's diagram in this diagram
    generator: object = None
    reference: object = None  # the system driving the generator's reference_velocity
    reference_output: object = None  # its output port, when not its only one
    push: object = None
    systems: dict = dc.field(default_factory=dict)
    loggers: dict = dc.field(default_factory=dict)
    diagram: object = None

    @property
    def humanoid(self) -> bool:
        return isinstance(self.scenario.robot, Humanoid)

    def reference_port(self):
        """The output port that drives the generator's ``reference_velocity``."""
        return self.reference_output or self.reference.get_output_port()

    def port(self, name: str):
        """An output port of the station."""
        return self.station_system.GetOutputPort(name)

    def log(self, name: str, port, period: float | None = None):
        """Log ``port``: at the control rate as ``loggers[name]`` (a column source of
        trajectory.csv, as long as the other logs), at another ``period`` as
        ``systems[name + "_log"]``. A typed port is logged as its named vector
        (:func:`vbdrake.values.log_output`)."""
        dt = self.scenario.control_period
        logger = log_output(port, self.builder, period or dt, name)
        if period is None or abs(period - dt) < 1e-12:
            self.loggers[name] = logger
        else:
            self.systems[f"{name}_log"] = logger
        return logger


def component_of(item, scenario):
    from vbdrake.scenario import components

    for kind, cls in components.registry().items():
        if isinstance(item, kind):
            return cls(item, scenario)
    raise ValueError(f"no component for {type(item).__name__}")


def build(scenario: Scenario, meshcat=None):
    """The scenario's diagram as a :class:`~vbdrake.scenarios.BuiltDiagram` (the runner's
    view of an :class:`Assembly`)."""
    asm = assemble(scenario, meshcat)
    comps = asm.components

    def columns(context):
        out = {}
        for c in comps:
            out.update(c.columns(asm, context))
        return out

    def metrics(table, context):
        out = {}
        for c in comps:
            out.update(c.metrics(asm, table, context))
        return out

    def after_run(out_dir, table, context):
        for c in comps:
            c.outputs(asm, out_dir, table, context)

    robot = comps[0]
    view = next((p for p in (c.view_path(asm) for c in comps) if p is not None), None)
    return BuiltDiagram(
        asm.diagram, asm.generator, asm.station_system, asm.loggers, extra_columns=columns,
        extra_metrics=metrics, after_run=after_run,
        initialize=lambda root_context: robot.initialize(asm, root_context),
        systems=asm.systems, assembly=asm, view_path=view,
        # metrics.json's reference_velocity is the velocity task's (zero without a driver), null
        # when another component (the decoupled servo, the planner) drives the generator
        reference_connected=not any(c.drives_reference and not isinstance(c.config, Velocity)
                                    for c in comps))


def components_of(scenario: Scenario) -> list:
    """The scenario's components: the robot's, then perception's, the tasks', the
    constraints'."""
    items = [scenario.robot, *scenario.perception, *scenario.tasks, *scenario.constraints]
    return [component_of(item, scenario) for item in items]


def assemble(scenario: Scenario, meshcat=None) -> Assembly:
    """The scenario's diagram, built, with its components (see the module doc)."""
    from vbdrake.locomotion.systems import WalkingPatternGenerator

    comps = components_of(scenario)
    drivers = [c for c in comps if c.drives_reference]
    if len(drivers) > 1:
        names = ", ".join(type(c.config).__name__ for c in drivers)
        raise ValueError(f"scenario {scenario.name!r}: {names} all drive the reference velocity; "
                         f"give the scenario one of them")
    asm = Assembly(scenario, DiagramBuilder(), meshcat, comps)
    robot = comps[0]
    cameras = [m for c in comps for m in c.cameras(asm)]
    names = [m.name for m in cameras]
    if len(set(names)) != len(names):
        raise ValueError(f"scenario {scenario.name!r}: two cameras named alike ({names})")
    asm.station = robot.make_station(asm, cameras)
    asm.station_system = asm.builder.AddNamedSystem("station", asm.station.diagram)

    params = scenario.walking
    for c in comps:
        params = c.walking_parameters(params)
    pieces = [p for c in comps for p in c.pieces(asm)]
    exclusive = [tuple(g) for c in comps for g in c.exclusive(asm)]
    asm.generator = asm.builder.AddNamedSystem("pattern_generator", WalkingPatternGenerator(
        params, pieces=pieces or None, exclusive=exclusive, initial_com_xy=scenario.initial_com,
        initial_yaw=scenario.initial_yaw,
        closed_loop=getattr(scenario.robot, "closed_loop", True)))
    robot.connect(asm)
    for c in comps[1:]:
        c.add(asm)
    if not drivers:  # a coupled visual servo walks on its visual term: a zero reference
        asm.reference = asm.builder.AddNamedSystem("reference_velocity",
                                                   zoh_source([0.0], [np.zeros(3)]))
        asm.builder.Connect(asm.reference.get_output_port(),
                            asm.generator.get_reference_velocity_input_port())
    robot.add_loggers(asm)
    if meshcat is not None:
        robot.add_meshcat(asm)
        for c in comps[1:]:
            if hasattr(c, "add_meshcat"):
                c.add_meshcat(asm)
    asm.diagram = asm.builder.Build()
    asm.diagram.set_name(f"vbdrake_{scenario.name or 'scenario'}")
    asm.builder = None
    return asm


@dc.dataclass
class BuiltDiagram:
    """A scenario's diagram and what the runner needs from it (made by
    :func:`vbdrake.scenario.build.build`, which keeps the whole :class:`~vbdrake.scenario.build.
    Assembly` in ``assembly``).

    ``loggers`` must hold the standard ones of :func:`standard_loggers` (com, zmp,
    com_ref, yaw, phase, left, right, ref, push); the hooks add the components' outputs:
    ``extra_columns(context) -> {column: array}`` (same length as the logs),
    ``extra_metrics(table, context) -> dict`` and ``after_run(out_dir, table, context)``
    (extra files and plots).
    """

    diagram: object
    generator: object  # the WalkingPatternGenerator
    plant: object  # has a ``com_state`` output port (the station)
    loggers: dict
    extra_columns: object = None
    extra_metrics: object = None
    after_run: object = None
    initialize: object = None  # initialize(root_context): set the initial state
    systems: dict = dc.field(default_factory=dict)
    # whether the scenario's reference_velocity source drives the generator (metrics.json's
    # reference_velocity is null when another system -- a servo, the planner -- does)
    reference_connected: bool = True
    assembly: object = None
    # points (x, y) the walk is expected to pass, start first, for the replay's camera
    # (viz.meshcat_walking.frame_walk); None: the scenario's commanded_path()
    view_path: object = None


def zoh_source(times, values):
    """A TrajectorySource holding ``values[i]`` from ``times[i]`` on."""
    times = list(times)
    values = [np.asarray(v, float) for v in values]
    if len(times) == 1:
        times = [times[0], times[0] + 1.0]
        values = [values[0], values[0]]
    else:
        times = times + [times[-1] + 1.0]
        values = values + [values[-1]]
    traj = PiecewisePolynomial.ZeroOrderHold(times, np.column_stack(values))
    return TrajectorySource(traj)


def push_schedule(scenario: Scenario):
    times, forces = [0.0], [np.zeros(2)]
    for p in sorted(scenario.pushes, key=lambda p: p.t):
        times += [p.t, p.t + p.duration]
        forces += [np.array(p.force, float), np.zeros(2)]
    # Merge duplicate times (a push at t = 0).
    out_t, out_f = [], []
    for t, f in zip(times, forces):
        if out_t and abs(t - out_t[-1]) < 1e-12:
            out_f[-1] = f
        else:
            out_t.append(t); out_f.append(f)
    return out_t, out_f


def standard_loggers(builder, dt: float, com_port, zmp_port, gen, ref_port, push_port,
                     **more) -> dict:
    """The loggers :func:`vbdrake.scenarios.trajectory_table` reads (every scenario has them),
    plus ``more`` (name -> output port), all at the control rate
    (:func:`vbdrake.values.log_output`: typed ports are logged as their named vectors)."""
    ports = {"com": com_port, "zmp": zmp_port, "com_ref": gen.GetOutputPort("com_reference"),
             "yaw": gen.GetOutputPort("trunk_yaw"), "phase": gen.GetOutputPort("support_phase"),
             "left": gen.GetOutputPort("left_foot_pose"),
             "right": gen.GetOutputPort("right_foot_pose"), "ref": ref_port, "push": push_port,
             **more}
    return {name: log_output(port, builder, dt, name) for name, port in ports.items()}


# ----------------------------------------------------------------------------------------
# Running and writing results
# ----------------------------------------------------------------------------------------
def mean_velocity(table, t0: float, t1: float) -> list[float]:
    t = table["t"]
    sel = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    if not np.any(sel):
        return [math.nan] * 3
    yaw = table["yaw"][sel]
    vx, vy = table["comd_x"][sel], table["comd_y"][sel]
    c, s = np.cos(yaw), np.sin(yaw)
    yaw_all = np.unwrap(table["yaw"])
    i0, i1 = np.nonzero(sel)[0][[0, -1]]
    wz = (yaw_all[i1] - yaw_all[i0]) / (t[i1] - t[i0]) if i1 > i0 else math.nan
    return [float(np.mean(c * vx + s * vy)), float(np.mean(-s * vx + c * vy)), float(wz)]


STATUSES = ("ok", "failed", "fell", "interrupted", "error")


def worst_status(statuses) -> str:
    """The worst of ``statuses`` in :data:`STATUSES` order (how a run ended, best first) (an unknown one counts as error)."""
    return max((s if s in STATUSES else "error" for s in statuses), key=STATUSES.index,
               default="ok")


def command_schedule(task: Velocity) -> list[tuple[float, np.ndarray]]:
    """[(t, v)] sorted, piecewise constant from each t on."""
    if task.commands:
        sched = [(c.t, np.array(c.v, float)) for c in sorted(task.commands, key=lambda c: c.t)]
        if sched[0][0] > 0:
            sched.insert(0, (0.0, np.zeros(3)))
        return sched
    sched = [(0.0, np.array(task.reference_velocity, float))]
    if math.isfinite(task.stop_time):
        sched.append((task.stop_time, np.zeros(3)))
    return sched
