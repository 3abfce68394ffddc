"""The reconstruct scenarios (issue 6), through the Drake diagram and the files a run writes:
the stereo head on the walking robot, StereoDepth and the KinectFusion TsdfEstimator, with
ICP-tracked poses, against the scenes' true geometry.

The clean runs take a stereo frame every 0.1 s over the whole 2 m walk (115 frames); the
default noisy runs every 0.2 s (57 frames), the slow ones every 0.1 s (``-m slow``)."""

import json
import math

import numpy as np
import pytest

from vbdrake.perception import mesh, scenes, stereo as st
from vbdrake.scenarios import load_scenario, run_scenario

SCENES = {"floor": "reconstruct-floor", "stairs": "reconstruct-stairs"}
FAST = ["reconstruction.camera_period=0.2"]
NOISY = ["reconstruction.camera_noise=true"]
METRICS = ("surface_error_mean_m", "surface_error_p95_m", "completeness", "ate_rmse_m",
           "stereo_bad_pixel_rate", "stereo_ms", "icp_ms", "integrate_ms", "raycast_ms")


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import Meshcat

    return Meshcat()


@pytest.fixture(scope="module")
def runs(tmp_path_factory, meshcat):
    out = {}
    for key, name in SCENES.items():
        for noisy in (False, True):
            d = tmp_path_factory.mktemp(f"{key}{'-noisy' if noisy else ''}")
            sc = load_scenario(name, FAST + NOISY if noisy else [])
            run_scenario(sc, d, meshcat=meshcat if (key, noisy) == ("floor", False) else None,
                         progress=False)
            out[key, noisy] = d
    return out


def metrics_of(d):
    return json.loads((d / "metrics.json").read_text())


@pytest.mark.parametrize("key", list(SCENES))
def test_run_writes_the_issue_outputs(runs, key):
    d = runs[key, False]
    m = metrics_of(d)
    for k in METRICS:
        assert k in m and math.isfinite(m[k]), k
    hm = np.load(d / "heightmap.npz")
    assert hm["z"].shape == (len(hm["y"]), len(hm["x"]))
    assert np.all(np.diff(hm["x"]) > 0) and np.all(np.diff(hm["y"]) > 0)
    assert np.isnan(hm["z"]).any() and np.isfinite(hm["z"]).mean() > 0.3
    V, T = mesh.read_ply(d / "surface.ply")
    assert len(V) == m["mesh_vertices"] > 1000 and len(T) > len(V)
    for f in ("reconstruction.png", "heightmap.png", "tracking.png", "camera_trajectory.csv",
              "walk_xy.png", "trajectory.csv"):
        assert (d / f).stat().st_size > 1000, f
    dot = (d / "diagram.dot").read_text()
    for system in ("stereo_depth", "tsdf_estimator", "left_camera", "right_camera", "head"):
        assert system in dot
    assert m["frames"] >= 114 and m["camera_travel_m"] > 1.9  # a frame every 0.1 s over the 2 m walk


def test_mesh_drawn_in_meshcat(runs, meshcat):
    assert meshcat.HasPath("/reconstruction/surface")


@pytest.mark.parametrize("key", list(SCENES))
def test_clean_images_accuracy_with_icp_poses(runs, key):
    m = metrics_of(runs[key, False])
    assert m["frames_rejected"] == 0
    assert m["surface_error_mean_m"] <= 0.005
    assert m["completeness"] >= 0.90
    assert m["ate_rmse_m"] <= 0.010
    assert m["stereo_bad_pixel_rate"] < 0.01


@pytest.mark.parametrize("key", list(SCENES))
def test_noisy_images_accuracy_with_icp_poses(runs, key):
    m = metrics_of(runs[key, True])
    assert m["camera_noise"]
    assert m["surface_error_mean_m"] <= 0.010


def test_stair_steps_in_the_heightmap(runs):
    sc = load_scenario("reconstruct-stairs")
    s = sc.scene.stairs
    for noisy in (False, True):
        hm = np.load(runs["stairs", noisy] / "heightmap.npz")
        x, y, z = hm["x"], hm["y"], hm["z"]
        for i in range(s.count):
            sel_x = (x > s.start + (i + 0.2) * s.run) & (x < s.start + (i + 0.8) * s.run)
            cells = z[np.ix_(np.abs(y) < 0.3, sel_x)]
            assert np.isfinite(cells).mean() > 0.9
            assert np.nanmedian(cells) == pytest.approx((i + 1) * s.rise, abs=0.005)
        # and the floor before the stairs
        floor = z[np.ix_(np.abs(y) < 0.3, (x > 1.3) & (x < 1.5))]
        assert np.nanmedian(floor) == pytest.approx(0.0, abs=0.005)


def test_drake_depth_is_the_analytic_scene():
    """The cameras' geometry (pixel centres at i + 0.5, REFERENCE.md section 4): Drake's
    rendered depth, from the reduced station's stereo pair on its head frame, equals the
    ray-box oracle that the unit tests use."""
    from vbdrake.perception.experiment import intrinsics_of
    from vbdrake.perception.systems import image_array
    from vbdrake.scenario.build import build

    sc = load_scenario("reconstruct-stairs")
    cfg = sc.reconstruction
    built = build(sc)
    ctx = built.diagram.CreateDefaultContext()
    station = built.assembly.station
    st_ctx = built.plant.GetMyContextFromRoot(ctx)
    station.plant.set_com_position(station.plant.GetMyContextFromRoot(ctx), (0.6, 0.05))
    z = image_array(built.plant.GetOutputPort("left_camera_depth").Eval(st_ctx))
    X = built.plant.GetOutputPort("X_WC_left_camera").Eval(st_ctx).GetAsMatrix4()
    assert X[0, 3] > 0.6  # the head moved with the CoM
    oracle = scenes.render_depth(scenes.scene_boxes(sc.scene), intrinsics_of(sc.robot.camera), X)
    near = np.isfinite(oracle) & (oracle < 4.0)
    assert near.mean() > 0.5
    assert np.median(np.abs(z[near] - oracle[near])) < 1e-4
    # The right camera is the left one moved B along the image x axis (rectified).
    Xr = X.copy()
    Xr[:3, 3] += sc.robot.camera.baseline * X[:3, 0]
    zr = image_array(built.plant.GetOutputPort("right_camera_depth").Eval(st_ctx))
    oracle_r = scenes.render_depth(scenes.scene_boxes(sc.scene), intrinsics_of(sc.robot.camera), Xr)
    near = np.isfinite(oracle_r) & (oracle_r < 4.0)
    assert np.median(np.abs(zr[near] - oracle_r[near])) < 1e-4


def test_estimator_flags_a_frame_without_depth():
    """In the diagram's terms: a stereo frame with no valid depth is rejected and flagged in
    the status port; nothing raises and the pose stays."""
    from pydrake.systems.analysis import Simulator

    from vbdrake.perception.experiment import initial_camera_pose, intrinsics_of, volume_bounds
    from vbdrake.perception.systems import StereoFrame, TsdfEstimator

    sc = load_scenario("reconstruct-floor", ["reconstruction.width=160", "reconstruction.height=120"])
    intr = intrinsics_of(sc.robot.camera)
    X0 = initial_camera_pose(sc)
    est = TsdfEstimator(sc.reconstruction, intr, volume_bounds(sc), X0, 0.1, 0.01)
    sim = Simulator(est)
    ctx = sim.get_mutable_context()
    est.GetInputPort("stereo_frame").FixValue(
        ctx, StereoFrame(0.01, np.full((120, 160), np.nan, np.float32),
                         np.full((120, 160), np.nan, np.float32)))
    sim.Initialize()
    sim.AdvanceTo(0.05)
    status = est.GetOutputPort("status").Eval(ctx)
    assert status[0] == 0 and status[1] == 1 and status[2] == 0  # fused, rejected, last ok
    assert "no valid depth" in est.history[-1]["reason"]
    assert np.allclose(est.GetOutputPort("X_WC").Eval(ctx).GetAsMatrix4(), X0)
    assert np.all(est.pipeline.volume.weight == 0)
    raycast = est.GetOutputPort("raycast_depth").Eval(ctx)
    assert (raycast.width(), raycast.height()) == (80, 60)  # tracking level 1
    hm = est.GetOutputPort("heightmap").Eval(ctx)
    assert hm.z.shape == (len(hm.y), len(hm.x)) and np.all(np.isnan(hm.z))


@pytest.mark.slow
@pytest.mark.parametrize("key", list(SCENES))
def test_noisy_full_rate_runs(tmp_path, key):
    run_scenario(load_scenario(SCENES[key], NOISY), tmp_path, progress=False)
    m = metrics_of(tmp_path)
    assert m["frames"] >= 114
    assert m["surface_error_mean_m"] <= 0.010
