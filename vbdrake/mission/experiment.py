"""What a mission run measures and writes (issue 15, item 2); the diagram is the task's
(:mod:`vbdrake.mission.task`).

``trajectory.csv`` gains, beside the planner's columns (:func:`~vbdrake.planning.
experiment.planner_columns`), ``mode`` (the mission's phase at each row), the localizer's
estimate ``est_x``, ``est_y``, ``est_yaw`` (beside the true ``com_x``, ``com_y``, ``yaw``) and
``est_valid``. ``frames.csv``: one row per marker frame (the time of the image, the phase,
the landmark's faces seen, the estimate and the true CoM then, its error, the landmark's true
bearing in the camera). ``events.csv``: each switch of the supervisor with its time and cause.
``mission.png``: the plan view (the field, the landmark, the path coloured by phase, the
estimates, the footsteps, the stairs, the target poster) and the side view of the climb.

Ground truth (the plant's CoM and camera pose) enters only here.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from vbdrake.mission.supervisor import PHASES, write_events_csv
from vbdrake.values import pose_from_vector

PHASE_COLORS = {"plan": "tab:blue", "terrain": "tab:orange", "servo": "tab:green",
                "done": "0.45", "aborted": "tab:red"}
TASK_PHASES = ("plan", "terrain", "servo")


def _log(asm, name, context):
    """(times, data) of the logger ``name`` (a control-rate one, or one of another period)."""
    lg = asm.loggers.get(name) or asm.systems[f"{name}_log"]
    log = lg.FindLog(context)
    return log.sample_times(), log.data()


def phase_names(codes) -> np.ndarray:
    return np.array([PHASES[int(round(c))] for c in np.asarray(codes)])


def mission_columns(task, asm, context) -> dict:
    from vbdrake.planning.experiment import planner_columns

    logs = {k: task.logs[k] for k in ("vector_field", "localization", "status")}
    logs["command"] = asm.loggers["ref"]
    out = planner_columns(asm, logs, task.plan(), context)
    n = len(out["bearing"])
    _, status = _log(asm, "mission_status", context)
    _, pose = _log(asm, "localizer_pose", context)
    _, valid = _log(asm, "localizer_valid", context)
    n = min(n, status.shape[1], pose.shape[1], valid.shape[1])
    out = {k: np.asarray(v)[:n] for k, v in out.items()}
    out.update({"mode": phase_names(status[0, :n]), "est_x": pose[0, :n],
                "est_y": pose[1, :n], "est_yaw": pose[2, :n], "est_valid": valid[0, :n]})
    return out


def frames(task, asm, table, context) -> dict:
    """One entry per marker frame: the image's time, the phase then, which landmark faces
    were seen, the localizer's estimate at its last update before the next frame (the image
    measured, moved by the odometry to then: what the planner reads), whether it was valid,
    the true CoM (x, y) at that update and the landmark's true bearing in the camera
    (atan2(x_C, z_C) of the markers' centre on the pillar's axis) and where that centre is
    in the image (u, v px)."""
    from vbdrake.servo.features import MarkerDetections

    sc = task.scenario
    t_log, markers = _log(asm, "markers", context)
    _, pose = _log(asm, "frame_pose", context)
    _, valid = _log(asm, "frame_valid", context)
    _, status = _log(asm, "frame_status", context)
    _, X_WC = _log(asm, "frame_X_WC", context)
    n = min(len(t_log), pose.shape[1], valid.shape[1], status.shape[1], X_WC.shape[1])
    frame, _ = task.stereo.timing(asm)
    period = task.config.marker_period
    # a sample at k P holds the frame taken at (k - 1) P + frame (the one at 0: the first)
    t_img = np.where(t_log[:n] > 0, t_log[:n] - period + frame, 0.0)
    k0 = MarkerDetections.index("visible0")
    seen = markers[k0:k0 + len(task.config.landmark.ids), :n] > 0.5
    # the estimate a sample holds is the localizer's last update before it
    T, off = sc.walking.sampling_period, task.localizer_offset()
    t_est = np.where(t_log[:n] > 0, np.ceil((t_log[:n] - off) / T - 1.0 - 1e-9) * T + off, 0.0)
    com_x = np.interp(t_est, table["t"], table["com_x"])
    com_y = np.interp(t_est, table["t"], table["com_y"])
    p_L = task.config.landmark.center_W
    bearing, uv = np.empty(n), np.empty((2, n))
    cam = sc.robot.camera
    for k in range(n):
        X = pose_from_vector(X_WC[:, k])
        p_C = X.rotation().matrix().T @ (p_L - X.translation())
        bearing[k] = math.atan2(p_C[0], p_C[2])
        uv[:, k] = p_C[:2] / p_C[2] * cam.focal + 0.5 * np.array([cam.width, cam.height])
    err = np.hypot(pose[0, :n] - com_x, pose[1, :n] - com_y)
    return {"t": t_img, "t_estimate": t_est, "phase": phase_names(status[0, :n]),
            "faces_seen": seen.sum(axis=0),
            "visible": seen.any(axis=0), "est_x": pose[0, :n], "est_y": pose[1, :n],
            "est_yaw": pose[2, :n], "valid": valid[0, :n] > 0.5, "com_x": com_x,
            "com_y": com_y, "error": err, "bearing": bearing, "u": uv[0], "v": uv[1]}


def phase_table(mode) -> list[dict]:
    """[{name, t_start, t_end, completed}] for the plan, terrain and servo phases in order:
    when each began and ended (None: not reached / not ended), and whether it ended on its
    own exit event (not a timeout)."""
    out = []
    log = list(mode.log)
    for name in TASK_PHASES:
        start = next((tr.t for tr in log if tr.phase_to == name), None)
        leave = next((tr for tr in log if tr.phase_from == name), None)
        completed = leave is not None and leave.phase_to != "aborted"
        out.append({"name": name, "t_start": start,
                    "t_end": leave.t if leave is not None else None,
                    "completed": bool(completed)})
    return out


def mission_metrics(task, asm, table, context) -> dict:
    sc = task.scenario
    sup = asm.systems["mission_supervisor"]
    mode = sup.GetOutputPort("mode").Eval(sup.GetMyContextFromRoot(context))
    phases = phase_table(mode)
    fr = frames(task, asm, table, context)
    task._frames = fr
    plan_frames = (fr["phase"] == "plan") & (fr["t"] > 0)
    located = plan_frames & fr["valid"]
    err = fr["error"][located]
    cam = sc.robot.camera
    half_fov = math.atan(0.5 * cam.width / cam.focal)
    x, y, yaw = task.target_pose()
    final = np.array([table["com_x"][-1], table["com_y"][-1]])
    feet_yaw = math.atan2(
        np.sin(table["left_sole_yaw"][-1]) + np.sin(table["right_sole_yaw"][-1]),
        np.cos(table["left_sole_yaw"][-1]) + np.cos(table["right_sole_yaw"][-1]))
    s_star, _ = task.desired()
    from vbdrake.servo.features import FeatureMeasurement

    s_log, _, vis = FeatureMeasurement.unpack_log(asm.loggers["features"].FindLog(context).data())
    feat_err = (float(np.linalg.norm(s_log[:, -1] - np.asarray(s_star).reshape(-1)))
                if vis[-1] else math.nan)
    memory = asm.generator.piece_memory(asm.generator.GetMyContextFromRoot(context), "visual")
    arrival = next((p["t_end"] for p in phases if p["name"] == "plan" and p["completed"]), None)
    status = "ok" if mode.completed else "failed"
    m = {
        "status": status,
        "mission_status": "completed" if mode.completed else (
            "aborted" if mode.aborted else f"incomplete ({mode.phase})"),
        "completed": bool(mode.completed),
        "phases": phases,
        "final_phase": mode.phase,
        "events": [{"t": tr.t, "from": tr.phase_from, "to": tr.phase_to, "cause": tr.cause}
                   for tr in mode.log],
        "landmark_frames": int(np.sum(plan_frames)),
        "landmark_visible_fraction": (float(np.mean(fr["visible"][plan_frames]))
                                      if np.any(plan_frames) else math.nan),
        "landmark_two_faces_fraction": (float(np.mean(fr["faces_seen"][plan_frames] >= 2))
                                        if np.any(plan_frames) else math.nan),
        "localization_valid_fraction": (float(np.mean(fr["valid"][plan_frames]))
                                        if np.any(plan_frames) else math.nan),
        "localization_error_median_m": float(np.median(err)) if len(err) else math.nan,
        "localization_error_p95_m": float(np.percentile(err, 95)) if len(err) else math.nan,
        "localization_error_max_m": float(np.max(err)) if len(err) else math.nan,
        "max_abs_bearing_rad": (float(np.max(np.abs(fr["bearing"][plan_frames])))
                                if np.any(plan_frames) else math.nan),
        "camera_half_fov_rad": half_fov,
        "planner_arrival_s": arrival,
        "optimal_length_m": float(task.plan().optimal_length_camera),
        "goal": task.goal(),
        "target_pose": [x, y, yaw],
        "final_position_error_m": float(np.hypot(*(final - np.array([x, y])))),
        "final_yaw_error_rad": float(abs(math.remainder(float(table["yaw"][-1]) - yaw,
                                                        2 * math.pi))),
        "final_feet_yaw_error_rad": float(abs(math.remainder(feet_yaw - yaw, 2 * math.pi))),
        "final_feature_error": feat_err,
        "servo_converged_at_s": memory.converged_at,
        "view_range_m": list(task.view_range()),
    }
    return m


def write_frames_csv(path, fr) -> None:
    keys = ("t", "phase", "faces_seen", "visible", "valid", "t_estimate", "est_x", "est_y",
            "est_yaw", "com_x", "com_y", "error", "bearing", "u", "v")
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for row in zip(*(fr[k] for k in keys)):
            w.writerow([v if isinstance(v, str) else (int(v) if isinstance(v, (bool, np.bool_))
                                                      else f"{float(v):.6g}") for v in row])


def mission_outputs(task, asm, out, table, context) -> None:
    out = Path(out)
    sup = asm.systems["mission_supervisor"]
    mode = sup.GetOutputPort("mode").Eval(sup.GetMyContextFromRoot(context))
    write_events_csv(out / "events.csv", mode.log)
    fr = getattr(task, "_frames", None) or frames(task, asm, table, context)
    write_frames_csv(out / "frames.csv", fr)
    plot_mission(out / "mission.png", task, asm, table, context, fr)
    if asm.meshcat is not None:
        draw_mission(asm.meshcat, task, table)


def draw_mission(meshcat, task, table) -> None:
    """The CoM path in Meshcat coloured by phase (the replay shows it with the robot)."""
    from pydrake.geometry import Rgba

    colors = {"plan": Rgba(0.12, 0.47, 0.71, 1), "terrain": Rgba(1.0, 0.5, 0.05, 1),
              "servo": Rgba(0.17, 0.63, 0.17, 1), "done": Rgba(0.45, 0.45, 0.45, 1),
              "aborted": Rgba(0.84, 0.15, 0.16, 1)}
    mode = np.asarray(table["mode"])
    z = np.asarray(table.get("com_z", np.zeros(len(mode))))
    for name, c in colors.items():
        sel = mode == name
        if np.count_nonzero(sel) < 2:
            continue
        idx = np.flatnonzero(sel)[::10]
        pts = np.vstack([table["com_x"][idx], table["com_y"][idx], 0.0 * z[idx] + 0.01])
        meshcat.SetLine(f"/mission/path/{name}", pts, 3.0, c)


def plot_mission(path, task, asm, table, context, fr) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Polygon, Rectangle

    from vbdrake.locomotion.support import sole_polygon
    from vbdrake.planning.field import draw_field
    from vbdrake.viz.plots import SIDE_COLORS

    sc, cfg = task.scenario, task.config
    s = task.stairs
    plan = task.plan()
    lm = cfg.landmark
    poster = task.target_poster()
    xs = [sc.initial_com[0], lm.center[0], task.goal()[0], poster.center[0], s.start]
    ys = [sc.initial_com[1], lm.center[1], -0.5 * s.width, 0.5 * s.width, poster.center[1]]
    xlim, ylim = (min(xs) - 0.5, max(xs) + 0.4), (min(ys) - 0.5, max(ys) + 0.5)
    plan_h = 10.0 * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])  # the plan view at equal scale
    fig = plt.figure(figsize=(11, plan_h + 3.6))
    gs = fig.add_gridspec(2, 1, height_ratios=[plan_h, 2.6])
    ax, side = fig.add_subplot(gs[0]), fig.add_subplot(gs[1])
    draw_field(ax, plan.fields[-1], alpha=0.3, legend=False, arrows=28)
    # the stairs, the landing
    for i in range(s.count):
        run = s.top_run if (i == s.count - 1 and s.top_run > 0) else s.run
        ax.add_patch(Rectangle((s.start + i * s.run, -0.5 * s.width), run, s.width,
                               fc=str(0.85 - 0.12 * i), ec="k", lw=0.8, zorder=2))
    # the landmark pillar
    c, sn = math.cos(lm.yaw), math.sin(lm.yaw)
    h = 0.5 * lm.width
    sq = np.array([[-h, -h], [h, -h], [h, h], [-h, h]]) @ np.array([[c, sn], [-sn, c]])
    ax.add_patch(Polygon(sq + lm.center, closed=True, fc="tab:purple", ec="k", zorder=6,
                         label="landmark pillar"))
    # the target poster, the final pose
    n = np.array([math.cos(poster.yaw), math.sin(poster.yaw)])
    t_ = np.array([-n[1], n[0]]) * 0.5 * poster.size
    p = np.asarray(poster.center[:2])
    ax.plot(*np.column_stack([p - t_, p + t_]), color="k", lw=4, zorder=6, label="target poster")
    x, y, yaw = task.target_pose()
    ax.annotate("", xy=(x + 0.25 * math.cos(yaw), y + 0.25 * math.sin(yaw)), xytext=(x, y),
                arrowprops=dict(arrowstyle="->", color="tab:green", lw=2), zorder=7)
    ax.plot(x, y, "s", color="tab:green", mec="k", ms=8, zorder=7, label="target pose")
    # the path, by phase
    for seg in plan.segments:
        ax.plot(seg.path[:, 0], seg.path[:, 1], "k--", lw=1.0, zorder=3, label="optimal path")
    mode = np.asarray(table["mode"])
    for name, color in PHASE_COLORS.items():
        sel = mode == name
        if np.any(sel):
            xs = np.where(sel, table["com_x"], np.nan)
            ys = np.where(sel, table["com_y"], np.nan)
            ax.plot(xs, ys, color=color, lw=1.8, zorder=5, label=f"CoM: {name}")
    ok = (fr["phase"] == "plan") & fr["valid"]
    ax.plot(fr["est_x"][ok], fr["est_y"][ok], ".", color="k", ms=2, zorder=5.5,
            label="localization estimate")
    st = asm.generator.generator_state(asm.generator.GetMyContextFromRoot(context))
    foot = sc.walking.foot
    for f in st.placed:
        col = SIDE_COLORS[f.side]
        ax.add_patch(Polygon(sole_polygon(f.x, f.y, f.yaw, foot), closed=True,
                             fc=to_rgba(col, 0.15), ec=col, lw=0.6, zorder=4))
    ax.plot(*sc.initial_com, "o", color="tab:green", mec="k", ms=8, zorder=7, label="start")
    ax.plot(*task.goal(), "*", color="red", mec="k", ms=14, zorder=7, label="planner goal")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", fontsize=7, ncol=3, framealpha=0.9)
    ax.set_title(f"{sc.name or 'mission'}: plan (landmark in view) -> stairs (stereo map) -> "
                 f"servo (target poster)")
    # the side view of the climb
    boxes = asm.systems["boxes"]
    from vbdrake.terrain.experiment import true_height

    x0, x1 = task.goal()[0] - 0.3, max(x, poster.center[0]) + 0.2
    xs = np.linspace(x0, x1, 800)
    side.fill_between(xs, -0.02, true_height(boxes, xs, np.zeros_like(xs)), color="0.85",
                      label="true terrain (y = 0)")
    est = asm.systems.get("tsdf_estimator")
    if est is not None:
        from vbdrake.perception.systems import heightmap_of

        hmap = heightmap_of(est.pipeline.volume, cfg.stereo)
        j = int(np.argmin(np.abs(hmap.y - 0.1)))
        keep = (hmap.x >= x0) & (hmap.x <= x1)
        side.plot(hmap.x[keep], hmap.z[j][keep], ".", ms=2, color="tab:green",
                  label="reconstructed (y = 0.1)")
    climb = np.isin(mode, ("terrain", "servo", "done"))
    for sd in ("left", "right"):
        side.plot(np.where(climb, table[f"{sd}_sole_x"], np.nan),
                  np.where(climb, table[f"{sd}_sole_z"], np.nan), color=SIDE_COLORS[sd],
                  lw=1, label=f"{sd} sole")
    landed = asm.systems.get("landed", [])
    side.plot([q["x"] for q in landed], [q["z_planned"] for q in landed], "k+", ms=8,
              label="planned landing height")
    side.set_xlim(x0, x1)
    side.set_ylim(-0.03, task.top_height() + 0.15)
    side.set_xlabel("x (m)")
    side.set_ylabel("z (m)")
    side.legend(loc="upper left", fontsize=7, ncol=3)
    side.set_title("the climb (terrain and servo phases)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
