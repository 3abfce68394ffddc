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
import math
import time

import numpy as np
from scipy.spatial import ConvexHull

from vbdrake.locomotion.cart_table import PredictionMatrices, prediction_matrices
from vbdrake.locomotion.qp import PluggableQp, QpResult
from vbdrake.locomotion.timing import HorizonSchedule, other_side
from vbdrake.parameters import WalkingParameters


def rot2(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def polygon_halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals (k, 2), offsets (k,)) with n . p <= d inside a convex polygon."""
    hull = ConvexHull(np.asarray(poly, float))
    eq = hull.equations  # n . p + e <= 0 inside, n unit
    return eq[:, :2], -eq[:, 2]


_HALFPLANE_CACHE: dict = {}


def cached_halfplanes(key, poly_fn):
    """Half-planes of a constant polygon (the inner sole, the reachability polygons)."""
    if key not in _HALFPLANE_CACHE:
        _HALFPLANE_CACHE[key] = polygon_halfplanes(poly_fn())
    return _HALFPLANE_CACHE[key]


def inner_sole(params: WalkingParameters) -> np.ndarray:
    """The sole shrunk by the ZMP security margins, in the foot frame, ccw (4, 2)."""
    a = 0.5 * params.foot.length - params.zmp_margin_x
    b = 0.5 * params.foot.width - params.zmp_margin_y
    return np.array([[a, b], [-a, b], [-a, -b], [a, -b]])


def place(poly_local: np.ndarray, pose) -> np.ndarray:
    x, y, yaw = pose
    return poly_local @ rot2(yaw).T + np.array([x, y])


# ----------------------------------------------------------------------------------------
# The problem of one tick (shared by all terms and constraint sets)
# ----------------------------------------------------------------------------------------
@dc.dataclass
class HorizonProblem:
    """Everything the terms of one MPC tick need; built by :meth:`HerdtMpc.solve`."""

    params: WalkingParameters
    pm: PredictionMatrices
    t_k: float
    c_hat_x: np.ndarray  # (3,) CoM x, xd, xdd
    c_hat_y: np.ndarray
    schedule: HorizonSchedule
    feet: dict  # side -> (x, y, yaw) of the feet on the ground now
    reference_velocity: np.ndarray  # (vx, vy, wz) in the robot frame
    trunk_yaw: np.ndarray  # (N,) predicted trunk yaw at samples 1..N (from the yaw QP)
    landing_yaws: np.ndarray  # (m,) yaw of each future footstep (from the yaw QP)
    extras: dict = dc.field(default_factory=dict)  # inputs of plug-in terms (features...)
    # Per-tick data of the pieces (WalkingPatternGenerator): term weights by term name (a
    # term without an entry uses its constructor weight) and named flags (``stopping``,
    # ``standing``, ``relaxed``) that switch a term's or a constraint set's variant.
    weights: dict = dc.field(default_factory=dict)
    flags: dict = dc.field(default_factory=dict)

    # Filled by prepare():
    m: int = 2
    zref_const_x: np.ndarray | None = None  # (N,) ZMP reference part from fixed feet
    zref_const_y: np.ndarray | None = None
    V: np.ndarray | None = None  # (N, m) selection of the variable footsteps
    # Quantities derived from this problem that several terms use (a term computes one once
    # per tick and the others read it): a fresh problem is built every solve.
    cache: dict = dc.field(default_factory=dict)

    @property
    def N(self) -> int:
        return self.params.horizon

    # Index slices of the decision vector.
    @property
    def jx(self):
        return slice(0, self.N)

    @property
    def fx(self):
        return slice(self.N, self.N + self.m)

    @property
    def jy(self):
        return slice(self.N + self.m, 2 * self.N + self.m)

    @property
    def fy(self):
        return slice(2 * self.N + self.m, 2 * self.N + 2 * self.m)

    @property
    def n(self) -> int:
        return 2 * (self.N + self.m)

    def fixed_foot(self, index: int):
        """Pose of the fixed foot a support index <= 0 refers to."""
        return self.feet[self.schedule.support0]

    def prepare(self) -> None:
        N, m = self.N, self.m
        self.V = np.zeros((N, m))
        self.zref_const_x = np.zeros(N)
        self.zref_const_y = np.zeros(N)
        mid = 0.5 * (np.array(self.feet["left"][:2]) + np.array(self.feet["right"][:2]))
        f0 = self.feet[self.schedule.support0]
        for i, s in enumerate(self.schedule.support_index):
            if s < 0:
                self.zref_const_x[i], self.zref_const_y[i] = mid
            elif s == 0:
                self.zref_const_x[i], self.zref_const_y[i] = f0[0], f0[1]
            else:
                self.V[i, s - 1] = 1.0  # eq. 3.15: V selects the footstep of sample i

    # Predicted quantities as affine maps of the decision vector: (M, r) with value M x + r.
    def com_velocity_map(self):
        N, n, pm = self.N, self.n, self.pm
        Mx = np.zeros((N, n)); Mx[:, self.jx] = pm.Uv
        My = np.zeros((N, n)); My[:, self.jy] = pm.Uv
        return Mx, pm.Sv @ self.c_hat_x, My, pm.Sv @ self.c_hat_y  # eq. 3.11

    def com_position_map(self):
        N, n, pm = self.N, self.n, self.pm
        Mx = np.zeros((N, n)); Mx[:, self.jx] = pm.Up
        My = np.zeros((N, n)); My[:, self.jy] = pm.Up
        return Mx, pm.Sp @ self.c_hat_x, My, pm.Sp @ self.c_hat_y  # eq. 3.10

    def zmp_map(self):
        N, n, pm = self.N, self.n, self.pm
        Mx = np.zeros((N, n)); Mx[:, self.jx] = pm.Uz
        My = np.zeros((N, n)); My[:, self.jy] = pm.Uz
        return Mx, pm.Sz @ self.c_hat_x, My, pm.Sz @ self.c_hat_y  # eq. 3.12


def weight_of(term, pb) -> float:
    """The weight of ``term`` in this tick's problem: the pieces' per-tick weight by the
    term's name, or the term's own (constructor) weight."""
    return float(pb.weights.get(term.name, term.weight))


def residual_term(weight: float, M: np.ndarray, r: np.ndarray):
    """(Q, b, c) of (weight / 2) ||M x + r||^2."""
    return weight * (M.T @ M), weight * (M.T @ r), 0.5 * weight * float(r @ r)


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
    :class:`HerdtMpc` (with ``relax_soft``) solves a tick that is infeasible with it once more
    without it (the problem's ``relaxed`` flag). An instantaneous velocity bound cannot always be kept: in single support
    the ZMP, confined to the stance sole, has almost no authority over the CoM velocity at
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
# The orientation QP (Herdt 2010b; thesis eq. 4.17-4.19)
# ----------------------------------------------------------------------------------------
@dc.dataclass
class YawProblem:
    params: WalkingParameters
    pm: PredictionMatrices
    theta_hat: np.ndarray  # (3,) trunk yaw, rate, acceleration
    schedule: HorizonSchedule
    feet: dict
    yaw_rate_reference: float
    yaw_target: np.ndarray | None = None  # (N,) eq. 4.17's Theta^0 per sample, or None
    m: int = 2
    extras: dict = dc.field(default_factory=dict)  # inputs of plug-in terms
    weights: dict = dc.field(default_factory=dict)  # per-tick term weights (HorizonProblem)
    flags: dict = dc.field(default_factory=dict)

    @property
    def N(self):
        return self.params.horizon

    @property
    def n(self):
        return self.N + self.m

    def landing_sample(self, j: int) -> int:
        """Index (0-based) of the horizon sample at or just after landing j."""
        T = self.params.sampling_period
        t_land = self.schedule.landings[j].t_land
        i = int(round((t_land - self.schedule.times[0]) / T))
        return min(max(i, 0), self.N - 1)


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


# ----------------------------------------------------------------------------------------
# The MPC
# ----------------------------------------------------------------------------------------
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
    tightening (:class:`TightenedZmpSupportConstraint`) and sets marked ``soft`` (a
    :class:`ComVelocityLimit` of the task)."""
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
        (:class:`HorizonProblem`); ``inactive``: names of terms and constraint sets switched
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
