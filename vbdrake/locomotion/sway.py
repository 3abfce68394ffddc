"""The shortest CoM path a gait allows on a straight walk: a lower bound on the sway.

Walking, the ZMP must stay under the support: in single support inside the sole shrunk by
the ZMP margins, in double support inside the hull of both. With the cart-table (LIPM) model
z = c - c_ddot / omega^2 the CoM must therefore sway towards each support foot, and its path
is longer than the line it progresses along. :func:`minimum_com_path` finds, for a periodic
straight walk at a given speed with the gait of ``WalkingParameters`` (single and double
support times, sole, margins, CoM height, and the narrowest stance the reachability polygon
allows), the CoM trajectory of least path length over one stride: a second-order cone
program (MathematicalProgram, one Lorentz cone per sample)::

    min  sum_k |c_{k+1} - c_k|
    s.t. z_k = c_k - (c_{k+1} - 2 c_k + c_{k-1}) / (omega dt)^2  in the support of sample k,
         c_{k+N} = c_k + (2 L, 0)                                (periodic, stride 2 L)

with L = speed * step period, the feet at x = 0, L, 2L, ... and y = -+ stance / 2. No walking
controller with that gait and those footsteps can have a shorter CoM path: it is a bound
on what a planner's raw CoM path can be against the length of the path it follows (the
thesis's eq. 3.14 MPC tracks a velocity, it does not minimize the path, so it is above it).
The step positions are fixed to the periodic pattern; wider stances only sway more.

:func:`minimum_com_path_on_footsteps` solves the same program on a run's own footsteps
(positions, yaws, landing and lift-off times), from rest to rest: the least CoM path those
footsteps allow, to set a run's raw CoM path against.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from vbdrake.geometry import place, polygon_halfplanes
from vbdrake.locomotion.problem import inner_sole
from vbdrake.parameters import WalkingParameters


@dc.dataclass
class SwayBound:
    speed: float  # m/s of the walk
    stride: float  # m, two steps
    path_per_stride: float  # m, the least CoM path over one stride
    ratio: float  # path_per_stride / stride (>= 1)
    sway_peak_to_peak: float  # m, lateral extent of that CoM trajectory
    t: np.ndarray  # (N,) s
    com: np.ndarray  # (N, 2) m
    zmp: np.ndarray  # (N, 2) m


def narrowest_stance(params: WalkingParameters) -> float:
    """The smallest lateral distance between the feet the reachability polygon allows."""
    return float(np.min(np.abs(params.reachability_y)))


def _least_com_path(params: WalkingParameters, dt: float, supports, shift=None, com0=None):
    """The program of the module doc over n = len(supports) samples. ``supports[k]``: the
    placed inner soles (each (4, 2), world) under sample k -- one: the ZMP in it; more: in
    their hull (a convex combination of their corners). Periodic with ``shift`` (c_n = c_0 +
    shift), or from rest at ``com0`` to rest (c_-1 = c_0 = com0, c_n = c_n-1). Returns the
    CoM samples (n, 2) and their ZMPs (n, 2)."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram

    n = len(supports)
    periodic = shift is not None
    shift = np.zeros(2) if shift is None else np.asarray(shift, float)
    k2 = params.com_height / (params.gravity * dt ** 2)

    def sample(i):  # (index in 0..n-1, the offset added to it)
        if periodic:
            q, r = divmod(i, n)
            return r, q * shift
        return min(max(i, 0), n - 1), np.zeros(2)

    prog = MathematicalProgram()
    c = prog.NewContinuousVariables(n, 2, "c")
    s = prog.NewContinuousVariables(n if periodic else n - 1, "s")  # s_k >= |c_k+1 - c_k|
    if com0 is not None:
        prog.AddBoundingBoxConstraint(com0, com0, c[0])
    zmap = []  # z_k = sum_j w_j c_idx_j + const_k
    for k, polys in enumerate(supports):
        idx, const = [], np.zeros(2)
        for i, w in zip((k - 1, k, k + 1), (-k2, 1 + 2 * k2, -k2)):
            r, off = sample(i)
            idx.append((r, w))
            const = const + w * off
        zmap.append((idx, const))
        rows = [r for r, _ in idx]
        ws = np.array([w for _, w in idx])
        x = np.concatenate([c[rows, 0], c[rows, 1]])
        if len(polys) == 1:  # N z <= d on the sole
            N, d = polygon_halfplanes(polys[0])
            A = np.hstack([np.outer(N[:, 0], ws), np.outer(N[:, 1], ws)])
            prog.AddLinearConstraint(A, np.full(len(d), -np.inf), d - N @ const, x)
        else:  # z = verts^T lam, lam in the simplex
            verts = np.vstack(polys)
            lam = prog.NewContinuousVariables(len(verts), f"lam{k}")
            prog.AddBoundingBoxConstraint(0.0, 1.0, lam)
            prog.AddLinearEqualityConstraint(np.ones((1, len(verts))), [1.0], lam)
            for dim in range(2):
                A = np.zeros((1, 6 + len(verts)))
                A[0, 3 * dim:3 * dim + 3] = ws
                A[0, 6:] = -verts[:, dim]
                prog.AddLinearEqualityConstraint(A, [-const[dim]], np.concatenate([x, lam]))
    M = np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 0, -1.0, 0], [0, 0, 1.0, 0, -1.0]])
    for k in range(len(s)):  # (s_k, c_k+1 - c_k) in the Lorentz cone
        r, off = sample(k + 1)
        prog.AddLorentzConeConstraint(M, np.r_[0.0, off], np.r_[s[k], c[r], c[k]])
    prog.AddLinearCost(np.ones(len(s)), 0.0, s)
    result = ClarabelSolver().Solve(prog)
    if not result.is_success():
        raise RuntimeError(f"least CoM path: no solution ({result.get_solution_result()})")
    com = result.GetSolution(c)
    if com0 is not None:  # fixed by its bounds; the interior-point solver returns it to 1e-22
        com[0] = com0
    zmp = np.array([sum(w * com[r] for r, w in idx) + const for idx, const in zmap])
    return com, zmp


def _timing(params: WalkingParameters, dt: float) -> tuple[int, int]:
    n_ss, n_ds = params.single_support / dt, params.double_support / dt
    if abs(n_ss - round(n_ss)) > 1e-9 or abs(n_ds - round(n_ds)) > 1e-9:
        raise ValueError(f"dt {dt} must divide the single ({params.single_support}) and double "
                         f"({params.double_support}) support times")
    return round(n_ss), round(n_ds)


def minimum_com_path(params: WalkingParameters, speed: float, dt: float = 0.01,
                     stance: float | None = None) -> SwayBound:
    """The least CoM path of a periodic straight walk at ``speed`` (see the module doc).
    ``stance``: the lateral distance between the feet (default :func:`narrowest_stance`).
    Raises ValueError for a speed that is not positive or a ``dt`` that does not divide the
    single and double support times, and RuntimeError if the program has no solution."""
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive number, got {speed!r}")
    n_ss, n_ds = _timing(params, dt)
    n_step = n_ss + n_ds
    L = speed * params.step_period
    w = stance if stance is not None else narrowest_stance(params)
    # right at (0, -w/2), left at (L, w/2), right at (2L, -w/2)
    soles = [place(inner_sole(params), (i * L, (-0.5 if i % 2 == 0 else 0.5) * w, 0.0))
             for i in range(3)]
    supports = [[soles[k // n_step]] if k % n_step < n_ss
                else [soles[k // n_step], soles[k // n_step + 1]] for k in range(2 * n_step)]
    com, zmp = _least_com_path(params, dt, supports, shift=(2 * L, 0.0))
    path = _path_length(np.vstack([com, com[0] + [2 * L, 0.0]]))
    return SwayBound(speed, 2 * L, path, path / (2 * L), float(np.ptp(com[:, 1])),
                     np.arange(len(com)) * dt, com, zmp)


def _path_length(xy: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def minimum_com_path_on_footsteps(params: WalkingParameters, footsteps, com0, t_end: float,
                                  dt: float = 0.01) -> tuple[float, np.ndarray]:
    """The least CoM path from rest at ``com0`` over [0, t_end] for given footsteps, each
    (x, y, yaw, t_land, t_lift) with t_lift NaN for a foot that stays: the ZMP inside the
    shrunk sole of the one foot down, or the hull of both; at rest at both ends. Returns
    (path length, CoM samples (N + 1, 2)). The same program as :func:`minimum_com_path`,
    not periodic: what a run's own footsteps allow its CoM, whatever the controller."""
    steps = np.asarray(footsteps, float).reshape(-1, 5)
    sole = inner_sole(params)
    supports = []
    for k in range(int(round(t_end / dt)) + 1):
        t = k * dt
        down = [f for f in steps if f[3] <= t + 1e-9 and not f[4] <= t + 1e-9]
        if not down:
            raise ValueError(f"no foot down at t = {t:.3f} s")
        supports.append([place(sole, f[:3]) for f in down[-2:]])
    com, _ = _least_com_path(params, dt, supports, com0=np.asarray(com0, float))
    return _path_length(com), com
