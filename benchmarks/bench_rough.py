"""Where the time of the full vision-based loop goes (issue 7).

``python benchmarks/bench_rough.py [--duration 8] [--scenario rough-stairs]`` runs the
rough-terrain scenario (no Meshcat, no plots) and, side by side, its peer: the same humanoid,
controller and walk with perception off (no cameras, no map: ``--set perception=[] --set constraints=[]``). It
prints wall seconds per simulated second of both, the timed parts of the loop (whole-body QP,
MPC, stereo matching, the TSDF pipeline's stages), the cost of rendering the stereo pair
(measured apart, on the scenario's own diagram), and what is left (the plant's contact
solver, the Drake/Python plumbing). The machine is shared: the load average is printed.
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np

from vbdrake.scenarios import load_scenario, run_scenario


def run(name: str, duration: float, extra=()):
    s = load_scenario(name, [f"duration={duration}", *extra])
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        m = run_scenario(s, d, progress=False, plots=False)
        return m, time.perf_counter() - t0


def render_ms(name: str, repeats: int = 10) -> float:
    """Median ms to render both colour images once (new robot state each time)."""
    from pydrake.systems.framework import DiagramBuilder  # noqa: F401 (drake loaded)

    from vbdrake.scenario.build import build

    built = build(load_scenario(name))
    ctx = built.diagram.CreateDefaultContext()
    built.initialize(ctx)
    plant = built.systems["plant"]
    left, right = built.systems["left_camera"], built.systems["right_camera"]
    times = []
    for k in range(repeats):
        c = ctx.Clone()
        pc = plant.GetMyMutableContextFromRoot(c)
        q = plant.GetPositions(pc)
        q[4] += 0.01 * (k + 1)  # the floating base moves forward: a new image
        plant.SetPositions(pc, q)
        t0 = time.perf_counter()
        left.color_image_output_port().Eval(left.GetMyContextFromRoot(c))
        right.color_image_output_port().Eval(right.GetMyContextFromRoot(c))
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times[1:]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--scenario", default="rough-stairs")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"{args.scenario}, {args.duration:.0f} simulated s")
    m, wall = run(args.scenario, args.duration)
    peer, peer_wall = run(args.scenario, args.duration, ["perception=[]", "constraints=[]"])
    sim = m["sim_time_s"]
    print(f"\n{'':42s}{'wall s / sim s':>16s}")
    print(f"{'full loop (perception on)':42s}{m['wall_per_sim_s']:16.3f}")
    print(f"{'peer: perception off (same walk)':42s}{peer['wall_per_sim_s']:16.3f}")
    print(f"{'ratio':42s}{m['wall_per_sim_s'] / peer['wall_per_sim_s']:16.2f}")
    parts = dict(m["wall_s_per_sim_s_by_part"])
    frames = m["frames_fused"] + m["frames_rejected"]
    r_ms = render_ms(args.scenario)
    parts["rendering the stereo pair (measured apart)"] = 1e-3 * r_ms * frames / sim
    parts["rest"] -= parts["rendering the stereo pair (measured apart)"]
    parts["rest (plant contact solver, plumbing)"] = parts.pop("rest")
    print(f"\nwhere the time goes (wall s per simulated s), {frames} stereo frames:")
    for k, v in parts.items():
        print(f"  {k:50s}{v:8.3f}")
    print(f"\nper stereo frame (median ms): render pair {r_ms:.1f}, matching {m['stereo_ms']:.1f}, "
          f"TSDF preprocess {m['preprocess_ms']:.1f}, ICP {m['icp_ms']:.1f}, "
          f"integrate {m['integrate_ms']:.1f}, raycast {m['raycast_ms']:.1f}")
    print(f"whole-body controller tick median {m['wbc_tick_ms']['median']:.3f} ms, "
          f"p95 {m['wbc_tick_ms']['p95']:.3f} ms")
    print(f"\noutcome: fell {m['fell']}, toe stubs {m['toe_stubs']}, landing height error max "
          f"{1e3 * m['landing_height_error_max_m']:.1f} mm; peer fell {peer['fell']}, "
          f"stubs {peer['toe_stubs']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
