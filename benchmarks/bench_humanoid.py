"""Real-time factor of humanoid-walk and the whole-body controller's per-tick time.

``python benchmarks/bench_humanoid.py [--duration 6] [--periods 0.001 0.002] [--reps 3]
[--peer DIR] [--no-breakdown]`` runs the humanoid-walk scenario (0.2 m/s forward, no
Meshcat, no plots) with the controller at each period, each run in a fresh process, and
prints per period the medians over ``--reps`` runs of the real-time factor (simulated s per
wall s), the controller tick (median, p95 of the run: kinematics, QP and its solve) and the
solve alone (the compiled equality-constrained solve, or DAQP when an inequality binds), with
the load average around each run, and the RTF on the process's CPU time inside the
simulation loop (simulated s per CPU s: not slowed by the preemptions of a shared machine,
still by its cache and memory contention). Targets (issue 3): RTF >= 1.0 with the
controller at 1 ms, >= 1.5 at 2 ms, on this 2-core machine.

``--peer DIR``: another source tree of vbdrake (for instance ``git archive <rev> | tar -x -C
DIR``), run alternately with this one (this, peer, peer, this, ...) under the same load; the
table then has a row per tree and the ratio of their median RTFs.

The breakdown (unless ``--no-breakdown``) says where a simulated millisecond goes, at the
first period, in this tree: the exclusive wall time of each Python callback of the diagram
(timed by wrappers set on the classes in that process, so their own cost, about 1 us per
call, lands in "the rest"), the plant step alone (the torques the controller applied in that
run replayed open loop through the plant and scene graph: the same contact sequence, no
Python), and the rest (Drake's framework: events, ports, caches, the 5 ms loggers).
"""

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def load() -> float:
    return os.getloadavg()[0]


# -- one run (in this process) -----------------------------------------------------------
def run_once(duration: float, period: float) -> dict:
    import vbdrake.scenarios as sc

    cpu = [0.0]

    class CpuTimedSimulator(sc.Simulator):  # the process's CPU time inside AdvanceTo
        def AdvanceTo(self, t):
            c0 = time.process_time()
            try:
                return super().AdvanceTo(t)
            finally:
                cpu[0] += time.process_time() - c0

    sc.Simulator = CpuTimedSimulator
    s = sc.load_scenario("humanoid-walk", [f"duration={duration}",
                                           "commands=[{t: 0, v: [0.2, 0, 0]}]",
                                           f"humanoid.controller_period={period}"])
    with tempfile.TemporaryDirectory() as d:
        m = sc.run_scenario(s, d, progress=False, plots=False)
    return {"rtf": m["rtf"], "cpu_rtf": m["sim_time_s"] / cpu[0], "tick_med": m["wbc_tick_ms"]["median"],
            "tick_p95": m["wbc_tick_ms"]["p95"], "solve_med": m["wbc_solve_ms_median"],
            "fell": m["fell"], "distance": m["distance_m"],
            "com_rms": m["com_tracking_rms_m"], "failures": m["wbc_failures"]}


def run_in_subprocess(tree: str | None, duration: float, period: float) -> dict:
    env = dict(os.environ)
    if tree is not None:  # the peer's package first on the path (before the editable one)
        env["PYTHONPATH"] = os.path.abspath(tree) + os.pathsep + env.get("PYTHONPATH", "")
    l0 = load()
    out = subprocess.run([sys.executable, os.path.join(HERE, "bench_humanoid.py"), "--one",
                          "--duration", str(duration), "--periods", str(period)],
                         env=env, capture_output=True, text=True, check=True,
                         cwd=tempfile.gettempdir())
    r = json.loads(out.stdout.strip().splitlines()[-1])
    r["load"] = 0.5 * (l0 + load())
    return r


# -- where a simulated millisecond goes --------------------------------------------------
def breakdown(duration: float, period: float) -> None:
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    import vbdrake.scenarios as sc
    from vbdrake.control import experiment as ce
    from vbdrake.control import humanoid_model as hm
    from vbdrake.control import systems as cs
    from vbdrake.control import wbc as cw
    from vbdrake.locomotion import systems as ls

    acc, calls, per_call, stack = {}, {}, {}, []
    pc = time.perf_counter

    def wrap(name, fn):
        @functools.wraps(fn)
        def w(*a, **k):
            stack.append(0.0)
            t0 = pc()
            try:
                return fn(*a, **k)
            finally:
                el = pc() - t0
                child = stack.pop()
                acc[name] = acc.get(name, 0.0) + el - child
                calls[name] = calls.get(name, 0) + 1
                per_call.setdefault(name, []).append(el - child)
                if stack:
                    stack[-1] += el
        return w

    saved = []

    def patch(cls, label, names):
        for n in names:
            if n in vars(cls):
                saved.append((cls, n, vars(cls)[n]))
                setattr(cls, n, wrap(f"{label}.{n}", vars(cls)[n]))

    patch(cs.WholeBodyController, "WholeBodyController", ["_update"])
    patch(cw.WholeBodyQp, "WholeBodyQp", ["solve"])
    patch(cs.CenterOfMassEstimator, "CenterOfMassEstimator", ["_calc"])
    patch(cs.FootForceEstimator, "FootForceEstimator",
          ["_calc_summary", "_calc_forces", "_calc_cop", "_calc_other"])
    patch(ce.SolePoses, "SolePoses", ["_calc"])
    patch(ce.PelvisPush, "PelvisPush", ["_calc"])
    patch(ls.WalkingPatternGenerator, "WalkingPatternGenerator",
          ["_update", "_calc_com", "_calc_zmp", "_calc_yaw", "_calc_phase", "_calc_left",
           "_calc_right", "_calc_swing", "_calc_support_pose", "_calc_footsteps"])
    daqp_solve = cw.daqp.solve
    cw.daqp = type("daqp_timed", (), {"solve": staticmethod(wrap("daqp.solve", daqp_solve))})
    kernel = cw.equality_qp
    cw.equality_qp = wrap("WholeBodyQp kernel (cost, equality-constrained solve)", kernel)
    # The torques the plant applied, to replay them: the plant's step at t_k reads the
    # actuation held before the controller's update at t_k.
    applied = []
    upd = cs.WholeBodyController._update

    def recording_update(self, context, discrete_state):
        upd(self, context, discrete_state)
        applied.append(discrete_state.get_vector(self._u_index).CopyToVector())

    cs.WholeBodyController._update = recording_update
    s = sc.load_scenario("humanoid-walk", [f"duration={duration}",
                                           "commands=[{t: 0, v: [0.2, 0, 0]}]",
                                           f"humanoid.controller_period={period}"])
    try:
        with tempfile.TemporaryDirectory() as d:
            m = sc.run_scenario(s, d, progress=False, plots=False)
    finally:
        cs.WholeBodyController._update = upd
        for cls, n, fn in saved:
            setattr(cls, n, fn)
        cw.daqp = __import__("daqp")
        cw.equality_qp = kernel
    wall, n_ms = m["wall_s"], m["sim_time_s"] * 1e3

    # The plant step alone on the same torques.
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=s.robot.plant_time_step, discrete_contact_approximation="lagged"), b)
    hm.add_humanoid(plant)
    hm.add_ground(plant)
    plant.Finalize()
    # A plant step reads the actuation of the last controller tick strictly before it (the
    # initialization solve before the first tick): hold each from half a plant step after it.
    U = np.array(applied).T  # [initialization solve, periodic solves ...]
    half = 0.5 * s.robot.plant_time_step
    ticks = np.arange(U.shape[1] - 1) * period
    brk = np.r_[-half, ticks + half, ticks[-1] + period + half]
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        brk, np.column_stack([U, U[:, -1:]]))))
    b.Connect(src.get_output_port(), plant.get_actuation_input_port())
    sim = Simulator(b.Build())
    hm.set_standing_pose(plant, plant.GetMyContextFromRoot(sim.get_mutable_context()),
                         *s.initial_com, s.initial_yaw)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(m["sim_time_s"])
    plant_wall = time.perf_counter() - t0
    x_end = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context()))

    print(f"  where a simulated ms goes (controller at {period * 1e3:.0f} ms, {duration} s "
          f"simulated, RTF {m['rtf']:.2f} with the timing wrappers, load {load():.2f}); per "
          f"callback its exclusive time per simulated ms (the mean, with the preemptions a "
          f"shared machine adds), its calls per ms, and the median of one call (without "
          f"them):")
    py = 0.0
    for k, v in sorted(acc.items(), key=lambda kv: -kv[1]):
        print(f"    {k[:52]:52s} {v / n_ms * 1e6:7.1f} us  {calls[k] / n_ms:5.2f} calls, "
              f"median {np.median(per_call[k]) * 1e6:6.1f} us")
        py += v
    print(f"    {'Python callbacks, total':52s} {py / n_ms * 1e6:7.1f} us")
    print(f"    {'plant step alone (torques replayed)':52s} {plant_wall / n_ms * 1e6:7.1f} us"
          f"  (the replay ends {x_end[4]:.3f} m forward, pelvis z {x_end[6]:.3f})")
    rest = wall - py - plant_wall
    print(f"    {'the rest: framework, loggers, wrappers':52s} {rest / n_ms * 1e6:7.1f} us")
    print(f"    {'total':52s} {wall / n_ms * 1e6:7.1f} us")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--periods", type=float, nargs="+", default=[0.001, 0.002])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--peer", help="another vbdrake source tree, run alternately")
    ap.add_argument("--no-breakdown", action="store_true")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_once(args.duration, args.periods[0])))
        return 0
    print(f"bench_humanoid: humanoid-walk 0.2 m/s, {args.duration} s simulated, plant 1 ms SAP,"
          f" {args.reps} runs per row, each in a fresh process; load average {load():.2f} on "
          f"{os.cpu_count()} cores")
    trees = [("this tree", None)] + ([(f"peer {args.peer}", args.peer)] if args.peer else [])
    print(f"{'controller':>10s} {'tree':>28s} {'RTF':>6s} {'target':>7s} {'tick med ms':>12s} "
          f"{'tick p95 ms':>12s} {'solve med ms':>12s} {'load':>5s} {'fell':>5s} {'distance m':>11s}")
    for period in args.periods:
        runs = {name: [] for name, _ in trees}
        for rep in range(args.reps):
            order = trees if rep % 2 == 0 else trees[::-1]
            for name, tree in order:
                runs[name].append(run_in_subprocess(tree, args.duration, period))
        target = 1.0 if period <= 0.001 else 1.5
        med = {}
        for name, _ in trees:
            r = runs[name]
            med[name] = float(np.median([x["rtf"] for x in r]))
            print(f"{period * 1e3:8.0f} ms {name[-28:]:>28s} {med[name]:6.2f} {'>= ' + str(target):>7s} "
                  f"{np.median([x['tick_med'] for x in r]):12.3f} "
                  f"{np.median([x['tick_p95'] for x in r]):12.3f} "
                  f"{np.median([x['solve_med'] for x in r]):12.3f} "
                  f"{np.median([x['load'] for x in r]):5.2f} "
                  f"{str(any(x['fell'] for x in r)):>5s} {np.median([x['distance'] for x in r]):11.3f}")
            each = ", ".join("{:.2f}".format(x["rtf"]) for x in r)
            cpu = np.median([x["cpu_rtf"] for x in r])
            print(f"{'':>40s} RTF of each run: {each}; on CPU time (simulated s per CPU s "
                  f"of the loop, not slowed by preemption): {cpu:.2f}")
        if args.peer:
            a, b = med[trees[0][0]], med[trees[1][0]]
            print(f"{'':>40s} this tree / peer (median RTF): {a / b:.2f}")
    if not args.no_breakdown:
        breakdown(args.duration, args.periods[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
