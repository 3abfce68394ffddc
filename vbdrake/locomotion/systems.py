"""Drake systems of the walking pattern generator and of the reduced (cart-table) plant."""

from __future__ import annotations

import copy
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from vbdrake.locomotion.cart_table import lipm_step
from vbdrake.locomotion.gait import (
    FootstepPlan,
    GeneratorState,
    References,
    evaluate,
    initial_state,
    mpc_tick,
)
from vbdrake.locomotion.herdt import HerdtMpc
from vbdrake.parameters import WalkingParameters

PHASE_CODES = {"double": 0.0, "left": 1.0, "right": 2.0}
SIDE_CODES = {None: 0.0, "left": 1.0, "right": 2.0}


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
    - ``support_phase`` (4): [0 double / 1 left / 2 right support, time in phase, phase
      duration (-1 when open-ended), gait cycle].
    - ``left_foot_pose``, ``right_foot_pose`` (4): x, y, z, yaw now (the swing foot moving).
    - ``swing_foot_reference`` (13): [side 0 none / 1 left / 2 right, pose (4), velocity (4),
      acceleration (4)] with pose (x, y, z, yaw).
    - ``support_foot_pose`` (4): x, y, z, yaw of the foot carrying the ZMP: the stance foot in
      single support; in double support the foot that just landed (it carries the next
      single support), or the middle of both feet when standing.
    - ``foot_tilts`` (4): (roll, pitch) of the left and of the right sole: the tilt of the
      ground under a foot, turning during a swing to the landing ground's (zero on flat
      ground and without a height map).
    - ``footsteps``: a :class:`~vbdrake.locomotion.gait.FootstepPlan` (placed and planned
      footsteps, and the swing in progress: lift-off, landing time and target).

    Extra objective terms and constraint sets (the visual and vector-field terms) are passed
    to the underlying :class:`~vbdrake.locomotion.herdt.HerdtMpc`; their inputs come in
    through ``extras_fn(context) -> dict`` (a system deriving from this one declares the
    ports it needs and overrides :meth:`mpc_extras`).
    """

    def __init__(self, params: WalkingParameters | None = None, *, initial_com_xy=(0.0, 0.0),
                 initial_yaw: float = 0.0, closed_loop: bool = True, position_terms=None,
                 constraint_sets=None, yaw_terms=None, yaw_constraint_sets=None):
        super().__init__()
        self.params = params if params is not None else WalkingParameters()
        self.params.validate()
        self.closed_loop = closed_loop
        self.mpc = HerdtMpc(self.params, position_terms, constraint_sets, yaw_terms,
                            yaw_constraint_sets)
        self._initial = initial_state(self.params, initial_com_xy, initial_yaw)

        self._reference_port = self.DeclareVectorInputPort("reference_velocity", 3)
        self._com_state_port = self.DeclareVectorInputPort("com_state", 9)
        self._state_index = self.DeclareAbstractState(Value(self._initial))
        T = self.params.sampling_period
        self.DeclarePeriodicUnrestrictedUpdateEvent(T, 0.0, self._update)

        deps = {self.all_state_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort("com_reference", 9, self._calc_com, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("zmp_reference", 2, self._calc_zmp, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("trunk_yaw", 3, self._calc_yaw, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("support_phase", 4, self._calc_phase,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("left_foot_pose", 4, self._calc_left,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("right_foot_pose", 4, self._calc_right,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("swing_foot_reference", 13, self._calc_swing,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("support_foot_pose", 4, self._calc_support_pose,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("foot_tilts", 4, self._calc_tilts, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "footsteps", lambda: Value(FootstepPlan([], [])), self._calc_footsteps,
            prerequisites_of_calc={self.all_state_ticket()})
        self._cache_key = None
        self._cache_refs = None

    # -- ports ---------------------------------------------------------------------------
    def get_reference_velocity_input_port(self):
        return self._reference_port

    def get_com_state_input_port(self):
        return self._com_state_port

    def generator_state(self, context) -> GeneratorState:
        """The generator's state (read-only view) in a context of this system."""
        return context.get_abstract_state(self._state_index).get_value()

    def mpc_extras(self, context) -> dict:
        """Inputs of plug-in objective terms; override in systems that add terms."""
        return {}

    def yaw_target(self, context):
        """Eq. 4.17's Theta^0 when the yaw QP tracks an angle (None: track the yaw rate)."""
        return None

    def tick_options(self, context, state: GeneratorState) -> dict:
        """More keyword arguments of :func:`~vbdrake.locomotion.gait.mpc_tick` for this tick
        (``walk``, ``lateral_hint``); a subclass may also set its terms' weights here and keep
        its own memory in ``state.user``."""
        return {}

    # -- update --------------------------------------------------------------------------
    def _update(self, context, state):
        st: GeneratorState = copy.deepcopy(self.generator_state(context))
        ref = np.asarray(self._reference_port.Eval(context), float)
        if not np.all(np.isfinite(ref)):
            raise ValueError(f"WalkingPatternGenerator: reference_velocity is not finite: {ref}")
        measured = None
        if self.closed_loop and self._com_state_port.HasValue(context):
            c = np.asarray(self._com_state_port.Eval(context), float)
            if not np.all(np.isfinite(c)):
                raise ValueError(f"WalkingPatternGenerator: com_state is not finite: {c}")
            measured = (c[0:2], c[3:5])  # position and velocity; acceleration from the ZMP
        mpc_tick(st, self.mpc, context.get_time(), ref, measured,
                 self.yaw_target(context), self.mpc_extras(context),
                 **self.tick_options(context, st))
        state.get_mutable_abstract_state(self._state_index).set_value(st)

    # -- outputs -------------------------------------------------------------------------
    def references(self, context) -> References:
        st = self.generator_state(context)
        t = context.get_time()
        key = (id(st), st.solves, t)
        if key != self._cache_key:
            self._cache_refs = evaluate(st, self.params, t)
            self._cache_key = key
        return self._cache_refs

    def _calc_com(self, context, out: BasicVector):
        out.SetFromVector(self.references(context).com)

    def _calc_zmp(self, context, out):
        out.SetFromVector(self.references(context).zmp)

    def _calc_yaw(self, context, out):
        out.SetFromVector(self.references(context).yaw)

    def _calc_phase(self, context, out):
        r = self.references(context)
        st = self.generator_state(context)
        code = PHASE_CODES["double" if r.phase == "double" else r.support_side]
        dur = r.phase_duration if math.isfinite(r.phase_duration) else -1.0
        out.SetFromVector([code, r.time_in_phase, dur, float(st.schedule.cycle_at(context.get_time()))])

    def _calc_left(self, context, out):
        out.SetFromVector(self.references(context).feet["left"])

    def _calc_right(self, context, out):
        out.SetFromVector(self.references(context).feet["right"])

    def _calc_swing(self, context, out):
        r = self.references(context)
        if r.swing is None:
            out.SetFromVector(np.zeros(13))
            return
        side, pos, vel, acc = r.swing
        out.SetFromVector(np.concatenate([[SIDE_CODES[side]], pos, vel, acc]))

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
