"""Wall time per simulated second of the reduced vs-coupled loop, and where the time goes.

``python benchmarks/bench_servo.py [--duration 30]`` runs vs-coupled (RenderEngineVtk colour
and depth at 640x480 every 0.1 s -> ArUco detection -> the MPC with the visual term -> the
cart-table robot; no Meshcat, no plots) and prints the real-time factor (target: at least real
time), then a profiled run split into rendering (the RgbdSensor's image calcs), detection
(FeatureEstimator), the MPC tick (both QPs and the visual term) and everything else.
"""

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time

from vbdrake.scenarios import load_scenario, run_scenario


def run(duration: float, profile: bool):
    s = load_scenario("vs-coupled", [f"duration={duration}"])
    with tempfile.TemporaryDirectory() as d:
        pr = cProfile.Profile() if profile else None
        if pr:
            pr.enable()
        t0 = time.perf_counter()
        m = run_scenario(s, d, progress=False, plots=False)
        wall = time.perf_counter() - t0
        if pr:
            pr.disable()
    return m, wall, pr


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args(argv)
    print(f"bench_servo: vs-coupled, {args.duration} s simulated; load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    m, wall, _ = run(args.duration, False)
    print(f"  wall {wall:.2f} s (simulation loop {m['wall_s']:.2f} s) for {m['sim_time_s']:.1f} "
          f"sim s: {m['wall_s'] / m['sim_time_s']:.3f} wall s per sim s, RTF {m['rtf']:.2f} "
          f"(target >= 1); converged {m['converged']} in {m['steps_to_converge']} steps")
    print(f"  MPC tick median {m['mpc_solve_ms']['median']:.2f} ms, detection median "
          f"{m['detector_ms']['median']:.2f} ms")
    m, wall, pr = run(args.duration, True)
    st = pstats.Stats(pr).stats
    est_total = mpc = 0.0
    for (file, _, func), (_, _, tt, ct, _) in st.items():
        if "servo/features.py" in file and func == "_update":
            est_total = ct  # pulling the image renders it: rendering + detection
        elif "locomotion/mpc.py" in file and func == "solve":
            mpc = ct
    frames = m["sim_time_s"] / 0.1
    detection = m["detector_ms"]["median"] * 1e-3 * frames
    groups = {"rendering (RgbdSensor colour+depth, VTK)": est_total - detection,
              "detection (ArUco + PnP)": detection,
              "MPC (HerdtMpc.solve incl. visual term)": mpc}
    print(f"  where the time goes (profiled run, {wall:.1f} s wall):")
    for g, t in groups.items():
        print(f"    {g:42s} {t:6.2f} s  {100 * t / wall:5.1f} %")
    rest = wall - sum(groups.values())
    print(f"    {'everything else (plant, framework, files)':42s} {rest:6.2f} s  {100 * rest / wall:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
