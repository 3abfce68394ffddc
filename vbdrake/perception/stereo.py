"""The stereo head and disparity-to-depth (thesis ch. 6.2; REFERENCE.md section 4).

Frames (monogram notation): W world (z up), H the head (x forward, y left, z up, at the
midpoint of the two optical centres), C a camera in Drake's convention (+z optical axis,
+x right in the image, +y down). The rig is rectified by construction: both cameras have the
same orientation R_HC, and the right optical centre is the left one moved by the baseline B
along x_C, so a point at depth Z appears d = fx B / Z pixels further left in the right image.

Pixel convention: an :class:`Intrinsics` is in pixel-index units, the centre of pixel
(column i, row j) sitting at (i, j). Drake's ``CameraInfo`` puts it at (i + 0.5, j + 0.5)
relative to its principal point (REFERENCE.md section 4), so ``cx = center_x - 0.5``.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from vbdrake.perception.config import ReconstructionConfig


@dc.dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float  # pixel-index convention (see the module docstring)
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y: float) -> "Intrinsics":
        """The intrinsics of Drake's ``CameraInfo(width, height, fov_y)``."""
        f = height / 2 / math.tan(fov_y / 2)
        return cls(width, height, f, f, width / 2 - 0.5, height / 2 - 0.5)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def at_level(self, level: int) -> "Intrinsics":
        """Intrinsics of pyramid level ``level`` (each level halves the image, the pixel
        (i, j) of level l + 1 covering the pixels 2i..2i+1, 2j..2j+1 of level l)."""
        k = self
        for _ in range(level):
            k = Intrinsics(k.width // 2, k.height // 2, k.fx / 2, k.fy / 2,
                           (k.cx - 0.5) / 2, (k.cy - 0.5) / 2)
        return k

    def rays(self) -> np.ndarray:
        """K^-1 [u, v, 1] for every pixel: (H, W, 3), z = 1 (the ray of eq. 6.1)."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        out = np.empty((self.height, self.width, 3), np.float32)
        out[..., 0] = u[None, :]
        out[..., 1] = v[:, None]
        out[..., 2] = 1.0
        return out

    def camera_info(self):
        from pydrake.systems.sensors import CameraInfo

        return CameraInfo(self.width, self.height, self.fx, self.fy, self.cx + 0.5, self.cy + 0.5)


# ----------------------------------------------------------------------------------------
# The rig on the walking robot
# ----------------------------------------------------------------------------------------
def camera_rotation_in_head(pitch: float) -> np.ndarray:
    """R_HC for a camera looking forward (head +x) pitched down by ``pitch`` (the humanoid's
    head cameras, vbdrake.control.humanoid_model)."""
    c, s = math.cos(pitch), math.sin(pitch)
    z_C = np.array([c, 0.0, -s])
    x_C = np.array([0.0, -1.0, 0.0])
    return np.column_stack([x_C, np.cross(z_C, x_C), z_C])


def X_HC(cam, side: str) -> np.ndarray:
    """Pose (4x4) of the left or right camera of the stereo pair in the head frame (``cam``:
    the robot's camera model, :class:`~vbdrake.parameters.CameraParameters`: its pitch and
    baseline, the pair centred on the mount)."""
    X = np.eye(4)
    X[:3, :3] = camera_rotation_in_head(cam.pitch)
    X[1, 3] = cam.baseline / 2 if side == "left" else -cam.baseline / 2
    return X


def head_mount(cam) -> np.ndarray:
    """The stereo head's mount in the trunk frame (from the CoM): the camera model's."""
    return np.array([cam.mount_x, cam.mount_y, cam.mount_z])


def X_WH_from_com(com_xyz, yaw: float, cam) -> np.ndarray:
    """The stereo head's pose (:func:`vbdrake.head.head_pose` with :func:`head_mount`)."""
    from vbdrake.head import head_pose

    return head_pose(com_xyz, yaw, head_mount(cam))


def intrinsics_of(cam) -> "Intrinsics":
    """The pinhole intrinsics of the camera model (Drake's ``CameraInfo(width, height, fov_y)``)."""
    return Intrinsics.from_fov(cam.width, cam.height, cam.fov_y)


# ----------------------------------------------------------------------------------------
# Images and matching
# ----------------------------------------------------------------------------------------
def to_grey(rgba: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(rgba[..., :3]), cv2.COLOR_RGB2GRAY)


def degrade(grey: np.ndarray, sigma: float, blur_px: float, rng: np.random.Generator) -> np.ndarray:
    """A poor camera: vertical motion blur over ``blur_px`` pixels (a box kernel, the head's
    sway during the exposure), then Gaussian noise of ``sigma`` grey levels."""
    import cv2

    img = grey.astype(np.float32)
    if blur_px > 1.0:
        n = int(math.ceil(blur_px)) | 1
        k = np.zeros((n, 1), np.float32)
        k[:, 0] = 1.0 / n
        img = cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REPLICATE)
    if sigma > 0:
        img += rng.normal(0.0, sigma, img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def make_matcher(kind: str, block_size: int, min_disparity: int, num_disparities: int):
    """OpenCV block matching (``bm``) or semi-global matching (``sgbm``, ``sgbm3way``)."""
    import cv2

    if kind == "bm":
        m = cv2.StereoBM_create(num_disparities, block_size)
        m.setMinDisparity(min_disparity)
        m.setUniquenessRatio(10)
        m.setTextureThreshold(5)
        m.setSpeckleWindowSize(80)
        m.setSpeckleRange(2)
        m.setPreFilterCap(31)
        return m
    mode = cv2.STEREO_SGBM_MODE_SGBM_3WAY if kind == "sgbm3way" else cv2.STEREO_SGBM_MODE_SGBM
    b = block_size
    return cv2.StereoSGBM_create(min_disparity, num_disparities, b, P1=8 * b * b, P2=32 * b * b,
                                 disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=80,
                                 speckleRange=2, preFilterCap=31, mode=mode)


# OpenCV's StereoBM rounds its sub-pixel disparity up to the next 1/16 px ("(... + 15) >> 4"
# in stereobm.cpp), a bias of half a step: measured here +0.029 px on the floor (std 0.088 px,
# the same at 1.4-2.6 m); compute_disparity removes it.
BM_ROUNDING_BIAS = 1.0 / 32.0


def compute_disparity(matcher, left: np.ndarray, right: np.ndarray, min_disparity: int) -> np.ndarray:
    """Disparity in pixels (float32), NaN where the matcher gave none (OpenCV returns
    16 x disparity as int16, and (min_disparity - 1) x 16 where invalid)."""
    import cv2

    raw = matcher.compute(left, right)
    d = raw.astype(np.float32) / 16.0
    if isinstance(matcher, cv2.StereoBM):
        d -= BM_ROUNDING_BIAS
    d[raw < min_disparity * 16] = np.nan
    return d


def depth_from_disparity(disparity: np.ndarray, fx: float, baseline: float,
                         max_depth: float = math.inf) -> np.ndarray:
    """Z = fx B / d (m, float32), NaN where invalid or beyond ``max_depth``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (fx * baseline / disparity).astype(np.float32)
    z[~(z > 0) | (z > max_depth)] = np.nan
    return z


def remove_depth_edges(depth: np.ndarray, jump: float = 0.03) -> np.ndarray:
    """Depth with the pixels at a depth discontinuity dropped: where the 3x3 neighbourhood
    spans more than ``jump`` (m). Block matching smears a foreground's disparity over the
    background next to it (by about half a block); those pixels are neither surface."""
    import cv2

    known = np.isfinite(depth)
    hi = cv2.dilate(np.where(known, depth, 0.0).astype(np.float32), np.ones((3, 3), np.uint8))
    lo = cv2.erode(np.where(known, depth, np.inf).astype(np.float32), np.ones((3, 3), np.uint8))
    out = depth.copy()
    with np.errstate(invalid="ignore"):
        out[(hi - lo) > jump] = np.nan
    return out


def depth_from_pair(matcher, left: np.ndarray, right: np.ndarray, cfg: ReconstructionConfig,
                    fx: float, baseline: float) -> tuple[np.ndarray, np.ndarray]:
    """The stereo stage of one rectified grey pair: (disparity (px), depth (m)), NaN unknown,
    beyond ``cfg.max_depth`` and at depth edges dropped (:class:`StereoDepth`'s output)."""
    disp = compute_disparity(matcher, left, right, cfg.min_disparity)
    depth = depth_from_disparity(disp, fx, baseline, cfg.max_depth)
    return disp, remove_depth_edges(depth, cfg.depth_edge_jump)


def bad_pixel_rate(disparity: np.ndarray, depth_true: np.ndarray, fx: float, baseline: float,
                   threshold: float = 1.0, max_depth: float = math.inf) -> tuple[float, float]:
    """(fraction of the matched pixels more than ``threshold`` px off the true disparity
    fx B / Z_true, fraction of the pixels with a true depth <= max_depth that were matched)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d_true = fx * baseline / depth_true
    truth = np.isfinite(depth_true) & (depth_true > 0) & (depth_true <= max_depth)
    matched = truth & np.isfinite(disparity)
    n = int(matched.sum())
    if n == 0:
        return math.nan, 0.0
    bad = np.abs(disparity[matched] - d_true[matched]) > threshold
    return float(bad.mean()), n / max(int(truth.sum()), 1)
