"""The planner's terms in the pattern generator's QPs (thesis §5.2.2, §5.2.3).

- :class:`VectorFieldTerm` (position QP) replaces the constant-velocity term of eq. 3.14 by
  eq. 5.1: the reference velocity at each horizon sample follows the vector field theta*
  linearized around the current CoM position c_0,

      v_ref,j = v R(theta_j) u,   theta_j = theta0 + grad theta . (c_j - c_0),

  with u = (s, e) the robot-frame unit command (forward s = 1, backward s = -1, lateral
  e = +-1) and R the planar rotation. The CoM positions c_j are affine in the decision vector,
  so to keep the objective quadratic R(theta_j) is linearized too, R(theta0) + R'(theta0)
  (theta_j - theta0): the error of each sample is affine in the decision vector (eq. 5.1).
- :class:`VisibilityConstraint` (yaw QP): the trunk yaw at every horizon sample keeps the
  landmark within ``limit`` of the camera axis, |yaw_j - atan2(O - c_j)| <= limit, with c_j
  the CoM positions predicted by the previous plan (the yaw QP runs before the position QP).
  Together with :class:`~vbdrake.locomotion.terms.YawAngleTerm` tracking the heading this is
  the orientation QP of §5.2.3.

Both read their inputs from ``problem.extras`` (filled by the generator's ``mpc_extras``):

- ``extras["vector_field"]``: dict(theta0 (rad), grad (2,) rad/m, unit (2,), speed (m/s));
  absent or speed 0: the reference velocity is zero (the robot stops).
- ``extras["visibility"]``: dict(landmark (2,), limit (rad), predicted_com (N, 2)).
"""

from __future__ import annotations

import math

import numpy as np

from vbdrake.geometry import rot2
from vbdrake.locomotion.problem import HorizonProblem, YawProblem, weight_of
from vbdrake.locomotion.terms import FootstepVelocityTerm


def field_reference(vf) -> np.ndarray:
    """v R(theta0) u: the field's reference velocity (world) at the linearization point, from
    ``extras["vector_field"]``; zero when it is absent or its speed is 0."""
    if vf is None or float(vf["speed"]) == 0.0:
        return np.zeros(2)
    return float(vf["speed"]) * (rot2(float(vf["theta0"])) @ np.asarray(vf["unit"], float))


class VectorFieldTerm:
    """(w/2) sum_j ||C_dot_j - v_ref,j(C_j)||^2 with the linearized field (eq. 5.1)."""

    name = "vector_field"

    def __init__(self, weight: float):
        self.weight = weight
        self._key = None

    def _maps(self, pb: HorizonProblem):
        """Velocity and position maps restricted to one axis' jerks (constant per pm)."""
        key = (id(pb.pm), pb.n)
        if self._key != key:
            self._key = key
            self._Uv, self._Up = pb.pm.Uv, pb.pm.Up
        return self._Uv, self._Up

    def affine_error(self, pb: HorizonProblem):
        """(M (2N, n), r (2N,)): the stacked errors [e_x; e_y] = M x + r of eq. 5.1."""
        N, n, pm = pb.N, pb.n, pb.pm
        Uv, Up = self._maps(pb)
        vf = pb.extras.get("vector_field")
        speed = 0.0 if vf is None else float(vf["speed"])
        M = np.zeros((2 * N, n))
        M[:N, pb.jx] = Uv
        M[N:, pb.jy] = Uv
        r = np.concatenate([pm.Sv @ pb.c_hat_x, pm.Sv @ pb.c_hat_y])  # eq. 3.11
        if speed == 0.0:
            return M, r
        gx, gy = (float(g) for g in vf["grad"])
        w0 = field_reference(vf)  # reference at c_0
        w1 = np.array([-w0[1], w0[0]])  # d w / d theta = R(theta0 + pi/2) u v
        # delta_j = grad . (C_j - c_0): affine in the jerks of both axes (eq. 3.10)
        px_free = pm.Sp @ pb.c_hat_x - pb.c_hat_x[0]
        py_free = pm.Sp @ pb.c_hat_y - pb.c_hat_y[0]
        r_delta = gx * px_free + gy * py_free
        # e = C_dot - w0 - w1 delta  (x: first N rows, y: last N)
        M[:N, pb.jx] -= w1[0] * gx * Up
        M[:N, pb.jy] -= w1[0] * gy * Up
        M[N:, pb.jx] -= w1[1] * gx * Up
        M[N:, pb.jy] -= w1[1] * gy * Up
        r[:N] -= w0[0] + w1[0] * r_delta
        r[N:] -= w0[1] + w1[1] * r_delta
        return M, r

    def reference_velocity(self, pb: HorizonProblem, x: np.ndarray) -> np.ndarray:
        """(N, 2) v_ref,j of the linearized field at the CoM positions of solution ``x``."""
        M, r = self.affine_error(pb)
        e = M @ x + r
        Mvx, rvx, Mvy, rvy = pb.com_velocity_map()
        vel = np.column_stack([Mvx @ x + rvx, Mvy @ x + rvy])
        return vel - np.column_stack([e[:pb.N], e[pb.N:]])

    def matrices(self, pb: HorizonProblem):
        M, r = self.affine_error(pb)
        w = weight_of(self, pb)
        return w * (M.T @ M), w * (M.T @ r), 0.5 * w * float(r @ r)


class FieldFootstepVelocityTerm(FootstepVelocityTerm):
    """:class:`~vbdrake.locomotion.terms.FootstepVelocityTerm` with the field's reference at
    the current CoM, v R(theta0) (s, e), for every footstep: the velocity the footsteps carry
    over a stride. Eq. 5.1's instantaneous term, like eq. 3.14's, penalizes the sway, which is
    along a lateral reference, so the holonomic correction's sideways motion (§5.3) barely
    happens without it (planner-holonomic: 0.013 m/s of a 0.06 m/s command, median)."""

    name = "field_footstep_velocity"

    def world_reference(self, pb: HorizonProblem, j: int) -> tuple[float, float]:
        v = field_reference(pb.extras.get("vector_field"))
        return float(v[0]), float(v[1])


def unwrap_near(angles, reference: float) -> np.ndarray:
    """Angles shifted by multiples of 2 pi: the first nearest ``reference``, then continuous."""
    a = np.atleast_1d(np.asarray(angles, float))
    first = reference + (a[0] - reference + math.pi) % (2 * math.pi) - math.pi
    return np.unwrap(np.r_[first, a[1:]])


class VisibilityConstraint:
    """|C_theta(k+1) - atan2(O - C_xy(k+1))| <= limit: the landmark stays in view (§5.2.3).

    Rows on the trunk-yaw jerks only. When the current bearing already exceeds the limit (a
    start outside it, or a prediction error), the bounds of the early samples are widened
    to include it, shrinking back linearly over the horizon; and a band out of reach of the
    foot-yaw limits is moved to touch their reach (see :meth:`matrices`), so that the
    constraint does not make the yaw QP infeasible by itself.
    """

    name = "visibility"

    def matrices(self, pb: YawProblem):
        vis = pb.extras.get("visibility")
        if vis is None:
            return np.zeros((0, pb.n)), np.zeros(0), np.zeros(0)
        N = pb.N
        O = np.asarray(vis["landmark"], float)
        c = np.asarray(vis["predicted_com"], float)
        limit = float(vis["limit"])
        yaw0 = float(pb.theta_hat[0])
        los = unwrap_near(np.arctan2(O[1] - c[:, 1], O[0] - c[:, 0]), yaw0)  # line of sight
        free = pb.pm.Sp @ pb.theta_hat
        lo, hi = los - limit, los + limit
        bearing0 = float(vis.get("bearing_now", 0.0))
        excess = abs(bearing0) - limit
        if excess > 0:  # widen towards the side the yaw is on, shrinking to zero at N
            fade = excess * (1.0 - np.arange(1, N + 1) / N)
            if bearing0 > 0:  # landmark to the left: the yaw lies below lo
                lo = lo - fade
            else:
                hi = hi + fade
        # keep every sample's band within reach of the foot-yaw limits (eq. 4.18, 4.19): the
        # trunk stays within max_trunk_foot_yaw of its support foot, which turns at most
        # max_relative_foot_yaw per step from the foot on the ground; where the visibility band
        # misses that reach (the line of sight swinging fast close to the landmark), it is
        # moved to touch it: the orientation QP must stay feasible, the generator drops the
        # whole tick's plan otherwise
        p = pb.params
        f0 = pb.feet[pb.schedule.support0][2]
        feet = [pb.feet["left"][2], pb.feet["right"][2]]
        for i, sidx in enumerate(pb.schedule.support_index):
            if sidx < 0:
                r_lo, r_hi = max(feet) - p.max_trunk_foot_yaw, min(feet) + p.max_trunk_foot_yaw
            else:
                turn = p.max_relative_foot_yaw * max(int(sidx), 0)
                r_lo = f0 - turn - p.max_trunk_foot_yaw
                r_hi = f0 + turn + p.max_trunk_foot_yaw
            # the band is unwrapped near the current yaw; the foot yaws may sit 2 pi away
            shift = 2 * math.pi * round((yaw0 - 0.5 * (r_lo + r_hi)) / (2 * math.pi))
            r_lo, r_hi = r_lo + shift, r_hi + shift
            if hi[i] < r_lo + 1e-3:
                hi[i] = r_lo + 1e-3
            if lo[i] > r_hi - 1e-3:
                lo[i] = r_hi - 1e-3
        A = np.zeros((N, pb.n))
        A[:, :N] = pb.pm.Up
        return A, lo - free, hi - free
