"""Benchmark of one MPC tick of the Herdt generator against its floor and against rebuilding.

A realistic sequence of MPC problems: :func:`vbdrake.locomotion.gait.mpc_tick` drives a
generator state open loop for ``--ticks`` samples (T = 0.1 s) of 0.2 m/s forward walking with a
0.1 rad/s yaw rate, so the support phases and the constraint rows vary from tick to tick.
Each tick's dense matrices (H, f, c, A, lb, ub) of the position QP and of the yaw QP are read
from ``mpc.position_qp.dense()`` / ``mpc.yaw_qp.dense()`` right after the tick.

Timed, one sample per tick (both QPs), over ``--reps`` passes of the same sequence (the
machine is shared): each tick's median over the passes, then the median and p95 over ticks.

1. the vbdrake tick, ``HerdtMpc.solve`` as ``mpc_tick`` calls it (both QPs: terms, binding
   updates and solves), with ``WalkingParameters(solver=...)`` daqp (default), clarabel, osqp;
2. the floor, a raw dense solve of the same matrices by ``daqp.solve`` and by
   ``quadprog.solve_qp`` (the conversion to quadprog's form is done before the clock starts);
3. rebuilding a MathematicalProgram each tick, in matrix form (``AddQuadraticCost(H, f, x)``,
   ``AddLinearConstraint(A, lb, ub, x)``) then Clarabel, and from symbolic expressions
   (cost ``0.5 x'Hx + f'x``, one ``AddLinearConstraint`` per row) on a few ticks only.

Then the agreement of the solutions (max |x - x_daqp_raw|, |x - x_quadprog|, the first
footstep, the constraint violation) and a perf_counter breakdown of the daqp tick.

Run: ``python benchmarks/bench_mpc.py [--ticks N] [--reps R] [--symbolic-ticks K]``.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time

import daqp
import numpy as np
import quadprog
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from vbdrake.locomotion.gait import initial_state, mpc_tick
from vbdrake.locomotion.mpc import HerdtMpc
from vbdrake.locomotion.qp import INF
from vbdrake.parameters import WalkingParameters

REFERENCE_VELOCITY = np.array([0.2, 0.0, 0.1])  # vx m/s, vy m/s, yaw rate rad/s (robot frame)
TARGET_US = 500.0
QP_NAMES = ("position", "yaw")


# ----------------------------------------------------------------------------------------
# Driving the generator
# ----------------------------------------------------------------------------------------
def drive(solver: str, ticks: int, capture: bool = False):
    """Run ``ticks`` MPC ticks on a fresh generator; time each ``HerdtMpc.solve`` call.

    Returns (solve_s, tick_s, captured): per-tick wall time of ``HerdtMpc.solve`` and of the
    whole ``mpc_tick``; with ``capture``, per tick a dict of the dense matrices and of the
    solutions vbdrake's two QPs returned (captured on an untimed pass).
    """
    params = WalkingParameters(solver=solver)
    mpc = HerdtMpc(params)
    st = initial_state(params)
    solve_s, tick_s, captured = [], [], []
    inner = mpc.solve

    def timed_solve(*args, **kwargs):
        t0 = time.perf_counter()
        sol = inner(*args, **kwargs)
        solve_s.append(time.perf_counter() - t0)
        return sol

    mpc.solve = timed_solve  # an instance attribute: mpc_tick calls it unchanged
    last = {}
    if capture:
        for name, qp in zip(QP_NAMES, (mpc.position_qp, mpc.yaw_qp)):
            def recording_solve(qp=qp, name=name, solve=qp.solve):
                res = solve()
                last[name] = res
                return res
            qp.solve = recording_solve
    for k in range(ticks):
        t = k * params.sampling_period
        t0 = time.perf_counter()
        sol = mpc_tick(st, mpc, t, REFERENCE_VELOCITY)
        tick_s.append(time.perf_counter() - t0)
        if capture:
            rec = {"success": sol.success, "status": sol.status}
            for name, qp in zip(QP_NAMES, (mpc.position_qp, mpc.yaw_qp)):
                H, f, c, A, lb, ub = (np.array(v, copy=True) if isinstance(v, np.ndarray) else v
                                      for v in qp.dense())
                rec[name] = {"H": H, "f": f, "c": c, "A": A, "lb": lb, "ub": ub,
                             "x": np.array(last[name].x, copy=True)}
            captured.append(rec)
    return np.array(solve_s), np.array(tick_s), captured


# ----------------------------------------------------------------------------------------
# Solvers on the captured matrices
# ----------------------------------------------------------------------------------------
def daqp_form(qp):
    return (qp["H"], qp["f"], qp["A"], np.minimum(qp["ub"], INF), np.maximum(qp["lb"], -INF))


def quadprog_form(qp):
    """(G, a, C, b, meq) with 0.5 x'Gx - a'x, C^T x >= b; infinite sides dropped."""
    A, lb, ub = qp["A"], qp["lb"], qp["ub"]
    has_lb = np.isfinite(lb) & (lb > -INF)
    has_ub = np.isfinite(ub) & (ub < INF)
    eq = has_lb & has_ub & (ub - lb <= 0.0)
    lo, up = has_lb & ~eq, has_ub & ~eq
    C = np.ascontiguousarray(np.vstack([A[eq], A[lo], -A[up]]).T)
    b = np.concatenate([lb[eq], lb[lo], -ub[up]])
    H = 0.5 * (qp["H"] + qp["H"].T)
    return H, -qp["f"], C, b, int(eq.sum())


def solve_daqp(form):
    x, _, exitflag, _ = daqp.solve(*form)
    if exitflag < 1:
        raise RuntimeError(f"daqp exitflag {exitflag}")
    return np.asarray(x, float)


def solve_quadprog(form):
    G, a, C, b, meq = form
    return quadprog.solve_qp(G, a, C, b, meq)[0]


_CLARABEL = ClarabelSolver()


def build_matrix_program(qp):
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(len(qp["f"]), "x")
    prog.AddQuadraticCost(qp["H"], qp["f"], x, is_convex=True)
    prog.AddLinearConstraint(qp["A"], qp["lb"], qp["ub"], x)
    return prog, x


def build_symbolic_program(qp):
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(len(qp["f"]), "x")
    prog.AddQuadraticCost(0.5 * x.dot(qp["H"].dot(x)) + qp["f"].dot(x), is_convex=True)
    for a, lo, hi in zip(qp["A"], qp["lb"], qp["ub"]):
        prog.AddLinearConstraint(a.dot(x), lo, hi)
    return prog, x


def solve_drake(prog, x):
    result = _CLARABEL.Solve(prog, None, None)
    if not result.is_success():
        raise RuntimeError(f"Clarabel: {result.get_solution_result()}")
    return result.GetSolution(x)


def rebuild_and_solve(build, qp, parts):
    """Build a fresh program, solve it with Clarabel; add build and solve times to parts."""
    t0 = time.perf_counter()
    prog, x = build(qp)
    t1 = time.perf_counter()
    sol = solve_drake(prog, x)
    t2 = time.perf_counter()
    parts[0] += t1 - t0
    parts[1] += t2 - t1
    return sol


def violation(qp, x) -> float:
    Ax = qp["A"] @ x
    with np.errstate(invalid="ignore"):
        v = np.maximum(np.nan_to_num(Ax - qp["ub"], nan=0.0, neginf=0.0),
                       np.nan_to_num(qp["lb"] - Ax, nan=0.0, neginf=0.0))
    return float(max(v.max(initial=0.0), 0.0))


def cost(qp, x) -> float:
    return float(0.5 * x @ qp["H"] @ x + qp["f"] @ x + qp["c"])


# ----------------------------------------------------------------------------------------
# Timing helpers
# ----------------------------------------------------------------------------------------
def stats_us(samples_s) -> tuple[float, float]:
    a = np.asarray(samples_s) * 1e6
    return float(np.median(a)), float(np.percentile(a, 95))


def time_per_tick(fn, items) -> np.ndarray:
    out = np.empty(len(items))
    for i, item in enumerate(items):
        t0 = time.perf_counter()
        fn(item)
        out[i] = time.perf_counter() - t0
    return out


class Collector:
    """Per method, each pass's per-tick times; the ticks line up from pass to pass.

    Reported: each tick's median over the passes, then the median and p95 of those over the
    ticks. A tick preempted by another process in one pass does not move its median, so the
    p95 shows the slow ticks of the sequence rather than the machine's load.
    """

    def __init__(self):
        self.passes: dict[str, list] = {}
        self.order: list[str] = []

    def add(self, name: str, samples_s) -> None:
        if name not in self.passes:
            self.passes[name] = []
            self.order.append(name)
        self.passes[name].append(np.asarray(samples_s, float))

    def result(self, name: str) -> tuple[float, float, int]:
        arr = np.array(self.passes[name])  # (passes, ticks)
        med, p95 = stats_us(np.median(arr, axis=0))
        return med, p95, len(arr)


# ----------------------------------------------------------------------------------------
# Breakdown of the daqp tick
# ----------------------------------------------------------------------------------------
def breakdown_pass(ticks: int) -> dict[str, np.ndarray]:
    """Per-tick seconds of each part of HerdtMpc.solve with daqp, by wrapping the parts.

    The wrappers (about twenty Python calls) add a few microseconds in total. The
    ``UpdateCoefficients`` calls cannot be wrapped (pybind objects); they are re-timed after
    the pass on the bindings of the same programs with the matrices the terms returned.
    """
    params = WalkingParameters()
    mpc = HerdtMpc(params)
    st = initial_state(params)
    acc: dict[str, float] = {}
    outs: dict = {}

    def wrap(obj, attr, label, key=None):
        fn = getattr(obj, attr)

        def timed(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            acc[label] = acc.get(label, 0.0) + time.perf_counter() - t0
            if key is not None:
                outs[key] = out
            return out
        setattr(obj, attr, timed)

    qps = (("yaw", mpc.yaw_qp), ("position", mpc.position_qp))
    labels = []
    for qname, qp in qps:
        for item in qp.terms + qp.constraint_sets:
            labels.append(f"{qname}: {item.name}.matrices")
            wrap(item, "matrices", labels[-1], (qname, item.name))
        for attr in ("update", "solve"):
            labels.append(f"{qname}: {attr} (total)")
            wrap(qp, attr, labels[-1])
    labels.append("HerdtMpc.solve (total)")
    wrap(mpc, "solve", labels[-1])
    per_tick = {label: np.zeros(ticks) for label in labels}  # constant terms skip ticks: 0
    recorded = []
    for k in range(ticks):
        acc.clear()
        outs.clear()
        mpc_tick(st, mpc, k * params.sampling_period, REFERENCE_VELOCITY)
        for label, v in acc.items():
            per_tick[label][k] = v
        recorded.append(dict(outs))
    # The binding updates alone, and the dense sums that update() also does.
    for qname, qp in qps:
        upd, dense = np.zeros(ticks), np.zeros(ticks)
        for k, outs_k in enumerate(recorded):
            t0 = time.perf_counter()
            for term in qp.terms:
                if (qname, term.name) in outs_k:
                    Q, b, c = outs_k[(qname, term.name)]
                    qp._costs[term.name].evaluator().UpdateCoefficients(Q, b, c, True)
            for cset in qp.constraint_sets:
                A, lb, ub = outs_k[(qname, cset.name)]
                if A.shape[0] == 0:
                    A, lb, ub = np.zeros((1, qp.n)), np.array([-np.inf]), np.array([np.inf])
                qp._constraints[cset.name].evaluator().UpdateCoefficients(A, lb, ub)
            t1 = time.perf_counter()
            H = np.zeros((qp.n, qp.n)); f = np.zeros(qp.n); c = 0.0
            for Q, b, ci in qp._term_values.values():
                H += Q; f += b; c += ci
            sets = [outs_k[(qname, s.name)] for s in qp.constraint_sets]
            np.vstack([s[0] for s in sets]); np.concatenate([s[1] for s in sets])
            np.concatenate([s[2] for s in sets])
            t2 = time.perf_counter()
            upd[k], dense[k] = t1 - t0, t2 - t1
        per_tick[f"{qname}: UpdateCoefficients alone (re-timed)"] = upd
        per_tick[f"{qname}: dense sum + stack alone (re-timed)"] = dense
    return per_tick


# ----------------------------------------------------------------------------------------
# Main
# ----------------------------------------------------------------------------------------
def fmt_row(cells, widths):
    return "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w)
                     for i, (c, w) in enumerate(zip(cells, widths)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=150, help="MPC ticks (0.1 s each), default 150")
    ap.add_argument("--reps", type=int, default=7, help="timed passes per method, default 7")
    ap.add_argument("--symbolic-ticks", type=int, default=5,
                    help="ticks for the symbolic rebuild (slow), default 5")
    ap.add_argument("--no-breakdown", action="store_true", help="skip the daqp tick breakdown")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.reps < 1:
        raise ValueError(f"--ticks and --reps must be >= 1, got {args.ticks}, {args.reps}")
    wall0 = time.perf_counter()
    ticks, reps = args.ticks, args.reps
    solvers = ("daqp", "clarabel", "osqp")

    print(f"bench_mpc: {ticks} ticks of {REFERENCE_VELOCITY[0]} m/s forward, "
          f"{REFERENCE_VELOCITY[2]} rad/s yaw (T = 0.1 s, N = 16), {reps} passes; "
          f"per tick the median over the passes, then median and p95 over the ticks; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")

    # Capture (untimed): matrices and vbdrake's solutions, per solver.
    captured = {s: drive(s, ticks, capture=True)[2] for s in solvers}
    cap = captured["daqp"]
    n_pos, n_yaw = len(cap[0]["position"]["f"]), len(cap[0]["yaw"]["f"])
    rows_pos = sorted({r["position"]["A"].shape[0] for r in cap})
    rows_yaw = sorted({r["yaw"]["A"].shape[0] for r in cap})
    fails = {s: sum(not r["success"] for r in captured[s]) for s in solvers}
    print(f"position QP: {n_pos} variables, {rows_pos[0]}-{rows_pos[-1]} constraint rows; "
          f"yaw QP: {n_yaw} variables, {rows_yaw[0]}-{rows_yaw[-1]} rows; "
          f"failed ticks: {fails}")

    daqp_forms = [{q: daqp_form(r[q]) for q in QP_NAMES} for r in cap]
    qp_forms = [{q: quadprog_form(r[q]) for q in QP_NAMES} for r in cap]
    sym_items = cap[:: max(1, ticks // max(1, args.symbolic_ticks))][: args.symbolic_ticks]

    col = Collector()
    bcol = Collector()
    mat_parts = [0.0, 0.0]
    sym_parts = [0.0, 0.0]
    # Warm-up pass (imports, first-call costs), not recorded.
    for s in solvers:
        drive(s, min(ticks, 20))
    for rep in range(reps):
        gc.collect()
        for s in solvers:
            solve_s, tick_s, _ = drive(s, ticks)
            col.add(f"vbdrake tick, {s} (HerdtMpc.solve)", solve_s)
            if s == "daqp":
                col.add("vbdrake mpc_tick, daqp (whole generator tick)", tick_s)
        col.add("raw daqp.solve, same matrices (floor)",
                time_per_tick(lambda f: (solve_daqp(f["position"]), solve_daqp(f["yaw"])),
                              daqp_forms))
        col.add("raw quadprog.solve_qp, same matrices",
                time_per_tick(lambda f: (solve_quadprog(f["position"]),
                                         solve_quadprog(f["yaw"])), qp_forms))
        mat_parts[:] = [0.0, 0.0]
        col.add("rebuild MathProg (matrix form) + Clarabel",
                time_per_tick(lambda r: [rebuild_and_solve(build_matrix_program, r[q], mat_parts)
                                         for q in QP_NAMES], cap))
        col.add("  of which: matrix-form build", time_per_tick(
            lambda r: [build_matrix_program(r[q]) for q in QP_NAMES], cap))
        if not args.no_breakdown:  # interleaved, so that it sees the same machine load
            for label, v in breakdown_pass(ticks).items():
                bcol.add(label, v)
            for q in QP_NAMES:
                bcol.add(f"{q}: raw daqp.solve alone (re-timed)",
                         time_per_tick(solve_daqp, [f[q] for f in daqp_forms]))
    # The symbolic rebuild, once over a few ticks (about 0.1 s per tick).
    col.add(f"rebuild MathProg (symbolic) + Clarabel [{len(sym_items)} ticks]",
            time_per_tick(lambda r: [rebuild_and_solve(build_symbolic_program, r[q], sym_parts)
                                     for q in QP_NAMES], sym_items))
    col.add(f"  of which: symbolic build [{len(sym_items)} ticks]", time_per_tick(
        lambda r: [build_symbolic_program(r[q]) for q in QP_NAMES], sym_items))

    # Table.
    base_med = col.result("vbdrake tick, daqp (HerdtMpc.solve)")[0]
    widths = (60, 11, 11, 9, 6)
    print()
    print(fmt_row(("method (per tick: position QP + yaw QP)", "median us", "p95 us",
                   "ratio", "passes"), widths))
    print(fmt_row(("-" * 60, "-" * 11, "-" * 11, "-" * 9, "-" * 6), widths))
    for name in col.order:
        med, p95, n = col.result(name)
        print(fmt_row((name, f"{med:.1f}", f"{p95:.1f}", f"{med / base_med:.3f}", n), widths))
    print("(ratio = median / vbdrake daqp tick median)")

    floor = col.result("raw daqp.solve, same matrices (floor)")[0]
    qpfloor = col.result("raw quadprog.solve_qp, same matrices")[0]
    rebuild = col.result("rebuild MathProg (matrix form) + Clarabel")[0]
    sym_name = next(n for n in col.order if n.startswith("rebuild MathProg (symbolic)"))
    symbolic = col.result(sym_name)[0]
    print()
    verdict = "meets" if base_med <= TARGET_US else "MISSES"
    print(f"vbdrake tick median {base_med:.1f} us (target <= {TARGET_US:.0f} us): {verdict}")
    print(f"vbdrake tick / raw daqp floor:               {base_med / floor:6.2f}x")
    print(f"vbdrake tick / raw quadprog:                 {base_med / qpfloor:6.2f}x")
    print(f"vbdrake tick / rebuild each tick (matrix):   {base_med / rebuild:6.3f}x "
          f"(rebuild is {rebuild / base_med:.1f}x slower)")
    print(f"vbdrake tick / rebuild each tick (symbolic): {base_med / symbolic:6.4f}x "
          f"(rebuild is {symbolic / base_med:.0f}x slower)")
    print(f"(the rebuild and raw rows start from the ready dense matrices; the vbdrake tick also "
          f"evaluates the terms: it spends {base_med - floor:.0f} us per tick outside daqp)")

    # Agreement, on the matrices each run produced.
    print()
    print("agreement over all ticks (x: jerks m/s^3 and footsteps m / yaw jerks and yaws rad; "
          "violation in m or rad; F1 = first footstep x, y; dcost = cost - cost of daqp raw)")
    aw = (44, 12, 12, 12, 12, 12, 12)
    print(fmt_row(("solution", "qp", "max|x-daqp|", "max|x-qprog|", "max|dF1| m", "max viol",
                   "max dcost"), aw))
    N, m = WalkingParameters().horizon, HerdtMpc.n_footsteps
    fx = [slice(N, N + m), slice(2 * N + m, 2 * N + 2 * m)]  # F_x, F_y in the position QP

    def agree(label, recs, xs_of, items=None):
        for q in QP_NAMES:
            dx_d = dx_q = dF1 = viol = dcost = 0.0
            for i, r in enumerate(recs):
                m = r[q]
                x = xs_of(i, r, q)
                xd = solve_daqp(daqp_form(m))
                xq = solve_quadprog(quadprog_form(m))
                dx_d = max(dx_d, float(np.max(np.abs(x - xd))))
                dx_q = max(dx_q, float(np.max(np.abs(x - xq))))
                if q == "position":
                    dF1 = max(dF1, max(abs(x[s.start] - xd[s.start]) for s in fx))
                viol = max(viol, violation(m, x))
                dcost = max(dcost, cost(m, x) - cost(m, xd))
            print(fmt_row((label, q, f"{dx_d:.2e}", f"{dx_q:.2e}",
                           f"{dF1:.2e}" if q == "position" else "-", f"{viol:.2e}",
                           f"{dcost:+.1e}"), aw))

    for s in solvers:
        agree(f"vbdrake {s} (its own tick sequence)", captured[s], lambda i, r, q: r[q]["x"])
    agree("raw daqp", cap, lambda i, r, q: solve_daqp(daqp_forms[i][q]))
    agree("raw quadprog", cap, lambda i, r, q: solve_quadprog(qp_forms[i][q]))
    agree("rebuild matrix form + Clarabel", cap,
          lambda i, r, q: solve_drake(*build_matrix_program(r[q])))
    agree(f"rebuild symbolic + Clarabel [{len(sym_items)} ticks]", sym_items,
          lambda i, r, q: solve_drake(*build_symbolic_program(r[q])))

    if not args.no_breakdown:
        print()
        print(f"breakdown of the vbdrake daqp tick (instrumented passes interleaved with the "
              f"timed ones; each part: median over the ticks of the per-tick median over "
              f"{reps} passes; medians do not add up exactly; the wrappers add a few us)")
        parts = {label: bcol.result(label)[0] for label in bcol.order}
        for label, us in parts.items():
            print(f"  {label:<52} {us:8.1f} us")
        total = parts["HerdtMpc.solve (total)"]
        print()
        print("summary per tick (us):")
        bw = (10, 10, 18, 11, 13, 8, 13, 8)
        print(fmt_row(("QP", "matrices", "UpdateCoefficients", "dense sum", "update other",
                       "daqp", "solve other", "total"), bw))
        accounted = 0.0
        for q in ("yaw", "position"):
            mats = sum(v for k, v in parts.items()
                       if k.startswith(f"{q}: ") and k.endswith(".matrices"))
            upd = parts[f"{q}: UpdateCoefficients alone (re-timed)"]
            dense = parts[f"{q}: dense sum + stack alone (re-timed)"]
            raw = parts[f"{q}: raw daqp.solve alone (re-timed)"]
            u_tot, s_tot = parts[f"{q}: update (total)"], parts[f"{q}: solve (total)"]
            accounted += u_tot + s_tot
            print(fmt_row((q, f"{mats:.0f}", f"{upd:.0f}", f"{dense:.0f}",
                           f"{u_tot - mats - upd - dense:.0f}", f"{raw:.0f}",
                           f"{s_tot - raw:.0f}", f"{u_tot + s_tot:.0f}"), bw))
        print(f"HerdtMpc.solve glue outside the QPs' update/solve (YawProblem, HorizonProblem, "
              f"prepare, trunk yaw, footstep list): {total - accounted:.0f} us of {total:.0f} us")

    print()
    print(f"bench_mpc total wall time {time.perf_counter() - wall0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
