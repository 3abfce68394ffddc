"""The records of a campaign's runs and ``summary.csv``: one row per run in plan order, the
metrics flattened (the package's docstring, :mod:`vbdrake.campaign`, "The files"), and which
columns measure time (:func:`is_timing_column`).
"""

from __future__ import annotations

import csv
import dataclasses as dc
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path

from vbdrake.campaign.plan import RunSpec

# Metrics that measure wall time (kept in summary.csv, left out of reproducibility checks):
# these names, and every name that holds ``wall_s`` or ends in ``_ms`` (solve times such as
# ``mpc_solve_ms.median``). A scenario kind that adds a timing metric adds its name here.
TIMING_METRICS = ("wall_s", "wall_s_total", "run_wall_s", "rtf",  # the runner, the campaign
                  "field_build_s", "plan_s", "build_s")  # the planner kind


def is_timing_column(name: str) -> bool:
    """Whether a summary.csv column measures wall time (``pushes_0.force_1``: no)."""
    parts = [re.sub(r"(_\d+)+$", "", part) for part in name.split(".")]
    return any(p in TIMING_METRICS or "wall_s" in p or p.endswith("_ms") for p in parts)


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
