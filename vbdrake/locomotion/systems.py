"""Drake systems of the walking pattern generator and of the reduced (cart-table) plant."""

from __future__ import annotations

import copy
import dataclasses as dc
import math
from typing import ClassVar

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from vbdrake.locomotion.cart_table import lipm_step
from vbdrake.locomotion.constraints import (
    FootstepReachabilityConstraint,
    YawLimitConstraint,
    ZmpSupportConstraint,
)
from vbdrake.locomotion.gait import (
    FootstepPlan,
    GeneratorState,
    References,
    evaluate,
    initial_state,
    mpc_tick,
)
from vbdrake.locomotion.mpc import HerdtMpc, default_yaw_terms
from vbdrake.locomotion.pieces import (
    Activation,
    TickInputs,
    VelocityPiece,
    check_slots,
    merge,
)
from vbdrake.locomotion.terms import FootstepRegularizationTerm, JerkTerm, ZmpCentringTerm
from vbdrake.parameters import WalkingParameters
from vbdrake.values import NamedValue, frozen_array

# The codes of the named vectors (logs only): SupportPhase's ``support``, SwingFootReference's
# ``side``.
PHASE_CODES = {"double": 0.0, "left": 1.0, "right": 2.0}
SIDE_CODES = {None: 0.0, "left": 1.0, "right": 2.0}
SIDES = ("left", "right")


@dc.dataclass(frozen=True, eq=False)
class SupportPhase(NamedValue):
    """The support phase at one time: the :class:`WalkingPatternGenerator`'s ``support_phase``.

    - ``phase``: ``"double"`` or ``"single"`` support;
    - ``support_side``: the stance foot in single support (``"left"`` / ``"right"``), None in
      double support;
    - ``time_in_phase`` (s) since the phase began; ``duration`` (s) of the phase, ``math.inf``
      when open-ended (standing, until a command starts the gait);
    - ``cycle``: the gait cycle (-1 before the first lift-off).

    Named vector (logs): ``support`` (:data:`PHASE_CODES`: 0 double, 1 left, 2 right),
    ``time_in_phase``, ``duration``, ``cycle``.
    """

    phase: str
    support_side: str | None
    time_in_phase: float
    duration: float
    cycle: int

    VECTOR_NAMES: ClassVar[tuple[str, ...]] = ("support", "time_in_phase", "duration", "cycle")

    def __post_init__(self):
        if self.phase not in ("double", "single"):
            raise ValueError(f"SupportPhase: phase 'double' or 'single', got {self.phase!r}")
        if self.phase == "double" and self.support_side is not None:
            raise ValueError(f"SupportPhase: double support has no support side, got "
                             f"{self.support_side!r}")
        if self.phase == "single" and self.support_side not in SIDES:
            raise ValueError(f"SupportPhase: single support on 'left' or 'right', got "
                             f"{self.support_side!r}")

    @classmethod
    def standing(cls) -> SupportPhase:
        """Double support with no end, from t = 0 (the ports' model value)."""
        return cls("double", None, 0.0, math.inf, -1)

    @property
    def stance(self) -> tuple[str, ...]:
        """The feet on the ground: both in double support, the support foot in single."""
        return SIDES if self.phase == "double" else (self.support_side,)

    @property
    def swing_side(self) -> str | None:
        """The foot in the air: the other one in single support, None in double."""
        if self.phase == "double":
            return None
        return "right" if self.support_side == "left" else "left"

    @property
    def is_standing(self) -> bool:
        """Double support with no end: the robot stands until a command."""
        return self.phase == "double" and not math.isfinite(self.duration)

    @property
    def support_code(self) -> float:
        """The named vector's ``support``: 0 double, 1 left, 2 right (:data:`PHASE_CODES`)."""
        return PHASE_CODES["double" if self.phase == "double" else self.support_side]

    def as_vector(self) -> np.ndarray:
        return np.array([self.support_code, self.time_in_phase, self.duration,
                         float(self.cycle)])

    @classmethod
    def from_vector(cls, v) -> SupportPhase:
        side = {code: name for name, code in PHASE_CODES.items()}[float(v[0])]
        return cls("double" if side == "double" else "single",
                   None if side == "double" else side, float(v[1]), float(v[2]), int(v[3]))


@dc.dataclass(frozen=True, eq=False)
class SwingFootReference(NamedValue):
    """The swing foot's reference at one time: the :class:`WalkingPatternGenerator`'s
    ``swing_foot_reference``.

    - ``side``: the swinging foot (``"left"`` / ``"right"``), None when no foot swings;
    - ``pose`` (4,): x, y, z, yaw (world); ``velocity`` (4,), ``acceleration`` (4,): their
      rates. All zero when no foot swings. Read-only arrays.

    Named vector (logs): ``side`` (:data:`SIDE_CODES`: 0 none, 1 left, 2 right), then ``x``,
    ``y``, ``z``, ``yaw``, their rates ``xd`` ... and accelerations ``xdd`` ...
    """

    side: str | None
    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    VECTOR_NAMES: ClassVar[tuple[str, ...]] = (
        "side", "x", "y", "z", "yaw", "xd", "yd", "zd", "yawd", "xdd", "ydd", "zdd", "yawdd")

    def __post_init__(self):
        if self.side not in SIDE_CODES:
            raise ValueError(f"SwingFootReference: side 'left', 'right' or None, got "
                             f"{self.side!r}")
        for name in ("pose", "velocity", "acceleration"):
            object.__setattr__(self, name, frozen_array(getattr(self, name), (4,)))

    @classmethod
    def none(cls) -> SwingFootReference:
        """No foot swings (the ports' model value)."""
        return cls(None, np.zeros(4), np.zeros(4), np.zeros(4))

    def as_vector(self) -> np.ndarray:
        return np.concatenate([[SIDE_CODES[self.side]], self.pose, self.velocity,
                               self.acceleration])

    @classmethod
    def from_vector(cls, v) -> SwingFootReference:
        v = np.asarray(v, float)
        side = {code: name for name, code in SIDE_CODES.items()}[float(v[0])]
        return cls(side, v[1:5], v[5:9], v[9:13])


class WalkingPatternGenerator(LeafSystem):
    """Herdt's linear MPC with automatic footstep placement, as a sampled Drake system.

    Every ``sampling_period`` (T = 0.1 s) it advances the gait, lands or lifts the swing
    foot, and solves the orientation and position QPs from the measured CoM state (closed
    loop) or from its own plan. Between samples, its outputs follow the plan with the first
    jerk held, at whatever rate the rest of the diagram asks for them. Outputs depend on the
    state and time only, so the generator can sit in a loop with Python plants.

    .. pydrake_system::

        name: WalkingPatternGenerator
        input_ports:
        - reference_velocity
        - com_state
        output_ports:
        - com_reference
        - zmp_reference
        - trunk_yaw
        - support_phase
        - left_foot_pose
        - right_foot_pose
        - swing_foot_reference
        - support_foot_pose
        - foot_tilts
        - footsteps

    - ``reference_velocity`` (3): (vx, vy, yaw rate) in the robot frame; all zero stops the
      robot in double support after the step in progress and one more.
    - ``com_state`` (9): measured CoM position, velocity, acceleration (world); position and
      velocity are used. Optional; unconnected (or ``closed_loop=False``), the generator runs
      on its own plan.
    - ``com_reference`` (9): CoM position (z = com height), velocity, acceleration.
    - ``zmp_reference`` (2); ``trunk_yaw`` (3): yaw, rate, acceleration.
    - ``support_phase``: a :class:`SupportPhase` (double or single support, the support
      side, the time in the phase, its duration, the gait cycle).
    - ``left_foot_pose``, ``right_foot_pose`` (4): x, y, z, yaw now (the swing foot moving).
    - ``swing_foot_reference``: a :class:`SwingFootReference` (the swinging side or None, its
      pose (x, y, z, yaw), velocity and acceleration).
    - ``support_foot_pose`` (4): x, y, z, yaw of the foot carrying the ZMP: the stance foot in
      single support; in double support the foot that just landed (it carries the next
      single support), or the middle of both feet when standing.
    - ``foot_tilts`` (4): (roll, pitch) of the left and of the right sole: the tilt of the
      ground under a foot, turning during a swing to the landing ground's (zero on flat
      ground and without a height map).
    - ``footsteps``: a :class:`~vbdrake.locomotion.gait.FootstepPlan` (placed and planned
      footsteps, and the swing in progress: lift-off, landing time and target).

    What a task adds comes in as *pieces* (:mod:`vbdrake.locomotion.pieces`), never as a
    subclass: ``pieces`` (default ``[VelocityPiece()]``) bring their objective terms and
    constraint sets into the one MPC, declare their input ports here (``vector_field``,
    ``features``, ``height_map`` ...), keep their memory in this system's state, and give
    their weights and inputs each tick. Each piece has an input port ``<name>_active``
    (1: > 0.5 active; unconnected: always active) so a supervisor can switch it mid-run.
    Two pieces claiming one slot (the velocity objective, the yaw target, the ZMP-constraint
    variant, the landing heights) is a ValueError at construction naming both, unless they are
    declared ``exclusive`` (groups of piece names never active together, a mission's phases),
    which may share the velocity and yaw-target slots; two of them active at one tick is a
    ValueError naming both.

    The system's Python members are fixed after construction; everything that changes
    during a simulation is in the Context (one abstract state, a
    :class:`~vbdrake.locomotion.gait.GeneratorState`).
    """

    def __init__(self, params: WalkingParameters | None = None, *, pieces=None, exclusive=(),
                 initial_com_xy=(0.0, 0.0), initial_yaw: float = 0.0, closed_loop: bool = True):
        super().__init__()
        self.params = params if params is not None else WalkingParameters()
        self.params.validate()
        self.closed_loop = closed_loop
        self.pieces = tuple(pieces) if pieces is not None else (VelocityPiece(),)
        self.exclusive = tuple(tuple(g) for g in exclusive)
        self.slot_owners = check_slots(self.pieces, exclusive)
        self.mpc = self._build_mpc()
        self._initial = initial_state(self.params, initial_com_xy, initial_yaw)
        for piece in self.pieces:
            self._initial.memory[piece.name] = piece.initial_memory()
            self._initial.active_since[piece.name] = None

        self._reference_port = self.DeclareVectorInputPort("reference_velocity", 3)
        self._com_state_port = self.DeclareVectorInputPort("com_state", 9)
        for piece in self.pieces:
            piece.declare(self)
        self._active_ports = {piece.name: self.DeclareVectorInputPort(f"{piece.name}_active", 1)
                              for piece in self.pieces}
        self._state_index = self.DeclareAbstractState(Value(self._initial))
        T = self.params.sampling_period
        self.DeclarePeriodicUnrestrictedUpdateEvent(T, 0.0, self._update)

        deps = {self.all_state_ticket(), self.time_ticket()}
        self._references_cache = self.DeclareCacheEntry(
            "references", ValueProducer(allocate=lambda: Value[object](None), calc=self._calc_references),
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("com_reference", 9, self._calc_com, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("zmp_reference", 2, self._calc_zmp, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("trunk_yaw", 3, self._calc_yaw, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "support_phase", lambda: Value[object](SupportPhase.standing()), self._calc_phase,
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("left_foot_pose", 4, self._calc_left,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("right_foot_pose", 4, self._calc_right,
                                     prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "swing_foot_reference", lambda: Value[object](SwingFootReference.none()),
            self._calc_swing, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("support_foot_pose", 4, self._calc_support_pose,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("foot_tilts", 4, self._calc_tilts, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "footsteps", lambda: Value(FootstepPlan([], [])), self._calc_footsteps,
            prerequisites_of_calc={self.all_state_ticket()})

    def _build_mpc(self) -> HerdtMpc:
        """The one MPC with every piece's terms and constraint sets. Order: the jerk, the
        ``velocity`` owner's first term, ZMP centring, footstep regularization, then the other
        terms piece by piece; the ``zmp_constraint`` owner's set (default the margin-shrunk
        soles), reachability, then the pieces' sets. The orientation QP: yaw rate, yaw angle,
        yaw jerk, foot yaw (their weights the ``yaw_target`` owner's per tick), the yaw limits,
        then the pieces'."""
        p = self.params
        # the first velocity owner's first term goes second, as in eq. 3.14; the ZMP
        # constraint has one owner at most
        velocity = (self.slot_owners.get("velocity") or [None])[0]
        zmp = (self.slot_owners.get("zmp_constraint") or [None])[0]
        vterms = velocity.position_terms(p) if velocity is not None else []
        terms = [JerkTerm(p.jerk_weight), *vterms[:1], ZmpCentringTerm(p.zmp_weight),
                 FootstepRegularizationTerm(), *vterms[1:]]
        zsets = zmp.constraint_sets(p) if zmp is not None else []
        csets = [zsets[0] if zsets else ZmpSupportConstraint(), FootstepReachabilityConstraint(),
                 *zsets[1:]]
        yaw_terms = default_yaw_terms(p)
        yaw_sets = [YawLimitConstraint()]
        by = {}  # binding name -> (piece, the binding), of the pieces' own bindings

        def add(out, piece, items):
            for b in items:
                prev = by.get(b.name)
                if prev is not None and self._shared(prev, (piece, b)):
                    continue  # one binding, used by whichever of them is active
                by.setdefault(b.name, (piece, b))
                out.append(b)

        if velocity is not None:
            for b in vterms:
                by.setdefault(b.name, (velocity, b))
        for piece in self.pieces:
            if piece is not velocity:
                add(terms, piece, piece.position_terms(p))
            if piece is not zmp:
                add(csets, piece, piece.constraint_sets(p))
            add(yaw_terms, piece, piece.yaw_terms(p))
            add(yaw_sets, piece, piece.yaw_constraint_sets(p))
        self._piece_bindings = {}
        for piece in self.pieces:  # what to switch off with each piece
            own = (piece.position_terms(p) + piece.constraint_sets(p) + piece.yaw_terms(p)
                   + piece.yaw_constraint_sets(p))
            self._piece_bindings[piece.name] = frozenset(b.name for b in own)
        return HerdtMpc(p, terms, csets, yaw_terms, yaw_sets,
                        relax_soft=any(piece.relax_soft for piece in self.pieces))

    def _shared(self, first, second) -> bool:
        """Two pieces' bindings of one name are one binding when the pieces are exclusive
        (never active together) and the bindings alike (same type and settings: a velocity
        term each, the VelocityPiece's and the servo's damping); otherwise both are kept (and
        the QP refuses two of one name)."""
        (pa, a), (pb, b) = first, second
        apart = any({pa.name, pb.name} <= set(g) for g in self.exclusive)
        return apart and type(a) is type(b) and vars(a) == vars(b)

    # -- ports ---------------------------------------------------------------------------
    def get_reference_velocity_input_port(self):
        return self._reference_port

    def get_com_state_input_port(self):
        return self._com_state_port

    def get_active_input_port(self, piece_name: str):
        """The ``<piece_name>_active`` input (1: > 0.5 on)."""
        return self._active_ports[piece_name]

    def piece(self, name: str):
        """The piece of that name."""
        for piece in self.pieces:
            if piece.name == name:
                return piece
        raise KeyError(f"no piece named {name!r} (pieces: {', '.join(p.name for p in self.pieces)})")

    def generator_state(self, context) -> GeneratorState:
        """The generator's state (read-only view) in a context of this system."""
        return context.get_abstract_state(self._state_index).get_value()

    def piece_memory(self, context, name: str):
        """What the piece ``name`` remembers, in a context of this system."""
        return self.generator_state(context).memory[name]

    # -- update --------------------------------------------------------------------------
    def is_active(self, context, piece) -> bool:
        port = self._active_ports[piece.name]
        if not port.HasValue(context):
            return True
        value = float(port.Eval(context)[0])
        if value != value:
            raise ValueError(f"WalkingPatternGenerator: {piece.name}_active is NaN")
        return value > 0.5

    def _update(self, context, state):
        st: GeneratorState = copy.deepcopy(self.generator_state(context))
        t = context.get_time()
        ref = np.asarray(self._reference_port.Eval(context), float)
        if not np.all(np.isfinite(ref)):
            raise ValueError(f"WalkingPatternGenerator: reference_velocity is not finite: {ref}")
        measured, com = None, None
        if self._com_state_port.HasValue(context):
            com = np.asarray(self._com_state_port.Eval(context), float)
            if not np.all(np.isfinite(com)):
                raise ValueError(f"WalkingPatternGenerator: com_state is not finite: {com}")
            if self.closed_loop:
                measured = (com[0:2], com[3:5])  # position and velocity; acceleration from the ZMP
        inputs = TickInputs(t, self.generator_state(context), ref, com)
        contributions, inactive, active = {}, set(), set()
        for piece in self.pieces:
            if not self.is_active(context, piece):
                st.active_since[piece.name] = None
                inactive |= self._piece_bindings[piece.name]
                continue
            active |= self._piece_bindings[piece.name]  # a shared binding stays on
            if st.active_since.get(piece.name) is None:
                st.active_since[piece.name] = t
            c = piece.tick(self, context, inputs, st.memory.get(piece.name),
                           Activation(st.active_since[piece.name]))
            st.memory[piece.name] = c.memory
            contributions[piece.name] = c
        kw = merge(contributions, self.slot_owners, self.params.horizon)
        st.last_weights = dict(kw["weights"])
        mpc_tick(st, self.mpc, t, ref, measured, inactive=frozenset(inactive - active), **kw)
        state.get_mutable_abstract_state(self._state_index).set_value(st)

    # -- outputs -------------------------------------------------------------------------
    def _calc_references(self, context, value) -> None:
        value.set_value(evaluate(self.generator_state(context), self.params, context.get_time()))

    def references(self, context) -> References:
        """Every reference at the context's time (a cache entry of the context)."""
        return self._references_cache.Eval(context)

    def _calc_com(self, context, out: BasicVector):
        out.SetFromVector(self.references(context).com)

    def _calc_zmp(self, context, out):
        out.SetFromVector(self.references(context).zmp)

    def _calc_yaw(self, context, out):
        out.SetFromVector(self.references(context).yaw)

    def _calc_phase(self, context, out):
        r = self.references(context)
        st = self.generator_state(context)
        out.set_value(SupportPhase(r.phase, r.support_side, r.time_in_phase, r.phase_duration,
                                   st.schedule.cycle_at(context.get_time())))

    def _calc_left(self, context, out):
        out.SetFromVector(self.references(context).feet["left"])

    def _calc_right(self, context, out):
        out.SetFromVector(self.references(context).feet["right"])

    def _calc_swing(self, context, out):
        r = self.references(context)
        out.set_value(SwingFootReference.none() if r.swing is None
                      else SwingFootReference(*r.swing))

    def _calc_tilts(self, context, out):
        t = self.references(context).tilts
        out.SetFromVector([*t["left"], *t["right"]])

    def _calc_support_pose(self, context, out):
        r = self.references(context)
        st = self.generator_state(context)
        if r.phase == "single":
            out.SetFromVector(r.feet[r.support_side])
        elif st.schedule.is_standing(context.get_time()):
            left, right = np.array(r.feet["left"]), np.array(r.feet["right"])
            yaw = math.atan2(math.sin(left[3]) + math.sin(right[3]),
                             math.cos(left[3]) + math.cos(right[3]))
            out.SetFromVector([*(0.5 * (left[:3] + right[:3])), yaw])
        else:  # double support while walking: the foot that landed last
            last = st.placed[-1]
            out.SetFromVector(r.feet[last.side])

    def _calc_footsteps(self, context, out):
        st = self.generator_state(context)
        sw = st.swing
        swing = None if sw is None else (sw.side, sw.t_lift, sw.t_land, tuple(sw.start),
                                         tuple(sw.target))
        # the history's copy shares its frozen part (History): constant cost however long
        out.set_value(FootstepPlan(copy.deepcopy(st.placed), copy.deepcopy(st.planned), swing))


class CartTablePlant(LeafSystem):
    """The reduced robot: a linear inverted pendulum integrated exactly at the control rate.

    The robot sets its ZMP (the centre of pressure of the contact forces); an external force
    pushes the CoM: x_ddot = omega^2 (x - p) + f / m per horizontal axis, p and f held over
    each ``time_step`` (exact integration, no discretization error for held inputs).

    .. pydrake_system::

        name: CartTablePlant
        input_ports:
        - zmp
        - external_force
        output_ports:
        - com_state
        - zmp

    - ``zmp`` (2): the commanded ZMP (the generator's ``zmp_reference``).
    - ``external_force`` (2): a push on the CoM in N (optional, zero when unconnected).
    - ``com_state`` (9): position (z = com height), velocity, and the acceleration at t+
      under the ZMP and force applied now (direct feedthrough from the inputs; the generator's
      outputs depend on its state only, so the loop has no algebraic cycle).
    - ``zmp`` (2): the ZMP applied from now to the next step (the input, validated).
    """

    def __init__(self, params: WalkingParameters | None = None, time_step: float = 0.005,
                 initial_com_xy=(0.0, 0.0)):
        super().__init__()
        self.params = params if params is not None else WalkingParameters()
        self.params.validate()
        if not (math.isfinite(time_step) and time_step > 0):
            raise ValueError(f"CartTablePlant: time_step must be positive, got {time_step!r}")
        self.time_step = time_step
        self._zmp_port = self.DeclareVectorInputPort("zmp", 2)
        self._force_port = self.DeclareVectorInputPort("external_force", 2)
        x0, y0 = initial_com_xy
        self._state_index = self.DeclareDiscreteState(np.array([x0, y0, 0.0, 0.0]))  # x, y, xd, yd
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareVectorOutputPort("com_state", 9, self._calc_com)
        self.DeclareVectorOutputPort("zmp", 2, self._calc_zmp)

    def get_zmp_input_port(self):
        return self._zmp_port

    def get_external_force_input_port(self):
        return self._force_port

    def set_com_position(self, context, xy) -> None:
        """Place the CoM at rest over (x, y)."""
        context.SetDiscreteState(self._state_index, np.array([xy[0], xy[1], 0.0, 0.0]))

    def _inputs(self, context):
        p = np.asarray(self._zmp_port.Eval(context), float)
        if not np.all(np.isfinite(p)):
            raise ValueError(f"CartTablePlant: zmp input is not finite: {p}")
        f = (np.asarray(self._force_port.Eval(context), float)
             if self._force_port.HasValue(context) else np.zeros(2))
        return p, f / self.params.mass

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state_index).get_value()
        p, f_over_m = self._inputs(context)
        x, xd = lipm_step(s[0:2], s[2:4], p, f_over_m, self.params.omega, self.time_step)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(np.concatenate([x, xd]))

    def _calc_com(self, context, out):
        s = context.get_discrete_state(self._state_index).get_value()
        p, f_over_m = self._inputs(context)
        xdd = self.params.omega ** 2 * (s[0:2] - p) + f_over_m
        h = self.params.com_height
        out.SetFromVector([s[0], s[1], h, s[2], s[3], 0.0, xdd[0], xdd[1], 0.0])

    def _calc_zmp(self, context, out):
        out.SetFromVector(self._inputs(context)[0])
