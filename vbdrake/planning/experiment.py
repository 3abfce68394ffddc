"""The planner's run (thesis §5.4): the pattern generator driven by the vector field.

:func:`make_plan` makes what the run follows; the diagram is the scenario's build with the
planner task (:mod:`vbdrake.planning.task`: a :class:`PlannerVectorField` fed by the robot's
``com_state`` and the generator's ``trunk_yaw``, whose ``command`` drives the generator's
reference velocity: it starts and stops the gait and gives the yaw QP its rate reference; the
``ref_*`` columns of ``trajectory.csv`` log it). Without obstacles (``scene.obstacles``) the
single sub-goal is the goal; with obstacles the global planner
(:mod:`vbdrake.planning.roadmap`) gives the sub-goals.

Extra ``trajectory.csv`` columns: ``bearing`` (the landmark's bearing in the camera frame,
wrap(atan2(O - c) - yaw), the camera looking along the trunk yaw from above the CoM),
``yaw_rate`` and the field the generator received (``field_theta0``, ``field_dtheta_dx``,
``field_dtheta_dy``, ``speed_sign``, ``lateral`` (the robot-frame direction (s, e) of the
reference), ``region``, ``field_speed``, ``field_mode`` (3 forward, -3 backward, +-1
lateral)), the
localization estimate (``est_x``, ``est_y``, ``est_yaw``) and ``subgoal``, ``arrived``.

Extra metrics: ``phi_max_rad``, ``reached_goal`` (final CoM within ``reach_tolerance_m``
= 0.1 m of the goal), ``final_position_error_m``, ``path_length_m`` (the CoM path averaged
over a moving window of one gait cycle, which removes the lateral sway: on a straight
walk-forward the raw 5 ms path is 20.6 % longer than the displacement, the averaged one
1.2 %), ``com_path_length_raw_m`` (the raw 5 ms CoM path), ``stance_path_length_m`` (the
path of the mid-point of the feet after each landing), ``optimal_length_m`` (the synthesis'
length from the start for the camera's phi_max: with obstacles, the sum over the planned
sub-paths), ``planned_length_m`` (the same for the field's phi_plan = phi_max -
planning_margin), ``in_place_rotations`` (landings after which the stance -- the mid-point
and mean yaw of both feet -- turned more than 0.2 rad while translating less than 0.05 m),
``max_abs_bearing_rad``, ``max_yaw_rate_rad_s`` (trunk), ``arrival_time_s``,
``time_lateral_s``, ``time_backward_s``, ``min_obstacle_clearance_m`` (CoM and feet centres
to the obstacle disks, negative inside), the sub-goals, the noise and the field build time.
``reference_velocity`` is null (``BuiltDiagram.reference_connected``): the planner's
``command`` (the ``ref_*`` columns) replaces the scenario's constant source.
Plots: ``planner_xy.png`` (Fig. 5.3/5.4/5.7), ``planner_goal_zoom.png`` (Fig. 5.5),
``planner_velocities.png`` (Fig. 5.6), ``planner_bearing.png``, ``planner_transition.png``
(Fig. 5.8, when lateral motion occurred).
"""

from __future__ import annotations

import dataclasses as dc
import math
import time
from pathlib import Path

import numpy as np

from vbdrake.planning.field import (
    HOLONOMIC_COLOR,
    FieldGrid,
    build_field_grid,
    draw_field,
)
from vbdrake.planning.roadmap import (
    GlobalPlan,
    Segment,
    disks,
    plan_subgoals,
    polyline_length,
    trace_optimal_path,
)
from vbdrake.planning.synthesis import shortest_path, wrap_angle

REACH_TOLERANCE = 0.1  # m, final CoM to goal for reached_goal
ROTATION_TURN = 0.2  # rad per step
ROTATION_TRANSLATION = 0.05  # m per step


@dc.dataclass
class PlannerPlan:
    """Everything the run follows: sub-goals, one field grid per sub-goal, the optimal paths."""

    start: np.ndarray
    goal: np.ndarray
    landmark: np.ndarray
    phi: float  # the synthesis' bearing limit, phi_max - planning_margin
    subgoals: np.ndarray  # (S, 2), the last is the goal
    fields: list[FieldGrid]
    segments: list[Segment]
    optimal_length: float  # sum of the sub-paths' synthesis lengths (phi)
    unobstructed_length: float  # the synthesis' length from start to goal, no obstacles (phi)
    global_plan: GlobalPlan | None
    plan_s: float
    optimal_length_camera: float  # the same two for the camera's phi_max
    unobstructed_length_camera: float


def make_plan(scenario, cfg=None) -> PlannerPlan:
    """The plan from the scenario's start (``initial_com``) for its planner task, or for
    ``cfg`` (a :class:`~vbdrake.planning.config.PlannerConfig`: another task's planner, the
    mission's)."""
    cfg = scenario.planner if cfg is None else cfg
    cfg.validate()
    t0 = time.perf_counter()
    start = np.asarray(scenario.initial_com, float)
    goal = np.asarray(cfg.goal, float)
    landmark = np.asarray(cfg.landmark, float)
    phi = cfg.phi_plan
    center = np.asarray(cfg.center(), float)
    ext = cfg.grid_extent
    if not np.all(np.abs(start - center) <= ext) or not np.all(np.abs(goal - center) <= ext):
        raise ValueError(f"planner grid (centre {center.tolist()}, half-side {ext}) must "
                         f"contain the start {start.tolist()} and the goal {goal.tolist()}")
    direct = shortest_path(start, goal, landmark, phi).length
    direct_camera = shortest_path(start, goal, landmark, cfg.phi_max).length
    gp = None
    if scenario.scene.obstacles:
        gp = plan_subgoals(start, goal, landmark, phi, disks(scenario.scene.obstacles),
                           lo=center - ext, hi=center + ext,
                           obstacle_margin=cfg.obstacle_margin,
                           shadow_margin=cfg.shadow_margin, spacing=cfg.roadmap_spacing,
                           max_depth=cfg.max_subdivision_depth)
        segments = gp.segments
    else:
        path, length, _ = trace_optimal_path(start, goal, landmark, phi)
        segments = [Segment(start, goal, path, direct, 0)]
    near = min(float(np.min(np.hypot(*(s.path - landmark).T))) for s in segments)
    if near < cfg.landmark_clearance:
        raise ValueError(f"the optimal path for phi {phi:g} rad (phi_max - planning_margin) "
                         f"passes {near:.3f} m from the landmark, inside planner."
                         f"landmark_clearance {cfg.landmark_clearance:g} m: the robot would "
                         f"walk into it; widen phi_max or move the start or the goal")
    subgoals = np.array([s.q for s in segments])
    band = cfg.holonomic_band if cfg.holonomic else 0.0
    fields = [build_field_grid(q, landmark, phi, center=center, extent=ext,
                               n=cfg.grid_resolution, holonomic_band=band,
                               max_gradient=cfg.max_gradient) for q in subgoals]
    optimal = float(sum(shortest_path(s.p, s.q, landmark, phi).length for s in segments))
    optimal_camera = float(sum(shortest_path(s.p, s.q, landmark, cfg.phi_max).length
                               for s in segments))
    return PlannerPlan(start, goal, landmark, phi, subgoals, fields, segments, optimal, direct,
                       gp, time.perf_counter() - t0, optimal_camera, direct_camera)


def bearing(com_xy: np.ndarray, yaw: np.ndarray, landmark) -> np.ndarray:
    """The landmark's bearing in the camera frame (camera along the trunk yaw)."""
    los = np.arctan2(landmark[1] - com_xy[:, 1], landmark[0] - com_xy[:, 0])
    return wrap_angle(los - yaw)


def stance_sequence(placed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, mid-points (k, 2), mean yaws (k,)) of the stance after each landing."""
    feet = {}
    times, mids, yaws = [], [], []
    for f in placed:
        feet[f.side] = f
        if len(feet) < 2:
            continue
        left, right = feet["left"], feet["right"]
        times.append(f.t_land)
        mids.append([0.5 * (left.x + right.x), 0.5 * (left.y + right.y)])
        yaws.append(math.atan2(math.sin(left.yaw) + math.sin(right.yaw),
                               math.cos(left.yaw) + math.cos(right.yaw)))
    return np.array(times), np.array(mids).reshape(-1, 2), np.unwrap(np.array(yaws))


def count_in_place_rotations(placed, turn: float = ROTATION_TURN,
                             translation: float = ROTATION_TRANSLATION) -> int:
    """Landings after which the stance turned > ``turn`` rad, translating < ``translation`` m."""
    _, mids, yaws = stance_sequence(placed)
    if len(yaws) < 2:
        return 0
    dturn = np.abs(np.diff(yaws))
    dmove = np.hypot(*np.diff(mids, axis=0).T)
    return int(np.sum((dturn > turn) & (dmove < translation)))


def planner_columns(built, logs, plan: PlannerPlan, context) -> dict:
    from vbdrake.planning.systems import FieldLinearization

    com = built.loggers["com"].FindLog(context).data()
    yaw = built.loggers["yaw"].FindLog(context).data()
    n = min(com.shape[1], yaw.shape[1], *(lg.FindLog(context).data().shape[1]
                                          for lg in logs.values()))
    vf = logs["vector_field"].FindLog(context).data()[:, :n]
    vf = dict(zip(FieldLinearization.VECTOR_NAMES, vf))  # the rows of its named vector
    loc = logs["localization"].FindLog(context).data()[:, :n]
    status = logs["status"].FindLog(context).data()[:, :n]
    return {
        "bearing": bearing(com[:2, :n].T, yaw[0, :n], plan.landmark),
        "yaw_rate": yaw[1, :n],
        "field_theta0": vf["theta0"], "field_dtheta_dx": vf["dtheta_dx"],
        "field_dtheta_dy": vf["dtheta_dy"], "speed_sign": vf["sign"], "region": vf["region"],
        "lateral": vf["lateral"], "field_speed": vf["speed"],
        "est_x": loc[0], "est_y": loc[1], "est_yaw": loc[2],
        "subgoal": status[0], "arrived": status[1], "field_mode": status[2],
    }


def gait_averaged(xy: np.ndarray, window: int) -> np.ndarray:
    """The CoM path averaged over a moving window of one gait cycle (two steps): the lateral
    sway (8.6 cm peak to peak, 15 % of the raw length on a straight walk at 0.2 m/s) averages
    out."""
    w = max(1, int(window))
    if len(xy) < 2 or w == 1:
        return xy
    pad = np.vstack([np.repeat(xy[:1], w // 2, 0), xy, np.repeat(xy[-1:], w - w // 2 - 1, 0)])
    k = np.ones(w) / w
    return np.column_stack([np.convolve(pad[:, i], k, "valid") for i in range(2)])


def obstacle_clearance(points, obstacles) -> float:
    if not obstacles or len(points) == 0:
        return math.inf
    p = np.asarray(points, float)
    return float(min(np.min(np.hypot(*(p - np.asarray(o.center)).T) - o.radius)
                     for o in obstacles))


def planner_metrics(scenario, plan: PlannerPlan, gen, table, context) -> dict:
    cfg = scenario.planner
    st = gen.generator_state(gen.GetMyContextFromRoot(context))
    xy = np.column_stack([table["com_x"], table["com_y"]])
    t = table["t"]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    err = float(np.hypot(*(xy[-1] - plan.goal)))
    arrived = np.asarray(table["arrived"]) > 0.5
    _, mids, _ = stance_sequence(st.placed)
    feet = np.array([[f.x, f.y] for f in st.placed])
    clearance = obstacle_clearance(np.vstack([xy, feet]), scenario.scene.obstacles)
    return {
        "phi_max_rad": cfg.phi_max,
        "reach_tolerance_m": REACH_TOLERANCE,
        "reached_goal": bool(err <= REACH_TOLERANCE),
        "final_position_error_m": err,
        "path_length_m": polyline_length(gait_averaged(xy, round(2 * scenario.walking.step_period
                                                                 / dt) if dt else 1)),
        "com_path_length_raw_m": polyline_length(xy),
        "stance_path_length_m": float(np.sum(np.hypot(*np.diff(mids, axis=0).T))),
        "optimal_length_m": plan.optimal_length_camera,
        "planned_length_m": plan.optimal_length,
        "unobstructed_optimal_length_m": plan.unobstructed_length_camera,
        "phi_plan_rad": plan.phi,
        "in_place_rotations": count_in_place_rotations(st.placed),
        "max_abs_bearing_rad": float(np.max(np.abs(table["bearing"]))),
        "max_yaw_rate_rad_s": float(np.max(np.abs(table["yaw_rate"]))),
        "arrival_time_s": float(t[np.argmax(arrived)]) if arrived.any() else math.nan,
        "time_lateral_s": float(np.sum(np.abs(np.asarray(table["field_mode"])) == 1) * dt),
        "time_backward_s": float(np.sum(np.asarray(table["field_mode"]) == -3) * dt),
        "subgoals": plan.subgoals.tolist(),
        "min_obstacle_clearance_m": clearance if scenario.scene.obstacles else None,
        "noise_position_std_m": cfg.noise_position_std,
        "noise_yaw_std_deg": cfg.noise_yaw_std_deg,
        "holonomic": cfg.holonomic,
        "seed": scenario.seed,
        "field_build_s": float(sum(f.build_s for f in plan.fields)),
        "plan_s": plan.plan_s,
    }


# -------------------------------------------------------------------------------------------
# Plots (Fig. 5.3-5.8)
# -------------------------------------------------------------------------------------------
def _draw_run(ax, scenario, plan: PlannerPlan, gen, table, context, zoom=None):
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Circle, Polygon

    from vbdrake.locomotion.support import sole_polygon
    from vbdrake.viz.plots import COM_COLOR, SIDE_COLORS, ZMP_COLOR

    cfg = scenario.planner
    draw_field(ax, plan.fields[-1], alpha=0.45, legend=zoom is None, arrows=30 if zoom else 24)
    if scenario.scene.obstacles:
        spec = plan.global_plan.spec if plan.global_plan else None
        if spec is not None:  # shadows as a translucent grey overlay
            g = plan.fields[-1]
            X, Y = np.meshgrid(g.x, g.y)
            from vbdrake.planning.roadmap import in_shadow

            sh = in_shadow(np.column_stack([X.ravel(), Y.ravel()]), plan.landmark,
                           spec.obstacles, 0.0).reshape(X.shape)
            img = np.zeros(X.shape + (4,))
            img[sh] = (0.2, 0.2, 0.2, 0.35)
            ax.imshow(img, origin="lower", extent=(g.x[0], g.x[-1], g.y[0], g.y[-1]),
                      interpolation="nearest", zorder=1.5)
        for o in scenario.scene.obstacles:
            ax.add_patch(Circle(o.center, o.radius, fc="0.3", ec="k", zorder=4))
            ax.add_patch(Circle(o.center, o.radius + cfg.obstacle_margin, fc="none",
                                ec="0.3", ls=":", zorder=4))
    for s in plan.segments:
        ax.plot(s.path[:, 0], s.path[:, 1], color="white", lw=2.6, zorder=2.4)
        ax.plot(s.path[:, 0], s.path[:, 1], color="k", lw=1.0, ls="--", zorder=2.5,
                label="optimal path" if s is plan.segments[0] else None)
    if len(plan.subgoals) > 1:
        ax.plot(plan.subgoals[:-1, 0], plan.subgoals[:-1, 1], "X", color="tab:purple", ms=9,
                mec="k", zorder=6, ls="", label="sub-goals $q^s$")
    st = gen.generator_state(gen.GetMyContextFromRoot(context))
    foot = scenario.walking.foot
    for f in st.placed:
        poly = sole_polygon(f.x, f.y, f.yaw, foot)
        c = SIDE_COLORS[f.side]
        ax.add_patch(Polygon(poly, closed=True, fc=to_rgba(c, 0.2), ec=c, lw=0.7, zorder=3))
    if cfg.noise_position_std > 0:
        k = max(1, int(round(scenario.walking.sampling_period / scenario.control_period)))
        ax.plot(table["est_x"][::k], table["est_y"][::k], ".", color="0.35", ms=1.5,
                zorder=2.6, label="localization estimate")
    ax.plot(table["com_x"], table["com_y"], color=COM_COLOR, lw=1.4, zorder=5, label="CoM")
    ax.plot(table["zmp_x"], table["zmp_y"], color=ZMP_COLOR, lw=0.8, zorder=4.5, label="CoP")
    in_view = zoom is None or all(lo <= c <= hi for c, (lo, hi) in zip(plan.start, zoom))
    if in_view:  # the legend lists only what the axes show
        ax.plot(*plan.start, "o", color="tab:green", mec="k", ms=8, zorder=6, label="start")
    if zoom is not None:
        (x0, x1), (y0, y1) = zoom
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    ax.legend(loc="lower right", fontsize=7, framealpha=0.85)


def _mode(table) -> np.ndarray:
    """0 forward, 1 backward, 2 lateral, 3 stopped / turning in place, 4 final approach."""
    m, v, reg = (np.asarray(table[k]) for k in ("field_mode", "field_speed", "region"))
    return np.where(v == 0, 3, np.where(reg == -1, 4, np.where(np.abs(m) == 1, 2,
                                                               np.where(m < 0, 1, 0))))


MODE_COLORS = {0: "#dbe7f7", 1: "#fde0c5", 2: HOLONOMIC_COLOR, 3: "#e6e6e6", 4: "#e5d8f0"}
MODE_NAMES = {0: "forward", 1: "backward", 2: "lateral", 3: "stopped / turning",
              4: "final approach"}


def _shade_modes(ax, t, mode):
    edges = np.flatnonzero(np.diff(mode)) + 1
    starts = np.r_[0, edges]
    ends = np.r_[edges, len(mode) - 1]
    for a, b in zip(starts, ends):
        ax.axvspan(t[a], t[b], color=MODE_COLORS[int(mode[a])], alpha=0.6, lw=0)


def _mode_handles(mode):
    from matplotlib.patches import Patch

    return [Patch(color=MODE_COLORS[m], label=MODE_NAMES[m]) for m in sorted(set(mode.tolist()))]


def planner_plots(scenario, plan: PlannerPlan, gen, out, table, context) -> None:
    from matplotlib.figure import Figure

    from vbdrake.viz.plots import robot_frame_velocity

    out = Path(out)
    cfg = scenario.planner
    name = scenario.name or "planner"
    noise = (f", noise {cfg.noise_position_std:g} m / {cfg.noise_yaw_std_deg:g} deg, seed "
             f"{scenario.seed}" if cfg.noise_position_std or cfg.noise_yaw_std_deg else "")
    holo = ", holonomic correction" if cfg.holonomic else ""

    fig = Figure(figsize=(8.5, 8.0))
    ax = fig.add_subplot()
    _draw_run(ax, scenario, plan, gen, table, context)
    ax.set_title(f"{name}: vector field, footsteps, CoM and CoP\n(phi_max = {cfg.phi_max:g} "
                 f"rad{noise}{holo})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "planner_xy.png", dpi=110)

    g = plan.goal
    fig = Figure(figsize=(7.0, 6.0))
    ax = fig.add_subplot()
    _draw_run(ax, scenario, plan, gen, table, context, zoom=((g[0] - 0.9, g[0] + 0.9),
                                                          (g[1] - 0.75, g[1] + 0.75)))
    ax.set_title(f"{name}: close to the goal {tuple(g.tolist())}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "planner_goal_zoom.png", dpi=110)

    t = np.asarray(table["t"])
    mode = _mode(table)
    vx, vy = robot_frame_velocity(table)
    fig = Figure(figsize=(9.0, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    rows = [(vx, "v_x robot frame (m/s)"), (vy, "v_y robot frame (m/s)"),
            (table["yaw_rate"], "trunk yaw rate (rad/s)")]
    for ax, (v, label) in zip(axes, rows):
        _shade_modes(ax, t, mode)
        ax.plot(t, v, color="k", lw=1.0)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, lw=0.3)
    for side, color in (("left", "tab:blue"), ("right", "tab:red")):
        fy = np.unwrap(np.asarray(table[f"{side}_yaw"], float))
        axes[2].plot(t, np.gradient(fy, t), color=color, lw=0.6, alpha=0.8,
                     label=f"{side} foot yaw rate")
    axes[2].legend(handles=axes[2].get_legend_handles_labels()[0] + _mode_handles(mode),
                   fontsize=7, loc="upper right", ncol=3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"{name}: velocities (background: the field's mode)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "planner_velocities.png", dpi=110)

    fig = Figure(figsize=(9.0, 6.0))
    axes = fig.subplots(2, 1, sharex=True)
    _shade_modes(axes[0], t, mode)
    axes[0].plot(t, table["bearing"], color="k", lw=1.0, label="bearing")
    for s in (-1, 1):
        axes[0].axhline(s * cfg.phi_max, color="tab:red", ls="--", lw=1.0,
                        label="±phi_max" if s > 0 else None)
    axes[0].set_ylabel("landmark bearing (rad)", fontsize=8)
    axes[0].legend(fontsize=7, loc="upper right")
    yaw = np.unwrap(np.asarray(table["yaw"], float))
    target = yaw + wrap_angle(np.asarray(table["field_theta0"]) - yaw)
    _shade_modes(axes[1], t, mode)
    axes[1].plot(t, yaw, color="k", lw=1.0, label="trunk yaw")
    axes[1].plot(t, target, color="tab:purple", lw=0.8, label="field heading theta0")
    axes[1].set_ylabel("yaw (rad)", fontsize=8)
    axes[1].set_xlabel("t (s)")
    axes[1].legend(handles=axes[1].get_legend_handles_labels()[0] + _mode_handles(mode),
                   fontsize=7, loc="upper right", ncol=2)
    for ax in axes:
        ax.grid(True, lw=0.3)
    axes[0].set_title(f"{name}: the landmark in the camera frame, and the heading", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "planner_bearing.png", dpi=110)

    lat = mode == 2
    if lat.any():  # Fig. 5.8: the transition between non-holonomic and holonomic motion
        # around the longest lateral stretch (short ones are the noise's), 3 s either side
        edges = np.flatnonzero(np.diff(np.r_[0, lat.astype(int), 0]))
        runs = edges.reshape(-1, 2)
        a, b = runs[np.argmax(runs[:, 1] - runs[:, 0])]
        pad_n = int(round(3.0 / max(float(t[1] - t[0]), 1e-9))) if len(t) > 1 else 0
        sel = slice(max(0, a - pad_n), min(len(t), b + pad_n))
        xs, ys = table["com_x"][sel], table["com_y"][sel]
        pad = 0.4
        fig = Figure(figsize=(7.0, 6.0))
        ax = fig.add_subplot()
        _draw_run(ax, scenario, plan, gen, table, context,
                  zoom=((xs.min() - pad, xs.max() + pad), (ys.min() - pad, ys.max() + pad)))
        m = mode[sel]
        for k, color in ((0, "tab:blue"), (1, "tab:orange"), (2, "saddlebrown")):
            pts = np.where(m == k, 1.0, np.nan)
            ax.plot(xs * pts, ys * pts, color=color, lw=3.0, alpha=0.8, zorder=5.5,
                    label=f"CoM, {MODE_NAMES[k]}")
        ax.legend(loc="lower right", fontsize=7)
        ax.set_title(f"{name}: transition between non-holonomic and lateral motion",
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "planner_transition.png", dpi=110)


# -------------------------------------------------------------------------------------------
# ``vbdrake field``
# -------------------------------------------------------------------------------------------
def _pair(text: str, name: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--{name} expects X,Y (two numbers), got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"--{name} must be finite, got {text!r}")
    return a, b


def cmd_field(args) -> int:
    """Handler of ``vbdrake field``."""
    import json
    import sys

    from vbdrake.planning.field import field_command

    try:
        goal = _pair(args.goal, "goal")
        landmark = _pair(args.landmark, "landmark")
        if args.extent is not None and not (math.isfinite(args.extent) and args.extent > 0):
            raise ValueError(f"--extent must be a positive number, got {args.extent}")
        out = Path(args.out or "runs/field")
        res = field_command(goal, landmark, args.phi, args.extent, out)
    except ValueError as exc:
        print(f"vbdrake: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(res, indent=1))
    return 0
