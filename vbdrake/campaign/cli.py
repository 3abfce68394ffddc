"""The command line of a campaign: ``vbdrake sweep`` (the package's docstring,
:mod:`vbdrake.campaign`, is its reference)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vbdrake.campaign.driver import DEFAULT_TIMEOUT_S, run_campaign
from vbdrake.campaign.engines import ray_available
from vbdrake.campaign.plan import plan_campaign
from vbdrake.campaign.plots import DEFAULT_PLOT_METRICS, KIND_PLOT_METRICS, default_plot_metrics


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    import vbdrake.campaign  # its docstring is the reference of vbdrake sweep

    p = subparsers.add_parser("sweep", help="run a scenario over seeds and parameter grids",
                              description=vbdrake.campaign.__doc__.split("\n\n")[0])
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
