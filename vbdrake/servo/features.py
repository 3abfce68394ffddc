"""The visual features of the servoing experiments (thesis ch. 4): the four corners of a
fiducial (ArUco) on a poster, detected in the rendered colour image.

:func:`detect_corners` finds the marker (OpenCV's ArucoDetector, AprilTag corner refinement;
corners in the marker's own order: top-left, top-right, bottom-right, bottom-left);
:func:`features_from_corners` turns pixels into normalized image coordinates (Drake's pixel
i has its centre at i + 0.5 from the principal point: REFERENCE.md §4) and depths from the
marker's pose (PnP, IPPE for a square). :class:`FeatureEstimator` is the LeafSystem; its
output, a :class:`FeatureMeasurement`.
"""


import dataclasses as dc
import os
import time
from pathlib import Path
from typing import ClassVar

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vbdrake import resources
from vbdrake.parameters import CameraParameters
from vbdrake.servo.config import PosterConfig  # noqa: F401 (its home; imported from here too)
from vbdrake.values import NamedValue, frozen_array

TARGETS_DIR = resources.targets_dir()  # the committed poster textures (read only)
DICTIONARY = cv2.aruco.DICT_4X4_50


def make_marker_texture(poster: PosterConfig, pixels: int = 512) -> np.ndarray:
    """The poster's texture: the marker on white, uint8 (pixels, pixels)."""
    dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARY)
    m = int(round(pixels * poster.marker_fraction))
    marker = cv2.aruco.generateImageMarker(dictionary, poster.marker_id, m)
    img = np.full((pixels, pixels), 255, np.uint8)
    o = (pixels - m) // 2
    img[o:o + m, o:o + m] = marker
    return img


def marker_texture(poster: PosterConfig, pixels: int = 512) -> Path:
    """The PNG of the poster's texture: the committed one in models/targets (the default
    poster's), else made once in the user cache (``resources.cache_dir("targets")``), never in
    the installed package."""
    name = f"aruco4x4_{poster.marker_id}_{poster.marker_fraction:.2f}_{pixels}.png"
    if (TARGETS_DIR / name).exists():
        return TARGETS_DIR / name
    path = resources.cache_dir("targets") / name
    if not path.exists():  # written aside then renamed: parallel runs never read half a file
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.png")
        if not cv2.imwrite(str(tmp), make_marker_texture(poster, pixels)):
            raise OSError(f"could not write {tmp}")
        os.replace(tmp, path)
    return path


def detect_corners(rgb: np.ndarray, marker_id: int = 0) -> np.ndarray | None:
    """Pixel coordinates (4, 2) of the marker's corners (OpenCV convention: pixel centres at
    integers), or None when it is not found."""
    gray = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2GRAY)
    params = cv2.aruco.DetectorParameters()
    # AprilTag refinement measured best on Drake renders: median 0.16 px, max 0.68 px against
    # 0.91 / 1.77 px with CORNER_REFINE_SUBPIX (12 poses 2-4 m from the poster, 640 x 480).
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(DICTIONARY), params)
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None:
        return None
    for c, i in zip(corners, ids.ravel()):
        if int(i) == marker_id:
            return c.reshape(4, 2).astype(float)
    return None


def features_from_corners(corners_px: np.ndarray, cam: CameraParameters, marker_size: float):
    """(s (4, 2) normalized coordinates, Z (4,) depths by PnP) of detected corners."""
    K = cam.K()
    uv = corners_px + 0.5  # OpenCV pixel centres are integers; Drake's are at i + 0.5
    s = (uv - K[:2, 2]) / K[0, 0]
    h = 0.5 * marker_size
    obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    ok, rvec, tvec = cv2.solvePnP(obj, uv.reshape(-1, 1, 2), K, None,
                                  flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return s, None
    R, _ = cv2.Rodrigues(rvec)
    p_C = obj @ R.T + tvec.reshape(1, 3)
    return s, p_C[:, 2]


@dc.dataclass(frozen=True, eq=False)
class FeatureMeasurement(NamedValue):
    """The marker's four corners in one image: the :class:`FeatureEstimator`'s ``features``
    output (and the :class:`~vbdrake.servo.systems.FeatureStabilizer`'s), the visual servo's
    input. (Not :class:`vbdrake.scenario.schema.MarkerFeatures`, the scenario's perception
    item that adds the estimator.)

    - ``s`` (4, 2): the corners' normalized image coordinates (x, y), in the detector's order
      (top-left, top-right, bottom-right, bottom-left; read-only);
    - ``Z`` (4,): their depths (m, by PnP; read-only);
    - ``visible``: the marker was found in the last image; when it was not, ``s`` and ``Z``
      are those of the last image it was found in (zeros before any).

    Named vector (logs, and the estimator's state): ``x0``, ``y0``, ... ``x3``, ``y3``,
    ``Z0`` ... ``Z3``, ``visible`` (1 found, 0 lost).
    """

    s: np.ndarray
    Z: np.ndarray
    visible: bool

    VECTOR_NAMES: ClassVar[tuple[str, ...]] = (
        *(f"{a}{i}" for i in range(4) for a in ("x", "y")), *(f"Z{i}" for i in range(4)),
        "visible")

    def __post_init__(self):
        object.__setattr__(self, "s", frozen_array(self.s, (4, 2)))
        object.__setattr__(self, "Z", frozen_array(self.Z, (4,)))
        object.__setattr__(self, "visible", bool(self.visible))

    @classmethod
    def lost(cls) -> "FeatureMeasurement":
        """Nothing seen yet (the ports' model value)."""
        return cls(np.zeros((4, 2)), np.zeros(4), False)

    def as_vector(self) -> np.ndarray:
        return np.concatenate([self.s.reshape(-1), self.Z, [1.0 if self.visible else 0.0]])

    @classmethod
    def from_vector(cls, v) -> "FeatureMeasurement":
        v = np.asarray(v, float)
        return cls(v[:8], v[8:12], bool(v[12] > 0.5))

    @classmethod
    def unpack_log(cls, data: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows of a log of named vectors (13, n): s (8, n) as (x0, y0, ..., x3, y3),
        Z (4, n) and visible (n,) booleans."""
        return data[0:8], data[8:12], data[12] > 0.5


class FeatureEstimator(LeafSystem):
    """Detects the poster's marker in the colour image every ``period`` and holds the result.

    .. pydrake_system::

        name: FeatureEstimator
        input_ports: [color_image]
        output_ports: [features]

    ``features``: a :class:`FeatureMeasurement`: the normalized image coordinates s (4, 2),
    the four depths Z (PnP), and whether the marker was found (lost: s and Z hold their last
    values). Depends on its state only (its named vector).
    """

    def __init__(self, cam: CameraParameters, poster: PosterConfig, period: float = 0.1,
                 offset: float = 0.0):
        super().__init__()
        self.cam, self.poster = cam, poster
        self._image_port = self.DeclareAbstractInputPort(
            "color_image", Value(ImageRgba8U(cam.width, cam.height)))
        self._state = self.DeclareDiscreteState(np.zeros(len(FeatureMeasurement.VECTOR_NAMES)))
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclareAbstractOutputPort(
            "features", lambda: Value[object](FeatureMeasurement.lost()), self._calc,
            prerequisites_of_calc={self.xd_ticket()})
        self.detect_ms: list[float] = []

    def _update(self, context, discrete_state):
        img = self._image_port.Eval(context)
        rgb = np.asarray(img.data)
        t0 = time.perf_counter()
        corners = detect_corners(rgb, self.poster.marker_id)
        last = FeatureMeasurement.from_vector(context.get_discrete_state(self._state).get_value())
        out = FeatureMeasurement(last.s, last.Z, False)
        if corners is not None:
            s, Z = features_from_corners(corners, self.cam, self.poster.marker_size)
            if Z is not None and np.all(Z > 0):
                out = FeatureMeasurement(s, Z, True)
        self.detect_ms.append((time.perf_counter() - t0) * 1e3)
        discrete_state.get_mutable_vector(self._state).SetFromVector(out.as_vector())

    def _calc(self, context, out):
        out.set_value(FeatureMeasurement.from_vector(
            context.get_discrete_state(self._state).get_value()))


def add_poster(scene_graph, poster: PosterConfig, source_name: str = "poster"):
    """Register the poster as anchored geometry: a thin box whose faces carry the marker
    texture (illustration and perception roles)."""
    from pydrake.geometry import (
        Box,
        GeometryInstance,
        IllustrationProperties,
        PerceptionProperties,
        Rgba,
    )
    from pydrake.geometry import RenderLabel
    from pydrake.math import RigidTransform, RotationMatrix

    source = scene_graph.RegisterSource(source_name)
    X_WP = RigidTransform(RotationMatrix.MakeZRotation(poster.yaw), poster.center)
    geom = GeometryInstance(X_WP, Box(poster.thickness, poster.size, poster.size), "poster")
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse_map", str(marker_texture(poster)))
    perception.AddProperty("phong", "diffuse", Rgba(1, 1, 1, 1))
    perception.AddProperty("label", "id", RenderLabel(1))
    geom.set_perception_properties(perception)
    illus = IllustrationProperties()
    illus.AddProperty("phong", "diffuse", Rgba(0.9, 0.9, 0.9, 1))
    geom.set_illustration_properties(illus)
    scene_graph.RegisterAnchoredGeometry(source, geom)
    return source
