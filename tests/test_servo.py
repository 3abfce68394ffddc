"""Visual servoing math (thesis ch. 4) against exact projections and finite differences."""

import numpy as np
import pytest

from vbdrake.locomotion.support import signed_distance_to_polygon
from vbdrake.parameters import CameraParameters, WalkingParameters
from vbdrake.servo.model import (
    back_project,
    camera_pose,
    feature_prediction_map,
    ibvs_planar_velocity,
    image_bounds,
    interaction_matrix,
    planar_twist_map,
    project,
)

CAM = CameraParameters()
H = WalkingParameters().com_height
CORNERS = np.array([[4.0, 0.35, 0.15], [4.0, 0.65, 0.15], [4.0, 0.65, 0.45], [4.0, 0.35, 0.45]])


def test_camera_looks_forward_and_down():
    R, p = camera_pose((0.0, 0.0), 0.0, CAM, H)
    z = R[:, 2]  # optical axis in world
    assert z[0] > 0 and z[2] < 0
    assert np.degrees(np.arcsin(-z[2])) == pytest.approx(32.0, abs=1e-9)
    assert p[2] == pytest.approx(H + CAM.mount_z)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_projection_round_trip_and_image_convention():
    R, p = camera_pose((0.3, -0.2), 0.2, CAM, H)
    s, Z = project(CORNERS, R, p)
    np.testing.assert_allclose(back_project(s, Z, R, p), CORNERS, atol=1e-12)
    # A point to the robot's left appears left in the image (x < 0), a higher one higher (y smaller).
    R0, p0 = camera_pose((0.0, 0.0), 0.0, CAM, H)
    s0, _ = project(CORNERS, R0, p0)
    assert s0[1, 0] < s0[0, 0]  # corner 1 is further left (larger world y)
    assert s0[2, 1] < s0[1, 1]  # corner 2 is higher
    # The target is in view from the start and from the goal of vs-coupled.
    x0, x1, y0, y1 = image_bounds(CAM)
    for pose in [((0.0, 0.0), 0.0), ((2.0, 1.0), 0.0)]:
        s, Z = project(CORNERS, *camera_pose(*pose, CAM, H))
        assert np.all(Z > 0)
        assert np.all((s[:, 0] > x0) & (s[:, 0] < x1) & (s[:, 1] > y0) & (s[:, 1] < y1))


def test_interaction_matrix_predicts_feature_velocity():
    """s_dot = L G v for the planar twist v, against finite differences of the projection."""
    s, Z = project(CORNERS, *camera_pose((0.0, 0.0), 0.0, CAM, H))
    rng = np.random.default_rng(0)
    for _ in range(5):
        v = rng.normal(size=3) * [0.2, 0.1, 0.3]
        dt = 1e-6
        s2, _ = project(CORNERS, *camera_pose(v[:2] * dt, v[2] * dt, CAM, H))
        fd = (s2 - s).reshape(-1) / dt
        np.testing.assert_allclose(interaction_matrix(s, Z) @ planar_twist_map(CAM) @ v, fd,
                                   atol=1e-6)


def test_linearized_projection_exact_at_the_point_and_degrading_with_displacement():
    """The prediction of eq. 4.14 equals the exact projection at the linearization point and
    its error grows with the displacement (the thesis's Fig. 4.6), quadratically for small ones."""
    s, Z = project(CORNERS, *camera_pose((0.0, 0.0), 0.0, CAM, H))
    A, B, C = feature_prediction_map(s, Z, (0.0, 0.0), 0.0, np.zeros(4), CAM, H)
    np.testing.assert_allclose(C[:, 0], s.reshape(-1), atol=1e-14)
    errs = []
    for d in (0.02, 0.04, 0.08, 0.16, 0.32, 0.64):
        exact, _ = project(CORNERS, *camera_pose((d, 0.5 * d), 0.0, CAM, H))
        lin = A[:, 0] * d + B[:, 0] * 0.5 * d + C[:, 0]
        errs.append(np.max(np.abs(lin - exact.reshape(-1))))
    errs = np.array(errs)
    assert np.all(np.diff(errs) > 0)
    ratios = errs[1:4] / errs[:3]
    assert np.all((ratios > 3.5) & (ratios < 4.5))  # doubling d quadruples the error


def test_linearized_prediction_follows_the_yaw_of_the_horizon():
    """With the yaw of each sample known (the orientation QP), the rotation enters exactly:
    only the projection is linearized, so a pure rotation's error is that of the projection."""
    s, Z = project(CORNERS, *camera_pose((0.0, 0.0), 0.0, CAM, H))
    yaws = np.array([0.0, 0.01, 0.02])
    A, B, C = feature_prediction_map(s, Z, (0.0, 0.0), 0.0, yaws, CAM, H)
    for j, th in enumerate(yaws):
        exact, _ = project(CORNERS, *camera_pose((0.0, 0.0), th, CAM, H))
        assert np.max(np.abs(C[:, j] - exact.reshape(-1))) < 5e-4


def test_ibvs_velocity_decreases_the_error():
    s_star, _ = project(CORNERS, *camera_pose((2.0, 1.0), 0.0, CAM, H))
    pose, yaw = np.zeros(2), 0.0
    errs = []
    for _ in range(400):
        s, Z = project(CORNERS, *camera_pose(pose, yaw, CAM, H))
        errs.append(np.linalg.norm(s - s_star))
        v = ibvs_planar_velocity(s, Z, s_star, CAM, gain=0.5)
        c, sn = np.cos(yaw), np.sin(yaw)
        pose = pose + 0.05 * np.array([c * v[0] - sn * v[1], sn * v[0] + c * v[1]])
        yaw += 0.05 * v[2]
    # The classical exponential decay, e(t) ~ e(0) exp(-lambda t): lambda 0.5, dt 0.05.
    late = np.array(errs[200:])
    rate = np.log(late[1:] / late[:-1]) / 0.05
    np.testing.assert_allclose(rate, -0.5, rtol=0.02)
    np.testing.assert_allclose(pose, [2.0, 1.0], atol=1e-3)
    assert abs(yaw) < 1e-3


def test_mean_velocity_limit_bounds_the_displacement_over_each_window():
    """MeanVelocityLimit's rows are (c(j + w) - c(j)) . axis of the trunk, c(0) the CoM now:
    checked against the CoM integrated jerk by jerk, and a plan is inside iff its mean speed
    over every window is within the bound."""
    from vbdrake.locomotion.cart_table import integrate_jerk, prediction_matrices
    from vbdrake.locomotion.constraints import MeanVelocityLimit
    from vbdrake.locomotion.problem import HorizonProblem

    p = WalkingParameters()
    N, m, T = p.horizon, 2, p.sampling_period
    pm = prediction_matrices(T, N, p.com_height, p.gravity)
    rng = np.random.default_rng(3)
    cx, cy = np.array([0.3, 0.25, 0.1]), np.array([-0.1, 0.05, -0.2])
    yaw = np.linspace(0.1, 0.4, N)
    pb = HorizonProblem(p, pm, 0.0, cx, cy, None, {}, np.zeros(3), yaw, np.zeros(m), m=m)
    lim = MeanVelocityLimit(0.3, 0.2, 8, 16)
    A, lo, hi = lim.matrices(pb)
    x = np.zeros(pb.n)
    x[pb.jx], x[pb.jy] = rng.normal(size=N), rng.normal(size=N)
    X, Y = [cx[0]], [cy[0]]
    sx, sy = cx.copy(), cy.copy()
    for j in range(N):
        sx, sy = integrate_jerk(sx, x[pb.jx][j], T), integrate_jerk(sy, x[pb.jy][j], T)
        X.append(sx[0]); Y.append(sy[0])
    X, Y = np.array(X), np.array(Y)
    expect = []
    for w, (a, b) in ((8, (np.cos, np.sin)), (16, (lambda t: -np.sin(t), np.cos))):
        j0 = np.arange(N - w + 1)
        th = yaw[j0 + w - 1]
        expect += list(a(th) * (X[j0 + w] - X[j0]) + b(th) * (Y[j0 + w] - Y[j0]))
    r = 0.5 * (lo + hi)  # the bounds are -lim - r and lim - r
    np.testing.assert_allclose(A @ x - r, expect, atol=1e-12)
    half = 0.5 * (hi - lo)
    np.testing.assert_allclose(half[:N - 7], 0.3 * 8 * T)
    np.testing.assert_allclose(half[N - 7:], 0.2 * 16 * T)


def test_rotated_features_are_those_of_the_rotated_camera():
    """rotate_features: the features a camera turned about its optical centre sees (exact)."""
    from vbdrake.geometry import rot_z
    from vbdrake.servo.model import rotate_features

    R_A, p = camera_pose((0.2, -0.1), 0.05, CAM, H)
    # B: the same centre, pitched 3 deg more and rolled 2 deg.
    c, s = np.cos(np.radians(3.0)), np.sin(np.radians(3.0))
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    R_B = R_A @ Rx @ rot_z(np.radians(2.0))
    sA, ZA = project(CORNERS, R_A, p)
    sB, ZB = project(CORNERS, R_B, p)
    s2, Z2 = rotate_features(sA, ZA, R_B.T @ R_A)
    np.testing.assert_allclose(s2, sB, atol=1e-12)
    np.testing.assert_allclose(Z2, ZB, atol=1e-12)


def test_ibvs_with_the_desired_interaction_matrix_converges_and_is_well_conditioned():
    """L_e^ = L(s*, Z*) (Dune et al.'s decoupled scheme here): the planar IBVS still converges
    from 2 m away, and L G at the goal is ten times better conditioned than at the start, where
    lateral motion and yaw are nearly indistinguishable."""
    from vbdrake.servo.model import interaction_estimate

    s_star, Z_star = project(CORNERS, *camera_pose((2.0, 0.5), 0.0, CAM, H))
    pose, yaw = np.zeros(2), 0.0
    s0, Z0 = project(CORNERS, *camera_pose(pose, yaw, CAM, H))
    sv0 = np.linalg.svd(interaction_estimate("current", s0, Z0, s_star, Z_star, CAM),
                        compute_uv=False)
    sv1 = np.linalg.svd(interaction_estimate("desired", s0, Z0, s_star, Z_star, CAM),
                        compute_uv=False)
    assert sv1[-1] > 3.0 * sv0[-1]
    LG = interaction_estimate("desired", s0, Z0, s_star, Z_star, CAM)
    for _ in range(600):
        s, Z = project(CORNERS, *camera_pose(pose, yaw, CAM, H))
        v = ibvs_planar_velocity(s, Z, s_star, CAM, gain=1.0, LG=LG)
        c, sn = np.cos(yaw), np.sin(yaw)
        pose = pose + 0.05 * np.array([c * v[0] - sn * v[1], sn * v[0] + c * v[1]])
        yaw += 0.05 * v[2]
    np.testing.assert_allclose(pose, [2.0, 0.5], atol=1e-3)
    assert abs(yaw) < 1e-3
    with pytest.raises(ValueError, match="current, desired or mean"):
        interaction_estimate("other", s0, Z0, s_star, Z_star, CAM)


def test_convergence_is_when_the_error_comes_below_to_stay():
    """steps_to_converge counts the landings until the error is below the threshold for good;
    a dip below that does not last counts only as first_below; ending above is not converged."""
    from vbdrake.servo.experiment import convergence

    t = np.arange(0.0, 10.0, 0.5)
    err = np.array([0.5, 0.4, 0.3, 0.1, 0.01, 0.05, 0.03, 0.015, 0.01, 0.01] + [0.005] * 10)
    vis = np.ones_like(t, bool)
    vis[9] = False  # a lost frame does not interrupt the stretch
    landings = [1.5, 2.3, 3.1, 3.9, 4.7]
    c = convergence(t, err, vis, 0.02, landings)
    assert c["converged"] and c["converged_at_s"] == 3.5
    assert c["steps_to_converge"] == 3 and c["first_below_s"] == 2.0
    assert c["steps_to_first_below"] == 1 and c["steps_to_stop"] == 5
    err2 = err.copy()
    err2[-1] = 0.03
    c2 = convergence(t, err2, vis, 0.02, landings)
    assert not c2["converged"] and c2["steps_to_converge"] is None


def test_tightened_zmp_constraint_is_the_support_polygon_shrunk_after_the_first_sample():
    """TightenedZmpSupportConstraint: a plan's ZMP at sample 1 satisfies it iff it is inside the
    margin-shrunk support polygon (as ZmpSupportConstraint), at later samples iff it is inside
    the polygon shrunk by delta more: the hull of both soles while standing, the stance foot,
    then the variable footstep (checked against the polygons built independently, over a
    standing start with a lift-off and a landing in the horizon); relaxed, it is the plain one."""
    import dataclasses as dc

    from scipy.spatial import ConvexHull

    from vbdrake.geometry import place
    from vbdrake.locomotion.cart_table import prediction_matrices
    from vbdrake.locomotion.constraints import TightenedZmpSupportConstraint, ZmpSupportConstraint
    from vbdrake.locomotion.gait import initial_state
    from vbdrake.locomotion.problem import HorizonProblem, inner_sole

    p = WalkingParameters()
    N, m, delta = p.horizon, 2, 0.012
    pm = prediction_matrices(p.sampling_period, N, p.com_height, p.gravity)
    st = initial_state(p)
    st.schedule.update(0.0, False, "right")  # lift-off at 0.8 s
    sched = st.schedule.horizon(0.0, m)
    assert {-1, 0, 1} <= set(sched.support_index)
    cx, cy = np.array([0.01, 0.05, 0.2]), np.array([-0.02, -0.1, 0.3])
    pb = HorizonProblem(p, pm, 0.0, cx, cy, sched, st.feet, np.zeros(3), np.zeros(N),
                        np.array([0.05, 0.05]), m=m)
    pb.prepare()
    tight = TightenedZmpSupportConstraint(delta)
    A, lo, hi = tight.matrices(pb)
    assert np.all(np.isneginf(lo))
    rng = np.random.default_rng(7)

    def polygon(i, F, margin):
        q = dc.replace(p, zmp_margin_x=p.zmp_margin_x + margin,
                       zmp_margin_y=p.zmp_margin_y + margin)
        s = sched.support_index[i]
        if s < 0:
            pts = np.vstack([place(inner_sole(q), st.feet[k]) for k in ("left", "right")])
            return pts[ConvexHull(pts).vertices]
        pose = st.feet[sched.support0] if s == 0 else (*F[s - 1], 0.05)
        return place(inner_sole(q), pose)

    agree = 0
    for _ in range(300):
        x = np.zeros(pb.n)
        x[pb.jx], x[pb.jy] = rng.normal(0, 2.0, N), rng.normal(0, 2.0, N)
        x[pb.fx], x[pb.fy] = rng.normal(0.1, 0.02, m), rng.normal(0.1, 0.02, m)
        F = np.column_stack([x[pb.fx], x[pb.fy]])
        zx = pm.Uz @ x[pb.jx] + pm.Sz @ cx
        zy = pm.Uz @ x[pb.jy] + pm.Sz @ cy
        inside = np.array([signed_distance_to_polygon((zx[i], zy[i]),
                                                      polygon(i, F, 0.0 if i == 0 else delta))
                           for i in range(N)])
        ok_rows = A @ x <= hi + 1e-12
        # Rows of each sample: the sample of a row is its last jerk coefficient.
        J = np.abs(A[:, pb.jx]) + np.abs(A[:, pb.jy])
        sample = N - 1 - np.argmax(J[:, ::-1] > 1e-12, axis=1)
        for i in range(N):
            if abs(inside[i]) < 1e-9:
                continue
            assert np.all(ok_rows[sample == i]) == (inside[i] > 0), i
            agree += 1
    assert agree > 1000
    pb.flags = {"relaxed": True}  # the MPC's second pass of an infeasible tick
    A2, _, hi2 = tight.matrices(pb)
    A0, _, hi0 = ZmpSupportConstraint().matrices(pb)
    np.testing.assert_array_equal(A2, A0)
    np.testing.assert_array_equal(hi2, hi0)


def test_stop_terms_see_the_final_stance():
    """Stopping, the visual term's error is that of the camera over the middle of the last two
    footsteps at the samples after the last landing (and only there, as a terminal cost), and
    the rest term is the CoM's velocity at those samples."""
    from vbdrake.locomotion.cart_table import prediction_matrices
    from vbdrake.locomotion.gait import initial_state
    from vbdrake.locomotion.problem import HorizonProblem
    from vbdrake.servo.model import FinalStanceRestTerm, VisualFeatureTerm, final_stance_samples

    p = WalkingParameters()
    N, m = p.horizon, 2
    pm = prediction_matrices(p.sampling_period, N, p.com_height, p.gravity)
    st = initial_state(p)
    st.schedule.update(0.0, False, "right")  # lift-off at 0.8 s
    st.schedule.update(0.9, True)  # stop: the step in progress (lands 1.5 s) and one more
    sched = st.schedule.horizon(0.9, m)
    assert [round(f.t_land, 6) for f in sched.landings] == [1.5, 2.3]
    cx, cy = np.array([0.05, 0.1, 0.2]), np.array([-0.06, 0.05, 0.3])
    yaws = np.full(N, 0.02)
    pb = HorizonProblem(p, pm, 0.9, cx, cy, sched, st.feet, np.zeros(3), yaws,
                        np.array([0.02, 0.02]), m=m)
    pb.prepare()
    q, Mx, rx, My, ry = final_stance_samples(pb)
    np.testing.assert_array_equal(q, [i for i, t in enumerate(sched.times) if t > 2.3 + 1e-9])
    R, pc = camera_pose((0.0, 0.0), 0.0, CAM, H)
    s, Z = project(CORNERS, R, pc)
    pb.extras = {"features": {"s": s, "Z": Z, "com": np.zeros(2), "yaw": 0.0, "visible": True}}
    s_star = s.reshape(-1) + 0.01
    term = VisualFeatureTerm(0.3, CAM, s_star)
    term.stop_gain = 4.0
    rest = FinalStanceRestTerm(2.0)
    pb.flags = {"stopping": True}
    A, B, C = feature_prediction_map(s, Z, np.zeros(2), 0.0, yaws, CAM, p.com_height)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(0.0, 0.3, pb.n)
        mid = 0.5 * x[pb.fx].sum(), 0.5 * x[pb.fy].sum()
        assert Mx @ x + rx == pytest.approx(mid[0]) and My @ x + ry == pytest.approx(mid[1])
        e = A[:, q] * mid[0] + B[:, q] * mid[1] + C[:, q] - s_star[:, None]
        want = 0.5 * 0.3 * 4.0 * N / len(q) * float(np.sum(e ** 2))
        Q, b, c = term.matrices(pb)
        assert 0.5 * x @ Q @ x + b @ x + c == pytest.approx(want, rel=1e-9)
        vx = pm.Uv @ x[pb.jx] + pm.Sv @ cx
        vy = pm.Uv @ x[pb.jy] + pm.Sv @ cy
        Q, b, c = rest.matrices(pb)
        assert 0.5 * x @ Q @ x + b @ x + c == pytest.approx(
            0.5 * 2.0 * float(np.sum(vx[q] ** 2 + vy[q] ** 2)), rel=1e-9)
    pb.flags = {"stopping": False}  # not stopping: the whole horizon, no rest term
    Q, b, c = rest.matrices(pb)
    assert not np.any(Q) and c == 0.0
