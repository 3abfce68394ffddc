"""A campaign's ``plot_<metric>.png``: each metric of summary.csv against each swept value,
and which metrics a sweep plots by default (by the scenario's kind).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from vbdrake.campaign.summary import RunRecord, summary_table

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
