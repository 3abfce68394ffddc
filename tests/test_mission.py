"""The mission (issue 15): the whole thesis in one run on the humanoid, read from the files it
writes (metrics.json, trajectory.csv, events.csv, frames.csv, mission.png), as a user would.

The full missions (the default layout, ``vbdrake run mission``, and a second layout) are
slow (minutes); the default suite runs the default layout's plan phase, the safe stand of an
event that never comes, and the layouts the planner or the cameras cannot serve (refused
before anything is built, with one line)."""

import csv
import json
import math
import subprocess
import sys

import pytest

from vbdrake.scenarios import load_scenario, run_scenario

# The second layout: the landmark to the left of the stairs, another start, the stairs 0.3 m
# further on and 6 cm steps.
SECOND_LAYOUT = ["scene.stairs.start=3.3", "scene.stairs.rise=0.06",
                 "tasks[0].landmark.center=[3.7,1.3]", "initial_com=[0.6,0.1]",
                 f"initial_yaw={math.atan2(1.2, 3.1):.4f}"]
# The default layout cut after the planner's arrival (20.6 s): the plan phase and the switch.
FIRST_PHASE = ["duration=22"]


def run(tmp_path, overrides=(), name="mission"):
    out = tmp_path / name
    run_scenario(load_scenario("mission", list(overrides)), out, progress=False)
    return out, json.loads((out / "metrics.json").read_text())


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def check_mission(out, m, top_height):
    """The issue's "Must show" on one run's files (``top_height``: the stairs' top, which the
    robot must have climbed to)."""
    assert m["status"] == "ok", m.get("mission_status")
    assert m["mission_status"] == "completed" and m["completed"]
    assert not m["fell"] and m["qp_failures"] == 0 and m["wbc_failures"] == 0
    assert m["toe_stubs"] == 0
    assert m["landing_height_error_max_m"] <= 0.01
    assert m["highest_landing_m"] == pytest.approx(top_height, abs=0.01)  # it climbed
    phases = m["phases"]
    assert [p["name"] for p in phases] == ["plan", "terrain", "servo"]
    assert all(p["completed"] for p in phases)
    for a, b in zip(phases[:-1], phases[1:]):  # in order, each ending where the next begins
        assert a["t_start"] < a["t_end"] == b["t_start"] < b["t_end"]
    assert m["landmark_visible_fraction"] >= 0.95
    assert m["max_abs_bearing_rad"] <= m["camera_half_fov_rad"]
    assert m["localization_error_median_m"] <= 0.05
    assert m["final_position_error_m"] <= 0.03
    assert m["final_yaw_error_rad"] <= 0.03
    # the files: the phase and the estimate beside the truth, the switches, the plots
    rows = read_csv(out / "trajectory.csv")
    assert {"mode", "est_x", "est_y", "est_yaw", "est_valid", "com_x", "com_y"} <= set(rows[0])
    modes = [r["mode"] for r in rows]
    assert modes[0] == "plan" and modes[-1] == "done"
    order = [k for i, k in enumerate(modes) if i == 0 or k != modes[i - 1]]
    assert order == ["plan", "terrain", "servo", "done"]
    events = read_csv(out / "events.csv")
    assert [(e["phase_from"], e["phase_to"]) for e in events] == [
        ("", "plan"), ("plan", "terrain"), ("terrain", "servo"), ("servo", "done")]
    assert events[1]["cause"] == "arrived" and events[3]["cause"] == "servo_converged"
    for p, e in zip(phases, events[1:]):
        assert float(e["t"]) == pytest.approx(p["t_end"], abs=1e-3)
    for name in ("mission.png", "frames.csv", "landings.csv", "diagram.dot"):
        assert (out / name).stat().st_size > 0


@pytest.mark.slow
def test_the_mission(tmp_path):
    """``vbdrake run mission``: every check of the issue's "Must show" (the speed is measured
    and reported, not asserted: it is the machine's)."""
    out, m = run(tmp_path)
    check_mission(out, m, 0.24)


@pytest.mark.slow
def test_a_second_layout_passes_the_same_checks(tmp_path):
    """The landmark on the other side of the stairs, another start, the stairs 0.3 m further
    and 6 cm steps."""
    out, m = run(tmp_path, SECOND_LAYOUT, "second")
    check_mission(out, m, 0.18)
    assert m["goal"] == pytest.approx([2.1, 0.0])  # derived: approach m before the stairs


def test_the_plan_phase_keeps_the_landmark_in_view_and_localizes(tmp_path):
    """In the default suite (about a minute): the mission's plan phase, cut after the switch
    to the terrain phase. The whole mission needs more than 40 s of simulation (slow tests):
    the footholds refuse the floor the pitched cameras have not seen, so the plan must start
    at least 1.5 m from the goal (the layout check), and there is no shorter layout that
    reaches the landing."""
    out, m = run(tmp_path, FIRST_PHASE, "first")
    assert not m["fell"] and m["qp_failures"] == 0 and m["wbc_failures"] == 0
    plan, terrain, servo = m["phases"]
    assert plan["completed"] and terrain["t_start"] == plan["t_end"] < 22.0
    assert not terrain["completed"] and servo["t_start"] is None
    assert m["mission_status"] == "incomplete (terrain)" and m["status"] == "failed"
    assert m["landmark_visible_fraction"] >= 0.95
    assert m["max_abs_bearing_rad"] <= m["camera_half_fov_rad"]
    assert m["localization_error_median_m"] <= 0.05
    # the planner reached its goal region on the estimate: the true CoM there too
    rows = read_csv(out / "trajectory.csv")
    at = next(r for r in rows if r["mode"] == "terrain")
    assert math.hypot(float(at["com_x"]) - m["goal"][0], float(at["com_y"]) - m["goal"][1]) < 0.1
    frames = read_csv(out / "frames.csv")
    assert {"t", "phase", "faces_seen", "est_x", "com_x", "error", "bearing"} <= set(frames[0])


def test_an_event_that_never_comes_ends_in_the_safe_stand(tmp_path):
    """The planner's arrival never comes within the plan phase's timeout: the mission is
    aborted (status failed, not completed), the robot stops in double support and stands,
    and the run ends end_after s later."""
    out, m = run(tmp_path, FIRST_PHASE + ["tasks[0].supervisor.plan_timeout=3.0"], "abort")
    assert m["status"] == "failed" and m["mission_status"] == "aborted"
    assert not m["completed"] and not m["fell"]
    assert [(p["name"], p["completed"]) for p in m["phases"]] == [
        ("plan", False), ("terrain", False), ("servo", False)]
    assert m["phases"][0]["t_end"] == pytest.approx(3.0, abs=0.11)
    events = read_csv(out / "events.csv")
    assert events[-1]["phase_to"] == "aborted" and events[-1]["cause"].startswith("timeout")
    assert m["sim_time_s"] == pytest.approx(float(events[-1]["t"]) + 4.0, abs=0.02)
    rows = read_csv(out / "trajectory.csv")
    assert rows[-1]["mode"] == "aborted" and m["final_support"] == "double"
    assert m["final_speed_mps"] < 0.02
    assert all(abs(float(rows[-1][k])) < 1e-9 for k in ("ref_vx", "ref_vy", "ref_wz"))


@pytest.mark.parametrize("override, words", [
    (["tasks[0].planner.phi_max=0.5"], ["leave the camera's image", "phi_max"]),
    (["tasks[0].landmark.center=[3.6,0.0]"], ["landmark.center", "stairs"]),
    (["initial_yaw=1.2"], ["out of view", "facing it"]),
    (["tasks[0].goal=[2.6,0.0]"], ["goal", "before the first riser"]),
    (["initial_com=[2.6,-0.3]", "initial_yaw=-0.91"], ["passes", "from the landmark"]),
    (["tasks[0].target.pose=[2.0,0.0,0.0]"], ["target pose", "landing"]),
    (["initial_com=[1.1,0.1]", "initial_yaw=-0.5337"], ["stereo pair sees", "start farther"]),
])
def test_a_layout_that_cannot_be_served_is_refused_in_one_line(tmp_path, override, words):
    """Refused before anything is built or run: a ValueError of one line naming what to
    change, and nothing written."""
    out = tmp_path / "refused"
    with pytest.raises(ValueError) as e:
        run_scenario(load_scenario("mission", override), out, progress=False)
    text = str(e.value)
    assert "\n" not in text and all(w in text for w in words), text
    assert not out.exists()


def test_the_cli_refuses_a_bad_layout_with_one_line_and_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vbdrake.cli", "run", "mission", "--no-meshcat",
                        "--out", str(tmp_path / "x"), "--set", "tasks[0].planner.phi_max=0.5"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "WARNING" not in ln]
    assert len(lines) == 1 and "phi_max" in lines[0], r.stderr
