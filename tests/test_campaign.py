"""Campaigns (``vbdrake sweep``) on a local Ray cluster started here, and on the process pool.

The oracle of the sweep is the same runs made one by one in this process with
``run_scenario``: a run's metrics depend on its overrides alone, not on the engine, the worker
process or the order, so summary.csv must agree with them to the last digit once the columns
that measure wall time are left out. The physics checks that the swept value reached the
runs: each run's command stops at its own stop time, and a run that walks 1 s longer at
0.2 m/s ends 0.15-0.25 m farther (the stop takes part of the second).
"""

from __future__ import annotations

import csv
import json
import os

import pytest

from vbdrake.campaign import (RunRecord, is_timing_column, parse_grid, plan_campaign,
                              read_summary, run_campaign, scenario_file, write_summary)
from vbdrake.scenarios import load_scenario, run_scenario
from vbdrake.viz.plots import read_trajectory

# 2 seeds x 3 stop times of walk-forward, 6 s long: each run ~0.5 s of simulation.
SCENARIO = "walk-forward"
GRID = ["stop_time=4:6:1"]
SETS = ["duration=6"]
SEEDS = 2
REFERENCE_VX = 0.2  # m/s, walk-forward's command


@pytest.fixture(scope="module")
def ray_cluster():
    import ray

    # address="local": a fresh local cluster, never one a stale /tmp/ray record points at.
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def plan():
    return plan_campaign(SCENARIO, SEEDS, GRID, SETS)


@pytest.fixture(scope="module")
def one_by_one(plan, tmp_path_factory):
    """The summary.csv rows of the plan's runs made one after another in this process,
    timing columns left out."""
    root = tmp_path_factory.mktemp("one_by_one")
    records = []
    for spec in plan:
        scenario = load_scenario(spec.scenario, list(spec.overrides))
        metrics = run_scenario(scenario, root / spec.run_id, progress=False, plots=False)
        records.append(RunRecord(spec, "ok", "", 0.0, metrics))
    write_summary(root / "summary.csv", records)
    return without_timing(read_summary(root / "summary.csv"))


def without_timing(rows):
    return [{k: v for k, v in r.items() if not is_timing_column(k)} for r in rows]


def test_grid_values_include_stop_and_the_plan_is_their_product():
    # 0.3 / 0.1 = 2.9999999999999996 in floating point: STOP is still included, written 0.3.
    assert parse_grid("walking.zmp_weight=0:0.3:0.1") == ("walking.zmp_weight",
                                                          [0.0, 0.1, 0.2, 0.3])
    assert parse_grid("stop_time=4:6:1") == ("stop_time", [4, 5, 6])
    assert parse_grid("pushes[0].force[1]=0:230:10")[1] == list(range(0, 240, 10))  # 24 points
    assert parse_grid("x=1:0:-0.5")[1] == [1.0, 0.5, 0.0]
    assert parse_grid("walking.jerk_weight=[1e-6, 1e-4]")[1] == [1e-6, 1e-4]
    for bad in ("stop_time=4:6:0", "stop_time=6:4:1", "stop_time=4:6", "stop_time", "x=a:2:1"):
        with pytest.raises(ValueError, match="grid"):
            parse_grid(bad)

    plan = plan_campaign(SCENARIO, 3, ["stop_time=4:6:1", "walking.zmp_weight=[1e-6, 1e-3]"],
                         SETS)
    assert len(plan) == 3 * 2 * 3
    points = [(dict(s.swept)["stop_time"], dict(s.swept)["walking.zmp_weight"], s.seed)
              for s in plan]
    assert len(set(points)) == len(points)  # the cartesian product, each point once
    assert points[:4] == [(4, 1e-6, 0), (4, 1e-6, 1), (4, 1e-6, 2), (4, 1e-3, 0)]  # seed fastest
    assert plan[0].overrides == ("duration=6", "stop_time=4", "walking.zmp_weight=1e-06", "seed=0")
    # Ids are a function of the overrides: the same in another campaign holding the run.
    other = plan_campaign(SCENARIO, 1, ["stop_time=[4, 7]", "walking.zmp_weight=[1e-6]"], SETS)
    assert other[0].run_id == plan[0].run_id
    assert plan_campaign(SCENARIO, 3, ["stop_time=4:6:1", "walking.zmp_weight=[1e-6, 1e-3]"],
                         SETS) == plan
    with pytest.raises(ValueError, match="walking.com_heigth"):
        plan_campaign(SCENARIO, 1, ["walking.com_heigth=0.7:0.9:0.1"])
    with pytest.raises(ValueError, match="--seeds"):
        plan_campaign(SCENARIO, 2, [], ["seed=3"])
    with pytest.raises(ValueError, match="reference_velocity: not a scalar field"):
        plan_campaign(SCENARIO, 1, ["reference_velocity=0:0.2:0.1"])
    assert len(plan_campaign(SCENARIO, 1, ["reference_velocity[0]=0:0.2:0.1"])) == 3


def test_ray_sweep_gives_the_summary_of_the_runs_made_one_by_one(ray_cluster, plan, one_by_one,
                                                                tmp_path):
    expected = one_by_one
    result = run_campaign(plan, tmp_path, engine="ray", progress=False)
    assert result.engine == "ray" and result.executed == len(plan) == 6
    rows = read_summary(tmp_path / "summary.csv")
    assert without_timing(rows) == expected
    assert [r["run_id"] for r in rows] == [s.run_id for s in plan]  # plan order
    # The columns: swept value, seed, flattened metrics, status; timing kept in the file.
    header = list(rows[0])
    assert header[:3] == ["run_id", "stop_time", "seed"]
    for col in ("mean_velocity_0", "mpc_solve_ms.median", "zmp_margin_min_m", "wall_s",
                "status", "error", "run_wall_s"):
        assert col in header
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    # Each run in its own worker process, none in this one.
    pids = [json.loads((tmp_path / "runs" / s.run_id / "run.json").read_text())["pid"]
            for s in plan]
    assert len(set(pids)) == len(plan) and os.getpid() not in pids
    for r in rows:
        assert abs(float(r["mean_velocity_0"]) - REFERENCE_VX) <= 0.1 * REFERENCE_VX
        assert float(r["zmp_margin_min_m"]) > 0
    # The swept stop time reached each run: its command drops to zero at its stop time, and
    # walking longer ends farther (by 0.15-0.25 m per second at 0.2 m/s, stop phase included).
    for spec in plan:
        traj = read_trajectory(tmp_path / "runs" / spec.run_id / "trajectory.csv")
        walking = traj["t"][traj["ref_vx"] > 0.5 * REFERENCE_VX]
        assert walking[-1] == pytest.approx(dict(spec.swept)["stop_time"], abs=0.006)
    x = {int(r["stop_time"]): float(r["final_com_0"]) for r in rows}
    for t in (4, 5):
        assert 0.15 < x[t + 1] - x[t] < 0.25
    pngs = sorted(tmp_path.glob("plot_*.png"))
    assert [p.name for p in pngs] == ["plot_mean_velocity_0.png", "plot_zmp_margin_min_m.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_failed_and_timed_out_runs_are_recorded_and_the_rest_complete(ray_cluster, tmp_path):
    # com_height -1 is rejected at load; 400 simulated seconds cannot finish in 5 s.
    plan = plan_campaign(SCENARIO, 1, ["duration=[4, 400]", "walking.com_height=[0.814, -1]"])
    result = run_campaign(plan, tmp_path, engine="ray", timeout=5.0, progress=False)
    rows = read_summary(tmp_path / "summary.csv")
    status = {(float(r["duration"]), float(r["walking.com_height"])): r for r in rows}
    assert status[(4, 0.814)]["status"] == "ok"
    assert status[(400, 0.814)]["status"] == "timeout"
    assert "timed out after 5.0 s" in status[(400, 0.814)]["error"]
    for d in (4, 400):
        r = status[(d, -1)]
        assert r["status"] == "failed"
        assert "com_height" in r["error"] and "-1" in r["error"]
        assert r["mean_velocity_0"] == ""  # no metrics for a failed run
        run_dir = tmp_path / "runs" / r["run_id"]
        assert json.loads((run_dir / "run.json").read_text())["status"] == "failed"
        assert "ValueError" in (run_dir / "traceback.txt").read_text()
    ok = status[(4, 0.814)]
    assert abs(float(ok["mean_velocity_0"]) - REFERENCE_VX) <= 0.1 * REFERENCE_VX
    assert (result.count("ok"), result.count("failed"), result.count("timeout")) == (1, 2, 1)
    # The timed-out run was stopped near its timeout, not run to its end (~30 s).
    assert float(status[(400, 0.814)]["run_wall_s"]) < 5.0 + 3.0


class Interrupt(Exception):
    pass


def test_interrupted_campaign_resumes_without_redoing_runs(ray_cluster, plan, one_by_one,
                                                           tmp_path):
    expected = one_by_one
    done = []

    def stop_after_two(record):
        done.append(record.spec.run_id)
        if len(done) == 2:
            raise Interrupt()

    # Interrupted on the process pool (the fallback engine) after 2 runs ...
    with pytest.raises(Interrupt):
        run_campaign(plan, tmp_path, engine="process", workers=2, progress=False,
                     on_run_done=stop_after_two)
    ok_dirs = [d for d in (tmp_path / "runs").iterdir()
               if json.loads((d / "run.json").read_text())["status"] == "ok"]
    assert sorted(d.name for d in ok_dirs) == sorted(done)
    partial = read_summary(tmp_path / "summary.csv")
    assert sorted(r["status"] for r in partial) == ["ok"] * 2 + ["pending"] * 4
    mtimes = {d.name: (d / "run.json").stat().st_mtime_ns for d in ok_dirs}

    # ... resumed on Ray: only the 4 others run, the 2 done are not touched.
    result = run_campaign(plan, tmp_path, engine="ray", progress=False)
    assert (result.executed, result.skipped) == (4, 2)
    assert {n: (tmp_path / "runs" / n / "run.json").stat().st_mtime_ns for n in mtimes} == mtimes
    assert without_timing(read_summary(tmp_path / "summary.csv")) == expected

    # A run whose run.json no longer says ok runs again, alone.
    victim = tmp_path / "runs" / plan[3].run_id / "run.json"
    info = json.loads(victim.read_text())
    victim.write_text(json.dumps(dict(info, status="failed")))
    result = run_campaign(plan, tmp_path, engine="ray", progress=False)
    assert (result.executed, result.skipped) == (1, 5)
    assert json.loads(victim.read_text())["status"] == "ok"
    assert without_timing(read_summary(tmp_path / "summary.csv")) == expected

    # A run made by other vbdrake sources (an edit since) is kept, and pointed out.
    info = json.loads(victim.read_text())
    victim.write_text(json.dumps(dict(info, vbdrake_source_sha256="0" * 64)))
    result = run_campaign(plan, tmp_path, engine="ray", progress=False)
    assert result.executed == 0
    assert plan[3].run_id in [r.spec.run_id for r in result.other_source()]


def test_a_changed_scenario_file_is_run_again(ray_cluster, tmp_path):
    scenario = tmp_path / "short-walk.yaml"
    text = scenario_file(SCENARIO).read_text()
    assert "duration: 12.0" in text
    scenario.write_text(text.replace("duration: 12.0", "duration: 3.0"))
    plan = plan_campaign(str(scenario), 1, ["stop_time=[2]"])
    first = run_campaign(plan, tmp_path / "c", engine="ray", progress=False)
    assert (first.executed, first.count("ok")) == (1, 1)
    assert run_campaign(plan, tmp_path / "c", engine="ray", progress=False).executed == 0
    scenario.write_text(scenario.read_text().replace("duration: 3.0", "duration: 3.5"))
    again = run_campaign(plan, tmp_path / "c", engine="ray", progress=False)
    assert again.executed == 1  # the old result is of another scenario: not reused
    assert again.records[0].metrics["sim_time_s"] == pytest.approx(3.5)


def test_cli_sweep(ray_cluster, tmp_path, capsys):
    from vbdrake.cli import main

    out = tmp_path / "c"
    assert main(["sweep", SCENARIO, "--grid", "stop_time=[3, 4]", "--set", "duration=4",
                 "--out", str(out), "--quiet", "--plot-metric", "final_com_0"]) == 0
    printed = capsys.readouterr().out
    assert "2 runs on ray: 2 ok, 0 failed, 0 timed out" in printed
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["stop_time"] for r in rows] == ["3", "4"]
    x3, x4 = (float(r["final_com_0"]) for r in rows)
    assert 0.15 < x4 - x3 < 0.25  # one more second of walking at 0.2 m/s
    assert (out / "plot_final_com_0.png").read_bytes()[:4] == b"\x89PNG"

    assert main(["sweep", SCENARIO, "--grid", "walking.comheight=0.7:0.9:0.1",
                 "--out", str(tmp_path / "bad")]) == 2
    assert "walking.comheight" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()



def test_summary_columns_are_unique_when_a_metric_repeats_the_seed(tmp_path):
    # the planner kind writes its seed into metrics.json; summary.csv keeps one seed column,
    # the run's (csv.DictReader would silently keep the last of two)
    spec = plan_campaign("planner-field", 2, [], ["duration=1"])[1]
    rec = RunRecord(spec, "ok", "", 0.0, {"seed": spec.seed, "final_position_error_m": 0.5})
    write_summary(tmp_path / "summary.csv", [rec])
    with open(tmp_path / "summary.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert len(header) == len(set(header)), header
    assert header.count("seed") == 1
    assert read_summary(tmp_path / "summary.csv")[0]["seed"] == str(spec.seed) == "1"
