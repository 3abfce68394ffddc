"""Benchmark the KinectFusion pipeline (vbdrake.perception.tsdf, numpy + OpenCV primitives)
against OpenCV 5's own TSDF volume and ICP odometry (cv2.Volume, cv2.Odometry), on the
same recorded stereo frames of a reconstruct scenario, at equal voxel size.

    python benchmarks/bench_reconstruction.py [--scenario reconstruct-floor]
        [--set KEY=VALUE ...] [--frames N] [--repeat R] [--frames-file PATH] [--hash]

It runs the scenario's diagram once with ``reconstruction.record_frames`` on, keeps the
stereo depth of every frame (the StereoDepth output, the same input for both), then replays
the frames through:

- ``vbdrake``: filter, ICP (frame to model), fusion with cos(theta)/D weights, raycast;
- ``opencv``: cv2.Odometry (depth ICP, frame to model on the raycast depth), cv2.Volume
  integrate and raycast (TSDF, the same box, voxel size and truncation);
- both again with the true camera poses (fusion and raycast only: no tracking);
- with ``--hash``, OpenCV's hashed TSDF (cv2.VolumeType_HashTSDF) as well.

Stereo (the scenario's matcher, :func:`vbdrake.perception.stereo.depth_from_pair`) is timed on
the recorded grey pairs and is the same for every variant. Printed per variant: the median
per-frame time of each stage (stereo, filter = bilateral filter and pyramid, track = ICP or
cv2.Odometry, integrate, raycast), the per-frame total with stereo (median and p95 over the
frames), mean and 95th-percentile surface error and completeness in the region of interest
(the scenario's metrics), and the ATE. With ``--repeat R`` the timed replays run R times,
the variants alternating, and each figure is the median over the runs of the per-run
medians (the accuracy is the same in every run). The load average is printed first: the
machine is shared. ``--frames-file`` keeps the recorded frames in a pickle (recorded once,
then reused).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np


def record(scenario):
    from pydrake.systems.analysis import Simulator

    from vbdrake.scenario.build import build

    built = build(scenario, None)
    sim = Simulator(built.diagram)
    sim.Initialize()
    sim.AdvanceTo(scenario.duration)
    return built.systems["recorder"].frames, built.systems["stereo"].stereo_ms


def stereo_times(frames, scenario) -> list[float]:
    """ms per frame of the stereo stage on the recorded grey pairs (what StereoDepth times)."""
    from vbdrake.perception import experiment as rx
    from vbdrake.perception import stereo as st

    cfg = scenario.reconstruction
    block = cfg.noisy_block_size if cfg.camera_noise else cfg.block_size
    matcher = st.make_matcher(cfg.matcher, block, cfg.min_disparity, cfg.num_disparities)
    cam = scenario.robot.camera
    fx = st.intrinsics_of(cam).fx
    out = []
    for f in frames:
        t0 = time.perf_counter()
        st.depth_from_pair(matcher, f["left"], f["right"], cfg, fx, cam.baseline)
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def surface_metrics(points, frames, scenario, volume_like):
    from scipy.spatial import cKDTree

    from vbdrake.perception import experiment as rx
    from vbdrake.perception import scenes

    cfg = scenario.reconstruction
    intr = st.intrinsics_of(scenario.robot.camera)
    boxes = scenes.scene_boxes(cfg)
    roi = rx.region_of_interest(points, frames, intr, cfg.roi_distance)
    d = np.abs(scenes.scene_signed_distance(points[roi], boxes))
    lo, hi = volume_like
    P, _ = scenes.sample_scene_surface(boxes, (lo[0], hi[0]), (lo[1], hi[1]), 0.01)
    P = P[np.all((P >= lo) & (P <= hi), axis=1)]
    roi_P = rx.region_of_interest(P, frames, intr, cfg.roi_distance, occlusion_tolerance=0.01)
    dd, _ = cKDTree(points).query(P[roi_P], distance_upper_bound=cfg.completeness_tolerance)
    return float(np.mean(d)), float(np.percentile(d, 95)), float(np.mean(np.isfinite(dd)))


def run_ours(frames, scenario, tracked: bool):
    from vbdrake.perception import experiment as rx
    from vbdrake.perception import tsdf
    from vbdrake.perception.mesh import volume_mesh

    cfg = scenario.reconstruction
    intr = st.intrinsics_of(scenario.robot.camera)
    lo, hi = rx.volume_bounds(scenario)
    vol = tsdf.TsdfVolume(lo, hi, cfg.voxel_size, cfg.truncation, cfg.max_weight)
    kf = tsdf.KinectFusion(intr, vol, frames[0]["X_WC"], sigma_depth=cfg.bilateral_sigma_depth,
                           sigma_px=cfg.bilateral_sigma_px, diameter=cfg.bilateral_diameter,
                           icp_iterations=cfg.icp_iterations, icp_distance=cfg.icp_distance,
                           icp_angle=math.radians(cfg.icp_angle_deg), track_level=cfg.track_level)
    times, errs = [], []
    for f in frames:
        if not tracked:  # fusion and raycast at the true pose
            kf.X_WC = f["X_WC"]
            kf.model = None
            kf._X_prev = None
        t0 = time.perf_counter()
        r = kf.process(f["depth_stereo"])
        wall = 1e3 * (time.perf_counter() - t0)
        t = r.times_ms
        times.append({"filter": t.get("preprocess", 0.0), "track": t.get("icp", 0.0),
                      "integrate": t.get("integrate", 0.0), "raycast": t.get("raycast", 0.0),
                      "wall": wall})
        errs.append(np.linalg.norm(r.X_WC[:3, 3] - f["X_WC"][:3, 3]))
    V, _ = volume_mesh(vol, cfg.min_fused_weight)
    return times, V, float(np.sqrt(np.mean(np.square(errs)))), (vol.origin, vol.upper)


def run_opencv(frames, scenario, tracked: bool, hashed: bool = False):
    import cv2

    from vbdrake.perception import experiment as rx

    cfg = scenario.reconstruction
    intr = st.intrinsics_of(scenario.robot.camera)
    lo, hi = rx.volume_bounds(scenario)
    res = np.ceil((hi - lo) / cfg.voxel_size).astype(int) + 1
    kind = cv2.VolumeType_HashTSDF if hashed else cv2.VolumeType_TSDF
    s = cv2.VolumeSettings(kind)
    s.setVoxelSize(cfg.voxel_size)
    s.setTsdfTruncateDistance(cfg.truncation)
    if not hashed:  # a hashed volume grows in units of 16^3 voxels wherever it sees
        s.setVolumeResolution(res.astype(np.int32))
    pose = np.eye(4, dtype=np.float32)
    pose[:3, 3] = lo
    s.setVolumePose(pose)
    s.setDepthFactor(1.0)
    s.setMaxDepth(cfg.max_depth)
    s.setMaxWeight(64)
    K = intr.K.astype(np.float32)
    for setter in (s.setCameraIntegrateIntrinsics, s.setCameraRaycastIntrinsics):
        setter(K)
    s.setIntegrateWidth(intr.width)
    s.setIntegrateHeight(intr.height)
    s.setRaycastWidth(intr.width)
    s.setRaycastHeight(intr.height)
    vol = cv2.Volume(kind, s)
    os_ = cv2.OdometrySettings()
    os_.setCameraMatrix(K)
    os_.setMaxDepth(cfg.max_depth)
    odo = cv2.Odometry(cv2.OdometryType_DEPTH, os_, cv2.OdometryAlgoType_FAST)
    X = frames[0]["X_WC"].copy()
    model_depth = None
    times, errs, failures = [], [], 0
    for f in frames:
        depth = np.nan_to_num(f["depth_stereo"], nan=0.0).astype(np.float32)
        t0 = time.perf_counter()
        if tracked and model_depth is not None:
            src = cv2.OdometryFrame(depth=depth)
            dst = cv2.OdometryFrame(depth=model_depth)
            odo.prepareFrames(src, dst)
            ok, Rt = odo.compute(src, dst)
            if ok:
                X = X @ np.asarray(Rt, float)  # Rt maps the current camera into the model's
            else:
                failures += 1
        elif not tracked:
            X = f["X_WC"].copy()
        t1 = time.perf_counter()
        vol.integrate(depth, X.astype(np.float32))
        t2 = time.perf_counter()
        points, _ = vol.raycast(X.astype(np.float32))
        model_depth = np.ascontiguousarray(np.asarray(points)[..., 2], np.float32)
        model_depth[~np.isfinite(model_depth)] = 0.0
        t3 = time.perf_counter()
        times.append({"filter": 0.0, "track": 1e3 * (t1 - t0), "integrate": 1e3 * (t2 - t1),
                      "raycast": 1e3 * (t3 - t2), "wall": 1e3 * (t3 - t0)})
        errs.append(np.linalg.norm(X[:3, 3] - f["X_WC"][:3, 3]))
    pts, _ = vol.fetchPointsNormals()
    P = np.asarray(pts).reshape(-1, np.asarray(pts).shape[-1])[:, :3].astype(np.float64)
    P = P[np.all(np.isfinite(P), axis=1)]
    return times, P, float(np.sqrt(np.mean(np.square(errs)))), (lo, hi), failures


STAGES = ("filter", "track", "integrate", "raycast")


def main(argv=None) -> int:
    import os
    import pickle

    from vbdrake.scenarios import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="reconstruct-floor")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--frames", type=int, default=0, help="use the first N frames (0: all)")
    ap.add_argument("--hash", action="store_true", help="also OpenCV's hashed TSDF (HashTSDF)")
    ap.add_argument("--repeat", type=int, default=1, help="timed replays per variant")
    ap.add_argument("--frames-file", default="", help="pickle of the recorded frames (reused)")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario, ["reconstruction.record_frames=true"] + args.set)
    cfg = sc.reconstruction
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")
    t0 = time.perf_counter()
    if args.frames_file and os.path.exists(args.frames_file):
        with open(args.frames_file, "rb") as fh:
            frames = pickle.load(fh)
        how = f"loaded from {args.frames_file}"
    else:
        frames, _ = record(sc)
        how = f"recorded in {time.perf_counter() - t0:.1f} s"
        if args.frames_file:
            with open(args.frames_file, "wb") as fh:
                pickle.dump(frames, fh)
    if args.frames:
        frames = frames[: args.frames]
    print(f"{sc.name}: {len(frames)} frames {how}; {cfg.width}x{cfg.height}, voxel "
          f"{1e3 * cfg.voxel_size:.1f} mm, truncation {1e3 * cfg.truncation:.0f} mm, "
          f"stereo {cfg.matcher}")
    variants = [("vbdrake", True), ("opencv", True), ("vbdrake", False), ("opencv", False)]
    if args.hash:
        variants += [("opencv-hash", True), ("opencv-hash", False)]
    runs = {v: [] for v in variants}  # per run: (stereo ms, stage dicts) per frame
    accuracy = {}
    for rep in range(args.repeat):
        for v in variants:
            name, tracked = v
            stereo = stereo_times(frames, sc)
            if name == "vbdrake":
                times, P, ate, box = run_ours(frames, sc, tracked)
                extra = ""
            else:
                times, P, ate, box, failures = run_opencv(frames, sc, tracked, name == "opencv-hash")
                extra = f", odometry failures {failures}" if tracked else ""
            runs[v].append((stereo, times))
            if rep == 0:
                accuracy[v] = (surface_metrics(P, frames, sc, box), ate, extra)
    print(f"per-frame medians in ms over {len(frames)} frames, median of {args.repeat} run(s); "
          f"total = stereo + the whole replay call of each frame (the stages and the rest)")
    print(f"{'variant':24s} {'stereo':>6s} {'filter':>6s} {'track':>6s} {'integr':>6s} "
          f"{'raycst':>6s} | {'total':>6s} {'p95':>6s} | surface error mean, p95 (mm), "
          f"completeness, ATE (mm)")
    for v in variants:
        name, tracked = v
        per_run = []
        for stereo, times in runs[v]:
            total = [s_ + t["wall"] for s_, t in zip(stereo, times)]
            per_run.append([np.median(stereo)] + [np.median([t[k] for t in times]) for k in STAGES]
                           + [np.median(total), np.percentile(total, 95)])
        m = np.median(np.array(per_run), axis=0)
        (err, p95, comp), ate, extra = accuracy[v]
        label = f"{name} ({'ICP poses' if tracked else 'true poses'})"
        print(f"{label:24s} " + " ".join(f"{x:6.1f}" for x in m[:5]) + f" | {m[5]:6.1f} {m[6]:6.1f} | "
              f"{1e3 * err:5.2f} {1e3 * p95:5.2f}, {100 * comp:5.1f} %, {1e3 * ate:5.1f}{extra}")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
