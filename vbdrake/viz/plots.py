"""Plots of a walking run, read from the CSV files a scenario writes.

Conventions of the thesis's Fig. 4.2: left footsteps blue, right red, the initial stance
green, the CoM path black and the ZMP (CoP) path pink. Figures are drawn on matplotlib's Agg
canvas directly (``matplotlib.figure.Figure``, no pyplot), so nothing needs a display and the
global backend is left alone.

``trajectory.csv`` has one row per control tick (``t, com_*, comd_*, comdd_*, zmp_*, yaw,
support, ref_v*, left_*, right_*``); ``footsteps.csv`` one row per foot placement
(``side, x, y, yaw, t_land, t_lift``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Polygon

from vbdrake.locomotion.support import (
    signed_distance_to_polygon,
    sole_polygon,
    support_polygon,
    zmp_margin,  # noqa: F401  (re-exported for scripts that only import the plots)
)
from vbdrake.parameters import FootGeometry

LEFT_COLOR = "tab:blue"
RIGHT_COLOR = "tab:red"
INITIAL_COLOR = "tab:green"
COM_COLOR = "black"
ZMP_COLOR = "deeppink"
SIDE_COLORS = {"left": LEFT_COLOR, "right": RIGHT_COLOR}
# Background shading of the support phases.
PHASE_COLORS = {"left": "#dbe7f7", "right": "#f7dcdc", "double": "#e6e6e6"}

Table = dict[str, np.ndarray]


# ----------------------------------------------------------------------------- CSV readers


def read_csv(path) -> Table:
    """Columns of a CSV file with a header: float arrays, or str arrays for text columns.

    Empty cells and ``nan`` read as NaN in numeric columns.
    """
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: empty CSV file, no header") from None
        rows = [r for r in reader if r]
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise ValueError(
                f"{path}: row {i + 2} has {len(r)} cells, the header has {len(header)}"
            )
    cols = list(zip(*rows)) if rows else [() for _ in header]
    table: Table = {}
    for name, cells in zip(header, cols):
        cells = [c.strip() for c in cells]
        try:
            table[name] = np.array([float(c) if c else math.nan for c in cells], dtype=float)
        except ValueError:
            table[name] = np.array(cells, dtype=str)
    return table


def read_trajectory(path) -> Table:
    """``trajectory.csv`` as a dict of column arrays; ``support`` stays an array of str."""
    traj = read_csv(path)
    missing = [c for c in ("t", "com_x", "com_y", "zmp_x", "zmp_y", "support") if c not in traj]
    if missing:
        raise ValueError(f"{path}: trajectory is missing columns {missing}")
    traj["support"] = np.asarray(traj["support"]).astype(str)
    return traj


def read_footsteps(path) -> Table:
    """``footsteps.csv`` as a dict of column arrays; ``side`` is str, an empty t_lift is NaN."""
    steps = read_csv(path)
    missing = [c for c in ("side", "x", "y", "yaw", "t_land") if c not in steps]
    if missing:
        raise ValueError(f"{path}: footsteps are missing columns {missing}")
    steps["side"] = np.asarray(steps["side"]).astype(str)
    if "t_lift" not in steps:
        steps["t_lift"] = np.full(steps["x"].shape, math.nan)
    return steps


# ----------------------------------------------------------------------------- helpers


def _save(fig: Figure, path_png) -> Path:
    path = Path(path_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _phase_runs(t: np.ndarray, support: np.ndarray):
    """Contiguous runs of one support phase: (phase, t_start, t_end)."""
    if len(t) == 0:
        return []
    change = np.flatnonzero(support[1:] != support[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(t) - 1]])
    return [(str(support[s]), float(t[s]), float(t[e])) for s, e in zip(starts, ends)]


def _shade_phases(ax, t: np.ndarray, support: np.ndarray) -> None:
    for phase, t0, t1 in _phase_runs(t, support):
        ax.axvspan(t0, t1, color=PHASE_COLORS.get(phase, "white"), lw=0, zorder=0)


def _phase_legend_handles():
    return [
        Patch(color=PHASE_COLORS["left"], label="left support"),
        Patch(color=PHASE_COLORS["right"], label="right support"),
        Patch(color=PHASE_COLORS["double"], label="double support"),
    ]


def _foot_poses(traj: Mapping[str, np.ndarray], footsteps: Mapping[str, np.ndarray] | None):
    """Per-tick planar poses (n, 3) of the left and right foot.

    From the trajectory's ``left_*``/``right_*`` columns when present, otherwise from the
    footsteps table: the latest placement of that side landed at or before t.
    """
    if all(f"{s}_{c}" in traj for s in ("left", "right") for c in ("x", "y", "yaw")):
        return {
            s: np.column_stack([traj[f"{s}_x"], traj[f"{s}_y"], traj[f"{s}_yaw"]])
            for s in ("left", "right")
        }
    if footsteps is None:
        raise ValueError("the trajectory has no foot pose columns and no footsteps were given")
    t = np.asarray(traj["t"], dtype=float)
    poses = {}
    for side in ("left", "right"):
        mask = footsteps["side"] == side
        if not np.any(mask):
            raise ValueError(f"footsteps have no {side} foot placement")
        t_land = footsteps["t_land"][mask]
        order = np.argsort(t_land, kind="stable")
        t_land = t_land[order]
        xyyaw = np.column_stack(
            [footsteps["x"][mask], footsteps["y"][mask], footsteps["yaw"][mask]]
        )[order]
        idx = np.clip(np.searchsorted(t_land, t, side="right") - 1, 0, len(t_land) - 1)
        poses[side] = xyyaw[idx]
    return poses


def tick_support_polygons(traj, footsteps, foot: FootGeometry) -> list[np.ndarray]:
    """The support polygon of every tick (see :func:`support_polygon`)."""
    poses = _foot_poses(traj, footsteps)
    support = np.asarray(traj["support"]).astype(str)
    return [
        support_polygon(s, poses["left"][i], poses["right"][i], foot)
        for i, s in enumerate(support)
    ]


def robot_frame_velocity(traj: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The CoM velocity in the robot frame R (yaw about z): v_R = R_WR^T v_W."""
    c, s = np.cos(traj["yaw"]), np.sin(traj["yaw"])
    vx_W, vy_W = traj["comd_x"], traj["comd_y"]
    return c * vx_W + s * vy_W, -s * vx_W + c * vy_W


def yaw_rate(traj: Mapping[str, np.ndarray]) -> np.ndarray:
    """Finite-difference yaw rate of the unwrapped yaw, rad/s."""
    t = np.asarray(traj["t"], dtype=float)
    if len(t) < 2:
        return np.zeros_like(t)
    return np.gradient(np.unwrap(traj["yaw"]), t)


# ----------------------------------------------------------------------------- plots


def plot_walk_xy(
    traj: Mapping[str, np.ndarray],
    footsteps: Mapping[str, np.ndarray],
    foot: FootGeometry,
    path_png,
    title: str = "Walk in the xy plane",
) -> Path:
    """Footsteps as rotated soles (numbered in order), CoM and ZMP paths; cf. thesis Fig. 4.2.

    Placements that landed at t = 0 (the initial stance) are outlined in green.
    """
    fig = Figure(figsize=(8.0, 6.0))
    ax = fig.add_subplot()
    order = np.argsort(footsteps["t_land"], kind="stable")
    number = 0
    for i in order:
        side = str(footsteps["side"][i])
        color = SIDE_COLORS.get(side, "gray")
        poly = sole_polygon(footsteps["x"][i], footsteps["y"][i], footsteps["yaw"][i], foot)
        initial = footsteps["t_land"][i] <= 0.0
        ax.add_patch(
            Polygon(
                poly,
                closed=True,
                facecolor=to_rgba(color, 0.25),
                edgecolor=INITIAL_COLOR if initial else color,
                lw=2.0 if initial else 1.0,
                zorder=1,
            )
        )
        if not initial:
            number += 1
            ax.text(
                footsteps["x"][i],
                footsteps["y"][i],
                str(number),
                ha="center",
                va="center",
                fontsize=8,
                fontweight="bold",
                color=color,
                bbox=dict(boxstyle="circle,pad=0.15", fc="white", ec=color, lw=0.6, alpha=0.9),
                zorder=4,
            )
    ax.plot(traj["com_x"], traj["com_y"], color=COM_COLOR, lw=1.5, label="CoM", zorder=3)
    ax.plot(traj["zmp_x"], traj["zmp_y"], color=ZMP_COLOR, lw=1.2, label="ZMP", zorder=2)
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Patch(facecolor=to_rgba(LEFT_COLOR, 0.25), edgecolor=LEFT_COLOR, label="left foot"),
        Patch(facecolor=to_rgba(RIGHT_COLOR, 0.25), edgecolor=RIGHT_COLOR, label="right foot"),
        Patch(facecolor="none", edgecolor=INITIAL_COLOR, lw=2.0, label="initial stance"),
    ]
    ax.legend(handles=handles, loc="best", fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.margins(0.05)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(True, lw=0.3)
    fig.tight_layout()
    return _save(fig, path_png)


def plot_velocities(
    traj: Mapping[str, np.ndarray], path_png, title: str = "CoM velocity in the robot frame"
) -> Path:
    """vx, vy (robot frame) and the yaw rate against their references; phases shaded."""
    t = np.asarray(traj["t"], dtype=float)
    vx, vy = robot_frame_velocity(traj)
    wz = yaw_rate(traj)
    rows = [
        (vx, traj.get("ref_vx"), "vx [m/s]", "tab:blue"),
        (vy, traj.get("ref_vy"), "vy [m/s]", "tab:red"),
        (wz, traj.get("ref_wz"), "yaw rate [rad/s]", "black"),
    ]
    fig = Figure(figsize=(9.0, 7.0))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, (value, ref, label, color) in zip(axes, rows):
        _shade_phases(ax, t, traj["support"])
        ax.plot(t, value, color=color, lw=1.3, label="CoM" if "yaw" not in label else "trunk")
        if ref is not None:
            ax.plot(t, ref, color="gray", lw=1.3, ls="--", label="reference")
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    if len(t) > 1:
        axes[-1].set_xlim(t[0], t[-1])
    fig.legend(handles=_phase_legend_handles(), loc="lower center", ncol=3, fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return _save(fig, path_png)


def plot_zmp_support(
    traj: Mapping[str, np.ndarray],
    footsteps: Mapping[str, np.ndarray] | None,
    foot: FootGeometry,
    path_png,
    title: str = "ZMP and the support polygon",
) -> Path:
    """ZMP x and y over time inside the support polygon's extent, and the ZMP margin.

    The band on the x (y) panel spans the support polygon's min..max x (y) at each tick; the
    bottom panel is the exact signed distance of the ZMP to the polygon (positive inside).
    """
    t = np.asarray(traj["t"], dtype=float)
    polys = tick_support_polygons(traj, footsteps, foot)
    lo = np.array([p.min(axis=0) for p in polys]).reshape(-1, 2)
    hi = np.array([p.max(axis=0) for p in polys]).reshape(-1, 2)
    zmp = np.column_stack([traj["zmp_x"], traj["zmp_y"]])
    margin = np.array([signed_distance_to_polygon(z, p) for z, p in zip(zmp, polys)])

    fig = Figure(figsize=(9.0, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    for k, (ax, name) in enumerate(zip(axes[:2], ("x", "y"))):
        _shade_phases(ax, t, traj["support"])
        ax.fill_between(
            t, lo[:, k], hi[:, k], step="mid", color="tab:olive", alpha=0.35,
            label="support polygon extent", zorder=1,
        )
        ax.plot(t, zmp[:, k], color=ZMP_COLOR, lw=1.3, label="ZMP", zorder=3)
        ax.plot(t, traj[f"com_{name}"], color=COM_COLOR, lw=1.0, ls=":", label="CoM", zorder=2)
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper left", fontsize=8)
    ax = axes[2]
    _shade_phases(ax, t, traj["support"])
    ax.plot(t, 1e3 * margin, color=ZMP_COLOR, lw=1.3, label="ZMP margin")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_ylabel("margin [mm]\n(>0 inside)")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=8)
    axes[0].set_title(f"{title} (min margin {1e3 * np.min(margin):.1f} mm)")
    axes[-1].set_xlabel("t [s]")
    if len(t) > 1:
        axes[-1].set_xlim(t[0], t[-1])
    fig.legend(handles=_phase_legend_handles(), loc="lower center", ncol=3, fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return _save(fig, path_png)


def plot_features(features_csv, path_png, cam=None, title: str = "Visual features") -> Path:
    """Like the thesis's Fig. 4.7-4.9: the corners' tracks in the image plane (pixels) from
    start to the desired features, and the feature errors over time (each coordinate and the
    norm)."""
    from vbdrake.parameters import CameraParameters

    cam = cam or CameraParameters()
    data = read_csv(features_csv)
    t = data["t"]
    vis = data["visible"] > 0.5
    f, cx, cy = cam.focal, 0.5 * cam.width, 0.5 * cam.height
    fig = Figure(figsize=(11, 4.5))
    ax1, ax2 = fig.subplots(1, 2)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    errs = []
    for i, c in enumerate(colours):
        u = data[f"u{i}"] * f + cx
        v = data[f"v{i}"] * f + cy
        ud, vd = data[f"ud{i}"][0] * f + cx, data[f"vd{i}"][0] * f + cy
        ax1.plot(u[vis], v[vis], ".", ms=2, color=c, label=f"corner {i}")
        ax1.plot(ud, vd, "x", ms=10, mew=2, color=c)
        if np.any(vis):  # the start: where the marker was first seen (a run may never see it)
            ax1.plot(u[vis][0], v[vis][0], "o", ms=6, mfc="none", color=c)
        errs += [data[f"u{i}"] - data[f"ud{i}"], data[f"v{i}"] - data[f"vd{i}"]]
        ax2.plot(t[vis], (data[f"u{i}"] - data[f"ud{i}"])[vis], color=c, lw=1, label=f"u{i} - u*{i}")
        ax2.plot(t[vis], (data[f"v{i}"] - data[f"vd{i}"])[vis], color=c, lw=1, ls="--")
    norm = np.linalg.norm(np.vstack(errs), axis=0)
    ax2.plot(t[vis], norm[vis], "k", lw=2, label="|s - s*|")
    ax1.set_xlim(0, cam.width); ax1.set_ylim(cam.height, 0)
    ax1.set_aspect("equal"); ax1.set_xlabel("u [px]"); ax1.set_ylabel("v [px]")
    ax1.set_title("image plane: start (o) to desired (x)")
    ax1.legend(fontsize=8, loc="lower right")
    ax2.set_xlabel("t [s]"); ax2.set_ylabel("error (normalized)"); ax2.grid(alpha=0.3)
    ax2.set_title("feature errors (u solid, v dashed)")
    ax2.legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    return _save(fig, path_png)


def feature_error_norm(data: Mapping) -> np.ndarray:
    """|s - s*| (normalized coordinates) per row of a ``features.csv`` table."""
    errs = [data[f"{a}{i}"] - data[f"{a}d{i}"] for i in range(4) for a in ("u", "v")]
    return np.linalg.norm(np.vstack(errs), axis=0)


def plot_servo_comparison(runs: Mapping, path_png, threshold: float | None = None,
                          title: str = "Coupled against decoupled") -> Path:
    """Like the thesis's Fig. 4.9: the CoM velocity profiles in x and y of each scheme (solid
    the first, dashed the others) and their feature-error norms over time. ``runs``: label ->
    folder holding that run's ``trajectory.csv`` and ``features.csv``."""
    fig = Figure(figsize=(11, 4.5))
    ax1, ax2 = fig.subplots(1, 2)
    styles = ["-", "--", ":", "-."]
    for k, (label, folder) in enumerate(runs.items()):
        folder = Path(folder)
        traj = read_trajectory(folder / "trajectory.csv")
        feat = read_csv(folder / "features.csv")
        ls = styles[k % len(styles)]
        ax1.plot(traj["t"], traj["comd_x"], color="tab:blue", ls=ls, lw=1.2, label=f"{label} vx")
        ax1.plot(traj["t"], traj["comd_y"], color="tab:red", ls=ls, lw=1.2, label=f"{label} vy")
        vis = feat["visible"] > 0.5
        ax2.plot(feat["t"][vis], feature_error_norm(feat)[vis], color="k", ls=ls, lw=1.5,
                 label=label)
    if threshold is not None:
        ax2.axhline(threshold, color="tab:green", lw=1, label=f"threshold {threshold:g}")
    ax1.set_xlabel("t [s]"); ax1.set_ylabel("CoM velocity [m/s]"); ax1.grid(alpha=0.3)
    ax1.set_title("velocity profiles (x blue, y red)")
    ax1.legend(fontsize=8, ncol=2)
    ax2.set_yscale("log")
    ax2.set_xlabel("t [s]"); ax2.set_ylabel("|s - s*| (normalized)"); ax2.grid(alpha=0.3)
    ax2.set_title("feature error")
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, path_png)
