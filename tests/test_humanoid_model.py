"""The humanoid model (issue 3, item 1): loads offline, HRP-2's size and mass, a CoM at the
walking generator's height in the nominal posture, sole contacts at the FootGeometry corners,
a forward-down stereo pair, every joint actuated and limited, valid inertias; and it stands."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, HalfSpace, Role, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from vbdrake.control import humanoid_model as hm
from vbdrake.parameters import GRAVITY, FootGeometry, WalkingParameters


def offline_parser(plant) -> Parser:
    """A Parser that can resolve nothing from the network: Drake's default map registers the
    remote ``drake_models`` package (downloaded on first use); removing it means any reference
    outside ``vbdrake_models`` fails instead of downloading.  (Setting DRAKE_ALLOW_NETWORK=none
    makes the Parser constructor itself throw on that remote package, REFERENCE.md §5.)"""
    parser = Parser(plant)
    package_map = parser.package_map()
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    return parser


def build(time_step: float = 1e-3, ground: bool = True, sdf_file=None):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation="sap"), builder
    )
    parser = offline_parser(plant)
    if sdf_file is None:
        instance = hm.add_humanoid(plant, parser)
    else:
        (instance,) = parser.AddModels(str(sdf_file))
    if ground:
        hm.add_ground(plant)
    plant.Finalize()
    return builder, plant, scene_graph, instance


@pytest.fixture(scope="module")
def standing():
    builder, plant, scene_graph, instance = build()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    hm.set_standing_pose(plant, plant_context)
    return diagram, plant, scene_graph, instance, context, plant_context


def illustration_z_extent(scene_graph, context) -> tuple[float, float]:
    """Lowest and highest world z over the robot's visual shapes (the ground left out)."""
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    zs = []
    for geometry in inspector.GetAllGeometryIds(Role.kIllustration):
        shape = inspector.GetShape(geometry)
        X_WG = query.GetPoseInWorld(geometry)
        if isinstance(shape, HalfSpace):
            continue
        if isinstance(shape, Box):
            half = 0.5 * shape.size()
            signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
            zs += [(X_WG @ (half * sign))[2] for sign in signs]
        elif isinstance(shape, Cylinder):
            # The extreme z of a cylinder: its end centres +- the radius times the axis tilt.
            axis = X_WG.rotation().col(2)
            spread = shape.radius() * math.sqrt(max(0.0, 1.0 - axis[2] ** 2))
            for end in (-0.5, 0.5):
                z = (X_WG @ np.array([0.0, 0.0, end * shape.length()]))[2]
                zs += [z - spread, z + spread]
        elif isinstance(shape, Sphere):
            z = X_WG.translation()[2]
            zs += [z - shape.radius(), z + shape.radius()]
        else:
            raise AssertionError(f"unexpected visual shape {shape}")
    return min(zs), max(zs)


# ---- The model ---------------------------------------------------------------------------------


def test_committed_sdf_is_the_generators_output():
    """models/humanoid/vbdrake_humanoid.sdf is what the generator writes from FootGeometry(),
    so the foot's size has one source (regenerate: `python -m vbdrake.control.humanoid_model`)."""
    assert hm.SDF_PATH.read_text() == hm.humanoid_sdf(FootGeometry())
    text = hm.SDF_PATH.read_text()
    assert re.search(r'<sdf version="1\.(9|1[0-9])"', text)
    assert "<uri>" not in text and "mesh" not in text  # nothing to fetch: only primitive shapes


def test_loads_offline_with_named_bodies_and_frames(standing):
    _, plant, _, instance, _, _ = standing
    assert plant.GetModelInstanceName(instance) == hm.MODEL_NAME
    pelvis = plant.GetBodyByName(hm.PELVIS, instance)
    assert pelvis.is_floating_base_body()
    for name in (hm.CHEST, hm.HEAD, hm.LEFT_FOOT, hm.RIGHT_FOOT):
        plant.GetBodyByName(name, instance)
    for name in (hm.LEFT_SOLE, hm.RIGHT_SOLE, hm.LEFT_CAMERA, hm.RIGHT_CAMERA):
        plant.GetFrameByName(name, instance)
    assert plant.GetFrameByName(hm.LEFT_CAMERA, instance).body().name() == hm.HEAD
    assert plant.num_positions() == 7 + 22 and plant.num_velocities() == 6 + 22


def test_mass_like_hrp2(standing):
    _, plant, _, instance, _, plant_context = standing
    mass = plant.CalcTotalMass(plant_context, [instance])
    assert 55.0 <= mass <= 62.0, mass


def test_standing_com_height_and_height(standing):
    _, plant, scene_graph, instance, context, plant_context = standing
    p_WCoM = plant.CalcCenterOfMassPositionInWorld(plant_context, [instance])
    assert abs(p_WCoM[2] - WalkingParameters().com_height) < 0.02, p_WCoM
    # The CoM is over the middle of the double support polygon (x within 2 cm, y centred).
    assert abs(p_WCoM[0]) < 0.02 and abs(p_WCoM[1]) < 1e-9, p_WCoM
    for sole in (hm.LEFT_SOLE, hm.RIGHT_SOLE):
        X_WS = plant.GetFrameByName(sole, instance).CalcPoseInWorld(plant_context)
        assert abs(X_WS.translation()[2]) < 1e-12
        assert np.allclose(X_WS.rotation().matrix(), np.eye(3), atol=1e-12)
    lowest, highest = illustration_z_extent(scene_graph, context)
    assert abs(lowest) < 1e-9  # the sole is the lowest point
    assert 1.40 <= highest <= 1.60, highest  # knees bent

    # Standing straight (every joint at zero) the robot is HRP-2's 1.54 m, give or take.
    straight = plant.CreateDefaultContext()
    hm.set_nominal_joints(plant, straight, instance, {n: 0.0 for n in hm.nominal_posture()})
    root = context.Clone()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), plant.GetPositions(straight))
    lowest, highest = illustration_z_extent(scene_graph, root)
    assert 1.45 <= highest - lowest <= 1.65, highest - lowest


def test_sole_contacts_are_the_foot_geometry_corners(standing):
    _, plant, scene_graph, instance, context, plant_context = standing
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    corners = FootGeometry().corners()
    for side in hm.SIDES:
        foot = plant.GetBodyByName(hm.FOOT_BODIES[side], instance)
        X_WS = plant.GetFrameByName(hm.SOLE_FRAMES[side], instance).CalcPoseInWorld(plant_context)
        frame_id = plant.GetBodyFrameIdOrThrow(foot.index())
        geometries = inspector.GetGeometries(frame_id, Role.kProximity)
        assert len(geometries) == 5  # four sole corners and the shell above the sole
        shells = [g for g in geometries if inspector.GetName(g).endswith(hm.FOOT_SHELL)]
        assert len(shells) == 1
        shell = inspector.GetShape(shells[0])
        assert isinstance(shell, Box)
        p_SC = X_WS.inverse() @ query.GetPoseInWorld(shells[0]).translation()
        # Its bottom face is clear of the sole plane, its footprint the sole's.
        assert p_SC[2] - shell.height() / 2 == pytest.approx(hm.FOOT_SHELL_CLEARANCE, abs=1e-12)
        assert shell.width() == pytest.approx(FootGeometry().length)
        assert shell.depth() == pytest.approx(FootGeometry().width)
        lowest_points = []
        for g in geometries:
            if g == shells[0]:
                continue
            shape = inspector.GetShape(g)
            assert isinstance(shape, Sphere)
            p_WG = query.GetPoseInWorld(g).translation()
            lowest_points.append(X_WS.inverse() @ (p_WG - [0.0, 0.0, shape.radius()]))
            properties = inspector.GetProximityProperties(g)
            friction = properties.GetProperty("material", "coulomb_friction")
            assert friction.static_friction() > 0.5
        lowest_points = np.array(lowest_points)
        assert np.allclose(lowest_points[:, 2], 0.0, atol=1e-12)  # touching the sole plane
        for corner in corners:
            assert np.min(np.linalg.norm(lowest_points[:, :2] - corner, axis=1)) < 1e-9
    # The two sole centres are FootGeometry.lateral_separation apart.
    p_L = plant.GetFrameByName(hm.LEFT_SOLE, instance).CalcPoseInWorld(plant_context).translation()
    p_R = plant.GetFrameByName(hm.RIGHT_SOLE, instance).CalcPoseInWorld(plant_context).translation()
    assert np.allclose(p_L - p_R, [0.0, FootGeometry().lateral_separation, 0.0], atol=1e-12)


def test_body_collisions_touch_the_ground_not_the_robot(standing):
    """Trunk, head, thighs, shanks and arms have collision shapes (a fall is a contact other
    than the feet); the robot's own shapes are filtered against each other."""
    diagram, plant, scene_graph, instance, context, _ = standing
    context = context.Clone()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)

    def touching_bodies():
        query = scene_graph.get_query_output_port().Eval(sg_context)
        inspector = query.inspector()
        bodies = set()
        for pair in query.ComputePointPairPenetration():
            for g in (pair.id_A, pair.id_B):
                body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
                bodies.add(body.name())
        return bodies

    hm.set_standing_pose(plant, plant_context)
    pelvis = plant.GetBodyByName(hm.PELVIS, instance)
    X_WP = pelvis.EvalPoseInWorld(plant_context)
    sunk = RigidTransform(X_WP.rotation(), X_WP.translation() - [0.0, 0.0, 0.002])
    plant.SetFreeBodyPose(plant_context, pelvis, sunk)
    assert touching_bodies() == {"world", hm.LEFT_FOOT, hm.RIGHT_FOOT}  # no self-contact

    # Lying on its back, 5 cm deep into the ground: the trunk and head touch it.
    lying = RigidTransform(RollPitchYaw(0.0, -math.pi / 2, 0.0), [0.0, 0.0, 0.05])
    plant.SetFreeBodyPose(plant_context, pelvis, lying)
    touching = touching_bodies()
    assert {hm.CHEST, hm.HEAD, hm.PELVIS} <= touching, touching


def test_generator_takes_the_foot_size_from_foot_geometry(tmp_path):
    foot = FootGeometry(length=0.25, width=0.12, lateral_separation=0.24)
    path = tmp_path / "humanoid.sdf"
    hm.write_humanoid_sdf(path, foot=foot)
    _, plant, _, instance = build(sdf_file=path)
    context = plant.CreateDefaultContext()
    hm.set_standing_pose(plant, context, model_instance=instance)
    p_L = plant.GetFrameByName(hm.LEFT_SOLE, instance).CalcPoseInWorld(context).translation()
    p_R = plant.GetFrameByName(hm.RIGHT_SOLE, instance).CalcPoseInWorld(context).translation()
    assert abs((p_L - p_R)[1] - 0.24) < 1e-12
    text = path.read_text()
    assert "<size>0.25 0.12 0.025</size>" in text and "<pose>0.125 0.06 " in text


def test_stereo_pair_looks_forward_and_down(standing):
    _, plant, _, instance, _, _ = standing
    context = plant.CreateDefaultContext()
    for yaw in (0.0, 0.7):
        hm.set_standing_pose(plant, context, x=0.3, y=-0.2, yaw=yaw, model_instance=instance)
        heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        left_of_heading = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        X_WL = plant.GetFrameByName(hm.LEFT_CAMERA, instance).CalcPoseInWorld(context)
        X_WR = plant.GetFrameByName(hm.RIGHT_CAMERA, instance).CalcPoseInWorld(context)
        baseline = X_WL.translation() - X_WR.translation()
        assert abs(np.linalg.norm(baseline) - 0.14) < 1e-9
        assert np.allclose(baseline, 0.14 * left_of_heading, atol=1e-9)  # left is on the left
        for X_WC in (X_WL, X_WR):
            R = X_WC.rotation().matrix()
            optical, right, down = R[:, 2], R[:, 0], R[:, 1]
            below = math.degrees(math.asin(-optical[2]))
            assert 30.0 <= below <= 35.0, below
            assert np.allclose(optical[:2] / np.linalg.norm(optical[:2]), heading[:2], atol=1e-9)
            assert np.allclose(right, -left_of_heading, atol=1e-9)  # image x = robot's right
            assert down[2] < 0.0  # image y points down in the world
            assert X_WC.translation()[2] > 1.3  # eye height of a 1.5 m robot


def test_every_joint_actuated_and_limited(standing):
    _, plant, _, instance, _, _ = standing
    posture = hm.nominal_posture()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
    revolute = [j for j in joints if j.num_velocities() == 1]
    assert sorted(j.name() for j in revolute) == sorted(posture)
    actuated = {}
    for a in plant.GetJointActuatorIndices(instance):
        actuator = plant.get_joint_actuator(a)
        actuated[actuator.joint().name()] = actuator
    assert plant.num_actuators() == len(revolute) == 22
    for joint in revolute:
        actuator = actuated[joint.name()]
        assert 0.0 < actuator.effort_limit() < math.inf, joint.name()
        assert actuator.default_reflected_inertia() > 0.0
        lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        assert lower < posture[joint.name()] < upper, joint.name()
        assert 0.0 < joint.velocity_upper_limits()[0] < math.inf
        assert joint.velocity_lower_limits()[0] == -joint.velocity_upper_limits()[0]
        assert 0.0 < joint.default_damping() <= 1.0
    # Legs strong enough to hold and walk (knee 150-300 N m).
    assert 150.0 <= actuated["left_knee"].effort_limit() <= 300.0


def test_spatial_inertias_are_physically_valid(standing):
    _, plant, _, instance, _, plant_context = standing
    for b in plant.GetBodyIndices(instance):
        body = plant.get_body(b)
        M_BBo_B = body.CalcSpatialInertiaInBodyFrame(plant_context)
        assert M_BBo_B.IsPhysicallyValid(), body.name()
        assert body.default_mass() > 0.0
        I = M_BBo_B.Shift(M_BBo_B.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        moments = np.linalg.eigvalsh(I)
        assert moments[0] > 0.0
        assert moments[0] + moments[1] >= moments[2] - 1e-12  # triangle inequality


def test_bad_standing_pose_raises(standing):
    _, plant, _, instance, _, _ = standing
    context = plant.CreateDefaultContext()
    with pytest.raises(ValueError, match="yaw"):
        hm.set_standing_pose(plant, context, yaw=float("nan"))


# ---- Standing in simulation --------------------------------------------------------------------


class StandingPdController(LeafSystem):
    """Joint PD about the nominal posture plus the static torques that hold the robot on its
    8 sole corners: 0 = tau_g(q) + B u + J_c(q)^T f, with f the minimum-norm contact forces that
    balance the floating-base rows (a quasi-static gravity compensation for a standing robot).

    .. pydrake_system::
        name: StandingPdController
        input_ports: [state]
        output_ports: [actuation]
    """

    def __init__(self, plant: MultibodyPlant, instance, kp: dict, kd: dict):
        super().__init__()
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._B = plant.MakeActuationMatrix()  # nv x nu, a selection
        posture = hm.nominal_posture()
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._q0 = np.zeros(plant.num_actuators())
        self._q_index, self._v_index = [], []
        self._kp, self._kd, self._limit = [], [], []
        for i, a in enumerate(plant.GetJointActuatorIndices(instance)):
            actuator = plant.get_joint_actuator(a)
            joint = actuator.joint()
            self._q0[i] = posture[joint.name()]
            self._q_index.append(joint.position_start())
            self._v_index.append(joint.velocity_start())
            group = next(k for k in kp if k in joint.name())
            self._kp.append(kp[group])
            self._kd.append(kd[group])
            self._limit.append(actuator.effort_limit())
        self._kp, self._kd, self._limit = map(np.array, (self._kp, self._kd, self._limit))
        pelvis = plant.GetBodyByName(hm.PELVIS, instance)
        start = pelvis.floating_velocities_start_in_v()
        self._base_rows = np.arange(start, start + 6)
        corners = FootGeometry().corners()
        self._feet = [plant.GetFrameByName(hm.SOLE_FRAMES[s], instance) for s in hm.SIDES]
        self._p_SC = np.vstack([corners.T, np.zeros(4)])  # 3 x 4 sole corners
        self._world = plant.world_frame()
        self._state = self.DeclareVectorInputPort("state", nq + nv)
        self.DeclareVectorOutputPort("actuation", plant.num_actuators(), self._calc)

    def _calc(self, context, output: BasicVector):
        x = self._state.Eval(context)
        plant, ctx = self._plant, self._context
        plant.SetPositionsAndVelocities(ctx, x)
        tau_g = plant.CalcGravityGeneralizedForces(ctx)
        J = np.vstack([
            plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, frame, self._p_SC, self._world, self._world
            )
            for frame in self._feet
        ])
        f = -np.linalg.pinv(J[:, self._base_rows].T) @ tau_g[self._base_rows]
        u_static = -self._B.T @ (tau_g + J.T @ f)
        q = x[self._q_index]
        v = x[plant.num_positions() + np.array(self._v_index)]
        u = u_static - self._kp * (q - self._q0) - self._kd * v
        output.SetFromVector(np.clip(u, -self._limit, self._limit))


def simulate_standing(duration: float, drop: float = 0.0, joint_offset: float = 0.0,
                      settle: float = 0.0):
    """Stand under StandingPdController for ``duration`` s from the nominal pose, optionally
    released ``drop`` m above the ground with joint angles off by up to ``joint_offset`` rad;
    the drift and slip are measured from the pose at ``settle`` s."""
    builder, plant, scene_graph, instance = build()
    kp = {"hip": 1500.0, "knee": 1500.0, "ankle": 1500.0, "waist": 1000.0, "neck": 50.0,
          "shoulder": 150.0, "elbow": 100.0}
    kd = {"hip": 30.0, "knee": 30.0, "ankle": 30.0, "waist": 20.0, "neck": 2.0,
          "shoulder": 5.0, "elbow": 4.0}
    controller = builder.AddSystem(StandingPdController(plant, instance, kp, kd))
    builder.Connect(plant.get_state_output_port(), controller.get_input_port())
    builder.Connect(controller.get_output_port(), plant.get_actuation_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    hm.set_standing_pose(plant, plant_context)
    pelvis = plant.GetBodyByName(hm.PELVIS, instance)
    soles = [plant.GetFrameByName(hm.SOLE_FRAMES[s], instance) for s in hm.SIDES]
    if drop or joint_offset:
        rng = np.random.default_rng(3)
        posture = {
            n: a + joint_offset * rng.uniform(-1.0, 1.0) for n, a in hm.nominal_posture().items()
        }
        hm.set_nominal_joints(plant, plant_context, instance, posture)
        X_WP = pelvis.EvalPoseInWorld(plant_context)
        lowest = min(s.CalcPoseInWorld(plant_context).translation()[2] for s in soles)
        plant.SetFreeBodyPose(
            plant_context, pelvis,
            RigidTransform(X_WP.rotation(), X_WP.translation() + [0.0, 0.0, drop - lowest]),
        )

    def sample():
        return (
            pelvis.EvalPoseInWorld(plant_context),
            [s.CalcPoseInWorld(plant_context).translation() for s in soles],
        )

    X_WP0, soles0 = sample()
    pelvis_drift, foot_slip, tilt = 0.0, 0.0, 0.0
    for t in np.arange(0.01, duration + 1e-9, 0.01):
        simulator.AdvanceTo(t)
        X_WP, p_soles = sample()
        if t <= settle:  # measure from the pose it settles into
            X_WP0, soles0 = X_WP, p_soles
            continue
        pelvis_drift = max(pelvis_drift, abs(X_WP.translation()[2] - X_WP0.translation()[2]))
        slips = [np.linalg.norm((p - p0)[:2]) for p, p0 in zip(p_soles, soles0)]
        foot_slip = max(foot_slip, *slips)
        tilt = max(tilt, math.acos(min(1.0, X_WP.rotation().matrix()[2, 2])))
    contacts = plant.get_contact_results_output_port().Eval(plant_context)
    return plant, instance, pelvis_drift, foot_slip, tilt, contacts, plant_context


def _check_standing(duration, **perturbation):
    plant, instance, pelvis_drift, foot_slip, tilt, contacts, plant_context = simulate_standing(
        duration, **perturbation
    )
    print(f"standing {duration} s {perturbation}: pelvis height drift {pelvis_drift * 1e3:.3f} mm, "
          f"foot slip {foot_slip * 1e6:.1f} um, pelvis tilt {math.degrees(tilt):.3f} deg")
    assert pelvis_drift < 0.03
    assert foot_slip < 0.005
    assert tilt < math.radians(5.0)
    # Standing on its 8 sole corners only, which carry the robot's weight.
    feet = {plant.GetBodyByName(hm.FOOT_BODIES[s], instance).index() for s in hm.SIDES}
    weight = plant.CalcTotalMass(plant_context, [instance]) * GRAVITY
    normal = 0.0
    assert contacts.num_point_pair_contacts() == 8
    for i in range(contacts.num_point_pair_contacts()):
        info = contacts.point_pair_contact_info(i)
        assert {info.bodyA_index(), info.bodyB_index()} & feet
        normal += abs(info.contact_force()[2])
    assert abs(normal - weight) < 0.02 * weight, (normal, weight)


def test_stands_two_seconds_under_joint_pd():
    _check_standing(2.0)


def test_lands_and_stands_when_dropped_off_posture():
    """Released 1 cm above the ground with every joint up to 0.05 rad off the posture: the
    sole corners land, the PD pulls the posture back, and it stands on the 8 corners."""
    _check_standing(2.0, drop=0.01, joint_offset=0.05, settle=0.5)
