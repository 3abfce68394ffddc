"""The humanoid on rough terrain through the full loop (issue 7): stereo RgbdSensors ->
StereoDepth -> TsdfEstimator -> footholds -> TerrainPatternGenerator -> WholeBodyController ->
MultibodyPlant; and the same board with perception off. Files read back as a user would."""

import csv
import json

import numpy as np
import pytest

from vbdrake.perception import scenes
from vbdrake.scenarios import load_scenario, run_scenario
from vbdrake.terrain.experiment import true_height
from vbdrake.viz.plots import read_trajectory


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name, overrides in (("rough-obstacle", []), ("rough-stairs", []), ("rough-unknown", []),
                            ("rough-stairs-low-map", ["rough.map_height_bias=-0.015"])):
        d = tmp_path_factory.mktemp(name)
        run_scenario(load_scenario(name.replace("-low-map", ""), overrides), d, progress=False)
        out[name] = d
    return out


def read(d):
    m = json.loads((d / "metrics.json").read_text())
    with open(d / "landings.csv") as fh:
        landings = [{k: (v if k == "side" else float(v)) for k, v in row.items()}
                    for row in csv.DictReader(fh)]
    return m, landings, read_trajectory(d / "trajectory.csv")


def test_rough_obstacle_is_crossed_on_the_board_without_a_stub(runs):
    m, landings, t = read(runs["rough-obstacle"])
    board = load_scenario("rough-obstacle").scene.objects[0]
    back = board.position[0] - board.size[0] / 2
    front = board.position[0] + board.size[0] / 2
    assert not m["fell"] and m["wbc_failures"] == 0 and m["qp_failures"] == 0
    assert m["toe_stubs"] == 0
    # Every landed foot's planned height within 1 cm of the true terrain under it.
    assert landings and max(abs(s["z_planned"] - s["z_true"]) for s in landings) <= 0.01
    assert m["landing_height_error_max_m"] <= 0.01
    # It stood on the board (5 cm up) and then walked off beyond it.
    assert any(abs(s["z_true"] - board.size[2]) < 1e-9 for s in landings)
    assert max(s["x"] for s in landings) > front + 0.1
    assert t["com_x"][-1] > front
    # No sole landed across an edge: each landed sole entirely on or entirely off the board.
    half = load_scenario("rough-obstacle").walking.foot.length / 2
    for s in landings:
        assert s["x"] + half < back or s["x"] - half > front or back < s["x"] - half < s["x"] + half < front


def test_rough_stairs_are_climbed_tread_by_tread(runs):
    m, landings, t = read(runs["rough-stairs"])
    sc = load_scenario("rough-stairs")
    stairs = sc.scene.stairs
    assert not m["fell"] and m["wbc_failures"] == 0 and m["qp_failures"] == 0
    assert m["toe_stubs"] == 0
    assert max(abs(s["z_planned"] - s["z_true"]) for s in landings) <= 0.01
    treads = sorted({round(s["z_true"], 6) for s in landings})
    expected = [round(k * stairs.rise, 6) for k in range(stairs.count + 1)]
    assert treads == expected  # every tread stepped on, the top reached
    # The CoM height reference followed the support foot up: com_height above the ground
    # planned for the last landing (the top, as mapped).
    last = max(landings, key=lambda s: s["t_land"])
    assert t["com_ref_z"][-1] == pytest.approx(sc.walking.com_height + last["z_planned"], abs=1e-4)
    assert last["z_true"] == pytest.approx(stairs.count * stairs.rise)
    assert t["com_z"][-1] == pytest.approx(t["com_ref_z"][-1], abs=0.02)
    # The reconstructed map holds each tread's height to within 1 cm.
    hm = np.load(runs["rough-stairs"] / "heightmap.npz")
    boxes = scenes.scene_boxes(sc.scene)
    for b in boxes[:stairs.count]:
        i = np.argmin(np.abs(hm["x"] - b.center[0]))
        j = np.argmin(np.abs(hm["y"] - 0.0))
        assert hm["z"][j, i] == pytest.approx(true_height(boxes, hm["x"][i], hm["y"][j]), abs=0.01)


def test_a_map_too_low_is_met_by_the_early_contact_compliance(runs):
    """Thesis 6.1: with every mapped height 1.5 cm too low, each swing foot meets the ground
    before its planned landing; the controller switches it to support where the contact
    comes, and the stairs are climbed all the same."""
    m, landings, t = read(runs["rough-stairs-low-map"])
    assert not m["fell"] and m["wbc_failures"] == 0 and m["toe_stubs"] == 0
    assert max(s["z_true"] for s in landings) == pytest.approx(0.24)
    later = [s for s in landings if s["t_land"] > 2.0]  # after the first step on the map
    # A foot met early may touch, lift a little and touch again: one placement, two landings
    # in the measured force; count the placements.
    placements = {(s["side"], round(s["x"], 2)) for s in later}
    nominal, _, _ = read(runs["rough-stairs"])
    assert m["early_contacts"] >= 0.75 * len(placements)  # (the correct map: a few at most)
    assert m["early_contacts"] >= nominal["early_contacts"] + 10
    for s in later:
        assert s["z_planned"] == pytest.approx(s["z_true"] - 0.015, abs=0.005)  # planned low
        assert s["z_sole"] == pytest.approx(s["z_true"], abs=0.005)  # stopped on the ground


def test_without_perception_the_robot_stubs_its_toe_on_the_board_and_falls(runs):
    """rough-unknown: the same board, the generator walking as on flat ground (a constant
    5 cm swing, every landing planned at z = 0). What perception buys."""
    m, landings, t = read(runs["rough-unknown"])
    board = load_scenario("rough-unknown").scene.objects[0]
    back = board.position[0] - board.size[0] / 2
    assert m["toe_stubs"] >= 1  # it stubs ...
    first = m["toe_stub_events"][0]
    i = np.searchsorted(t["t"], first["t"])
    toe = t[f"{first['side']}_sole_x"][i] + load_scenario("rough-unknown").walking.foot.length / 2
    assert abs(toe - back) < 0.05  # ... its toe on the board's near edge
    assert m["fell"]  # ... and falls, after the stub (the run stops at the fall)
    assert first["t"] < m["sim_time_s"] < load_scenario("rough-unknown").duration


def test_rough_stairs_replay_draws_the_reconstruction_and_the_footsteps(tmp_path):
    """The Meshcat recording holds the robot, the contact forces, the reconstructed mesh and
    the landed footsteps (a short run: the first steps, on the floor)."""
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    m = run_scenario(load_scenario("rough-stairs", ["duration=2.5"]), tmp_path, meshcat=meshcat,
                     progress=False)
    assert not m["fell"] and m["frames_fused"] >= 10
    for path in ("/drake/visualizer", "/drake/contact_forces", "/reconstruction/surface",
                 "/rough/footsteps/00"):
        assert meshcat.HasPath(path), path
    assert (tmp_path / "replay.html").stat().st_size > 100_000
    assert (tmp_path / "surface.ply").exists() and (tmp_path / "heightmap.npz").exists()
