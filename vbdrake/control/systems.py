"""Drake systems of the humanoid: the whole-body controller and state estimators."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.systems.framework import LeafSystem, ValueProducer

from vbdrake.control import humanoid_model as hm
from vbdrake.control.wbc import FootContact, WbcGains, WbcReferences, WholeBodyQp
from vbdrake.locomotion.systems import SupportPhase, SwingFootReference
from vbdrake.parameters import FootGeometry
from vbdrake.values import own_context


def sole_contact_points(foot: FootGeometry) -> np.ndarray:
    """The four sole corners in the sole frame, (3, 4)."""
    c = foot.corners()
    return np.vstack([c.T, np.zeros(4)])


class WholeBodyController(LeafSystem):
    """Inverse-dynamics QP over accelerations and sole-corner forces (thesis ch. 6.1).

    Every ``control_period`` it reads the plant state and the pattern generator's references
    and holds the actuation until the next tick (its output depends on its state only).
    Contact switching follows the generator's support phase; a swing foot that touches down
    early (normal force above ``early_contact_force`` after half the single support) is
    switched to support then, and stays so until the phase changes (the compliance of 6.1).

    .. pydrake_system::

        name: WholeBodyController
        input_ports:
        - estimated_state
        - com_reference
        - trunk_yaw
        - support_phase
        - swing_foot_reference
        - foot_normal_forces
        - foot_tilts
        output_ports:
        - actuation

    ``support_phase``: a :class:`~vbdrake.locomotion.systems.SupportPhase`;
    ``swing_foot_reference``: a :class:`~vbdrake.locomotion.systems.SwingFootReference` (the
    generator's outputs of the same names).

    ``foot_tilts`` (optional, 4: roll and pitch of the left then the right sole, the
    generator's output of the same name): the orientation the swing sole turns to, to land
    flat on tilted ground; unconnected, the swing sole is held level.

    Its state (discrete, in the Context): the held actuation, the early-contact flags and the
    counters :meth:`counters` reads (QP failures, early contacts). ``qp`` is the solver's
    workspace; ``solve_ms`` and ``tick_ms`` are wall-clock instrumentation (the solve and the
    whole tick, ms, per tick), which no output depends on.
    """

    def __init__(self, plant, foot: FootGeometry | None = None, control_period: float = 0.001,
                 gains: WbcGains | None = None, nominal_q=None,
                 early_contact_force: float = 60.0):
        super().__init__()
        foot = foot or FootGeometry()
        self.plant = plant
        self.control_period = control_period
        self.early_contact_force = early_contact_force
        pts = sole_contact_points(foot)
        feet = [FootContact(side, plant.GetFrameByName(hm.SOLE_FRAMES[side]), pts)
                for side in hm.SIDES]
        if nominal_q is None:
            ctx = plant.CreateDefaultContext()
            hm.set_standing_pose(plant, ctx)
            nominal_q = plant.GetPositions(ctx)
        self.qp = WholeBodyQp(plant, feet, plant.GetFrameByName(hm.PELVIS), nominal_q, gains)
        nx = plant.num_positions() + plant.num_velocities()
        nu = plant.num_actuators()
        self._state_port = self.DeclareVectorInputPort("estimated_state", nx)
        self._com_port = self.DeclareVectorInputPort("com_reference", 9)
        self._yaw_port = self.DeclareVectorInputPort("trunk_yaw", 3)
        self._phase_port = self.DeclareAbstractInputPort(
            "support_phase", Value[object](SupportPhase.standing()))
        self._swing_port = self.DeclareAbstractInputPort(
            "swing_foot_reference", Value[object](SwingFootReference.none()))
        self._force_port = self.DeclareVectorInputPort("foot_normal_forces", 2)
        self._tilt_port = self.DeclareVectorInputPort("foot_tilts", 4)
        # State: actuation (nu); early-contact flags (2) and the phase at the flag (1: its
        # SupportPhase.support_code).
        self._u_index = self.DeclareDiscreteState(np.zeros(nu))
        self._flags_index = self.DeclareDiscreteState(np.zeros(3))
        self._counters_index = self.DeclareDiscreteState(np.zeros(len(self.COUNTERS)))
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update)
        # Solve once at initialization so the held actuation is right from t = 0.
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        # The held actuation, copied out by the framework (no Python call per plant step).
        self.DeclareStateOutputPort("actuation", self._u_index)
        self.nu = nu
        self._nq = plant.num_positions()
        self.solve_ms: list[float] = []
        self.tick_ms: list[float] = []

    COUNTERS = ("failures", "early_contacts")

    def counters(self, context) -> dict:
        """{failures: ticks whose QP failed (the safe fallback was applied), early_contacts:
        swing feet that touched down before their time} since the start, from ``context``
        (this system's or the root's)."""
        context = own_context(self, context)
        c = context.get_discrete_state(self._counters_index).get_value()
        return {k: int(c[i]) for i, k in enumerate(self.COUNTERS)}

    def _update(self, context, discrete_state):
        x = self._state_port.Eval(context)
        nq = self._nq
        q, v = x[:nq], x[nq:]
        phase: SupportPhase = self._phase_port.Eval(context)
        held = context.get_discrete_state(self._flags_index).get_value()
        s = held.copy()
        added = [0, 0]  # this tick's failures, early contacts
        flags, flag_phase = s[0:2], s[2]
        code = phase.support_code
        if code != flag_phase:
            flags[:] = 0.0
        stance = phase.stance
        swing = {}
        if phase.phase == "single":
            side = phase.swing_side
            idx = 0 if side == "left" else 1
            # The measured forces matter only in the second half of the single support,
            # before the flag is set: evaluated then only.
            if (flags[idx] == 0.0 and phase.duration > 0
                    and phase.time_in_phase > 0.5 * phase.duration
                    and self._force_port.HasValue(context)):
                fn = self._force_port.Eval(context)
                if fn[idx] > self.early_contact_force:
                    flags[idx] = 1.0
                    added[1] = 1
            if flags[idx] == 1.0:
                stance = hm.SIDES
            else:
                sref: SwingFootReference = self._swing_port.Eval(context)
                swing[side] = (sref.pose, sref.velocity, sref.acceleration)
        tilt = None
        if swing and self._tilt_port.HasValue(context):
            t4 = self._tilt_port.Eval(context)
            tilt = {"left": (float(t4[0]), float(t4[1])), "right": (float(t4[2]), float(t4[3]))}
        ref = WbcReferences(np.asarray(self._com_port.Eval(context)),
                            np.asarray(self._yaw_port.Eval(context)), stance, swing, tilt)
        res = self.qp.solve(q, v, ref, state=x)
        self.solve_ms.append(res.solve_ms)
        self.tick_ms.append(res.total_ms)
        if not res.success:
            added[0] = 1
        s[2] = code
        discrete_state.get_mutable_vector(self._u_index).SetFromVector(res.u)
        if not np.array_equal(s, held):  # the update starts from the held values
            discrete_state.get_mutable_vector(self._flags_index).SetFromVector(s)
        if added[0] or added[1]:  # the update starts from the held counters
            counters = discrete_state.get_mutable_vector(self._counters_index)
            counters.SetFromVector(counters.CopyToVector() + added)


class CenterOfMassEstimator(LeafSystem):
    """CoM position, velocity and acceleration (9) of the plant from its state.

    The acceleration output is zero (the pattern generator uses position and velocity).
    """

    def __init__(self, plant):
        super().__init__()
        self.plant = plant
        self._ctx = plant.CreateDefaultContext()
        nx = plant.num_positions() + plant.num_velocities()
        self._state_port = self.DeclareVectorInputPort("estimated_state", nx)
        self.DeclareVectorOutputPort("com_state", 9, self._calc)

    def _calc(self, context, out):
        x = self._state_port.Eval(context)
        self.plant.SetPositionsAndVelocities(self._ctx, x)
        p = self.plant.CalcCenterOfMassPositionInWorld(self._ctx)
        v = self.plant.CalcCenterOfMassTranslationalVelocityInWorld(self._ctx)
        out.SetFromVector(np.concatenate([p, v, np.zeros(3)]))


class FootForceEstimator(LeafSystem):
    """Normal contact force on each foot (2) and the measured centre of pressure (2), from
    the plant's contact results (point contacts at the sole corners).

    The three outputs come from one pass over the contact results, kept in a cache entry
    that Drake recomputes only when the results change."""

    def __init__(self, plant):
        super().__init__()
        self.plant = plant
        self._bodies = {plant.GetBodyByName(hm.FOOT_BODIES[s]).index(): i
                        for i, s in enumerate(hm.SIDES)}
        self._results_port = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        self._ground = {plant.world_body().index()}
        # [fn_left, fn_right, cop_x, cop_y, other]
        self._summary = self.DeclareCacheEntry(
            "foot contact summary",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(5)),
                          calc=self._calc_summary),
            {self.input_port_ticket(self._results_port.get_index())})
        deps = {self._summary.ticket()}
        self.DeclareVectorOutputPort("foot_normal_forces", 2, self._calc_forces,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("cop", 2, self._calc_cop, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("other_contact", 1, self._calc_other,
                                     prerequisites_of_calc=deps)

    def _calc_summary(self, context, value):
        results = self._results_port.Eval(context)
        feet, ground = self._bodies, self._ground
        fn = [0.0, 0.0]
        num_x = num_y = den = 0.0
        other = 0.0
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            a, b = info.bodyA_index(), info.bodyB_index()
            ka, kb = feet.get(a), feet.get(b)
            if kb is not None:
                fz = float(info.contact_force()[2])  # on body B
                k = kb
            elif ka is not None:
                fz = -float(info.contact_force()[2])
                k = ka
            else:
                k = None
            if k is not None:
                p = info.contact_point()
                fn[k] += fz
                den += fz
                num_x += fz * p[0]
                num_y += fz * p[1]
            if (ka is None and a not in ground) or (kb is None and b not in ground):
                other = 1.0  # any body but the feet touches anything (a fall)
        cop = (num_x / den, num_y / den) if den > 1e-6 else (math.nan, math.nan)
        value.set_value(np.array([fn[0], fn[1], cop[0], cop[1], other]))

    def _calc_other(self, context, out):
        """1 when any body but the feet touches anything (a fall), else 0."""
        out.SetFromVector(self._summary.Eval(context)[4:5])

    def _calc_forces(self, context, out):
        out.SetFromVector(self._summary.Eval(context)[0:2])

    def _calc_cop(self, context, out):
        out.SetFromVector(self._summary.Eval(context)[2:4])
