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


def _support_rows(foot, hx: float, hy: float):
    """(R^T rows, centre) of a foot (x, y, yaw): R^T (z - f) in [-hx, hx] x [-hy, hy]."""
    c, s_ = math.cos(foot[2]), math.sin(foot[2])
    return np.array([[c, s_], [-s_, c]]), np.array([foot[0], foot[1]])


def minimum_com_path_on_footsteps(params: WalkingParameters, footsteps, com0, t_end: float,
                                  dt: float = 0.01) -> tuple[float, np.ndarray]:
    """The least CoM path from rest at ``com0`` over [0, t_end] for given footsteps, each
    (x, y, yaw, t_land, t_lift) with t_lift NaN for a foot that stays: the ZMP inside the
    shrunk sole of the one foot down, or the hull of both; at rest at both ends. Returns
    (path length, CoM samples (N + 1, 2)). The same program as :func:`minimum_com_path`,
    not periodic: what a run's own footsteps allow its CoM, whatever the controller."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram

    steps = np.asarray(footsteps, float).reshape(-1, 5)
    N = int(round(t_end / dt))
    hx = 0.5 * params.foot.length - params.zmp_margin_x
    hy = 0.5 * params.foot.width - params.zmp_margin_y
    box = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    k2 = 1.0 / ((params.gravity / params.com_height) * dt ** 2)
    prog = MathematicalProgram()
    cv = prog.NewContinuousVariables(N, 2, "c")  # c_1 .. c_N; c_0 = com0, at rest
    s = prog.NewContinuousVariables(N, "s")
    c0 = np.asarray(com0, float)

    def terms(k):
        """z_k = sum_j w_j c_{k+j-1} + const: the variables, their weights, the constant."""
        idx = [k - 1, k, min(k + 1, N)]  # c_-1 = c_0 (rest), c_N+1 = c_N (rest)
        w = np.array([-k2, 1 + 2 * k2, -k2])
        vars_, ws, const = [], [], np.zeros(2)
        for i, wi in zip(idx, w):
            i = max(i, 0)
            if i == 0:
                const = const + wi * c0
            else:
                vars_.append(i - 1)
                ws.append(wi)
        return vars_, np.array(ws), const

    for k in range(N + 1):
        t = k * dt
        down = [f for f in steps if f[3] <= t + 1e-9 and not (f[4] <= t + 1e-9)]
        if not down:
            raise ValueError(f"no foot down at t = {t:.3f} s")
        vars_, ws, const = terms(k)
        if not vars_:
            continue
        x = np.concatenate([cv[vars_, 0], cv[vars_, 1]])
        if len(down) == 1:
            Rt, f = _support_rows(down[0], hx, hy)
            A = np.hstack([np.outer(Rt[:, 0], ws), np.outer(Rt[:, 1], ws)])  # R^T z
            mid = Rt @ (f - const)
            prog.AddLinearConstraint(A, mid - [hx, hy], mid + [hx, hy], x)
        else:
            verts = []
            for f in down[-2:]:
                Rt, p = _support_rows(f, hx, hy)
                verts.append(box @ Rt + p)  # R box + p (Rt = R^T, so box @ Rt = (R box^T)^T)
            verts = np.vstack(verts)
            lam = prog.NewContinuousVariables(len(verts), f"lam{k}")
            prog.AddBoundingBoxConstraint(0.0, 1.0, lam)
            prog.AddLinearEqualityConstraint(np.ones((1, len(verts))), [1.0], lam)
            nv = len(vars_)
            for d in range(2):
                A = np.zeros((1, 2 * nv + len(verts)))
                A[0, d * nv:(d + 1) * nv] = ws
                A[0, 2 * nv:] = -verts[:, d]
                prog.AddLinearEqualityConstraint(A, [-const[d]], np.concatenate([x, lam]))
    for k in range(N):  # (s_k, c_{k+1} - c_k) in the Lorentz cone
        if k == 0:
            M = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
            prog.AddLorentzConeConstraint(M, np.r_[0.0, -c0], np.r_[s[0], cv[0]])
        else:
            M = np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 0, -1.0, 0], [0, 0, 1.0, 0, -1.0]])
            prog.AddLorentzConeConstraint(M, np.zeros(3),
                                          np.r_[s[k], cv[k], cv[k - 1]])
    prog.AddLinearCost(np.ones(N), 0.0, s)
    result = ClarabelSolver().Solve(prog)
    if not result.is_success():
        raise RuntimeError(f"minimum_com_path_on_footsteps: no solution "
                           f"({result.get_solution_result()})")
    com = np.vstack([c0, result.GetSolution(cv)])
    return float(np.sum(np.hypot(*np.diff(com, axis=0).T))), com
