"""Visual servoing math (thesis ch. 4): projection, interaction matrix, the linearized
feature prediction of the coupled scheme (eq. 4.11-4.16) and its QP term and visibility
constraints (eq. 4.21), and the IBVS velocity of the decoupled scheme of Dune et al.
(eq. 4.1-4.5).

Frames (monogram notation): W world, M the robot (trunk) frame at the CoM, yawed by the trunk
yaw, C the camera (Drake's convention: +z optical axis, +x right, +y down). A world point
p_W is p_C = R_CW (p_W - p_WC) in the camera frame (REFERENCE.md §1 on eq. 4.13); its feature
is s = (x, y) = (p_C,x / p_C,z, p_C,y / p_C,z), normalized image coordinates.
"""

from __future__ import annotations

import math

import numpy as np

from vbdrake.geometry import rot_z
from vbdrake.locomotion.constraints import TightenedZmpSupportConstraint
from vbdrake.locomotion.problem import residual_term, weight_of
from vbdrake.parameters import CameraParameters


def mount_offset(cam: CameraParameters) -> np.ndarray:
    return np.array([cam.mount_x, cam.mount_y, cam.mount_z])


def camera_pose(com_xy, yaw: float, cam: CameraParameters, com_height: float):
    """(R_WC, p_WC) of the head camera for the CoM at (x, y, com_height) and the trunk yaw:
    the head at :func:`vbdrake.head.head_pose` with the camera mount, the camera at
    (R_MC, 0) in it."""
    from vbdrake.head import head_pose

    X = head_pose((com_xy[0], com_xy[1], com_height), yaw, mount_offset(cam))
    return X[:3, :3] @ cam.R_MC(), X[:3, 3]


def camera_in_head(cam: CameraParameters) -> np.ndarray:
    """X_HC (4x4) of the servo's camera: (R_MC, 0)."""
    X = np.eye(4)
    X[:3, :3] = cam.R_MC()
    return X


def project(p_W: np.ndarray, R_WC: np.ndarray, p_WC: np.ndarray):
    """Features s (k, 2) and depths Z (k,) of world points p_W (k, 3) (eq. 4.11)."""
    p_C = (np.atleast_2d(p_W) - p_WC) @ R_WC  # rows: R_CW (p_W - p_WC)
    Z = p_C[:, 2]
    return p_C[:, :2] / Z[:, None], Z


def back_project(s: np.ndarray, Z: np.ndarray, R_WC, p_WC) -> np.ndarray:
    """World points (k, 3) of features s (k, 2) seen at depths Z (k,)."""
    s = np.atleast_2d(s)
    p_C = np.column_stack([s * Z[:, None], Z])
    return p_WC + p_C @ R_WC.T


def rotate_features(s: np.ndarray, Z: np.ndarray, R_BA: np.ndarray):
    """The features (k, 2) and depths (k,) that a camera B at the same optical centre as the
    camera A that measured (s, Z) would see, R_BA the rotation of A in B: exact for a pure
    rotation, p_B = R_BA p_A with p_A = Z (s, 1)."""
    s = np.atleast_2d(np.asarray(s, float))
    p_B = (np.column_stack([s, np.ones(len(s))]) * np.asarray(Z, float)[:, None]) @ R_BA.T
    return p_B[:, :2] / p_B[:, 2:3], p_B[:, 2]


def interaction_matrix(s: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """L (2k, 6) with s_dot = L (v_c, w_c), camera twist in the camera frame (point features)."""
    s = np.atleast_2d(s)
    L = np.zeros((2 * len(s), 6))
    for i, ((x, y), z) in enumerate(zip(s, Z)):
        L[2 * i] = [-1.0 / z, 0.0, x / z, x * y, -(1.0 + x * x), y]
        L[2 * i + 1] = [0.0, -1.0 / z, y / z, 1.0 + y * y, -x * y, -x]
    return L


def planar_twist_map(cam: CameraParameters) -> np.ndarray:
    """G (6, 3): the camera twist (v_c, w_c) in C for the robot's planar twist (vx, vy, wz)
    in M (the thesis's cV_m restricted to the walking degrees of freedom)."""
    R_CM = cam.R_MC().T
    t = mount_offset(cam)
    G = np.zeros((6, 3))
    G[:3, 0] = R_CM @ [1.0, 0.0, 0.0]
    G[:3, 1] = R_CM @ [0.0, 1.0, 0.0]
    G[:3, 2] = R_CM @ np.cross([0.0, 0.0, 1.0], t)  # v_m + w x t_MC
    G[3:, 2] = R_CM @ [0.0, 0.0, 1.0]
    return G


def feature_prediction_map(s_k, Z_k, com_k, yaw_k: float, yaws: np.ndarray,
                           cam: CameraParameters, com_height: float):
    """The linearized features over the horizon (eq. 4.12-4.16).

    The corners are placed in the world from the measurement, p_W = p_WC,k + R_WC,k Z (s, 1);
    at sample j (trunk yaw yaws[j] from the orientation QP, CoM (x_j, y_j) free) the camera
    sees p_C,j = R_CW,j (p_W - p_WC,j), affine in (x_j, y_j); the projection is linearized at
    the measured features (the interaction matrix Pi of eq. 4.12):
    s_j = s_k + Pi_k (p_C,j - p_C,k). Returns A, B, C of shape (2k, N) with
    s_{l, j} = A[l, j] x_j + B[l, j] y_j + C[l, j] (eq. 4.14-4.15).
    """
    s_k = np.atleast_2d(np.asarray(s_k, float))
    Z_k = np.asarray(Z_k, float)
    R_WCk, p_WCk = camera_pose(com_k, yaw_k, cam, com_height)
    p_W = back_project(s_k, Z_k, R_WCk, p_WCk)
    p_Ck = np.column_stack([s_k * Z_k[:, None], Z_k])
    k, N = len(s_k), len(yaws)
    A = np.zeros((2 * k, N)); B = np.zeros((2 * k, N)); C = np.zeros((2 * k, N))
    t = mount_offset(cam)
    for j, th in enumerate(yaws):
        R_WM = rot_z(th)
        R_CW = (R_WM @ cam.R_MC()).T
        # p_C,j = -R_CW[:, 0] x_j - R_CW[:, 1] y_j + R_CW (p_W - (0, 0, h) - R_WM t)
        base = (p_W - np.array([0.0, 0.0, com_height]) - R_WM @ t) @ R_CW.T  # (k, 3)
        for i in range(k):
            x, y, z = s_k[i, 0], s_k[i, 1], Z_k[i]
            Pi = np.array([[1.0 / z, 0.0, -x / z], [0.0, 1.0 / z, -y / z]])  # eq. 4.12
            a = -Pi @ R_CW[:, 0]
            b = -Pi @ R_CW[:, 1]
            c = Pi @ (base[i] - p_Ck[i]) + s_k[i]
            A[2 * i:2 * i + 2, j] = a
            B[2 * i:2 * i + 2, j] = b
            C[2 * i:2 * i + 2, j] = c
    return A, B, C


def image_bounds(cam: CameraParameters, margin_px: float = 20.0):
    """(x_min, x_max, y_min, y_max) of the image in normalized coordinates, with a margin."""
    f = cam.focal
    hx = (0.5 * cam.width - margin_px) / f
    hy = (0.5 * cam.height - margin_px) / f
    return -hx, hx, -hy, hy


def ibvs_planar_velocity(s, Z, s_star, cam: CameraParameters, gain: float,
                         correction=None, LG=None) -> np.ndarray:
    """Dune et al.'s IBVS law restricted to the planar twist (vx, vy, wz) of the robot:
    v = -lambda (L G)^+ (e - correction) (eq. 4.5 with cV_m as G). ``LG``: the estimate
    L_e^ G to use (default: L at the current features s and depths Z)."""
    e = (np.asarray(s, float) - np.asarray(s_star, float)).reshape(-1)
    if correction is not None:
        e = e - correction
    if LG is None:
        LG = interaction_matrix(np.reshape(s, (-1, 2)), Z) @ planar_twist_map(cam)
    return -gain * np.linalg.pinv(LG) @ e


def interaction_estimate(kind: str, s, Z, s_star, Z_star, cam: CameraParameters) -> np.ndarray:
    """L_e^ G (8, 3), the interaction matrix estimate of the IBVS law (Chaumette and
    Hutchinson 2006, sec. V): ``current`` L(s, Z); ``desired`` L(s*, Z*), constant;
    ``mean`` (L(s, Z) + L(s*, Z*)) / 2."""
    G = planar_twist_map(cam)
    if kind == "desired":
        return interaction_matrix(np.reshape(s_star, (-1, 2)), Z_star) @ G
    cur = interaction_matrix(np.reshape(s, (-1, 2)), Z) @ G
    if kind == "current":
        return cur
    if kind == "mean":
        return 0.5 * (cur + interaction_matrix(np.reshape(s_star, (-1, 2)), Z_star) @ G)
    raise ValueError(f"interaction estimate must be current, desired or mean, got {kind!r}")


# ----------------------------------------------------------------------------------------
# Terms of the pattern generator's QP (the coupled scheme)
# ----------------------------------------------------------------------------------------
def final_stance_samples(pb):
    """The horizon samples after the last landing of a stop, and the affine map of the middle
    of the two feet the robot will stand on then: (samples (q,), Mx (n,), rx, My (n,), ry) with
    middle = (Mx x + rx, My x + ry); None if no stop's last landing is in the horizon.

    The stop takes the step in progress and one more (:class:`~vbdrake.locomotion.timing.
    GaitSchedule`): its last two footsteps are QP variables, or the stance foot (fixed) and the
    last one. Standing, the CoM comes to rest over the middle of its feet. Computed once per
    problem (``pb.cache``)."""
    if "final_stance" not in pb.cache:
        pb.cache["final_stance"] = _final_stance_samples(pb)
    return pb.cache["final_stance"]


def _final_stance_samples(pb):
    landings = pb.schedule.landings
    if not landings:
        return None
    t_last = landings[-1].t_land
    samples = np.nonzero(np.asarray(pb.schedule.times) > t_last + 1e-9)[0]
    if len(samples) == 0:
        return None
    m = len(landings)
    Mx, My = np.zeros(pb.n), np.zeros(pb.n)
    Mx[pb.fx.start + m - 1] = My[pb.fy.start + m - 1] = 0.5
    rx = ry = 0.0
    if m >= 2:
        Mx[pb.fx.start + m - 2] = My[pb.fy.start + m - 2] = 0.5
    else:  # the other foot is the stance foot, fixed
        fixed = pb.feet[pb.schedule.support0]
        rx, ry = 0.5 * fixed[0], 0.5 * fixed[1]
    return samples, Mx, rx, My, ry


def _feature_affine(pb, cam: CameraParameters, final_stance: bool = False):
    """:func:`_feature_affine_map`, computed once per problem and variant (the visual term
    and the image constraints share it; ``pb.cache``)."""
    key = ("feature_affine", id(cam), bool(final_stance))
    if key not in pb.cache:
        pb.cache[key] = _feature_affine_map(pb, cam, final_stance)
    return pb.cache[key]


def _feature_affine_map(pb, cam: CameraParameters, final_stance: bool = False):
    """(M (2k N, n), r (2k N)): the predicted features over the horizon as M x + r, from the
    measurement in ``pb.extras['features']`` (keys s (k, 2), Z (k,), com (2), yaw).

    ``final_stance``: at the samples after a stop's last landing (:func:`final_stance_samples`)
    the camera is placed over the middle of the last two footsteps, where the CoM comes to
    rest once standing, instead of at the CoM, which then is still swaying onto the last foot:
    the visual error there is that of the pose the robot will stand in."""
    f = pb.extras["features"]
    A, B, C = feature_prediction_map(f["s"], f["Z"], f["com"], f["yaw"], pb.trunk_yaw, cam,
                                     pb.params.com_height)
    pm = pb.pm
    X0 = pm.Sp @ pb.c_hat_x  # free response of the CoM positions, eq. 3.10
    Y0 = pm.Sp @ pb.c_hat_y
    k2, N = A.shape
    Px = np.zeros((N, pb.n)); Px[:, pb.jx] = pm.Up
    Py = np.zeros((N, pb.n)); Py[:, pb.jy] = pm.Up
    final = final_stance_samples(pb) if final_stance else None
    if final is not None:
        q, mx, rx, my, ry = final
        Px[q], Py[q] = mx, my
        X0, Y0 = X0.copy(), Y0.copy()
        X0[q], Y0[q] = rx, ry
    M = np.zeros((k2 * N, pb.n))
    r = np.zeros(k2 * N)
    for l in range(k2):
        rows = slice(l * N, (l + 1) * N)
        M[rows] = A[l][:, None] * Px + B[l][:, None] * Py
        r[rows] = A[l] * X0 + B[l] * Y0 + C[l]
    return M, r


class VisualFeatureTerm:
    """(beta/2) sum_l ||S_l^m - S_l^d||^2 over the horizon (eq. 4.10 with eq. 4.16, W = I).

    Inactive (zero) when the features are not visible; the generator then stops the robot.
    The problem's ``stopping`` flag (set by the servo piece once the features have converged): the error is that
    of the camera over the middle of the final stance at the samples after the stop's last
    landing (:func:`_feature_affine`), and only those; the last footsteps are placed where the
    robot, standing centred on them, sees the desired features, and the CoM is left to the
    stop (no pull towards the features at the extremes of its sway).
    """

    name = "visual_features"

    def __init__(self, weight: float, cam: CameraParameters, s_star):
        self.weight = weight
        self.cam = cam
        self.s_star = np.asarray(s_star, float).reshape(-1)
        self.stop_gain = 10.0

    def matrices(self, pb):
        f = pb.extras.get("features")
        weight = weight_of(self, pb)
        if f is None or not f.get("visible", False) or weight == 0.0:
            return np.zeros((pb.n, pb.n)), np.zeros(pb.n), 0.0
        stopping = bool(pb.flags.get("stopping", False))
        M, r = _feature_affine(pb, self.cam, final_stance=stopping)
        N = pb.N
        r = r - np.repeat(self.s_star, N)  # the desired features, constant over the horizon
        final = final_stance_samples(pb) if stopping else None
        if final is not None:  # stopping: only the final stance's error
            keep = np.zeros(N, bool)
            keep[final[0]] = True
            keep = np.tile(keep, len(r) // N)
            M, r = M[keep], r[keep]
            # A terminal cost: weighted as if it covered the horizon, stop_gain times over
            # (1: vs-coupled stopped 3.3 cm off, 0.0196 in the features; 5: 2.2 cm, 0.012;
            # 20: 1.6 cm, 0.008; the jerks of the stop steps are what it is traded against).
            w = weight * self.stop_gain * N / len(final[0])
        else:
            w = weight
        return residual_term(w, M, r)


class FinalStanceRestTerm:
    """(w/2) sum ||c_dot_j||^2 over the samples after a stop's last landing
    (:func:`final_stance_samples`): the stop ends with the CoM at rest over the final stance.
    The servo's stop places its last footsteps by the error of the final stance alone, and
    without this the CoM swung onto a wide last step at up to 0.37 m/s (vs-compare) and
    swayed on in the final double support. Zero when not stopping."""

    name = "final_stance_rest"

    def __init__(self, weight: float = 1.0):
        self.weight = weight

    def matrices(self, pb):
        w = weight_of(self, pb)
        final = final_stance_samples(pb) if pb.flags.get("stopping", False) and w > 0.0 else None
        if final is None:
            return np.zeros((pb.n, pb.n)), np.zeros(pb.n), 0.0
        q = final[0]
        Mx, rx, My, ry = pb.com_velocity_map()
        return residual_term(w, np.vstack([Mx[q], My[q]]), np.r_[rx[q], ry[q]])


class StandingMarginConstraint(TightenedZmpSupportConstraint):
    """Standing after the stop (the problem's ``standing`` flag, set by the servo piece): the ZMP inside the support
    polygon of both feet shrunk by ``margin`` more than the walking margins, from the second
    sample on (:class:`~vbdrake.locomotion.constraints.TightenedZmpSupportConstraint`; the first
    sample keeps the plain polygon, room for the measured state to be off the plan, and
    :class:`~vbdrake.locomotion.mpc.HerdtMpc` (``relax_soft``) drops the margin for a tick that is
    infeasible with it, after a push). The CoM at rest is over its ZMP: the visual term may
    lean it within the stance, never to where a small disturbance tips it over the polygon's
    edge. No rows otherwise."""

    name = "standing_margin"

    def __init__(self, margin: float = 0.025):
        super().__init__(margin)
        self.margin = margin

    def matrices(self, pb):
        if (not pb.flags.get("standing", False) or self.margin <= 0.0
                or np.any(np.asarray(pb.schedule.support_index) >= 0)):
            return np.zeros((0, pb.n)), np.zeros(0), np.zeros(0)
        return super().matrices(pb)


class ImageVisibilityConstraint:
    """Every predicted feature inside the image with a margin at every sample (eq. 4.21)."""

    name = "image_visibility"

    def __init__(self, cam: CameraParameters, margin_px: float = 20.0, every: int = 2):
        self.cam = cam
        self.bounds = image_bounds(cam, margin_px)
        self.every = every

    def matrices(self, pb):
        f = pb.extras.get("features")
        if f is None or not f.get("visible", False):
            return np.zeros((0, pb.n)), np.zeros(0), np.zeros(0)
        M, r = _feature_affine(pb, self.cam)
        N = pb.N
        k2 = len(r) // N
        x0, x1, y0, y1 = self.bounds
        keep = np.array([j % self.every == self.every - 1 for j in range(N)] * k2)
        lo = np.tile(np.repeat([x0, y0], N), k2 // 2)
        hi = np.tile(np.repeat([x1, y1], N), k2 // 2)
        return M[keep], (lo - r)[keep], (hi - r)[keep]


def marker_bearing(s: np.ndarray, marker_size: float, cam: CameraParameters) -> float | None:
    """Yaw of the target's normal in the trunk frame, from the four corners' normalized
    coordinates alone (PnP, IPPE for a square; K = I): turning the robot by d changes it by -d."""
    import cv2

    h = 0.5 * marker_size
    obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    ok, rvec, _ = cv2.solvePnP(obj, np.asarray(s, float).reshape(-1, 1, 2), np.eye(3), None,
                               flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    R_CT, _ = cv2.Rodrigues(rvec)
    n_M = cam.R_MC() @ R_CT[:, 2]  # the marker's z axis (its normal) in the trunk frame
    return float(math.atan2(n_M[1], n_M[0]))
