"""Linear MPC with automatic footstep placement (Herdt et al. 2010; thesis eq. 3.14-3.17).

Two QPs per sample, each a :class:`~vbdrake.locomotion.qp.PluggableQp` built once:

1. the orientation QP (Herdt 2010b; thesis eq. 4.17-4.19): trunk yaw jerks and the landing
   yaws of the footsteps in the horizon, tracking the reference yaw rate;
2. the position QP (eq. 3.14-3.17): CoM jerks in x and y and the footstep positions, with the
   yaws of step 1 held fixed, so that the ZMP-in-foot and reachability constraints are linear.

Decision vector of the position QP: ``[jerk_x (N), F_x (m), jerk_y (N), F_y (m)]``.
Objective terms and constraint sets are objects with ``matrices(problem)``; later experiments
(visual features, the planner's vector field) add or swap terms, never copy the generator.
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np

from vbdrake.locomotion.cart_table import prediction_matrices
from vbdrake.locomotion.constraints import (
    FootstepReachabilityConstraint,
    TightenedZmpSupportConstraint,
    YawLimitConstraint,
    ZmpSupportConstraint,
)
from vbdrake.locomotion.problem import HorizonProblem, YawProblem
from vbdrake.locomotion.qp import PluggableQp, QpResult
from vbdrake.locomotion.terms import (
    FootstepRegularizationTerm,
    FootstepVelocityTerm,
    FootYawTerm,
    JerkTerm,
    VelocityTrackingTerm,
    YawAngleTerm,
    YawJerkTerm,
    YawRateTerm,
    ZmpCentringTerm,
)
from vbdrake.locomotion.timing import HorizonSchedule
from vbdrake.parameters import WalkingParameters


@dc.dataclass
class MpcSolution:
    success: bool
    status: str
    jerk_x: np.ndarray
    jerk_y: np.ndarray
    yaw_jerk: np.ndarray
    footsteps: list  # [(side, x, y, yaw, t_lift, t_land)] of the future landings
    solve_ms: float  # both QPs: update + solve
    qp_ms: float  # the solvers alone
    problem: HorizonProblem | None = None
    x: np.ndarray | None = None
    relaxed: bool = False  # solved by the second pass, without the soft constraint sets


def default_position_terms(p: WalkingParameters):
    terms = [JerkTerm(p.jerk_weight), VelocityTrackingTerm(p.velocity_weight),
             ZmpCentringTerm(p.zmp_weight), FootstepRegularizationTerm()]
    if p.footstep_velocity_weight > 0.0:
        terms.append(FootstepVelocityTerm(p.footstep_velocity_weight))
    return terms


def default_yaw_terms(p: WalkingParameters):
    return [YawRateTerm(p.yaw_rate_weight), YawAngleTerm(0.0), YawJerkTerm(p.yaw_jerk_weight),
            FootYawTerm(p.foot_yaw_weight)]


def is_soft(cset) -> bool:
    """A constraint set the second pass of an infeasible tick drops or relaxes: the ZMP
    tightening (:class:`~vbdrake.locomotion.constraints.TightenedZmpSupportConstraint`) and sets marked ``soft`` (a
    :class:`~vbdrake.locomotion.constraints.ComVelocityLimit` of the task)."""
    return isinstance(cset, TightenedZmpSupportConstraint) or getattr(cset, "soft", False)


class HerdtMpc:
    """The pattern generator's QPs; one instance per generator, programs built once.

    ``relax_soft``: a tick whose position QP is infeasible is solved once more with the
    problem's ``relaxed`` flag, under which the soft constraint sets (:func:`is_soft`) give
    way: the ZMP tightening is the room a plan leaves for the next tick's state to be off it;
    when the state is already beyond what it allows (a push), the plan may use the whole
    sole. Such a tick has ``MpcSolution.relaxed``; a tick infeasible both ways is a QP failure.

    The instance is the generator's workspace (the programs and their bindings, matrices
    memoized on their inputs), not its state: a solve depends on its arguments only.
    """

    n_footsteps = 2

    def __init__(self, params: WalkingParameters, position_terms=None, constraint_sets=None,
                 yaw_terms=None, yaw_constraint_sets=None, relax_soft: bool = False):
        params.validate()
        self.params = params
        self.pm = prediction_matrices(params.sampling_period, params.horizon,
                                      params.com_height, params.gravity)
        N, m = params.horizon, self.n_footsteps
        self.position_qp = PluggableQp(
            2 * (N + m),
            position_terms if position_terms is not None else default_position_terms(params),
            constraint_sets if constraint_sets is not None
            else [ZmpSupportConstraint(), FootstepReachabilityConstraint()],
            solver=params.solver, name="u")
        self.yaw_qp = PluggableQp(
            N + m, yaw_terms if yaw_terms is not None else default_yaw_terms(params),
            yaw_constraint_sets if yaw_constraint_sets is not None else [YawLimitConstraint()],
            solver=params.solver, name="yaw")
        self.relax_soft = bool(relax_soft) and any(
            is_soft(c) for c in self.position_qp.constraint_sets)

    def solve(self, t_k: float, c_hat_x, c_hat_y, theta_hat, feet: dict,
              schedule: HorizonSchedule, reference_velocity, yaw_target=None,
              extras=None, weights=None, flags=None, inactive=frozenset()) -> MpcSolution:
        """Both QPs of one tick. ``weights``, ``flags``: the pieces' per-tick data
        (:class:`~vbdrake.locomotion.problem.HorizonProblem`); ``inactive``: names of terms and constraint sets switched
        off this tick (zero cost, no rows)."""
        flags = dict(flags or {})
        flags["relaxed"] = False
        sol = self._solve(t_k, c_hat_x, c_hat_y, theta_hat, feet, schedule, reference_velocity,
                          yaw_target, extras, weights, flags, inactive)
        if sol.success or not self.relax_soft:
            return sol
        flags["relaxed"] = True
        relaxed = self._solve(t_k, c_hat_x, c_hat_y, theta_hat, feet, schedule,
                              reference_velocity, yaw_target, extras, weights, flags, inactive)
        relaxed.relaxed = relaxed.success
        relaxed.solve_ms += sol.solve_ms
        relaxed.qp_ms += sol.qp_ms
        return relaxed

    def _solve(self, t_k, c_hat_x, c_hat_y, theta_hat, feet, schedule, reference_velocity,
               yaw_target, extras, weights, flags, inactive) -> MpcSolution:
        t0 = time.perf_counter()
        p, N, m = self.params, self.params.horizon, self.n_footsteps
        ref = np.asarray(reference_velocity, float)
        theta_hat = np.asarray(theta_hat, float)
        weights = weights or {}
        # 1. Orientation QP.
        ypb = YawProblem(p, self.pm, theta_hat, schedule, feet, float(ref[2]), yaw_target, m,
                         extras or {}, weights, flags)
        self.yaw_qp.update(ypb, inactive)
        yres = self.yaw_qp.solve()
        if yres.success:
            yaw_jerk = yres.x[:N]
            landing_yaws = yres.x[N:]
        else:  # hold the yaw: no rotation this tick
            yaw_jerk = np.zeros(N)
            landing_yaws = np.full(m, feet[schedule.support0][2])
        trunk_yaw = self.pm.Sp @ theta_hat + self.pm.Up @ yaw_jerk
        # 2. Position QP with the yaws fixed.
        pb = HorizonProblem(p, self.pm, t_k, np.asarray(c_hat_x, float),
                            np.asarray(c_hat_y, float), schedule, feet, ref, trunk_yaw,
                            landing_yaws, extras or {}, weights, flags, m)
        pb.prepare()
        self.position_qp.update(pb, inactive)
        res: QpResult = self.position_qp.solve()
        x = res.x
        steps = []
        for j, landing in enumerate(schedule.landings):
            steps.append((landing.side, float(x[pb.fx.start + j]), float(x[pb.fy.start + j]),
                          float(landing_yaws[j]), landing.t_lift, landing.t_land))
        ok = res.success and yres.success
        status = res.status if yres.success else f"yaw QP {yres.status}; position QP {res.status}"
        return MpcSolution(ok, status, x[pb.jx].copy(), x[pb.jy].copy(), yaw_jerk.copy(), steps,
                           (time.perf_counter() - t0) * 1e3, res.solve_ms + yres.solve_ms, pb, x)
