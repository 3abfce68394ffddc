"""The planner's vector field driving the pattern generator (thesis ch. 5, issue 5 items 2-7).

Oracles: the closed-form synthesis (itself checked against a lattice in test_synthesis.py)
at the grid nodes and by central differences; the existing constant-reference velocity term
of the generator (the vector-field term must reduce to it without gradient); the direct
formula of eq. 5.1 evaluated on the CoM maps; plane geometry (lines of sight, disks); and the
physical facts of a run read back from the files it writes (the landmark's bearing recomputed
from the CoM and yaw columns, footprints against the obstacle disks).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from vbdrake.locomotion.cart_table import lipm_step
from vbdrake.locomotion.constraints import YawLimitConstraint
from vbdrake.locomotion.gait import evaluate, initial_state, mpc_tick
from vbdrake.locomotion.mpc import HerdtMpc
from vbdrake.locomotion.support import sole_polygon
from vbdrake.locomotion.systems import WalkingPatternGenerator
from vbdrake.locomotion.terms import VelocityTrackingTerm
from vbdrake.parameters import WalkingParameters
from vbdrake.planning.config import Obstacle, PlannerConfig
from vbdrake.planning.experiment import count_in_place_rotations, make_plan, stance_sequence
from vbdrake.planning.field import build_field_grid
from vbdrake.planning.roadmap import (
    disks,
    in_obstacle,
    in_shadow,
    plan_subgoals,
    segment_disk_distance,
    trace_optimal_path,
)
from vbdrake.planning.synthesis import Region, rotation_locus, shortest_path, synthesis_at, wrap_angle
from vbdrake.planning.systems import PlannerVectorField, VectorFieldPiece
from vbdrake.planning.terms import VectorFieldTerm, VisibilityConstraint
from vbdrake.scenarios import load_scenario, run_scenario
from vbdrake.viz.plots import read_footsteps, read_trajectory

LANDMARK = np.array([0.0, 0.0])
GOAL = np.array([-3.0, 0.0])
START = np.array([0.5, 2.5])
PHI = 0.5

_GRIDS: dict = {}


def grid(band=0.0, phi=PHI):
    key = (band, phi)
    if key not in _GRIDS:
        _GRIDS[key] = build_field_grid(GOAL, LANDMARK, phi, extent=4.5, n=200,
                                       holonomic_band=band)
    return _GRIDS[key]


# ---------------------------------------------------------------------------------------------
# The grid of theta* and its derivatives (§5.2.2)
# ---------------------------------------------------------------------------------------------
def test_grid_holds_the_synthesis_at_its_nodes():
    g = grid()
    assert g.heading.shape == (200, 200)
    X, Y = np.meshgrid(g.x, g.y)
    syn = synthesis_at(X, Y, GOAL, LANDMARK, PHI)
    ok = np.isfinite(syn["heading"])
    np.testing.assert_array_equal(g.heading[ok], syn["heading"][ok])
    np.testing.assert_array_equal(g.region, syn["region"])
    np.testing.assert_array_equal(g.speed_sign[ok] > 0, syn["forward"][ok])
    assert np.all(g.lateral == 0)


def _away_from_discontinuities(g, pts, margin):
    locus = cKDTree(rotation_locus(GOAL, LANDMARK, PHI, n=4000))
    rho = np.hypot(*(pts - LANDMARK).T)
    d_goal = np.hypot(*(pts - GOAL).T)
    return (locus.query(pts)[0] > margin) & (rho > 0.5) & (d_goal > 0.3)


def test_grid_derivatives_match_central_differences_of_the_closed_form():
    """Away from the rotation locus (the field's only jump), the goal and the landmark."""
    g = grid()
    rng = np.random.default_rng(0)
    pts = rng.uniform([-6.0, -4.5], [3.0, 4.5], size=(3000, 2))
    pts = pts[_away_from_discontinuities(g, pts, 0.1)]
    h = 1e-4
    ref = {}
    for k, (dx, dy) in {"x": (h, 0), "y": (0, h)}.items():
        a = synthesis_at(pts[:, 0] + dx, pts[:, 1] + dy, GOAL, LANDMARK, PHI)["heading"]
        b = synthesis_at(pts[:, 0] - dx, pts[:, 1] - dy, GOAL, LANDMARK, PHI)["heading"]
        ref[k] = wrap_angle(a - b) / (2 * h)
    got_x, got_y = [], []
    for p in pts:
        s = g.lookup(*p)
        got_x.append(s.dtheta_dx)
        got_y.append(s.dtheta_dy)
    err = np.hypot(np.array(got_x) - ref["x"], np.array(got_y) - ref["y"])
    # the grid's derivative is that of its nearest node (4.5 cm away at most), clipped at 4
    scale = np.maximum(np.hypot(ref["x"], ref["y"]), 0.1)
    unclipped = np.hypot(ref["x"], ref["y"]) < 3.0
    assert np.median(err[unclipped] / scale[unclipped]) < 0.05
    assert np.percentile(err[unclipped], 90) < 0.1


def test_lookup_linearization_is_closer_than_the_nearest_node():
    """theta0 = theta(node) + grad . (p - node): first order, better than the node alone."""
    g = grid()
    rng = np.random.default_rng(1)
    pts = rng.uniform([-6.0, -4.5], [3.0, 4.5], size=(3000, 2))
    pts = pts[_away_from_discontinuities(g, pts, 0.15)]
    exact = synthesis_at(pts[:, 0], pts[:, 1], GOAL, LANDMARK, PHI)["heading"]
    lin, nearest = [], []
    for p in pts:
        s = g.lookup(*p)
        i, j = s.node
        lin.append(s.theta0)
        nearest.append(g.heading[i, j])
    e_lin = np.abs(wrap_angle(np.array(lin) - exact))
    e_near = np.abs(wrap_angle(np.array(nearest) - exact))
    assert np.median(e_lin) < 0.25 * np.median(e_near)
    assert np.median(e_lin) < 1e-3


def test_hysteresis_keeps_a_mode_only_within_its_width():
    g = grid()
    # a point just outside the locus (cusp side, forward) near the backward leg
    locus = rotation_locus(GOAL, LANDMARK, PHI, n=400)
    q = locus[len(locus) // 4]
    out = q + 0.05 * (q - LANDMARK) / np.linalg.norm(q - LANDMARK)
    plain = g.lookup(*out)
    assert plain.mode == 3  # forward
    held = g.lookup(*out, prefer_mode=-3, hysteresis=0.2)
    assert held.mode == -3
    far = out + 0.5 * (q - LANDMARK) / np.linalg.norm(q - LANDMARK)
    assert g.lookup(*far, prefer_mode=-3, hysteresis=0.2).mode == 3


def test_holonomic_band_faces_the_landmark_and_walks_round_it_towards_the_goal():
    g = grid(band=0.35)
    lat = g.lateral != 0
    assert lat.sum() > 500
    X, Y = np.meshgrid(g.x, g.y)
    to_o = np.arctan2(LANDMARK[1] - Y, LANDMARK[0] - X)
    np.testing.assert_allclose(wrap_angle(g.heading[lat] - to_o[lat]), 0.0, atol=1e-12)
    radial = np.arctan2(Y - LANDMARK[1], X - LANDMARK[0])
    # tangential motion ...
    np.testing.assert_allclose(np.cos(g.motion_dir[lat] - radial[lat]), 0.0, atol=1e-9)
    # ... that decreases the polar angle's distance to the goal's (psi_L = 0 towards -x here)
    psi_l = wrap_angle(radial - math.pi)
    dpsi = np.sin(g.motion_dir - radial)  # d(psi)/ds * rho
    assert np.all(np.sign(dpsi[lat]) == -np.sign(psi_l[lat]))
    # only in the regions that touch the locus, within the band of it
    assert set(np.unique(g.region[lat])) <= {Region.STTS, Region.TTS, Region.STT, Region.TT,
                                              Region.TS_BWD, Region.T_BWD}
    locus = cKDTree(rotation_locus(GOAL, LANDMARK, PHI, n=4000))
    d = locus.query(np.column_stack([X[lat], Y[lat]]))[0]
    assert d.max() <= 0.35 + 1e-9
    # away from the band the field is the synthesis'
    np.testing.assert_array_equal(g.heading[~lat], grid().heading[~lat])


# ---------------------------------------------------------------------------------------------
# The vector-field term (eq. 5.1) and the visibility limit (§5.2.3)
# ---------------------------------------------------------------------------------------------
def _field_mpc(p, cfg):
    """The MPC of a generator with the vector-field piece, and that piece's yaw-QP weights
    (the data its tick gives)."""
    piece = VectorFieldPiece(cfg)
    return WalkingPatternGenerator(p, pieces=[piece]).mpc, piece.yaw_weights()


def _problem(vf, yaw=0.3, seed=0):
    """A real horizon problem of the generator, walking, with the field inputs ``vf``."""
    p = WalkingParameters()
    cfg = PlannerConfig()
    mpc, weights = _field_mpc(p, cfg)
    st = initial_state(p, (0.4, -0.2), yaw)
    for k in range(12):  # walk into single support
        sol = mpc_tick(st, mpc, k * p.sampling_period, [0.2, 0.0, 0.0], None, None,
                       {"vector_field": vf}, weights=weights)
    return mpc, sol.problem


def test_vector_field_term_is_the_linearized_eq_5_1():
    """e_j = C_dot_j - v [R(theta0) u + R'(theta0) u grad . (C_j - c_0)] for any decision."""
    vf = {"theta0": 0.7, "grad": np.array([0.8, -1.3]), "unit": np.array([-1.0, 0.0]),
          "speed": 0.2}
    _, pb = _problem(vf)
    term = VectorFieldTerm(1.0)
    M, r = term.affine_error(pb)
    Mvx, rvx, Mvy, rvy = pb.com_velocity_map()
    Mpx, rpx, Mpy, rpy = pb.com_position_map()
    rng = np.random.default_rng(2)
    for _ in range(5):
        x = rng.normal(0.0, 1.0, pb.n)
        vel = np.column_stack([Mvx @ x + rvx, Mvy @ x + rvy])
        pos = np.column_stack([Mpx @ x + rpx, Mpy @ x + rpy])
        c0 = np.array([pb.c_hat_x[0], pb.c_hat_y[0]])
        delta = (pos - c0) @ vf["grad"]
        th = vf["theta0"]
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        dR = np.array([[-math.sin(th), -math.cos(th)], [math.cos(th), -math.sin(th)]])
        ref = vf["speed"] * ((R @ vf["unit"])[None, :] + delta[:, None] * (dR @ vf["unit"]))
        e = M @ x + r
        np.testing.assert_allclose(np.column_stack([e[:pb.N], e[pb.N:]]), vel - ref,
                                   atol=1e-10)
    Q, b, c = term.matrices(pb)
    x = rng.normal(0.0, 1.0, pb.n)
    e = M @ x + r
    assert 0.5 * x @ Q @ x + b @ x + c == pytest.approx(0.5 * e @ e, rel=1e-10)


def test_without_gradient_the_term_is_the_constant_velocity_term():
    """The vector-field term with grad = 0 is eq. 3.14's velocity term with the world reference
    v R(theta0) u: same Hessian, same linear part, same constant."""
    vf = {"theta0": -2.1, "grad": np.zeros(2), "unit": np.array([0.0, 1.0]), "speed": 0.15}
    _, pb = _problem(vf)
    Q, b, c = VectorFieldTerm(1.0).matrices(pb)
    # VelocityTrackingTerm turns a robot-frame reference by the trunk yaw of each sample
    pb.trunk_yaw = np.full(pb.N, vf["theta0"])
    pb.reference_velocity = np.array([0.0, 0.15, 0.0])
    Q2, b2, c2 = VelocityTrackingTerm(1.0).matrices(pb)
    np.testing.assert_allclose(Q, Q2, atol=1e-12)
    np.testing.assert_allclose(b, b2, atol=1e-12)
    assert c == pytest.approx(c2, rel=1e-12)


def test_linearized_reference_is_first_order_in_the_displacement():
    """|v_ref,lin - v R(theta0 + delta) u| = v (1 - cos) ... <= v delta^2 / 2 + O(delta^3)."""
    vf = {"theta0": 0.4, "grad": np.array([2.0, 1.0]), "unit": np.array([1.0, 0.0]),
          "speed": 0.2}
    _, pb = _problem(vf)
    term = VectorFieldTerm(1.0)
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 0.5, pb.n)
    vref = term.reference_velocity(pb, x)
    Mpx, rpx, Mpy, rpy = pb.com_position_map()
    pos = np.column_stack([Mpx @ x + rpx, Mpy @ x + rpy])
    delta = (pos - [pb.c_hat_x[0], pb.c_hat_y[0]]) @ vf["grad"]
    exact = 0.2 * np.column_stack([np.cos(0.4 + delta), np.sin(0.4 + delta)])
    err = np.hypot(*(vref - exact).T)
    assert np.all(err <= 0.2 * (0.5 * delta**2 + np.abs(delta) ** 3 / 6) + 1e-12)


def test_visibility_constraint_keeps_the_landmark_in_view_against_the_heading_target():
    """The heading target asks for a bearing of 0.8 rad; the yaw QP holds it at the limit."""
    p = WalkingParameters()
    cfg = PlannerConfig()
    mpc, weights = _field_mpc(p, cfg)  # its yaw QP has the visibility constraint
    O = np.array([2.0, 0.0])
    st = initial_state(p, (0.0, 0.0), 0.0)
    limit = 0.45
    pred = np.column_stack([np.linspace(0.02, 0.32, p.horizon), np.zeros(p.horizon)])
    extras = {"vector_field": {"theta0": 0.0, "grad": np.zeros(2), "unit": np.array([1.0, 0.0]),
                               "speed": 0.2},
              "visibility": {"landmark": O, "limit": limit, "predicted_com": pred,
                             "bearing_now": 0.0}}
    worst = 0.0
    for k in range(30):
        sol = mpc_tick(st, mpc, k * p.sampling_period, [0.2, 0.0, 0.0], None,
                       np.full(p.horizon, 0.8), extras, weights=weights)
        assert sol.success
        trunk = sol.problem.trunk_yaw
        los = np.arctan2(O[1] - pred[:, 1], O[0] - pred[:, 0])
        worst = max(worst, float(np.max(np.abs(wrap_angle(los - trunk)))))
    assert worst <= limit + 1e-6
    assert st.theta_hat[0] == pytest.approx(limit, abs=0.02)  # pressed against the limit


def test_heading_lead_keeps_a_circular_field_on_its_circle():
    """On theta*(x, y) = polar angle + pi/2 (circles about O, a neutral flow) the humanoid
    walking 0.2 m/s with the heading targets one second ahead keeps its radius; without the
    lead its feet lag the turn and it spirals out (the design note of VectorFieldPiece)."""

    def walk(lead):
        p = WalkingParameters()
        cfg = PlannerConfig()
        mpc, weights = _field_mpc(p, cfg)
        R0 = 1.2
        pos, vel = np.array([R0, 0.0]), np.zeros(2)
        st = initial_state(p, pos, math.pi / 2)
        T, dt = p.sampling_period, 0.005
        for k in range(150):
            th = math.atan2(pos[1], pos[0]) + math.pi / 2
            g = np.array([-pos[1], pos[0]]) / (pos @ pos)
            vref = 0.2 * np.array([math.cos(th), math.sin(th)])
            yaw = st.theta_hat[0]
            th_u = yaw + wrap_angle(th - yaw)
            targets = th_u + g @ vref * (lead + T * np.arange(1, p.horizon + 1))
            extras = {"vector_field": {"theta0": th, "grad": g, "unit": np.array([1.0, 0.0]),
                                       "speed": 0.2}}
            mpc_tick(st, mpc, k * T, [0.2, 0.0, g @ vref], (pos, vel), targets, extras,
                     weights=weights)
            for i in range(20):
                ref = evaluate(st, p, k * T + i * dt)
                pos, vel = lipm_step(pos, vel, ref.zmp, np.zeros(2), p.omega, dt)
        return float(np.hypot(*pos))

    assert abs(walk(1.0) - 1.2) < 0.06
    assert walk(0.0) > 1.2 + 0.2


# ---------------------------------------------------------------------------------------------
# The PlannerVectorField system
# ---------------------------------------------------------------------------------------------
def _vf_system(**cfg_kw):
    cfg = PlannerConfig(**cfg_kw)
    return PlannerVectorField([grid()], [GOAL], cfg, seed=7), cfg


def _eval_vf(system, com_xy, yaw, t=0.0):
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    b = DiagramBuilder()
    vf = b.AddSystem(system)
    c = b.AddSystem(ConstantVectorSource(np.r_[com_xy, 0.8, np.zeros(6)]))
    y = b.AddSystem(ConstantVectorSource([yaw, 0.0, 0.0]))
    b.Connect(c.get_output_port(), vf.GetInputPort("com_state"))
    b.Connect(y.get_output_port(), vf.GetInputPort("trunk_yaw"))
    d = b.Build()
    from pydrake.systems.analysis import Simulator

    sim = Simulator(d)
    sim.Initialize()
    if t > 0:
        sim.AdvanceTo(t)
    ctx = vf.GetMyContextFromRoot(sim.get_context())
    out = {name: np.array(vf.GetOutputPort(name).Eval(ctx))
           for name in ("command", "localization", "status")}
    out["vector_field"] = vf.GetOutputPort("vector_field").Eval(ctx)  # a FieldLinearization
    return out


def test_vector_field_outputs_the_grid_linearization_at_the_com():
    system, _ = _vf_system()
    q = np.array([1.3, 1.9])
    s = grid().lookup(*q)
    out = _eval_vf(system, q, yaw=s.theta0)  # aligned: full speed
    vf = out["vector_field"]
    np.testing.assert_allclose([vf.theta0, *vf.gradient], [s.theta0, s.dtheta_dx, s.dtheta_dy],
                               atol=1e-12)
    assert (vf.sign, vf.region, vf.lateral) == (s.speed_sign, s.region, s.lateral)
    assert vf.speed == pytest.approx(0.2)
    np.testing.assert_allclose(out["localization"], [*q, s.theta0])
    assert out["command"][0] == pytest.approx(0.2 * s.speed_sign)
    # misaligned by more than align_stop: it turns in place (v = 0) but keeps stepping
    out = _eval_vf(_vf_system()[0], q, yaw=s.theta0 + 1.2)
    assert out["vector_field"].speed == 0.0
    assert out["command"][2] < 0  # turning back towards theta0


def test_localization_noise_is_seeded_white_with_the_configured_spread():
    system, cfg = _vf_system(noise_position_std=0.2, noise_yaw_std_deg=10.0)
    draws = np.array([np.r_[system.noise(k)[0], system.noise(k)[1]] for k in range(4000)])
    np.testing.assert_allclose(draws.std(axis=0), [0.2, 0.2, math.radians(10)], rtol=0.05)
    assert abs(np.corrcoef(draws[:-1, 0], draws[1:, 0])[0, 1]) < 0.05  # white
    again = PlannerVectorField([grid()], [GOAL], cfg, seed=7)
    other = PlannerVectorField([grid()], [GOAL], cfg, seed=8)
    np.testing.assert_array_equal(again.noise(11)[0], system.noise(11)[0])
    assert not np.allclose(other.noise(11)[0], system.noise(11)[0])


def test_braking_profile_decelerates_at_the_configured_rate_to_the_stop():
    # walking the approach speed v(d) towards the stop, dv/dt = v dv/dd = a: a constant
    # deceleration that reaches min_speed at d = 0, from nominal_speed at (v^2 - vmin^2) / 2a
    system, cfg = _vf_system(braking_deceleration=0.1)
    a, vmin, vnom = 0.1, cfg.min_speed, cfg.nominal_speed
    d0 = (vnom ** 2 - vmin ** 2) / (2 * a)
    assert system.approach_speed(d0) == pytest.approx(vnom, rel=1e-12)
    assert system.approach_speed(0.0) == pytest.approx(vmin, rel=1e-12)
    d, dt, t, v = d0, 1e-4, 0.0, []
    while d > 0:
        v.append(system.approach_speed(d))
        d -= v[-1] * dt
        t += dt
    decel = -np.diff(v) / dt
    np.testing.assert_allclose(decel[10:-10], a, rtol=1e-3)
    assert t == pytest.approx((vnom - vmin) / a, rel=1e-3)
    # without it, the linear taper nominal_speed d / slow_radius, floored at min_speed
    taper, cfg0 = _vf_system()
    assert taper.approach_speed(cfg0.slow_radius) == pytest.approx(cfg0.nominal_speed)
    assert taper.approach_speed(0.5 * cfg0.slow_radius) == pytest.approx(0.5 * cfg0.nominal_speed)
    assert taper.approach_speed(0.01) == cfg0.min_speed


def test_arrival_stops_the_command():
    system, _ = _vf_system()
    out = _eval_vf(system, GOAL + [0.01, 0.0], yaw=0.0, t=2.0)
    assert out["status"][1] == 1.0
    np.testing.assert_array_equal(out["command"], np.zeros(3))


def _estimate_system(valid_times=None, valid_values=None, pose=(1.3, 1.9, 0.0), yaw=0.0):
    """A PlannerVectorField reading the ``pose_estimate`` input (localization="estimate"),
    com_state left unconnected, with a ``pose_valid`` schedule (ZOH) if given."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    b = DiagramBuilder()
    vf = b.AddSystem(PlannerVectorField([grid()], [GOAL], PlannerConfig(), seed=7,
                                        localization="estimate"))
    est = b.AddSystem(ConstantVectorSource(list(pose)))
    y = b.AddSystem(ConstantVectorSource([yaw, 0.0, 0.0]))
    b.Connect(est.get_output_port(), vf.GetInputPort("pose_estimate"))
    b.Connect(y.get_output_port(), vf.GetInputPort("trunk_yaw"))
    if valid_times is not None:
        v = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            valid_times, np.array([valid_values], float))))
        b.Connect(v.get_output_port(), vf.GetInputPort("pose_valid"))
    from vbdrake.values import log_output

    logs = {n: log_output(vf.GetOutputPort(n), b, 0.1, n) for n in ("vector_field", "command")}
    return b.Build(), vf, logs


def test_estimate_localization_reads_the_pose_input():
    """localization="estimate": the field at the estimated position, expressed through the
    estimate's yaw error against the trunk yaw (as the synthetic noise is); com_state unused."""
    from pydrake.systems.analysis import Simulator

    q = np.array([1.3, 1.9])
    s = grid().lookup(*q)
    yaw, yaw_err = s.theta0, 0.1
    diagram, vf, _ = _estimate_system(pose=(*q, yaw + yaw_err), yaw=yaw)
    sim = Simulator(diagram)
    sim.Initialize()
    ctx = vf.GetMyContextFromRoot(sim.get_context())
    expected = vf.evaluate(q, 0, False, yaw_err, 0, yaw, False)
    np.testing.assert_allclose(vf.GetOutputPort("vector_field").Eval(ctx).as_vector(),
                               expected.as_vector(), atol=1e-12)
    assert expected.theta0 == pytest.approx(s.theta0 - yaw_err)
    np.testing.assert_allclose(vf.GetOutputPort("localization").Eval(ctx), [*q, yaw + yaw_err],
                               atol=1e-12)
    # the same field as the default localization's at the true CoM, without the yaw error
    out = _eval_vf(_vf_system()[0], q, yaw=yaw)
    diagram, vf, _ = _estimate_system(pose=(*q, yaw), yaw=yaw)
    sim = Simulator(diagram)
    sim.Initialize()
    ctx = vf.GetMyContextFromRoot(sim.get_context())
    np.testing.assert_array_equal(vf.GetOutputPort("vector_field").Eval(ctx).as_vector(),
                                  out["vector_field"].as_vector())
    with pytest.raises(ValueError, match="localization"):
        PlannerVectorField([grid()], [GOAL], PlannerConfig(), localization="odometry")


def test_estimate_not_valid_slows_the_robot_to_a_stop_and_holds():
    """pose_valid 0 from 2 s to 5 s: the speed ramps down at max_acceleration to zero, the
    command is zero, the rest of the field held; valid again, it walks again."""
    from pydrake.systems.analysis import Simulator

    q = np.array([1.3, 1.9])
    yaw = grid().lookup(*q).theta0
    diagram, vf, logs = _estimate_system([0.0, 2.0, 5.0, 20.0], [1.0, 0.0, 1.0, 1.0],
                                         pose=(*q, yaw), yaw=yaw)
    context = diagram.CreateDefaultContext()
    Simulator(diagram, context).AdvanceTo(8.0)
    t = np.round(logs["vector_field"].FindLog(context).sample_times(), 6)
    field = logs["vector_field"].FindLog(context).data()
    command = logs["command"].FindLog(context).data()
    speed = field[6]
    before, lost = speed[(t > 1.0) & (t <= 2.0)], speed[(t > 2.0) & (t <= 5.0)]
    back = speed[t > 6.5]
    assert np.all(before == pytest.approx(0.2))
    cap = PlannerConfig().max_acceleration * 0.1
    assert np.all(np.diff(np.r_[before[-1], lost]) >= -cap - 1e-12)
    assert lost[-1] == 0.0 and np.all(command[:, (t > 3.5) & (t <= 5.0)] == 0.0)
    held = field[:, (t > 3.5) & (t <= 5.0)]
    np.testing.assert_array_equal(held[:6], np.repeat(held[:6, :1], held.shape[1], axis=1))
    assert np.all(back == pytest.approx(0.2))


# ---------------------------------------------------------------------------------------------
# The global planner (Hayet et al. 2012)
# ---------------------------------------------------------------------------------------------
def test_shadows_are_the_points_whose_line_of_sight_crosses_an_obstacle():
    obstacles = disks([Obstacle([1.0, 1.0], 0.3)])
    rng = np.random.default_rng(4)
    pts = rng.uniform(-3, 3, size=(4000, 2))
    sh = in_shadow(pts, LANDMARK, obstacles)
    # independent check: sample the line of sight densely
    s = np.linspace(0, 1, 400)
    dense = np.array([np.any(np.hypot(*((p[None, :] * s[:, None]) - [1.0, 1.0]).T) < 0.3)
                      for p in pts])
    assert np.mean(sh != dense) < 0.005
    d = segment_disk_distance(np.array([[2.0, 2.0]]), np.array([[0.0, 0.0]]), np.array([1.0, 1.0]))
    assert d[0] == pytest.approx(0.0, abs=1e-12)


def test_global_planner_sub_paths_are_admissible_optimal_primitives():
    sc = load_scenario("planner-obstacles")
    plan = make_plan(sc)
    cfg = sc.planner
    obs = disks(sc.scene.obstacles)
    assert len(plan.subgoals) >= 2
    np.testing.assert_allclose(plan.subgoals[-1], GOAL)
    np.testing.assert_allclose(plan.segments[0].p, START)
    for a, b in zip(plan.segments[:-1], plan.segments[1:]):
        np.testing.assert_allclose(a.q, b.p)  # consecutive
    # the direct optimal path is blocked ...
    full, _, _ = trace_optimal_path(START, GOAL, LANDMARK, cfg.phi_plan)
    assert np.any(in_obstacle(full, obs, cfg.obstacle_margin))
    # ... every sub-path is clear of the inflated obstacles and of the shadows, and is the
    # synthesis' shortest path between its ends
    for sgm in plan.segments:
        assert not np.any(in_obstacle(sgm.path, obs, cfg.obstacle_margin))
        assert not np.any(in_shadow(sgm.path, LANDMARK, obs, cfg.shadow_margin))
        opt = shortest_path(sgm.p, sgm.q, LANDMARK, cfg.phi_plan).length
        # (traced by Euler steps of 4 cm: first order, a few % long on the curved pieces)
        assert opt <= sgm.length * (1 + 1e-9) and sgm.length == pytest.approx(opt, rel=0.05)


def test_global_planner_says_when_there_is_no_path():
    """The goal in a cage of obstacles whose only gap (towards the landmark) lets the line of
    sight through but is narrower than the robot's margins."""
    cage = [Obstacle([-3.0 + math.cos(a), math.sin(a)], 0.3)
            for a in np.radians(np.arange(30, 331, 30))]
    with pytest.raises(ValueError, match="no admissible path"):
        plan_subgoals(START, GOAL, LANDMARK, 0.45, disks(cage), lo=[-7, -4.5], hi=[3, 4.5])
    with pytest.raises(ValueError, match="inside an obstacle"):
        plan_subgoals(START, GOAL, LANDMARK, 0.45, disks([Obstacle([-3.0, 0.1], 0.2)]),
                      lo=[-7, -4.5], hi=[3, 4.5])


# ---------------------------------------------------------------------------------------------
# Metrics, config and CLI
# ---------------------------------------------------------------------------------------------
def test_in_place_rotation_count():
    """Landings after which the stance (mid-point, mean yaw) turned > 0.2 rad, moved < 5 cm."""
    from vbdrake.locomotion.gait import Footstep

    def foot(side, center, yaw, t):
        off = np.array([-math.sin(yaw), math.cos(yaw)]) * (0.1 if side == "left" else -0.1)
        return Footstep(side, center[0] + off[0], center[1] + off[1], yaw, t)

    placed = [foot("left", (0, 0), 0.0, 0.0), foot("right", (0, 0), 0.0, 0.0)]
    # walking: 0.16 m per landing, no turn
    placed += [foot("left", (0.16, 0), 0.0, 1.0), foot("right", (0.16, 0), 0.0, 2.0)]
    # turning in place about (0.16, 0): the stance turns 0.25, 0.5, then 0.1 rad
    placed += [foot("left", (0.16, 0), 0.5, 3.0), foot("right", (0.16, 0), 1.0, 4.0),
               foot("left", (0.16, 0), 0.7, 5.0)]
    _, mids, yaws = stance_sequence(placed)
    assert len(mids) == len(placed) - 1
    np.testing.assert_allclose(np.diff(yaws)[-3:], [0.25, 0.5, 0.1], atol=1e-9)
    assert count_in_place_rotations(placed) == 2
    # the same turns while walking 0.16 m per landing are not in place
    walking = [foot(f.side, (0.16 * i, 0), f.yaw, f.t_land) for i, f in enumerate(placed)]
    assert count_in_place_rotations(walking) == 0


@pytest.mark.parametrize("override, word", [
    ("planner.phi_max=1.7", "phi_max"), ("planner.goal=[0,0]", "coincides"),
    ("planner.noise_position_std=-1", "noise_position_std"),
    ("planner.obstacles=[{center: [1, 1], radius: -1}]", "obstacles"),
    # the optimal path for phi 0.30 passes 0.127 m from the landmark (a point the robot
    # would walk onto), inside the 0.2 m clearance
    ("planner.phi_max=0.35", "landmark_clearance"),
])
def test_bad_planner_config_is_a_clear_error(override, word):
    """Refused where it enters: at load (the scenario's validation) or, for what only the
    plan can judge (the path's clearance), when the plan is made."""
    with pytest.raises(ValueError, match=word):
        make_plan(load_scenario("planner-field", [override]))


def test_cli_field_writes_the_npz_and_the_figure(tmp_path):
    out = tmp_path / "f"
    r = subprocess.run([sys.executable, "-m", "vbdrake.cli", "field", "--goal", "-3,0",
                        "--landmark", "0,0", "--phi", "0.5", "--extent", "4", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    d = np.load(out / "field.npz")
    nx, ny = d["x"].shape[0], d["y"].shape[0]
    for k in ("motion_dir", "heading", "region", "length"):
        assert d[k].shape == (ny, nx), k
    assert float(d["phi"]) == 0.5
    np.testing.assert_array_equal(d["goal"], GOAL)
    X, Y = np.meshgrid(d["x"], d["y"])
    syn = synthesis_at(X, Y, GOAL, LANDMARK, 0.5)
    np.testing.assert_allclose(d["length"], syn["length"])
    np.testing.assert_array_equal(d["region"], syn["region"])
    assert (out / "field.png").stat().st_size > 20000
    bad = subprocess.run([sys.executable, "-m", "vbdrake.cli", "field", "--goal", "-3,0",
                          "--landmark", "0,0", "--phi", "2"], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2 and "phi" in bad.stderr


# ---------------------------------------------------------------------------------------------
# The scenarios, through the Drake diagram and the files they write
# ---------------------------------------------------------------------------------------------
def _run(tmp_path_factory, name, overrides=(), meshcat=None):
    d = tmp_path_factory.mktemp(name)
    run_scenario(load_scenario(name, list(overrides)), d, meshcat=meshcat, progress=False)
    return (json.loads((d / "metrics.json").read_text()), read_trajectory(d / "trajectory.csv"),
            read_footsteps(d / "footsteps.csv"), d)


@pytest.fixture(scope="module")
def field_run(tmp_path_factory):
    from pydrake.geometry import Meshcat

    return _run(tmp_path_factory, "planner-field", meshcat=Meshcat())


@pytest.fixture(scope="module")
def obstacles_run(tmp_path_factory):
    return _run(tmp_path_factory, "planner-obstacles", ["duration=60"])


def _bearing_from_columns(traj, landmark=LANDMARK):
    los = np.arctan2(landmark[1] - traj["com_y"], landmark[0] - traj["com_x"])
    return wrap_angle(los - traj["yaw"])


def test_planner_field_reaches_the_goal_keeping_the_landmark_in_view(field_run):
    m, traj, steps, d = field_run
    assert not m["fell"] and m["qp_failures"] == 0
    assert m["reference_velocity"] is None  # the planner's command drives the generator
    assert m["final_position_error_m"] <= 0.10 and m["reached_goal"]
    err = np.hypot(traj["com_x"][-1] - GOAL[0], traj["com_y"][-1] - GOAL[1])
    assert err == pytest.approx(m["final_position_error_m"], abs=1e-6)
    bearing = _bearing_from_columns(traj)
    np.testing.assert_allclose(traj["bearing"], bearing, atol=1e-6)
    assert np.max(np.abs(bearing)) <= m["phi_max_rad"] == PHI
    assert m["max_abs_bearing_rad"] == pytest.approx(np.max(np.abs(bearing)), abs=1e-6)
    # the reference the generator received is the planner's command (robot frame)
    np.testing.assert_allclose(traj["ref_vx"], traj["speed_sign"] * traj["field_speed"],
                               atol=1e-6)
    assert traj["ref_vx"][-1] == 0.0 and m["arrival_time_s"] < m["sim_time_s"]
    for f in ("planner_xy.png", "planner_goal_zoom.png", "planner_velocities.png",
              "planner_bearing.png", "walk_xy.png", "replay.html", "diagram.dot"):
        assert (d / f).stat().st_size > 1000, f
    assert "planner_vector_field" in (d / "diagram.dot").read_text()


def test_planner_field_gait_averaged_com_path_is_within_ten_percent_of_the_optimal_length(field_run):
    m, traj, _, _ = field_run
    assert m["optimal_length_m"] == pytest.approx(shortest_path(START, GOAL, LANDMARK, PHI).length)
    # path_length_m: the CoM path averaged over one gait cycle (the sway averages out). The
    # raw 5 ms path is not within 10 %: a straight walk of the same length with this gait
    # already has a raw CoM path 17 % longer than its chord (benchmarks/bench_planner.py
    # --path), and no controller with this gait can walk a straight line at 0.2 m/s with
    # less than 9.8 % (test_sway.py), so no planner can bring it there.
    assert m["path_length_m"] <= 1.10 * m["optimal_length_m"]
    xy = np.column_stack([traj["com_x"], traj["com_y"]])
    assert m["com_path_length_raw_m"] == pytest.approx(
        float(np.sum(np.hypot(*np.diff(xy, axis=0).T))), rel=1e-6)


def test_no_com_motion_on_planner_field_footsteps_is_within_ten_percent(field_run):
    # the shortest CoM path that keeps the ZMP in the supports of the footsteps the run
    # placed (sway.minimum_com_path_on_footsteps), whatever the controller: the raw target
    # of 1.10 x the optimal length is out of reach for this footstep plan, and the MPC's own
    # CoM, which keeps its ZMP in the same supports, is not shorter than it
    from vbdrake.locomotion.sway import minimum_com_path_on_footsteps

    m, _, steps, _ = field_run
    fs = np.column_stack([steps["x"], steps["y"], steps["yaw"], steps["t_land"], steps["t_lift"]])
    t_end = float(np.nanmax(fs[:, 3])) + 2.0
    least, _ = minimum_com_path_on_footsteps(WalkingParameters(), fs, START, t_end)
    assert least > 1.10 * m["optimal_length_m"]
    assert m["com_path_length_raw_m"] >= least


def test_planner_obstacles_reaches_the_goal_without_entering_an_obstacle(obstacles_run):
    m, traj, steps, _ = obstacles_run
    assert not m["fell"] and m["reached_goal"]
    sc = load_scenario("planner-obstacles")
    foot = sc.walking.foot
    soles = [sole_polygon(x, y, yaw, foot) for x, y, yaw in zip(steps["x"], steps["y"],
                                                                steps["yaw"])]
    com = np.column_stack([traj["com_x"], traj["com_y"]])
    for o in sc.scene.obstacles:
        c = np.asarray(o.center)
        assert np.min(np.hypot(*(com - c).T)) > o.radius
        for poly in soles:  # every sole corner and edge outside the disk
            nxt = np.roll(poly, -1, axis=0)
            assert np.min(segment_disk_distance(poly, nxt, c)) > o.radius
    assert np.max(np.abs(_bearing_from_columns(traj))) <= PHI
    assert len(m["subgoals"]) >= 2


def _rotations(tmp_path_factory, name, seed, duration):
    """The metrics of one seeded run (no plots)."""
    d = tmp_path_factory.mktemp(f"{name}-{seed}")
    sc = load_scenario(name, [f"duration={duration}", f"seed={seed}"])
    return run_scenario(sc, d, progress=False, plots=False)


def test_holonomic_correction_turns_in_place_less_than_noise_on_the_same_seeds(tmp_path_factory):
    """Two seeds, 45 s each (the comparison over 20 seeds of 90 s is the slow test below and
    ``benchmarks/bench_planner.py --rotations 20``)."""
    noise, holo = [], []
    for seed in (1, 2):
        mn = _rotations(tmp_path_factory, "planner-noise", seed, 45.0)
        mh = _rotations(tmp_path_factory, "planner-holonomic", seed, 45.0)
        for m in (mn, mh):
            assert not m["fell"]
            assert m["max_abs_bearing_rad"] <= PHI
        noise.append(mn["in_place_rotations"])
        holo.append(mh["in_place_rotations"])
        assert mh["time_lateral_s"] > 0 and mn["time_lateral_s"] == 0
    print(f"in-place rotations, seeds 1-2, 45 s: noise {noise}, holonomic {holo}")
    assert sum(holo) < sum(noise)


@pytest.mark.slow
def test_holonomic_correction_over_twenty_seeds(tmp_path_factory):
    noise, holo = [], []
    for seed in range(1, 21):
        noise.append(_rotations(tmp_path_factory, "planner-noise", seed, 90.0)["in_place_rotations"])
        holo.append(_rotations(tmp_path_factory, "planner-holonomic", seed, 90.0)["in_place_rotations"])
    print(f"in-place rotations over seeds 1-20, 90 s: noise {noise} (sum {sum(noise)}), "
          f"holonomic {holo} (sum {sum(holo)})")
    assert sum(holo) < sum(noise)


def test_planner_walks_the_humanoid_with_the_landmark_in_view(tmp_path):
    """The planner task composes with the humanoid robot (one build: the humanoid station,
    the generator with the vector-field piece): 4 s of planner-humanoid, the robot walking
    towards the goal with the landmark inside phi_max."""
    m = run_scenario(load_scenario("planner-humanoid", ["duration=4"]), tmp_path / "ph",
                     progress=False, plots=False)
    assert m["status"] == "ok" and not m["fell"] and m["wbc_failures"] == 0
    assert m["max_abs_bearing_rad"] < m["phi_max_rad"]
    start = np.array(START)
    assert np.hypot(*(np.array(m["final_com"]) - GOAL)) < np.hypot(*(start - GOAL)) - 0.2


@pytest.mark.slow
def test_planner_humanoid_reaches_the_goal_with_the_landmark_in_view(tmp_path):
    m = run_scenario(load_scenario("planner-humanoid"), tmp_path / "ph", progress=False,
                     plots=False)
    assert m["status"] == "ok" and not m["fell"]
    assert m["final_position_error_m"] <= 0.10
    assert m["max_abs_bearing_rad"] < m["phi_max_rad"]
