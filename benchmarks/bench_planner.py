"""Benchmark of the planner vector field (thesis ch. 5): grid build, per-tick term cost, and
the 20-seed in-place-rotation comparison of planner-noise against planner-holonomic.

1. ``build_field_grid`` for the thesis set-up (landmark (0, 0), goal (-3, 0), phi = 0.45 rad,
   the synthesis' limit of the scenarios), 200 x 200 nodes, with and without the holonomic
   band: the median of ``--reps`` builds.
2. The per-tick cost of the vector-field term (eq. 5.1): a planner-field run of
   ``--ticks`` MPC samples records every ``HorizonProblem``; then
   ``VectorFieldTerm.matrices`` and, for comparison, the generator's constant-velocity
   ``VelocityTrackingTerm.matrices`` (trunk yaw = theta0) are timed on each recorded problem
   (median over ``--reps`` passes per tick, then median and p95 over the ticks). Also timed:
   ``PlannerVectorField.evaluate`` (the grid lookup and speed rules of one update) at the
   recorded CoM positions, and the whole ``HerdtMpc.solve`` of the run.
3. ``--rotations N``: planner-noise and planner-holonomic on seeds 1..N (``--duration`` s,
   default the scenarios' 90 s), two processes; prints each seed's ``in_place_rotations``
   (and whether it fell or reached the goal) and the sums.

4. ``--path``: the CoM path of planner-field against its peer, a straight walk of the same
   gait (walk-forward at the field's nominal speed, start to stop) over the synthesis'
   optimal length: the raw 5 ms CoM path and the gait-averaged one (one gait cycle), each
   against its chord and against the optimal length. The straight walk has no turn, no cusp
   and no bearing limit, so its raw ratio is what the gait's sway alone costs.

5. ``--sway``: the same two walks for lateral ZMP margins 0.04 / 0.02 / 0.01 m (jrl-walkgen's
   0.04 is the scenarios'), nominal speeds 0.2 / 0.3 m/s and the opt-in braking profile
   (``planner.braking_deceleration``): how far the gait, not the planner, sets the raw path.
   ``--path`` and ``--sway`` also print the least raw CoM path any controller with the gait
   can have on a straight walk (:func:`vbdrake.locomotion.sway.minimum_com_path`).

Run: ``python benchmarks/bench_planner.py [--reps 7] [--ticks 300] [--rotations 20] [--path]
[--sway]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from vbdrake.locomotion.sway import minimum_com_path, minimum_com_path_on_footsteps
from vbdrake.locomotion.terms import VelocityTrackingTerm
from vbdrake.planning.field import build_field_grid


def stats_us(a) -> tuple[float, float]:
    a = np.asarray(a) * 1e6
    return float(np.median(a)), float(np.percentile(a, 95))


def bench_grid(reps: int) -> None:
    for band in (0.0, 0.35):
        times = []
        for _ in range(reps):
            g = build_field_grid([-3.0, 0.0], [0.0, 0.0], 0.45, extent=4.5, n=200,
                                 holonomic_band=band)
            times.append(g.build_s)
        print(f"grid 200 x 200, holonomic band {band:.2f} m: median {np.median(times) * 1e3:.1f} ms"
              f" (min {min(times) * 1e3:.1f}, max {max(times) * 1e3:.1f}) over {reps} builds")


def record_problems(ticks: int):
    """Run planner-field for ``ticks`` MPC samples; return the problems, the field inputs
    and the HerdtMpc.solve wall times."""
    import copy

    from pydrake.systems.analysis import Simulator

    from vbdrake.scenario.build import build
    from vbdrake.scenarios import load_scenario

    sc = load_scenario("planner-field", [f"duration={ticks * 0.1}"])
    built = build(sc)
    gen = built.generator
    term = gen.mpc.position_qp.term("vector_field")
    problems, solve_s = [], []
    inner_matrices = term.matrices

    def recording(pb):
        problems.append(copy.copy(pb))
        return inner_matrices(pb)

    term.matrices = recording
    inner_solve = gen.mpc.solve

    def timed(*a, **k):
        t0 = time.perf_counter()
        sol = inner_solve(*a, **k)
        solve_s.append(time.perf_counter() - t0)
        return sol

    gen.mpc.solve = timed
    sim = Simulator(built.diagram)
    sim.Initialize()
    sim.AdvanceTo(sc.duration)
    term.matrices = inner_matrices
    return problems, np.array(solve_s), built, sc


def bench_term(reps: int, ticks: int) -> None:
    problems, solve_s, built, sc = record_problems(ticks)
    from vbdrake.planning.terms import VectorFieldTerm

    vf_term = VectorFieldTerm(1.0)
    vel_term = VelocityTrackingTerm(1.0)
    vel_problems = []
    for pb in problems:
        import copy

        q = copy.copy(pb)
        vf = pb.extras["vector_field"]
        q.trunk_yaw = np.full(pb.N, float(vf["theta0"]))
        u = np.asarray(vf["unit"], float) * float(vf["speed"])
        q.reference_velocity = np.array([u[0], u[1], 0.0])
        vel_problems.append(q)
    per = {"vector-field term (eq. 5.1)": (vf_term, problems),
           "constant-velocity term (eq. 3.14)": (vel_term, vel_problems)}
    for name, (term, pbs) in per.items():
        term.matrices(pbs[0])  # warm caches
        passes = np.empty((reps, len(pbs)))
        for r in range(reps):
            for i, pb in enumerate(pbs):
                t0 = time.perf_counter()
                term.matrices(pb)
                passes[r, i] = time.perf_counter() - t0
        med, p95 = stats_us(np.median(passes, axis=0))
        print(f"{name:36s} matrices: median {med:6.1f} us, p95 {p95:6.1f} us over "
              f"{len(pbs)} ticks")
    vf_sys = built.systems["planner_vector_field"]
    pts = [(pb.c_hat_x[0], pb.c_hat_y[0]) for pb in problems]
    passes = np.empty((reps, len(pts)))
    for r in range(reps):
        for i, p in enumerate(pts):
            t0 = time.perf_counter()
            vf_sys.evaluate(p, 0, False, 0.0, 3, 0.0)
            passes[r, i] = time.perf_counter() - t0
    med, p95 = stats_us(np.median(passes, axis=0))
    print(f"{'PlannerVectorField.evaluate':36s} median {med:6.1f} us, p95 {p95:6.1f} us")
    med, p95 = stats_us(solve_s)
    print(f"{'HerdtMpc.solve (both QPs), planner':36s} median {med:6.1f} us, p95 {p95:6.1f} us "
          f"over {len(solve_s)} ticks of planner-field")


def _one(args):
    name, seed, duration = args
    from vbdrake.scenarios import load_scenario, run_scenario

    with tempfile.TemporaryDirectory() as d:
        sc = load_scenario(name, [f"seed={seed}"] + ([f"duration={duration}"] if duration else []))
        m = run_scenario(sc, d, progress=False, plots=False)
    return name, seed, m["in_place_rotations"], m["fell"], m["reached_goal"], \
        m["final_position_error_m"]


def bench_rotations(n: int, duration: float | None, workers: int) -> None:
    jobs = [(name, s, duration) for s in range(1, n + 1)
            for name in ("planner-noise", "planner-holonomic")]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as ex:
        results = list(ex.map(_one, jobs))
    table = {}
    for name, seed, rot, fell, reached, err in results:
        table.setdefault(seed, {})[name] = (rot, fell, reached, err)
    print(f"\nin-place rotations (steps turning > 0.2 rad, translating < 0.05 m), seeds 1-{n}, "
          f"{duration or 'scenario'} s each ({time.perf_counter() - t0:.0f} s wall):")
    print(f"{'seed':>4s} {'noise':>6s} {'holonomic':>10s}   noise fell/reached/err   "
          f"holonomic fell/reached/err")
    sums = [0, 0]
    fewer = 0
    for seed in sorted(table):
        rn = table[seed]["planner-noise"]
        rh = table[seed]["planner-holonomic"]
        sums[0] += rn[0]
        sums[1] += rh[0]
        fewer += rh[0] < rn[0]
        print(f"{seed:4d} {rn[0]:6d} {rh[0]:10d}   {rn[1]!s:5s} {rn[2]!s:5s} {rn[3]:5.2f} m"
              f"        {rh[1]!s:5s} {rh[2]!s:5s} {rh[3]:5.2f} m")
    print(f"sum: noise {sums[0]}, holonomic {sums[1]}; holonomic fewer on {fewer} of {n} seeds")


def _walk_lengths(traj, window: int) -> tuple[float, float, float]:
    from vbdrake.planning.experiment import gait_averaged, polyline_length

    xy = np.column_stack([traj["com_x"], traj["com_y"]])
    chord = float(np.hypot(*(xy[-1] - xy[0])))
    return polyline_length(xy), polyline_length(gait_averaged(xy, window)), chord


def bench_path() -> None:
    from vbdrake.scenarios import load_scenario, run_scenario

    with tempfile.TemporaryDirectory() as d:
        sc = load_scenario("planner-field")
        m = run_scenario(sc, d, progress=False, plots=False)
        optimal = m["optimal_length_m"]
        steps = np.genfromtxt(os.path.join(d, "footsteps.csv"), delimiter=",", names=True,
                              dtype=None, encoding=None)
        fs = np.column_stack([steps["x"], steps["y"], steps["yaw"], steps["t_land"],
                              steps["t_lift"]]).astype(float)
        v = sc.planner.nominal_speed
        window = round(2 * sc.walking.step_period / 0.005)
        stop = round(optimal / v + sc.walking.initial_double_support, 1)
        peer = load_scenario("walk-forward", [f"reference_velocity=[{v},0,0]",
                                              f"stop_time={stop}", f"duration={stop + 4}"])
        run_scenario(peer, os.path.join(d, "peer"), progress=False, plots=False)
        traj = np.genfromtxt(os.path.join(d, "peer", "trajectory.csv"), delimiter=",",
                             names=True)
    raw, avg, chord = _walk_lengths(traj, window)
    print(f"\nCoM path at {v} m/s, optimal length {optimal:.3f} m (raw: every 5 ms sample; "
          f"averaged: over one gait cycle)")
    print(f"{'run':44s} {'raw m':>7s} {'avg m':>7s} {'raw/opt':>8s} {'avg/opt':>8s}")
    print(f"{'planner-field (to the goal, in view)':44s} {m['com_path_length_raw_m']:7.3f} "
          f"{m['path_length_m']:7.3f} {m['com_path_length_raw_m'] / optimal:8.3f} "
          f"{m['path_length_m'] / optimal:8.3f}")
    print(f"{'peer: straight walk, start to stop':44s} {raw:7.3f} {avg:7.3f} "
          f"{raw / chord:8.3f} {avg / chord:8.3f}   (against its chord {chord:.3f} m)")
    print(f"planner-field raw / straight walk raw: "
          f"{m['com_path_length_raw_m'] / (raw * optimal / chord):.3f}")
    bound = minimum_com_path(sc.walking, v)
    in_place = minimum_com_path(sc.walking, 1e-3).path_per_stride / 2
    print(f"least raw CoM path of any controller with this gait (vbdrake.locomotion.sway: the "
          f"LIPM, the ZMP in its support,\nperiodic straight walk at {v} m/s): "
          f"{bound.ratio:.3f} x the line (sway {bound.sway_peak_to_peak * 100:.1f} cm peak to "
          f"peak); stepping in place: {in_place:.4f} m per step")
    least, _ = minimum_com_path_on_footsteps(sc.walking, fs, sc.initial_com,
                                             float(np.nanmax(fs[:, 3])) + 2.0)
    print(f"least raw CoM path on planner-field's own footsteps "
          f"(sway.minimum_com_path_on_footsteps): {least:.3f} m = {least / optimal:.3f} x "
          f"optimal; the run's: {m['com_path_length_raw_m'] / least:.3f} x that")


SWAY_GAITS = [  # (lateral ZMP margin m, nominal speed m/s, braking deceleration m/s^2)
    (0.04, 0.2, 0.0), (0.04, 0.3, 0.0), (0.02, 0.2, 0.0), (0.02, 0.3, 0.0),
    (0.01, 0.2, 0.0), (0.01, 0.3, 0.0), (0.04, 0.2, 0.1), (0.02, 0.3, 0.1), (0.01, 0.3, 0.1),
]


def _sway_one(job):
    """One gait of ``--sway``: planner-field and its straight peer; their raw and averaged
    CoM path lengths, the final error, the sway peak to peak of the peer's middle third."""
    from vbdrake.scenarios import load_scenario, run_scenario

    margin, v, brake = job
    gait = [f"walking.zmp_margin_y={margin}"]
    with tempfile.TemporaryDirectory() as d:
        sc = load_scenario("planner-field", gait + [f"planner.nominal_speed={v}",
                                                   f"planner.braking_deceleration={brake}"])
        m = run_scenario(sc, d, progress=False, plots=False)
        optimal = m["optimal_length_m"]
        window = round(2 * sc.walking.step_period / 0.005)
        stop = round(optimal / v + sc.walking.initial_double_support, 1)
        peer = load_scenario("walk-forward", gait + [f"reference_velocity=[{v},0,0]",
                                                     f"stop_time={stop}", f"duration={stop + 4}"])
        run_scenario(peer, os.path.join(d, "peer"), progress=False, plots=False)
        traj = np.genfromtxt(os.path.join(d, "peer", "trajectory.csv"), delimiter=",",
                             names=True)
    raw, avg, chord = _walk_lengths(traj, window)
    y = traj["com_y"]
    sway = float(np.ptp(y[len(y) // 3: 2 * len(y) // 3]))
    return (margin, v, brake, m["com_path_length_raw_m"] / optimal, m["path_length_m"] / optimal,
            m["final_position_error_m"], m["max_abs_bearing_rad"], m["fell"], raw / chord,
            sway, minimum_com_path(sc.walking, v).ratio)


def bench_sway(workers: int) -> None:
    """--sway: the raw CoM path against the gait's lateral ZMP margin and speed (and the
    opt-in braking profile), planner-field beside its straight peer of the same gait."""
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as ex:
        rows = list(ex.map(_sway_one, SWAY_GAITS))
    print(f"\nraw CoM path against the gait ({time.perf_counter() - t0:.0f} s wall); the "
          f"scenarios' gait is margin 0.04 m, 0.2 m/s, no braking")
    print(f"{'ZMP margin y':>12s} {'speed':>6s} {'brake':>6s} | {'field raw/opt':>13s} "
          f"{'avg/opt':>8s} {'goal err':>8s} {'max|bearing|':>12s} {'fell':>5s} | "
          f"{'straight raw/chord':>18s} {'sway p-p':>8s} {'least raw/chord':>15s}")
    for r in rows:
        print(f"{r[0]:10.2f} m {r[1]:6.2f} {r[2]:6.2f} | {r[3]:13.3f} {r[4]:8.3f} "
              f"{r[5] * 100:6.1f} cm {r[6]:12.3f} {r[7]!s:>5s} | {r[8]:18.3f} "
              f"{r[9] * 100:6.1f} cm {r[10]:15.3f}")
    print("least raw/chord: vbdrake.locomotion.sway.minimum_com_path, the shortest CoM path of "
          "any controller with that gait on a periodic straight walk")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--ticks", type=int, default=300, help="MPC samples of planner-field")
    ap.add_argument("--rotations", type=int, default=0, metavar="N",
                    help="also compare planner-noise / planner-holonomic on seeds 1..N")
    ap.add_argument("--duration", type=float, default=None, help="s per seeded run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--path", action="store_true",
                    help="also compare planner-field's CoM path with a straight walk's")
    ap.add_argument("--sway", action="store_true",
                    help="also tabulate the raw CoM path against the gait's lateral ZMP "
                         "margin and speed (planner-field and its straight peer)")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    bench_grid(args.reps)
    bench_term(args.reps, args.ticks)
    if args.rotations:
        bench_rotations(args.rotations, args.duration, args.workers)
    if args.path:
        bench_path()
    if args.sway:
        bench_sway(args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
