"""vs-coupled through the whole perception loop: RenderEngineVtk -> RgbdSensor ->
FeatureEstimator -> the pattern generator with the visual term -> the cart-table robot."""

import csv
import json

import numpy as np
import pytest

from vbdrake.parameters import CameraParameters
from vbdrake.scenarios import load_scenario, run_scenario
from vbdrake.servo.model import image_bounds
from vbdrake.viz.plots import read_trajectory


@pytest.fixture(scope="module")
def vs_coupled(tmp_path_factory):
    d = tmp_path_factory.mktemp("vs-coupled")
    run_scenario(load_scenario("vs-coupled"), d, progress=False)
    return d


def test_vs_coupled_reaches_the_pose_of_the_desired_features(vs_coupled):
    m = json.loads((vs_coupled / "metrics.json").read_text())
    assert m["converged"] and not m["fell"]
    assert m["qp_failures"] == 0  # every MPC tick solved (the soft lateral velocity limit)
    assert m["final_position_error_m"] <= 0.05
    assert m["final_yaw_error_rad"] <= 0.05
    assert m["zmp_margin_min_m"] > 0.0
    assert m["features_always_visible"]
    t = read_trajectory(vs_coupled / "trajectory.csv")
    assert t["support"][-1] == "double" and m["final_speed_mps"] < 0.02


def test_vs_coupled_beta_converges_faster_without_falling(vs_coupled, tmp_path):
    """Fig. 4.3: the visual weight 5x higher; the robot converges in fewer steps than with
    vs-coupled's weight, does not fall, every QP feasible, the ZMP inside the support polygon
    throughout, and it ends within 5 cm / 0.05 rad of the goal, standing."""
    m = run_scenario(load_scenario("vs-coupled-beta"), tmp_path, progress=False, plots=False)
    base = json.loads((vs_coupled / "metrics.json").read_text())
    assert not m["fell"] and m["qp_failures"] == 0
    assert m["converged"] and m["steps_to_converge"] < base["steps_to_converge"]
    assert m["zmp_margin_min_m"] > 0.0
    assert m["final_position_error_m"] <= 0.05 and m["final_yaw_error_rad"] <= 0.05
    t = read_trajectory(tmp_path / "trajectory.csv")
    assert t["support"][-1] == "double" and m["final_speed_mps"] < 0.02


def test_features_stay_inside_the_image(vs_coupled):
    x0, x1, y0, y1 = image_bounds(CameraParameters(), margin_px=0.0)
    rows = list(csv.DictReader(open(vs_coupled / "features.csv")))
    u = np.array([[float(r[f"u{i}"]) for i in range(4)] for r in rows[1:]])
    v = np.array([[float(r[f"v{i}"]) for i in range(4)] for r in rows[1:]])
    assert np.all((u > x0) & (u < x1) & (v > y0) & (v < y1))
    # The desired features are those seen from the goal; the measured ones end on them.
    ud = np.array([float(rows[-1][f"ud{i}"]) for i in range(4)])
    assert np.max(np.abs(u[-1] - ud)) < 0.02


def test_vs_compare_coupled_converges_in_fewer_steps_than_decoupled(tmp_path):
    """3 m straight ahead, both schemes on the same set-up (camera, detector, threshold, speed
    limits, pattern generator): the coupled scheme's error is below the threshold for good
    within 15 steps, and in fewer steps than the decoupled scheme's (the thesis: 15 against
    more than 30). Both end standing in double support on the goal."""
    m = run_scenario(load_scenario("vs-compare"), tmp_path, progress=False, plots=False)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    c, d = saved["coupled"], saved["decoupled"]
    assert c["converged"] and c["steps_to_converge"] <= 15
    assert (not d["converged"]) or d["steps_to_converge"] > c["steps_to_converge"]
    for scheme in ("coupled", "decoupled"):
        assert saved[scheme]["zmp_margin_min_m"] > 0.0, scheme
        assert not saved[scheme]["fell"] and saved[scheme]["qp_failures"] == 0, scheme
        assert saved[scheme]["final_position_error_m"] < 0.05, scheme
        assert saved[scheme]["features_always_visible"], scheme
        t = read_trajectory(tmp_path / scheme / "trajectory.csv")
        assert t["support"][-1] == "double" and saved[scheme]["final_speed_mps"] < 0.02
    assert m["coupled"]["scenario"].endswith("coupled")
    # Fig. 4.9: both velocity profiles and feature errors, from the two runs' files
    from vbdrake.viz.plots import feature_error_norm, plot_servo_comparison, read_csv

    for scheme in ("coupled", "decoupled"):
        err = feature_error_norm(read_csv(tmp_path / scheme / "features.csv"))
        assert err[-1] == pytest.approx(saved[scheme]["final_feature_error"], abs=1e-5)
    png = plot_servo_comparison({s: tmp_path / s for s in ("coupled", "decoupled")},
                                tmp_path / "compare.png", threshold=0.02)
    assert png.stat().st_size > 10_000


def test_lost_features_stop_the_robot_and_it_resumes(tmp_path):
    """A panel hides the target from 6 s to 9 s: the robot stops in double support at rest,
    then resumes servoing when the target is back, and converges (no exception)."""
    m = run_scenario(load_scenario("vs-occlusion"), tmp_path, progress=False, plots=False)
    t = read_trajectory(tmp_path / "trajectory.csv")
    speed = np.hypot(t["comd_x"], t["comd_y"])
    hidden_end = (t["t"] > 8.5) & (t["t"] < 9.0)
    assert np.all(speed[hidden_end] < 0.01) and np.all(t["support"][hidden_end] == "double")
    after = (t["t"] > 10.0) & (t["t"] < 11.0)
    assert np.max(speed[after]) > 0.1  # walking again
    assert not m["features_always_visible"]
    assert m["converged"] and m["final_position_error_m"] <= 0.05
    assert m["zmp_margin_min_m"] > 0.0 and m["qp_failures"] == 0


def test_vs_decoupled_walks_sideways_to_the_goal(tmp_path):
    """The decoupled scheme on the vs-coupled set-up (the goal 1 m to the side), its
    generator tracking the velocity its footsteps carry: it converges to the pose."""
    m = run_scenario(load_scenario("vs-decoupled"), tmp_path, progress=False, plots=False)
    assert m["converged"] and not m["fell"] and m["qp_failures"] == 0
    assert m["final_position_error_m"] <= 0.05 and m["final_yaw_error_rad"] <= 0.05
    assert m["zmp_margin_min_m"] > 0.0 and m["features_always_visible"]


def test_vs_push_is_recovered(tmp_path):
    m = run_scenario(load_scenario("vs-push"), tmp_path, progress=False, plots=False)
    assert not m["fell"] and m["converged"] and m["qp_failures"] == 0
    assert m["zmp_margin_min_m"] > 0.0
    assert m["final_position_error_m"] <= 0.08


def test_after_convergence_the_robot_stands_in_double_support(tmp_path):
    """Once converged the robot stops and stays standing: vs-rotation run for 40 s instead
    of 30 (it converges at about 20 s). From the last landing to the end: both feet down, the ZMP
    inside the double-support polygon no closer to its edge than the walking margin, the CoM
    at rest well inside it (the standing margin), no fall, the features still converged.
    (With the visual term pulling the CoM to the polygon's edge, towards a goal outside it,
    the robot fell 3-5 s after it had stopped: vs-rotation with its former damping 0.04, run
    for 40 s, at 35 s.)"""
    from vbdrake.locomotion.support import signed_distance_to_polygon, support_polygon
    from vbdrake.parameters import WalkingParameters
    from vbdrake.viz.plots import read_footsteps

    sc = load_scenario("vs-rotation", ["duration=40.0"])
    m = run_scenario(sc, tmp_path, progress=False, plots=False)
    assert not m["fell"] and m["converged"] and m["final_feature_error"] < 0.02
    # vs-rotation itself converges within its own duration (thesis Fig. 4.4), to the pose
    # the desired features were rendered from.
    assert m["converged_at_s"] <= load_scenario("vs-rotation").duration
    assert m["final_position_error_m"] <= 0.05 and m["final_yaw_error_rad"] <= 0.05
    t = read_trajectory(tmp_path / "trajectory.csv")
    t_last = float(np.max(read_footsteps(tmp_path / "footsteps.csv")["t_land"]))
    after = t["t"] > t_last
    assert t["t"][-1] - t_last >= 8.0  # standing for the last 8 s at least
    assert np.all(t["support"][after] == "double")
    p = WalkingParameters()
    zmp, com = [], []
    for i in np.nonzero(after)[0]:
        poly = support_polygon("double", (t["left_x"][i], t["left_y"][i], t["left_yaw"][i]),
                               (t["right_x"][i], t["right_y"][i], t["right_yaw"][i]), p.foot)
        zmp.append(signed_distance_to_polygon((t["zmp_x"][i], t["zmp_y"][i]), poly))
        com.append(signed_distance_to_polygon((t["com_x"][i], t["com_y"][i]), poly))
    zmp, com = np.array(zmp), np.array(com)
    assert zmp.min() >= min(p.zmp_margin_x, p.zmp_margin_y) - 1e-6
    last5 = t["t"][after] > t["t"][-1] - 5.0
    margin = min(p.zmp_margin_x, p.zmp_margin_y) + sc.servo.standing_margin
    assert com[last5].min() >= margin - 0.005
    assert np.all(np.hypot(t["comd_x"], t["comd_y"])[after][last5] < 0.01)


@pytest.mark.slow
def test_vs_humanoid_walks_to_the_pose_of_the_desired_features(tmp_path):
    """Coupled servoing on the MultibodyPlant humanoid (head camera, whole-body control): the
    feature error comes below the threshold for good (converged), and the humanoid ends
    standing in double support within 5 cm and 0.05 rad of the pose the desired features were
    rendered from, no fall, every QP and WBC solve feasible, the measured CoP inside the
    measured support polygon throughout, the marker detected in every frame. Takes over a
    minute (24 s simulated)."""
    m = run_scenario(load_scenario("vs-humanoid"), tmp_path, progress=False, plots=False)
    assert not m["fell"] and m["wbc_failures"] == 0 and m["qp_failures"] == 0
    assert m["converged"] and m["final_feature_error"] < 0.02
    assert m["cop_margin_min_m"] > 0.0
    assert m["features_always_visible"]
    assert m["final_position_error_m"] <= 0.05 and m["final_yaw_error_rad"] <= 0.05
    t = read_trajectory(tmp_path / "trajectory.csv")
    assert t["support"][-1] == "double" and m["final_speed_mps"] < 0.02
