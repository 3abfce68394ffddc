"""Wall time of a 24-run campaign on Ray against the same runs one after another.

The campaign is ``walk-push`` over the lateral push force ``pushes[0].force[1] = 0:230:10`` N
(24 runs, 0.1 s at t = 5.1 s; 12 simulated seconds each unless ``--duration``), without the
per-run PNGs. It is run:

- one after another in this process (``load_scenario`` + ``run_scenario``): the baseline;
- on a local Ray cluster of ``--workers`` CPUs as ``vbdrake sweep`` runs it: each run a task,
  the run in a process forked for it from the worker's forkserver (pydrake imported once);
- the same with a new Ray worker for every task (``max_calls=1``), which imports pydrake and
  vbdrake each time;
- on the process-pool fallback.

Ray's start-up cost is timed from ``ray.init`` to the first (empty) task done, and to the first
scenario run done in a fresh worker (which imports pydrake). Every campaign's summary.csv is
checked against the baseline's, timing columns left out, and the largest push survived is
printed. About 2 minutes here. Run:
``python benchmarks/bench_campaign.py [--duration S] [--workers N] [--skip-process] [--keep]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from vbdrake.campaign import (RunRecord, is_timing_column, plan_campaign, read_summary,
                              run_campaign, scenario_file, write_summary)
from vbdrake.campaign.engines import RayEngine, execute_run
from vbdrake.campaign.plan import file_sha256
from vbdrake.scenarios import load_scenario, run_scenario

SCENARIO = "walk-push"
GRID = "pushes[0].force[1]=0:230:10"


def comparable(path: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if not is_timing_column(k)} for r in read_summary(path)]


def one_after_another(plan, out: Path) -> float:
    t0 = time.perf_counter()
    records = []
    for spec in plan:
        metrics = run_scenario(load_scenario(spec.scenario, list(spec.overrides)),
                               out / "runs" / spec.run_id, progress=False, plots=False)
        records.append(RunRecord(spec, "ok", "", 0.0, metrics))
    wall = time.perf_counter() - t0
    write_summary(out / "summary.csv", records)
    return wall


def campaign(plan, out: Path, **kw) -> tuple[float, object]:
    t0 = time.perf_counter()
    result = run_campaign(plan, out, progress=False, plot_metric_names=(), **kw)
    return time.perf_counter() - t0, result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds per run (default the scenario's 12 s)")
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--skip-process", action="store_true", help="no process-pool campaign")
    ap.add_argument("--keep", action="store_true", help="keep the campaigns' folders")
    args = ap.parse_args(argv)
    sets = [f"duration={args.duration}"] if args.duration else []
    plan = plan_campaign(SCENARIO, 1, [GRID], sets)
    shortened = f", {sets[0]}" if sets else ""
    print(f"bench_campaign: {len(plan)} runs of {SCENARIO} ({GRID}{shortened}), "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}", flush=True)
    root = Path(tempfile.mkdtemp(prefix="bench_campaign_"))

    serial_s = one_after_another(plan, root / "serial")
    base = comparable(root / "serial" / "summary.csv")
    print(f"  one after another (in this process): {serial_s:6.1f} s "
          f"({serial_s / len(plan):.2f} s per run)", flush=True)

    t0 = time.perf_counter()
    import ray

    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
    t_init = time.perf_counter() - t0
    ray.get(ray.remote(lambda: 1).remote())
    t_empty = time.perf_counter() - t0
    payload = {"scenario": plan[0].scenario, "overrides": list(plan[0].overrides),
               "scenario_sha256": file_sha256(scenario_file(SCENARIO)), "timeout": None}
    t1 = time.perf_counter()
    first = ray.get(ray.remote(num_cpus=1)(execute_run).remote(payload))
    t_first_run = time.perf_counter() - t1
    print(f"  Ray start-up: import ray {t_import:.2f} s, ray.init {t_init:.2f} s, ray.init to "
          f"first empty task done {t_empty:.2f} s; then the first run task {t_first_run:.2f} s "
          f"(the run's own process {first['wall_s']:.2f} s; the rest is the worker's "
          f"forkserver importing pydrake)", flush=True)

    results = {}
    variants = [("ray", "Ray (vbdrake sweep)", {"engine": "ray"}),
                ("ray_max_calls_1", "Ray, a new worker per task",
                 {"engine": RayEngine(max_calls=1)})]
    if not args.skip_process:
        variants.append(("process", "process pool", {"engine": "process", "workers": args.workers}))
    for key, label, kw in variants:
        out = root / key
        wall, result = campaign(plan, out, **kw)
        same = comparable(out / "summary.csv") == base
        results[key] = wall
        print(f"  {label:28s} {wall:6.1f} s, speed-up x{serial_s / wall:.2f} "
              f"(one after another / campaign), {result.count('ok')}/{len(plan)} ok, "
              f"summary.csv {'identical to' if same else 'DIFFERENT from'} the baseline's "
              f"(timing columns left out)", flush=True)
    ray.shutdown()
    ray_s = results["ray"]
    print(f"  wall-time ratio, campaign on Ray / one after another: {ray_s / serial_s:.2f} on a "
          f"running cluster, {(ray_s + t_empty) / serial_s:.2f} counting ray.init to the "
          f"first task")

    rows = read_summary(root / "serial" / "summary.csv")
    survived = [float(r["pushes_0.force_1"]) for r in rows if r["push_recovered"] == "True"]
    failed = [float(r["pushes_0.force_1"]) for r in rows if r["push_recovered"] != "True"]
    if survived and failed:  # runs long enough to see the push (t = 5.1 s) and the recovery
        print(f"  walk-push survives a lateral push of up to {max(survived):.0f} N for 0.1 s "
              f"(first failure at {min(failed):.0f} N)")
    print(f"  load average at the end {os.getloadavg()[0]:.2f}"
          + (f"; files in {root}" if args.keep else ""))
    if not args.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
