"""Where the robot is, from the landmark's marker in the image (the mission's localization;
thesis ch. 5 reads its pose from the landmark it keeps in view).

Frames (monogram notation): W the world, T the marker (origin at the centre of the printed
marker, x to the viewer's right, y up, z its outward normal: OpenCV's convention for a square
marker whose corners are listed top-left, top-right, bottom-right, bottom-left), C the camera
(Drake's: +z optical axis, +x right, +y down), M the robot (the CoM, yawed by the trunk yaw).

The math, no Drake:

- :func:`robot_pose_from_marker`: the four corners' normalized coordinates s -> PnP
  (``cv2.SOLVEPNP_IPPE_SQUARE`` with K = I, as :func:`vbdrake.servo.model.marker_bearing`)
  -> X_TC, the camera in the marker frame -> X_WC = X_WT X_TC with the poster's known pose
  (:func:`marker_frame`) -> the CoM (x, y) and trunk yaw through the camera's mount
  (:func:`vbdrake.servo.model.camera_pose`: p_WC = (x, y, c_z) + Rz(yaw) m, R_WC = Rz(yaw)
  R_MC, the one camera model :class:`~vbdrake.parameters.CameraParameters`). The PnP pose has
  six degrees of freedom, the robot three: both IPPE solutions (a square marker's two-fold
  ambiguity) are refined by Gauss-Newton on the reprojection error over (x, y, yaw) with the
  camera's known height and pitch, and the one that fits best is kept. The covariance of the
  estimate is sigma^2 (J^T J)^-1 for ``pixel_sigma`` px of corner noise.
- :class:`PoseFilter`: a constant-position Kalman filter on (x, y, yaw) (the robot's walk is
  the process noise's random walk, or an optional velocity input predicts it), with a
  Mahalanobis gate on the innovation: an outlier is rejected, ``reset_after`` of them in a
  row restart the filter from the measurement (the robot really is elsewhere).

- :func:`robot_pose_from_markers`: the same from every marker of the landmark in the image
  (a pillar's faces, each with its own id and known pose): each face's PnP solutions start
  the Gauss-Newton on all the corners seen together (two faces at once are eight corners
  off one plane, which pins the yaw that one marker seen from afar leaves loose).

:class:`LandmarkLocalizer` is the LeafSystem: the landmark's ``markers`` (a
:class:`~vbdrake.servo.features.MarkerDetections`, the FeatureEstimator's) in, the filtered
pose and its ``valid`` flag out, the filter's state in the Context.
"""

from __future__ import annotations

import dataclasses as dc
import math

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from vbdrake.geometry import rot2, rot_z
from vbdrake.mission.config import LocalizerConfig  # noqa: F401 (its config, re-exported)
from vbdrake.parameters import CameraParameters
from vbdrake.servo.features import MarkerDetections, PosterConfig
from vbdrake.servo.model import (
    camera_pose,
    interaction_matrix,
    mount_offset,
    planar_twist_map,
    project,
)


# ----------------------------------------------------------------------------------------
# One image: the pose from the marker's corners
# ----------------------------------------------------------------------------------------
def marker_object_points(marker_size: float) -> np.ndarray:
    """The marker's corners (4, 3) in its frame T: top-left, top-right, bottom-right,
    bottom-left (the detector's order), z = 0."""
    h = 0.5 * marker_size
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def marker_frame(poster: PosterConfig) -> tuple[np.ndarray, np.ndarray]:
    """(R_WT, p_WT): the marker frame on the poster's front face (x the viewer's right, y up,
    z the outward normal), ``thickness / 2`` in front of the centre, as
    :meth:`PosterConfig.marker_corners_W` places the corners."""
    n = np.array([math.cos(poster.yaw), math.sin(poster.yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(up, n)
    R_WT = np.column_stack([right, up, n])
    return R_WT, np.asarray(poster.center, float) + 0.5 * poster.thickness * n


def marker_corners_W(poster: PosterConfig, marker_size: float | None = None) -> np.ndarray:
    """The marker's corners (4, 3) in the world (``marker_size`` default: the poster's)."""
    R_WT, p_WT = marker_frame(poster)
    size = poster.marker_size if marker_size is None else marker_size
    return p_WT + marker_object_points(size) @ R_WT.T


def camera_poses_from_marker(s, marker_size: float, poster: PosterConfig) -> list:
    """[(R_WC, p_WC)]: the camera poses in the world of PnP's solutions (IPPE for a square, K
    = I on the normalized coordinates s (4, 2): both of its two-fold ambiguity, best first)."""
    obj = marker_object_points(marker_size)
    img = np.ascontiguousarray(np.asarray(s, float).reshape(4, 1, 2))
    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, np.eye(3), None,
                                             flags=cv2.SOLVEPNP_IPPE_SQUARE)
    R_WT, p_WT = marker_frame(poster)
    poses = []
    for rvec, tvec in zip(rvecs[:n], tvecs[:n]):
        R_CT, _ = cv2.Rodrigues(rvec)
        t_CT = np.asarray(tvec, float).reshape(3)
        R_TC, p_TC = R_CT.T, -R_CT.T @ t_CT  # X_TC = X_CT^-1
        poses.append((R_WT @ R_TC, p_WT + R_WT @ p_TC))
    return poses


def planar_pose_from_camera(R_WC, p_WC, cam: CameraParameters):
    """((x, y, yaw), tilt, z): the robot whose camera model (:func:`~vbdrake.servo.model.
    camera_pose`) is closest to the camera pose: yaw from R_WM = R_WC R_MC^T projected on the
    rotations about z (the one maximizing trace(Rz^T R_WM)), tilt the angle left between them
    (rad), (x, y, z) = p_WC - Rz(yaw) m the CoM (z: the CoM height the camera's implies)."""
    R_WM = np.asarray(R_WC, float) @ cam.R_MC().T
    yaw = math.atan2(R_WM[1, 0] - R_WM[0, 1], R_WM[0, 0] + R_WM[1, 1])
    cos_tilt = 0.5 * (np.trace(rot_z(yaw).T @ R_WM) - 1.0)
    tilt = math.acos(min(1.0, max(-1.0, cos_tilt)))
    p_WM = np.asarray(p_WC, float) - rot_z(yaw) @ mount_offset(cam)
    return np.array([p_WM[0], p_WM[1], yaw]), tilt, float(p_WM[2])


def planar_projection(pose, p_W, cam: CameraParameters, com_height: float):
    """(s (k, 2), Z (k,), J (2k, 3)): the world points' features seen by the camera of the
    robot at ``pose`` = (x, y, yaw) and their Jacobian d s / d (x, y, yaw), L G diag(R(yaw)^T,
    1) (the interaction matrix, eq. 4.5's cV_m restricted to the planar twist, the world
    velocity in the trunk frame)."""
    R_WC, p_WC = camera_pose(pose[:2], pose[2], cam, com_height)
    s, Z = project(p_W, R_WC, p_WC)
    W = np.eye(3)
    W[:2, :2] = rot2(pose[2]).T
    return s, Z, interaction_matrix(s, Z) @ planar_twist_map(cam) @ W


def refine_planar_pose(s, p_W, pose0, cam: CameraParameters, com_height: float,
                       iterations: int = 20, tol: float = 1e-12):
    """(pose, J, r) of Gauss-Newton on the reprojection error r = s(pose) - s over (x, y, yaw)
    from ``pose0``, or None if a corner falls behind the camera."""
    s = np.asarray(s, float).reshape(-1, 2)
    q = np.array(pose0, float)
    for _ in range(iterations):
        s_q, Z, J = planar_projection(q, p_W, cam, com_height)
        if np.any(Z <= 0):
            return None
        dq = -np.linalg.lstsq(J, (s_q - s).reshape(-1), rcond=None)[0]
        q = q + dq
        q[2] = math.remainder(q[2], 2 * math.pi)
        if np.linalg.norm(dq) < tol:
            break
    s_q, Z, J = planar_projection(q, p_W, cam, com_height)
    if np.any(Z <= 0):
        return None
    return q, J, (s_q - s).reshape(-1)


@dc.dataclass(frozen=True)
class MarkerPose:
    """The robot's pose from one image of the marker.

    ``pose``: (x, y, yaw), the CoM's position and the trunk yaw in the world;
    ``covariance`` (3, 3) for the corner noise assumed; ``residual_px``: the RMS reprojection
    error of the planar model at ``pose``, px; ``tilt`` (rad) and ``height_error`` (m): how far
    the six-degree PnP camera pose is from the planar model's (its orientation, its height
    over the CoM height), the image's own check of the camera model; ``pnp_pose``: (x, y, yaw)
    read off the PnP pose alone (:func:`planar_pose_from_camera`)."""

    pose: tuple
    covariance: tuple
    residual_px: float
    tilt: float
    height_error: float
    pnp_pose: tuple

    @property
    def xy(self) -> np.ndarray:
        return np.array(self.pose[:2])

    @property
    def yaw(self) -> float:
        return float(self.pose[2])

    @property
    def cov(self) -> np.ndarray:
        return np.array(self.covariance)


def robot_pose_from_marker(s, marker_size: float, poster: PosterConfig, cam: CameraParameters,
                           com_height: float, *, refine: bool = True,
                           pixel_sigma: float = 0.5) -> MarkerPose | None:
    """The robot's (x, y, yaw) in the world from the marker's corners s (4, 2), normalized
    coordinates in the detector's order, seen by the camera ``cam`` mounted on the robot
    whose CoM is ``com_height`` above the ground; the marker ``marker_size`` m wide on
    ``poster``. None when PnP finds no pose or the model puts a corner behind the camera.

    ``refine`` (default): the pose of the planar model (three degrees of freedom, the camera's
    height and pitch known) fitted to the corners by Gauss-Newton from each PnP solution; the
    one with the smaller residual. Otherwise the pose read off PnP's six-degree camera pose
    (:func:`planar_pose_from_camera`), its solution with the smaller tilt off the planar
    model (which is also the one ``tilt``, ``height_error`` and ``pnp_pose`` report).
    ``pixel_sigma``: the corner noise (px) of the covariance."""
    s = np.asarray(s, float).reshape(4, 2)
    if not np.all(np.isfinite(s)):
        raise ValueError(f"robot_pose_from_marker: corners are not finite: {s.tolist()}")
    p_W = marker_corners_W(poster, marker_size)
    candidates = [planar_pose_from_camera(R_WC, p_WC, cam)
                  for R_WC, p_WC in camera_poses_from_marker(s, marker_size, poster)]
    if not candidates:
        return None
    # PnP's solution closest to the planar model: the image's check of the camera model
    pnp, tilt, z = min(candidates, key=lambda c: c[1])
    best = None
    for start, _, _ in candidates if refine else [(pnp, tilt, z)]:
        if refine:  # both solutions refined: a wrong one may converge to the right pose too
            fit = refine_planar_pose(s, p_W, start, cam, com_height)
            if fit is None:
                continue
            pose, J, r = fit
        else:
            pose = start
            s_q, Z, J = planar_projection(pose, p_W, cam, com_height)
            if np.any(Z <= 0):
                continue
            r = (s_q - s).reshape(-1)
        if best is None or r @ r < best[2] @ best[2]:
            best = (pose, J, r)
    if best is None:
        return None
    return _marker_pose(*best, cam, pixel_sigma, float(tilt), float(z - com_height), pnp)


def _marker_pose(pose, J, r, cam, pixel_sigma, tilt, height_error, pnp) -> MarkerPose:
    """The MarkerPose of a fit (pose, J, r): its covariance for ``pixel_sigma`` px of corner
    noise and RMS residual, with the PnP check's tilt, height error and pose."""
    sigma = pixel_sigma / cam.focal
    cov = sigma ** 2 * np.linalg.pinv(J.T @ J)
    return MarkerPose(tuple(float(v) for v in pose), tuple(map(tuple, cov.tolist())),
                      float(math.sqrt(np.mean(r ** 2)) * cam.focal), float(tilt),
                      float(height_error), tuple(float(v) for v in pnp))


def _side_px(s, focal: float) -> float:
    s = np.asarray(s, float).reshape(4, 2)
    return float(np.mean(np.linalg.norm(s - np.roll(s, -1, axis=0), axis=1)) * focal)


def robot_pose_from_markers(seen: dict, faces: dict, cam: CameraParameters, com_height: float,
                            *, refine: bool = True, pixel_sigma: float = 0.5
                            ) -> MarkerPose | None:
    """The robot's (x, y, yaw) from every landmark marker in the image: ``seen`` maps a
    marker id to its corners s (4, 2) (normalized, the detector's order), ``faces`` a marker
    id to its poster (:class:`~vbdrake.servo.features.PosterConfig`: where that face is; ids
    not among ``faces`` are ignored). One marker: :func:`robot_pose_from_marker`. Several:
    each one's PnP solutions (the planar model's pose read off them) start a Gauss-Newton on
    all the corners together, the best fit is kept (``refine``; without it, the largest
    marker's pose alone); ``tilt``, ``height_error`` and ``pnp_pose`` are the largest
    marker's PnP check. None when no known marker is seen or no fit keeps the corners in
    front of the camera."""
    known = [(faces[i], np.asarray(c, float).reshape(4, 2)) for i, c in sorted(seen.items())
             if i in faces]
    if not known:
        return None
    for _, c in known:
        if not np.all(np.isfinite(c)):
            raise ValueError(f"robot_pose_from_markers: corners are not finite: {c.tolist()}")
    known.sort(key=lambda pc: -_side_px(pc[1], cam.focal))  # the largest first
    poster0, s0 = known[0]
    single = robot_pose_from_marker(s0, poster0.marker_size, poster0, cam, com_height,
                                    refine=refine, pixel_sigma=pixel_sigma)
    if len(known) == 1 or not refine or single is None:
        return single
    s_all = np.vstack([c for _, c in known])
    p_all = np.vstack([marker_corners_W(p) for p, _ in known])
    best = None
    for poster, c in known:
        for R_WC, p_WC in camera_poses_from_marker(c, poster.marker_size, poster):
            start, _, _ = planar_pose_from_camera(R_WC, p_WC, cam)
            fit = refine_planar_pose(s_all, p_all, start, cam, com_height)
            if fit is not None and (best is None or fit[2] @ fit[2] < best[2] @ best[2]):
                best = fit
    if best is None:
        return single
    return _marker_pose(*best, cam, pixel_sigma, single.tilt, single.height_error,
                        single.pnp_pose)


# ----------------------------------------------------------------------------------------
# Over frames: the filter
# ----------------------------------------------------------------------------------------
@dc.dataclass(frozen=True)
class FilterState:
    """The filter's estimate: ``mean`` (x, y, yaw), ``covariance`` (3, 3) (tuples: a value,
    never changed in place), whether a measurement has initialized it, the time of the last
    accepted measurement, the outliers rejected in a row, the counts accepted and rejected."""

    mean: tuple = (0.0, 0.0, 0.0)
    covariance: tuple = ((0.0,) * 3,) * 3
    initialized: bool = False
    t_accepted: float = -math.inf
    rejected_in_a_row: int = 0
    accepted: int = 0
    rejected: int = 0
    resets: int = 0

    @property
    def x(self) -> np.ndarray:
        return np.array(self.mean)

    @property
    def P(self) -> np.ndarray:
        return np.array(self.covariance)


def _frozen(x, P, **kw) -> dict:
    P = 0.5 * (P + P.T)
    return dict(mean=tuple(float(v) for v in x), covariance=tuple(map(tuple, P.tolist())), **kw)


class PoseFilter:
    """A constant-position Kalman filter on (x, y, yaw) with an outlier gate (see
    :class:`LocalizerConfig`); plain functions of a :class:`FilterState`."""

    def __init__(self, config: LocalizerConfig | None = None):
        self.config = config if config is not None else LocalizerConfig()
        self.config.validate()

    def measurement_covariance(self, m: MarkerPose) -> np.ndarray:
        return m.cov + np.diag(np.square(self.config.measurement_floor))

    def predict(self, st: FilterState, dt: float, velocity=None) -> FilterState:
        """The estimate ``dt`` s later: moved by ``velocity`` (world vx, vy, yaw rate) dt if
        given, the covariance grown by the process noise's random walk."""
        if not st.initialized or dt <= 0:
            return st
        x = st.x
        if velocity is not None:
            x = x + np.asarray(velocity, float) * dt
            x[2] = math.remainder(x[2], 2 * math.pi)
        P = st.P + np.diag(np.square(self.config.process_noise)) * dt
        return dc.replace(st, **_frozen(x, P))

    def innovation(self, st: FilterState, m: MarkerPose):
        """(nu, S, d): the innovation (yaw wrapped), its covariance, its Mahalanobis distance."""
        nu = np.asarray(m.pose) - st.x
        nu[2] = math.remainder(nu[2], 2 * math.pi)
        S = st.P + self.measurement_covariance(m)
        return nu, S, float(math.sqrt(max(0.0, nu @ np.linalg.solve(S, nu))))

    def update(self, st: FilterState, t: float, m: MarkerPose) -> tuple[FilterState, bool]:
        """(the state after the measurement ``m`` at time ``t``, accepted)."""
        R = self.measurement_covariance(m)
        if not st.initialized:
            return FilterState(**_frozen(m.pose, R), initialized=True, t_accepted=t,
                               accepted=st.accepted + 1, rejected=st.rejected,
                               resets=st.resets), True
        nu, S, d = self.innovation(st, m)
        if d > self.config.gate:
            if st.rejected_in_a_row + 1 >= self.config.reset_after:  # it is the robot that moved
                return FilterState(**_frozen(m.pose, R), initialized=True, t_accepted=t,
                                   accepted=st.accepted + 1, rejected=st.rejected + 1,
                                   resets=st.resets + 1), True
            return dc.replace(st, rejected_in_a_row=st.rejected_in_a_row + 1,
                              rejected=st.rejected + 1), False
        K = np.linalg.solve(S.T, st.P.T).T  # P S^-1
        x = st.x + K @ nu
        x[2] = math.remainder(x[2], 2 * math.pi)
        I_K = np.eye(3) - K
        P = I_K @ st.P @ I_K.T + K @ R @ K.T  # Joseph form
        return dc.replace(st, **_frozen(x, P), t_accepted=t, rejected_in_a_row=0,
                          accepted=st.accepted + 1), True

    def valid(self, st: FilterState, t: float) -> bool:
        """Initialized, and a measurement accepted within ``max_age``."""
        return st.initialized and t - st.t_accepted <= self.config.max_age + 1e-9


# ----------------------------------------------------------------------------------------
# The LeafSystem
# ----------------------------------------------------------------------------------------
@dc.dataclass(frozen=True)
class PoseEstimate:
    """The ``estimate`` output: (x, y, yaw) of the CoM and trunk in the world, its covariance,
    ``valid`` (see :meth:`PoseFilter.valid`), the time of the last update, the last accepted
    measurement time, the filter's counts, and the last image's own pose (None: not seen
    then)."""

    x: float
    y: float
    yaw: float
    covariance: tuple
    valid: bool
    t: float
    t_accepted: float
    accepted: int
    rejected: int
    measurement: MarkerPose | None


@dc.dataclass(frozen=True)
class LocalizerState:
    filter: FilterState = dc.field(default_factory=FilterState)
    t: float = -math.inf  # time of the last update
    measurement: MarkerPose | None = None
    t_image: float = math.nan  # the time of the last image measured (its markers' t)


class LandmarkLocalizer(LeafSystem):
    """The robot's pose relative to the landmark, from its markers in the image.

    .. pydrake_system::

        name: LandmarkLocalizer
        input_ports:
        - markers
        - velocity (optional)
        output_ports:
        - pose
        - valid
        - estimate

    - ``markers``: a :class:`~vbdrake.servo.features.MarkerDetections` (the
      FeatureEstimator's with ``landmark_ids``, presented in the model camera by the
      FeatureStabilizer on the humanoid): the corners' normalized coordinates of each marker
      of the landmark found in the image.
    - ``velocity`` (3, optional): the robot's world velocity (vx, vy, yaw rate), which moves
      the estimate between images; unconnected, the filter is constant-position.
    - ``pose`` (3): the filtered (x, y, yaw) of the CoM and trunk in the world.
    - ``valid`` (1): 1 once a measurement initialized the filter and one was accepted within
      ``config.max_age``; 0 before and after.
    - ``estimate``: a :class:`PoseEstimate` (the pose, its covariance, the counts, the last
      image's pose).

    ``faces``: the landmark's posters (one :class:`~vbdrake.servo.features.PosterConfig`, or
    a list: a pillar's faces, each with its own ``marker_id``). Every ``period`` (at
    ``offset``) the estimate is predicted to the time and, when the markers are those of an
    image not measured yet (their ``t``: the camera may be slower than the localizer) and a
    marker of the landmark is visible, updated with :func:`robot_pose_from_markers` of the
    markers seen (``cam``: the
    camera that took the image, its mount relative to the CoM: the humanoid's left camera is
    ``mount_y = baseline / 2`` off the model's midpoint; ``com_height`` the CoM's over the
    ground). Outputs depend on the state only. The filter's state is the system's abstract
    state (:class:`LocalizerState`).
    """

    def __init__(self, faces, cam: CameraParameters, com_height: float,
                 config: LocalizerConfig | None = None, *, period: float = 0.1,
                 offset: float = 0.0):
        super().__init__()
        from vbdrake import validation as v

        v.number("LandmarkLocalizer: period", period, 0.001, 10.0, unit="s")
        v.number("LandmarkLocalizer: offset", offset, 0.0, 10.0, unit="s")
        v.number("LandmarkLocalizer: com_height", com_height, 0.1, 3.0, unit="m")
        faces = [faces] if isinstance(faces, PosterConfig) else list(faces)
        ids = [int(f.marker_id) for f in faces]
        if not faces or len(set(ids)) != len(ids):
            raise ValueError(f"LandmarkLocalizer: faces need distinct marker ids, got {ids}")
        self.faces = {int(f.marker_id): f for f in faces}
        self.cam, self.com_height = cam, float(com_height)
        self.filter = PoseFilter(config)
        self.config = self.filter.config
        self.period, self.offset = float(period), float(offset)
        self._markers = self.DeclareAbstractInputPort(
            "markers", Value[object](MarkerDetections.none(ids)))
        self._velocity = self.DeclareVectorInputPort("velocity", 3)
        self._state = self.DeclareAbstractState(Value(LocalizerState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, self.offset, self._update)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("pose", 3, self._calc_pose, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("valid", 1, self._calc_valid, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("estimate", lambda: Value(self._estimate(LocalizerState())),
                                       self._calc_estimate, prerequisites_of_calc=deps)

    def localizer_state(self, context) -> LocalizerState:
        return context.get_abstract_state(self._state).get_value()

    def measure(self, markers: MarkerDetections) -> MarkerPose | None:
        """The pose from one image's ``markers`` (None: none of the landmark's visible, no
        PnP pose, or a residual above ``max_residual_px``)."""
        seen = markers.seen
        for i, c in seen.items():
            if not np.all(np.isfinite(c)):
                raise ValueError(f"LandmarkLocalizer: markers are not finite: marker {i} "
                                 f"{np.asarray(c).tolist()}")
        m = robot_pose_from_markers(seen, self.faces, self.cam, self.com_height,
                                    refine=self.config.refine,
                                    pixel_sigma=self.config.pixel_sigma)
        if m is None or m.residual_px > self.config.max_residual_px:
            return None
        return m

    def _update(self, context, state):
        old = self.localizer_state(context)
        t = context.get_time()
        velocity = None
        if self._velocity.HasValue(context):
            velocity = np.asarray(self._velocity.Eval(context), float)
            if not np.all(np.isfinite(velocity)):
                raise ValueError(f"LandmarkLocalizer: velocity is not finite: {velocity}")
        st = self.filter.predict(old.filter, t - old.t if math.isfinite(old.t) else 0.0, velocity)
        markers = self._markers.Eval(context)
        m = None
        if not (markers.t == old.t_image):  # a new image (an image's time NaN: always new)
            m = self.measure(markers)
            if m is not None:
                st, _ = self.filter.update(st, t, m)
        state.get_mutable_abstract_state(self._state).set_value(
            LocalizerState(st, t, m, markers.t))

    def _estimate(self, ls: LocalizerState) -> PoseEstimate:
        st = ls.filter
        return PoseEstimate(*st.mean, st.covariance, self.filter.valid(st, ls.t), ls.t,
                            st.t_accepted, st.accepted, st.rejected, ls.measurement)

    def _calc_pose(self, context, out: BasicVector):
        out.SetFromVector(self.localizer_state(context).filter.mean)

    def _calc_valid(self, context, out: BasicVector):
        ls = self.localizer_state(context)
        out.SetFromVector([float(self.filter.valid(ls.filter, ls.t))])

    def _calc_estimate(self, context, out):
        out.set_value(self._estimate(self.localizer_state(context)))
