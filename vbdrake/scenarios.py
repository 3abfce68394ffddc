"""Scenarios: typed YAML files in ``diagrams/``, the diagram they build, and their run.

A scenario is a :class:`Scenario` dataclass loaded with ``pydrake.common.yaml``; ``--set``
overrides reach any field by its dotted path. :func:`run_scenario` builds the diagram, runs
it in a ``Simulator`` and writes, into one folder: ``metrics.json``, ``trajectory.csv``,
``footsteps.csv``, plots, ``replay.html`` and ``diagram.dot``.
"""

import csv
import dataclasses as dc
import json
import math
import time
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from vbdrake import resources
from vbdrake.control.config import HumanoidConfig
from vbdrake.locomotion.systems import CartTablePlant, WalkingPatternGenerator
from vbdrake.parameters import WalkingParameters
from vbdrake.perception.config import ReconstructionConfig
from vbdrake.planning.config import PlannerConfig
from vbdrake.servo.config import ServoConfig
from vbdrake.terrain.config import RoughTerrainConfig

DIAGRAMS_DIR = resources.diagrams_dir()  # diagrams/ of the installed package or the checkout


@dc.dataclass
class VelocityCommand:
    """From time ``t`` on, the reference velocity is ``v`` = (vx, vy, yaw rate), robot frame."""

    t: float = 0.0
    v: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dc.dataclass
class Push:
    """A force on the CoM, ``force`` = (fx, fy) in N (world), from ``t`` for ``duration`` s."""

    t: float = 5.0
    duration: float = 0.1
    force: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])


# Which module builds each kind of scenario: it defines ``build(scenario, meshcat) ->
# BuiltDiagram``. Experiments add a kind here and a config block to Scenario, never a copy of
# the runner.
KIND_MODULES = {
    "walking": "vbdrake.scenarios",
    "planner": "vbdrake.planning.experiment",
    "humanoid": "vbdrake.control.experiment",
    "reconstruct": "vbdrake.perception.experiment",
    "servo": "vbdrake.servo.experiment",
    "rough": "vbdrake.terrain.experiment",
}


@dc.dataclass
class Scenario:
    name: str = ""
    description: str = ""
    kind: str = "walking"  # a key of KIND_MODULES
    duration: float = 12.0  # simulated seconds
    control_period: float = 0.005  # plant and logging rate, s
    # A constant command until ``stop_time`` (then zero), unless ``commands`` is given.
    reference_velocity: list[float] = dc.field(default_factory=lambda: [0.2, 0.0, 0.0])
    stop_time: float = math.inf
    commands: list[VelocityCommand] = dc.field(default_factory=list)
    pushes: list[Push] = dc.field(default_factory=list)
    walking: WalkingParameters = dc.field(default_factory=WalkingParameters)
    initial_com: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    initial_yaw: float = 0.0
    closed_loop: bool = True
    seed: int = 0
    # Fell: CoM farther than this from the support feet (the reduced model has no ground).
    fall_distance: float = 0.6
    planner: PlannerConfig = dc.field(default_factory=PlannerConfig)
    humanoid: HumanoidConfig = dc.field(default_factory=HumanoidConfig)
    reconstruction: ReconstructionConfig = dc.field(default_factory=ReconstructionConfig)
    servo: ServoConfig = dc.field(default_factory=ServoConfig)
    rough: RoughTerrainConfig = dc.field(default_factory=RoughTerrainConfig)

    def validate(self) -> None:
        if self.kind not in KIND_MODULES:
            raise ValueError(f"kind must be one of {', '.join(KIND_MODULES)}, got {self.kind!r}")
        for name in ("duration", "control_period"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        self.walking.validate()
        ratio = self.walking.sampling_period / self.control_period
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"control_period {self.control_period} must divide walking.sampling_period "
                f"{self.walking.sampling_period}")
        for label, v in [("reference_velocity", self.reference_velocity)] + [
                (f"commands[{i}].v", c.v) for i, c in enumerate(self.commands)]:
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"{label} must be 3 finite numbers (vx, vy, yaw rate), got {v!r}")
        for i, p in enumerate(self.pushes):
            if len(p.force) != 2 or not all(math.isfinite(x) for x in p.force) or p.duration <= 0:
                raise ValueError(f"pushes[{i}] needs a finite force (fx, fy) and a positive "
                                 f"duration, got {p!r}")

    def command_schedule(self) -> list[tuple[float, np.ndarray]]:
        """[(t, v)] sorted, piecewise constant from each t on."""
        if self.commands:
            sched = [(c.t, np.array(c.v, float)) for c in sorted(self.commands, key=lambda c: c.t)]
            if sched[0][0] > 0:
                sched.insert(0, (0.0, np.zeros(3)))
            return sched
        sched = [(0.0, np.array(self.reference_velocity, float))]
        if math.isfinite(self.stop_time):
            sched.append((self.stop_time, np.zeros(3)))
        return sched


# ----------------------------------------------------------------------------------------
# Loading and overrides
# ----------------------------------------------------------------------------------------
def list_scenarios() -> dict[str, str]:
    out = {}
    for path in sorted(DIAGRAMS_DIR.glob("*.yaml")):
        data = yaml_load(filename=str(path))
        out[path.stem] = data.get("description", "")
    return out


def _field_types(schema) -> dict:
    return {f.name: f.type for f in dc.fields(schema)}


def _check_path(schema, dotted: str) -> None:
    """Raise ValueError if ``dotted`` names no field of the scenario schema."""
    node = schema
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        base = part.split("[")[0]
        if not (isinstance(node, type) and dc.is_dataclass(node)):
            raise ValueError(f"unknown scenario key {dotted!r}: {'.'.join(parts[:i])} has no fields")
        types = _field_types(node)
        if base not in types:
            raise ValueError(f"unknown scenario key {dotted!r} (no field {base!r} in "
                             f"{node.__name__}; fields: {', '.join(types)})")
        node = types[base]
        if "[" in part:
            node = getattr(node, "__args__", (None,))[0]


def _set_path(data: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    node = data
    for part in parts[:-1]:
        if "[" in part:
            base, idx = part[:-1].split("[")
            node = node.setdefault(base, [])[int(idx)]
        else:
            node = node.setdefault(part, {})
    last = parts[-1]
    if "[" in last:
        base, idx = last[:-1].split("[")
        node.setdefault(base, [])[int(idx)] = value
    else:
        node[last] = value


def parse_override(text: str):
    """'key.path=value' -> (key.path, value parsed as YAML)."""
    if "=" not in text:
        raise ValueError(f"--set expects KEY=VALUE, got {text!r}")
    key, raw = text.split("=", 1)
    key = key.strip()
    value = yaml_load(data=f"value: {raw}")["value"]
    return key, value


def load_scenario(name_or_path: str, overrides=()) -> Scenario:
    """Load ``diagrams/NAME.yaml`` (or a path) and apply ``KEY=VALUE`` overrides."""
    path = Path(name_or_path)
    if not path.suffix:
        path = DIAGRAMS_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        known = ", ".join(list_scenarios()) or "none"
        raise ValueError(f"unknown scenario {name_or_path!r} (known: {known})")
    data = yaml_load(filename=str(path)) or {}
    for text in overrides:
        key, value = parse_override(text)
        _check_path(Scenario, key)
        _set_path(data, key, value)
        try:  # type-check each override as it comes, so that an error names its key
            yaml_load_typed(schema=Scenario, data=yaml_dump(data))
        except Exception as exc:
            raise ValueError(f"bad value for {key}={value!r}: {str(exc).splitlines()[0]}") from None
    data.setdefault("name", path.stem)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=yaml_dump(data))
    except Exception as exc:  # the YAML reader's message names the field and the value
        raise ValueError(f"scenario {path.stem}: {str(exc).splitlines()[0]}") from None
    scenario.validate()
    return scenario


# ----------------------------------------------------------------------------------------
# The reduced diagram
# ----------------------------------------------------------------------------------------
@dc.dataclass
class BuiltDiagram:
    """A scenario's diagram and what the runner needs from it.

    ``loggers`` must hold the standard ones of :func:`build_reduced_diagram` (com, zmp,
    com_ref, yaw, phase, left, right, ref, push); the hooks add a kind's own outputs:
    ``extra_columns(context) -> {column: array}`` (same length as the logs),
    ``extra_metrics(table, context) -> dict`` and ``after_run(out_dir, table, context)``
    (extra files and plots).
    """

    diagram: object
    generator: WalkingPatternGenerator
    plant: object  # has a ``com_state`` output port
    loggers: dict
    extra_columns: object = None
    extra_metrics: object = None
    after_run: object = None
    initialize: object = None  # initialize(root_context): set the initial state
    systems: dict = dc.field(default_factory=dict)
    # whether the scenario's reference_velocity source drives the generator (metrics.json's
    # reference_velocity is null when another system -- a servo, the planner -- does)
    reference_connected: bool = True


ReducedDiagram = BuiltDiagram  # the reduced diagram's name in the tutorial and older code


def _zoh_source(times, values):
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
    """The loggers :func:`trajectory_table` reads (every kind provides them), plus ``more``
    (name -> output port), all at the control rate."""
    ports = {"com": com_port, "zmp": zmp_port, "com_ref": gen.GetOutputPort("com_reference"),
             "yaw": gen.GetOutputPort("trunk_yaw"), "phase": gen.GetOutputPort("support_phase"),
             "left": gen.GetOutputPort("left_foot_pose"),
             "right": gen.GetOutputPort("right_foot_pose"), "ref": ref_port, "push": push_port,
             **more}
    loggers = {}
    for name, port in ports.items():
        loggers[name] = LogVectorOutput(port, builder, dt)
        loggers[name].set_name(f"log_{name}")
    return loggers


def build(scenario: Scenario, meshcat=None) -> BuiltDiagram:
    """The ``walking`` kind: the reduced diagram."""
    return build_reduced_diagram(scenario, meshcat)


def build_reduced_diagram(scenario: Scenario, meshcat=None, generator=None,
                          customize=None, connect_reference: bool = True) -> BuiltDiagram:
    """Reference velocity and push sources, the generator and the cart-table plant in a loop,
    loggers at the control rate, and the Meshcat visualizer when ``meshcat`` is given.

    ``generator``: a WalkingPatternGenerator (or subclass with extra terms) to use instead of
    the default; ``customize(builder, built)``: called before ``Build()`` to add and connect
    more systems (``built.systems`` holds the sources by name); it may set the hooks of the
    returned :class:`BuiltDiagram`.
    """
    builder = DiagramBuilder()
    params = scenario.walking
    gen = generator or WalkingPatternGenerator(
        params, initial_com_xy=scenario.initial_com, initial_yaw=scenario.initial_yaw,
        closed_loop=scenario.closed_loop)
    builder.AddNamedSystem("pattern_generator", gen)
    plant = builder.AddNamedSystem(
        "cart_table", CartTablePlant(params, scenario.control_period, scenario.initial_com))
    sched = scenario.command_schedule()
    ref = builder.AddNamedSystem("reference_velocity", _zoh_source([t for t, _ in sched],
                                                                   [v for _, v in sched]))
    pt, pf = push_schedule(scenario)
    push = builder.AddNamedSystem("push", _zoh_source(pt, pf))
    if connect_reference:  # else ``customize`` drives the reference (a visual servo)
        builder.Connect(ref.get_output_port(), gen.get_reference_velocity_input_port())
    builder.Connect(plant.GetOutputPort("com_state"), gen.get_com_state_input_port())
    builder.Connect(gen.GetOutputPort("zmp_reference"), plant.get_zmp_input_port())
    builder.Connect(push.get_output_port(), plant.get_external_force_input_port())

    loggers = standard_loggers(builder, scenario.control_period, plant.GetOutputPort("com_state"),
                               plant.GetOutputPort("zmp"), gen, ref.get_output_port(),
                               push.get_output_port())
    built = BuiltDiagram(None, gen, plant, loggers,
                         systems={"reference_velocity": ref, "push": push, "builder": builder},
                         reference_connected=connect_reference)
    if customize is not None:
        customize(builder, built)
    if meshcat is not None:
        from pydrake.systems.primitives import Demultiplexer

        from vbdrake.viz.meshcat_walking import WalkingMeshcatVisualizer

        viz = builder.AddNamedSystem("walking_visualizer",
                                     WalkingMeshcatVisualizer(meshcat, params.foot))
        demux = builder.AddSystem(Demultiplexer([3, 3, 3]))  # the plant's CoM position
        builder.Connect(plant.GetOutputPort("com_state"), demux.get_input_port())
        builder.Connect(demux.get_output_port(0), viz.GetInputPort("com_position"))
        builder.Connect(plant.GetOutputPort("zmp"), viz.GetInputPort("zmp"))
        builder.Connect(gen.GetOutputPort("left_foot_pose"), viz.GetInputPort("left_foot_pose"))
        builder.Connect(gen.GetOutputPort("right_foot_pose"), viz.GetInputPort("right_foot_pose"))
    diagram = builder.Build()
    diagram.set_name(f"vbdrake_{scenario.name or 'scenario'}")
    built.diagram = diagram
    del built.systems["builder"]
    return built


# ----------------------------------------------------------------------------------------
# Running and writing results
# ----------------------------------------------------------------------------------------
TRAJECTORY_COLUMNS = [
    "t", "com_x", "com_y", "com_z", "comd_x", "comd_y", "comdd_x", "comdd_y", "zmp_x", "zmp_y",
    "yaw", "support", "ref_vx", "ref_vy", "ref_wz", "push_x", "push_y", "com_ref_x", "com_ref_y",
    "left_x", "left_y", "left_z", "left_yaw", "right_x", "right_y", "right_z", "right_yaw",
]
SUPPORT_NAMES = {0: "double", 1: "left", 2: "right"}


def trajectory_table(rd: ReducedDiagram, context) -> dict[str, np.ndarray]:
    logs = {k: lg.FindLog(context) for k, lg in rd.loggers.items()}
    t = logs["com"].sample_times()
    d = {k: logs[k].data() for k in logs}
    n = min(v.shape[1] for v in d.values())
    c = d["com"][:, :n]
    table = {
        "t": t[:n], "com_x": c[0], "com_y": c[1], "com_z": c[2], "comd_x": c[3], "comd_y": c[4],
        "comdd_x": c[6], "comdd_y": c[7], "zmp_x": d["zmp"][0, :n], "zmp_y": d["zmp"][1, :n],
        "yaw": d["yaw"][0, :n],
        "support": np.array([SUPPORT_NAMES[int(round(v))] for v in d["phase"][0, :n]]),
        "ref_vx": d["ref"][0, :n], "ref_vy": d["ref"][1, :n], "ref_wz": d["ref"][2, :n],
        "push_x": d["push"][0, :n], "push_y": d["push"][1, :n],
        "com_ref_x": d["com_ref"][0, :n], "com_ref_y": d["com_ref"][1, :n],
    }
    for side in ("left", "right"):
        for i, k in enumerate(("x", "y", "z", "yaw")):
            table[f"{side}_{k}"] = d[side][i, :n]
    return table


def write_csv(path: Path, table: dict, columns) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        cols = [table[c] for c in columns]
        for row in zip(*cols):
            w.writerow([v if isinstance(v, str) else f"{float(v):.9g}" for v in row])


def write_footsteps(path: Path, placed) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["side", "x", "y", "yaw", "t_land", "t_lift"])
        for f in placed:
            w.writerow([f.side, f"{f.x:.6f}", f"{f.y:.6f}", f"{f.yaw:.6f}", f"{f.t_land:.4f}",
                        "" if math.isnan(f.t_lift) else f"{f.t_lift:.4f}"])


def steady_window(scenario: Scenario) -> tuple[float, float]:
    """The steady part of the first constant non-zero command: 2 steps after it starts (and
    after the initial double support) until it changes, cut to whole sway periods (2 steps)."""
    p = scenario.walking
    sched = scenario.command_schedule() + [(scenario.duration, None)]
    for (t0, v), (t1, _) in zip(sched[:-1], sched[1:]):
        if v is not None and np.max(np.abs(v)) > p.stop_velocity_threshold:
            start = t0 + p.initial_double_support + 2 * p.step_period if t0 == 0 else t0 + 2 * p.step_period
            end = min(t1, scenario.duration)
            sway = 2 * p.step_period
            k = math.floor((end - start) / sway + 1e-9)
            if k >= 1:
                return start, start + k * sway
    return math.nan, math.nan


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


def compute_metrics(scenario: Scenario, table, st, wall_s: float, fell: bool,
                    reference_connected: bool = True) -> dict:
    from vbdrake.locomotion.support import trajectory_zmp_margins

    p = scenario.walking
    margins = trajectory_zmp_margins(table, p.foot)
    t0, t1 = steady_window(scenario)
    solve = np.array(st.solve_ms) if st.solve_ms else np.array([math.nan])
    metrics = {
        "scenario": scenario.name,
        "sim_time_s": float(table["t"][-1]),
        "wall_s": wall_s,
        "steps": len(st.placed) - 2,
        "foot_length_m": p.foot.length,
        "foot_width_m": p.foot.width,
        "com_height_m": p.com_height,
        "mean_velocity": mean_velocity(table, t0, t1),
        "mean_velocity_window_s": [t0, t1],
        "reference_velocity": ([float(v) for v in scenario.command_schedule()[0][1]]
                               if reference_connected else None),
        "zmp_margin_min_m": float(np.nanmin(margins)) if np.any(np.isfinite(margins)) else math.nan,
        "mpc_solve_ms": {"median": float(np.median(solve)), "p95": float(np.percentile(solve, 95)),
                         "max": float(np.max(solve))},
        "mpc_solves": st.solves,
        "qp_failures": st.qp_failures,
        "fell": fell,
        "final_com": [float(table["com_x"][-1]), float(table["com_y"][-1])],
        "final_speed_mps": float(np.hypot(table["comd_x"][-1], table["comd_y"][-1])),
        "final_support": str(table["support"][-1]),
        "solver": p.solver,
    }
    if scenario.pushes:
        last = max(q.t + q.duration for q in scenario.pushes)
        metrics["pushes"] = [{"t": q.t, "duration": q.duration, "force": list(q.force),
                              "impulse_Ns": [f * q.duration for f in q.force]}
                             for q in scenario.pushes]
        # Walking resumed: the mean velocity over two sway periods starting two steps after
        # the push tracks the command again.
        a = last + 2 * p.step_period
        after = mean_velocity(table, a, a + 4 * p.step_period)
        metrics["velocity_after_push"] = after
        ref = np.array(scenario.command_schedule()[0][1])
        metrics["push_recovered"] = bool(
            not fell and st.qp_failures == 0 and metrics["zmp_margin_min_m"] >= 0
            and np.all(np.isfinite(after)) and abs(after[0] - ref[0]) <= 0.1 * max(abs(ref[0]), 0.05)
            and abs(after[1] - ref[1]) <= 0.05)
    return metrics


def run_scenario(scenario: Scenario, out_dir, meshcat=None, realtime: bool = False,
                 progress: bool = True, plots: bool = True) -> dict:
    """Build, simulate and write every output file; returns the metrics."""
    import importlib

    from vbdrake.viz import plots as vplots

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario.validate()
    module = importlib.import_module(KIND_MODULES[scenario.kind])
    if hasattr(module, "run"):  # a kind may run several diagrams (a comparison)
        result = module.run(scenario, out, meshcat=meshcat, realtime=realtime,
                            progress=progress, plots=plots)
        if result is not None:
            return result
    if meshcat is not None:
        meshcat.Delete()
        meshcat.DeleteRecording()
    rd = module.build(scenario, meshcat)
    (out / "diagram.dot").write_text(rd.diagram.GetGraphvizString(max_depth=2))
    (out / "scenario.yaml").write_text(yaml_dump_typed(scenario))
    simulator = Simulator(rd.diagram)
    context = simulator.get_mutable_context()
    if rd.initialize is not None:
        rd.initialize(context)
    gen_ctx = rd.generator.GetMyContextFromRoot(context)
    state_holder = {}

    def fell_now(root_context) -> bool:
        st = rd.generator.generator_state(gen_ctx)
        c = rd.plant.GetOutputPort("com_state").Eval(rd.plant.GetMyContextFromRoot(root_context))
        feet = np.array([f[:2] for f in st.feet.values()])
        return bool(np.min(np.hypot(*(feet - c[:2]).T)) > scenario.fall_distance)

    if realtime:
        simulator.set_target_realtime_rate(1.0)
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=True)
    simulator.Initialize()
    wall0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=scenario.duration, unit="sim s", desc=scenario.name or "run",
                   bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
    # A fall takes longer than 10 ms: the simulation advances in 10 ms pieces and the fall
    # check runs between them (a Simulator monitor would be a Python call at every step).
    check = 0.01
    k, t, shown = 0, 0.0, 0.0
    while t < scenario.duration - 1e-9:
        k += 1
        status = simulator.AdvanceTo(min(k * check, scenario.duration))
        t = context.get_time()
        if bar is not None and (t - shown >= 0.5 or t >= scenario.duration - 1e-9):
            bar.update(t - shown)
            shown = t
        if fell_now(context):
            state_holder["fell"] = t
            break
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            break
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - wall0
    table = trajectory_table(rd, context)
    columns = list(TRAJECTORY_COLUMNS)
    if rd.extra_columns is not None:
        extra = rd.extra_columns(context)
        n = len(table["t"])
        for k, v in extra.items():
            table[k] = np.asarray(v)[:n]
            if k not in columns:
                columns.append(k)
    st = rd.generator.generator_state(gen_ctx)
    write_csv(out / "trajectory.csv", table, columns)
    write_footsteps(out / "footsteps.csv", st.placed)
    metrics = compute_metrics(scenario, table, st, wall, "fell" in state_holder,
                              rd.reference_connected)
    metrics["rtf"] = metrics["sim_time_s"] / wall if wall > 0 else math.nan
    if rd.extra_metrics is not None:
        extra = rd.extra_metrics(table, context)
        extra["fell"] = bool(extra.get("fell", False) or metrics["fell"])
        metrics.update(extra)
    if plots:
        traj = vplots.read_trajectory(out / "trajectory.csv")
        steps = vplots.read_footsteps(out / "footsteps.csv")
        vplots.plot_walk_xy(traj, steps, scenario.walking.foot, out / "walk_xy.png",
                            title=f"{scenario.name}: footsteps, CoM and ZMP")
        vplots.plot_velocities(traj, out / "velocities.png")
        vplots.plot_zmp_support(traj, steps, scenario.walking.foot, out / "zmp_support.png")
    if rd.after_run is not None:
        rd.after_run(out, table, context)
    if meshcat is not None:
        from vbdrake.viz.meshcat_walking import save_replay

        meshcat.StopRecording()
        save_replay(meshcat, out / "replay.html")
    metrics["wall_s_total"] = time.perf_counter() - wall0
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics
