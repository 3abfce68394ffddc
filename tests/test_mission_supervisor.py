"""The mission's switching logic (vbdrake.mission.supervisor): the phases plan -> (terrain) ->
servo -> done on the events in any order, remembered, repeated or missing (the timeout's safe
stand), the activations and the reference's ramp, and the LeafSystem in a small diagram."""

import csv
import math

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from vbdrake.locomotion.pieces import VelocityPiece
from vbdrake.mission.supervisor import (
    PHASES,
    Events,
    MissionConfig,
    MissionLogic,
    MissionMode,
    MissionSupervisor,
    check_phase_slots,
    marker_side_pixels,
    write_events_csv,
)
from vbdrake.parameters import CameraParameters, WalkingParameters
from vbdrake.planning.config import PlannerConfig
from vbdrake.planning.systems import VectorFieldPiece
from vbdrake.servo.features import FeatureMeasurement
from vbdrake.servo.systems import VisualServoPiece
from vbdrake.terrain.systems import FootholdPiece

T = 0.1
CAM = CameraParameters()
COMMAND = (0.2, 0.0, 0.1)  # the planner's command while it walks


def ticks(t_end):
    return [round(k * T, 10) for k in range(int(round(t_end / T)) + 1)]


def levels(**intervals):
    """t -> Events: each event true on its [t0, t1) intervals."""
    def at(t):
        return Events(**{name: any(a <= t + 1e-9 < b for a, b in ivs)
                         for name, ivs in intervals.items()})
    return at


def run(logic, events, t_end, command=lambda t: COMMAND):
    """The states after every tick from 0 to t_end."""
    st, states = logic.initial_state(), []
    for t in ticks(t_end):
        st = logic.step(st, t, events(t), command(t))
        states.append((t, st))
    return states


def transitions(states):
    return [(tr.t, tr.phase_from, tr.phase_to, tr.cause) for tr in states[-1][1].log[1:]]


def phase_at(states, t):
    return next(st for ts, st in states if ts >= t - 1e-9).phase


INF = math.inf


def test_phases_in_order_with_the_terrain():
    """Arrival, the terrain's end, the target, convergence, in that order: one transition
    each, at the tick the event is confirmed (perception events on their second tick); the
    terrain's end before the target is seen holds the terrain phase at a zero reference."""
    logic = MissionLogic(MissionConfig(terrain=True))
    states = run(logic, levels(arrived=[(5.0, INF)], terrain_crossed=[(9.0, INF)],
                               target_detected=[(9.5, INF)], servo_converged=[(14.0, INF)]), 16.0)
    assert transitions(states) == [(5.0, "plan", "terrain", "arrived"),
                                   (9.6, "terrain", "servo", "terrain_crossed, target_detected"),
                                   (14.1, "servo", "done", "servo_converged")]
    holding = [(t, st) for t, st in states if st.holding]
    assert [t for t, _ in holding] == pytest.approx(ticks(9.5)[90:])  # 9.0 ... 9.5
    assert all(st.phase == "terrain" for _, st in holding)
    mode = logic.mode(states[-1][1])
    assert mode.completed and not mode.aborted and mode.phase == "done"


def test_terrain_skipped_target_after_arrival_holds_the_plan_phase():
    logic = MissionLogic(MissionConfig(terrain=False))
    states = run(logic, levels(arrived=[(5.0, INF)], target_detected=[(6.0, INF)],
                               servo_converged=[(9.0, INF)]), 10.0)
    assert transitions(states) == [(6.1, "plan", "servo", "arrived, target_detected"),
                                   (9.1, "servo", "done", "servo_converged")]
    assert phase_at(states, 5.5) == "plan" and dict(states)[5.5].holding
    # holding: the reference ramps from the planner's command to zero at a T per tick
    vx = [st.reference[0] for t, st in states if 4.9 < t < 6.05]
    np.testing.assert_allclose(np.diff(vx), -0.15 * T, atol=1e-12)
    assert dict(states)[6.5].reference == (0.0, 0.0, 0.0)


def test_target_detected_early_is_remembered_until_its_phase():
    """Seen for half a second during the plan, lost again: at arrival the servo starts at once
    (terrain skipped), or once the terrain is crossed; the servo's convergence seen before
    the servo is not remembered (a state, not an event)."""
    events = dict(target_detected=[(2.0, 2.5)], arrived=[(5.0, INF)],
                  servo_converged=[(3.0, 3.5), (12.0, INF)])
    skipped = run(MissionLogic(MissionConfig()), levels(**events), 13.0)
    assert transitions(skipped) == [(5.0, "plan", "servo", "arrived, target_detected"),
                                    (12.1, "servo", "done", "servo_converged")]
    assert dict(dict(skipped)[5.0].seen)["target_detected"] == pytest.approx(2.1)
    terrain = run(MissionLogic(MissionConfig(terrain=True)),
                  levels(terrain_crossed=[(8.0, INF)], **events), 13.0)
    assert transitions(terrain) == [(5.0, "plan", "terrain", "arrived"),
                                    (8.0, "terrain", "servo", "terrain_crossed, target_detected"),
                                    (12.1, "servo", "done", "servo_converged")]


def test_remembered_events_switch_one_phase_per_tick():
    """Every event already seen when the plan ends: plan -> terrain -> servo on consecutive
    ticks, never skipping the terrain phase's start."""
    states = run(MissionLogic(MissionConfig(terrain=True)),
                 levels(target_detected=[(1.0, INF)], terrain_crossed=[(2.0, INF)],
                        arrived=[(5.0, INF)]), 6.0)
    assert transitions(states)[:2] == [(5.0, "plan", "terrain", "arrived"),
                                       (5.1, "terrain", "servo",
                                        "terrain_crossed, target_detected")]


def test_repeated_events_are_idempotent():
    """Arrival dropping and coming again, the target detected twice, convergence lost and
    regained: the same transitions as with each event once."""
    once = run(MissionLogic(MissionConfig(terrain=True)),
               levels(arrived=[(5.0, INF)], terrain_crossed=[(8.0, INF)],
                      target_detected=[(7.0, INF)], servo_converged=[(11.0, INF)]), 15.0)
    twice = run(MissionLogic(MissionConfig(terrain=True)),
                levels(arrived=[(5.0, 5.3), (6.0, INF)], terrain_crossed=[(8.0, 8.5), (9.0, INF)],
                       target_detected=[(7.0, 7.5), (9.0, 9.5)],
                       servo_converged=[(11.0, 11.5), (13.0, INF)]), 15.0)
    assert transitions(twice) == transitions(once) == [
        (5.0, "plan", "terrain", "arrived"),
        (8.0, "terrain", "servo", "terrain_crossed, target_detected"),
        (11.1, "servo", "done", "servo_converged")]
    # an event coming again in a later phase changes nothing: arrival during the servo
    late = run(MissionLogic(MissionConfig()),
               levels(arrived=[(5.0, 5.2), (7.0, INF)], target_detected=[(5.0, INF)]), 9.0)
    assert transitions(late) == [(5.1, "plan", "servo", "arrived, target_detected")]


def test_a_single_frame_detection_does_not_switch():
    states = run(MissionLogic(MissionConfig()),
                 levels(arrived=[(1.0, INF)], target_detected=[(2.0, 2.1), (3.0, 3.1)]), 5.0)
    assert transitions(states) == []
    assert phase_at(states, 5.0) == "plan" and states[-1][1].holding


@pytest.mark.parametrize("events, phase, timeout, t_abort", [
    (dict(), "plan", dict(plan_timeout=20.0), 20.0),  # never arrives
    (dict(arrived=[(5.0, INF)]), "plan", dict(plan_timeout=20.0), 20.0),  # target never seen
    (dict(arrived=[(5.0, INF)], target_detected=[(5.0, INF)]), "servo",
     dict(servo_timeout=10.0), 15.1),  # never converges
    (dict(arrived=[(5.0, INF)]), "terrain", dict(terrain_timeout=4.0, terrain=True), 9.0),
])
def test_an_event_that_never_comes_times_out_into_the_safe_stand(events, phase, timeout,
                                                                 t_abort):
    """The phase (holding included) outlives its timeout: aborted, not completed; only the
    velocity piece on (the footholds too: always on), its reference ramping to zero."""
    cfg = MissionConfig(always_active=["footholds"], **timeout)
    logic = MissionLogic(cfg)
    states = run(logic, levels(**events), t_abort + 5.0)
    tr = transitions(states)
    assert tr[-1][:3] == (pytest.approx(t_abort), phase, "aborted")
    assert tr[-1][3].startswith("timeout")
    final = states[-1][1]
    mode = logic.mode(final)
    assert mode.aborted and not mode.completed
    assert logic.activations(final) == {"vector_field": 0.0, "velocity": 1.0, "visual": 0.0,
                                        "footholds": 1.0}
    assert final.reference == (0.0, 0.0, 0.0)
    refs = np.array([st.reference for t, st in states if t >= t_abort - 1e-9])
    assert np.all(np.abs(np.diff(refs[:, :2], axis=0)) <= cfg.max_acceleration * T + 1e-12)


def test_an_event_in_the_tick_of_the_deadline_is_in_time():
    states = run(MissionLogic(MissionConfig(plan_timeout=5.0)),
                 levels(arrived=[(5.0, INF)], target_detected=[(1.0, INF)]), 6.0)
    assert transitions(states) == [(5.0, "plan", "servo", "arrived, target_detected")]


def test_activations_follow_the_phases():
    cfg = MissionConfig(terrain=True, terrain_pieces=["velocity"], always_active=["footholds"])
    logic = MissionLogic(cfg)
    states = dict(run(logic, levels(arrived=[(2.0, INF)], terrain_crossed=[(4.0, INF)],
                                    target_detected=[(4.0, INF)], servo_converged=[(6.0, INF)]),
                      8.0))
    on = {t: {k for k, v in logic.activations(states[t]).items() if v == 1.0}
          for t in (1.0, 3.0, 5.0, 7.0)}
    assert on == {1.0: {"vector_field", "footholds"}, 3.0: {"velocity", "footholds"},
                  5.0: {"visual", "footholds"}, 7.0: {"visual", "footholds"}}
    assert [states[t].phase for t in (1.0, 3.0, 5.0, 7.0)] == ["plan", "terrain", "servo", "done"]


def test_reference_changes_by_at_most_a_T_per_tick():
    """A planner command jumping at random, then the terrain's and the servo's references and
    the safe stand: per tick |d(vx, vy)| <= a T and |d wz| <= alpha T; a steady command is
    reached exactly, the terrain velocity too."""
    cfg = MissionConfig(terrain=True, terrain_velocity=[0.25, 0.05, 0.0], terrain_timeout=8.0,
                        max_acceleration=0.2, max_yaw_acceleration=0.4)
    rng = np.random.default_rng(0)
    jumps = {t: rng.uniform([-0.3, -0.2, -0.5], [0.3, 0.2, 0.5]) for t in ticks(6.0)}

    def command(t):
        return jumps[t] if t < 6.0 - 1e-9 else np.array([0.2, 0.0, 0.1])

    logic = MissionLogic(cfg)
    states = run(logic, levels(arrived=[(9.0, INF)]), 20.0, command)
    refs = np.array([st.reference for _, st in states])
    d = np.diff(refs, axis=0)
    assert np.max(np.hypot(d[:, 0], d[:, 1])) <= cfg.max_acceleration * T + 1e-12
    assert np.max(np.abs(d[:, 2])) <= cfg.max_yaw_acceleration * T + 1e-12
    assert np.max(np.hypot(d[:, 0], d[:, 1])) == pytest.approx(cfg.max_acceleration * T)
    ref = dict(states)
    np.testing.assert_allclose(ref[8.9].reference, [0.2, 0.0, 0.1], atol=1e-12)  # the command
    np.testing.assert_allclose(ref[16.9].reference, [0.25, 0.05, 0.0], atol=1e-12)  # terrain
    assert ref[17.0].phase == "aborted"  # terrain timeout 8 s from 9.0
    np.testing.assert_allclose(ref[20.0].reference, 0.0, atol=1e-12)


def test_piece_slots_are_owned_once_in_every_phase():
    p = WalkingParameters()
    pieces = [VelocityPiece(),
              VectorFieldPiece(PlannerConfig(landmark=[6.0, 0.0], goal=[3.0, 0.0])),
              VisualServoPiece(CAM, np.zeros(8), visual_weight=1.0), FootholdPiece(p)]
    check_phase_slots(MissionConfig(terrain=True, always_active=["footholds"]), pieces)
    with pytest.raises(ValueError, match="'vector_field' and 'velocity' both claim the 'velocity'"):
        check_phase_slots(MissionConfig(plan_pieces=["vector_field", "velocity"]), pieces)
    with pytest.raises(ValueError, match="no piece named 'stairs'"):
        check_phase_slots(MissionConfig(always_active=["stairs"]), pieces)


@pytest.mark.parametrize("override, word", [
    (dict(terrain_velocity=[0.1, 0.0]), "terrain_velocity"),
    (dict(plan_timeout=0.0), "plan_timeout"),
    (dict(servo_timeout=float("nan")), "servo_timeout"),
    (dict(max_acceleration=-1.0), "max_acceleration"),
    (dict(confirm_ticks=0), "confirm_ticks"),
    (dict(servo_pieces=[]), "servo_pieces"),
])
def test_bad_mission_config_is_a_clear_error(override, word):
    with pytest.raises(ValueError, match=word):
        MissionLogic(MissionConfig(**override))


def test_events_csv_has_one_row_per_transition(tmp_path):
    states = run(MissionLogic(MissionConfig()),
                 levels(arrived=[(1.0, INF)], target_detected=[(1.0, INF)]), 2.0)
    write_events_csv(tmp_path / "events.csv", states[-1][1].log)
    with open(tmp_path / "events.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows == [{"t": "0.000", "phase_from": "", "phase_to": "plan", "cause": "start"},
                    {"t": "1.100", "phase_from": "plan", "phase_to": "servo",
                     "cause": "arrived, target_detected"}]


# -- the LeafSystem ----------------------------------------------------------------------
def marker_features(side_px, s_offset=0.0, visible=1.0):
    """A square marker centred in the image, ``side_px`` wide."""
    h = 0.5 * side_px / CAM.focal
    s = np.array([[-h, -h], [h, -h], [h, h], [-h, h]]) + s_offset
    return np.r_[s.reshape(-1), np.full(4, 3.0), visible]


S_STAR = marker_features(60.0)[:8]


def zoh(times, values):
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        list(times), np.column_stack([np.asarray(v, float) for v in values])))


class AsFeatures(LeafSystem):
    """A FeatureMeasurement's named vector (13) as the typed value."""

    def __init__(self):
        super().__init__()
        self._v = self.DeclareVectorInputPort("vector", 13)
        self.DeclareAbstractOutputPort(
            "features", lambda: Value[object](FeatureMeasurement.lost()),
            lambda context, out: out.set_value(
                FeatureMeasurement.from_vector(self._v.Eval(context))))


def features_value(*args, **kw):
    return FeatureMeasurement.from_vector(marker_features(*args, **kw))


def supervisor_diagram():
    cfg = MissionConfig(terrain=True, always_active=["footholds"], servo_timeout=30.0)
    b = DiagramBuilder()
    sup = b.AddNamedSystem("mission_supervisor", MissionSupervisor(
        cfg, focal=CAM.focal, s_star=S_STAR, period=T, offset=0.05))
    status = b.AddSystem(zoh([0.0, 3.0, 100.0], [[0, 0, 3], [0, 1, 0], [0, 1, 0]]))
    command = b.AddSystem(zoh([0.0, 3.0, 100.0], [[0.2, 0, 0.1], [0, 0, 0], [0, 0, 0]]))
    crossed = b.AddSystem(zoh([0.0, 6.0, 100.0], [[0], [1], [1]]))
    feats = b.AddSystem(zoh([0.0, 1.0, 2.0, 4.0, 7.0, 100.0],
                            [marker_features(40.0, visible=0.0),
                             marker_features(10.0),  # seen, too small: not a detection
                             marker_features(0.0, visible=0.0),
                             marker_features(40.0, 0.05),  # detected, not converged
                             marker_features(60.0, 0.001),  # 0.0028 from s*: converged
                             marker_features(60.0, 0.001)]))
    typed = b.AddSystem(AsFeatures())
    b.Connect(feats.get_output_port(), typed.get_input_port())
    for src, name in ((status, "planner_status"), (command, "planner_command"),
                      (crossed, "terrain_crossed"), (typed, "target_features")):
        b.Connect(src.get_output_port(), sup.GetInputPort(name))
    logs = {name: LogVectorOutput(sup.GetOutputPort(name), b, T)
            for name in ("status", "reference_velocity", "vector_field_active", "velocity_active",
                         "visual_active", "footholds_active")}
    return b.Build(), sup, logs


def simulate(diagram, sup, logs, t_end=10.0):
    context = diagram.CreateDefaultContext()
    sim = Simulator(diagram, context)
    sim.AdvanceTo(t_end)
    mode = sup.GetOutputPort("mode").Eval(sup.GetMyContextFromRoot(context))
    return mode, {k: (log.FindLog(context).sample_times(), log.FindLog(context).data())
                  for k, log in logs.items()}


def test_supervisor_in_a_diagram_switches_the_phases_and_is_reproducible():
    """Sources for the planner's status and command, the terrain's end and the target's
    features: the phases at the ticks (offset 0.05 s) after each event, activations and
    reference from the state; the outputs do not feed through from the inputs; two fresh
    contexts give identical results."""
    diagram, sup, logs = supervisor_diagram()
    for i in range(sup.num_input_ports()):
        for o in range(sup.num_output_ports()):
            assert not sup.HasDirectFeedthrough(i, o)
    mode, data = simulate(diagram, sup, logs)
    assert isinstance(mode, MissionMode)
    assert [(round(tr.t, 6), tr.phase_from, tr.phase_to, tr.cause) for tr in mode.log] == [
        (0.0, "", "plan", "start"), (3.05, "plan", "terrain", "arrived"),
        (6.05, "terrain", "servo", "terrain_crossed, target_detected"),
        (7.15, "servo", "done", "servo_converged")]
    assert mode.completed and not mode.aborted
    assert dict(mode.seen)["target_detected"] == pytest.approx(4.15)
    t, status = data["status"]
    phase = {round(ti, 6): PHASES[int(p)] for ti, p in zip(t, status[0])}
    assert (phase[3.0], phase[3.1], phase[6.0], phase[6.1], phase[7.1], phase[7.2]) == (
        "plan", "terrain", "terrain", "servo", "servo", "done")
    active = {k: dict(zip(np.round(data[f"{k}_active"][0], 6), data[f"{k}_active"][1][0]))
              for k in ("vector_field", "velocity", "visual", "footholds")}
    assert [active[k][2.0] for k in active] == [1.0, 0.0, 0.0, 1.0]
    assert [active[k][5.0] for k in active] == [0.0, 1.0, 0.0, 1.0]
    assert [active[k][9.0] for k in active] == [0.0, 0.0, 1.0, 1.0]
    _, ref = data["reference_velocity"]
    d = np.diff(ref, axis=1)
    assert np.max(np.hypot(d[0], d[1])) <= 0.15 * T + 1e-12
    np.testing.assert_allclose(ref[:, -1], 0.0, atol=1e-12)
    again, data2 = simulate(diagram, sup, logs)
    assert again == mode
    for k in data:
        np.testing.assert_array_equal(data[k][1], data2[k][1])


def test_target_detection_needs_the_marker_big_enough():
    sup = MissionSupervisor(MissionConfig(min_target_pixels=20.0), focal=CAM.focal)
    assert marker_side_pixels(marker_features(25.0)[:8], CAM.focal) == pytest.approx(25.0)
    context = sup.CreateDefaultContext()
    for side, detected in ((25.0, True), (15.0, False)):
        sup.GetInputPort("target_features").FixValue(context, features_value(side))
        assert sup.events(context).target_detected is detected
    sup.GetInputPort("target_features").FixValue(context, features_value(25.0, visible=0.0))
    assert not sup.events(context).target_detected
    sup.GetInputPort("planner_status").FixValue(context, [0.0, float("nan"), 0.0])
    with pytest.raises(ValueError, match="planner_status"):
        sup.events(context)


# -- the terrain phase's turn, the abort's kept pieces, the end of the run ----------------
def test_terrain_phase_turns_to_the_stairs_before_it_walks():
    """Given the trunk's yaw, the terrain reference turns towards terrain_heading at the gain,
    capped, with no forward speed beyond align_stop, full speed within align_full; without
    the yaw, terrain_velocity as it is."""
    cfg = MissionConfig(terrain=True, terrain_velocity=[0.2, 0.0, 0.0], terrain_heading=0.3,
                        terrain_turn_gain=1.0, terrain_max_turn_rate=0.3,
                        terrain_align_full=0.05, terrain_align_stop=0.2)
    logic = MissionLogic(cfg)
    np.testing.assert_allclose(logic.terrain_reference(None), [0.2, 0.0, 0.0])
    np.testing.assert_allclose(logic.terrain_reference(-0.9), [0.0, 0.0, 0.3])  # capped
    np.testing.assert_allclose(logic.terrain_reference(0.2), [0.2 * 0.1 / 0.15, 0.0, 0.1])
    np.testing.assert_allclose(logic.terrain_reference(0.28), [0.2, 0.0, 0.02], atol=1e-12)
    # wrapped: a yaw of 2 pi + 0.3 is on the heading
    np.testing.assert_allclose(logic.terrain_reference(0.3 + 2 * math.pi), [0.2, 0.0, 0.0],
                               atol=1e-12)
    # in the loop (arrived, standing): a yaw that follows the commanded rate reaches the
    # heading, then the robot walks
    st, yaw = logic.initial_state(), -0.6
    events = levels(arrived=[(1.0, INF)])
    vx = []
    for t in ticks(12.0):
        st = logic.step(st, t, events(t), (0.0, 0.0, 0.0), yaw)
        if st.phase == "terrain":
            yaw += st.reference[2] * T
            vx.append((st.reference[0], abs(math.remainder(0.3 - yaw, 2 * math.pi))))
    assert abs(math.remainder(0.3 - yaw, 2 * math.pi)) < 0.01
    assert all(v <= 1e-12 for v, err in vx if err > 0.2 + 0.05)  # no walking while turned
    assert vx[-1][0] == pytest.approx(0.2)


def test_abort_keeps_the_footholds_on_only_if_they_were():
    """keep_on_abort: aborted from the terrain phase (footholds on) the footholds stay on
    with the stand; aborted from the plan phase (footholds off) they stay off."""
    base = dict(terrain=True, terrain_pieces=["velocity", "footholds"],
                servo_pieces=["visual", "footholds"], keep_on_abort=["footholds"])
    logic = MissionLogic(MissionConfig(**base, terrain_timeout=3.0))
    final = run(logic, levels(arrived=[(1.0, INF)]), 6.0)[-1][1]
    assert final.phase == "aborted"
    assert logic.activations(final) == {"vector_field": 0.0, "velocity": 1.0, "footholds": 1.0,
                                        "visual": 0.0}
    logic = MissionLogic(MissionConfig(**base, plan_timeout=3.0))
    final = run(logic, levels(), 6.0)[-1][1]
    assert final.phase == "aborted"
    assert logic.activations(final)["footholds"] == 0.0


def test_the_supervisor_ends_the_run_after_the_mission():
    """end_after: the simulation stops end_after s after done (a termination event, the
    AdvanceTo reason kReachedTerminationCondition); with .inf it runs on."""
    for end_after, stops in ((2.0, True), (INF, False)):
        cfg = MissionConfig(end_after=end_after)
        b = DiagramBuilder()
        sup = b.AddSystem(MissionSupervisor(cfg, focal=CAM.focal, s_star=S_STAR, period=T))
        status = b.AddSystem(zoh([0.0, 1.0, 100.0], [[0, 0, 3], [0, 1, 0], [0, 1, 0]]))
        feats = b.AddSystem(zoh([0.0, 100.0], [marker_features(60.0), marker_features(60.0)]))
        typed = b.AddSystem(AsFeatures())
        b.Connect(feats.get_output_port(), typed.get_input_port())
        b.Connect(status.get_output_port(), sup.GetInputPort("planner_status"))
        b.Connect(typed.get_output_port(), sup.GetInputPort("target_features"))
        sim = Simulator(b.Build())
        result = sim.AdvanceTo(10.0)
        t = sim.get_context().get_time()
        mode = sup.GetOutputPort("mode").Eval(sup.GetMyContextFromRoot(sim.get_context()))
        assert mode.completed
        if stops:
            done = next(tr.t for tr in mode.log if tr.phase_to == "done")
            assert result.reason() == result.ReturnReason.kReachedTerminationCondition
            assert t == pytest.approx(done + end_after)
        else:
            assert t == pytest.approx(10.0)


def test_terrain_monitor_needs_both_feet_standing_on_top():
    from vbdrake.locomotion.systems import SupportPhase
    from vbdrake.mission.supervisor import TerrainMonitor

    mon = TerrainMonitor(0.24, tolerance=0.02)
    double, single = SupportPhase("double", None, 0.0, 0.1, 3), SupportPhase("single", "left",
                                                                             0.1, 0.7, 3)
    top, low = [4.0, 0.1, 0.24, 0.0], [3.8, -0.1, 0.16, 0.0]
    assert mon.on_top(top, top, double)
    assert not mon.on_top(top, low, double)  # one foot still a step below
    assert not mon.on_top(top, [4.2, -0.1, 0.30, 0.0], single)  # a foot in the air
    assert mon.on_top(top, [4.2, -0.1, 0.225, 0.0], double)  # within the tolerance
    context = mon.CreateDefaultContext()
    mon.GetInputPort("left_foot_pose").FixValue(context, top)
    mon.GetInputPort("right_foot_pose").FixValue(context, top)
    mon.GetInputPort("support_phase").FixValue(context, double)
    sim = Simulator(mon, context)
    sim.AdvanceTo(0.15)
    assert mon.get_output_port().Eval(context)[0] == 1.0
    mon.GetInputPort("right_foot_pose").FixValue(context, low)  # latched
    sim.AdvanceTo(0.35)
    assert mon.get_output_port().Eval(context)[0] == 1.0
    with pytest.raises(ValueError, match="top_height"):
        TerrainMonitor(0.0)
