"""The mission's switching logic: plan (ch. 5), cross the terrain (ch. 6), servo (ch. 4).

Phases, in order: ``plan`` (the planner's vector field drives the generator), ``terrain``
(optional: the velocity task walks straight over the stairs or the board, on the footholds of
the height map), ``servo`` (the coupled visual servo to the final pose), then ``done``; or
``aborted``, the safe stand, when a phase outlives its timeout.

Events (levels, sampled every tick): ``arrived`` (the planner's status says arrived at its
goal region), ``target_detected`` (the servo's target marker in the image, its mean side at
least ``min_target_pixels``), ``terrain_crossed`` (the terrain phase's end), ``servo_converged``
(the feature error below ``converged_error``).

The rules (:class:`MissionLogic`, no Drake):

- A phase ends on its exit event: plan on ``arrived``, terrain on ``terrain_crossed``, servo
  on ``servo_converged``. The servo phase is entered only with the target detected: a phase
  whose exit event has come while the target has not is *holding*: its pieces stay on, its
  reference velocity ramps to zero (the robot stands), until the target is seen or the
  phase's timeout.
- Early events are remembered: an event seen before its phase is due (the target detected
  during the plan, the terrain's end seen before the terrain phase) is latched and applied
  when its phase comes, at the tick it becomes due. The one exception is ``servo_converged``,
  a state of the servo (the features near the goal's), which counts only during the servo
  phase. Events that come late are applied when they come; repeated or held events are
  idempotent (a latched event stays latched; the planner's ``arrived`` is itself latched).
- Perception events (``target_detected``, ``servo_converged``) count once seen on
  ``confirm_ticks`` consecutive ticks (a single-frame misdetection does not switch the
  mission); ``arrived`` and ``terrain_crossed`` count at once.
- At most one transition per tick: a piece switched on at a tick ramps from that tick
  (the generator's ``Activation.since``), so a remembered event never skips a phase's
  start.
- Timeouts (``plan_timeout`` ...): a phase, holding included, that lasts longer ends in
  ``aborted``: the mission is not completed, every task piece is off but ``stand_piece`` (the
  velocity piece), whose reference ramps to zero: the robot stops in double support; the
  pieces of ``keep_on_abort`` stay on if the phase it aborted from had them on (the
  footholds, which own the landing heights: switched off on a stair, the last steps would
  aim at z = 0).
- ``done`` keeps the servo's pieces on (the servo stands and holds its pose) with a zero
  reference: completing the mission changes nothing the robot does.

The terrain phase walks ``terrain_velocity``; given the trunk's yaw (``step``'s ``yaw``, the
system's ``trunk_yaw`` input), it first turns to ``terrain_heading`` (the direction of the
stairs): the yaw rate ``terrain_turn_gain`` times the heading error (at most
``terrain_max_turn_rate``), the forward speed scaled from 1 to 0 as the error grows from
``terrain_align_full`` to ``terrain_align_stop``.

What the supervisor guarantees about smoothness: the activations change only at its ticks
and at most once per tick; the reference velocity it outputs (the planner's command in the
plan phase, ``terrain_velocity`` in the terrain phase, zero otherwise) changes per tick by at
most ``max_acceleration * period`` in (vx, vy) (the norm) and ``max_yaw_acceleration *
period`` in the yaw rate, into a phase and into the safe stand alike (a command already within
those limits passes unchanged). The continuity of the yaw reference across a switch (the
``yaw_target`` slot changing owner, the vector field's heading to the servo's Theta^0) and
of the pieces' own terms is the pieces' job: each ramps in from its activation
(``VisualServoPiece.ramp``), and the generator's yaw and CoM states are continuous.

:class:`MissionSupervisor` is the LeafSystem around it: the events from its input ports, the
:class:`MissionState` in the Context, updated every ``period``, outputs from the state only.
"""

from __future__ import annotations

import csv
import dataclasses as dc
import math
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from vbdrake.mission.config import MissionConfig  # noqa: F401 (its config, re-exported)
from vbdrake.servo.features import FeatureMeasurement

PHASES = ("plan", "terrain", "servo", "done", "aborted")
EVENTS = ("arrived", "target_detected", "terrain_crossed", "servo_converged")
EXIT_EVENT = {"plan": "arrived", "terrain": "terrain_crossed", "servo": "servo_converged"}
PERCEPTION_EVENTS = ("target_detected", "servo_converged")
TERMINAL = ("done", "aborted")


@dc.dataclass(frozen=True)
class Events:
    """The events as sampled at one tick (levels: True while the condition holds)."""

    arrived: bool = False
    target_detected: bool = False
    terrain_crossed: bool = False
    servo_converged: bool = False


@dc.dataclass(frozen=True)
class Transition:
    """One row of ``events.csv``: at ``t`` the mission went from ``phase_from`` to
    ``phase_to`` because of ``cause`` (``start`` for the first row)."""

    t: float
    phase_from: str
    phase_to: str
    cause: str


@dc.dataclass(frozen=True)
class MissionState:
    """The supervisor's state (a value: never changed in place). ``seen``: the latched events
    and the time each was first confirmed; ``streak``: consecutive ticks each event has been
    seen; ``reference``: the reference velocity output; ``log``: the transitions so far."""

    phase: str = "plan"
    since: float = 0.0
    holding: bool = False
    seen: tuple = ()  # ((event, t_first), ...)
    streak: tuple = ()  # ((event, ticks), ...)
    reference: tuple = (0.0, 0.0, 0.0)
    log: tuple = (Transition(0.0, "", "plan", "start"),)

    def has_seen(self, event: str) -> bool:
        return any(e == event for e, _ in self.seen)


@dc.dataclass(frozen=True)
class MissionMode:
    """The ``mode`` output: the phase and since when; ``holding`` (the phase's exit event came,
    waiting for the target); ``completed`` (done) and ``aborted`` (a timeout: the safe stand);
    the pieces on; the reference velocity output; the events seen and when; the transitions
    (``events.csv``'s rows)."""

    phase: str
    since: float
    holding: bool
    completed: bool
    aborted: bool
    active: tuple
    reference: tuple
    seen: tuple
    log: tuple


def slew(previous, target, max_linear: float, max_angular: float) -> np.ndarray:
    """``target`` approached from ``previous`` (vx, vy, yaw rate) by at most ``max_linear`` in
    (vx, vy) (the norm of the change) and ``max_angular`` in the yaw rate."""
    prev, goal = np.asarray(previous, float), np.asarray(target, float)
    d = goal - prev
    n = float(np.hypot(d[0], d[1]))
    if n > max_linear:
        d[:2] *= max_linear / n
    d[2] = min(max_angular, max(-max_angular, d[2]))
    return prev + d


class MissionLogic:
    """The switching rules of the module doc on a :class:`MissionState` (no Drake): one
    :meth:`step` per tick of ``period`` s."""

    def __init__(self, config: MissionConfig | None = None, period: float = 0.1):
        self.config = config if config is not None else MissionConfig()
        self.config.validate()
        from vbdrake import validation as v

        v.number("MissionLogic: period", period, 0.001, 10.0, unit="s")
        self.period = float(period)

    def initial_state(self) -> MissionState:
        return MissionState()

    def next_phase(self, phase: str) -> str:
        order = self.config.phases()
        return order[order.index(phase) + 1]

    def step(self, st: MissionState, t: float, events: Events, planner_command=(0.0, 0.0, 0.0),
             yaw: float | None = None) -> MissionState:
        """The state after the tick at time ``t`` with the events sampled then, the
        planner's command (the plan phase's reference) and the trunk's ``yaw`` (None: the
        terrain phase walks ``terrain_velocity`` as it is)."""
        cfg = self.config
        # the events: streaks, then latched once confirmed
        streak = dict(st.streak)
        seen = dict(st.seen)
        for name in EVENTS:
            n = streak.get(name, 0) + 1 if getattr(events, name) else 0
            streak[name] = n
            need = cfg.confirm_ticks if name in PERCEPTION_EVENTS else 1
            if n >= need and name not in seen:
                if name == "servo_converged" and st.phase != "servo":
                    continue  # a state of the servo, not remembered from before it
                seen[name] = float(t)
        phase, since, holding, log = st.phase, st.since, st.holding, st.log
        if phase not in TERMINAL:
            moved = False
            if EXIT_EVENT[phase] in seen:
                nxt = self.next_phase(phase)
                guard = "target_detected" if nxt == "servo" else None
                if guard is None or guard in seen:
                    cause = EXIT_EVENT[phase] if guard is None else f"{EXIT_EVENT[phase]}, {guard}"
                    log += (Transition(float(t), phase, nxt, cause),)
                    phase, since, holding, moved = nxt, float(t), False, True
                else:
                    holding = True
            # an event in the tick of the deadline is in time
            if not moved and t - since >= cfg.timeout(phase) - 1e-9:
                log += (Transition(float(t), phase, "aborted",
                                   f"timeout ({phase} {cfg.timeout(phase):g} s)"),)
                phase, since, holding = "aborted", float(t), False
        if phase == "plan" and not holding:
            target = np.asarray(planner_command, float)
        elif phase == "terrain" and not holding:
            target = self.terrain_reference(yaw)
        else:
            target = np.zeros(3)
        ref = slew(st.reference, target, cfg.max_acceleration * self.period,
                   cfg.max_yaw_acceleration * self.period)
        return MissionState(phase, since, holding, tuple(seen.items()), tuple(streak.items()),
                            tuple(float(v) for v in ref), log)

    def terrain_reference(self, yaw: float | None) -> np.ndarray:
        """The terrain phase's reference velocity: ``terrain_velocity``, turning first to
        ``terrain_heading`` when the trunk's ``yaw`` is given (module doc)."""
        cfg = self.config
        v = np.asarray(cfg.terrain_velocity, float).copy()
        if yaw is None:
            return v
        err = math.remainder(cfg.terrain_heading - float(yaw), 2 * math.pi)
        scale = min(1.0, max(0.0, (cfg.terrain_align_stop - abs(err))
                             / (cfg.terrain_align_stop - cfg.terrain_align_full)))
        v[:2] *= scale
        v[2] += min(cfg.terrain_max_turn_rate, max(-cfg.terrain_max_turn_rate,
                                                   cfg.terrain_turn_gain * err))
        return v

    def active(self, st: MissionState) -> tuple:
        """The pieces on in the state's phase (with ``always_active``; aborted, with those of
        ``keep_on_abort`` the phase it aborted from had on)."""
        cfg = self.config
        kept = []
        if st.phase == "aborted" and cfg.keep_on_abort:
            was = st.log[-1].phase_from if st.log else ""
            on = cfg.phase_pieces(was) if was in PHASES else ()
            kept = [p for p in cfg.keep_on_abort if p in on]
        return tuple(dict.fromkeys([*cfg.phase_pieces(st.phase), *cfg.always_active, *kept]))

    def activations(self, st: MissionState) -> dict:
        """piece name -> 1.0 (on) / 0.0 (off), for the generator's ``<piece>_active`` ports."""
        on = set(self.active(st))
        return {name: float(name in on) for name in self.config.piece_names()}

    def mode(self, st: MissionState) -> MissionMode:
        return MissionMode(st.phase, st.since, st.holding, st.phase == "done",
                           st.phase == "aborted", self.active(st), st.reference, st.seen, st.log)


def check_phase_slots(config: MissionConfig, pieces) -> None:
    """Every piece the mission switches is among ``pieces`` (the generator's), and in every
    phase the pieces on claim each slot at most once (the generator's slots have one owner a
    tick); a ValueError naming the phase and both pieces otherwise."""
    by_name = {p.name: p for p in pieces}
    missing = [n for n in config.piece_names() if n not in by_name]
    if missing:
        raise ValueError(f"mission: no piece named {', '.join(map(repr, missing))} among the "
                         f"generator's ({', '.join(by_name)})")
    logic = MissionLogic(config)
    for phase in (*config.phases(), "aborted"):
        owners: dict = {}
        for name in logic.active(MissionState(phase=phase)):
            for slot in by_name[name].slots:
                if slot in owners:
                    raise ValueError(f"mission: in the {phase} phase pieces {owners[slot]!r} and "
                                     f"{name!r} both claim the {slot!r} slot")
                owners[slot] = name


def write_events_csv(path, log) -> None:
    """``events.csv``: t, phase_from, phase_to, cause, one row per transition."""
    with open(Path(path), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "phase_from", "phase_to", "cause"])
        for tr in log:
            w.writerow([f"{tr.t:.3f}", tr.phase_from, tr.phase_to, tr.cause])


def marker_side_pixels(s, focal: float) -> float:
    """The mean side (px) of the quadrilateral of the corners s (4, 2), normalized
    coordinates, for a camera of focal length ``focal`` px."""
    s = np.asarray(s, float).reshape(4, 2)
    return float(np.mean(np.linalg.norm(s - np.roll(s, -1, axis=0), axis=1)) * focal)


# ----------------------------------------------------------------------------------------
# The LeafSystem
# ----------------------------------------------------------------------------------------
class MissionSupervisor(LeafSystem):
    """The mission's phases as a Drake system (the rules: :class:`MissionLogic`).

    .. pydrake_system::

        name: MissionSupervisor
        input_ports:
        - planner_status
        - planner_command
        - target_features
        - terrain_crossed
        - trunk_yaw
        output_ports:
        - mode
        - reference_velocity
        - status
        - <piece>_active ...

    Inputs (each optional; unconnected, its events never come and its command is zero):

    - ``planner_status`` (3): :class:`~vbdrake.planning.systems.PlannerVectorField`'s
      [sub-goal, arrived, mode]: ``arrived`` while status[1] > 0.5.
    - ``planner_command`` (3): the planner's ``command``, the reference velocity of the plan
      phase.
    - ``target_features``: the servo's :class:`~vbdrake.servo.features.FeatureMeasurement`
      (the FeatureEstimator's ``features``): ``target_detected`` while visible with the
      marker's mean side at least ``min_target_pixels`` (:func:`marker_side_pixels` at
      ``focal``); ``servo_converged`` while visible with ||s - s_star|| < ``converged_error``
      (never without ``s_star``).
    - ``terrain_crossed`` (1): > 0.5 once the terrain is crossed.
    - ``trunk_yaw`` (3): the generator's trunk yaw (yaw, rate, acceleration): the terrain
      phase turns to ``terrain_heading`` first (unconnected: it walks ``terrain_velocity``).

    Outputs, from the state only (no direct feedthrough: the supervisor may sit in a loop):

    - ``mode``: a :class:`MissionMode`.
    - ``reference_velocity`` (3): the ramped reference for the generator's
      ``reference_velocity``.
    - ``status`` (3): [index of the phase in :data:`PHASES`, completed, aborted] (a vector
      to log).
    - ``<piece>_active`` (1) per piece of :meth:`MissionConfig.piece_names`: 1 on, 0 off, for
      the generator's ``<piece>_active`` inputs.

    The :class:`MissionState` is the system's abstract state, updated every ``period`` at
    ``offset``. To pass the planner's command through in the same tick, run the supervisor
    after the planner's update and before the generator's (the planner at ``T -
    control_period``, the generator at multiples of T: ``offset = T - control_period / 2``);
    at the generator's own times it reads the command a tick late.

    ``end_after`` (config) finite: the update ``end_after`` s after the mission is done or
    aborted ends the simulation (``EventStatus.ReachedTermination``: ``Simulator.AdvanceTo``
    returns early, the run writes its files as at the end of its duration).
    """

    def __init__(self, config: MissionConfig | None = None, *, focal: float,
                 s_star=None, period: float = 0.1, offset: float = 0.0):
        super().__init__()
        self.logic = MissionLogic(config, period)
        self.config = self.logic.config
        from vbdrake import validation as v

        v.positive("MissionSupervisor: focal", focal, 1e5, unit="px")
        v.number("MissionSupervisor: offset", offset, 0.0, 10.0, unit="s")
        self.focal = float(focal)
        self.s_star = None if s_star is None else np.asarray(s_star, float).reshape(8)
        self.period, self.offset = float(period), float(offset)
        self._status_in = self.DeclareVectorInputPort("planner_status", 3)
        self._command_in = self.DeclareVectorInputPort("planner_command", 3)
        self._features_in = self.DeclareAbstractInputPort(
            "target_features", Value[object](FeatureMeasurement.lost()))
        self._terrain_in = self.DeclareVectorInputPort("terrain_crossed", 1)
        self._yaw_in = self.DeclareVectorInputPort("trunk_yaw", 3)
        self._state = self.DeclareAbstractState(Value(self.logic.initial_state()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, self.offset, self._update)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "mode", lambda: Value(self.logic.mode(self.logic.initial_state())), self._calc_mode,
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("reference_velocity", 3, self._calc_reference,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("status", 3, self._calc_status, prerequisites_of_calc=deps)
        self._active_out = {}
        for name in self.config.piece_names():
            self._active_out[name] = self.DeclareVectorOutputPort(
                f"{name}_active", 1,
                lambda context, out, name=name: out.SetFromVector(
                    [self.logic.activations(self.mission_state(context))[name]]),
                prerequisites_of_calc=deps)

    def get_active_output_port(self, piece_name: str):
        """The ``<piece_name>_active`` output."""
        return self._active_out[piece_name]

    def mission_state(self, context) -> MissionState:
        return context.get_abstract_state(self._state).get_value()

    # -- the events from the inputs -------------------------------------------------------
    def _input(self, port, context, default):
        if not port.HasValue(context):
            return np.asarray(default, float)
        v = np.asarray(port.Eval(context), float)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"MissionSupervisor: {port.get_name()} is not finite: {v}")
        return v

    def events(self, context) -> Events:
        """The events as the inputs show them now."""
        status = self._input(self._status_in, context, np.zeros(3))
        f = (self._features_in.Eval(context) if self._features_in.HasValue(context)
             else FeatureMeasurement.lost())
        s = f.s.reshape(-1)
        if f.visible and not np.all(np.isfinite(s)):
            raise ValueError(f"MissionSupervisor: target_features are not finite: {s}")
        crossed = self._input(self._terrain_in, context, np.zeros(1))
        visible = bool(f.visible)
        detected = (visible and marker_side_pixels(s, self.focal)
                    >= self.config.min_target_pixels)
        converged = (visible and self.s_star is not None
                     and float(np.linalg.norm(s - self.s_star)) < self.config.converged_error)
        return Events(arrived=bool(status[1] > 0.5), target_detected=detected,
                      terrain_crossed=bool(crossed[0] > 0.5), servo_converged=converged)

    def _update(self, context, state):
        command = self._input(self._command_in, context, np.zeros(3))
        yaw = (float(self._input(self._yaw_in, context, np.zeros(3))[0])
               if self._yaw_in.HasValue(context) else None)
        t = context.get_time()
        new = self.logic.step(self.mission_state(context), t, self.events(context), command, yaw)
        state.get_mutable_abstract_state(self._state).set_value(new)
        if new.phase in TERMINAL and t - new.since >= self.config.end_after - 1e-9:
            return EventStatus.ReachedTermination(
                self, f"mission {new.phase} {self.config.end_after:g} s ago")
        return EventStatus.Succeeded()

    # -- outputs ---------------------------------------------------------------------------
    def _calc_mode(self, context, out):
        out.set_value(self.logic.mode(self.mission_state(context)))

    def _calc_reference(self, context, out: BasicVector):
        out.SetFromVector(self.mission_state(context).reference)

    def _calc_status(self, context, out: BasicVector):
        st = self.mission_state(context)
        out.SetFromVector([float(PHASES.index(st.phase)), float(st.phase == "done"),
                           float(st.phase == "aborted")])


class TerrainMonitor(LeafSystem):
    """The terrain phase's end from the robot's own footsteps: ``crossed`` (latched) once both
    feet stand (the generator's double support) at least ``top_height - tolerance`` high,
    the heights the footholds gave their landings from the reconstructed map (the stairs'
    top, ``count * rise``, is the layout's).

    .. pydrake_system::

        name: TerrainMonitor
        input_ports: [left_foot_pose, right_foot_pose, support_phase]
        output_ports: [crossed]

    ``left_foot_pose``, ``right_foot_pose`` (4): the generator's (x, y, z, yaw);
    ``support_phase``: its :class:`~vbdrake.locomotion.systems.SupportPhase`. ``crossed`` (1):
    1 from the first update that saw it, from the state (no feedthrough).
    """

    def __init__(self, top_height: float, tolerance: float = 0.02, period: float = 0.1,
                 offset: float = 0.0):
        super().__init__()
        from vbdrake.locomotion.systems import SupportPhase

        if not (math.isfinite(top_height) and top_height > 0):
            raise ValueError(f"TerrainMonitor: top_height must be positive, got {top_height!r}")
        self.top_height, self.tolerance = float(top_height), float(tolerance)
        self._left = self.DeclareVectorInputPort("left_foot_pose", 4)
        self._right = self.DeclareVectorInputPort("right_foot_pose", 4)
        self._phase = self.DeclareAbstractInputPort("support_phase",
                                                    Value[object](SupportPhase.standing()))
        self._crossed = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        self.DeclareStateOutputPort("crossed", self._crossed)

    def on_top(self, left, right, phase) -> bool:
        """Both feet on the ground at the top's height."""
        z = min(float(left[2]), float(right[2]))
        return phase.phase == "double" and z >= self.top_height - self.tolerance

    def _update(self, context, discrete_state):
        if context.get_discrete_state(self._crossed).get_value()[0] > 0.5:
            return
        if self.on_top(self._left.Eval(context), self._right.Eval(context),
                       self._phase.Eval(context)):
            discrete_state.get_mutable_vector(self._crossed).SetFromVector([1.0])
