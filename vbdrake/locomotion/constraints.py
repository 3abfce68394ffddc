"""Constraint sets of the Herdt MPC's two QPs (thesis eq. 3.17, 4.18-4.19): each an object with
``name`` and ``matrices(problem) -> (A, lb, ub)``, the rows lb <= A x <= ub on the problem's
decision vector (:class:`~vbdrake.locomotion.problem.HorizonProblem`,
:class:`~vbdrake.locomotion.problem.YawProblem`).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from vbdrake.geometry import place, polygon_halfplanes, rot2
from vbdrake.locomotion.problem import HorizonProblem, YawProblem, cached_halfplanes, inner_sole
from vbdrake.locomotion.timing import other_side


# ----------------------------------------------------------------------------------------
# Constraint sets of the position QP
# ----------------------------------------------------------------------------------------
class ZmpSupportConstraint:
    """The ZMP inside the (margin-shrunk) support polygon at every sample (eq. 3.17)."""

    name = "zmp_support"

    def matrices(self, pb: HorizonProblem):
        p, pm = pb.params, pb.pm
        inner = inner_sole(p)
        n_loc, d_loc = cached_halfplanes(("sole", p.foot.length, p.foot.width, p.zmp_margin_x,
                                          p.zmp_margin_y), lambda: inner)
        rx, ry = pm.Sz @ pb.c_hat_x, pm.Sz @ pb.c_hat_y  # eq. 3.12, free response
        f0 = pb.feet[pb.schedule.support0]
        n0 = n_loc @ rot2(f0[2]).T
        d0 = d_loc + n0 @ np.array(f0[:2])
        sidx = np.asarray(pb.schedule.support_index)
        # Per sample: the support foot's yaw and the world-frame half-planes of its sole.
        yaws = np.where(sidx >= 1, pb.landing_yaws[np.maximum(sidx, 1) - 1], f0[2])
        c, s_ = np.cos(yaws), np.sin(yaws)
        nrm = np.empty((len(sidx), len(d_loc), 2))
        nrm[:, :, 0] = c[:, None] * n_loc[:, 0] - s_[:, None] * n_loc[:, 1]
        nrm[:, :, 1] = s_[:, None] * n_loc[:, 0] + c[:, None] * n_loc[:, 1]
        off = np.where((sidx == 0)[:, None], d0[None, :], d_loc[None, :])
        k = len(d_loc)
        nrm = nrm.reshape(-1, 2)
        off = off.reshape(-1)
        idx = np.repeat(np.arange(len(sidx)), k)
        var = np.repeat(sidx, k)
        if np.any(sidx < 0):  # standing samples: the hull of both soles instead
            pts = np.vstack([place(inner, pb.feet["left"]), place(inner, pb.feet["right"])])
            nh, dh = polygon_halfplanes(pts)
            hull_samples = np.nonzero(sidx < 0)[0]
            keep = var >= 0
            nrm = np.vstack([nrm[keep], np.tile(nh, (len(hull_samples), 1))])
            off = np.concatenate([off[keep], np.tile(dh, len(hull_samples))])
            idx = np.concatenate([idx[keep], np.repeat(hull_samples, len(dh))])
            var = np.concatenate([var[keep], np.full(len(hull_samples) * len(dh), -1)])
        A = np.zeros((len(off), pb.n))
        Uz = pm.Uz[idx]
        A[:, pb.jx] = nrm[:, :1] * Uz
        A[:, pb.jy] = nrm[:, 1:] * Uz
        rows = np.nonzero(var >= 1)[0]
        A[rows, pb.fx.start + var[rows] - 1] = -nrm[rows, 0]
        A[rows, pb.fy.start + var[rows] - 1] = -nrm[rows, 1]
        ub = off - nrm[:, 0] * rx[idx] - nrm[:, 1] * ry[idx]
        return A, np.full_like(ub, -np.inf), ub


class FootstepReachabilityConstraint:
    """Each footstep inside the reachable polygon of the foot before it (no leg crossing)."""

    name = "footstep_reachability"

    def matrices(self, pb: HorizonProblem):
        p = pb.params
        rows, ubs = [], []
        prev_side = pb.schedule.support0
        prev_pose = pb.feet[prev_side]
        for j, landing in enumerate(pb.schedule.landings):
            support_side = other_side(landing.side)
            n_loc, d_loc = cached_halfplanes(
                ("reach", support_side, tuple(p.reachability_x), tuple(p.reachability_y)),
                lambda: p.reachability_polygon(support_side))
            yaw_prev = prev_pose[2] if j == 0 else pb.landing_yaws[j - 1]
            nw = n_loc @ rot2(yaw_prev).T
            A = np.zeros((len(d_loc), pb.n))
            A[:, pb.fx.start + j] = nw[:, 0]
            A[:, pb.fy.start + j] = nw[:, 1]
            ub = d_loc.copy()
            if j == 0:  # relative to the fixed support foot
                ub = ub + nw @ np.array(prev_pose[:2])
            else:  # relative to the previous (variable) footstep
                A[:, pb.fx.start + j - 1] -= nw[:, 0]
                A[:, pb.fy.start + j - 1] -= nw[:, 1]
            rows.append(A)
            ubs.append(ub)
        if not rows:
            return np.zeros((0, pb.n)), np.zeros(0), np.zeros(0)
        A = np.vstack(rows)
        ub = np.concatenate(ubs)
        return A, np.full_like(ub, -np.inf), ub


class ComVelocityLimit:
    """|CoM velocity| bounded in the trunk frame at samples from ``first`` on (the thesis's
    maximal velocities, ch. 4.5: a servo term alone does not bound the walking speed).

    ``soft``: a limit of the task, below the ZMP and reachability constraints of balance:
    :class:`~vbdrake.locomotion.mpc.HerdtMpc` (with ``relax_soft``) solves a tick that is
    infeasible with it once more without it (the problem's ``relaxed`` flag). An instantaneous
    velocity bound cannot always be kept: in single support the ZMP, confined to the stance sole, has almost no authority over the CoM velocity at
    the coming exchange of support, so a plan that rides the bound there is infeasible at
    the next tick once the measured state is a few mm/s off it (vs-coupled, 5.9 s: the
    plan's 0.369 m/s at the landing against 0.35, the state 3 mm/s off; the position QP
    failed and the tick kept the last plan)."""

    name = "com_velocity_limit"

    def __init__(self, vx_max: float = 0.3, vy_max: float = 0.35, first: int = 2,
                 soft: bool = False):
        self.vx_max, self.vy_max, self.first = vx_max, vy_max, first
        self.soft = soft

    def matrices(self, pb: HorizonProblem):
        if self.soft and pb.flags.get("relaxed", False):
            return np.zeros((0, pb.n)), np.zeros(0), np.zeros(0)
        Mx, rx, My, ry = pb.com_velocity_map()
        c, s = np.cos(pb.trunk_yaw), np.sin(pb.trunk_yaw)
        rows = slice(self.first, pb.N)
        # Forward: c vx + s vy; lateral: -s vx + c vy.
        F = c[:, None] * Mx + s[:, None] * My
        f0 = c * rx + s * ry
        L = -s[:, None] * Mx + c[:, None] * My
        l0 = -s * rx + c * ry
        A = np.vstack([F[rows], L[rows]])
        r0 = np.concatenate([f0[rows], l0[rows]])
        lim = np.concatenate([np.full(pb.N - self.first, self.vx_max),
                              np.full(pb.N - self.first, self.vy_max)])
        return A, -lim - r0, lim - r0


class MeanVelocityLimit:
    """The walking speed bounded: the CoM's mean velocity in the trunk frame over every window
    of the horizon one oscillation period long, a step forward and two steps (the sway period)
    sideways: |c(j + w) - c(j)| <= v_max w T, c(0) the CoM now (the thesis's maximal
    velocities, ch. 4.4.4).

    Why the mean and not the instantaneous velocity (:class:`ComVelocityLimit`): within a step
    the CoM is slowest over the stance foot and fastest at the exchange of support, and its
    lateral velocity changes sign every step. A bound on the instantaneous velocity caps the
    walking speed well below the bound, and near it the QP becomes infeasible: late in a single
    support the CoM is ahead of the stance foot, no ZMP inside the sole can slow it down, and the
    measured velocity (which between samples overshoots the plan's) exceeds the bound it is held
    to two samples later. The mean over the period is what the footsteps carry and what a
    velocity reference (the decoupled scheme's) means.

    An infinite bound drops that axis. Sideways a mean bound is not enough on its own: over
    two steps it lets the first throw the CoM out faster than the next foot, which cannot
    cross the stance leg, can catch (vs-coupled fell at 1.6 s); the visual servo keeps the
    instantaneous lateral bound there.
    """

    name = "mean_velocity_limit"

    def __init__(self, vx_max: float, vy_max: float, forward_window: int, lateral_window: int):
        self.vx_max, self.vy_max = vx_max, vy_max
        self.windows = (forward_window, lateral_window)

    def matrices(self, pb: HorizonProblem):
        Mx, rx, My, ry = pb.com_position_map()
        N, n = pb.N, pb.n
        # Samples 0..N: row 0 is the CoM now (constant).
        Px = np.vstack([np.zeros((1, n)), Mx]); px = np.r_[pb.c_hat_x[0], rx]
        Py = np.vstack([np.zeros((1, n)), My]); py = np.r_[pb.c_hat_y[0], ry]
        T = pb.params.sampling_period
        rows, lo, hi = [], [], []
        for axis, (w, vmax) in enumerate(zip(self.windows, (self.vx_max, self.vy_max))):
            if not math.isfinite(vmax):  # no limit on this axis
                continue
            w = min(max(int(w), 1), N)
            j0 = np.arange(0, N - w + 1)
            j1 = j0 + w
            th = pb.trunk_yaw[j1 - 1]  # the trunk's yaw at the window's end
            c, s = np.cos(th), np.sin(th)
            if axis == 0:  # forward: c dx + s dy
                a, b = c, s
            else:  # lateral: -s dx + c dy
                a, b = -s, c
            A = a[:, None] * (Px[j1] - Px[j0]) + b[:, None] * (Py[j1] - Py[j0])
            r = a * (px[j1] - px[j0]) + b * (py[j1] - py[j0])
            lim = vmax * w * T
            rows.append(A); lo.append(-lim - r); hi.append(lim - r)
        return np.vstack(rows), np.concatenate(lo), np.concatenate(hi)


class TightenedZmpSupportConstraint:
    """:class:`ZmpSupportConstraint` with the support polygons shrunk more over the horizon
    (constraint tightening, as in tube MPC): the first ``first`` samples get the usual
    margin-shrunk soles, later ones ``delta`` less on every side, reached linearly over
    ``ramp`` samples.

    A plan then keeps its later ZMPs inside their bound, and at the next tick, started from a
    measured state slightly off the plan, the sample that was second, now first, has room to
    take the difference up. The difference: the plant holds the ZMP over its time step while
    the plan moves it continuously, which lags the applied ZMP by half a step (5 mm at 2 m/s
    when the ZMP crosses the foot), 6 mm/s of CoM velocity per sample. Without the tightening
    an objective that drives the ZMP to the edge of the soles at every sample (the visual term
    of the coupled servo) leaves plans that the next tick cannot follow: infeasible by
    0.5-8 mm at the first sample (vs-coupled-beta from 0.7 s). (vs-coupled's failure at 5.9 s
    was the ZMP bounds together with the lateral velocity bound, feasible without either:
    :class:`ComVelocityLimit`, soft since.)
    """

    name = "zmp_support"

    def __init__(self, delta: float = 0.01, first: int = 1, ramp: int = 1):
        self.delta, self.first, self.ramp = delta, first, max(1, int(ramp))
        self._base = ZmpSupportConstraint()

    def sample_tightening(self, N: int, relaxed: bool = False) -> np.ndarray:
        """The extra margin at each sample 1..N (m); none when ``relaxed`` (the problem's
        ``relaxed`` flag: the MPC's second solve of an infeasible tick)."""
        if relaxed:
            return np.zeros(N)
        i = np.arange(N)
        return self.delta * np.clip((i + 1 - self.first) / self.ramp, 0.0, 1.0)

    @staticmethod
    def _sample_of_rows(A, pb):
        """The sample of each ZMP row: the last jerk it depends on (U_z is lower triangular
        with a non-zero diagonal)."""
        J = np.abs(A[:, pb.jx]) + np.abs(A[:, pb.jy])
        nz = J > 1e-12
        return pb.N - 1 - np.argmax(nz[:, ::-1], axis=1)

    def matrices(self, pb: HorizonProblem):
        p = pb.params
        extra = self.sample_tightening(pb.N, pb.flags.get("relaxed", False))
        As, ubs = [], []
        for d in np.unique(extra):
            q = pb if d == 0.0 else dc.replace(pb, params=dc.replace(
                p, zmp_margin_x=p.zmp_margin_x + d, zmp_margin_y=p.zmp_margin_y + d))
            A, _, ub = self._base.matrices(q)
            keep = extra[self._sample_of_rows(A, pb)] == d
            As.append(A[keep]); ubs.append(ub[keep])
        A, ub = np.vstack(As), np.concatenate(ubs)
        return A, np.full_like(ub, -np.inf), ub


# ----------------------------------------------------------------------------------------
# Constraint sets of the orientation QP (thesis eq. 4.18-4.19)
# ----------------------------------------------------------------------------------------
class YawLimitConstraint:
    """|trunk - support foot| <= max (eq. 4.18) and |F_j - F_{j-1}| <= max (eq. 4.19)."""

    name = "yaw_limits"

    def matrices(self, pb: YawProblem):
        p, N, n = pb.params, pb.N, pb.n
        f0 = pb.feet[pb.schedule.support0][2]
        sidx = np.asarray(pb.schedule.support_index)
        free = pb.pm.Sp @ pb.theta_hat
        lim = p.max_trunk_foot_yaw
        # One row per sample against its support foot: theta_i - yaw_foot(i) in [-lim, lim].
        A = np.zeros((N, n))
        A[:, :N] = pb.pm.Up
        var = np.nonzero(sidx >= 1)[0]
        A[var, N + sidx[var] - 1] = -1.0
        yaw_fixed = np.where(sidx >= 1, 0.0, f0)
        lb = yaw_fixed - lim - free
        ub = yaw_fixed + lim - free
        hull = np.nonzero(sidx < 0)[0]
        if len(hull):  # standing: within the limit of both feet
            yl, yr = pb.feet["left"][2], pb.feet["right"][2]
            lb[hull] = max(yl, yr) - lim - free[hull]
            ub[hull] = min(yl, yr) + lim - free[hull]
        # Successive footsteps (eq. 4.19).
        k = len(pb.schedule.landings)
        R = np.zeros((k, n))
        R[np.arange(k), N + np.arange(k)] = 1.0
        R[np.arange(1, k), N + np.arange(k - 1)] = -1.0
        rlb = np.full(k, -p.max_relative_foot_yaw)
        rub = np.full(k, p.max_relative_foot_yaw)
        if k:
            rlb[0] += f0
            rub[0] += f0
        return np.vstack([A, R]), np.concatenate([lb, rlb]), np.concatenate([ub, rub])
