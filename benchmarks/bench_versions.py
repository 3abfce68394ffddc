"""Wall time of scenario runs: this checkout against another git revision, side by side.

``python benchmarks/bench_versions.py --ref REV [--reps 3] [NAME[:KEY=VALUE,...] ...]``

Checks REV out into a temporary git worktree and runs each scenario with it and with this
checkout in turn (old, new, new, old, ...; ``vbdrake run NAME --no-meshcat --quiet`` with the
overrides, each in a fresh process), and prints per scenario the medians of the simulation's
wall time (``metrics.json``'s ``wall_s``: from the simulator's initialization to the end, no
plots), of the whole process and of its CPU seconds (user + system: these hold best when
other work shares the machine), and the median of the new/old ratios pair by pair (a ratio
of runs made next to each other holds when the machine's speed drifts; the pairs alternate
old-new and new-old). Both trees run in this Python environment (the installed
dependencies), each with its own source first on the path. Default scenarios: one of each kind, shortened.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ["walk-forward", "walk-push", "humanoid-walk:duration=5", "planner-field:duration=15",
           "vs-coupled:duration=12", "reconstruct-floor:duration=5", "rough-stairs:duration=4"]


def run_once(tree: Path, name: str, sets: list[str], out: Path) -> tuple[float, float, float]:
    """(simulation wall s, process wall s, process CPU s) of one run of ``name`` with the
    sources of ``tree``. The CPU seconds (user + system, the child's own accounting) hold
    better than wall seconds when other work shares the machine."""
    cmd = [sys.executable, "-m", "vbdrake.cli", "run", name, "--no-meshcat", "--quiet",
           "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    env = dict(os.environ, PYTHONPATH=str(tree))
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    if r.returncode not in (0, 1):  # 1: the robot fell (a scenario that is meant to)
        raise SystemExit(f"{tree}: {name} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    m = json.loads((out / "metrics.json").read_text())
    return float(m["wall_s"]), wall, cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", required=True, help="the git revision to compare against")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("scenarios", nargs="*", default=DEFAULT,
                    help="NAME or NAME:KEY=VALUE,KEY=VALUE (the overrides of both runs)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="vbdrake-ref-") as tmp:
        old = Path(tmp) / "ref"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), args.ref],
                       check=True, capture_output=True)
        try:
            print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
                  f"old = {args.ref}, new = this checkout; {args.reps} pairs each")
            print(f"{'scenario':34s}{'sim wall s old':>15s}{'new':>8s}{'ratio':>7s}"
                  f"{'process s old':>15s}{'new':>8s}{'ratio':>7s}"
                  f"{'cpu s old':>11s}{'new':>8s}{'ratio':>7s}")
            for spec in args.scenarios:
                name, _, rest = spec.partition(":")
                sets = [s for s in rest.split(",") if s]
                runs = {"old": [], "new": []}  # (sim wall, process wall, process cpu) per run
                pair = (("old", old), ("new", ROOT))
                for k in range(args.reps):
                    # old-new, then new-old: a drift within a pair cancels over two pairs
                    for label, tree in (pair if k % 2 == 0 else pair[::-1]):
                        runs[label].append(run_once(tree, name, sets, Path(tmp) / f"{label}-{k}"))
                o, n = np.array(runs["old"]), np.array(runs["new"])
                row = f"{spec:34s}"
                for j, width in ((0, 15), (1, 15), (2, 11)):
                    row += (f"{np.median(o[:, j]):{width}.2f}{np.median(n[:, j]):8.2f}"
                            f"{np.median(n[:, j] / o[:, j]):7.3f}")
                print(row, flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
