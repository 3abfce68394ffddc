"""The reconstruction's evaluation (thesis ch. 6.2, Figs. 6.2-6.4): the stereo head on the
walking robot reconstructs the ground ahead while the robot walks
(``perception: [!StereoTsdf {evaluate: true}]``, :mod:`vbdrake.perception.task`), and the
run measures it against the scene's true geometry.

Files (beside the walking ones): ``metrics.json`` with the reconstruction metrics,
``heightmap.npz`` (``x`` (nx,), ``y`` (ny,), ``z`` (ny, nx) world, NaN unknown),
``surface.ply`` (the zero level set), ``camera_trajectory.csv`` (true and tracked),
``reconstruction.png`` (Fig. 6.2: the left image, the disparity, the raycast surface),
``heightmap.png`` and ``tracking.png``.

The metrics, all against the scene's true geometry (:mod:`vbdrake.perception.scenes`):
``surface_error_mean_m`` / ``_p95_m``: distance of the mesh vertices inside the region of
interest (seen within ``roi_distance`` of the camera in some frame) to the true surface;
``completeness``: fraction of the true surface inside the region of interest with a mesh
vertex within ``completeness_tolerance``; ``ate_rmse_m``: RMS distance between the tracked and
the true optical centres over all frames (no alignment: both start from the same pose);
``stereo_bad_pixel_rate``: matched pixels off by more than 1 px from the true disparity
(median over frames); ``stereo_ms``, ``icp_ms``, ``integrate_ms``, ``raycast_ms``: medians
per frame (``preprocess_ms`` and ``pipeline_ms`` too).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from vbdrake.perception import scenes
from vbdrake.perception import stereo as st
from vbdrake.perception.config import ReconstructionConfig


def intrinsics_of(cam) -> st.Intrinsics:
    """The intrinsics of the camera model (:func:`vbdrake.perception.stereo.intrinsics_of`)."""
    return st.intrinsics_of(cam)


def initial_camera_pose(scenario) -> np.ndarray:
    """X_WC of the left camera at t = 0 (the robot standing at its initial CoM)."""
    cam = scenario.robot.camera
    com = [scenario.initial_com[0], scenario.initial_com[1], scenario.walking.com_height]
    return st.X_WH_from_com(com, scenario.initial_yaw, cam) @ st.X_HC(cam, "left")


def volume_bounds(scenario) -> tuple[np.ndarray, np.ndarray]:
    """The TSDF's box: the ground the camera sees within ``max_depth`` along the walk
    (forward along the initial yaw), from the floor to above the highest box."""
    cfg, cam = scenario.reconstruction, scenario.robot.camera
    h = scenario.walking.com_height + cam.mount_z  # the optical centres above the floor
    reach = math.sqrt(max(cfg.max_depth ** 2 - h ** 2, 0.25))
    pitch = cam.pitch
    half_fov = cam.fov_y / 2
    near = h / math.tan(min(pitch + half_fov, math.radians(89.0)))
    half_w = cfg.max_depth * cam.width / cam.height * math.tan(half_fov)
    x0, y0 = scenario.initial_com
    c, s = math.cos(scenario.initial_yaw), math.sin(scenario.initial_yaw)
    fwd0 = cam.mount_x + near - 0.3
    fwd1 = cam.mount_x + cfg.travel + reach
    corners = np.array([[x0 + c * f - s * w, y0 + s * f + c * w] for f in (fwd0, fwd1)
                        for w in (-half_w, half_w)])
    top = max([b.center[2] + b.size[2] / 2 for b in scenes.scene_boxes(scenario.scene)] + [0.0])
    m = cfg.volume_margin
    lo = np.array([corners[:, 0].min() - m, corners[:, 1].min() - m, -m])
    hi = np.array([corners[:, 0].max() + m, corners[:, 1].max() + m, top + m])
    lo[1] = max(lo[1], -1.6)
    hi[1] = min(hi[1], 1.6)
    return lo, hi


# ----------------------------------------------------------------------------------------
# Evaluation against the true scene
# ----------------------------------------------------------------------------------------
def region_of_interest(points: np.ndarray, frames: list[dict], intr: st.Intrinsics,
                       roi_distance: float, occlusion_tolerance: float | None = None,
                       every: int = 1) -> np.ndarray:
    """Points (N, 3) seen by the left camera within ``roi_distance`` in at least one frame:
    inside the image, in front, closer than roi_distance, and (when occlusion_tolerance is
    given) not hidden: their z-depth within that tolerance of the true depth map."""
    seen = np.zeros(len(points), bool)
    half = intr.at_level(1)
    for f in frames[::every]:
        X = f["X_WC"]
        p_C = (points - X[:3, 3]) @ X[:3, :3]
        z = p_C[:, 2]
        cand = (~seen) & (z > 0.05) & (np.linalg.norm(p_C, axis=1) <= roi_distance)
        if not cand.any():
            continue
        i = np.flatnonzero(cand)
        u = np.rint(half.fx * p_C[i, 0] / z[i] + half.cx).astype(int)
        v = np.rint(half.fy * p_C[i, 1] / z[i] + half.cy).astype(int)
        ok = (u >= 0) & (u < half.width) & (v >= 0) & (v < half.height)
        i, u, v = i[ok], u[ok], v[ok]
        if occlusion_tolerance is not None:
            zt = f["depth_true_half"][v, u]
            vis = np.abs(zt - z[i]) <= occlusion_tolerance
            i = i[vis]
        seen[i] = True
    return seen


def evaluate(scenario, built) -> dict:
    """Metrics and the arrays the output files need."""
    from scipy.spatial import cKDTree

    from vbdrake.perception.mesh import volume_mesh

    cfg = scenario.reconstruction
    intr = intrinsics_of(scenario.robot.camera)
    est = built.systems["tsdf_estimator"]
    rec = built.systems["recorder"]
    stereo = built.systems["stereo"]
    hist = est.history
    frames = rec.frames
    vol = est.pipeline.volume
    boxes = scenes.scene_boxes(scenario.scene)
    V, T = volume_mesh(vol, cfg.min_fused_weight)
    metrics = {"frames": len(hist), "frames_rejected": int(sum(not h["accepted"] for h in hist)),
               "rejections": sorted({h["reason"] for h in hist if not h["accepted"]}),
               "voxel_size_m": cfg.voxel_size, "volume_shape": list(vol.shape),
               "mesh_vertices": int(len(V)), "camera_noise": bool(cfg.camera_noise),
               "matcher": cfg.matcher}
    # Tracking: match estimator frames to recorder frames by capture time.
    true_by_t = {round(f["t"], 6): f["X_WC"] for f in frames}
    pairs = [(h["X_WC"], true_by_t[round(h["t"], 6)]) for h in hist if round(h["t"], 6) in true_by_t]
    err = np.array([np.linalg.norm(a[:3, 3] - b[:3, 3]) for a, b in pairs]) if pairs else np.array([np.nan])
    metrics["ate_rmse_m"] = float(np.sqrt(np.mean(err ** 2)))
    metrics["ate_max_m"] = float(np.max(err))
    p_true = np.array([b[:3, 3] for _, b in pairs]) if pairs else np.zeros((1, 3))
    metrics["camera_travel_m"] = float(np.linalg.norm(p_true[-1, :2] - p_true[0, :2]))
    # Surface error and completeness inside the region of interest.
    roi_V = region_of_interest(V, frames, intr, cfg.roi_distance, None) if len(V) else np.zeros(0, bool)
    dist = np.abs(scenes.scene_signed_distance(V[roi_V], boxes)) if roi_V.any() else np.array([np.nan])
    metrics["surface_error_mean_m"] = float(np.mean(dist))
    metrics["surface_error_p95_m"] = float(np.percentile(dist, 95))
    metrics["surface_points_roi"] = int(roi_V.sum())
    lo, hi = vol.origin, vol.upper
    P, _ = scenes.sample_scene_surface(boxes, (lo[0], hi[0]), (lo[1], hi[1]), spacing=0.01)
    inside = np.all((P >= lo) & (P <= hi), axis=1)
    P = P[inside]
    roi_P = region_of_interest(P, frames, intr, cfg.roi_distance, occlusion_tolerance=0.01)
    if roi_P.any() and len(V):
        d, _ = cKDTree(V).query(P[roi_P], distance_upper_bound=cfg.completeness_tolerance)
        metrics["completeness"] = float(np.mean(np.isfinite(d)))
    else:
        metrics["completeness"] = 0.0
    metrics["roi_true_surface_samples"] = int(roi_P.sum())
    # Stereo.
    bad = [f["bad_pixel_rate"] for f in frames if np.isfinite(f["bad_pixel_rate"])]
    metrics["stereo_bad_pixel_rate"] = float(np.median(bad)) if bad else math.nan
    metrics["stereo_density"] = float(np.median([f["stereo_density"] for f in frames])) if frames else 0.0

    def med(key):
        vals = [h["times_ms"][key] for h in hist if key in h["times_ms"]]
        return float(np.median(vals)) if vals else math.nan

    metrics["stereo_ms"] = float(np.median(stereo.stereo_ms)) if stereo.stereo_ms else math.nan
    for key in ("preprocess", "icp", "integrate", "raycast"):
        metrics[f"{key}_ms"] = med(key)
    per_frame = [sum(h["times_ms"].values()) for h in hist if "icp" in h["times_ms"]]
    metrics["pipeline_ms"] = float(metrics["stereo_ms"] + np.median(per_frame)) if per_frame else math.nan
    # Stairs: each tread's height in the height map.
    hm = est.pipeline.volume.heightmap(cfg.heightmap_cell, cfg.min_fused_weight)
    if scenario.scene.terrain == "stairs":
        metrics["step_heights"] = step_heights(hm, scenario.scene.stairs)
    return {"metrics": metrics, "mesh": (V, T), "heightmap": hm, "pairs": pairs,
            "roi_vertices": roi_V}


def step_heights(hm, s) -> list[dict]:
    """Per step of the stairs ``s`` (:class:`~vbdrake.perception.config.StairsConfig`): the true
    tread height and the median of the height map over the tread (its central 60 % in x,
    |y| < 0.3 m), with the number of known cells."""
    x, y, z = hm
    out = []
    for i in range(s.count):
        xa = s.start + (i + 0.2) * s.run
        xb = s.start + (i + 0.8) * s.run
        sel_x = (x >= xa) & (x <= xb)
        sel_y = np.abs(y) <= min(0.3, s.width / 2 - 0.05)
        cells = z[np.ix_(sel_y, sel_x)]
        known = np.isfinite(cells)
        true = (i + 1) * s.rise
        meas = float(np.median(cells[known])) if known.any() else math.nan
        out.append({"step": i, "true_height_m": true, "height_m": meas,
                    "error_m": meas - true, "known_cells": int(known.sum()),
                    "cells": int(cells.size)})
    return out


# ----------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------
def write_outputs(out: Path, scenario, built, ev: dict, meshcat=None) -> None:
    from vbdrake.perception.mesh import write_ply

    V, T = ev["mesh"]
    write_ply(out / "surface.ply", V, T)
    x, y, z = ev["heightmap"]
    np.savez_compressed(out / "heightmap.npz", x=x, y=y, z=z)
    with open(out / "camera_trajectory.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "accepted", "x_est", "y_est", "z_est", "x_true", "y_true", "z_true"])
        hist = built.systems["tsdf_estimator"].history
        true_by_t = {round(f["t"], 6): f["X_WC"] for f in built.systems["recorder"].frames}
        for h in hist:
            Xt = true_by_t.get(round(h["t"], 6))
            pt = Xt[:3, 3] if Xt is not None else [math.nan] * 3
            w.writerow([f"{h['t']:.4f}", int(h["accepted"]), *[f"{v:.6f}" for v in h["X_WC"][:3, 3]],
                        *[f"{v:.6f}" for v in pt]])
    plot_reconstruction(out / "reconstruction.png", scenario, built, ev)
    plot_heightmap(out / "heightmap.png", ev["heightmap"], scenario)
    plot_tracking(out / "tracking.png", ev)
    if meshcat is not None:
        draw_mesh(meshcat, V, T)


def draw_mesh(meshcat, V: np.ndarray, T: np.ndarray, path: str = "/reconstruction/surface") -> None:
    from pydrake.geometry import Rgba

    if len(T) == 0:
        return
    meshcat.SetTriangleMesh(path, np.asfortranarray(V.T), np.asfortranarray(T.T.astype(np.int32)),
                            Rgba(0.2, 0.6, 0.9, 1.0))


def _shade(normals: np.ndarray, light=(-0.6, 0.25, 0.75)) -> np.ndarray:
    l = np.asarray(light) / np.linalg.norm(light)
    s = np.clip(np.nan_to_num(normals @ l, nan=0.0), 0, 1)
    return s


def plot_reconstruction(path, scenario, built, ev) -> None:
    """Fig. 6.2: the left image and the disparity of the last frame, the surface predicted
    from the last pose (raycast, shaded by its normals) and the mesh seen from above."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec = built.systems["recorder"]
    est = built.systems["tsdf_estimator"]
    stereo_frame = None
    ctx_frames = rec.frames
    fig, ax = plt.subplots(2, 2, figsize=(11, 8.2))
    last = est.pipeline.prediction
    sf = built.systems["stereo"].last_frame
    if sf is not None and sf.left is not None:
        ax[0, 0].imshow(sf.left, cmap="gray", vmin=0, vmax=255)
        im = ax[0, 1].imshow(sf.disparity, cmap="viridis")
        fig.colorbar(im, ax=ax[0, 1], fraction=0.035, label="disparity (px)")
    ax[0, 0].set_title("left image (last frame)")
    ax[0, 1].set_title(f"disparity ({scenario.reconstruction.matcher})")
    if last is not None:
        ax[1, 0].imshow(_shade(last.normals), cmap="gray", vmin=0, vmax=1)
    ax[1, 0].set_title("surface predicted by the raycast (shaded normals)")
    V, T = ev["mesh"]
    if len(V):
        c = ax[1, 1].tripcolor(V[:, 0], V[:, 1], T, V[:, 2], shading="gouraud", cmap="terrain")
        fig.colorbar(c, ax=ax[1, 1], fraction=0.035, label="z (m)")
        P = np.array([b[:3, 3] for _, b in ev["pairs"]]) if ev["pairs"] else np.zeros((0, 3))
        if len(P):
            ax[1, 1].plot(P[:, 0], P[:, 1], "k-", lw=1, label="camera (true)")
            ax[1, 1].legend(loc="lower left", fontsize=8)
        ax[1, 1].set_aspect("equal")
        ax[1, 1].set_xlabel("x (m)")
        ax[1, 1].set_ylabel("y (m)")
    ax[1, 1].set_title("zero level set of the TSDF, from above")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xticks([])
        a.set_yticks([])
    m = ev["metrics"]
    fig.suptitle(f"{scenario.name}: surface error {1e3 * m['surface_error_mean_m']:.1f} mm mean, "
                 f"completeness {100 * m['completeness']:.0f} %, ATE {1e3 * m['ate_rmse_m']:.1f} mm")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_heightmap(path, hm, scenario) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, y, z = hm
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [2, 1]})
    im = ax[0].imshow(z, origin="lower", extent=[x[0], x[-1], y[0], y[-1]], cmap="terrain",
                      interpolation="nearest")
    fig.colorbar(im, ax=ax[0], label="z (m)")
    ax[0].set_xlabel("x (m)")
    ax[0].set_ylabel("y (m)")
    ax[0].set_title("height map (white: unknown)")
    j = int(np.argmin(np.abs(y)))
    ax[1].plot(x, z[j], "b.-", ms=2, label="height map, y = 0")
    cfg = scenario.reconstruction
    xs = np.linspace(x[0], x[-1], 800)
    zt = np.zeros_like(xs)
    for b in scenes.scene_boxes(scenario.scene):
        sd = np.abs(np.column_stack([xs - b.center[0], np.full_like(xs, -b.center[1])]) @ b.R_WB()[:2, :2])
        inside = (sd[:, 0] <= b.size[0] / 2) & (sd[:, 1] <= b.size[1] / 2)
        zt = np.where(inside, np.maximum(zt, b.center[2] + b.size[2] / 2), zt)
    ax[1].plot(xs, zt, "k-", lw=1, label="true")
    ax[1].set_xlabel("x (m)")
    ax[1].set_ylabel("z (m)")
    ax[1].legend(fontsize=8)
    ax[1].set_title("profile at y = 0")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_tracking(path, ev) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = ev["pairs"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    if pairs:
        E = np.array([a[:3, 3] for a, _ in pairs])
        G = np.array([b[:3, 3] for _, b in pairs])
        ax[0].plot(G[:, 0], G[:, 1], "k-", label="true")
        ax[0].plot(E[:, 0], E[:, 1], "r.", ms=3, label="ICP")
        ax[0].set_xlabel("x (m)")
        ax[0].set_ylabel("y (m)")
        ax[0].legend(fontsize=8)
        ax[0].set_title("left camera, from above")
        err = E - G
        for k, name in enumerate("xyz"):
            ax[1].plot(1e3 * err[:, k], label=name)
        ax[1].set_xlabel("frame")
        ax[1].set_ylabel("tracked - true (mm)")
        ax[1].legend(fontsize=8)
        ax[1].set_title(f"ATE RMSE {1e3 * ev['metrics']['ate_rmse_m']:.1f} mm")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
