"""Campaigns: one scenario run per seed and grid point, on Ray or a local process pool.

``vbdrake sweep SCENARIO [--seeds N] [--grid KEY=START:STOP:STEP | KEY=[v1,v2,...] ...]
[--set KEY=VALUE ...] [--out DIR] [--address ADDRESS] [--engine ray|process] [--timeout S]``

**The plan.** The runs are the cartesian product of the grids (in the order given, the first
grid varying slowest; ``START:STOP:STEP`` includes ``STOP`` within a float tolerance) times
the seeds ``0 .. N-1``, seed varying fastest. A run's overrides are the ``--set`` texts, then
one ``KEY=VALUE`` per grid, then ``seed=i``; its id is a hash of the scenario name and those
overrides, so the same run has the same id in every campaign that contains it.

**The files.** ``DIR/runs/<id>/`` holds the scenario's own output files (``metrics.json``,
``trajectory.csv``, ``footsteps.csv``, ``scenario.yaml`` -- the fully resolved scenario --,
``diagram.dot``; the PNGs and ``diagram.svg`` with ``--plots``) and ``run.json``: overrides,
seed, status (``ok``, ``failed``, ``timeout``), error, wall time, host and the ``vbdrake run``
command that repeats the run. ``DIR/summary.csv`` has one row per run in plan order: the run id, the swept values,
the seed, every scalar of ``metrics.json`` (nested dicts flattened as ``mpc_solve_ms.median``,
lists as ``mean_velocity_0``, ``mean_velocity_1``, ...), the status, the error and the run's
wall time. ``DIR/plot_<metric>.png`` draws each ``--plot-metric`` against each swept value.

**The engines.** Each run is a ``@ray.remote`` task of one CPU on a local Ray cluster started
for the campaign, or on the cluster at ``--address``. Without Ray (or with ``--engine
process``) the same task runs in a ``concurrent.futures.ProcessPoolExecutor``. Either way the
task runs the scenario in a fresh process of its own, forked from a forkserver that imported
pydrake and vbdrake once per worker (a new Ray worker per run, ``max_calls=1``, pays ~1.2 s
of imports each time, longer than a short run), in a temporary folder, and returns the
files' bytes: the driver writes every run folder itself, so the workers need the same
vbdrake install but no shared file system. The driver keeps as many runs in flight as the
cluster has CPUs (Ray's "limit pending tasks" pattern) and leaves the placing to the engine.

**Failures and resuming.** An exception in a run (a grid value the scenario rejects at load,
say ``walking.com_height=-1``) records the run as ``failed`` with the error's first line, and
its traceback in ``traceback.txt``; a run whose process dies (a crash) is ``failed`` too. A
run still going after ``--timeout`` seconds has its process killed, inside a C++ solve as
anywhere, and is recorded as ``timeout`` (with Ray, a task that does not answer either is
cancelled by force). Neither stops the campaign. Started again with the same ``--out``, a
campaign skips every run whose ``run.json`` says ``ok`` for the same overrides and the same
scenario file; the others run again. ``vbdrake sweep`` exits 1 when a run is not ``ok``
(failed or timed out; a run that fell is ``ok`` here, its metrics say ``fell``) unless
``--allow-failures`` is given, 2 for a bad plan, 130 when interrupted.

**Reproducibility.** A run depends only on its scenario file, its overrides and its seed:
repeated anywhere, with ``vbdrake run`` or in another campaign, it gives the same
``metrics.json`` except the metrics that measure time (:func:`is_timing_column`: wall
times, solve times in ms, the real-time factor ``rtf``). A worker whose scenario file differs
from the driver's (a cluster node on another checkout) fails the run instead of running
something else. The code is the other input: ``run.json`` keeps a hash of the vbdrake sources
on the driver and on the worker, and ``vbdrake sweep`` warns about ok runs (new, or kept from
an earlier start) whose sources differ from the driver's.

Examples (``tutorials/02_campaigns.md`` walks through them)::

    # The largest lateral push walk-push survives: a 24-point grid of the push force (N, 0.1 s).
    vbdrake sweep walk-push --grid 'pushes[0].force[1]=0:230:10' --out campaigns/push
    # summary.csv: the largest pushes[0].force[1] whose push_recovered is True.

    # A weight of the MPC against the seeds and the stop time.
    vbdrake sweep walk-forward --seeds 3 --grid walking.zmp_weight=[1e-6,1e-4,1e-2] \\
        --grid stop_time=4:6:1 --set duration=6

    # Localization noise vs a holonomic robot (the planner scenarios, once they exist):
    vbdrake sweep planner-noise --seeds 20 --out campaigns/noise
    vbdrake sweep planner-holonomic --seeds 20 --out campaigns/holonomic

    # On an existing Ray cluster (every node with the same vbdrake checkout installed):
    vbdrake sweep walk-push --grid 'pushes[0].force[1]=0:230:10' --address ray://head:10001
"""

from __future__ import annotations

import argparse
import csv
import dataclasses as dc
import hashlib
import itertools
import json
import math
import os
import re
import shutil
import socket
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

# Metrics that measure wall time (kept in summary.csv, left out of reproducibility checks):
# these names, and every name that holds ``wall_s`` or ends in ``_ms`` (solve times such as
# ``mpc_solve_ms.median``). A scenario kind that adds a timing metric adds its name here.
TIMING_METRICS = ("wall_s", "wall_s_total", "run_wall_s", "rtf",  # the runner, the campaign
                  "field_build_s", "plan_s", "build_s")  # the planner kind
DEFAULT_PLOT_METRICS = ("mean_velocity_0", "zmp_margin_min_m", "push_recovered")
# What a sweep plots when --plot-metric is not given, by scenario kind (others: the above).
KIND_PLOT_METRICS = {
    "planner": ("final_position_error_m", "in_place_rotations", "max_abs_bearing_rad"),
    "servo": ("steps_to_converge", "final_position_error_m", "zmp_margin_min_m"),
    "reconstruct": ("completeness", "ate_rmse_m"),
    "rough": ("landing_height_error_max_m", "zmp_margin_min_m", "fell"),
}


def default_plot_metrics(kind: str) -> tuple[str, ...]:
    """The summary.csv columns a sweep of a ``kind`` scenario plots by default."""
    return KIND_PLOT_METRICS.get(kind, DEFAULT_PLOT_METRICS)
DEFAULT_TIMEOUT_S = 600.0
# A task that has not answered this long after its run's timeout is cancelled by force (Ray).
CANCEL_GRACE_S = 30.0


def is_timing_column(name: str) -> bool:
    """Whether a summary.csv column measures wall time (``pushes_0.force_1``: no)."""
    parts = [re.sub(r"(_\d+)+$", "", part) for part in name.split(".")]
    return any(p in TIMING_METRICS or "wall_s" in p or p.endswith("_ms") for p in parts)


# ----------------------------------------------------------------------------------------
# The plan
# ----------------------------------------------------------------------------------------
@dc.dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: the scenario with these overrides."""

    run_id: str
    index: int  # position in the plan
    scenario: str  # a name of diagrams/ or an absolute path
    overrides: tuple[str, ...]  # KEY=VALUE texts, in the order load_scenario applies them
    swept: tuple[tuple[str, object], ...]  # (grid key, value) of this run
    seed: int

    def command(self) -> str:
        """The ``vbdrake run`` command line that repeats this run."""
        sets = " ".join(f"--set '{o}'" for o in self.overrides)
        return f"vbdrake run {self.scenario} {sets} --no-meshcat"


def _number(text: str, what: str):
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        pass
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: {text!r} is not a finite number")
    return v


def _yaml_number(value):
    """The YAML reader leaves ``1e-6`` (no dot) a string: make it the number it means."""
    if isinstance(value, str):
        try:
            v = float(value)
        except ValueError:
            return value
        return v if math.isfinite(v) else value
    return value


def parse_grid(text: str) -> tuple[str, list]:
    """``KEY=START:STOP:STEP`` (STOP included within 1e-9 steps) or ``KEY=[v1, v2, ...]``
    (YAML values) -> (KEY, values). Raises ValueError naming the text."""
    if "=" not in text:
        raise ValueError(f"--grid expects KEY=START:STOP:STEP or KEY=[v1,v2,...], got {text!r}")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ValueError(f"--grid {text!r} has no key")
    if raw.startswith("["):
        from pydrake.common.yaml import yaml_load

        try:
            values = yaml_load(data=f"value: {raw}")["value"]
        except Exception as exc:
            first = str(exc).splitlines()[0]
            raise ValueError(f"--grid {text!r}: not a YAML list ({first})") from None
        if not isinstance(values, list) or not values:
            raise ValueError(f"--grid {text!r}: expected a non-empty list [v1, v2, ...]")
        return key, [_yaml_number(v) for v in values]
    parts = raw.split(":")
    if len(parts) != 3:
        raise ValueError(f"--grid {text!r}: expected START:STOP:STEP or [v1, v2, ...]")
    start, stop, step = (_number(p, f"--grid {text!r}") for p in parts)
    if step == 0 or (stop - start) * step < 0:
        raise ValueError(f"--grid {text!r}: step {step} does not go from {start} to {stop}")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > 100_000:
        raise ValueError(f"--grid {text!r}: {n} points")
    if all(isinstance(v, int) for v in (start, stop, step)):
        return key, [start + i * step for i in range(n)]
    # Rounded so that 0.1 * 3 is written 0.3: the override text, hence the run id, is stable.
    return key, [round(start + i * step, 12) for i in range(n)]


def _value_text(value) -> str:
    """A value as YAML flow text (JSON is YAML): 4, 0.3, true, "a", [0.1, 0.0]."""
    return json.dumps(value)


def run_id(scenario: str, overrides: Sequence[str]) -> str:
    blob = json.dumps({"scenario": scenario, "overrides": list(overrides)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def scenario_file(scenario: str) -> Path:
    """The YAML file ``load_scenario(scenario)`` reads."""
    from vbdrake.scenarios import DIAGRAMS_DIR

    path = Path(scenario)
    return (DIAGRAMS_DIR / f"{scenario}.yaml") if not path.suffix else path.resolve()


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def source_sha256() -> str:
    """A hash of the vbdrake package's Python sources as they are on disk: the code a run
    used, as far as a campaign can tell (run.json keeps the driver's and the worker's)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def _non_scalar_field(key: str) -> str | None:
    """The type of the scenario field ``key`` names if it is a list, dict or config block
    (``reference_velocity``, ``walking``), else None."""
    import typing

    from vbdrake.scenarios import Scenario

    node = Scenario
    try:
        for part in key.split("."):
            base, *indices = part.replace("]", "").split("[")
            node = typing.get_type_hints(node)[base]
            for _ in indices:
                node = typing.get_args(node)[0]
    except (KeyError, IndexError, TypeError, NameError):
        return None  # left to the runs, which report what load_scenario says
    if dc.is_dataclass(node) or typing.get_origin(node) in (list, dict):
        return getattr(node, "__name__", None) or str(node)
    return None


def plan_campaign(scenario: str, seeds: int = 1, grids: Sequence[str] = (),
                  sets: Sequence[str] = ()) -> list[RunSpec]:
    """The runs of a campaign, in plan order. Raises ValueError for an unknown scenario, a bad
    ``--set``, an unknown grid key or a malformed grid: values that only a run can judge (a
    negative CoM height) are left to the run, which records its failure."""
    from vbdrake import scenarios

    if seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {seeds}")
    scenarios.load_scenario(scenario, list(sets))  # the scenario and its --set are valid
    if not Path(scenario).suffix:
        name = scenario
    else:  # a path: absolute, so that a worker in another folder finds it
        name = str(Path(scenario).resolve())
    axes = []
    for text in grids:
        key, values = parse_grid(text)
        scenarios._check_path(scenarios.Scenario, key)
        if key == "seed":
            raise ValueError("the seeds come from --seeds N, not from a grid over seed")
        if key in [k for k, _ in axes]:
            raise ValueError(f"--grid {key} given twice")
        kind = _non_scalar_field(key)
        if kind and not all(isinstance(v, (list, dict)) for v in values):
            example = f"{key}[0]" if kind in ("list", "dict") else f"{key}.FIELD"
            raise ValueError(f"--grid {key}: not a scalar field ({kind}); sweep an element "
                             f"or field ({example}=...), or whole values ({key}=[[...], [...]])")
        axes.append((key, values))
    for text in sets:
        if text.split("=", 1)[0].strip() == "seed":
            raise ValueError("the seeds come from --seeds N, not from --set seed=...")
    plan = []
    for point in itertools.product(*[values for _, values in axes]):
        swept = tuple((key, v) for (key, _), v in zip(axes, point))
        for seed in range(seeds):
            overrides = (*sets, *(f"{k}={_value_text(v)}" for k, v in swept), f"seed={seed}")
            plan.append(RunSpec(run_id(name, overrides), len(plan), name, overrides, swept, seed))
    ids = [s.run_id for s in plan]
    if len(set(ids)) != len(ids):
        raise ValueError("the grid repeats a point (two runs with the same overrides)")
    return plan


# ----------------------------------------------------------------------------------------
# One run, in a fresh process forked for it
# ----------------------------------------------------------------------------------------
_RUN_CONTEXT = None  # this worker's multiprocessing context (its forkserver), made once


def _run_context():
    """A forkserver that has imported pydrake and vbdrake once, so that every run gets a
    fresh process in milliseconds instead of the ~1.2 s of a new interpreter's imports."""
    global _RUN_CONTEXT
    if _RUN_CONTEXT is None:
        import multiprocessing

        if "forkserver" in multiprocessing.get_all_start_methods():
            from vbdrake.scenarios import KIND_MODULES

            _RUN_CONTEXT = multiprocessing.get_context("forkserver")
            _RUN_CONTEXT.set_forkserver_preload(
                ["vbdrake.scenarios", "vbdrake.viz.plots", *KIND_MODULES.values()])
        else:
            _RUN_CONTEXT = multiprocessing.get_context("spawn")
    return _RUN_CONTEXT


def _run_in_child(payload: dict, out: str, conn) -> None:
    """The run itself, in its own process: writes into ``out``, sends (status, error, tb)."""
    import multiprocessing
    import threading

    parent = multiprocessing.parent_process()
    if parent is not None:  # the worker died (cancelled, interrupted): do not run on alone
        threading.Thread(target=lambda: (parent.join(), os._exit(1)), daemon=True).start()
    try:
        from vbdrake.scenarios import load_scenario, run_scenario

        sha = file_sha256(scenario_file(payload["scenario"]))
        if payload.get("scenario_sha256") and sha != payload["scenario_sha256"]:
            raise RuntimeError(f"this worker's {scenario_file(payload['scenario'])} differs from "
                               f"the driver's (sha256 {sha[:12]} vs "
                               f"{payload['scenario_sha256'][:12]})")
        scenario = load_scenario(payload["scenario"], list(payload["overrides"]))
        run_scenario(scenario, out, progress=False, plots=payload.get("plots", False))
        conn.send(("ok", "", ""))
    except Exception as exc:  # recorded, never raised: the campaign goes on
        lines = str(exc).strip().splitlines()
        conn.send(("failed", f"{type(exc).__name__}: {lines[0] if lines else ''}",
                   traceback.format_exc()))


def execute_run(payload: dict) -> dict:
    """Run one scenario in a fresh process and a temporary folder; return its status, error,
    wall time and the bytes of the files it wrote.

    ``payload``: scenario, overrides, scenario_sha256 (the driver's file), timeout (s or None),
    plots. This is the Ray task and the process pool's job: everything it needs is in
    ``payload``, everything it produced in the returned dict. The run's process is killed at
    the timeout, wherever it is (inside a C++ solve too); if it dies, the run failed."""
    import types

    ctx = _run_context()
    worker_source = source_sha256()
    status, error, files = "ok", "", {}
    with tempfile.TemporaryDirectory(prefix="vbdrake_run_") as tmp:
        receive, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_run_in_child, args=(payload, tmp, send), daemon=True)
        # The child needs nothing of this process's __main__ (a Ray worker's script, say):
        # hide it, or multiprocessing re-runs that script in every child.
        main = sys.modules["__main__"]
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            proc.start()
        finally:
            sys.modules["__main__"] = main
        t0 = time.perf_counter()  # the run's wall time: from its process's start
        send.close()
        timeout = payload.get("timeout")
        try:
            if receive.poll(timeout):
                status, error, tb = receive.recv()
                if tb:
                    files["traceback.txt"] = tb.encode()
            else:
                proc.kill()
                status, error = "timeout", f"timed out after {timeout} s"
        except EOFError:  # the process ended without a word: a crash
            proc.join(5.0)
            status, error = "failed", f"the run's process died (exit code {proc.exitcode})"
        finally:
            receive.close()
            proc.join(10.0)
            if proc.is_alive():
                proc.kill()
        wall_s = time.perf_counter() - t0
        for p in sorted(Path(tmp).rglob("*")):
            if p.is_file():
                files[str(p.relative_to(tmp))] = p.read_bytes()
    return {"status": status, "error": error, "files": files, "wall_s": wall_s,
            "source_sha256": worker_source, "host": socket.gethostname(), "pid": proc.pid}


# ----------------------------------------------------------------------------------------
# Engines: Ray, or a process pool, behind one interface
# ----------------------------------------------------------------------------------------
class RayEngine:
    """Each run a ``@ray.remote`` task of 1 CPU (:func:`execute_run`, which forks the run's
    own process). Starts a local cluster of ``workers`` CPUs, connects to ``address``, or uses
    the Ray already initialized in this process (then left running). ``max_calls=1`` would
    also replace the Ray worker after every run: ~1.2 s of imports each time, for nothing."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None,
                 max_calls: int = 0):
        import ray

        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(address="local", num_cpus=workers or os.cpu_count(), include_dashboard=False,
                         log_to_driver=False)
            self._started = True
        self.slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._task = ray.remote(num_cpus=1, max_calls=max_calls, max_retries=1)(execute_run)

    def submit(self, payload: dict):
        return self._task.remote(payload)

    def wait(self, handles: list, timeout: float) -> list:
        ready, _ = self._ray.wait(handles, num_returns=1, timeout=timeout)
        if ready:  # and every other one ready by now
            ready, _ = self._ray.wait(handles, num_returns=len(handles), timeout=0)
        return ready

    def result(self, handle) -> dict:
        return self._ray.get(handle)

    def cancel(self, handle) -> bool:
        self._ray.cancel(handle, force=True)
        return True

    def close(self, interrupted: bool = False) -> None:
        if self._started:
            self._ray.shutdown()


class ProcessEngine:
    """The fallback: a ``ProcessPoolExecutor`` of ``workers`` spawned processes, each running
    :func:`execute_run` (which forks the run's own process) for one run after another."""

    name = "process"

    def __init__(self, workers: int | None = None):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.slots = workers or os.cpu_count() or 1
        self._pool = ProcessPoolExecutor(max_workers=self.slots,
                                         mp_context=multiprocessing.get_context("spawn"))

    def submit(self, payload: dict):
        return self._pool.submit(execute_run, payload)

    def wait(self, handles: list, timeout: float) -> list:
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def result(self, handle) -> dict:
        return handle.result()

    def cancel(self, handle) -> bool:
        return handle.cancel()  # a running job ends at its own timeout

    def close(self, interrupted: bool = False) -> None:
        if interrupted:  # do not wait for the runs in flight (their processes follow)
            for proc in list(getattr(self._pool, "_processes", {}).values()):
                proc.terminate()
        self._pool.shutdown(wait=not interrupted, cancel_futures=True)


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def make_engine(engine: str = "auto", address: str | None = None, workers: int | None = None):
    """``auto``: Ray if it can be imported, else the process pool."""
    if engine not in ("auto", "ray", "process"):
        raise ValueError(f"--engine must be ray or process, got {engine!r}")
    if engine == "auto":
        engine = "ray" if (ray_available() or address) else "process"
    if engine == "ray":
        if not ray_available():
            raise ValueError("--engine ray: ray is not installed (pip install 'vbdrake[cluster]')")
        return RayEngine(address=address, workers=workers)
    if address:
        raise ValueError("--address needs the ray engine")
    return ProcessEngine(workers=workers)


# ----------------------------------------------------------------------------------------
# Records, summary and plots
# ----------------------------------------------------------------------------------------
@dc.dataclass
class RunRecord:
    spec: RunSpec
    status: str  # ok, failed, timeout, pending (not run yet: an interrupted campaign)
    error: str = ""
    wall_s: float = math.nan
    metrics: dict | None = None
    other_source: bool = False  # made by a vbdrake source other than this campaign's


@dc.dataclass
class CampaignResult:
    out_dir: Path
    records: list[RunRecord]  # plan order
    executed: int  # runs made by this call
    skipped: int  # runs already ok in out_dir
    engine: str
    summary_path: Path
    plot_paths: list[Path]
    source_sha256: str = ""  # the driver's vbdrake source

    def other_source(self) -> list[RunRecord]:
        """The ok runs whose vbdrake source differed from the driver's (an edited checkout,
        a cluster node on another commit): their rows may not reproduce."""
        return [r for r in self.records if r.status == "ok" and r.other_source]

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.records)


def flatten_metrics(metrics: dict, prefix: str = "") -> dict:
    """Scalars of a metrics dict: nested dicts as ``a.b``, list elements as ``a_0``, ``a_1``."""
    flat = {}

    def visit(name, value):
        if isinstance(value, dict):
            for k, v in value.items():
                visit(f"{name}.{k}" if name else str(k), v)
        elif isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                visit(f"{name}_{i}", v)
        else:
            flat[name] = value

    visit(prefix, metrics)
    return flat


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # round-trips: the same run writes the same text
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)


def summary_table(records: Sequence[RunRecord]) -> tuple[list[str], list[list[str]]]:
    """summary.csv's header and rows, in plan order."""
    keys = [k for k, _ in records[0].spec.swept] if records else []
    metric_cols: dict[str, None] = {}
    flats = []
    for r in records:
        flat = flatten_metrics(r.metrics) if r.metrics else {}
        flats.append(flat)
        metric_cols.update(dict.fromkeys(flat))
    fixed = ["run_id", *keys, "seed", "status", "error", "run_wall_s"]
    for name in fixed:  # a metric of the same name (the planner's seed) is the run's own
        metric_cols.pop(name, None)
    header = ["run_id", *keys, "seed", *metric_cols, "status", "error", "run_wall_s"]
    rows = []
    for r, flat in zip(records, flats):
        swept = dict(r.spec.swept)
        rows.append([r.spec.run_id, *(_cell(swept[k]) for k in keys), str(r.spec.seed),
                     *(_cell(flat.get(c)) for c in metric_cols), r.status, r.error,
                     "" if math.isnan(r.wall_s) else f"{r.wall_s:.3f}"])
    return header, rows


def write_summary(path: Path, records: Sequence[RunRecord]) -> None:
    header, rows = summary_table(records)
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    tmp.replace(path)


def read_summary(path) -> list[dict[str, str]]:
    """summary.csv as a list of {column: text}, in plan order."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _as_float(text) -> float:
    if text in ("True", "False"):
        return float(text == "True")
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def plot_metrics(out_dir: Path, records: Sequence[RunRecord], metrics: Sequence[str],
                 scenario: str) -> list[Path]:
    """``plot_<metric>.png``: the metric of every ok run against each swept value (against
    the seed when nothing is swept), the mean over the runs at each value as a line, and the
    failed or timed-out runs as red crosses on the axis. Metrics no run has are skipped."""
    import numpy as np
    from matplotlib.figure import Figure

    header, rows = summary_table(records)
    if not records:
        return []
    keys = [k for k, _ in records[0].spec.swept] or ["seed"]
    table = [dict(zip(header, row)) for row in rows]
    paths = []
    for metric in metrics:
        if metric not in header:
            continue
        xs_keys = [k for k in keys if all(math.isfinite(_as_float(t[k])) for t in table)]
        if not xs_keys:
            continue
        fig = Figure(figsize=(5.5 * len(xs_keys), 4.0), layout="constrained")
        axes = fig.subplots(1, len(xs_keys), squeeze=False)[0]
        for ax, key in zip(axes, xs_keys):
            ok = [t for t in table if t["status"] == "ok" and math.isfinite(_as_float(t[metric]))]
            bad = [t for t in table if t["status"] != "ok" and t["status"] != "pending"]
            x = np.array([_as_float(t[key]) for t in ok])
            y = np.array([_as_float(t[metric]) for t in ok])
            ax.plot(x, y, "o", color="tab:blue", alpha=0.5, label=f"{len(ok)} ok runs")
            if len(x):
                ux = np.unique(x)
                ax.plot(ux, [y[x == u].mean() for u in ux], "-", color="tab:blue", label="mean")
            if bad:
                ax.plot([_as_float(t[key]) for t in bad], [0.02] * len(bad), "x", color="tab:red",
                        markersize=9, transform=ax.get_xaxis_transform(),
                        label=f"{len(bad)} failed or timed out")
            ax.set_xlabel(key)
            ax.set_ylabel(metric)
            ax.set_title(f"{Path(scenario).stem}: {metric}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in metric)
        path = out_dir / f"plot_{safe}.png"
        fig.savefig(path, dpi=100)
        paths.append(path)
    return paths


# ----------------------------------------------------------------------------------------
# The campaign
# ----------------------------------------------------------------------------------------
def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(path)


def _done_record(run_dir: Path, spec: RunSpec, scenario_sha: str, source: str) -> RunRecord | None:
    """The record of a run already ok in ``run_dir`` for the same overrides and scenario file."""
    try:
        info = json.loads((run_dir / "run.json").read_text())
        metrics = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if (info.get("status") != "ok" or info.get("overrides") != list(spec.overrides)
            or info.get("scenario_sha256") != scenario_sha):
        return None
    used = {info.get("vbdrake_source_sha256"), info.get("worker_source_sha256")}
    return RunRecord(spec, "ok", "", float(info.get("wall_s", math.nan)), metrics,
                     other_source=used != {source})


def _store(run_dir: Path, spec: RunSpec, result: dict, scenario_sha: str, source: str,
           engine: str) -> RunRecord:
    """Write a run's files, then its run.json (last: an ok run.json means complete files)."""
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    for rel, data in result.get("files", {}).items():
        p = run_dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    metrics = None
    status, error = result["status"], result.get("error", "")
    if status == "ok":
        try:
            metrics = json.loads((run_dir / "metrics.json").read_text())
        except (OSError, ValueError) as exc:
            status, error = "failed", f"no readable metrics.json ({exc})"
    _write_json(run_dir / "run.json", {
        "run_id": spec.run_id, "scenario": spec.scenario, "overrides": list(spec.overrides),
        "swept": dict(spec.swept), "seed": spec.seed, "status": status, "error": error,
        "wall_s": result.get("wall_s"), "host": result.get("host"), "pid": result.get("pid"),
        "engine": engine, "scenario_sha256": scenario_sha, "command": spec.command(),
        "vbdrake_source_sha256": source, "worker_source_sha256": result.get("source_sha256"),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    })
    return RunRecord(spec, status, error, float(result.get("wall_s") or math.nan), metrics,
                     other_source=result.get("source_sha256", source) != source)


def run_campaign(plan: Sequence[RunSpec], out_dir, engine="auto", address: str | None = None,
                 timeout: float | None = DEFAULT_TIMEOUT_S, plots: bool = False,
                 plot_metric_names: Sequence[str] = DEFAULT_PLOT_METRICS,
                 workers: int | None = None, progress: bool = True,
                 on_run_done: Callable[[RunRecord], None] | None = None) -> CampaignResult:
    """Run every run of ``plan`` not already ok in ``out_dir``; write run folders,
    summary.csv and the plots. ``engine``: "ray", "process", "auto" or an engine object
    (then left open). ``on_run_done(record)`` is called in the driver after each run is
    stored; an exception it raises stops the campaign as an interrupt would (the runs in
    flight are lost, the stored ones kept)."""
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    if not plan:
        raise ValueError("the campaign has no runs")
    scenario = plan[0].scenario
    scenario_sha = file_sha256(scenario_file(scenario))
    source = source_sha256()
    _write_json(out / "campaign.json", {
        "scenario": scenario, "scenario_sha256": scenario_sha, "vbdrake_source_sha256": source,
        "runs": len(plan),
        "swept": [k for k, _ in plan[0].swept],
        "seeds": len({s.seed for s in plan}), "run_ids": [s.run_id for s in plan]})

    records: dict[str, RunRecord] = {}
    for spec in plan:
        rec = _done_record(out / "runs" / spec.run_id, spec, scenario_sha, source)
        if rec is not None:
            records[spec.run_id] = rec
    skipped = len(records)
    todo = [s for s in plan if s.run_id not in records]

    own_engine = isinstance(engine, str)
    eng = make_engine(engine, address, workers) if (own_engine and todo) else engine
    engine_name = getattr(eng, "name", str(engine))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), initial=skipped, unit="run", file=sys.stderr,
                   desc=f"sweep {Path(scenario).stem} ({engine_name})")
    counts = {"done": skipped, "failed": 0}

    def show(advance: int = 0):
        if bar is not None:
            bar.set_postfix_str(f"done {counts['done']}, failed {counts['failed']}, "
                                f"left {len(plan) - counts['done']}", refresh=not advance)
            bar.update(advance)

    show()
    executed = 0
    interrupted = True
    queue = list(reversed(todo))
    in_flight: dict = {}  # handle -> (spec, hand-over time)
    try:
        while queue or in_flight:
            while queue and len(in_flight) < eng.slots:
                spec = queue.pop()
                payload = {"scenario": spec.scenario, "overrides": list(spec.overrides),
                           "scenario_sha256": scenario_sha, "timeout": timeout, "plots": plots}
                in_flight[eng.submit(payload)] = (spec, time.perf_counter())
            finished = []
            for h in eng.wait(list(in_flight), timeout=1.0):
                spec, _ = in_flight.pop(h)
                try:
                    result = eng.result(h)
                except Exception as exc:  # the engine lost the run (worker crash, ...)
                    lines = str(exc).strip().splitlines()
                    result = {"status": "failed",
                              "error": f"{type(exc).__name__}: {lines[0] if lines else ''}"}
                finished.append((spec, result))
            if timeout is not None:
                now = time.perf_counter()
                for h, (spec, t0) in list(in_flight.items()):
                    if now - t0 > timeout + CANCEL_GRACE_S and eng.cancel(h):
                        in_flight.pop(h)
                        finished.append((spec, {"status": "timeout", "wall_s": now - t0,
                                                "error": f"timed out after {timeout} s "
                                                         "(cancelled by force)"}))
            for spec, result in finished:
                rec = _store(out / "runs" / spec.run_id, spec, result, scenario_sha, source,
                             engine_name)
                records[spec.run_id] = rec
                executed += 1
                counts["done"] += 1
                counts["failed"] += rec.status != "ok"
                show(advance=1)
                if on_run_done is not None:
                    on_run_done(rec)
        interrupted = False
    finally:
        if bar is not None:
            bar.close()
        if interrupted:  # the runs in flight are lost: stop them rather than let them run on
            for h in in_flight:
                try:
                    eng.cancel(h)
                except Exception:  # noqa: BLE001  (already finished; the interrupt matters)
                    pass
        if own_engine and todo:
            eng.close(interrupted=interrupted)
        ordered = [records.get(s.run_id) or RunRecord(s, "pending") for s in plan]
        write_summary(out / "summary.csv", ordered)
    plot_paths = plot_metrics(out, ordered, plot_metric_names, scenario)
    return CampaignResult(out, ordered, executed, skipped, engine_name, out / "summary.csv",
                          plot_paths, source)


# ----------------------------------------------------------------------------------------
# The command line: ``vbdrake sweep``
# ----------------------------------------------------------------------------------------
def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="run a scenario over seeds and parameter grids",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", help="scenario name (vbdrake list) or a YAML path")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="seeds 0..N-1 (default 1)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:STEP",
                   help="a swept scalar field: START:STOP:STEP (STOP included) or [v1,v2,...] "
                        "(repeatable: the cartesian product)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field in every run (repeatable)")
    p.add_argument("--out", metavar="DIR", help="campaign folder (default campaigns/SCENARIO)")
    p.add_argument("--address", help="an existing Ray cluster (ray.init(address=...))")
    p.add_argument("--engine", choices=("ray", "process"),
                   help="default: ray if installed, else a local process pool")
    p.add_argument("--workers", type=int, help="CPUs of the local cluster or pool (default all)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"seconds before a run is stopped and recorded as timeout "
                        f"(default {DEFAULT_TIMEOUT_S:g})")
    p.add_argument("--plots", action="store_true", help="also write each run's PNGs")
    p.add_argument("--plot-metric", action="append", metavar="METRIC",
                   help="a summary.csv column to plot against the swept values (repeatable; "
                        f"default by the scenario's kind: {', '.join(DEFAULT_PLOT_METRICS)}; "
                        + "; ".join(f"{k}: {', '.join(v)}" for k, v in KIND_PLOT_METRICS.items())
                        + ")")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--allow-failures", action="store_true",
                   help="exit 0 even if some runs failed or timed out (default: exit 1)")
    p.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args) -> int:
    try:
        plan = plan_campaign(args.scenario, args.seeds, args.grid, args.set)
        from vbdrake.scenarios import load_scenario

        plot_names = args.plot_metric or default_plot_metrics(
            load_scenario(args.scenario, list(args.set or [])).kind)
    except ValueError as exc:
        print(f"vbdrake: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("campaigns") / Path(args.scenario).stem)
    if args.engine is None and not args.address and not ray_available():
        print("vbdrake: ray is not installed (pip install 'vbdrake[cluster]'): the runs go to "
              "a local process pool", file=sys.stderr)
    try:
        result = run_campaign(plan, out, engine=args.engine or "auto", address=args.address,
                              timeout=args.timeout, plots=args.plots,
                              plot_metric_names=plot_names,
                              workers=args.workers,
                              progress=not args.quiet)
    except ValueError as exc:
        print(f"vbdrake: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\ninterrupted: the runs done are kept in {out}/runs; the same command resumes",
              file=sys.stderr)
        return 130
    missing = [m for m in (args.plot_metric or []) if m not in
               {p.stem[len("plot_"):] for p in result.plot_paths}]
    if missing:
        print(f"vbdrake: no plot for {', '.join(missing)} (not a numeric summary.csv column)",
              file=sys.stderr)
    other = result.other_source()
    if other:
        print(f"vbdrake: {len(other)} ok runs were made by a vbdrake source other than this one "
              f"(an edited checkout or another node's; see run.json): they may not reproduce; "
              f"delete their runs/<id>/ to make them again", file=sys.stderr)
    print(f"{len(plan)} runs on {result.engine}: {result.count('ok')} ok, "
          f"{result.count('failed')} failed, {result.count('timeout')} timed out "
          f"({result.executed} run now, {result.skipped} already done)")
    print(f"Results in {out}/ (summary.csv, runs/<id>/, "
          f"{', '.join(p.name for p in result.plot_paths) or 'no plots'})")
    not_ok = len(plan) - result.count("ok")
    if not_ok and not args.allow_failures:
        print(f"vbdrake: {not_ok} of {len(plan)} runs not ok (--allow-failures: exit 0 anyway)",
              file=sys.stderr)
        return 1
    return 0
