"""Whole-body inverse dynamics as a QP (thesis ch. 6.1), no Drake system around it.

Decision vector ``x = [f (3 k), v_dot (nv)]``: the contact forces at the k sole corners of the
stance feet (world frame; the swing corners carry none and are not variables) and the
generalized accelerations. The torques are eliminated through the actuated rows of the
equations of motion ``M v_dot + C v = tau_g + B u + J_c^T f``:

    tau = M_a v_dot + (C v)_a - tau_g,a - J_c,a^T f

so the QP has the floating-base rows (6 equalities), zero acceleration of each stance foot
(6 equalities each), linearized friction pyramids at each corner (with f >= 0 normal force the
centre of pressure stays inside the sole), and torque limits. Tasks, by weight: CoM
acceleration (the pattern generator's reference plus PD), pelvis orientation (the generator's
trunk yaw, level), swing-foot pose, posture regularization.

Solving: the forces enter only the floating-base rows, their small regularization and the
inequalities, so a compiled kernel (:func:`equality_qp`) eliminates them exactly and solves
the equality-constrained problem; when its point satisfies every inequality it is the QP's
solution. Otherwise (an inequality binds: about one walk tick in eight) DAQP solves the whole
QP on dense matrices refilled in place (:class:`_Pattern`).

For a floating base whose twist is expressed in world, rows 3:6 of M and of C v divided by
the total mass are the CoM Jacobian and bias exactly (REFERENCE.md §5): m a_com = M_t v_dot +
(C v)_t, since M_t v is the total linear momentum; and gravity's generalized forces are
g^T M[3:6] (checked at construction, see :meth:`WholeBodyQp._check_shortcuts`).
"""
from __future__ import annotations

import dataclasses as dc
import math
import time

import daqp
import numba as nb
import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from vbdrake.geometry import rot_z

INF = 1e20
W = JacobianWrtVariable.kV


@dc.dataclass
class WbcGains:
    com_kp: float = 60.0
    com_kd: float = 15.0
    pelvis_kp: float = 150.0
    pelvis_kd: float = 25.0
    foot_kp: float = 400.0
    foot_kd: float = 40.0
    posture_kp: float = 40.0
    posture_kd: float = 12.0
    w_com: float = 100.0
    w_pelvis: float = 20.0
    w_foot: float = 100.0
    w_posture: float = 0.2
    w_vdot: float = 1e-4
    w_force: float = 1e-7
    friction: float = 0.6  # pyramid coefficient (the plant's is higher)
    fz_max: float = 1500.0  # N per corner
    fz_min_stance: float = 0.0


def rotation_error(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (world) rotating R onto R_des: the log map of R_des R^T."""
    E = R_des @ R.T
    c = 0.5 * (np.trace(E) - 1.0)
    w = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    angle = np.arctan2(np.linalg.norm(w), c)
    sn = np.sin(angle)
    return w * (angle / sn) if sn > 1e-9 else w


def tilted_rotation(yaw: float, roll: float, pitch: float) -> np.ndarray:
    """R_WS of a sole facing ``yaw`` on ground tilted by ``roll`` (about the sole's x) and
    ``pitch`` (about its y): Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rot_z(yaw) @ Ry @ Rx


_ZERO3 = np.zeros(3)


def yaw_rotation_error(yaw: float, R: np.ndarray) -> tuple:
    """rotation_error(rot_z(yaw), R) in scalar arithmetic (3 numbers, world); R as
    nested sequences, its first three columns read (a 3x4 [R | p] works too)."""
    c, s = math.cos(yaw), math.sin(yaw)
    (r00, r01, r02, *_), (r10, r11, r12, *_), (r20, r21, r22, *_) = R
    # E = Rz(yaw) R^T
    e00 = c * r00 - s * r01
    e01 = c * r10 - s * r11
    e02 = c * r20 - s * r21
    e10 = s * r00 + c * r01
    e11 = s * r10 + c * r11
    e12 = s * r20 + c * r21
    e20, e21, e22 = r02, r12, r22
    cos_a = 0.5 * (e00 + e11 + e22 - 1.0)
    wx, wy, wz = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
    sn = math.sqrt(wx * wx + wy * wy + wz * wz)
    angle = math.atan2(sn, cos_a)
    sa = math.sin(angle)
    if sa > 1e-9:
        k = angle / sa
        return wx * k, wy * k, wz * k
    return wx, wy, wz


@dc.dataclass
class FootContact:
    """A foot: its sole frame and the contact points (sole corners) in that frame."""

    name: str
    frame: object
    points: np.ndarray  # (3, k) in the sole frame


@dc.dataclass
class WbcReferences:
    com: np.ndarray  # (9,) position, velocity, acceleration
    pelvis_yaw: np.ndarray  # (3,) yaw, rate, acceleration
    stance: tuple  # names of the stance feet
    swing: dict  # name -> (pos (4: x, y, z, yaw), vel (4), acc (4)) for swinging feet
    swing_tilt: dict | None = None  # name -> (roll, pitch) of a swing sole (terrain); level


@dc.dataclass
class WbcResult:
    u: np.ndarray  # actuator efforts
    tau: np.ndarray  # generalized forces on the actuated velocities
    forces: np.ndarray  # (3, nc) contact forces
    success: bool
    status: str
    solve_ms: float
    total_ms: float


@nb.njit(cache=True)
def _cholesky(A, n):  # pragma: no cover (compiled)
    """Lower Cholesky factor of the leading n x n block of A, in place; False if not positive
    definite."""
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= A[i, k] * A[j, k]
            A[i, j] = t / d
    return True


@nb.njit(cache=True)
def _cho_solve(L, n, b):  # pragma: no cover (compiled)
    """Solve (L L^T) y = b in place (b: (n,) or (n, m))."""
    m = b.shape[1]
    for c in range(m):
        for i in range(n):
            t = b[i, c]
            for k in range(i):
                t -= L[i, k] * b[k, c]
            b[i, c] = t / L[i, i]
        for i in range(n - 1, -1, -1):
            t = b[i, c]
            for k in range(i + 1, n):
                t -= L[k, i] * b[k, c]
            b[i, c] = t / L[i, i]


@nb.njit(cache=True)
def equality_qp(M, h, Jc, Jst, bst, Jt, wt, bt, D, q, v, act_q, act_rows, q0_act, u_rows,
                w_post, post_kp, post_kd, w_force, fz_min, fz_max, mu, tau_max, Hvv, fv, x,
                tau_a):  # pragma: no cover (compiled)
    """The QP's cost (Hvv, fv over v_dot) and its equality-constrained solution.

    Cost: sum_i wt_i (Jt_i v_dot - bt_i)^2 / 2 + diag(D) + the posture's linear term, and
    w_force ||f||^2 / 2. Equalities: the unactuated rows of the dynamics, C f = M_u v_dot +
    h_u with C = J_c,u^T, and the stance feet, Jst v_dot = -bst. The forces enter nothing
    else, so they are eliminated exactly: f = C^T (C C^T)^-1 r, r = M_u v_dot + h_u, at a
    cost w_force/2 r^T (C C^T)^-1 r; the KKT system in v_dot is solved by its Schur
    complement (Cholesky factors of the reduced Hessian and of Jst H^-1 Jst^T). Writes
    x = [f, v_dot] and the actuated torques; returns True when this point satisfies every
    inequality of the QP (normal-force bounds, friction pyramids, torque limits): then it is
    the QP's solution (no inequality is active at it). False also when a factor fails.
    """
    nv = M.shape[0]
    nb = Jc.shape[0]
    ns = Jst.shape[0]
    nt = Jt.shape[0]
    nu = u_rows.shape[0]
    # Cost over v_dot.
    for i in range(nv):
        for j in range(i + 1):
            t = 0.0
            for r in range(nt):
                t += wt[r] * Jt[r, i] * Jt[r, j]
            Hvv[i, j] = t
            Hvv[j, i] = t
        Hvv[i, i] += D[i]
        t = 0.0
        for r in range(nt):
            t += Jt[r, i] * wt[r] * bt[r]
        fv[i] = -t
    for j in range(act_rows.shape[0]):
        i = act_rows[j]
        fv[i] -= w_post * (post_kp * (q0_act[j] - q[act_q[j]]) - post_kd * v[i])
    # Eliminate the forces: G = C C^T, Y = G^-1 [M_u | h_u].
    G = np.empty((nu, nu))
    for a in range(nu):
        for b in range(a + 1):
            t = 0.0
            for c in range(nb):
                t += Jc[c, u_rows[a]] * Jc[c, u_rows[b]]
            G[a, b] = t
            G[b, a] = t
    Y = np.empty((nu, nv + 1))
    for a in range(nu):
        for j in range(nv):
            Y[a, j] = M[u_rows[a], j]
        Y[a, nv] = h[u_rows[a]]
    if not _cholesky(G, nu):
        return False
    _cho_solve(G, nu, Y)
    # Reduced Hessian and linear term: Hvv + w M_u^T Y_M, fv + w M_u^T Y_h.
    Hr = np.empty((nv, nv))
    fr = np.empty((nv, 1 + ns))  # column 0: -f_red; then Jst^T
    for i in range(nv):
        for j in range(i + 1):
            t = 0.0
            for a in range(nu):
                t += M[u_rows[a], i] * Y[a, j]
            Hr[i, j] = Hvv[i, j] + w_force * t
        t = 0.0
        for a in range(nu):
            t += M[u_rows[a], i] * Y[a, nv]
        fr[i, 0] = -(fv[i] + w_force * t)
        for r in range(ns):
            fr[i, 1 + r] = Jst[r, i]
    if not _cholesky(Hr, nv):
        return False
    _cho_solve(Hr, nv, fr)  # z = -H^-1 f_red, Z = H^-1 Jst^T
    # Schur complement: (Jst Z) mu = Jst z + bst; v_dot = z - Z mu.
    S = np.empty((ns, ns))
    rhs = np.empty((ns, 1))
    for a in range(ns):
        for b in range(a + 1):
            t = 0.0
            for k in range(nv):
                t += Jst[a, k] * fr[k, 1 + b]
            S[a, b] = t
            S[b, a] = t
        t = bst[a]
        for k in range(nv):
            t += Jst[a, k] * fr[k, 0]
        rhs[a, 0] = t
    if not _cholesky(S, ns):
        return False
    _cho_solve(S, ns, rhs)
    for k in range(nv):
        t = fr[k, 0]
        for r in range(ns):
            t -= fr[k, 1 + r] * rhs[r, 0]
        x[nb + k] = t
    # f = C^T G^-1 r = C^T (Y_M v_dot + Y_h).
    lam = np.empty(nu)
    for a in range(nu):
        t = Y[a, nv]
        for k in range(nv):
            t += Y[a, k] * x[nb + k]
        lam[a] = t
    for c in range(nb):
        t = 0.0
        for a in range(nu):
            t += Jc[c, u_rows[a]] * lam[a]
        x[c] = t
    ok = True
    for c in range(nb // 3):
        fx, fy, fz = x[3 * c], x[3 * c + 1], x[3 * c + 2]
        if not (fz >= fz_min and fz <= fz_max and fx - mu * fz <= 0.0 and fx + mu * fz >= 0.0
                and fy - mu * fz <= 0.0 and fy + mu * fz >= 0.0):
            ok = False
    for j in range(act_rows.shape[0]):
        i = act_rows[j]
        t = h[i]
        for k in range(nv):
            t += M[i, k] * x[nb + k]
        for c in range(nb):
            t -= Jc[c, i] * x[c]
        tau_a[j] = t
        if not abs(t) <= tau_max[j]:
            ok = False
    return ok


class _Pattern:
    """The QP's structure for one set of stance feet (and the gains it depends on), built once
    and refilled in place every tick.

    Decision vector ``x = [f (3 k: the stance corners' forces, (fx, fy, fz) per corner),
    v_dot (nv)]``: the swing corners' forces are zero and are not variables. The normal
    forces' bounds are DAQP's simple bounds on the first 3 k variables. The rows of ``A``, in
    this order: the unactuated rows of ``M v_dot - J_c^T f = -h`` (floating-base dynamics,
    equalities), the stance feet's zero spatial acceleration (6 each, equalities), the
    friction pyramids (4 per corner, constant), and last the actuated rows of
    ``M v_dot - J_c^T f + h`` inside the torque limits. The torque rows come last so that a
    first solve can leave them out (a prefix of the arrays): when its solution is within the
    limits it is the solution of the whole QP (a constraint inactive at the optimum of the
    relaxed problem changes nothing), else the whole QP is solved.

    ``A`` and the bounds are filled only when DAQP runs: most ticks are solved by
    :func:`equality_qp` (no inequality binds), from ``Jc``, ``Jst`` and ``bst``.
    """

    def __init__(self, qp: "WholeBodyQp", stance: tuple):
        g, nv = qp.g, qp.nv
        self.gains = dict(vars(g))
        self.stance = [f for f in qp.feet if f.name in stance]
        self.swing = [f for f in qp.feet if f.name not in stance]
        # Stance corners: (foot, local slice of the force columns, global corner slice).
        self.blocks, k = [], 0
        for foot in self.stance:
            kf = foot.points.shape[1]
            self.blocks.append((foot, slice(3 * k, 3 * (k + kf)), qp.corner_slices[foot.name]))
            k += kf
        self.k = k
        self.nb = nb = 3 * k
        self.n = n = nb + nv
        nu_rows, na = len(qp.unact_rows), len(qp.act_rows)
        self.nst = nst = 6 * len(self.stance)
        self.r_st = nu_rows  # first stance-foot row
        self.r_fr = r_fr = nu_rows + nst  # first friction row
        self.r_tq = r_tq = r_fr + 4 * k  # first torque row
        self.mA = mA = r_tq + na
        A = np.zeros((mA, n))
        bu = np.zeros(nb + mA)
        bl = np.zeros(nb + mA)
        sense = np.zeros(nb + mA, dtype=np.int32)
        mu = g.friction
        for c in range(k):
            ix, iy, iz = 3 * c, 3 * c + 1, 3 * c + 2
            bu[ix] = bu[iy] = INF
            bl[ix] = bl[iy] = -INF
            bl[iz], bu[iz] = g.fz_min_stance, g.fz_max
            r = r_fr + 4 * c
            for j, i in enumerate((ix, iy)):  # |f_t| <= mu f_z as two half-planes
                A[r + 2 * j, i], A[r + 2 * j, iz] = 1.0, -mu
                bl[nb + r + 2 * j], bu[nb + r + 2 * j] = -INF, 0.0
                A[r + 2 * j + 1, i], A[r + 2 * j + 1, iz] = 1.0, mu
                bl[nb + r + 2 * j + 1], bu[nb + r + 2 * j + 1] = 0.0, INF
        sense[nb:nb + r_fr] = 5  # floating-base dynamics, stance feet
        self.A, self.bu, self.bl, self.sense = A, bu, bl, sense
        self.m1 = nb + r_tq  # length of bu, bl, sense without the torque rows
        self.Jc = np.zeros((nb, nv))  # the stance corners' Jacobians, stacked
        self.Jst = np.zeros((nst, nv))  # the stance feet's spatial Jacobians
        self.bst = np.zeros(nst)  # and bias accelerations
        self.Hvv, self.fv = np.zeros((nv, nv)), np.zeros(nv)
        self.x, self.tau_a = np.zeros(n), np.zeros(na)
        # Cost: sum_i w_i ||J_i v_dot - b_i||^2 + posture + regularization.
        H = np.zeros((n, n))
        H[np.arange(nb), np.arange(nb)] = g.w_force
        self.H, self.f = H, np.zeros(n)
        self.D = np.full(nv, g.w_vdot)
        self.D[qp.act_rows] += g.w_posture
        # Task rows: CoM (3), pelvis orientation (3), each swing foot (6).
        self.ntask = 6 + 6 * len(self.swing)
        self.Jt = np.zeros((self.ntask, nv))
        self.bt = np.zeros(self.ntask)
        self.wt = np.r_[np.full(3, g.w_com), np.full(3, g.w_pelvis),
                        np.full(6 * len(self.swing), g.w_foot)]
        if qp.pelvis_is_base:  # its angular velocity is v[0:3]: constant rows
            self.Jt[3:6, qp.base_v:qp.base_v + 3] = np.eye(3)


def _index(rows: np.ndarray):
    """A slice when the indices are contiguous and increasing (cheaper than fancy indexing)."""
    if len(rows) and np.array_equal(rows, np.arange(rows[0], rows[-1] + 1)):
        return slice(int(rows[0]), int(rows[-1]) + 1)
    return rows


def quaternion_matrix(w: float, x: float, y: float, z: float) -> tuple:
    """Rows of the rotation matrix of a (not necessarily unit) quaternion, as Drake's."""
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return ((1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)),
            (s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)),
            (s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)))


class WholeBodyQp:
    """The inverse-dynamics QP for one floating-base MultibodyPlant.

    Per tick: the plant's mass matrix, bias term, the stance feet's corner Jacobians and the
    feet's spatial Jacobians and bias accelerations (Drake), the QP refilled in preallocated
    arrays of its stance pattern, and DAQP (first without the torque rows, see
    :class:`_Pattern`).
    """

    def __init__(self, plant, feet: list[FootContact], pelvis_frame, nominal_q: np.ndarray,
                 gains: WbcGains | None = None):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.feet = feet
        self.pelvis = pelvis_frame
        self.g = gains or WbcGains()
        self.nq, self.nv = plant.num_positions(), plant.num_velocities()
        self.nc = sum(f.points.shape[1] for f in feet)
        self.n = self.nv + 3 * self.nc
        self.corner_slices, k0 = {}, 0
        for f in feet:
            self.corner_slices[f.name] = slice(k0, k0 + f.points.shape[1])
            k0 += f.points.shape[1]
        self.mass = plant.CalcTotalMass(self.context)
        base = pelvis_frame.body()
        self.base_v = base.floating_velocities_start_in_v()
        self.base_q = base.floating_positions_start()
        self.t_rows = slice(self.base_v + 3, self.base_v + 6)
        B = plant.MakeActuationMatrix()  # nv x nu
        self.B = B
        self.act_rows = np.nonzero(np.abs(B).sum(axis=1) > 0)[0]  # actuated velocities
        self.unact_rows = np.setdiff1d(np.arange(self.nv), self.act_rows)
        self.a_idx, self.u_idx = _index(self.act_rows), _index(self.unact_rows)
        self.Ba = B[self.act_rows, :]  # square selection: u = Ba^T tau_a
        self.Ba_is_identity = bool(self.Ba.shape[0] == self.Ba.shape[1]
                                   and np.array_equal(self.Ba, np.eye(len(self.Ba))))
        self.u_max = plant.GetEffortUpperLimits()
        self.u_min = -self.u_max
        self.tau_max = np.abs(self.Ba @ self.u_max)
        self.nominal_q = np.asarray(nominal_q, float)
        # Position index of each actuated velocity (one-dof joints).
        v_to_q = {}
        for ji in plant.GetJointIndices():
            joint = plant.get_joint(ji)
            if joint.num_velocities() == 1:
                v_to_q[joint.velocity_start()] = joint.position_start()
        self.act_q = np.array([v_to_q[i] for i in self.act_rows])
        self.q_idx = _index(self.act_q)
        self.q0_act = self.nominal_q[self.act_q]
        self.world = plant.world_frame()
        self.gravity = np.asarray(plant.gravity_field().gravity_vector(), float)
        self.last_u = np.zeros(plant.num_actuators())
        self.failures = 0
        self.torque_resolves = 0  # ticks whose first solve broke a torque limit
        self.fast_solves = 0  # ticks solved without DAQP (no inequality binds)
        self._patterns = {}
        self._check_shortcuts()
        self._warm_up()

    def _warm_up(self):
        """One solve at the nominal pose, all feet in support: the compiled kernel is built
        (first run after a change of the code, a few seconds) or loaded from numba's disk
        cache (a few tenths of a second) here, not at the first control tick."""
        q, v = self.nominal_q.copy(), np.zeros(self.nv)
        self._set_state(q, v)
        ref = WbcReferences(np.r_[self.com(), np.zeros(6)], np.zeros(3),
                            tuple(f.name for f in self.feet), {})
        self.solve(q, v, ref)
        self.failures = self.fast_solves = self.torque_resolves = 0
        self.last_u = np.zeros(self.plant.num_actuators())

    def _check_shortcuts(self):
        """Exact identities of a floating base whose twist is in world, checked once on a
        generic state (else the general Drake calls are used):

        - the pelvis, when it is the base body's own frame, has angular velocity v[0:3]
          (Jacobian [I 0], zero bias acceleration) and the rotation of the base quaternion;
        - gravity's generalized forces are g^T M[3:6] (``M[3:6] / m`` is the CoM Jacobian
          and tau_g = m J_com^T g).
        """
        plant, ctx = self.plant, self.context
        rng = np.random.default_rng(0)
        q = self.nominal_q.copy()
        q[self.act_q] += rng.uniform(-0.3, 0.3, len(self.act_q))
        quat = rng.normal(size=4)
        q[self.base_q:self.base_q + 4] = 1.3 * quat / np.linalg.norm(quat)  # not unit
        self._set_state(q, rng.normal(size=self.nv))
        base = self.pelvis.body()
        self.pelvis_is_base = False
        if base.is_floating_base_body() and self.pelvis.index() == base.body_frame().index():
            J, b = self._spatial(self.pelvis)
            E = np.zeros((3, self.nv))
            E[:, self.base_v:self.base_v + 3] = np.eye(3)
            R = np.array(quaternion_matrix(*q[self.base_q:self.base_q + 4]))
            R_drake = self.pelvis.CalcPoseInWorld(ctx).rotation().matrix()
            self.pelvis_is_base = bool(np.max(np.abs(J[:3] - E)) < 1e-12
                                       and np.max(np.abs(b[:3])) < 1e-12
                                       and np.max(np.abs(R - R_drake)) < 1e-12)
        M = plant.CalcMassMatrix(ctx)
        tau_g = plant.CalcGravityGeneralizedForces(ctx)
        scale = max(1.0, float(np.max(np.abs(tau_g))))
        self.gravity_from_M = bool(base.is_floating_base_body() and np.max(
            np.abs(self.gravity @ M[self.t_rows] - tau_g)) < 1e-9 * scale)
        # Gravity along z only: tau_g = g_z M[5] (the products by zero add nothing).
        self.gz_only = bool(self.gravity[0] == 0.0 and self.gravity[1] == 0.0)
        self._set_state(self.nominal_q, np.zeros(self.nv))

    # -- kinematics ----------------------------------------------------------------------
    def _set_state(self, q, v):
        self.plant.SetPositions(self.context, q)
        self.plant.SetVelocities(self.context, v)

    def com(self) -> np.ndarray:
        return self.plant.CalcCenterOfMassPositionInWorld(self.context)

    def _spatial(self, frame):
        J = self.plant.CalcJacobianSpatialVelocity(self.context, W, frame, _ZERO3,
                                                   self.world, self.world)
        a = self.plant.CalcBiasSpatialAcceleration(self.context, W, frame, _ZERO3,
                                                   self.world, self.world)
        return J, a.get_coeffs()  # [rotational; translational]

    def _pattern(self, stance) -> _Pattern:
        P = self._patterns.get(stance)
        if P is None or P.gains != vars(self.g):  # new stance pattern, or gains changed
            P = self._patterns[stance] = _Pattern(self, tuple(stance))
        return P

    def solve(self, q, v, ref: WbcReferences, state=None) -> WbcResult:
        """The QP at (q, v); ``state``: optionally the same as one vector [q; v]."""
        t0 = time.perf_counter()
        g, nv = self.g, self.nv
        plant, ctx, world = self.plant, self.context, self.world
        if state is not None:
            plant.SetPositionsAndVelocities(ctx, state)
        else:
            self._set_state(q, v)
        P = self._pattern(ref.stance)
        M = plant.CalcMassMatrix(ctx)
        Cv = plant.CalcBiasTerm(ctx)
        tr = self.t_rows
        if not self.gravity_from_M:
            h = Cv - plant.CalcGravityGeneralizedForces(ctx)
        elif self.gz_only:
            h = Cv - self.gravity[2] * M[tr.start + 2]
        else:
            h = Cv - self.gravity @ M[tr]
        # The stance feet: corner Jacobians, zero spatial acceleration.
        r = 0
        for foot, cols, _ in P.blocks:
            P.Jc[cols] = plant.CalcJacobianTranslationalVelocity(ctx, W, foot.frame, foot.points,
                                                                 world, world)
            J6, b6 = self._spatial(foot.frame)
            P.Jst[r:r + 6] = J6
            P.bst[r:r + 6] = b6
            r += 6

        # Tasks, rows of Jt v_dot ~ bt: CoM (rows 3:6 of M are m J_com), pelvis, swing feet.
        Jt, bt = P.Jt, P.bt
        np.divide(M[tr], self.mass, out=Jt[0:3])
        p_com = plant.CalcCenterOfMassPositionInWorld(ctx)
        v_com = Jt[0:3] @ v
        rc = ref.com
        for i in range(3):
            bt[i] = (rc[6 + i] + g.com_kp * (rc[i] - p_com[i]) + g.com_kd * (rc[3 + i] - v_com[i])
                     - Cv[tr.start + i] / self.mass)
        if self.pelvis_is_base:
            b0 = self.base_q
            Rp = quaternion_matrix(*q[b0:b0 + 4].tolist())
            w_cur, bp = v[self.base_v:self.base_v + 3], _ZERO3
        else:
            Rp = self.pelvis.CalcPoseInWorld(ctx).rotation().matrix().tolist()
            Jp, bp6 = self._spatial(self.pelvis)
            Jt[3:6] = Jp[:3]
            w_cur, bp = Jp[:3] @ v, bp6[:3]
        yaw = ref.pelvis_yaw
        e = yaw_rotation_error(float(yaw[0]), Rp)
        bt[3] = g.pelvis_kp * e[0] - g.pelvis_kd * w_cur[0] - bp[0]
        bt[4] = g.pelvis_kp * e[1] - g.pelvis_kd * w_cur[1] - bp[1]
        bt[5] = yaw[2] + g.pelvis_kp * e[2] + g.pelvis_kd * (yaw[1] - w_cur[2]) - bp[2]
        r = 6
        for foot in P.swing:
            pos, vel, acc = ref.swing[foot.name]
            J6, b6 = self._spatial(foot.frame)
            Jt[r:r + 6] = J6
            X = foot.frame.CalcPoseInWorld(ctx).GetAsMatrix34().tolist()  # [R | p]
            Vf = J6 @ v
            tilt = None if ref.swing_tilt is None else ref.swing_tilt.get(foot.name)
            if tilt is not None and (tilt[0] != 0.0 or tilt[1] != 0.0):
                e = rotation_error(tilted_rotation(float(pos[3]), *tilt), np.array(X)[:, :3])
            else:
                e = yaw_rotation_error(float(pos[3]), X)
            kp, kd = g.foot_kp, g.foot_kd
            bt[r] = kp * e[0] - kd * Vf[0] - b6[0]
            bt[r + 1] = kp * e[1] - kd * Vf[1] - b6[1]
            bt[r + 2] = acc[3] + kp * e[2] + kd * (vel[3] - Vf[2]) - b6[2]
            for i in range(3):
                bt[r + 3 + i] = (acc[i] + kp * (pos[i] - X[i][3]) + kd * (vel[i] - Vf[3 + i])
                                 - b6[3 + i])
            r += 6
        ts = time.perf_counter()
        fast = equality_qp(M, h, P.Jc, P.Jst, P.bst, Jt, P.wt, bt, P.D, q, v, self.act_q,
                           self.act_rows, self.q0_act, self.unact_rows, float(g.w_posture),
                           float(g.posture_kp), float(g.posture_kd), float(g.w_force),
                           float(g.fz_min_stance), float(g.fz_max), float(g.friction),
                           self.tau_max, P.Hvv, P.fv, P.x, P.tau_a)
        if fast:
            self.fast_solves += 1
            x, tau_a, exitflag = P.x.copy(), P.tau_a.copy(), 1
        else:
            x, tau_a, exitflag = self._solve_daqp(P, M, h)
        solve_ms = (time.perf_counter() - ts) * 1e3
        ok = exitflag >= 1 and math.isfinite(float(x.sum()))
        if ok:
            u = tau_a.copy() if self.Ba_is_identity else self.Ba.T @ tau_a
            np.minimum(np.maximum(u, self.u_min, out=u), self.u_max, out=u)
            self.last_u = u
            forces = np.zeros((3, self.nc))
            for _, cols, corners in P.blocks:
                forces[:, corners] = x[cols].reshape(-1, 3).T
            status = "optimal"
        else:
            # Safe fallback: gravity compensation plus joint damping towards the posture.
            self.failures += 1
            tau_g = plant.CalcGravityGeneralizedForces(ctx)
            qa = q[self.act_q]
            tau_a = -tau_g[self.act_rows] + 50.0 * (self.q0_act - qa) - 5.0 * v[self.act_rows]
            u = np.clip(self.Ba.T @ tau_a, -self.u_max, self.u_max)
            forces = np.zeros((3, self.nc))
            status = f"daqp exitflag {exitflag}"
        return WbcResult(u, tau_a, forces, bool(ok), status, solve_ms,
                         (time.perf_counter() - t0) * 1e3)

    def _solve_daqp(self, P: _Pattern, M, h):
        """The whole QP by DAQP (some inequality binds): first without the torque rows, then,
        if a torque limit is broken, with them. Returns (x, tau_a, exitflag)."""
        nb, A, bu, bl, r_st, r_tq, m1 = P.nb, P.A, P.bu, P.bl, P.r_st, P.r_tq, P.m1
        u_rows, a_rows = self.u_idx, self.a_idx
        P.H[nb:, nb:] = P.Hvv
        P.f[nb:] = P.fv
        JcT = P.Jc.T
        A[:r_st, nb:] = M[u_rows]
        A[r_tq:, nb:] = M[a_rows]
        np.negative(JcT[u_rows], out=A[:r_st, :nb])
        np.negative(JcT[a_rows], out=A[r_tq:, :nb])
        A[r_st:P.r_fr, nb:] = P.Jst
        np.negative(P.bst, out=bu[nb + r_st:nb + P.r_fr])
        np.negative(h[u_rows], out=bu[nb:nb + r_st])
        bl[nb:nb + P.r_fr] = bu[nb:nb + P.r_fr]
        x, _, exitflag, _ = daqp.solve(P.H, P.f, A[:r_tq], bu[:m1], bl[:m1], P.sense[:m1])
        x = np.asarray(x)
        tau_a = A[r_tq:] @ x + h[a_rows]
        if exitflag >= 1 and not (np.abs(tau_a) <= self.tau_max).all():
            self.torque_resolves += 1  # a torque limit binds: the whole QP
            np.subtract(self.tau_max, h[a_rows], out=bu[m1:])
            np.subtract(-self.tau_max, h[a_rows], out=bl[m1:])
            x, _, exitflag, _ = daqp.solve(P.H, P.f, A, bu, bl, P.sense)
            x = np.asarray(x)
            tau_a = A[r_tq:] @ x + h[a_rows]
        return x, tau_a, exitflag
