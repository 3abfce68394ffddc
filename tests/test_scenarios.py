"""The scenarios of the pattern generator issue, through the real Drake diagram and the files
a run writes (the tests read the files, as any user would)."""

import base64
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from vbdrake.locomotion.support import signed_distance_to_polygon, support_polygon
from vbdrake.parameters import GRAVITY, FootGeometry, WalkingParameters
from vbdrake.scenarios import load_scenario, run_scenario
from vbdrake.viz.plots import read_footsteps, read_trajectory

SCENARIOS = ["walk-forward", "walk-turn", "walk-push"]


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import Meshcat

    return Meshcat()


@pytest.fixture(scope="module")
def runs(tmp_path_factory, meshcat):
    out = {}
    for name in SCENARIOS:
        d = tmp_path_factory.mktemp(name)
        run_scenario(load_scenario(name), d, meshcat=meshcat, progress=False)
        out[name] = d
    return out


def load(run_dir):
    metrics = json.loads((run_dir / "metrics.json").read_text())
    return metrics, read_trajectory(run_dir / "trajectory.csv"), read_footsteps(run_dir / "footsteps.csv")


@pytest.mark.parametrize("name", SCENARIOS)
def test_run_writes_every_output(runs, name):
    d = runs[name]
    metrics, traj, steps = load(d)
    for key in ("scenario", "sim_time_s", "wall_s", "steps", "foot_length_m", "foot_width_m",
                "com_height_m", "mean_velocity", "zmp_margin_min_m", "mpc_solve_ms", "qp_failures"):
        assert key in metrics, key
    assert set(metrics["mpc_solve_ms"]) == {"median", "p95", "max"}
    for col in ("t", "com_x", "com_y", "com_z", "comd_x", "comd_y", "comdd_x", "comdd_y",
                "zmp_x", "zmp_y", "yaw", "support"):
        assert col in traj, col
    assert set(np.unique(traj["support"])) <= {"left", "right", "double"}
    assert list(steps) == ["side", "x", "y", "yaw", "t_land", "t_lift"]
    assert np.sum(steps["t_land"] == 0) == 2  # the two initial feet
    assert metrics["steps"] == len(steps["side"]) - 2
    for f in ("walk_xy.png", "velocities.png", "zmp_support.png", "replay.html", "diagram.dot"):
        assert (d / f).stat().st_size > 1000, f
    assert "pattern_generator" in (d / "diagram.dot").read_text()
    assert metrics["sim_time_s"] == pytest.approx(12.0, abs=0.01)
    assert metrics["qp_failures"] == 0


@pytest.mark.parametrize("name", SCENARIOS)
def test_zmp_inside_support_polygon_at_every_tick(runs, name):
    """The ZMP recomputed from the CoM columns, z = c - (c_z/g)(c_ddot - f/m) (eq. 3.5 with
    the push's share of the acceleration removed), lies inside the support polygon (the
    support sole in single support, the hull of both soles in double support) at every tick."""
    metrics, traj, _ = load(runs[name])
    p = WalkingParameters()
    h_g = metrics["com_height_m"] / GRAVITY
    zx = traj["com_x"] - h_g * (traj["comdd_x"] - traj["push_x"] / p.mass)
    zy = traj["com_y"] - h_g * (traj["comdd_y"] - traj["push_y"] / p.mass)
    np.testing.assert_allclose(zx, traj["zmp_x"], atol=1e-6)
    np.testing.assert_allclose(zy, traj["zmp_y"], atol=1e-6)
    foot = FootGeometry(metrics["foot_length_m"], metrics["foot_width_m"])
    margins = []
    for i in range(len(zx)):
        left = (traj["left_x"][i], traj["left_y"][i], traj["left_yaw"][i])
        right = (traj["right_x"][i], traj["right_y"][i], traj["right_yaw"][i])
        poly = support_polygon(str(traj["support"][i]), left, right, foot)
        margins.append(signed_distance_to_polygon((zx[i], zy[i]), poly))
    margins = np.array(margins)
    assert margins.min() > 0.0, f"ZMP outside by {-margins.min():.4f} m at t={traj['t'][margins.argmin()]}"
    assert metrics["zmp_margin_min_m"] == pytest.approx(margins.min(), abs=1e-6)
    # A single-support foot really is off the ground: the swing foot is lifted.
    single = traj["support"] != "double"
    swing_z = np.where(traj["support"] == "left", traj["right_z"], traj["left_z"])
    assert np.max(swing_z[single]) == pytest.approx(p.step_height, rel=0.05)


def test_walk_forward_tracks_velocity_and_stops(runs):
    metrics, traj, steps = load(runs["walk-forward"])
    vx, vy, wz = metrics["mean_velocity"]
    assert abs(vx - 0.2) <= 0.05 * 0.2
    assert abs(vy) <= 0.01 and abs(wz) <= 1e-6
    # Stopped in double support, at rest, the feet side by side.
    assert traj["support"][-1] == "double"
    assert metrics["final_speed_mps"] < 1e-3
    last = {s: i for i, s in enumerate(steps["side"])}
    dx = steps["x"][last["left"]] - steps["x"][last["right"]]
    assert abs(dx) < 0.1
    assert 0.19 <= steps["y"][last["left"]] - steps["y"][last["right"]] <= 0.41


def test_walk_turn_tracks_yaw_rate(runs):
    metrics, traj, steps = load(runs["walk-turn"])
    vx, vy, wz = metrics["mean_velocity"]
    assert abs(wz - 0.2) <= 0.05 * 0.2
    assert abs(math.hypot(vx, vy) - 0.2) <= 0.05 * 0.2
    assert abs(steps["yaw"][-1] - traj["yaw"][-1]) < 0.35  # the feet turned with the trunk


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_footstep_inside_reachability_of_the_foot_before(runs, name):
    _, _, steps = load(runs[name])
    p = WalkingParameters()
    order = np.argsort(steps["t_land"], kind="stable")
    last = {}
    for i in order:
        side = str(steps["side"][i])
        other = "right" if side == "left" else "left"
        if steps["t_land"][i] > 0:
            j = last[other]
            R = np.array([[math.cos(steps["yaw"][j]), math.sin(steps["yaw"][j])],
                          [-math.sin(steps["yaw"][j]), math.cos(steps["yaw"][j])]])
            local = R @ np.array([steps["x"][i] - steps["x"][j], steps["y"][i] - steps["y"][j]])
            d = signed_distance_to_polygon(local, p.reachability_polygon(other))
            assert d >= -1e-6, f"footstep {i} outside the reach of footstep {j} by {-d:.4f} m"
        last[side] = i


def test_walk_push_is_recovered(runs):
    metrics, traj, _ = load(runs["walk-push"])
    assert metrics["push_recovered"]
    assert not metrics["fell"]
    after = metrics["velocity_after_push"]
    assert abs(after[0] - 0.2) <= 0.1 * 0.2 and abs(after[1]) <= 0.02
    # The push really pushed: the lateral velocity jumped during it.
    push = traj["push_y"] > 0
    assert np.any(push)
    dv = traj["comd_y"][np.nonzero(push)[0][-1] + 1] - traj["comd_y"][np.nonzero(push)[0][0]]
    impulse = metrics["pushes"][0]["impulse_Ns"][1]
    assert dv > 0.5 * impulse / WalkingParameters().mass


def test_a_run_clears_what_an_earlier_run_drew(meshcat, tmp_path):
    """One Meshcat for several runs: a run starts from an empty scene, so that its replay shows
    its own robot only (not, say, the reduced robot's feet beside the humanoid)."""
    from pydrake.geometry import Sphere

    from vbdrake.viz.meshcat_walking import VBDRAKE_PATHS

    stale = [f"{p}/stale" for p in VBDRAKE_PATHS] + ["stale"]  # "stale": /drake/stale
    for path in stale:
        meshcat.SetObject(path, Sphere(0.01))
    run_scenario(load_scenario("walk-forward", ["duration=0.3"]), tmp_path / "run",
                 meshcat=meshcat, progress=False, plots=False)
    assert not [p for p in stale if meshcat.HasPath(p)]
    assert meshcat.HasPath("/walking/left_foot")
    html = (tmp_path / "run" / "replay.html").read_text()
    commands = [base64.b64decode(b) for b in
                re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', html)]
    assert any(b"/walking/left_foot" in c for c in commands)
    assert not any(b"/stale" in c for c in commands)


def test_a_run_draws_its_diagram(tmp_path, monkeypatch):
    """diagram.dot always; diagram.svg beside it when Graphviz's dot is installed: an SVG
    document naming the systems (the pattern generator among them). Without dot, no SVG and
    the run is ok."""
    import shutil
    import xml.etree.ElementTree as ET

    scenario = load_scenario("walk-forward", ["duration=0.3"])
    if shutil.which("dot") is None:
        pytest.skip("Graphviz's dot is not installed (apt-get install graphviz)")
    run_scenario(scenario, tmp_path / "svg", progress=False)
    svg = tmp_path / "svg" / "diagram.svg"
    root = ET.parse(svg).getroot()
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    texts = {t.text for t in root.iter("{http://www.w3.org/2000/svg}text")}
    for name in ("pattern_generator", "station", "reference_velocity"):  # the systems
        assert f"name={name}" in texts, (name, sorted(texts)[:30])
    assert {"com_state", "zmp_reference"} <= texts  # and their ports
    assert "pattern_generator" in (tmp_path / "svg" / "diagram.dot").read_text()

    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)  # as if without Graphviz
    metrics = run_scenario(scenario, tmp_path / "nosvg", progress=False, plots=False)
    assert metrics["status"] == "ok"
    assert (tmp_path / "nosvg" / "diagram.dot").exists()
    assert not (tmp_path / "nosvg" / "diagram.svg").exists()


def test_overrides_reach_nested_fields():
    s = load_scenario("walk-forward", ["reference_velocity=[0.25,0.05,0.1]", "duration=8",
                                       "walking.foot.width=0.12", "walking.com_height=0.8"])
    assert s.tasks[0].reference_velocity == [0.25, 0.05, 0.1]  # the flat key reaches the task
    assert s.duration == 8.0 and s.walking.foot.width == 0.12 and s.walking.com_height == 0.8


@pytest.mark.parametrize("override, word", [
    ("bogus=1", "bogus"),
    ("walking.no_such=2", "no_such"),
    ("walking.com_height=-0.8", "com_height"),
    ("reference_velocity=[.nan,0,0]", "reference_velocity"),
    ("duration=abc", "duration"),
])
def test_bad_overrides_are_clear_errors(override, word):
    with pytest.raises(ValueError, match=word):
        load_scenario("walk-forward", [override])


def test_unknown_scenario_is_a_clear_error():
    with pytest.raises(ValueError, match="no-such-scenario"):
        load_scenario("no-such-scenario")


def test_cli_bad_key_exits_nonzero_with_one_line():
    r = subprocess.run([sys.executable, "-m", "vbdrake.cli", "run", "walk-forward", "--set",
                        "bogus=1", "--no-meshcat"], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "bogus" in lines[0]


def test_cli_list_names_the_scenarios():
    r = subprocess.run([sys.executable, "-m", "vbdrake.cli", "list"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0
    for name in SCENARIOS:
        assert name in r.stdout


def test_generator_ports_follow_the_gait():
    """Support-foot pose, swing reference and footstep plan agree with the support phase."""
    from pydrake.systems.analysis import Simulator

    from vbdrake.scenario.build import build

    s = load_scenario("walk-forward", ["duration=3"])
    rd = build(s)
    sim = Simulator(rd.diagram)
    gen = rd.generator
    ctx = gen.GetMyContextFromRoot(sim.get_mutable_context())
    seen_single = False
    for t in np.arange(0.05, 3.0, 0.05):
        sim.AdvanceTo(t)
        phase = gen.GetOutputPort("support_phase").Eval(ctx)
        support = gen.GetOutputPort("support_foot_pose").Eval(ctx)
        swing = gen.GetOutputPort("swing_foot_reference").Eval(ctx)
        plan = gen.GetOutputPort("footsteps").Eval(ctx)
        if phase.phase == "single":  # single support: the swing foot is the other one
            seen_single = True
            side = phase.support_side
            stance = gen.GetOutputPort(f"{side}_foot_pose").Eval(ctx)
            np.testing.assert_allclose(support, stance)
            assert support[2] == 0.0
            assert swing.side == ("right" if side == "left" else "left") == phase.swing_side
            if plan.swing is not None:  # None only at the lift-off instant, before its update
                assert plan.swing[0] != side
                assert plan.swing[1] <= t <= plan.swing[2] + 1e-9
            assert swing.pose[2] >= 0.0  # the swing foot is not below the ground
    assert seen_single
