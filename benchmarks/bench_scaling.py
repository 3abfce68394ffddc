"""The cost of a simulated second against the run's length D, and the peak memory.

``python benchmarks/bench_scaling.py [--robot reduced|humanoid|both] [--durations 60 240 960]``

Runs walk-forward (reduced) or humanoid-walk's straight walk (humanoid: 0.2 m/s forward) for D
simulated seconds, stopping 2 s before the end, each in a fresh process
(``vbdrake run ... --no-meshcat --quiet``), and prints per D the simulation's wall seconds per
simulated second (``metrics.json``'s ``wall_s`` over ``sim_time_s``), its ratio to the
shortest run's, the process's peak memory (``ru_maxrss`` of the child) and the size of the
trajectory it wrote. Flat cost: the ratio stays near 1 as D grows; bounded memory: it grows no
faster than the trajectory.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = {"reduced": "walk-forward", "humanoid": "humanoid-walk"}


def run(name: str, duration: float, out: Path):
    """(wall s per simulated s, peak MB of the child, trajectory MB)."""
    # 0.2 m/s forward, then a stop 2 s before the end
    walk = f"commands=[{{t: 0.0, v: [0.2, 0.0, 0.0]}}, {{t: {duration - 2}, v: [0, 0, 0]}}]"
    cmd = [sys.executable, "-m", "vbdrake.cli", "run", name, "--no-meshcat", "--quiet",
           "--out", str(out), "--set", f"duration={duration}", "--set", walk]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if r.returncode != 0:
        raise SystemExit(f"{name} D={duration} failed: {r.stderr.strip()[-400:]}")
    m = json.loads((out / "metrics.json").read_text())
    traj = (out / "trajectory.csv").stat().st_size / 2**20
    # ru_maxrss of the children is the largest so far: a shorter run first keeps it honest
    return m["wall_s"] / m["sim_time_s"], max(peak, before) / 1024.0, traj


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=["reduced", "humanoid", "both"], default="both")
    ap.add_argument("--durations", type=float, nargs="+", default=[60.0, 240.0, 960.0])
    ap.add_argument("--humanoid-durations", type=float, nargs="+", default=[60.0, 240.0])
    args = ap.parse_args(argv)
    robots = ["reduced", "humanoid"] if args.robot == "both" else [args.robot]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        for robot in robots:
            name = RUNS[robot]
            durations = sorted(args.durations if robot == "reduced" else args.humanoid_durations)
            print(f"\n{robot} ({name}): {'D s':>8s}{'wall/sim s':>12s}{'ratio':>8s}"
                  f"{'peak MB':>10s}{'trajectory MB':>15s}")
            first = None
            for D in durations:
                cost, peak, traj = run(name, D, Path(tmp) / f"{robot}-{int(D)}")
                first = first or cost
                print(f"{'':{len(robot) + len(name) + 4}s}{D:8.0f}{cost:12.4f}{cost / first:8.3f}"
                      f"{peak:10.0f}{traj:15.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
