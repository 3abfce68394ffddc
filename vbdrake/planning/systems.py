"""Drake systems of the planner experiments (thesis ch. 5).

:class:`PlannerVectorField` reads the CoM position (optionally through a noisy localization)
and outputs the linearization of theta* the MPC uses (a :class:`FieldLinearization`);
:class:`VectorFieldPiece` is the pattern generator's piece with the vector-field term in its
position QP and the heading and visibility terms in its orientation QP.
"""

from __future__ import annotations

import dataclasses as dc
import math
from typing import ClassVar

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from vbdrake.locomotion.gait import plan_state_at
from vbdrake.locomotion.pieces import Contribution, Piece, TickInputs
from vbdrake.planning.config import PlannerConfig
from vbdrake.planning.field import FieldGrid
from vbdrake.planning.synthesis import synthesis_at, wrap_angle
from vbdrake.planning.terms import (
    FieldFootstepVelocityTerm,
    VectorFieldTerm,
    VisibilityConstraint,
    unwrap_near,
)
from vbdrake.values import NamedValue, frozen_array


@dc.dataclass(frozen=True, eq=False)
class FieldLinearization(NamedValue):
    """The planner's vector field linearized at the (estimated) CoM: the
    :class:`PlannerVectorField`'s ``vector_field`` output, the :class:`VectorFieldPiece`'s
    input (see :class:`PlannerVectorField` for how each is made).

    - ``theta0`` (rad): theta* at the estimate, in the world through the yaw estimate;
    - ``gradient`` (2,) (rad/m): d theta / dx, d theta / dy (read-only);
    - ``sign``, ``lateral``: the robot-frame unit direction of the reference (s, e): +1 / -1
      forward / backward and 0, or 0 and +-1 lateral; after the slew limit, the direction of
      the slewed reference, not always +-1 / 0;
    - ``region``: the synthesis region label (:data:`REGION_CAPTURE` during the final
      approach);
    - ``speed`` (m/s): the reference speed (0: stop).

    Named vector (logs, and the system's state): ``theta0``, ``dtheta_dx``, ``dtheta_dy``,
    ``sign``, ``region``, ``lateral``, ``speed``.
    """

    theta0: float
    gradient: np.ndarray
    sign: float
    lateral: float
    region: int
    speed: float

    VECTOR_NAMES: ClassVar[tuple[str, ...]] = (
        "theta0", "dtheta_dx", "dtheta_dy", "sign", "region", "lateral", "speed")

    def __post_init__(self):
        object.__setattr__(self, "gradient", frozen_array(self.gradient, (2,)))

    @classmethod
    def stopped(cls) -> FieldLinearization:
        """Heading 0, no gradient, no motion (the ports' model value)."""
        return cls(0.0, np.zeros(2), 0.0, 0.0, 0, 0.0)

    def as_vector(self) -> np.ndarray:
        return np.array([self.theta0, self.gradient[0], self.gradient[1], self.sign,
                         float(self.region), self.lateral, self.speed])

    @classmethod
    def from_vector(cls, v) -> FieldLinearization:
        v = np.asarray(v, float)
        return cls(float(v[0]), v[1:3], float(v[3]), float(v[5]), int(v[4]), float(v[6]))


# The discrete state: the field's named vector, then the localization estimate and the status.
_FIELD = slice(0, len(FieldLinearization.VECTOR_NAMES))
_EST = slice(7, 10)
_SUBGOAL, _ARRIVED, _YAW_NOISE, _MODE, _YAW_RATE = 10, 11, 12, 13, 14
_SWITCH_T = 15  # time of the last mode switch
_BUF = 16  # then the last K estimates (2 K) and their count
REGION_CAPTURE = -1  # the ``region`` output during the final approach
# Order of the modes (3 s + e) along a path of the synthesis: forward, then (with the
# holonomic correction) lateral, then backward; never back (Salaris et al. 2010: at most one
# forward -> backward switch). A switch against this order gets the hysteresis.
MODE_RANK = {3: 0, 1: 1, -1: 1, -3: 2}


class PlannerVectorField(LeafSystem):
    """The planner's vector field read at the (estimated) CoM position, at the MPC rate.

    .. pydrake_system::

        name: PlannerVectorField
        input_ports:
        - com_state
        - trunk_yaw
        - pose_estimate (localization="estimate")
        - pose_valid (localization="estimate")
        output_ports:
        - vector_field
        - command
        - localization
        - status

    - ``com_state`` (9): the CoM position, velocity, acceleration (the plant's); read only
      with ``localization="true"``.
    - ``trunk_yaw`` (3): the trunk yaw, rate, acceleration (the generator's).
    - ``pose_estimate`` (3), ``pose_valid`` (1), with ``localization="estimate"``: the
      robot's (x, y, yaw) from a localizer (:class:`~vbdrake.mission.localizer.
      LandmarkLocalizer`'s ``pose`` and ``valid``; ``pose_valid`` unconnected: always valid).
    - ``vector_field``: a :class:`FieldLinearization` (theta0, the gradient (d theta/dx,
      d theta/dy), the speed sign s, the lateral e, the region, the speed): theta* at the
      estimated position, expressed in the world through the yaw
      estimate (theta* - yaw error, so that the heading and velocity the robot commands in its
      believed frame land where it believes); the gradient of the grid node closest to the
      estimate (§5.2.2); s = +1 forward / -1 backward / 0 lateral; the synthesis region label
      (-1 during the final approach); e = +-1 for lateral motion (§5.3); the speed: nominal,
      tapered linearly to min_speed within slow_radius of the final goal and of an in-place
      rotation ahead on the path (the cusp of the synthesis, where v* = 0) -- or, with
      braking_deceleration > 0, braking at that constant rate to min_speed at the goal and
      rotation_depth past the locus -- capped so that the heading turns at most
      max_heading_rate along the field (|grad theta . v| on the spirals near the landmark),
      scaled from 1 to 0 as the trunk's (estimated) yaw is misaligned with theta* by
      align_full to align_stop (the unicycle turns in place before it walks; the humanoid
      walking off its feet' direction drifts), 0 once arrived;
      the reference velocity v R(theta0) (s, e) is slew-limited to ``max_acceleration``
      (a reference that jumps every sample, as the noisy estimate makes it do, or reverses at
      once, can drive the walking MPC to a fall), so (s, e) is then the robot-frame unit
      direction of the slewed reference, not always +-1 / 0.
    - ``command`` (3): the robot-frame reference velocity (s v, e v, omega): omega = omega*
      (grad theta . v_ref, the heading's turning rate along the field) plus a capped
      proportional turn towards theta0 -- the yaw QP's rate reference, which keeps the gait
      stepping through an in-place rotation; all zero once arrived: the generator's
      ``reference_velocity`` (it stops on a zero command).
    - ``localization`` (3): the estimated x, y, yaw.
    - ``status`` (3): [index of the current sub-goal q^s, arrived (0/1), the field's mode
      3 s + e before the slew: 3 forward, -3 backward, +-1 lateral, 0 none].

    Localization (``localization="true"``, the default): p_hat = c + n_p, yaw_hat = yaw +
    n_yaw, white Gaussian, one draw per update from ``numpy.random.default_rng((seed, k))``
    with k the sample index (reproducible). With ``localization="estimate"``: p_hat and
    yaw_hat are the ``pose_estimate`` input (the config's synthetic noise is not added), the
    yaw error yaw_hat - yaw against the generator's trunk yaw; while ``pose_valid`` is 0 the
    state is held, the speed slewed to zero and the yaw-rate command zero (the robot that does
    not know where it is stops; the sub-goal, the arrival and the averaging buffer wait for
    the next valid estimate) -- or, with ``lost_turn_rate`` > 0, the turn in place towards the
    landmark where the (not valid, dead-reckoned) estimate places it: ``turn_gain`` times the
    bearing, at most ``lost_turn_rate`` (the robot looks for the landmark it lost).

    Switching the field's mode (forward / lateral / backward, see :meth:`FieldGrid.lookup`):
    a switch against the synthesis' order (backward -> forward, which no optimal path makes)
    waits until the estimate is ``mode_hysteresis`` m past the discontinuity; the forward ->
    backward switch of the in-place rotation waits ``rotation_depth`` m past the locus, so that
    the backward leg, which clears the locus by a few centimetres, starts clear of it; and a
    mode is kept ``mode_dwell`` s after any switch. Without these, the CoM's sway and
    tracking drift across the locus flip the mode every few steps even without noise. Sub-goals
    q^s are driven to in turn, switching within ``subgoal_tolerance``; arrived (latched) once
    the estimate averaged over the last ``average_samples`` updates (one gait cycle: the CoM
    sways a few cm across the goal) is within ``goal_tolerance`` of the last. Within
    ``capture_radius`` of the goal the final approach goes straight to it holding the heading
    (``region`` = -1), instead of the field's in-place turns around the goal. The update runs at
    ``period`` with ``offset`` (just before the generator's samples) and at initialization.
    """

    LOCALIZATIONS = ("true", "estimate")

    def __init__(self, fields: list[FieldGrid], subgoals, config: PlannerConfig, seed: int = 0,
                 period: float = 0.1, offset: float = 0.095, average_samples: int = 16,
                 localization: str = "true"):
        super().__init__()
        if localization not in self.LOCALIZATIONS:
            raise ValueError(f"PlannerVectorField: localization must be one of "
                             f"{', '.join(self.LOCALIZATIONS)}, got {localization!r}")
        self.localization = localization
        if not fields or len(fields) != len(subgoals):
            raise ValueError(f"PlannerVectorField needs one field per sub-goal, got "
                             f"{len(fields)} fields and {len(subgoals)} sub-goals")
        self.fields = list(fields)
        self.subgoals = np.asarray(subgoals, float).reshape(-1, 2)
        self.config = config
        self.seed = int(seed)
        self.period = float(period)
        self.offset = float(offset)
        self.average_samples = max(1, int(average_samples))
        self._size = _BUF + 2 * self.average_samples + 1
        self._com_port = self.DeclareVectorInputPort("com_state", 9)
        self._yaw_port = self.DeclareVectorInputPort("trunk_yaw", 3)
        if localization == "estimate":
            self._pose_port = self.DeclareVectorInputPort("pose_estimate", 3)
            self._valid_port = self.DeclareVectorInputPort("pose_valid", 1)
        self._state = self.DeclareDiscreteState(np.zeros(self._size))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        deps = {self.discrete_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "vector_field", lambda: Value[object](FieldLinearization.stopped()),
            self._calc_field, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("command", 3, self._calc_command, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("localization", 3, self._calc_localization,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("status", 3, self._calc_status, prerequisites_of_calc=deps)

    # -- the field at one estimated position (no Drake) ---------------------------------
    def sample_index(self, t: float) -> int:
        return int(round((t - self.offset) / self.period)) + 1 if t > 0 else 0

    def noise(self, k: int) -> tuple[np.ndarray, float]:
        cfg = self.config
        if cfg.noise_position_std == 0 and cfg.noise_yaw_std == 0:
            return np.zeros(2), 0.0
        rng = np.random.default_rng((self.seed, k))
        n = rng.normal(0.0, 1.0, 3)
        return n[:2] * cfg.noise_position_std, float(n[2] * cfg.noise_yaw_std)

    def evaluate(self, p_est, subgoal: int, arrived: bool, yaw_noise: float = 0.0,
                 prefer_mode: int | None = None, yaw: float | None = None,
                 hold: bool = False) -> FieldLinearization:
        """The ``vector_field`` value at the estimated position for sub-goal ``subgoal``,
        keeping ``prefer_mode`` within ``mode_hysteresis`` of it against the synthesis'
        order of modes; ``yaw`` (the trunk's) scales the speed by the alignment."""
        cfg = self.config
        field = self.fields[subgoal]
        px, py = float(p_est[0]), float(p_est[1])
        last = subgoal == len(self.subgoals) - 1
        d = math.hypot(px - self.subgoals[subgoal, 0], py - self.subgoals[subgoal, 1])
        limit = cfg.phi_max - cfg.visibility_margin
        los = math.atan2(field.landmark[1] - py, field.landmark[0] - px)
        to_rotation = math.inf
        if last and d < cfg.capture_radius and yaw is not None:
            # final approach: straight to the goal, holding the (believed) heading
            heading = float(wrap_angle(yaw + yaw_noise))
            alpha = math.atan2(self.subgoals[subgoal, 1] - py, self.subgoals[subgoal, 0] - px)
            theta0, gx, gy, region = heading, 0.0, 0.0, REGION_CAPTURE
            sign, lateral = math.cos(alpha - heading), math.sin(alpha - heading)
        else:
            sample = field.lookup(px, py)
            if prefer_mode in MODE_RANK and sample.mode in MODE_RANK:
                step = MODE_RANK[sample.mode] - MODE_RANK[prefer_mode]
                if step != 0 and hold:  # switched less than mode_dwell ago: keep the mode
                    sample = field.lookup(px, py, prefer_mode, math.inf)
                elif step < 0:  # against the synthesis' order
                    sample = field.lookup(px, py, prefer_mode, cfg.mode_hysteresis)
                elif step == 2:  # forward -> backward: turn once clearly past the locus
                    sample = field.lookup(px, py, prefer_mode, cfg.rotation_depth)
            past = 0.0  # m the estimate is past the forward mode's nodes (held by hysteresis)
            if (cfg.braking_deceleration > 0 and prefer_mode in MODE_RANK
                    and sample.node != field.node(px, py)):
                past = math.hypot(px - field.x[sample.node[1]], py - field.y[sample.node[0]])
            theta0, gx, gy = sample.theta0, sample.dtheta_dx, sample.dtheta_dy
            sign, lateral, region = sample.speed_sign, sample.lateral, sample.region
            to_rotation = sample.to_rotation
            if not sample.inside or not math.isfinite(theta0):  # off the grid: closed form
                syn = synthesis_at(px, py, field.goal, field.landmark, field.phi)
                theta0, gx, gy = float(syn["heading"]), 0.0, 0.0
                sign, lateral, region = (1 if bool(syn["forward"]) else -1), 0, int(syn["region"])
                if not math.isfinite(theta0):  # at the goal or the landmark itself
                    theta0, sign = 0.0, 0
        speed = cfg.lateral_speed if lateral and region != REGION_CAPTURE else cfg.nominal_speed
        if last:  # slow down to the goal
            speed = min(speed, self.approach_speed(d))
        if sign > 0 and math.isfinite(to_rotation):  # and to the in-place rotation
            if cfg.braking_deceleration > 0:  # which starts rotation_depth past the locus
                to_rotation = max(0.0, to_rotation + cfg.rotation_depth - past)
            speed = min(speed, self.approach_speed(to_rotation))
        # the heading may turn at most max_heading_rate along the field: slower on the tight
        # curves near the landmark (the humanoid's feet lag a fast turn and it drifts outwards)
        dir_w = motion_direction(theta0, sign, lateral)
        rate_per_speed = abs(gx * dir_w[0] + gy * dir_w[1])
        if rate_per_speed * speed > cfg.max_heading_rate:
            speed = max(min(cfg.min_speed, speed), cfg.max_heading_rate / rate_per_speed)
        if yaw is not None:  # turn (in place) before walking: v* = 0 while misaligned
            # with the heading the visibility limit allows (it may not allow theta* itself
            # off the optimal path)
            feasible = los + min(limit, max(-limit, float(wrap_angle(theta0 - los))))
            misalign = abs(float(wrap_angle(feasible - yaw_noise - yaw)))
            speed *= min(1.0, max(0.0, (cfg.align_stop - misalign)
                                  / (cfg.align_stop - cfg.align_full)))
        if arrived or (sign == 0 and lateral == 0):
            speed = 0.0
        return FieldLinearization(float(wrap_angle(theta0 - yaw_noise)), [gx, gy], float(sign),
                                  float(lateral), int(region), float(speed))

    def approach_speed(self, distance: float) -> float:
        """The speed allowed ``distance`` m before a stop (the goal, an in-place rotation):
        with ``braking_deceleration`` a > 0, sqrt(min_speed^2 + 2 a d), a constant
        deceleration that reaches min_speed at the stop; otherwise nominal_speed d /
        slow_radius, a linear taper; at least min_speed."""
        cfg = self.config
        d = max(0.0, float(distance))
        if cfg.braking_deceleration > 0:
            v = math.sqrt(cfg.min_speed ** 2 + 2.0 * cfg.braking_deceleration * d)
        else:
            v = cfg.nominal_speed * d / cfg.slow_radius
        return max(cfg.min_speed, v)

    # -- update --------------------------------------------------------------------------
    def localize(self, context, yaw: float, k: int):
        """(p_hat (2,), the yaw error yaw_hat - yaw), or None while the estimate is not
        valid (``localization="estimate"``)."""
        if self.localization == "estimate":
            est = np.asarray(self._pose_port.Eval(context), float)
            if not np.all(np.isfinite(est)):
                raise ValueError(f"PlannerVectorField: pose_estimate {est} is not finite")
            if self._valid_port.HasValue(context) and not self._valid_port.Eval(context)[0] > 0.5:
                return None
            return est[:2], float(wrap_angle(est[2] - yaw))
        c = np.asarray(self._com_port.Eval(context), float)
        if not np.all(np.isfinite(c[:2])):
            raise ValueError(f"PlannerVectorField: com_state {c[:2]} is not finite")
        n_p, n_yaw = self.noise(k)
        return c[:2] + n_p, n_yaw

    def search_rate(self, context) -> float:
        """The yaw rate while lost: towards the landmark as the not-valid estimate places it,
        ``turn_gain`` times its bearing, capped at ``lost_turn_rate`` (0 without it)."""
        cfg = self.config
        if cfg.lost_turn_rate <= 0 or self.localization != "estimate":
            return 0.0
        est = np.asarray(self._pose_port.Eval(context), float)
        landmark = self.fields[0].landmark
        los = math.atan2(landmark[1] - est[1], landmark[0] - est[0])
        err = float(wrap_angle(los - est[2]))
        return min(cfg.lost_turn_rate, max(-cfg.lost_turn_rate, cfg.turn_gain * err))

    def _update(self, context, discrete_state):
        yaw = float(self._yaw_port.Eval(context)[0])
        if not math.isfinite(yaw):
            raise ValueError(f"PlannerVectorField: trunk yaw {yaw} is not finite")
        old = context.get_discrete_state(self._state).get_value()
        k = self.sample_index(context.get_time())
        located = self.localize(context, yaw, k)
        if located is None:  # lost: hold, slowing down to a stop at max_acceleration
            new = old.copy()
            was = FieldLinearization.from_vector(old[_FIELD])
            held = dc.replace(was, speed=0.0)
            if int(old[_BUF + 2 * self.average_samples]) > 1:
                held = self._slew(held, was)
            seen = int(old[_BUF + 2 * self.average_samples]) > 0  # a valid estimate before
            new[_FIELD], new[_YAW_RATE] = held.as_vector(), (self.search_rate(context)
                                                              if seen else 0.0)
            discrete_state.get_mutable_vector(self._state).SetFromVector(new)
            return
        p_est, n_yaw = located
        # arrival on the estimate averaged over one gait cycle (the CoM sways across it)
        K = self.average_samples
        buf = old[_BUF:_BUF + 2 * K].reshape(K, 2).copy()
        count = int(old[_BUF + 2 * K])
        buf[k % K] = p_est
        count = min(count + 1, K)
        p_avg = buf[[(k - i) % K for i in range(count)]].mean(axis=0)
        subgoal, arrived = int(old[_SUBGOAL]), bool(old[_ARRIVED])
        last = len(self.subgoals) - 1
        while subgoal < last and (np.hypot(*(p_est - self.subgoals[subgoal]))
                                  < self.config.subgoal_tolerance):
            subgoal += 1
        if (subgoal == last and count == K
                and np.hypot(*(p_avg - self.subgoals[last])) < self.config.goal_tolerance):
            arrived = True
        new = np.zeros(self._size)
        t = context.get_time()
        hold = count > 1 and t - old[_SWITCH_T] < self.config.mode_dwell
        field = self.evaluate(p_est, subgoal, arrived, n_yaw, int(round(old[_MODE])), yaw, hold)
        mode = 3 * field.sign + field.lateral  # the field's mode, before the slew
        if count > 1:  # the reference velocity changes by at most max_acceleration * period
            field = self._slew(field, FieldLinearization.from_vector(old[_FIELD]))
        new[_FIELD] = field.as_vector()
        new[_EST] = [p_est[0], p_est[1], float(wrap_angle(yaw + n_yaw))]
        new[_SUBGOAL], new[_ARRIVED], new[_YAW_NOISE] = subgoal, float(arrived), n_yaw
        new[_MODE] = mode
        switched = count > 1 and new[_MODE] != old[_MODE]
        new[_SWITCH_T] = t if switched else (old[_SWITCH_T] if count > 1 else -math.inf)
        new[_YAW_RATE] = 0.0 if arrived else self.yaw_rate_command(field, yaw)
        new[_BUF:_BUF + 2 * K] = buf.ravel()
        new[_BUF + 2 * K] = count
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    # -- outputs -------------------------------------------------------------------------
    def _x(self, context):
        return context.get_discrete_state(self._state).get_value()

    def field(self, context) -> FieldLinearization:
        """The ``vector_field`` output's value, from the state."""
        return FieldLinearization.from_vector(self._x(context)[_FIELD])

    def _calc_field(self, context, out):
        out.set_value(self.field(context))

    def _slew(self, new: FieldLinearization, old: FieldLinearization) -> FieldLinearization:
        """Limit the change of the world reference velocity v R(theta0) (s, e) from ``old``
        to ``new`` to max_acceleration * period: a reversal (forward -> backward) or a noisy
        flip passes through a stop instead of jumping. The result is ``new`` with the speed and
        the robot-frame unit direction (s, e) of the same theta0 (the field's mode is kept
        apart)."""
        v_new = reference_velocity_world(new)
        v_old = reference_velocity_world(old)
        dv = v_new - v_old
        cap = self.config.max_acceleration * self.period
        n = float(np.hypot(*dv))
        if n <= cap:
            return new
        v = v_old + dv * (cap / n)
        speed = float(np.hypot(*v))
        if speed <= 1e-9:
            return dc.replace(new, speed=speed)
        c, s_ = math.cos(new.theta0), math.sin(new.theta0)
        return dc.replace(new, speed=speed, sign=float((c * v[0] + s_ * v[1]) / speed),
                          lateral=float((-s_ * v[0] + c * v[1]) / speed))

    def yaw_rate_command(self, vf: FieldLinearization, yaw: float) -> float:
        """omega* (grad theta . v_ref) plus turning towards theta0: gain turn_gain, capped
        at max_turn_rate (this keeps the gait stepping through an in-place rotation)."""
        cfg = self.config
        err = float(wrap_angle(vf.theta0 - yaw))
        turn = min(cfg.max_turn_rate, max(-cfg.max_turn_rate, cfg.turn_gain * err))
        return turning_rate(vf) + turn

    def _calc_command(self, context, out: BasicVector):
        f = self.field(context)
        out.SetFromVector([f.sign * f.speed, f.lateral * f.speed, self._x(context)[_YAW_RATE]])

    def _calc_localization(self, context, out: BasicVector):
        out.SetFromVector(self._x(context)[_EST])

    def _calc_status(self, context, out: BasicVector):
        x = self._x(context)
        out.SetFromVector([x[_SUBGOAL], x[_ARRIVED], x[_MODE]])


def motion_direction(theta0: float, sign: float, lateral: float) -> np.ndarray:
    """R(theta0) (s, e): the world unit direction of motion."""
    c, s_ = math.cos(theta0), math.sin(theta0)
    return np.array([c * sign - s_ * lateral, s_ * sign + c * lateral])


def reference_velocity_world(vf: FieldLinearization) -> np.ndarray:
    """v R(theta0) (s, e): the field's reference velocity at the linearization point."""
    c, s_ = math.cos(vf.theta0), math.sin(vf.theta0)
    u = (vf.sign, vf.lateral)
    return vf.speed * np.array([c * u[0] - s_ * u[1], s_ * u[0] + c * u[1]])


def turning_rate(vf: FieldLinearization) -> float:
    """omega* = grad theta . v_ref: the heading's rate along the reference (thesis §5.2.1:
    +-sin(phi_max) / rho at unit speed on a spiral, 0 on a straight line)."""
    v = reference_velocity_world(vf)
    return float(vf.gradient[0] * v[0] + vf.gradient[1] * v[1])


class VectorFieldPiece(Piece):
    """The planner's vector field in the pattern generator (thesis §5.2), a piece of
    :class:`~vbdrake.locomotion.systems.WalkingPatternGenerator`.

    It declares the generator's input ``vector_field`` (a :class:`FieldLinearization`,
    :class:`PlannerVectorField`'s) and
    owns two slots. ``velocity``: the vector-field term (eq. 5.1) in the velocity term's place
    (and, with ``config.footstep_velocity_weight``, the velocity the footsteps carry along the
    field). ``yaw_target``: the trunk tracks the heading theta_j = theta0 + grad theta .
    (c_j - c_0) along the CoM positions c_j predicted by the previous plan (heading and yaw-rate
    weights from the config), under the foot-yaw limits and the visibility limit |bearing| <=
    phi_max - visibility_margin at every sample (:class:`~vbdrake.planning.terms.
    VisibilityConstraint`). The generator's ``reference_velocity`` then only starts and stops
    the gait (connect :class:`PlannerVectorField`'s ``command``).
    """

    name = "vector_field"
    slots = ("velocity", "yaw_target")

    def __init__(self, config: PlannerConfig, name: str = "vector_field"):
        config.validate()
        self.config = config
        self.name = name
        self.landmark = np.asarray(config.landmark, float)
        self._field_port = None

    def position_terms(self, params):
        terms = [VectorFieldTerm(self.config.field_weight)]
        if self.config.footstep_velocity_weight > 0.0:
            terms.append(FieldFootstepVelocityTerm(self.config.footstep_velocity_weight))
        return terms

    def yaw_constraint_sets(self, params):
        return [VisibilityConstraint()]

    def declare(self, generator) -> None:
        if self._field_port is not None:
            raise ValueError(f"piece {self.name!r} already belongs to a generator")
        self._field_port = generator.DeclareAbstractInputPort(
            "vector_field", Value[object](FieldLinearization.stopped()))

    def field(self, context) -> FieldLinearization:
        vf = self._field_port.Eval(context)
        if not np.all(np.isfinite(vf.as_vector())):
            raise ValueError(f"WalkingPatternGenerator: vector_field input is not finite: {vf}")
        return vf

    def predicted_com(self, generator, inputs: TickInputs):
        """(c_0 (2,), c_j (N, 2), current yaw): the CoM now (measured) and at the horizon
        samples as the previous plan predicts them (its jerks shifted by one sample)."""
        st, t = inputs.state, inputs.t
        cx, cy, th = plan_state_at(st, t)
        if inputs.com_state is not None:
            c = inputs.com_state
            cx = np.array([c[0], c[3], cx[2]])
            cy = np.array([c[1], c[4], cy[2]])
        shift = 1 if t - st.plan_t0 > 0.5 * generator.params.sampling_period else 0
        jx = np.r_[st.jerk_x[shift:], np.zeros(shift)]
        jy = np.r_[st.jerk_y[shift:], np.zeros(shift)]
        pm = generator.mpc.pm
        pred = np.column_stack([pm.Sp @ cx + pm.Up @ jx, pm.Sp @ cy + pm.Up @ jy])
        return np.array([cx[0], cy[0]]), pred, float(th[0])

    def tick(self, generator, context, inputs, memory, activation) -> Contribution:
        vf = self.field(context)
        c0, pred, yaw = self.predicted_com(generator, inputs)
        cfg = self.config
        los0 = math.atan2(self.landmark[1] - c0[1], self.landmark[0] - c0[0])
        extras = {
            "vector_field": {"theta0": vf.theta0, "grad": vf.gradient,
                             "unit": np.array([vf.sign, vf.lateral]), "speed": vf.speed},
            "visibility": {"landmark": self.landmark, "predicted_com": pred,
                           "limit": cfg.phi_max - cfg.visibility_margin,
                           "bearing_now": float(wrap_angle(los0 - yaw))},
        }
        target = None  # heading targets (N,) along the predicted CoM; none once arrived
        if vf.speed != 0.0:
            ahead = pred - c0 + cfg.heading_lead * reference_velocity_world(vf)
            delta = vf.gradient[0] * ahead[:, 0] + vf.gradient[1] * ahead[:, 1]
            target = unwrap_near([vf.theta0], yaw)[0] + delta
        return Contribution(extras=extras, yaw_target=target, weights=self.yaw_weights())

    def yaw_weights(self) -> dict:
        """The orientation QP's weights while this piece owns the yaw target: heading
        tracking and yaw-rate damping (§5.2.3)."""
        return {"yaw_rate": self.config.yaw_rate_weight, "yaw_angle": self.config.heading_weight}
