"""One pattern generator, composed of pieces (vbdrake.locomotion.pieces).

The footholds of a height map, the visual features and the planner's vector field act in one
WalkingPatternGenerator at once; slots have one owner; a piece switched on mid-run ramps from
then; everything that changes during a simulation is in the Context.
"""

import copy
import dataclasses as dc
import importlib
import math
import pkgutil

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, LogVectorOutput

import vbdrake
from vbdrake.locomotion.footholds import FootholdEvaluator
from vbdrake.locomotion.pieces import VelocityPiece
from vbdrake.locomotion.qp import PluggableQp
from vbdrake.locomotion.systems import CartTablePlant, WalkingPatternGenerator
from vbdrake.parameters import CameraParameters, WalkingParameters
from vbdrake.perception.heightmap import HeightGrid
from vbdrake.planning.config import PlannerConfig
from vbdrake.planning.systems import FieldLinearization, VectorFieldPiece
from vbdrake.servo.features import FeatureMeasurement
from vbdrake.servo.model import camera_pose, image_bounds, project
from vbdrake.servo.systems import VisualServoPiece
from vbdrake.terrain.systems import FootholdPiece

CAM = CameraParameters()
P = WalkingParameters()
# A target poster 4.5 m ahead; the desired features are those seen from (2, 0.25, 0): ahead and
# to the left of the field's straight line along +x.
CORNERS = np.array([[4.5, 0.15, 0.15], [4.5, -0.15, 0.15], [4.5, -0.15, 0.45],
                    [4.5, 0.15, 0.45]])
GOAL = (2.0, 0.25, 0.0)
EDGE_X = 0.9  # a 5 cm board from x = 0.9 m on
FIELD_HEADING = 0.05  # rad: the field's direction, the heading the trunk must follow
VISUAL_WEIGHT = 1.0  # against the field term's weight 1


def features_at(xy, yaw):
    s, Z = project(CORNERS, *camera_pose(xy, yaw, CAM, P.com_height))
    x0, x1, y0, y1 = image_bounds(CAM, 0.0)
    visible = bool(np.all(Z > 0) and np.all((s[:, 0] > x0) & (s[:, 0] < x1)
                                              & (s[:, 1] > y0) & (s[:, 1] < y1)))
    return s, Z, visible


S_STAR = features_at(GOAL[:2], GOAL[2])[0].reshape(-1)


class PerfectFeatures(LeafSystem):
    """The target's corners projected into the head camera at the CoM and trunk yaw (the
    FeatureEstimator's ``features`` port without rendering), sampled every 0.1 s."""

    def __init__(self):
        super().__init__()
        self._com = self.DeclareVectorInputPort("com_state", 9)
        self._yaw = self.DeclareVectorInputPort("trunk_yaw", 3)
        self._x = self.DeclareDiscreteState(len(FeatureMeasurement.VECTOR_NAMES))
        self.DeclarePeriodicDiscreteUpdateEvent(0.1, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclareAbstractOutputPort(
            "features", lambda: Value[object](FeatureMeasurement.lost()),
            lambda context, out: out.set_value(FeatureMeasurement.from_vector(
                context.get_discrete_state(self._x).get_value())),
            prerequisites_of_calc={self.xd_ticket()})

    def _sample(self, context, discrete_state):
        c = self._com.Eval(context)
        s, Z, visible = features_at(c[:2], float(self._yaw.Eval(context)[0]))
        discrete_state.get_mutable_vector(self._x).SetFromVector(
            FeatureMeasurement(s, Z, visible).as_vector())


def board_map():
    x = np.arange(-0.5, 4.0, 0.01)
    y = np.arange(-1.0, 1.0, 0.01)
    z = np.where(x[None, :] >= EDGE_X, 0.05, 0.0) * np.ones((len(y), 1))
    return HeightGrid(x, y, z)


def field_vector():
    return FieldLinearization(theta0=FIELD_HEADING, gradient=np.zeros(2), sign=1.0, lateral=0.0,
                              region=0, speed=0.2)


def build(pieces_on=("footholds", "visual", "vector_field"), visual_on_at=None):
    """The reduced robot with one generator of the chosen pieces, all inputs given."""
    pieces = []
    if "velocity" in pieces_on:
        pieces.append(VelocityPiece())
    if "vector_field" in pieces_on:
        pieces.append(VectorFieldPiece(PlannerConfig(landmark=[6.0, 0.0], goal=[3.0, 0.0],
                                                     phi_max=0.5)))
    if "visual" in pieces_on:
        pieces.append(VisualServoPiece(CAM, S_STAR, visual_weight=VISUAL_WEIGHT, owns_velocity=False,
                                       owns_yaw=False, marker_size=0.3))
    if "footholds" in pieces_on:
        pieces.append(FootholdPiece(P))
    b = DiagramBuilder()
    gen = b.AddNamedSystem("pattern_generator", WalkingPatternGenerator(P, pieces=pieces))
    plant = b.AddNamedSystem("cart_table", CartTablePlant(P, 0.005))
    b.Connect(plant.GetOutputPort("com_state"), gen.get_com_state_input_port())
    b.Connect(gen.GetOutputPort("zmp_reference"), plant.get_zmp_input_port())
    ref = b.AddSystem(ConstantVectorSource([0.2, 0.0, 0.0]))  # walk (the field sets the speed)
    b.Connect(ref.get_output_port(), gen.get_reference_velocity_input_port())
    if "vector_field" in pieces_on:
        vf = b.AddSystem(ConstantValueSource(Value[object](field_vector())))
        b.Connect(vf.get_output_port(), gen.GetInputPort("vector_field"))
    if "visual" in pieces_on:
        feat = b.AddNamedSystem("features", PerfectFeatures())
        b.Connect(plant.GetOutputPort("com_state"), feat.GetInputPort("com_state"))
        b.Connect(gen.GetOutputPort("trunk_yaw"), feat.GetInputPort("trunk_yaw"))
        b.Connect(feat.get_output_port(), gen.GetInputPort("features"))
        if visual_on_at is not None:
            from pydrake.systems.primitives import TrajectorySource
            from pydrake.trajectories import PiecewisePolynomial

            step = PiecewisePolynomial.ZeroOrderHold([0.0, visual_on_at, visual_on_at + 1.0],
                                                     np.array([[0.0, 1.0, 1.0]]))
            on = b.AddSystem(TrajectorySource(step))
            b.Connect(on.get_output_port(), gen.get_active_input_port("visual"))
    if "footholds" in pieces_on:
        hmap = b.AddSystem(ConstantValueSource(Value[object](board_map())))
        b.Connect(hmap.get_output_port(), gen.GetInputPort("height_map"))
    com_log = LogVectorOutput(plant.GetOutputPort("com_state"), b, 0.005)
    yaw_log = LogVectorOutput(gen.GetOutputPort("trunk_yaw"), b, 0.005)
    return b.Build(), gen, com_log, yaw_log


def run(diagram, seconds, context=None):
    sim = Simulator(diagram, context) if context is not None else Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(seconds)
    return sim.get_context()


def straddles_edge(f) -> bool:
    """A sole partly on the board and partly off it."""
    xs = [f.x + sx * math.cos(f.yaw) * 0.5 * P.foot.length for sx in (-1, 1)]
    return min(xs) < EDGE_X < max(xs)


def visual_error(ctx, com_log, yaw_log):
    c = com_log.FindLog(ctx).data()
    y = yaw_log.FindLog(ctx).data()
    s, _, _ = features_at(c[:2, -1], float(y[0, -1]))
    return float(np.linalg.norm(s.reshape(-1) - S_STAR))


def test_footholds_visual_and_field_pieces_act_together():
    """One generator with the foothold constraint, the visual term and the vector-field term
    on a known height map with an edge: no footstep lands across the edge (without the
    foothold piece one does) and those beyond it land on the board's height; the visual term
    pulls the robot towards where the desired features were seen (its error falls, lower than
    without the piece); the trunk follows the field's heading."""
    T = 7.0
    diagram, gen, com_log, yaw_log = build()
    ctx = run(diagram, T)
    gctx = gen.GetMyContextFromRoot(ctx)
    st = gen.generator_state(gctx)
    assert st.qp_failures == 0
    walked = st.placed[2:]
    assert len(walked) >= 7
    assert not any(straddles_edge(f) for f in walked)
    on_board = [f for f in walked if f.x - 0.5 * P.foot.length > EDGE_X]
    assert on_board and all(f.z == pytest.approx(0.05, abs=1e-6) for f in on_board)
    evaluator = FootholdEvaluator(P.foot)
    assert all(evaluator.foothold(board_map(), f.x, f.y, f.yaw).safe for f in walked)
    # the same without the foothold piece: the footsteps take no notice of the edge
    d0, gen0, _, _ = build(("visual", "vector_field"))
    st0 = gen0.generator_state(gen0.GetMyContextFromRoot(run(d0, T)))
    assert any(straddles_edge(f) for f in st0.placed[2:])
    # the visual error falls, and the visual piece is what makes it fall further than the
    # field alone does
    e_start = float(np.linalg.norm(features_at((0.0, 0.0), 0.0)[0].reshape(-1) - S_STAR))
    e_end = visual_error(ctx, com_log, yaw_log)
    d1, _, com1, yaw1 = build(("footholds", "vector_field"))
    ctx1 = run(d1, T)
    e_no_visual = visual_error(ctx1, com1, yaw1)
    assert e_end < 0.6 * e_start
    assert e_end < 0.75 * e_no_visual
    y_visual = com_log.FindLog(ctx).data()[1, -1]
    y_field = com1.FindLog(ctx1).data()[1, -1]
    assert y_visual > y_field + 0.02  # pulled to the left, towards GOAL's y
    # the heading follows the field
    yaw = yaw_log.FindLog(ctx).data()[0]
    t = yaw_log.FindLog(ctx).sample_times()
    assert np.max(np.abs(yaw[t > 3.0] - FIELD_HEADING)) < 0.03
    assert weights_named(gctx, gen, "visual_features") == pytest.approx(VISUAL_WEIGHT)


def weights_named(gctx, gen, name):
    return gen.generator_state(gctx).last_weights.get(name, 0.0)


def test_two_pieces_claiming_one_slot_are_refused():
    with pytest.raises(ValueError, match=r"'velocity'.*'vector_field'.*both claim the 'velocity'"):
        WalkingPatternGenerator(P, pieces=[VelocityPiece(), VectorFieldPiece(PlannerConfig())])
    # the visual servo owning the yaw target against the field
    with pytest.raises(ValueError, match=r"both claim the 'yaw_target' slot"):
        WalkingPatternGenerator(P, pieces=[
            VectorFieldPiece(PlannerConfig()),
            VisualServoPiece(CAM, S_STAR, visual_weight=0.1, owns_velocity=False)])
    with pytest.raises(ValueError, match="two pieces are named 'velocity'"):
        WalkingPatternGenerator(P, pieces=[VelocityPiece(), VelocityPiece()])


def test_pluggable_qp_refuses_two_bindings_with_one_name():
    from vbdrake.locomotion.constraints import ZmpSupportConstraint
    from vbdrake.locomotion.terms import JerkTerm

    with pytest.raises(ValueError, match="two bindings named 'jerk'"):
        PluggableQp(4, [JerkTerm(1.0), JerkTerm(2.0)], [])
    with pytest.raises(ValueError, match="two bindings named 'zmp_support'"):
        PluggableQp(4, [], [ZmpSupportConstraint(), ZmpSupportConstraint()])


def test_visual_piece_switched_on_at_10_s_ramps_from_10_s():
    """Off until 10 s (no weight, its terms cost nothing), then beta min(1, (t - 10) / ramp):
    the ramp starts when the piece is switched on, not at t = 0."""
    diagram, gen, _, _ = build(("velocity", "visual"), visual_on_at=10.0)
    piece = gen.piece("visual")
    sim = Simulator(diagram)
    sim.Initialize()
    ctx = sim.get_mutable_context()
    gctx = gen.GetMyContextFromRoot(ctx)
    seen = []
    for k in range(0, 125):
        t = k * P.sampling_period
        sim.AdvanceTo(t + 1e-6)  # just after the tick at t
        st = gen.generator_state(gctx)
        w = st.last_weights.get("visual_features")
        seen.append((t, w, st.active_since["visual"]))
        if t < 10.0 - 1e-9:
            assert w is None and st.active_since["visual"] is None
            Q = gen.mpc.position_qp.dense()[0]
            assert not np.any(gen.mpc.position_qp._term_values["visual_features"][0])
            assert np.all(np.isfinite(Q))
        else:
            assert st.active_since["visual"] == pytest.approx(10.0)
            want = piece.beta * min(1.0, (t - 10.0) / piece.ramp)
            assert w == pytest.approx(want, abs=1e-12)
    assert seen[-1][1] == pytest.approx(piece.beta)  # ramped to beta by 11.6 s


def _assert_same(a, b, path="") -> None:
    """a and b equal, recursively (numpy arrays by value; Drake objects by identity)."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(a, b, equal_nan=True), path
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{i}]")
    elif type(a).__module__.startswith("pydrake"):
        assert a is b, path
    elif dc.is_dataclass(a) or hasattr(a, "__dict__"):
        _assert_same(vars(a), vars(b), path)
    else:
        assert a == b or (a != a and b != b), path


def _snapshot(obj):
    """A copy of obj's members: values copied, Drake objects referenced."""
    memo = {}
    for v in vars(obj).values():
        for x in (v if isinstance(v, (list, tuple)) else [v]):
            if type(x).__module__.startswith("pydrake"):
                memo[id(x)] = x
    return copy.deepcopy(vars(obj), memo)


def test_state_is_in_the_context():
    """The diagram simulated from two fresh contexts, interleaved, gives bit-identical
    trajectories, and no Python member of the generator or of its pieces changes during a
    simulation (the MPC's programs are its workspace, checked by identity)."""
    diagram, gen, com_log, yaw_log = build()
    before_gen = {k: v for k, v in vars(gen).items()}
    before_pieces = [_snapshot(p) for p in gen.pieces]
    a = diagram.CreateDefaultContext()
    b = diagram.CreateDefaultContext()
    sim_a, sim_b = Simulator(diagram, a), Simulator(diagram, b)
    sim_a.Initialize()
    sim_a.AdvanceTo(2.0)
    sim_b.Initialize()
    sim_b.AdvanceTo(4.0)
    sim_a.AdvanceTo(4.0)
    for log in (com_log, yaw_log):
        np.testing.assert_array_equal(log.FindLog(a).data(), log.FindLog(b).data())
    sa = gen.generator_state(gen.GetMyContextFromRoot(a))
    sb = gen.generator_state(gen.GetMyContextFromRoot(b))
    assert sa.placed == sb.placed and sa.solves == sb.solves == 40  # ticks 0, 0.1, ..., 3.9
    assert vars(gen).keys() == before_gen.keys()
    for k, v in vars(gen).items():
        assert v is before_gen[k], k
    for piece, snap in zip(gen.pieces, before_pieces):
        _assert_same(vars(piece), snap, piece.name)


def test_no_subclass_of_the_walking_pattern_generator():
    for mod in pkgutil.walk_packages(vbdrake.__path__, "vbdrake."):
        importlib.import_module(mod.name)
    assert WalkingPatternGenerator.__subclasses__() == []


def test_history_is_a_list_whose_copy_does_not_grow():
    """The generator's history (every footstep placed, every solve time) behaves as the list
    it replaces, and a deep copy, which Drake makes of the state at every tick, shares its
    frozen part: copying it costs the same at 100 and at 100 000 items."""
    from vbdrake.locomotion.gait import History

    ref, h = [], History()
    for k in range(1000):
        ref.append(k * 0.5)
        h.append(k * 0.5)
        if k % 97 == 0:
            c = copy.deepcopy(h)
            assert list(c) == ref and len(c) == len(ref) and c[-1] == ref[-1]
            c.append(-1.0)  # a copy is independent of its original
            assert len(h) == len(ref)
    assert h == ref and list(reversed(h)) == ref[::-1] and h[3:10] == ref[3:10]
    assert h[-1] == ref[-1] and h[0] == ref[0]
    h.replace(5, 99.0)  # inside a frozen chunk: copied on write, earlier copies unchanged
    c = copy.deepcopy(h)
    h.replace(6, 77.0)
    assert c[5] == 99.0 and c[6] == ref[6] and h[6] == 77.0
    big = History(range(100_000))
    twin = copy.deepcopy(big)
    assert twin._chunks is big._chunks  # the frozen part is shared, not copied
    assert len(twin._tail) < 2 * History.CHUNK  # what a copy copies is bounded
    assert list(twin) == list(range(100_000))


def test_exclusive_pieces_share_a_slot_one_at_a_time():
    """A mission's phases: the field and the velocity piece both own the velocity slot, which
    is refused unless they are declared exclusive; then each drives the robot while it is the
    active one, and both active at one tick is a clear error naming them."""
    field = VectorFieldPiece(PlannerConfig(landmark=[6.0, 0.0], goal=[3.0, 0.0], phi_max=0.5))
    with pytest.raises(ValueError, match="declare them exclusive"):
        WalkingPatternGenerator(P, pieces=[VelocityPiece(), field])
    with pytest.raises(ValueError, match="exclusive names 'servo'"):
        WalkingPatternGenerator(P, pieces=[VelocityPiece(), field],
                                exclusive=[("velocity", "servo")])

    def diagram(velocity_on: float, field_on: float):
        b = DiagramBuilder()
        gen = b.AddNamedSystem("g", WalkingPatternGenerator(
            P, pieces=[VelocityPiece(), VectorFieldPiece(field.config)],
            exclusive=[("velocity", "vector_field")]))
        plant = b.AddNamedSystem("cart_table", CartTablePlant(P, 0.005))
        b.Connect(plant.GetOutputPort("com_state"), gen.get_com_state_input_port())
        b.Connect(gen.GetOutputPort("zmp_reference"), plant.get_zmp_input_port())
        # the velocity task turns at 0.3 rad/s; the field holds a heading of 0.05 rad
        b.Connect(b.AddSystem(ConstantVectorSource([0.1, 0.0, 0.3])).get_output_port(),
                  gen.get_reference_velocity_input_port())
        b.Connect(b.AddSystem(ConstantValueSource(Value[object](field_vector()))).get_output_port(),
                  gen.GetInputPort("vector_field"))
        b.Connect(b.AddSystem(ConstantVectorSource([velocity_on])).get_output_port(),
                  gen.get_active_input_port("velocity"))
        b.Connect(b.AddSystem(ConstantVectorSource([field_on])).get_output_port(),
                  gen.get_active_input_port("vector_field"))
        return b.Build(), gen

    for field_on in (0.0, 1.0):
        d, gen = diagram(1.0 - field_on, field_on)
        ctx = run(d, 6.0)
        st = gen.generator_state(gen.GetMyContextFromRoot(ctx))
        assert st.qp_failures == 0
        yaw = float(st.theta_hat[0])
        if field_on:  # the field's heading
            assert abs(yaw - FIELD_HEADING) < 0.03
        else:  # the velocity task's yaw rate, from the first step on
            assert yaw > 0.8
    d, gen = diagram(1.0, 1.0)
    with pytest.raises(Exception, match="'velocity' and 'vector_field' are both active"):
        run(d, 1.0)
