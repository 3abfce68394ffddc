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
import math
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


CORNER_REFINEMENTS = {"apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
                      "subpix": cv2.aruco.CORNER_REFINE_SUBPIX}


def detect_markers(rgb: np.ndarray, refinement: str = "apriltag") -> dict[int, np.ndarray]:
    """Every marker of the dictionary in the image: id -> pixel coordinates (4, 2) of its
    corners (the detector's order).

    ``refinement``: ``apriltag`` measured best on Drake renders of a poster on plain ground
    (median 0.16 px, max 0.68 px against 0.91 / 1.77 px with ``subpix``; 12 poses 2-4 m
    from the poster, 640 x 480), and on the mission's pillar on the stereo scene's textured
    floor (16 poses 1.4-3.2 m: median 0.12 px, max 0.39 px against 0.58 / 1.48 px), but the
    floor's texture makes it 100-110 ms an image there, ``subpix`` 22-27 ms.

    The two give their corners in conventions half a pixel apart, measured against the
    projection (:func:`features_from_corners` and the sensor's principal point c must
    match): ``apriltag``'s corner u is the ray (u - c) / f, ``subpix``'s (u + 0.5 - c) / f.
    :func:`features_from_corners` takes (u + 0.5 - w / 2) / f: right for ``apriltag`` on a
    sensor of ``CameraInfo(w, h, fov_y)`` (c = w / 2 - 0.5: the servo's camera), and for
    ``subpix`` on one of the stereo intrinsics' (c = w / 2: the mission reads the stereo's
    left camera)."""
    gray = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2GRAY)
    params = cv2.aruco.DetectorParameters()
    if refinement not in CORNER_REFINEMENTS:
        raise ValueError(f"corner refinement must be one of {', '.join(CORNER_REFINEMENTS)}, "
                         f"got {refinement!r}")
    params.cornerRefinementMethod = CORNER_REFINEMENTS[refinement]
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(DICTIONARY), params)
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None:
        return {}
    out = {}
    for c, i in zip(corners, ids.ravel()):
        out.setdefault(int(i), c.reshape(4, 2).astype(float))  # the first of an id seen twice
    return out


def detect_corners(rgb: np.ndarray, marker_id: int = 0) -> np.ndarray | None:
    """Pixel coordinates (4, 2) of the marker's corners (OpenCV convention: pixel centres at
    integers), or None when it is not found."""
    return detect_markers(rgb).get(int(marker_id))


def normalized_corners(corners_px: np.ndarray, cam: CameraParameters) -> np.ndarray:
    """Detected corners (pixels, OpenCV convention) as normalized image coordinates (4, 2)."""
    K = cam.K()
    return (np.asarray(corners_px, float) + 0.5 - K[:2, 2]) / K[0, 0]


def features_from_corners(corners_px: np.ndarray, cam: CameraParameters, marker_size: float):
    """(s (4, 2) normalized coordinates, Z (4,) depths by PnP) of detected corners."""
    K = cam.K()
    uv = corners_px + 0.5  # OpenCV pixel centres are integers; Drake's are at i + 0.5
    s = normalized_corners(corners_px, cam)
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


MAX_MARKERS = 8  # the slots of a MarkerDetections: the markers of a landmark pillar


@dc.dataclass(frozen=True, eq=False)
class MarkerDetections(NamedValue):
    """The markers of a landmark in one image (those of a pillar, each its own id): the
    :class:`FeatureEstimator`'s ``markers`` output (with ``landmark_ids``), the
    :class:`~vbdrake.mission.localizer.LandmarkLocalizer`'s input.

    :data:`MAX_MARKERS` slots, in the order of the ids asked for: ``ids`` (the marker id of
    each slot, -1 for an unused one), ``s`` (slots, 4, 2) the corners' normalized image
    coordinates in the detector's order (read-only), ``visible`` (slots,) whether each was
    found in the image (when not, its ``s`` is zero); ``t`` the time the image was taken
    (NaN: none yet), which tells a reader sampling faster than the camera a new image from
    the last one again.

    Named vector (logs, and the estimator's state): ``t``, ``id0`` ... ``id7``,
    ``visible0`` ... ``visible7``, then ``m0_x0``, ``m0_y0`` ... ``m7_y3``.
    """

    ids: tuple
    s: np.ndarray
    visible: tuple
    t: float = math.nan

    VECTOR_NAMES: ClassVar[tuple[str, ...]] = (
        "t", *(f"id{k}" for k in range(MAX_MARKERS)),
        *(f"visible{k}" for k in range(MAX_MARKERS)),
        *(f"m{k}_{a}{i}" for k in range(MAX_MARKERS) for i in range(4) for a in ("x", "y")))

    def __post_init__(self):
        ids = tuple(int(i) for i in self.ids)
        if len(ids) > MAX_MARKERS:
            raise ValueError(f"MarkerDetections: at most {MAX_MARKERS} markers, got {len(ids)}")
        n = MAX_MARKERS - len(ids)
        s = np.asarray(self.s, float).reshape(-1, 4, 2)
        object.__setattr__(self, "ids", ids + (-1,) * n)
        object.__setattr__(self, "s", frozen_array(np.concatenate([s, np.zeros((n, 4, 2))])
                                                   if n else s, (MAX_MARKERS, 4, 2)))
        vis = tuple(bool(v) for v in self.visible)
        object.__setattr__(self, "visible", vis + (False,) * (MAX_MARKERS - len(vis)))
        object.__setattr__(self, "t", float(self.t))

    @classmethod
    def none(cls, ids=()) -> "MarkerDetections":
        """Nothing seen (the ports' model value)."""
        return cls(tuple(ids), np.zeros((len(ids), 4, 2)), (False,) * len(ids))

    @property
    def seen(self) -> dict:
        """marker id -> corners s (4, 2) of the markers found."""
        return {i: self.s[k] for k, i in enumerate(self.ids) if i >= 0 and self.visible[k]}

    @property
    def any_visible(self) -> bool:
        return any(self.visible)

    def as_vector(self) -> np.ndarray:
        return np.concatenate([[self.t], np.asarray(self.ids, float),
                               np.asarray(self.visible, float), self.s.reshape(-1)])

    @classmethod
    def from_vector(cls, v) -> "MarkerDetections":
        v = np.asarray(v, float)
        k = MAX_MARKERS
        return cls(tuple(int(round(x)) for x in v[1:k + 1]), v[2 * k + 1:].reshape(k, 4, 2),
                   tuple(bool(x > 0.5) for x in v[k + 1:2 * k + 1]), float(v[0]))

    def rotated(self, R_BA: np.ndarray) -> "MarkerDetections":
        """The detections a camera B at the same optical centre would see (R_BA: the camera
        A that saw them in B; :func:`~vbdrake.servo.model.rotate_features`)."""
        from vbdrake.servo.model import rotate_features

        s = self.s.copy()
        for k, vis in enumerate(self.visible):
            if vis:
                s[k] = rotate_features(s[k], np.ones(4), R_BA)[0]
        return MarkerDetections(self.ids, s, self.visible, self.t)


class FeatureEstimator(LeafSystem):
    """Detects the poster's marker in the colour image every ``period`` and holds the result.

    .. pydrake_system::

        name: FeatureEstimator
        input_ports: [color_image]
        output_ports: [features, markers (landmark_ids)]

    ``features``: a :class:`FeatureMeasurement`: the normalized image coordinates s (4, 2),
    the four depths Z (PnP), and whether the marker was found (lost: s and Z hold their last
    values). Depends on its state only (its named vector).

    With ``landmark_ids`` (at most :data:`MAX_MARKERS`), a second output ``markers``: a
    :class:`MarkerDetections` of those ids found in the same image (one detection for the
    target and the landmark), from its own state. ``refinement``: the corners'
    (:func:`detect_markers`).
    """

    def __init__(self, cam: CameraParameters, poster: PosterConfig, period: float = 0.1,
                 offset: float = 0.0, landmark_ids=(), refinement: str = "apriltag"):
        super().__init__()
        if refinement not in CORNER_REFINEMENTS:
            raise ValueError(f"FeatureEstimator: refinement must be one of "
                             f"{', '.join(CORNER_REFINEMENTS)}, got {refinement!r}")
        self.cam, self.poster, self.refinement = cam, poster, refinement
        self.landmark_ids = tuple(int(i) for i in landmark_ids)
        self._image_port = self.DeclareAbstractInputPort(
            "color_image", Value(ImageRgba8U(cam.width, cam.height)))
        self._state = self.DeclareDiscreteState(np.zeros(len(FeatureMeasurement.VECTOR_NAMES)))
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclareAbstractOutputPort(
            "features", lambda: Value[object](FeatureMeasurement.lost()), self._calc,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self._markers = None
        if self.landmark_ids:
            none = MarkerDetections.none(self.landmark_ids)
            self._markers = self.DeclareDiscreteState(none.as_vector())
            self.DeclareAbstractOutputPort(
                "markers", lambda: Value[object](none), self._calc_markers,
                prerequisites_of_calc={self.discrete_state_ticket(self._markers)})
        self.detect_ms: list[float] = []

    def _update(self, context, discrete_state):
        img = self._image_port.Eval(context)
        rgb = np.asarray(img.data)
        t0 = time.perf_counter()
        found = detect_markers(rgb, self.refinement)
        corners = found.get(int(self.poster.marker_id))
        last = FeatureMeasurement.from_vector(context.get_discrete_state(self._state).get_value())
        out = FeatureMeasurement(last.s, last.Z, False)
        if corners is not None:
            s, Z = features_from_corners(corners, self.cam, self.poster.marker_size)
            if Z is not None and np.all(Z > 0):
                out = FeatureMeasurement(s, Z, True)
        if self._markers is not None:
            ids = self.landmark_ids
            seen = MarkerDetections(
                ids, [normalized_corners(found[i], self.cam) if i in found else np.zeros((4, 2))
                      for i in ids], [i in found for i in ids], context.get_time())
            discrete_state.get_mutable_vector(self._markers).SetFromVector(seen.as_vector())
        self.detect_ms.append((time.perf_counter() - t0) * 1e3)
        discrete_state.get_mutable_vector(self._state).SetFromVector(out.as_vector())

    def _calc(self, context, out):
        out.set_value(FeatureMeasurement.from_vector(
            context.get_discrete_state(self._state).get_value()))

    def _calc_markers(self, context, out):
        out.set_value(MarkerDetections.from_vector(
            context.get_discrete_state(self._markers).get_value()))


def add_poster(scene_graph, poster: PosterConfig, source_name: str = "poster",
               name: str = "poster", source=None):
    """Register the poster as anchored geometry named ``name``: a thin box whose faces carry
    the marker texture (illustration and perception roles), under a new source
    ``source_name`` (or ``source``, a source id already registered)."""
    from pydrake.geometry import (
        Box,
        GeometryInstance,
        IllustrationProperties,
        PerceptionProperties,
        Rgba,
    )
    from pydrake.geometry import RenderLabel
    from pydrake.math import RigidTransform, RotationMatrix

    if source is None:
        source = scene_graph.RegisterSource(source_name)
    X_WP = RigidTransform(RotationMatrix.MakeZRotation(poster.yaw), poster.center)
    geom = GeometryInstance(X_WP, Box(poster.thickness, poster.size, poster.size), name)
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
