"""The Herdt MPC as plain math: the QP against closed forms, solvers against each other,
physical invariants over random references (hypothesis), and its failure handling."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from vbdrake.geometry import rot2
from vbdrake.locomotion.cart_table import lipm_step
from vbdrake.locomotion.gait import evaluate, initial_state, mpc_tick
from vbdrake.locomotion.mpc import HerdtMpc
from vbdrake.locomotion.preview import wieber_closed_form
from vbdrake.locomotion.support import signed_distance_to_polygon, sole_polygon, support_polygon
from vbdrake.locomotion.terms import (
    FootstepRegularizationTerm,
    FootstepVelocityTerm,
    JerkTerm,
    ZmpCentringTerm,
)
from vbdrake.parameters import WalkingParameters


def walk(params, reference, duration, dt=0.005, push=None, mpc=None):
    """Closed loop of the generator core and the exact LIPM plant, without Drake systems.

    Returns per-tick rows (t, zmp (2), support, feet) and the generator state.
    """
    mpc = mpc or HerdtMpc(params)
    st = initial_state(params)
    x, xd = np.zeros(2), np.zeros(2)
    n_T = round(params.sampling_period / dt)
    rows = []
    for k in range(round(duration / dt)):
        t = k * dt
        ref = reference(t) if callable(reference) else reference
        if k % n_T == 0:
            mpc_tick(st, mpc, t, ref, measured=(x, xd))
        r = evaluate(st, params, t)
        f = push(t) if push else np.zeros(2)
        rows.append((t, r.zmp.copy(), r.phase if r.phase == "double" else r.support_side,
                     {s: r.feet[s] for s in ("left", "right")}, x.copy(), xd.copy()))
        x, xd = lipm_step(x, xd, r.zmp, f / params.mass, params.omega, dt)
    return rows, st


def zmp_margins(rows, foot):
    out = []
    for t, z, support, feet, *_ in rows:
        poly = support_polygon(support, feet["left"], feet["right"], foot)
        out.append(signed_distance_to_polygon(z, poly))
    return np.array(out)


def test_unconstrained_qp_equals_wieber_closed_form():
    """Jerk and ZMP-tracking terms alone, standing: the QP's jerks are eq. 3.13's."""
    p = WalkingParameters()
    alpha, gamma = 1e-3, 1.0
    mpc = HerdtMpc(p, position_terms=[JerkTerm(alpha), ZmpCentringTerm(gamma),
                                      FootstepRegularizationTerm()], constraint_sets=[])
    st = initial_state(p)
    c_hat_x = np.array([0.03, 0.1, -0.2])
    c_hat_y = np.array([-0.02, 0.05, 0.3])
    horizon = st.schedule.horizon(0.0)  # standing: the reference is the feet's middle
    sol = mpc.solve(0.0, c_hat_x, c_hat_y, np.zeros(3), st.feet, horizon, np.zeros(3))
    assert sol.success
    mid = 0.5 * (np.array(st.feet["left"][:2]) + np.array(st.feet["right"][:2]))
    pm = mpc.pm
    want_x = wieber_closed_form(pm, c_hat_x, np.full(p.horizon, mid[0]), alpha, gamma)
    want_y = wieber_closed_form(pm, c_hat_y, np.full(p.horizon, mid[1]), alpha, gamma)
    np.testing.assert_allclose(sol.jerk_x, want_x, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(sol.jerk_y, want_y, rtol=1e-6, atol=1e-9)


def test_program_bindings_hold_what_is_solved():
    """The dense matrices the DAQP path solves are those stored in the MathematicalProgram."""
    p = WalkingParameters()
    mpc = HerdtMpc(p)
    st = initial_state(p)
    for k in range(25):
        mpc_tick(st, mpc, 0.1 * k, [0.2, 0.05, 0.1])
    for qp in (mpc.position_qp, mpc.yaw_qp):
        for a, b in zip(qp.dense(), qp.dense_from_program()):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)
        assert len(qp.prog.GetAllCosts()) == len(qp.terms)


def test_daqp_agrees_with_clarabel():
    solver = "clarabel"
    """Same problems, DAQP vs Clarabel (interior point, accurate): equal cost, feasible, the
    same first footstep. (OSQP at its default tolerances trades constraint violation for cost,
    so it is compared in benchmarks/bench_mpc.py, not asserted here.)

    The cost is nearly flat along the last footstep of the horizon (REFERENCE.md §1), so that
    one is not compared."""
    ref = [0.2, 0.0, 0.1]
    p = WalkingParameters()
    mpc = HerdtMpc(p)
    other = HerdtMpc(WalkingParameters(solver=solver))
    st = initial_state(p)
    for k in range(40):
        t = 0.1 * k
        sol = mpc_tick(st, mpc, t, ref)
        pb = sol.problem
        sol2 = other.solve(t, pb.c_hat_x, pb.c_hat_y, st.theta_hat, st.feet, pb.schedule, ref)
        assert sol.success and sol2.success
        H, f, c, A, lb, ub = mpc.position_qp.dense()
        cost = lambda x: 0.5 * x @ H @ x + f @ x + c  # noqa: E731
        H2, f2, c2, A2, lb2, ub2 = other.position_qp.dense()
        np.testing.assert_allclose(H, H2, atol=1e-12)
        viol = np.max(np.maximum(A @ sol.x - ub, lb - A @ sol.x))
        assert viol <= 1e-7
        assert abs(cost(sol.x) - cost(sol2.x)) <= 1e-6 * max(1.0, abs(cost(sol.x)))
        if sol.footsteps:
            assert np.hypot(sol.footsteps[0][1] - sol2.footsteps[0][1],
                            sol.footsteps[0][2] - sol2.footsteps[0][2]) <= 2e-3


def test_walking_keeps_zmp_in_support_and_tracks_velocity():
    p = WalkingParameters()
    rows, st = walk(p, np.array([0.2, 0.0, 0.0]), 8.0)
    margins = zmp_margins(rows, p.foot)
    assert margins.min() > 0.0, f"ZMP left the support polygon by {-margins.min():.4f} m"
    assert st.qp_failures == 0
    # Mean velocity over whole sway periods: within 5 % of the reference.
    t = np.array([r[0] for r in rows])
    x = np.array([r[4] for r in rows])
    i0, i1 = np.searchsorted(t, [2.4, 2.4 + 3.2])
    v = (x[i1] - x[i0]) / (t[i1] - t[i0])
    assert abs(v[0] - 0.2) <= 0.05 * 0.2
    assert abs(v[1]) <= 0.01


def _lateral_velocity(params, reference, duration=12.0):
    """The mean CoM velocity over whole gait cycles (4.8-11.2 s) of the closed loop."""
    rows, st = walk(params, np.asarray(reference, float), duration)
    t = np.array([r[0] for r in rows])
    x = np.array([r[4] for r in rows])
    i0, i1 = np.searchsorted(t, [4.8, 4.8 + 6.4])
    return (x[i1] - x[i0]) / (t[i1] - t[i0]), rows, st


def test_eq_3_14_alone_cannot_walk_sideways_and_the_footstep_velocity_term_can():
    """Eq. 3.14's instantaneous velocity term penalizes the sway, which walking sideways is
    along the reference: stepping almost in place is its optimum. Tracking the velocity the
    footsteps carry over a stride (FootstepVelocityTerm) walks at the reference, up to the
    reach: feet 0.2-0.4 m apart let the stance move at most 0.2 m per 1.6 s stride."""
    import dataclasses as dc

    p = WalkingParameters()
    v, _, _ = _lateral_velocity(p, [0.0, 0.1, 0.0])
    assert abs(v[1]) < 0.03  # measured 0.012 m/s of 0.1
    pf = dc.replace(p, footstep_velocity_weight=10.0, velocity_weight=0.1)
    v, rows, st = _lateral_velocity(pf, [0.0, 0.1, 0.0])
    assert abs(v[1] - 0.1) <= 0.15 * 0.1 and abs(v[0]) < 0.005
    assert zmp_margins(rows, p.foot).min() > 0.0 and st.qp_failures == 0
    check_footsteps(st.placed, pf)
    v, _, _ = _lateral_velocity(pf, [0.0, 0.2, 0.0])  # beyond the reach
    assert v[1] <= 0.2 / 1.6 + 1e-3
    v, _, _ = _lateral_velocity(pf, [0.2, 0.0, 0.0])  # forward, as with eq. 3.14 alone
    assert abs(v[0] - 0.2) <= 0.03 * 0.2 and abs(v[1]) < 0.005


def test_footstep_velocity_term_is_zero_on_footsteps_at_the_reference_and_exact():
    """The cost vanishes when each footstep is its foot's previous place plus a stride's
    worth of the reference (turned by the footstep's yaw); Q, b, c are the exact quadratic."""
    p = WalkingParameters()
    mpc = HerdtMpc(p)
    st = initial_state(p)
    ref = np.array([0.15, 0.05, 0.0])
    captured = []
    term = FootstepVelocityTerm(2.0)
    inner = mpc.position_qp.update

    def update(pb, inactive=frozenset()):
        captured.append(pb)
        return inner(pb, inactive)

    mpc.position_qp.update = update
    for k in range(25):
        mpc_tick(st, mpc, k * p.sampling_period, ref)
    stride = 2.0 * (p.single_support + p.double_support)
    rng = np.random.default_rng(3)
    checked = 0
    for pb in captured:
        if not pb.schedule.landings:
            continue
        Q, b, c = term.matrices(pb)
        x = np.zeros(pb.n)
        last = {}
        for j, landing in enumerate(pb.schedule.landings):
            yaw = pb.landing_yaws[j]
            v = rot2(yaw) @ ref[:2]
            prev = last.get(landing.side)
            base = (np.array(pb.feet[landing.side][:2]) if prev is None
                    else np.array([x[pb.fx.start + prev], x[pb.fy.start + prev]]))
            x[pb.fx.start + j], x[pb.fy.start + j] = base + stride * v
            last[landing.side] = j
        cost = 0.5 * x @ Q @ x + b @ x + c
        assert abs(cost) < 1e-12
        y = x + rng.normal(0, 0.05, pb.n)  # exact quadratic: cost(y) from the residuals
        res = []
        last = {}
        for j, landing in enumerate(pb.schedule.landings):
            prev = last.get(landing.side)
            base = (np.array(pb.feet[landing.side][:2]) if prev is None
                    else np.array([y[pb.fx.start + prev], y[pb.fy.start + prev]]))
            f = np.array([y[pb.fx.start + j], y[pb.fy.start + j]])
            res.append((f - base) / stride - rot2(pb.landing_yaws[j]) @ ref[:2])
            last[landing.side] = j
        expected = 0.5 * 2.0 * float(np.sum(np.square(res)))
        assert 0.5 * y @ Q @ y + b @ y + c == pytest.approx(expected, rel=1e-9, abs=1e-12)
        checked += 1
    assert checked > 10
    Q, b, c = FootstepVelocityTerm(0.0).matrices(captured[-1])
    assert not Q.any() and not b.any() and c == 0.0


def reachable(prev_pose, step_pose, prev_side, params) -> float:
    """Signed distance of a footstep to the reachability polygon of the foot before it."""
    local = rot2(prev_pose[2]).T @ (np.array(step_pose[:2]) - np.array(prev_pose[:2]))
    return signed_distance_to_polygon(local, params.reachability_polygon(prev_side))


def check_footsteps(placed, params):
    """Every placement inside the reachability polygon of the other foot where it stood."""
    last = {}
    for f in sorted(placed, key=lambda f: f.t_land):
        other = "right" if f.side == "left" else "left"
        if f.t_land > 0 and other in last:
            prev = last[other]
            d = reachable((prev.x, prev.y, prev.yaw), (f.x, f.y), other, params)
            assert d >= -1e-6, f"footstep {f} is {-d:.4f} m outside the reach of {prev}"
            assert abs(math.remainder(f.yaw - prev.yaw, 2 * math.pi)) <= params.max_relative_foot_yaw + 1e-6
        last[f.side] = f


@settings(max_examples=12, deadline=None)
@given(vx=hs.floats(-0.1, 0.25), vy=hs.floats(-0.1, 0.1), wz=hs.floats(-0.2, 0.2))
def test_random_references_keep_balance(vx, vy, wz):
    """For any reference within the robot's limits: ZMP inside the support polygon at every
    control tick, no QP failure, every footstep reachable, and the robot stops in double
    support at rest once the reference drops to zero."""
    p = WalkingParameters()
    ref = np.array([vx, vy, wz])
    rows, st = walk(p, lambda t: ref if t < 5.0 else np.zeros(3), 8.0)
    margins = zmp_margins(rows, p.foot)
    assert margins.min() > 0.0
    assert st.qp_failures == 0
    check_footsteps(st.placed, p)
    assert rows[-1][2] == "double"
    assert np.hypot(*rows[-1][5]) < 0.01


def test_bad_reference_raises_value_error():
    p = WalkingParameters()
    st = initial_state(p)
    with pytest.raises(ValueError, match="reference_velocity"):
        mpc_tick(st, HerdtMpc(p), 0.0, [float("nan"), 0.0, 0.0])


def test_negative_com_height_raises():
    with pytest.raises(ValueError, match="com_height"):
        HerdtMpc(WalkingParameters(com_height=-0.8))


class Contradiction:
    """An infeasible constraint set (1 <= u_0 <= 0), switched on at will."""

    name = "contradiction"

    def __init__(self):
        self.active = False

    def matrices(self, pb):
        if not self.active:
            return np.zeros((0, pb.n)), np.zeros(0), np.zeros(0)
        A = np.zeros((1, pb.n)); A[0, 0] = 1.0
        return A, np.array([1.0]), np.array([0.0])


def test_infeasible_qp_is_flagged_and_the_plan_continues():
    from vbdrake.locomotion.constraints import FootstepReachabilityConstraint, ZmpSupportConstraint

    p = WalkingParameters()
    bad = Contradiction()
    mpc = HerdtMpc(p, constraint_sets=[ZmpSupportConstraint(), FootstepReachabilityConstraint(), bad])
    st = initial_state(p)
    for k in range(30):
        bad.active = 20 <= k < 23  # three infeasible ticks while walking
        sol = mpc_tick(st, mpc, 0.1 * k, [0.2, 0.0, 0.0])
        assert sol.success == (not bad.active)
    assert st.qp_failures == 3
    assert st.solves == 30
