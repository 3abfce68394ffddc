"""Trustworthy runs: a run folder is replaced as a whole or not at all, metrics.json always
says how the run ended (strict JSON), and ``vbdrake run`` exits with a code that says it too
(0 ok, 1 fell or failed, 2 bad input, 3 internal error, 130 interrupted), bad input in one
line. Short walk-forward runs, through ``vbdrake.cli.main`` as a user would."""

import fcntl
import json
import math
import os
import signal

import pytest
from pydrake.systems.analysis import Simulator

from vbdrake.cli import main
from vbdrake.scenarios import load_scenario, run_scenario

FAST = ["--set", "duration=1.5", "--no-meshcat", "--quiet"]


def run_cli(out, *args, scenario="walk-forward"):
    return main(["run", scenario, *FAST, *args, "--out", str(out)])


def strict_json(path):
    """metrics.json read by a parser that refuses NaN and Infinity."""
    def refuse(name):
        raise ValueError(f"{path}: {name} is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def stderr_lines(capsys):
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]


def siblings(out):
    """What else the run left beside its folder (partial folders, locks)."""
    return sorted(p.name for p in out.parent.iterdir() if p.name != out.name)


def test_rerun_replaces_the_folder_as_a_whole(tmp_path):
    out = tmp_path / "run"
    assert run_cli(out) == 0
    # an earlier run's files that this run does not write (a servo run's features.csv)
    (out / "features.csv").write_text("stale\n")
    (out / "traceback.txt").write_text("stale\n")
    assert run_cli(out) == 0
    assert not (out / "features.csv").exists() and not (out / "traceback.txt").exists()
    m = strict_json(out / "metrics.json")
    assert m["status"] == "ok" and m["sim_time_s"] == pytest.approx(1.5)
    assert siblings(out) == []  # no partial folder, no lock file left


def test_a_plot_that_raises_still_lands_the_folder_with_status_error(tmp_path, monkeypatch,
                                                                     capsys):
    from vbdrake.viz import plots

    def broken(*args, **kwargs):
        raise RuntimeError("the plot broke")

    monkeypatch.setattr(plots, "plot_velocities", broken)
    out = tmp_path / "run"
    assert run_cli(out) == 3
    lines = stderr_lines(capsys)
    assert len(lines) == 1 and "RuntimeError: the plot broke" in lines[0], lines
    assert "Traceback" not in lines[0] and "traceback.txt" in lines[0]
    m = strict_json(out / "metrics.json")
    assert m["status"] == "error" and m["error"] == "RuntimeError: the plot broke"
    # the metrics computed before the plots are kept
    assert m["sim_time_s"] == pytest.approx(1.5) and m["qp_failures"] == 0
    tb = (out / "traceback.txt").read_text()
    assert "Traceback" in tb and "the plot broke" in tb and "plot_velocities" not in lines[0]
    assert (out / "trajectory.csv").exists() and siblings(out) == []


@pytest.mark.parametrize("how", ["KeyboardInterrupt", "SIGINT"])
def test_an_interrupt_leaves_the_previous_folder_and_names_the_partial(tmp_path, monkeypatch,
                                                                       capsys, how):
    out = tmp_path / "run"
    run_scenario(load_scenario("walk-forward", ["duration=0.5"]), out, progress=False,
                 plots=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls = []
    advance = Simulator.AdvanceTo

    def interrupted_after_20_steps(self, t):
        calls.append(t)
        if len(calls) == 20:
            if how == "SIGINT":  # the real signal: Python raises at its next check
                os.kill(os.getpid(), signal.SIGINT)
            else:
                raise KeyboardInterrupt
        return advance(self, t)

    monkeypatch.setattr(Simulator, "AdvanceTo", interrupted_after_20_steps)
    assert run_cli(out) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # untouched
    left = siblings(out)
    assert len(left) == 1 and left[0].startswith("run.interrupted-"), left
    m = strict_json(tmp_path / left[0] / "metrics.json")
    assert m["status"] == "interrupted" and 0.15 <= m["sim_time_s"] <= 0.25
    lines = stderr_lines(capsys)
    assert len(lines) == 1 and "interrupted" in lines[0] and left[0] in lines[0]


@pytest.mark.parametrize("error, code", [(ValueError, 2), (RuntimeError, 3)])
def test_a_build_that_raises(tmp_path, monkeypatch, capsys, error, code):
    """A ValueError while building (a kind refusing its configuration) is bad input: nothing
    lands, the previous folder stays. Any other exception lands the folder with status error."""
    import vbdrake.scenario.build as sc

    out = tmp_path / "run"
    run_scenario(load_scenario("walk-forward", ["duration=0.3"]), out, progress=False,
                 plots=False)
    before = (out / "metrics.json").read_text()

    def build(scenario, meshcat=None):
        raise error("servo.goal [9, 9, 0]: the target is not visible")

    monkeypatch.setattr(sc, "build", build)
    assert run_cli(out) == code
    lines = stderr_lines(capsys)
    assert len(lines) == 1 and "not visible" in lines[0] and "Traceback" not in lines[0], lines
    assert siblings(out) == []
    if error is ValueError:
        assert (out / "metrics.json").read_text() == before
    else:
        m = strict_json(out / "metrics.json")
        assert m["status"] == "error" and m["error"].startswith("RuntimeError: servo.goal")
        assert m["sim_time_s"] == 0.0 and not (out / "trajectory.csv").exists()
        assert "build" in (out / "traceback.txt").read_text()


def test_the_lock_refuses_a_second_writer(tmp_path, capsys):
    out = tmp_path / "run"
    with open(tmp_path / "run.lock", "w") as fh:  # another writer holds the folder
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert run_cli(out) == 2
    lines = stderr_lines(capsys)
    assert len(lines) == 1 and "being written by another run" in lines[0], lines
    assert not out.exists()
    assert run_cli(out) == 0  # released: the next writer gets it


def test_metrics_of_a_very_short_run_are_strict_json(tmp_path):
    m = run_scenario(load_scenario("walk-forward", ["duration=0.3"]), tmp_path / "run",
                     progress=False, plots=False)
    saved = strict_json(tmp_path / "run" / "metrics.json")
    assert saved["mean_velocity"] == [None, None, None]  # no steady window in 0.3 s: null
    assert saved["status"] == "ok" and m == saved  # the returned metrics are the file's


def test_a_fall_exits_1(tmp_path):
    out = tmp_path / "run"
    code = main(["run", "walk-push", "--set", "pushes=[{t: 1.0, duration: 0.1, force: [0, 2000]}]",
                 "--set", "duration=3", "--no-meshcat", "--quiet", "--out", str(out)])
    assert code == 1
    m = strict_json(out / "metrics.json")
    assert m["status"] == "fell" and m["fell"] and m["sim_time_s"] < 3.0


BAD_SETS = {
    "overlapping pushes": ("pushes=[{t: 1, duration: 0.5, force: [0, 10]}, "
                           "{t: 1.2, duration: 0.1, force: [0, 10]}]", "overlap"),
    "negative push time": ("pushes=[{t: -1, duration: 0.1, force: [0, 10]}]", "pushes[0].t"),
    "index out of range": ("commands[5].t=1", "commands has 0 elements"),
    "malformed YAML": ("walking.com_height=[1,", "not valid YAML"),
    "NaN duration": ("duration=nan", "duration"),
    "NaN stop_time": ("stop_time=.nan", "stop_time"),
}


@pytest.mark.parametrize("what", BAD_SETS)
def test_a_bad_override_is_one_line_and_exit_2(tmp_path, capsys, what):
    text, word = BAD_SETS[what]
    assert main(["run", "walk-forward", "--set", text, "--no-meshcat", "--quiet",
                 "--out", str(tmp_path / "run")]) == 2
    lines = stderr_lines(capsys)
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in lines[0], lines
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("text, words", [
    ("duration: [1,\nfoo: 2\n", ["bad.yaml", "line 3", "not valid YAML"]),
    ("duration: 1\n  x: : 2\n", ["bad.yaml", "line 2", "not valid YAML"]),
    ("- duration\n- 2\n", ["bad.yaml", "not a YAML mapping"]),
])
def test_a_bad_scenario_file_is_one_line_and_exit_2(tmp_path, capsys, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert main(["run", str(path), "--no-meshcat", "--quiet", "--out", str(tmp_path / "r")]) == 2
    lines = stderr_lines(capsys)
    assert len(lines) == 1 and "Traceback" not in lines[0], lines
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_out_naming_a_file_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "notes.txt"
    path.write_text("mine\n")
    assert run_cli(path) == 2
    lines = stderr_lines(capsys)
    assert len(lines) == 1 and "notes.txt" in lines[0] and "file" in lines[0], lines
    assert path.read_text() == "mine\n"


def test_out_that_is_not_a_run_folder_is_refused(tmp_path, capsys):
    """A run replaces its folder as a whole: never a folder of other files (a home folder)."""
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("mine\n")
    assert run_cli(tmp_path / "mine") == 2
    assert "not a run's folder" in stderr_lines(capsys)[0]
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "mine\n"


def test_vs_compare_carries_the_worst_sub_run_status(tmp_path, monkeypatch):
    """The comparison's own metrics.json says the worst of its two runs' status (a fall of
    one of them here, the runs themselves stood in for)."""
    import vbdrake.scenarios as sc

    real = sc.run_scenario

    def sub_run(scenario, out, **kw):
        out.mkdir(parents=True)
        fell = scenario.name.endswith("-decoupled")
        return {"scenario": scenario.name, "status": "fell" if fell else "ok", "fell": fell,
                "qp_failures": 0}

    monkeypatch.setattr(sc, "run_scenario", sub_run)
    m = real(load_scenario("vs-compare"), tmp_path / "run", progress=False, plots=False)
    saved = strict_json(tmp_path / "run" / "metrics.json")
    assert saved == m
    assert m["status"] == "fell" and m["fell"] and m["coupled"]["status"] == "ok"


def test_sweep_exits_1_when_a_run_failed_unless_allowed(tmp_path, capsys):
    args = ["sweep", "walk-forward", "--grid", "walking.com_height=[-1]", "--set",
            "duration=0.3", "--engine", "process", "--workers", "1", "--quiet",
            "--out", str(tmp_path / "c")]
    assert main(args) == 1
    assert "1 of 1 runs not ok" in capsys.readouterr().err
    assert main([*args, "--allow-failures"]) == 0


def test_non_finite_metrics_are_null_not_nan(tmp_path):
    from vbdrake.scenarios import write_metrics

    data = write_metrics(tmp_path / "m.json", {"a": math.nan, "b": [1.0, math.inf],
                                               "c": {"d": -math.inf}})
    assert data == {"a": None, "b": [1.0, None], "c": {"d": None}}
    assert strict_json(tmp_path / "m.json") == data
