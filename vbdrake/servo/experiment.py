"""The visual servo's run (thesis ch. 4): the desired features s* (detected in the image
rendered at the goal pose, on the reduced robot or the humanoid), the decoupled scheme's walking
parameters, what a run measures (convergence, final pose, the detector's corner error against
the true projection) and ``features.csv``; vs-compare's two runs side by side. The diagram is
the scenario's build (:mod:`vbdrake.servo.task`)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from vbdrake.geometry import rot_z
from vbdrake.parameters import CameraParameters
from vbdrake.servo.features import (
    FeatureMeasurement,
    add_poster,
    detect_corners,
    features_from_corners,
)
from vbdrake.servo.model import camera_pose, project, rotate_features
from vbdrake.values import pose_from_vector

RENDERER = "vtk"


def _core(cam: CameraParameters):
    return RenderCameraCore(RENDERER, CameraInfo(cam.width, cam.height, cam.fov_y),
                            ClippingRange(0.05, 30.0), RigidTransform())


def render_image(add_scene, R_WC, p_WC, cam: CameraParameters) -> np.ndarray:
    """The colour image (H, W, 4) that a camera of ``cam``'s intrinsics (``CameraInfo(w, h,
    fov_y)``) at (R_WC, p_WC) sees of the geometry ``add_scene(scene_graph)`` registers."""
    b = DiagramBuilder()
    sg = b.AddSystem(SceneGraph())
    sg.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    add_scene(sg)
    core = _core(cam)
    sensor = b.AddSystem(RgbdSensor(sg.world_frame_id(),
                                    RigidTransform(RotationMatrix(R_WC), p_WC),
                                    ColorRenderCamera(core, False),
                                    DepthRenderCamera(core, DepthRange(0.06, 29.0))))
    b.Connect(sg.get_query_output_port(), sensor.query_object_input_port())
    d = b.Build()
    ctx = d.CreateDefaultContext()
    return np.asarray(sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(ctx)).data)


def desired_features(scenario, cam: CameraParameters, with_depths: bool = False):
    """s*: the features the detector finds in the image rendered from the goal pose (and their
    depths Z* by PnP with ``with_depths``)."""
    cfg = scenario.servo
    poster = scenario.scene.posters[0]
    R, p = camera_pose(cfg.goal[:2], cfg.goal[2], cam, scenario.walking.com_height)
    rgb = render_image(lambda sg: add_poster(sg, poster), R, p, cam)
    corners = detect_corners(rgb, poster.marker_id)
    if corners is None:
        raise ValueError(not_visible(cfg.goal, poster, cam))
    s, Z = features_from_corners(corners, cam, poster.marker_size)
    return (s, Z) if with_depths else s


def not_visible(goal, poster, cam: CameraParameters, on_head: bool = False) -> str:
    """The error of a target the camera does not detect from the goal pose (names what it
    depends on: the poster, the camera model ``robot.camera``, and where the camera is: its
    mount and pitch above the CoM at walking.com_height, or ``on_head``, the humanoid's head
    camera frame)."""
    where = ("on the humanoid's head (its camera frame)" if on_head else
             f"pitch {cam.pitch:g} rad, mount_x {cam.mount_x:g}, mount_y {cam.mount_y:g}, "
             f"mount_z {cam.mount_z:g} m from the CoM at walking.com_height")
    return (f"servo.goal {list(goal)}: the target is not visible from the goal pose (the first "
            f"poster, scene.posters[0]: center {poster.center}, yaw {poster.yaw:g}, size "
            f"{poster.size:g}, marker_fraction {poster.marker_fraction:g}; the camera "
            f"robot.camera: width {cam.width}, height {cam.height} px, fov_y {cam.fov_y:g} "
            f"rad, {where})")


def decoupled_walking(params, cfg):
    """The decoupled scheme's walking parameters: ``params`` with the servo's
    ``decoupled_footstep_velocity_weight`` and ``decoupled_velocity_weight``."""
    import dataclasses as dc

    vw = params.velocity_weight if cfg.decoupled_velocity_weight is None else cfg.decoupled_velocity_weight
    return dc.replace(params, footstep_velocity_weight=cfg.decoupled_footstep_velocity_weight,
                      velocity_weight=vw)


def _head_camera(builder, plant, scene_graph, cam: CameraParameters):
    """An RgbdSensor at the humanoid's left camera frame on its head, with the servo camera's
    intrinsics (those the FeatureEstimator normalizes with)."""
    from vbdrake.control import humanoid_model as hm
    from vbdrake.head import add_body_cameras

    return add_body_cameras(builder, plant, scene_graph,
                            CameraInfo(cam.width, cam.height, cam.fov_y),
                            {"camera": hm.LEFT_CAMERA})["camera"]


def _humanoid_scene(scenario, builder, poster):
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

    from vbdrake.control import humanoid_model as hm

    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=scenario.robot.plant_time_step, discrete_contact_approximation="lagged"),
        builder)
    hm.add_humanoid(plant)
    hm.add_ground(plant)
    plant.Finalize()
    plant.set_name("plant")
    sg.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    add_poster(sg, poster)
    return plant, sg


def humanoid_desired_features(scenario, cam: CameraParameters, goal=None, poster=None,
                              z: float = 0.0):
    """(s*, Z*): what the humanoid's head camera sees standing at the goal pose (x, y, yaw;
    default the servo task's) with its soles at height ``z``, of ``poster`` (default the
    scene's first)."""
    from vbdrake.control import humanoid_model as hm

    goal = list(scenario.servo.goal if goal is None else goal)
    poster = scenario.scene.posters[0] if poster is None else poster
    b = DiagramBuilder()
    plant, sg = _humanoid_scene(scenario, b, poster)
    sensor = _head_camera(b, plant, sg, cam)
    d = b.Build()
    ctx = d.CreateDefaultContext()
    plant_ctx = plant.GetMyContextFromRoot(ctx)
    hm.set_standing_pose(plant, plant_ctx, *goal, z=z)
    rgb = np.asarray(sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(ctx)).data)
    corners = detect_corners(rgb, poster.marker_id)
    if corners is None:
        raise ValueError(not_visible(goal, poster, cam, on_head=True))
    s, Z = features_from_corners(corners, cam, poster.marker_size)
    # As the FeatureStabilizer presents the measured ones: in the model camera's orientation.
    R_WA = plant.GetFrameByName(hm.LEFT_CAMERA).CalcPoseInWorld(plant_ctx).rotation().matrix()
    R_WB = rot_z(goal[2]) @ cam.R_MC()
    return rotate_features(s, Z, R_WB.T @ R_WA)


def write_features(path: Path, t, data, s_star) -> None:
    """features.csv from a log of FeatureMeasurement's named vectors (13, n)."""
    s_log, _, visible = FeatureMeasurement.unpack_log(data)
    n = min(len(t), data.shape[1])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        head = ["t"] + [f"{a}{i}" for i in range(4) for a in ("u", "v")]
        head += [f"{a}d{i}" for i in range(4) for a in ("u", "v")] + ["visible"]
        w.writerow(head)
        sd = np.asarray(s_star).reshape(-1)
        for k in range(n):
            w.writerow([f"{t[k]:.4f}"] + [f"{x:.6f}" for x in s_log[:, k]]
                       + [f"{x:.6f}" for x in sd] + [int(visible[k])])


def convergence(t, err, visible, threshold: float, landings) -> dict:
    """When the feature error came below ``threshold`` to stay (to the end of the run), and
    the footsteps taken until then.

    ``t``, ``err``, ``visible``: the logged times, feature-error norms and visibility flags;
    ``landings``: the landing times of the footsteps. A step is a single support and the double
    support after it, counted once at its landing (the initial standing double support is no
    step); ``steps_to_stop`` counts every step of the run, the stopping steps after
    convergence included; ``steps_to_first_below`` those until the error first came below
    the threshold (it may rise again: the sway, or stopping steps that go too far). Not
    converged if the last visible error is not below the threshold.
    """
    t, err, visible = np.asarray(t), np.asarray(err), np.asarray(visible, bool)
    landings = np.asarray(landings, float)
    out = {"converged": False, "converged_at_s": None, "steps_to_converge": None,
           "steps_to_stop": int(len(landings)), "first_below_s": None,
           "steps_to_first_below": None}
    vis = np.nonzero(visible)[0]
    below = vis[err[vis] < threshold]
    if len(below):
        t_first = float(t[below[0]])
        out.update(first_below_s=t_first,
                   steps_to_first_below=int(np.sum(landings <= t_first + 1e-9)))
    if len(vis) == 0 or not err[vis[-1]] < threshold:
        return out
    above = vis[err[vis] >= threshold]
    k = vis[0] if len(above) == 0 else vis[vis > above[-1]][0]
    t_conv = float(t[k])
    out.update(converged=True, converged_at_s=t_conv,
               steps_to_converge=int(np.sum(landings <= t_conv + 1e-9)))
    return out


def servo_metrics(scenario, table, context, built, s_star, poster, cam, est,
                  camera_period: float) -> dict:
    cfg = scenario.servo
    s_log, _, visible = FeatureMeasurement.unpack_log(
        built.loggers["features"].FindLog(context).data())
    t = table["t"]
    n = min(len(t), s_log.shape[1])
    err = np.linalg.norm(s_log[:, :n] - np.asarray(s_star).reshape(-1, 1), axis=0)
    visible = visible[:n]
    gen = built.generator
    gen_ctx = gen.GetMyContextFromRoot(context)
    st = gen.generator_state(gen_ctx)
    landings = [f.t_land for f in st.placed if f.t_land > 0]
    conv = convergence(t[:n], err, visible, cfg.converged_error, landings)
    if "servo" in built.systems:  # the decoupled scheme's servo
        servo = built.systems["servo"]
        servo_ctx = servo.GetMyContextFromRoot(context)
        stop_t, resumed = servo.converged_at(servo_ctx), servo.resumed(servo_ctx)
    else:
        memory = gen.piece_memory(gen_ctx, "visual")
        stop_t, resumed = memory.converged_at, memory.resumed
    # Ground truth (test oracle only): final pose against the goal; detector error.
    final = np.array([table["com_x"][-1], table["com_y"][-1]])
    yaw = float(table["yaw"][-1])
    gt_errors = []
    raw, _, _ = FeatureMeasurement.unpack_log(
        built.loggers.get("raw_features", built.loggers["features"]).FindLog(context).data())
    # A row at t_k holds the features of the image taken one camera period earlier (the
    # logger publishes before the estimator's update at t_k): compare with that pose.
    step = max(1, int(round(camera_period / scenario.control_period)))
    for k in range(2 * step, n, step):
        if not visible[k]:
            continue
        j = k - step
        if "X_WC" in built.loggers:  # the humanoid: its camera's true pose
            X = pose_from_vector(built.loggers["X_WC"].FindLog(context).data()[:, j])
            R, p = X.rotation().matrix(), X.translation()
        else:
            R, p = camera_pose((table["com_x"][j], table["com_y"][j]), table["yaw"][j], cam,
                               scenario.walking.com_height)
        true_s, _ = project(poster.marker_corners_W(), R, p)
        gt_errors += list(np.hypot(*((raw[:, k].reshape(4, 2) - true_s) * cam.focal).T))
    gt = np.array(gt_errors) if gt_errors else np.array([math.nan])
    relaxed = st.relaxed_ticks
    return {
        **conv,
        # Ticks solved once more with the plain soles and without the soft velocity limit
        # (HerdtMpc's relax_soft), infeasible with them.
        "zmp_tightening_dropped_ticks": len(relaxed),
        "stop_requested_at_s": stop_t,
        "servo_resumed": int(resumed),
        "final_feature_error": float(err[-1]) if visible[-1] else math.nan,
        "final_position_error_m": float(np.hypot(*(final - np.array(cfg.goal[:2])))),
        "final_yaw_error_rad": float(abs(math.remainder(yaw - cfg.goal[2], 2 * math.pi))),
        "features_always_visible": bool(np.all(visible[1:])),
        "detector_corner_error_px": {"median": float(np.median(gt)), "max": float(np.max(gt))},
        "detector_ms": {"median": float(np.median(est.detect_ms)) if est.detect_ms else math.nan},
    }


def run_comparison(scenario, servo, out_dir, run_scenario, **kw) -> dict:
    """``scheme: compare``: the coupled and the decoupled scheme on the same set-up, each into
    its own folder, and their metrics side by side (the runner writes them to metrics.json):
    ``status`` is the worst of the two runs' (``vbdrake.scenarios.STATUSES``), ``fell``
    whether either fell, ``qp_failures`` their sum. ``run_scenario``: the runner's."""
    import dataclasses as dc

    from vbdrake.scenario.build import worst_status

    out = Path(out_dir)
    merged = {"scenario": scenario.name}
    for scheme in ("coupled", "decoupled"):
        tasks = [dc.replace(t, scheme=scheme) if t is servo else t for t in scenario.tasks]
        sub = dc.replace(scenario, tasks=tasks, name=f"{scenario.name}-{scheme}")
        merged[scheme] = run_scenario(sub, out / scheme, **kw)
    runs = [merged[scheme] for scheme in ("coupled", "decoupled")]
    merged["status"] = worst_status(m["status"] for m in runs)
    merged["fell"] = any(bool(m.get("fell")) for m in runs)
    merged["qp_failures"] = sum(int(m.get("qp_failures") or 0) for m in runs)
    if any("wbc_failures" in m for m in runs):  # the humanoid robot
        merged["wbc_failures"] = sum(int(m.get("wbc_failures") or 0) for m in runs)
    if kw.get("plots", True):
        from vbdrake.viz.plots import plot_servo_comparison

        c, d = merged["coupled"], merged["decoupled"]
        plot_servo_comparison(
            {"coupled": out / "coupled", "decoupled": out / "decoupled"}, out / "compare.png",
            threshold=servo.converged_error,
            title=f"{scenario.name}: coupled ({c['steps_to_converge']} steps) against "
                  f"decoupled ({d['steps_to_converge']} steps)")
    return merged
