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
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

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


def minimum_com_path(params: WalkingParameters, speed: float, dt: float = 0.01,
                     stance: float | None = None) -> SwayBound:
    """The least CoM path of a periodic straight walk at ``speed`` (see the module doc).
    ``stance``: the lateral distance between the feet (default :func:`narrowest_stance`).
    Raises ValueError for a speed that is not positive or a ``dt`` that does not divide the
    single and double support times, and RuntimeError if the program has no solution."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram

    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive number, got {speed!r}")
    n_ss = params.single_support / dt
    n_ds = params.double_support / dt
    if abs(n_ss - round(n_ss)) > 1e-9 or abs(n_ds - round(n_ds)) > 1e-9:
        raise ValueError(f"dt {dt} must divide the single ({params.single_support}) and double "
                         f"({params.double_support}) support times")
    n_ss, n_ds = round(n_ss), round(n_ds)
    n_step = n_ss + n_ds
    N = 2 * n_step
    L = speed * params.step_period
    w = stance if stance is not None else narrowest_stance(params)
    hx = 0.5 * params.foot.length - params.zmp_margin_x
    hy = 0.5 * params.foot.width - params.zmp_margin_y
    box = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    # feet: right at (0, -w/2), left at (L, w/2), right at (2L, -w/2)
    feet = [np.array([0.0, -0.5 * w]), np.array([L, 0.5 * w]), np.array([2 * L, -0.5 * w])]
    omega2 = params.gravity / params.com_height
    shift = np.array([2 * L, 0.0])

    # z = c - (D c + e) / (omega^2 dt^2) per axis, D the periodic second difference, e the
    # stride carried across the wrap (c_N = c_0 + 2L, c_-1 = c_{N-1} - 2L) on x only
    D = -2.0 * np.eye(N) + np.eye(N, k=1) + np.eye(N, k=-1)
    D[0, -1] = D[-1, 0] = 1.0
    A = np.eye(N) - D / (omega2 * dt ** 2)
    e = np.zeros(N)
    e[0], e[-1] = -2 * L, 2 * L
    b = [-e / (omega2 * dt ** 2), np.zeros(N)]  # z_d = A c_d + b[d]

    prog = MathematicalProgram()
    c = [prog.NewContinuousVariables(N, "cx"), prog.NewContinuousVariables(N, "cy")]
    s = prog.NewContinuousVariables(N, "s")  # s_k >= |c_{k+1} - c_k|
    for k in range(N):
        step, phase = divmod(k, n_step)
        if phase < n_ss:  # single support on feet[step]: the shrunk sole
            for d, h in ((0, hx), (1, hy)):
                f = feet[step][d]
                prog.AddLinearConstraint(A[k:k + 1], [f - h - b[d][k]], [f + h - b[d][k]], c[d])
        else:  # double support: z a convex combination of both shrunk soles' corners
            verts = np.vstack([feet[step] + box, feet[step + 1] + box])
            lam = prog.NewContinuousVariables(len(verts), f"lam{k}")
            prog.AddBoundingBoxConstraint(0.0, 1.0, lam)
            prog.AddLinearEqualityConstraint(np.ones((1, len(verts))), [1.0], lam)
            for d in range(2):  # A_k c_d - verts_d . lam = -b_d[k]
                prog.AddLinearEqualityConstraint(np.hstack([A[k:k + 1], -verts[None, :, d]]),
                                                 [-b[d][k]], np.concatenate([c[d], lam]))
        # (s_k, c_{k+1} - c_k (+ 2L on x at the wrap)) in the Lorentz cone
        k1 = (k + 1) % N
        M = np.zeros((3, 2 * N + 1))
        M[0, 2 * N] = 1.0
        M[1, k1] += 1.0
        M[1, k] -= 1.0
        M[2, N + k1] += 1.0
        M[2, N + k] -= 1.0
        offset = np.array([0.0, 2 * L if k == N - 1 else 0.0, 0.0])
        prog.AddLorentzConeConstraint(M, offset, np.concatenate([c[0], c[1], [s[k]]]))
    prog.AddLinearCost(np.ones(N), 0.0, s)
    result = ClarabelSolver().Solve(prog)
    if not result.is_success():
        raise RuntimeError(f"minimum_com_path: no solution ({result.get_solution_result()}) "
                           f"for speed {speed} m/s")
    com = np.column_stack([result.GetSolution(c[0]), result.GetSolution(c[1])])
    zmp = np.column_stack([A @ com[:, 0] + b[0], A @ com[:, 1] + b[1]])
    path = float(np.sum(np.hypot(*np.diff(np.vstack([com, com[0] + shift]), axis=0).T)))
    return SwayBound(speed, 2 * L, path, path / (2 * L), float(np.ptp(com[:, 1])),
                     np.arange(N) * dt, com, zmp)
