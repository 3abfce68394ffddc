"""The problem of one tick of the Herdt MPC (thesis eq. 3.10-3.17, 4.17-4.19): what every
objective term and constraint set of the two QPs reads.

:class:`HorizonProblem` is the position QP's (CoM jerks in x and y and the footstep positions,
decision vector ``[jerk_x (N), F_x (m), jerk_y (N), F_y (m)]``), :class:`YawProblem` the
orientation QP's (trunk yaw jerks and the landing yaws); both are built afresh by
:meth:`~vbdrake.locomotion.mpc.HerdtMpc.solve` every tick. The terms
(:mod:`vbdrake.locomotion.terms`) and the constraint sets (:mod:`vbdrake.locomotion.constraints`)
are objects with ``matrices(problem)``.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from vbdrake.geometry import polygon_halfplanes
from vbdrake.locomotion.cart_table import PredictionMatrices
from vbdrake.locomotion.timing import HorizonSchedule
from vbdrake.parameters import WalkingParameters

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


# ----------------------------------------------------------------------------------------
# The position QP's problem of one tick (shared by all its terms and constraint sets)
# ----------------------------------------------------------------------------------------
@dc.dataclass
class HorizonProblem:
    """Everything the terms of one MPC tick need; built by
    :meth:`~vbdrake.locomotion.mpc.HerdtMpc.solve`."""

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
# The orientation QP's problem (Herdt 2010b; thesis eq. 4.17-4.19)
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
