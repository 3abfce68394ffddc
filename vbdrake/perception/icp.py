"""Frame-to-model point-to-plane ICP with projective data association (thesis 6.2.4).

The current frame's vertex and normal maps (camera frame C) are aligned with the model's
surface prediction (vertex and normal maps in world W, raycast from the previous pose). Each
iteration linearizes the rotation (small angles x = (beta, gamma, alpha, t_x, t_y, t_z),
eq. 6.4), builds the 6x6 normal equations of the point-to-plane energy (eq. 6.5-6.6) and
applies the increment on the left: X_WC <- exp(x) X_WC. Coarse to fine over 3 levels.

:func:`associate` and :func:`point_to_plane_system` are the two steps in numpy;
:func:`icp_frame_to_model` runs both in one compiled pass per iteration (numba), which forms
the same pairs and sums them in float64 without building them.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba as nb
import numpy as np

from vbdrake.perception.stereo import Intrinsics


def skew(w) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0.0]])


def se3_exp(x) -> np.ndarray:
    """The rigid transform of the increment x = (rotation vector (3), translation (3)):
    Rodrigues for the rotation, the translation applied after it (as eq. 6.4: R p + t)."""
    w = np.asarray(x[:3], float)
    th = np.linalg.norm(w)
    K = skew(w)
    if th < 1e-12:
        R = np.eye(3) + K
    else:
        R = np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th ** 2 * K @ K
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = x[3:]
    return T


def point_to_plane_system(p: np.ndarray, q: np.ndarray, n: np.ndarray, weights=None):
    """Normal equations of min_x sum (n_i . (G_i x + p_i - q_i))^2 (eq. 6.5-6.6), where
    G_i x = w x p_i + t: the row of point i is [(p_i x n_i)^T, n_i^T] and its residual
    n_i . (q_i - p_i). p, q, n: (3, N). Returns (A (6, 6), b (6), residuals (N,))."""
    J = np.empty((6, p.shape[1]), np.float32)
    J[0] = p[1] * n[2] - p[2] * n[1]
    J[1] = p[2] * n[0] - p[0] * n[2]
    J[2] = p[0] * n[1] - p[1] * n[0]
    J[3:] = n
    d = q - p
    r = d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
    J64 = J.astype(np.float64)
    if weights is None:
        return J64 @ J64.T, J64 @ r.astype(np.float64), r
    Jw = J64 * weights
    return Jw @ J64.T, Jw @ r.astype(np.float64), r


def normal_space_weights(n: np.ndarray) -> np.ndarray:
    """Weights that give each of the three normal directions (the axis of the largest
    component) the same total weight when it has fewer points (Rusinkiewicz and Levoy's
    normal-space sampling, as weights): a floor's many points then do not drown the few on
    the boxes' sides that fix the translation along the floor. Mean weight 1. Off by default
    (``balance``): on the recorded floor walk it left the ATE unchanged (8.1 mm both)."""
    axis = np.argmax(np.abs(n), axis=0)
    return class_weights(np.bincount(axis, minlength=3))[axis]


def class_weights(count) -> np.ndarray:
    """The weight of a point of each normal class (:func:`normal_space_weights`) given the
    number of points per class (3,): min(1, n / (3 n_k)), scaled to a mean weight of 1."""
    count = np.asarray(count, np.float64)
    share = np.where(count > 0, count.sum() / (3 * np.maximum(count, 1)), 0.0)
    w = np.minimum(share, 1.0)
    return w * (count.sum() / max(float(w @ count), 1e-300))


def solve_increment(A: np.ndarray, b: np.ndarray, damping: float = 1e-6) -> np.ndarray:
    """x = (A + lambda I)^-1 b with lambda = damping trace(A): directions that the geometry
    leaves unconstrained (a flat floor does not fix x, y, yaw) keep the initial guess."""
    lam = damping * np.trace(A)
    return np.linalg.solve(A + lam * np.eye(6), b)


def downsample_maps(V: np.ndarray, N: np.ndarray):
    """Half-resolution vertex and normal maps: the mean of each 2x2 block, unknown if any of
    the four is (KinFu's resizeVMap / resizeNMap)."""
    return _downsample_maps(np.ascontiguousarray(V, np.float32), np.ascontiguousarray(N, np.float32))


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _downsample_maps(V, N):
    h, w = V.shape[0] // 2, V.shape[1] // 2
    V2 = np.empty((h, w, 3), np.float32)
    N2 = np.empty((h, w, 3), np.float32)
    for i in range(h):
        for j in range(w):
            nn = 0.0
            for c in range(3):
                V2[i, j, c] = 0.25 * (V[2 * i, 2 * j, c] + V[2 * i + 1, 2 * j, c]
                                      + V[2 * i, 2 * j + 1, c] + V[2 * i + 1, 2 * j + 1, c])
                m = 0.25 * (N[2 * i, 2 * j, c] + N[2 * i + 1, 2 * j, c]
                            + N[2 * i, 2 * j + 1, c] + N[2 * i + 1, 2 * j + 1, c])
                N2[i, j, c] = m
                nn += m * m
            inv = 1.0 / math.sqrt(nn)
            for c in range(3):
                N2[i, j, c] *= inv
    return V2, N2


@nb.njit(cache=True, nogil=True)
def _known_points(V, N):
    """The pixels of the (H, W, 3) maps with a known vertex and normal, as (3, n) arrays."""
    H, W = V.shape[0], V.shape[1]
    n = 0
    for i in range(H):
        for j in range(W):
            if math.isfinite(V[i, j, 0]) and math.isfinite(N[i, j, 0]):
                n += 1
    P = np.empty((3, n), np.float32)
    Q = np.empty((3, n), np.float32)
    k = 0
    for i in range(H):
        for j in range(W):
            if math.isfinite(V[i, j, 0]) and math.isfinite(N[i, j, 0]):
                for c in range(3):
                    P[c, k] = V[i, j, c]
                    Q[c, k] = N[i, j, c]
                k += 1
    return P, Q


@nb.njit(cache=True, nogil=True)
def associate_accumulate(V_C, N_C, X_WC, X_MW, fx, fy, cx, cy, model_V, model_N,
                         max_distance2, min_cos):
    """:func:`associate` and the sums of :func:`point_to_plane_system` in one pass, without
    forming the pairs: per class of the pairs' normals (the axis of their largest component,
    for :func:`normal_space_weights`), the 7x7 sum of v v^T with v = [J_i, r_i] (its 6x6
    block is A, its last column b, its corner the sum of r^2) and the number of pairs."""
    h, w = model_V.shape[0], model_V.shape[1]
    M = np.zeros((3, 7, 7))
    count = np.zeros(3, np.int64)
    v = np.empty(7)
    for i in range(V_C.shape[1]):
        x, y, z = V_C[0, i], V_C[1, i], V_C[2, i]
        px = X_WC[0, 0] * x + X_WC[0, 1] * y + X_WC[0, 2] * z + X_WC[0, 3]
        py = X_WC[1, 0] * x + X_WC[1, 1] * y + X_WC[1, 2] * z + X_WC[1, 3]
        pz = X_WC[2, 0] * x + X_WC[2, 1] * y + X_WC[2, 2] * z + X_WC[2, 3]
        mz = X_MW[2, 0] * px + X_MW[2, 1] * py + X_MW[2, 2] * pz + X_MW[2, 3]
        if not (mz > 0.0):
            continue
        mx = X_MW[0, 0] * px + X_MW[0, 1] * py + X_MW[0, 2] * pz + X_MW[0, 3]
        my = X_MW[1, 0] * px + X_MW[1, 1] * py + X_MW[1, 2] * pz + X_MW[1, 3]
        u = np.rint(fx * mx / mz + cx)
        r = np.rint(fy * my / mz + cy)
        if not (u >= 0 and r >= 0 and u < w and r < h):  # the nearest model pixel
            continue
        c, rr = int(u), int(r)
        qx, qy, qz = model_V[rr, c, 0], model_V[rr, c, 1], model_V[rr, c, 2]
        dx, dy, dz = px - qx, py - qy, pz - qz
        if not (dx * dx + dy * dy + dz * dz <= max_distance2):  # NaN (unknown) fails too
            continue
        a, b, e = N_C[0, i], N_C[1, i], N_C[2, i]
        nx = X_WC[0, 0] * a + X_WC[0, 1] * b + X_WC[0, 2] * e
        ny = X_WC[1, 0] * a + X_WC[1, 1] * b + X_WC[1, 2] * e
        nz = X_WC[2, 0] * a + X_WC[2, 1] * b + X_WC[2, 2] * e
        mx, my, mz = model_N[rr, c, 0], model_N[rr, c, 1], model_N[rr, c, 2]
        if not (nx * mx + ny * my + nz * mz >= min_cos):
            continue
        v[0] = py * mz - pz * my
        v[1] = pz * mx - px * mz
        v[2] = px * my - py * mx
        v[3], v[4], v[5] = mx, my, mz
        v[6] = -(dx * mx + dy * my + dz * mz)
        k = 0
        if abs(my) > abs(mx):
            k = 1
        if abs(mz) > max(abs(mx), abs(my)):
            k = 2
        count[k] += 1
        for j in range(7):
            for l in range(j, 7):
                M[k, j, l] += v[j] * v[l]
    for k in range(3):
        for j in range(7):
            for l in range(j):
                M[k, j, l] = M[k, l, j]
    return M, count


@dc.dataclass
class IcpResult:
    X_WC: np.ndarray
    converged: bool
    reason: str  # "ok" or why the estimate was rejected
    pairs: list[int]  # correspondences at the last iteration of each level, coarse to fine
    rms: float  # point-to-plane residual at the end (m)
    iterations: int
    condition: float  # of the last 6x6 system


def _rigid_apply(X: np.ndarray, P: np.ndarray, translate: bool = True) -> np.ndarray:
    """X (4x4) applied to the rows of P (3, n) stored as three rows (component-major)."""
    R = X[:3, :3].astype(np.float32)
    out = np.empty_like(P)
    for k in range(3):
        out[k] = R[k, 0] * P[0] + R[k, 1] * P[1] + R[k, 2] * P[2]
        if translate:
            out[k] += np.float32(X[k, 3])
    return out


def associate(V_C: np.ndarray, N_C: np.ndarray, X_WC: np.ndarray, model_V: np.ndarray,
              model_N: np.ndarray, X_WM: np.ndarray, intr: Intrinsics, max_distance: float,
              max_angle: float):
    """Projective data association: each current point p_W = X_WC V_C is projected into the
    model camera M, u^ = pi(K X_MW p_W) (nearest pixel); the pair (p_W, model_V[u^]) is kept
    when both are known, closer than ``max_distance`` and their normals within
    ``max_angle``. V_C, N_C: (3, n) float32 (component-major) known points of the current
    frame. Returns (p_W, q_W, n_W), each (3, m)."""
    import cv2

    p_W = _rigid_apply(X_WC, V_C)
    n_W = _rigid_apply(X_WC, N_C, translate=False)
    p_M = _rigid_apply(np.linalg.inv(X_WM), p_W)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_z = np.where(p_M[2] > 0, 1.0 / p_M[2], np.nan).astype(np.float32)
    u = (intr.fx * p_M[0] * inv_z + intr.cx).astype(np.float32)
    v = (intr.fy * p_M[1] * inv_z + intr.cy).astype(np.float32)
    n = len(u)
    cols = 1024
    rows = -(-n // cols)
    mu = np.full(rows * cols, -10.0, np.float32)
    mv = np.full(rows * cols, -10.0, np.float32)
    mu[:n], mv[:n] = u, v
    mu = np.nan_to_num(mu, nan=-10.0).reshape(rows, cols)
    mv = np.nan_to_num(mv, nan=-10.0).reshape(rows, cols)
    nan3 = (float("nan"),) * 3
    q = cv2.remap(model_V, mu, mv, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                  borderValue=nan3).reshape(-1, 3)[:n].T
    m = cv2.remap(model_N, mu, mv, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                  borderValue=nan3).reshape(-1, 3)[:n].T
    d = p_W - q
    dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    cosang = n_W[0] * m[0] + n_W[1] * m[1] + n_W[2] * m[2]
    with np.errstate(invalid="ignore"):
        good = (dist2 <= max_distance ** 2) & (cosang >= math.cos(max_angle))
    return p_W[:, good], q[:, good], m[:, good]


def icp_frame_to_model(source: list[tuple[np.ndarray, np.ndarray]],
                       model: list[tuple[np.ndarray, np.ndarray]], intrinsics: list[Intrinsics],
                       X_WM: np.ndarray, X_WC_init: np.ndarray, iterations=(4, 5, 10),
                       max_distance: float = 0.10, max_angle: float = math.radians(20.0),
                       min_pairs: int = 200, max_rms: float = 0.02,
                       max_translation: float = 0.2, max_rotation: float = math.radians(20.0),
                       tolerance: float = 2e-5, balance: bool = False) -> IcpResult:
    """Track the camera: ``source[l]`` = (V_C, N_C) maps of level l (0 the finest) of the
    current frame, ``model[l]`` = (V_W, N_W) predicted from the model camera X_WM,
    ``iterations`` per level from the coarsest to the finest. Rejected (``converged`` false)
    when a level has fewer than ``min_pairs`` pairs, the final residual exceeds
    ``max_rms``, the estimate moves more than ``max_translation`` / ``max_rotation`` from
    X_WC_init, or anything is not finite."""
    X = X_WC_init.copy()
    X_MW = np.linalg.inv(X_WM)
    pairs, rms, total, cond = [], math.nan, 0, math.nan
    levels = len(source)
    for li, iters in zip(range(levels - 1, -1, -1), iterations):
        V, N = source[li]
        V_C, N_C = _known_points(np.ascontiguousarray(V, np.float32),
                                 np.ascontiguousarray(N, np.float32))
        mV, mN = (np.ascontiguousarray(m, np.float32) for m in model[li])
        k = intrinsics[li]
        n_pairs = 0
        for _ in range(iters):
            M, count = associate_accumulate(V_C, N_C, X, X_MW, k.fx, k.fy, k.cx, k.cy, mV, mN,
                                            max_distance ** 2, math.cos(max_angle))
            n_pairs = int(count.sum())
            if n_pairs < min_pairs:
                return IcpResult(X_WC_init, False, f"too few correspondences ({n_pairs}) at "
                                 f"level {li}", pairs + [n_pairs], math.nan, total, cond)
            wk = class_weights(count) if balance else np.ones(3)
            S = np.tensordot(wk, M, axes=1)
            A, b = S[:6, :6], S[:6, 6]
            rms = math.sqrt(M[:, 6, 6].sum() / n_pairs)
            x = solve_increment(A, b)
            ev = np.linalg.eigvalsh(A)
            cond = float(ev[-1] / max(ev[0], 1e-300))
            X = se3_exp(x) @ X
            total += 1
            if not np.all(np.isfinite(X)):
                return IcpResult(X_WC_init, False, "non-finite pose", pairs + [n_pairs], rms,
                                 total, cond)
            if np.linalg.norm(x[3:]) < tolerance and np.linalg.norm(x[:3]) < tolerance:
                break
        pairs.append(n_pairs)
    dT = np.linalg.inv(X_WC_init) @ X
    angle = math.acos(max(-1.0, min(1.0, (np.trace(dT[:3, :3]) - 1) / 2)))
    if not math.isfinite(rms) or rms > max_rms:
        return IcpResult(X_WC_init, False, f"residual {rms:.4f} m above {max_rms}", pairs, rms,
                         total, cond)
    if np.linalg.norm(dT[:3, 3]) > max_translation or angle > max_rotation:
        return IcpResult(X_WC_init, False, f"diverged: moved {np.linalg.norm(dT[:3, 3]):.3f} m, "
                         f"{math.degrees(angle):.1f} deg from the prediction", pairs, rms, total, cond)
    return IcpResult(X, True, "ok", pairs, rms, total, cond)
