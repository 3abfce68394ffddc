"""The whole-body controller: the QP against the equations of motion, and the humanoid
scenarios on the real MultibodyPlant (files read back as a user would)."""

import json

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.multibody.tree import JacobianWrtVariable

from vbdrake.control import humanoid_model as hm
from vbdrake.control.experiment import cop_margins
from vbdrake.control.systems import sole_contact_points
from vbdrake.control.wbc import FootContact, WbcReferences, WholeBodyQp
from vbdrake.parameters import FootGeometry
from vbdrake.scenarios import load_scenario, run_scenario
from vbdrake.viz.plots import read_trajectory


@pytest.fixture(scope="module")
def robot():
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.001)
    hm.add_humanoid(plant)
    hm.add_ground(plant)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    hm.set_standing_pose(plant, ctx)
    feet = [FootContact(s, plant.GetFrameByName(hm.SOLE_FRAMES[s]), sole_contact_points(FootGeometry()))
            for s in hm.SIDES]
    qp = WholeBodyQp(plant, feet, plant.GetFrameByName(hm.PELVIS), plant.GetPositions(ctx))
    return plant, ctx, qp


def test_com_jacobian_from_mass_matrix_rows_is_exact(robot):
    """Rows 3:6 of M over the total mass are the CoM Jacobian (REFERENCE.md §5)."""
    plant, ctx, qp = robot
    rng = np.random.default_rng(1)
    q = plant.GetPositions(ctx).copy()
    q[7:] += rng.normal(scale=0.2, size=len(q) - 7)
    plant.SetPositions(ctx, q)
    M = plant.CalcMassMatrix(ctx)
    J = plant.CalcJacobianCenterOfMassTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, plant.world_frame(), plant.world_frame())
    r = slice(qp.base_v + 3, qp.base_v + 6)
    np.testing.assert_allclose(M[r] / qp.mass, J, atol=1e-12)


@pytest.mark.parametrize("stance", [("left", "right"), ("left",)])
def test_qp_solution_satisfies_the_equations_of_motion(robot, stance):
    """M v_dot + C v - tau_g = B u + J_c^T f, stance feet unaccelerated, forces in the cones."""
    plant, ctx, qp = robot
    hm.set_standing_pose(plant, ctx)
    q = plant.GetPositions(ctx)
    v = np.random.default_rng(2).normal(scale=0.05, size=plant.num_velocities())
    com = plant.CalcCenterOfMassPositionInWorld(ctx)
    swing = {}
    if stance == ("left",):
        X = plant.GetFrameByName(hm.RIGHT_SOLE).CalcPoseInWorld(ctx)
        p = X.translation() + [0.0, 0.0, 0.03]
        swing["right"] = (np.r_[p, 0.0], np.zeros(4), np.zeros(4))
    ref = WbcReferences(np.r_[com + [0.01, 0.0, 0.0], np.zeros(6)], np.zeros(3), stance, swing)
    res = qp.solve(q, v, ref)
    assert res.success, res.status
    # Recompute the dynamics with the QP's accelerations recovered from the torques.
    plant.SetPositions(ctx, q)
    plant.SetVelocities(ctx, v)
    M = plant.CalcMassMatrix(ctx)
    h = plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
    Jc = np.vstack([plant.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, f.frame, f.points, plant.world_frame(), plant.world_frame())
        for f in qp.feet])
    gen = qp.B @ res.u + Jc.T @ res.forces.T.reshape(-1)
    vdot = np.linalg.solve(M, gen - h)
    # The stance feet's corners do not accelerate (J v_dot + J_dot v = 0).
    for foot in qp.feet:
        if foot.name in stance:
            Jf = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, foot.frame, foot.points, plant.world_frame(),
                plant.world_frame())
            bias = plant.CalcBiasTranslationalAcceleration(
                ctx, JacobianWrtVariable.kV, foot.frame, foot.points, plant.world_frame(),
                plant.world_frame())
            acc = (Jf @ vdot).reshape(3, -1, order="F") + bias
            # DAQP's equality tolerance, with forces of hundreds of N, leaves ~2e-4 m/s^2
            # (measured): 0.03 mm of drift over half a second.
            assert np.max(np.abs(acc)) < 1e-3
    f = res.forces
    mu = qp.g.friction
    assert np.all(f[2] >= -1e-9)
    assert np.all(np.abs(f[0]) <= mu * f[2] + 1e-9) and np.all(np.abs(f[1]) <= mu * f[2] + 1e-9)
    # Newton for the whole robot: the contact forces make the CoM accelerate,
    # sum f = m (a_com - g), with a_com = J_com v_dot + J_com_dot v.
    Jcom = plant.CalcJacobianCenterOfMassTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, plant.world_frame(), plant.world_frame())
    bcom = plant.CalcBiasCenterOfMassTranslationalAcceleration(
        ctx, JacobianWrtVariable.kV, plant.world_frame(), plant.world_frame())
    a_com = Jcom @ vdot + bcom
    np.testing.assert_allclose(f.sum(axis=1), qp.mass * (a_com - [0.0, 0.0, -9.81]), atol=0.05)
    if stance == ("left",):
        assert np.max(np.abs(f[:, 4:])) < 1e-9  # the swing foot's corners are force-free
    assert np.all(np.abs(res.u) <= plant.GetEffortUpperLimits() + 1e-9)


def test_infeasible_qp_falls_back_and_is_counted(robot):
    plant, ctx, qp = robot
    hm.set_standing_pose(plant, ctx)
    saved, saved_f = qp.tau_max.copy(), qp.g.fz_max
    try:
        # No torque and no contact force: the robot is in free fall, yet its stance feet
        # must not accelerate. (Zero torque alone is feasible: the robot just collapses.)
        qp.tau_max[:] = 0.0
        qp.g.fz_max = 0.0
        before = qp.failures
        res = qp.solve(plant.GetPositions(ctx), np.zeros(plant.num_velocities()),
                       WbcReferences(np.r_[plant.CalcCenterOfMassPositionInWorld(ctx), np.zeros(6)],
                                     np.zeros(3), ("left", "right"), {}))
        assert not res.success
        assert qp.failures == before + 1
        assert np.all(np.isfinite(res.u))
    finally:
        qp.tau_max[:] = saved
        qp.g.fz_max = saved_f


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name in ("humanoid-stand", "humanoid-walk", "humanoid-push"):
        d = tmp_path_factory.mktemp(name)
        run_scenario(load_scenario(name), d, progress=False)
        out[name] = d
    return out


def test_humanoid_stands_through_a_push(runs):
    d = runs["humanoid-stand"]
    m = json.loads((d / "metrics.json").read_text())
    t = read_trajectory(d / "trajectory.csv")
    assert not m["fell"] and m["wbc_failures"] == 0
    assert np.min(t["pelvis_z"]) > 0.5
    assert m["foot_slip_max_m"] < 0.005
    assert m["cop_margin_min_m"] > 0.0
    push = t["push_x"] > 0
    assert np.any(push)
    # The push moved the CoM, and the controller brought it back.
    i = np.nonzero(push)[0]
    assert np.max(np.abs(t["comd_x"][i[0]:i[-1] + 200])) > 0.01
    assert abs(t["com_x"][-1] - t["com_x"][0]) < 0.01


def test_humanoid_walks_three_metres(runs):
    d = runs["humanoid-walk"]
    m = json.loads((d / "metrics.json").read_text())
    t = read_trajectory(d / "trajectory.csv")
    assert not m["fell"]
    i15 = np.searchsorted(t["t"], 15.0)
    assert t["com_x"][i15] - t["com_x"][0] >= 2.8  # of the 3 m command
    assert m["com_tracking_rms_m"] < 0.03
    assert m["wbc_failures"] == 0 and m["qp_failures"] == 0
    # The measured CoP (from the contact forces) inside the measured support polygon at
    # every tick with a foot in contact.
    margins = cop_margins(t, FootGeometry())
    assert np.isfinite(margins).sum() > 0.99 * len(margins)
    assert np.nanmin(margins) > 0.0
    assert m["foot_slip_max_m"] < 0.005
    assert m["torque_ratio_max"] <= 1.0
    assert t["support"][-1] == "double" and m["final_speed_mps"] < 0.02
    # footsteps.csv holds the placements measured on the plant: alternating sides.
    steps = (d / "footsteps.csv").read_text().splitlines()[1:]
    assert len(steps) >= 20


def test_humanoid_recovers_from_a_lateral_push_while_walking(runs):
    d = runs["humanoid-push"]
    m = json.loads((d / "metrics.json").read_text())
    t = read_trajectory(d / "trajectory.csv")
    assert m["push_recovered"] and not m["fell"]
    assert abs(m["velocity_after_push"][0] - 0.2) <= 0.02
    # The push really pushed: the CoM's lateral velocity jumped by about impulse / mass.
    i = np.nonzero(t["push_y"] > 0)[0]
    dv = t["comd_y"][i[-1] + 1] - t["comd_y"][i[0]]
    assert dv > 0.5 * m["pushes"][0]["impulse_Ns"][1] / 58.4
    # The CoP may reach the sole's edge under the push but never leaves it (0.5 mm: the
    # contact spheres' rolling).
    assert np.nanmin(cop_margins(t, FootGeometry())) > -5e-4


def _walk_state(plant, ctx, stance, seed):
    """A standing pose with small random joint offsets and velocities (double support), or
    the standing pose at rest with the swing foot held (single support), and references."""
    hm.set_standing_pose(plant, ctx)
    rng = np.random.default_rng(seed)
    q = plant.GetPositions(ctx).copy()
    single = len(stance) == 1
    s = 0.0 if single else 1.0
    q[7:] += s * rng.normal(scale=0.01, size=len(q) - 7)
    v = s * rng.normal(scale=0.02, size=plant.num_velocities())
    plant.SetPositions(ctx, q)
    com = plant.CalcCenterOfMassPositionInWorld(ctx)
    swing = {}
    if single:
        side = "right" if stance == ("left",) else "left"
        X = plant.GetFrameByName(hm.SOLE_FRAMES[side]).CalcPoseInWorld(ctx)
        swing[side] = (np.r_[X.translation(), 0.0] + rng.normal(scale=1e-4, size=4),
                       np.zeros(4), np.zeros(4))
    acc = np.zeros(3)
    if len(stance) == 1:  # the CoM accelerating so that the CoP is under the stance sole
        sole = plant.GetFrameByName(hm.SOLE_FRAMES[stance[0]]).CalcPoseInWorld(ctx).translation()
        acc[:2] = 9.81 * (com[:2] - sole[:2]) / (com[2] - sole[2])
    ref = WbcReferences(np.r_[com + s * rng.normal(scale=0.002, size=3),
                              s * rng.normal(scale=0.01, size=3), acc],
                        np.r_[0.02 * s, 0.01 * s, 0.0], stance, swing)
    return q, v, ref


@pytest.mark.parametrize("stance", [("left", "right"), ("left",), ("right",)])
def test_equality_path_is_the_qp_solution_daqp_finds(robot, stance):
    """Where no inequality binds, the compiled equality-constrained solve is the QP's solution:
    DAQP on the whole QP (same cost and constraints) finds the same point."""
    plant, ctx, qp = robot
    checked = 0
    for seed in range(12):
        q, v, ref = _walk_state(plant, ctx, stance, seed)
        before = qp.fast_solves
        res = qp.solve(q, v, ref)
        assert res.success
        if qp.fast_solves == before:
            continue  # an inequality binds at this state: DAQP gave the result
        P = qp._pattern(ref.stance)
        x_fast = P.x.copy()
        M = plant.CalcMassMatrix(qp.context)
        h = plant.CalcBiasTerm(qp.context) - plant.CalcGravityGeneralizedForces(qp.context)
        x_daqp, tau_daqp, flag = qp._solve_daqp(P, M, h)
        assert flag >= 1
        np.testing.assert_allclose(res.tau, tau_daqp, rtol=0, atol=1e-6 * np.max(np.abs(tau_daqp)))
        np.testing.assert_allclose(x_fast, x_daqp, rtol=0, atol=1e-5 * np.max(np.abs(x_daqp)))
        checked += 1
    assert checked >= 6


def test_binding_torque_limit_goes_to_daqp_and_is_respected(robot):
    """Tight torque limits: the equality solution breaks them, DAQP solves the whole QP and
    the torques stay within the limits; the dynamics still hold."""
    plant, ctx, qp = robot
    q, v, ref = _walk_state(plant, ctx, ("left", "right"), 3)
    free = qp.solve(q, v, ref)
    saved = qp.tau_max.copy()
    try:
        qp.tau_max[:] = np.minimum(saved, 0.8 * np.abs(free.tau) + 0.5)
        fast, resolves = qp.fast_solves, qp.torque_resolves
        res = qp.solve(q, v, ref)
        assert res.success and qp.fast_solves == fast and qp.torque_resolves == resolves + 1
        assert np.all(np.abs(res.tau) <= qp.tau_max + 1e-6)
        assert np.max(np.abs(res.tau) - qp.tau_max) > -1e-6  # some limit is active
        f = res.forces
        assert np.all(f[2] >= -1e-9)
        assert np.all(np.abs(f[0]) <= qp.g.friction * f[2] + 1e-6)
        # Newton-Euler of the floating base with these torques and forces: the QP's v_dot.
        M = plant.CalcMassMatrix(qp.context)
        h = plant.CalcBiasTerm(qp.context) - plant.CalcGravityGeneralizedForces(qp.context)
        Jc = np.vstack([plant.CalcJacobianTranslationalVelocity(
            qp.context, JacobianWrtVariable.kV, ft.frame, ft.points, plant.world_frame(),
            plant.world_frame()) for ft in qp.feet])
        vdot = np.linalg.solve(M, qp.B @ res.u + Jc.T @ f.T.reshape(-1) - h)
        for foot in qp.feet:  # stance corners unaccelerated
            J = plant.CalcJacobianTranslationalVelocity(
                qp.context, JacobianWrtVariable.kV, foot.frame, foot.points, plant.world_frame(),
                plant.world_frame())
            b = plant.CalcBiasTranslationalAcceleration(
                qp.context, JacobianWrtVariable.kV, foot.frame, foot.points, plant.world_frame(),
                plant.world_frame())
            assert np.max(np.abs((J @ vdot).reshape(3, -1, order="F") + b)) < 1e-3
    finally:
        qp.tau_max[:] = saved


def test_binding_friction_goes_to_daqp_and_forces_stay_in_the_cones(robot):
    """A large sideways CoM reference acceleration: the minimum-norm forces leave the
    friction pyramids, DAQP solves, the forces are inside them."""
    plant, ctx, qp = robot
    q, v, ref = _walk_state(plant, ctx, ("left",), 5)
    ref.com[6:9] = [0.0, 9.0, 0.0]
    fast = qp.fast_solves
    res = qp.solve(q, v, ref)
    assert res.success and qp.fast_solves == fast
    f = res.forces[:, :4]
    mu = qp.g.friction
    assert np.all(f[2] >= -1e-9)
    assert np.all(np.abs(f[0]) <= mu * f[2] + 1e-6) and np.all(np.abs(f[1]) <= mu * f[2] + 1e-6)
    assert np.max(np.abs(f[1]) - mu * f[2]) > -1e-6  # a pyramid face is active
    assert np.max(np.abs(res.forces[:, 4:])) == 0.0  # the swing foot carries nothing


def test_pelvis_push_follows_the_schedule():
    """The scenario's push schedule (the source the humanoid loop feeds the station's
    ``applied_force``) through PelvisPush: the force on the pelvis, from each of its times on
    (the push lasts from 0.0123 s to 0.0173 s)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder as Builder

    from vbdrake.control.experiment import PelvisPush
    from vbdrake.scenarios import push_schedule, zoh_source

    plant, _ = AddMultibodyPlantSceneGraph(Builder(), 0.001)
    hm.add_humanoid(plant)
    plant.Finalize()
    s = load_scenario("humanoid-push", ["pushes=[{t: 0.0123, duration: 0.005, force: [3, -40]}]"])
    b = Builder()
    source = b.AddSystem(zoh_source(*push_schedule(s)))
    push = b.AddSystem(PelvisPush(plant))
    b.Connect(source.get_output_port(), push.GetInputPort("force"))
    sim = Simulator(b.Build())
    sim.Initialize()
    c = push.GetMyContextFromRoot(sim.get_context())
    for t, expected in [(0.01, (0.0, 0.0)), (0.0123, (3.0, -40.0)), (0.017, (3.0, -40.0)),
                        (0.0173, (0.0, 0.0)), (0.03, (0.0, 0.0))]:
        sim.AdvanceTo(t)
        F = push.GetOutputPort("spatial_forces").Eval(c)[0]
        assert F.body_index == plant.GetBodyByName(hm.PELVIS).index()
        np.testing.assert_array_equal(F.F_Bq_W.translational(), [*expected, 0.0])
        np.testing.assert_array_equal(F.F_Bq_W.rotational(), np.zeros(3))


def test_scalar_rotation_helpers_match_their_matrix_forms():
    from vbdrake.control.wbc import quaternion_matrix, rotation_error, yaw_rotation_error
    from vbdrake.geometry import rot_z
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    rng = np.random.default_rng(4)
    for _ in range(50):
        quat = rng.normal(size=4) * rng.uniform(0.5, 2.0)  # not unit: normalized as Drake does
        R = np.array(quaternion_matrix(*quat))
        np.testing.assert_allclose(R, RotationMatrix(Quaternion(quat / np.linalg.norm(quat))).matrix(),
                                   atol=1e-14)
        yaw = rng.uniform(-3.0, 3.0)
        np.testing.assert_allclose(yaw_rotation_error(yaw, R.tolist()),
                                   rotation_error(rot_z(yaw), R), atol=1e-12)


@pytest.mark.parametrize("a, b", [(0.1, 0.0), (0.0, -0.08), (0.05, 0.05)])
def test_tilted_sole_rotation_puts_the_sole_normal_on_the_planes(a, b):
    """The swing sole's target on ground z = a x + b y (the footholds' roll = atan b,
    pitch = -atan a): its z axis is the plane's normal, exactly for one slope and to second
    order for two; its x axis keeps the yaw."""
    import math

    from vbdrake.control.wbc import tilted_rotation

    yaw = 0.3
    c, s = math.cos(yaw), math.sin(yaw)
    # The slopes along the sole's own axes (the plane seen in the sole's yawed frame).
    R = tilted_rotation(yaw, math.atan(b), -math.atan(a))
    n_local = np.array([-a, -b, 1.0]) / math.sqrt(1 + a * a + b * b)
    n_world = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ n_local
    tol = 1e-12 if a * b == 0 else 0.5 * abs(a * b)
    assert np.allclose(R[:, 2], n_world, atol=tol)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(yaw)


def test_cop_of_a_sole_tipped_onto_its_toe_is_on_the_edge_of_its_contact_footprint():
    """A right sole tilted toe-down (pitch 0.02) and onto its outer edge (roll 0.02), the robot
    sliding forward at 0.1 m/s, touches the ground with its two toe spheres only. The plant's
    contact points (its sampled contact results, of the last step) are then corners of the
    sole's contact footprint (below the sphere centres) at the sole pose SolePoses reports (the
    configuration that step started from, one step before the plant's state), and the
    measured CoP, their mean weighted by the normal forces, lies on the footprint's front
    edge: cop_margins is 0 to rounding. The flat sole rectangle at the sole's (x, y, yaw) would
    put that CoP outside by about r sin(pitch) - a (1 - cos(pitch)) (rough-stairs,
    t = 5.475 s: -2.4e-5 m), and the footprint of the plant's current state, one step on,
    is already 0.3 um off (rough-stairs, t = 5.485 s: -7.5e-7 m)."""
    from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
    from pydrake.multibody.math import SpatialVelocity
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.analysis import Simulator

    from vbdrake.control.experiment import SOLE_POSE_FIELDS, SolePoses, sole_contact_footprint
    from vbdrake.control.systems import FootForceEstimator
    from vbdrake.locomotion.support import signed_distance_to_polygon, sole_polygon

    foot = FootGeometry()
    h = 1e-3
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=h, discrete_contact_approximation="lagged"), builder)  # as the scenarios
    hm.add_humanoid(plant)
    hm.add_ground(plant)
    plant.Finalize()
    ffe = builder.AddSystem(FootForceEstimator(plant))
    soles = builder.AddSystem(SolePoses(plant))
    builder.Connect(plant.get_contact_results_output_port(), ffe.get_input_port())
    builder.Connect(plant.get_state_output_port(), soles.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    yaw = 0.4
    hm.set_standing_pose(plant, pc, 0.3, -0.1, yaw)
    n = len(SOLE_POSE_FIELDS)

    def table():
        s = soles.get_output_port().Eval(soles.GetMyContextFromRoot(ctx))
        fn = ffe.GetOutputPort("foot_normal_forces").Eval(ffe.GetMyContextFromRoot(ctx))
        cop = ffe.GetOutputPort("cop").Eval(ffe.GetMyContextFromRoot(ctx))
        t = {"t": np.zeros(1), "cop_x": cop[:1], "cop_y": cop[1:], "fn_left": fn[:1],
             "fn_right": fn[1:]}
        for i, side in enumerate(hm.SIDES):
            t |= {f"{side}_sole_{k}": s[n * i + j:n * i + j + 1]
                  for j, k in enumerate(SOLE_POSE_FIELDS)}
        return t

    # Flat, the footprint is the sole rectangle.
    X_WS = plant.GetFrameByName(hm.SOLE_FRAMES["right"]).CalcPoseInWorld(pc)
    pose = [*X_WS.translation(), yaw, 0.0, 0.0]
    np.testing.assert_allclose(sole_contact_footprint(pose, foot),
                               sole_polygon(pose[0], pose[1], yaw, foot), atol=1e-12)

    # Tilt the whole robot about the right toe edge's midpoint, in the sole's axes, and lower
    # it 2 mm: the right toe spheres sink 3.4 and 0.6 mm; the heels and the left foot stay
    # clear by more than 0.5 mm. Two steps later, the robot pushed forward.
    pelvis = plant.GetBodyByName(hm.PELVIS)
    p_pivot = X_WS @ np.array([0.5 * foot.length, 0.0, 0.0])
    R_yaw = RotationMatrix.MakeZRotation(yaw)
    R_tilt = R_yaw @ RotationMatrix(RollPitchYaw(0.02, 0.02, 0.0)) @ R_yaw.inverse()
    X_tilt = (RigidTransform(p_pivot - [0.0, 0.0, 0.002]) @ RigidTransform(R_tilt)
              @ RigidTransform(-p_pivot))
    plant.SetFreeBodyPose(pc, pelvis, X_tilt @ plant.GetFreeBodyPose(pc, pelvis))
    plant.SetFreeBodySpatialVelocity(pc, pelvis, SpatialVelocity(np.zeros(3), [0.1, 0.0, 0.0]))
    simulator = Simulator(diagram, ctx)
    simulator.Initialize()
    simulator.AdvanceTo(2 * h)

    results = plant.get_contact_results_output_port().Eval(pc)
    foot_body = plant.GetBodyByName(hm.FOOT_BODIES["right"]).index()
    infos = [results.point_pair_contact_info(i) for i in range(results.num_point_pair_contacts())]
    assert len(infos) == 2 and all(foot_body in (c.bodyA_index(), c.bodyB_index()) for c in infos)
    t = table()
    assert t["fn_left"][0] == 0.0 and t["fn_right"][0] > 30.0
    pose = [t[f"right_sole_{k}"][0] for k in SOLE_POSE_FIELDS]
    toes = sole_contact_footprint(pose, foot)[[0, 3]]  # (a, b) and (a, -b)
    X_now = plant.GetFrameByName(hm.SOLE_FRAMES["right"]).CalcPoseInWorld(pc)
    rpy = X_now.rotation().ToRollPitchYaw()
    toes_now = sole_contact_footprint([*X_now.translation(), rpy.yaw_angle(), rpy.roll_angle(),
                                       rpy.pitch_angle()], foot)[[0, 3]]
    for c in infos:
        assert np.min(np.linalg.norm(toes - c.contact_point()[:2], axis=1)) < 1e-12
        assert np.min(np.linalg.norm(toes_now - c.contact_point()[:2], axis=1)) > 1e-7
    assert abs(cop_margins(t, foot)[0]) < 1e-12
    flat_rectangle = sole_polygon(pose[0], pose[1], pose[3], foot)
    assert signed_distance_to_polygon((t["cop_x"][0], t["cop_y"][0]), flat_rectangle) < -4e-5
