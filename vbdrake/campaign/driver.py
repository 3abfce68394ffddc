"""The campaign itself: :func:`run_campaign` keeps the engine's slots busy, stores every run's
folder and ``run.json`` as it finishes, skips the runs already ok (resuming), and writes
summary.csv and the plots (the package's docstring, :mod:`vbdrake.campaign`, "Failures and
resuming").
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from vbdrake.campaign.engines import make_engine
from vbdrake.campaign.plan import RunSpec, file_sha256, scenario_file, source_sha256
from vbdrake.campaign.plots import DEFAULT_PLOT_METRICS, plot_metrics
from vbdrake.campaign.summary import CampaignResult, RunRecord, write_summary

DEFAULT_TIMEOUT_S = 600.0
# A task that has not answered this long after its run's timeout is cancelled by force (Ray).
CANCEL_GRACE_S = 30.0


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
