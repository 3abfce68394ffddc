"""The humanoid on rough terrain (thesis ch. 6, Fig. 6.5): the scene's boxes and stairs as the
plant's ground, what the run measures of the walk over them (landing heights against the true
terrain, toe stubs, where the time went) and its files (``landings.csv``, ``rough_walk.png``,
with perception ``heightmap.npz`` and ``surface.ply``). The loop itself is the scenario's
build (:mod:`vbdrake.scenario.build`): the humanoid station, with ``!StereoTsdf`` perception its
head cameras -> StereoDepth -> TsdfEstimator (ICP started from the robot's kinematic odometry)
-> height map -> the generator's FootholdPiece (``!Footholds``: footholds, landing heights,
swing apex, CoM height over the support foot) -> WholeBodyController (early-contact
compliance) -> plant. Without perception (``rough-unknown``) the plain generator walks as on
flat ground.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from vbdrake.control import humanoid_model as hm
from vbdrake.perception import scenes
from vbdrake.values import pose_from_vector


def start_polygon(scenario, known_start) -> np.ndarray:
    """The footholds' ``known_start`` (x0, x1, y0, y1 in the robot's initial frame) as a ccw
    polygon in world."""
    x0, x1, y0, y1 = known_start
    c, s = math.cos(scenario.initial_yaw), math.sin(scenario.initial_yaw)
    px, py = scenario.initial_com
    local = np.array([[x1, y1], [x0, y1], [x0, y0], [x1, y0]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([px, py])


def map_bounds(scenario, cfg) -> tuple[np.ndarray, np.ndarray]:
    """The TSDF's box on the walking humanoid (``cfg``: its StereoTsdf): from behind the start
    to ``map_length`` ahead, floor to above the highest box (axis-aligned, for a walk along
    +x)."""
    x0, y0 = scenario.initial_com
    top = max([b.center[2] + b.size[2] / 2 for b in scenes.scene_boxes(scenario.scene)] + [0.0])
    m = cfg.volume_margin
    lo = np.array([x0 - 0.4, y0 - cfg.map_half_width, -m])
    hi = np.array([x0 + cfg.map_length, y0 + cfg.map_half_width, top + m])
    return lo, hi


def add_terrain(plant, scene_graph, scene, friction: float = hm.SOLE_FRICTION) -> list:
    """The ground (a half-space) and the scene's boxes as collision geometry welded to the
    world; their textured visuals for the cameras and Meshcat go to SceneGraph
    (:func:`vbdrake.perception.scenes.add_scene`). Returns the boxes."""
    from pydrake.geometry import Box, HalfSpace
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.plant import CoulombFriction

    mu = CoulombFriction(friction, friction)
    world = plant.world_body()
    plant.RegisterCollisionGeometry(world, RigidTransform(), HalfSpace(), "ground_collision", mu)
    boxes = scenes.scene_boxes(scene)
    for b in boxes:
        plant.RegisterCollisionGeometry(world, RigidTransform(RotationMatrix(b.R_WB()), list(b.center)),
                                        Box(*b.size), f"{b.name}_collision", mu)
    scenes.add_scene(scene_graph, scene)
    return boxes


def true_height(boxes, x, y) -> np.ndarray:
    """The true terrain height at (x, y) (arrays): the top of the highest box over the point,
    else the floor."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    z = np.zeros(x.shape)
    for b in boxes:
        p = np.stack([x - b.center[0], y - b.center[1]], axis=-1) @ b.R_WB()[:2, :2]
        inside = (np.abs(p[..., 0]) <= b.size[0] / 2) & (np.abs(p[..., 1]) <= b.size[1] / 2)
        z = np.where(inside, np.maximum(z, b.center[2] + b.size[2] / 2), z)
    return z


def landed_footsteps(scenario, table, built, context) -> list[dict]:
    """Each landing after the start: where the plant's foot landed (measured), the height
    the generator planned for it, and the true terrain height under the sole's centre."""
    from vbdrake.control.experiment import measured_footsteps

    st_ = built.generator.generator_state(built.generator.GetMyContextFromRoot(context))
    planned = [f for f in st_.placed if f.t_land > 0]
    boxes = built.systems["boxes"]
    out = []
    for m in measured_footsteps(table):
        if m["t_land"] <= 0:
            continue
        cands = [f for f in planned if f.side == m["side"]]
        if not cands:
            continue
        f = min(cands, key=lambda f: abs(f.t_land - m["t_land"]))
        if abs(f.t_land - m["t_land"]) > 0.5 * scenario.walking.step_period:
            continue
        i = int(np.searchsorted(table["t"], m["t_land"]))
        i = min(i + int(0.1 / scenario.control_period), len(table["t"]) - 1)
        z_meas = float(table[f"{m['side']}_sole_z"][i])
        out.append({"side": m["side"], "t_land": m["t_land"], "x": m["x"], "y": m["y"],
                    "z_planned": float(f.z), "z_true": float(true_height(boxes, m["x"], m["y"])),
                    "z_sole": z_meas})
    return out


def rough_metrics(scenario, table, context, built) -> dict:
    from vbdrake.control.experiment import humanoid_metrics

    m = humanoid_metrics(scenario, table, context, built)
    # The measured CoP against the measured support (the soles in contact): an early contact
    # puts a foot down while the plan still has it in the air, so the plan's polygon is not
    # the support here.
    m["zmp_margin_min_m"] = m["cop_margin_min_m"]
    landed = landed_footsteps(scenario, table, built, context)
    err = [abs(s["z_planned"] - s["z_true"]) for s in landed]
    stubs = built.systems["stubs"].events(context)
    m.update({
        "landings": len(landed),
        "landing_height_error_max_m": float(max(err)) if err else math.nan,
        "landing_height_error_mean_m": float(np.mean(err)) if err else math.nan,
        "highest_landing_m": float(max((s["z_true"] for s in landed), default=0.0)),
        "toe_stubs": len(stubs),
        "toe_stub_events": stubs[:20],
    })
    est = built.systems.get("tsdf_estimator")
    if est is not None:
        m.update(perception_metrics(scenario, built, context))
    m.update(time_budget(scenario, built, context))
    built.systems["landed"] = landed
    return m


def perception_metrics(scenario, built, context) -> dict:
    """Tracking against the true camera pose, and where the time went."""
    est, stereo = built.systems["tsdf_estimator"], built.systems["stereo"]
    log = built.systems["camera_true_log"].FindLog(context)
    t_true, X_true = log.sample_times(), log.data()
    errs = []
    history = est.history(context)
    for h in history:
        k = int(np.argmin(np.abs(t_true - h["t"])))
        if abs(t_true[k] - h["t"]) < 0.5 * est.config.camera_period and h["accepted"]:
            errs.append(np.linalg.norm(h["X_WC"][:3, 3]
                                       - pose_from_vector(X_true[:, k]).translation()))

    def med(key):
        v = [h["times_ms"][key] for h in history if key in h["times_ms"]]
        return float(np.median(v)) if v else math.nan

    return {"frames_fused": int(sum(h["accepted"] for h in history)),
            "frames_rejected": int(sum(not h["accepted"] for h in history)),
            "ate_rmse_m": float(np.sqrt(np.mean(np.square(errs)))) if errs else math.nan,
            "stereo_ms": float(np.median(stereo.stereo_ms)) if stereo.stereo_ms else math.nan,
            "preprocess_ms": med("preprocess"), "icp_ms": med("icp"),
            "integrate_ms": med("integrate"), "raycast_ms": med("raycast")}


def time_budget(scenario, built, context) -> dict:
    """Wall seconds per simulated second since initialization, and the part of it each
    timed stage took (the rest: the plant's contact solver, rendering the two cameras, the
    Drake/Python plumbing and logging)."""
    sim = context.get_time()
    wall = time.perf_counter() - built.systems.get("wall0", math.nan)
    wbc = built.systems["wbc"]
    st_ = built.generator.generator_state(built.generator.GetMyContextFromRoot(context))
    parts = {"whole_body_controller": 1e-3 * float(np.sum(wbc.tick_ms)),
             "pattern_generator_mpc": 1e-3 * float(np.sum(st_.solve_ms))}
    est = built.systems.get("tsdf_estimator")
    if est is not None:
        parts["stereo_matching"] = 1e-3 * float(np.sum(built.systems["stereo"].stereo_ms))
        parts["tsdf_pipeline"] = 1e-3 * float(sum(sum(h["times_ms"].values())
                                                  for h in est.history(context)))
    parts["rest"] = wall - sum(parts.values())
    return {"wall_per_sim_s": wall / sim if sim > 0 else math.nan,
            "wall_s_per_sim_s_by_part": {k: v / sim for k, v in parts.items()}}


def write_outputs(out: Path, scenario, table, context, built, meshcat=None) -> None:
    import csv

    from vbdrake.control.experiment import write_measured_footsteps

    write_measured_footsteps(out, table)
    with open(out / "landings.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["side", "t_land", "x", "y", "z_planned", "z_true", "z_sole"])
        for s in built.systems.get("landed", []):
            w.writerow([s["side"], f"{s['t_land']:.3f}", f"{s['x']:.4f}", f"{s['y']:.4f}",
                        f"{s['z_planned']:.4f}", f"{s['z_true']:.4f}", f"{s['z_sole']:.4f}"])
    est = built.systems.get("tsdf_estimator")
    if est is not None:
        from vbdrake.perception.experiment import draw_mesh
        from vbdrake.perception.mesh import volume_mesh, write_ply
        from vbdrake.perception.systems import heightmap_of

        hmap = heightmap_of(est.pipeline.volume, est.config)
        np.savez_compressed(out / "heightmap.npz", x=hmap.x, y=hmap.y, z=hmap.z)
        V, T = volume_mesh(est.pipeline.volume, est.config.min_fused_weight)
        write_ply(out / "surface.ply", V, T)
        if meshcat is not None:
            draw_mesh(meshcat, V, T)
    if meshcat is not None:
        draw_footsteps(meshcat, built, scenario)
    plot_rough(out / "rough_walk.png", scenario, table, built)


def draw_footsteps(meshcat, built, scenario) -> None:
    """The landed footsteps as thin boxes at their planned heights (left blue, right red)."""
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    foot = scenario.walking.foot
    for k, s in enumerate(built.systems.get("landed", [])):
        path = f"/rough/footsteps/{k:02d}"
        colour = Rgba(0.2, 0.4, 0.9, 0.6) if s["side"] == "left" else Rgba(0.9, 0.3, 0.2, 0.6)
        meshcat.SetObject(path, Box(foot.length, foot.width, 0.004), colour)
        meshcat.SetTransform(path, RigidTransform(RotationMatrix(), [s["x"], s["y"], s["z_planned"] + 0.002]))


def plot_rough(path, scenario, table, built) -> None:
    """Side view: true terrain, the reconstructed height along the path, the soles' heights,
    the CoM height (measured, reference) and the planned landing heights."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    boxes = built.systems["boxes"]
    fig, ax = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    xs = np.linspace(min(table["com_x"]) - 0.5, max(table["com_x"]) + 1.0, 800)
    ax[0].fill_between(xs, -0.02, true_height(boxes, xs, 0.1 * np.ones_like(xs)), color="0.8",
                       label="true terrain (y = 0.1)")
    est = built.systems.get("tsdf_estimator")
    if est is not None:
        from vbdrake.perception.systems import heightmap_of

        hmap = heightmap_of(est.pipeline.volume, est.config)
        j = int(np.argmin(np.abs(hmap.y - 0.1)))
        ax[0].plot(hmap.x, hmap.z[j], ".", ms=2, color="tab:green", label="reconstructed (y = 0.1)")
    for side, c in (("left", "tab:blue"), ("right", "tab:red")):
        ax[0].plot(table[f"{side}_sole_x"], table[f"{side}_sole_z"], color=c, lw=1,
                   label=f"{side} sole")
    landed = built.systems.get("landed", [])
    ax[0].plot([s["x"] for s in landed], [s["z_planned"] for s in landed], "k+", ms=9,
               label="planned landing height")
    ax[0].set_ylabel("z (m)")
    ax[0].set_ylim(-0.03, max(0.2, max((s["z_true"] for s in landed), default=0) + 0.15))
    ax[0].legend(loc="upper left", fontsize=8)
    ax[0].set_title(f"{scenario.name}: the soles over the terrain")
    ax[1].plot(table["com_x"], table["com_z"], label="CoM z (plant)")
    ax[1].plot(table["com_x"], table["com_ref_z"], "--", label="CoM z reference")
    ax[1].set_ylim(scenario.walking.com_height - 0.05,
                   scenario.walking.com_height + 0.05 + max((s["z_true"] for s in landed), default=0))
    ax[1].set_xlabel("x (m)")
    ax[1].set_ylabel("CoM z (m)")
    ax[1].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
