"""Objective terms of the Herdt MPC's two QPs (thesis eq. 3.14; Herdt 2010b, eq. 4.17): each an
object with ``name``, ``weight`` and ``matrices(problem) -> (Q, b, c)``, the cost
(1/2) x^T Q x + b^T x + c on the problem's decision vector
(:class:`~vbdrake.locomotion.problem.HorizonProblem`,
:class:`~vbdrake.locomotion.problem.YawProblem`).
"""

from __future__ import annotations

import math

import numpy as np

from vbdrake.geometry import rot2
from vbdrake.locomotion.problem import HorizonProblem, YawProblem, residual_term, weight_of


# ----------------------------------------------------------------------------------------
# Objective terms of the position QP
# ----------------------------------------------------------------------------------------
class JerkTerm:
    """(alpha/2)(||jerk_x||^2 + ||jerk_y||^2) (eq. 3.14, first line)."""

    name = "jerk"
    constant = True  # uploaded to the program once

    def __init__(self, weight: float):
        self.weight = weight

    def matrices(self, pb: HorizonProblem):
        Q = np.zeros((pb.n, pb.n))
        idx = np.r_[np.arange(pb.N), pb.N + pb.m + np.arange(pb.N)]
        Q[idx, idx] = self.weight
        return Q, np.zeros(pb.n), 0.0


class VelocityTrackingTerm:
    """(beta/2)||C_dot(k+1) - C_dot_ref(k+1)||^2 per axis (eq. 3.14, second line).

    The robot-frame reference (vx, vy) is turned into the world frame with the trunk yaw
    predicted at each sample by the orientation QP.
    """

    name = "velocity"

    def __init__(self, weight: float):
        self.weight = weight

    def reference_world(self, pb: HorizonProblem):
        vx, vy = pb.reference_velocity[0], pb.reference_velocity[1]
        c, s = np.cos(pb.trunk_yaw), np.sin(pb.trunk_yaw)
        return c * vx - s * vy, s * vx + c * vy

    def matrices(self, pb: HorizonProblem):
        # (beta/2)||Uv j + Sv c_hat - v_ref||^2 per axis: Q is constant, only b and c move.
        pm, w = pb.pm, weight_of(self, pb)
        if getattr(self, "_key", None) != (pb.n, w):  # the weight may change between ticks
            Q = np.zeros((pb.n, pb.n))
            UtU = w * (pm.Uv.T @ pm.Uv)
            Q[pb.jx, pb.jx] = UtU
            Q[pb.jy, pb.jy] = UtU
            self._Q, self._key = Q, (pb.n, w)
        vxw, vyw = self.reference_world(pb)
        rx = pm.Sv @ pb.c_hat_x - vxw
        ry = pm.Sv @ pb.c_hat_y - vyw
        b = np.zeros(pb.n)
        b[pb.jx] = w * (pm.Uv.T @ rx)
        b[pb.jy] = w * (pm.Uv.T @ ry)
        return self._Q, b, 0.5 * w * float(rx @ rx + ry @ ry)


class FootstepVelocityTerm:
    """(w/2) sum_j ||(F_j - F_j^prev) / (2 T_step) - v_ref||^2: the velocity the footsteps
    carry, each footstep's displacement from the same foot's previous placement over one
    stride (two steps), against the reference turned into the world by the footstep's yaw.

    Opt-in (``WalkingParameters.footstep_velocity_weight``, 0 by default). Why: eq. 3.14's
    instantaneous velocity term also penalizes the sway, and walking sideways the sway is
    along the reference and grows with the stance width, so stepping almost in place costs
    less than walking: with the default weights a 0.1 m/s lateral reference gives 0.012 m/s
    (walk-forward ``--set reference_velocity=[0,0.1,0]``). The footsteps carry the gait's
    mean velocity without its sway. F_j^prev is the footstep two landings before, or that
    foot's current place for the first landing of each foot in the horizon.
    """

    name = "footstep_velocity"

    def __init__(self, weight: float):
        self.weight = weight

    def world_reference(self, pb: HorizonProblem, j: int) -> tuple[float, float]:
        """The reference of footstep j in the world: the robot-frame reference turned by the
        footstep's yaw."""
        vx, vy = pb.reference_velocity[0], pb.reference_velocity[1]
        yaw = pb.landing_yaws[j]
        return (math.cos(yaw) * vx - math.sin(yaw) * vy, math.sin(yaw) * vx + math.cos(yaw) * vy)

    def matrices(self, pb: HorizonProblem):
        landings = pb.schedule.landings
        w = weight_of(self, pb)
        if w == 0.0 or not landings:
            return np.zeros((pb.n, pb.n)), np.zeros(pb.n), 0.0
        p = pb.params
        inv = 1.0 / (2.0 * (p.single_support + p.double_support))
        M = np.zeros((2 * len(landings), pb.n))  # rows: (x, y) residual of each footstep
        r = np.zeros(2 * len(landings))
        last: dict = {}  # side -> index of its latest landing in the horizon
        for j, landing in enumerate(landings):
            ref = self.world_reference(pb, j)
            prev = last.get(landing.side)
            for axis, sl in enumerate((pb.fx, pb.fy)):
                row = 2 * j + axis
                M[row, sl.start + j] = inv
                r[row] = -ref[axis]
                if prev is None:
                    r[row] -= inv * float(pb.feet[landing.side][axis])
                else:
                    M[row, sl.start + prev] = -inv
            last[landing.side] = j
        return residual_term(w, M, r)


class ZmpCentringTerm:
    """(gamma/2)||Z(k+1) - V_c F_hat - V F||^2 per axis (eq. 3.14 third line, eq. 3.15)."""

    name = "zmp_centring"

    def __init__(self, weight: float):
        self.weight = weight

    def matrices(self, pb: HorizonProblem):
        # Residual per axis: [Uz, -V] (j, F) + (Sz c_hat - zref_const); Q depends on V only.
        pm, w = pb.pm, weight_of(self, pb)
        key = (pb.n, pb.V.tobytes(), w)  # the weight may change between ticks
        if getattr(self, "_key", None) != key:
            Mb = np.hstack([pm.Uz, -pb.V])  # (N, N + m) on (jerks, footsteps) of one axis
            Qb = w * (Mb.T @ Mb)
            Q = np.zeros((pb.n, pb.n))
            ix = np.r_[np.arange(pb.jx.start, pb.jx.stop), np.arange(pb.fx.start, pb.fx.stop)]
            iy = np.r_[np.arange(pb.jy.start, pb.jy.stop), np.arange(pb.fy.start, pb.fy.stop)]
            Q[np.ix_(ix, ix)] = Qb
            Q[np.ix_(iy, iy)] = Qb
            self._key, self._Q, self._Mb, self._ix, self._iy = key, Q, Mb, ix, iy
        rx = pm.Sz @ pb.c_hat_x - pb.zref_const_x
        ry = pm.Sz @ pb.c_hat_y - pb.zref_const_y
        b = np.zeros(pb.n)
        b[self._ix] = w * (self._Mb.T @ rx)
        b[self._iy] = w * (self._Mb.T @ ry)
        return self._Q, b, 0.5 * w * float(rx @ rx + ry @ ry)


class FootstepRegularizationTerm:
    """Keeps the QP strictly convex in footsteps that no horizon sample constrains.

    A footstep variable that no sample of the horizon uses (its landing lies past the last
    sample, or the gait stops before it) has no cost at all; it is pulled towards its nominal
    place, the previous foot plus the standing lateral offset. Footsteps that the horizon
    uses get no regularization (weight 0), so this term does not bias the walking.
    """

    name = "footstep_regularization"

    def __init__(self, weight: float = 1e-3):
        self.weight = weight

    def matrices(self, pb: HorizonProblem):
        n, w = pb.n, self.weight
        Q = np.zeros((n, n)); b = np.zeros(n); c = 0.0
        used = pb.V.sum(axis=0) > 0
        fixed = pb.feet[pb.schedule.support0]
        for j in range(pb.m):
            if used[j]:
                continue
            if j < len(pb.schedule.landings):
                sign = 1.0 if pb.schedule.landings[j].side == "left" else -1.0
                yaw_prev = fixed[2] if j == 0 else pb.landing_yaws[j - 1]
                offset = rot2(yaw_prev) @ np.array([0.0, sign * pb.params.foot.lateral_separation])
            else:  # an unused slot: pinned on the fixed foot, it enters no constraint
                offset = np.zeros(2)
            for ax, sl in ((0, pb.fx), (1, pb.fy)):
                M = np.zeros(n)
                M[sl.start + j] = 1.0
                if 0 < j < len(pb.schedule.landings):  # F_j - F_{j-1} - offset
                    M[sl.start + j - 1] = -1.0
                    r = -offset[ax]
                else:  # F_j - (fixed + offset)
                    r = -(fixed[ax] + offset[ax])
                Qa, ba, ca = residual_term(w, M[None, :], np.array([r]))
                Q += Qa; b += ba; c += ca
        return Q, b, c


# ----------------------------------------------------------------------------------------
# Objective terms of the orientation QP (Herdt 2010b; thesis eq. 4.17)
# ----------------------------------------------------------------------------------------
class YawRateTerm:
    """(beta/2)||C_theta_dot(k+1) - omega_ref||^2 (Herdt 2010b)."""

    name = "yaw_rate"

    def __init__(self, weight: float):
        self.weight = weight

    def matrices(self, pb: YawProblem):
        pm, w = pb.pm, weight_of(self, pb)
        if getattr(self, "_key", None) != (pb.n, w):
            self._Q = np.zeros((pb.n, pb.n))
            self._Q[:pb.N, :pb.N] = w * (pm.Uv.T @ pm.Uv)
            self._key = (pb.n, w)
        r = pm.Sv @ pb.theta_hat - pb.yaw_rate_reference
        b = np.zeros(pb.n)
        b[:pb.N] = w * (pm.Uv.T @ r)
        return self._Q, b, 0.5 * w * float(r @ r)


class YawAngleTerm:
    """(beta/2)||C_theta(k+1) - Theta^0||^2 (eq. 4.17, first term); off without a target."""

    name = "yaw_angle"

    def __init__(self, weight: float):
        self.weight = weight

    def matrices(self, pb: YawProblem):
        if pb.yaw_target is None:
            return np.zeros((pb.n, pb.n)), np.zeros(pb.n), 0.0
        M = np.zeros((pb.N, pb.n)); M[:, :pb.N] = pb.pm.Up
        r = pb.pm.Sp @ pb.theta_hat - pb.yaw_target
        return residual_term(weight_of(self, pb), M, r)


class YawJerkTerm:
    name = "yaw_jerk"
    constant = True

    def __init__(self, weight: float):
        self.weight = weight

    def matrices(self, pb: YawProblem):
        Q = np.zeros((pb.n, pb.n))
        Q[np.arange(pb.N), np.arange(pb.N)] = self.weight
        return Q, np.zeros(pb.n), 0.0


class FootYawTerm:
    """(gamma/2) sum_j (F_theta_j - C_theta(t_land_j))^2: each foot lands along the trunk.

    A footstep slot with no landing is pinned to the current yaw (it is unused).
    """

    name = "foot_yaw"

    def __init__(self, weight: float):
        self.weight = weight

    def matrices(self, pb: YawProblem):
        rows, rs = [], []
        for j in range(pb.m):
            M = np.zeros(pb.n)
            M[pb.N + j] = 1.0
            if j < len(pb.schedule.landings):
                i = pb.landing_sample(j)
                M[:pb.N] -= pb.pm.Up[i]
                r = -pb.pm.Sp[i] @ pb.theta_hat
            else:
                r = -pb.theta_hat[0]
            rows.append(M)
            rs.append(r)
        return residual_term(self.weight, np.array(rows), np.array(rs))
