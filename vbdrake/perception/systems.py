"""Drake systems of the stereo reconstruction (thesis ch. 6.2): the moving stereo head, the
stereo matcher and the KinectFusion estimator.

Event timing: the cameras are read by :class:`StereoDepth`'s periodic discrete update at
``t_k = offset + k * period``; :class:`TsdfEstimator` fuses that depth at ``t_k + lag``
(``lag`` shorter than a control step, so that both see the same robot state).
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vbdrake.parameters import CameraParameters
from vbdrake.perception import stereo as st
from vbdrake.perception.config import ReconstructionConfig
from vbdrake.perception.heightmap import HeightGrid
from vbdrake.locomotion.gait import History
from vbdrake.values import context_log, declare_context_log, own_context, pose_from_vector


def image_array(image) -> np.ndarray:
    """A Drake image as a numpy array (H, W, C) without the trailing singleton for depth."""
    a = np.asarray(image.data)
    return a[..., 0] if a.shape[-1] == 1 else a


class StereoFrame:
    """One stereo measurement: capture time, disparity (px) and depth (m), NaN unknown."""

    def __init__(self, t=math.nan, disparity=None, depth=None, left=None, right=None):
        self.t = t
        self.disparity = disparity
        self.depth = depth
        self.left = left  # the (degraded) grey images the matcher saw
        self.right = right

    def __deepcopy__(self, memo):  # arrays are never written after creation: share them
        return StereoFrame(self.t, self.disparity, self.depth, self.left, self.right)


class StereoDepth(LeafSystem):
    """Disparity and depth from the rectified colour pair (thesis 6.2: the depth map D_k).

    .. pydrake_system::

        name: StereoDepth
        input_ports: [left_image, right_image]
        output_ports: [depth, frame]

    Every ``period`` s (from ``offset``) both colour images are read, turned grey, degraded
    when ``camera_noise`` is on (Gaussian noise and motion blur: the simulated camera, not the
    algorithm), matched with OpenCV (``matcher``: block matching by default, the most
    accurate and fastest here, REFERENCE.md section 4) and converted to depth Z = fx B / d;
    pixels at depth discontinuities are dropped (:func:`vbdrake.perception.stereo.remove_depth_edges`).
    ``depth`` is an ImageDepth32F (m, NaN unknown, beyond ``max_depth`` dropped); ``frame``
    the :class:`StereoFrame` (with the capture time). Its state (abstract, in the Context):
    the last frame (:meth:`frame`) and the camera noise's random generator, seeded with ``seed``
    at initialization. ``stereo_ms`` lists the matching times (wall-clock instrumentation,
    which no output depends on).
    """

    def __init__(self, cfg: ReconstructionConfig, intr: st.Intrinsics, period: float,
                 offset: float, seed: int = 0, baseline: float | None = None):
        super().__init__()
        self._cfg = cfg
        self._intr = intr
        # the pair's baseline (m): the camera model's (vbdrake.parameters.CameraParameters)
        self._baseline = CameraParameters().baseline if baseline is None else float(baseline)
        block = cfg.noisy_block_size if cfg.camera_noise else cfg.block_size
        self._matcher = st.make_matcher(cfg.matcher, block, cfg.min_disparity, cfg.num_disparities)
        self._seed = seed
        self.stereo_ms: list[float] = []
        self._left = self.DeclareAbstractInputPort("left_image", Value(ImageRgba8U()))
        self._right = self.DeclareAbstractInputPort("right_image", Value(ImageRgba8U()))
        self._frame = self.DeclareAbstractState(Value[object](StereoFrame()))
        self._rng = self.DeclareAbstractState(Value[object](np.random.default_rng(seed)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._init)
        from pydrake.systems.sensors import ImageDepth32F

        self.DeclareAbstractOutputPort("depth", lambda: Value(ImageDepth32F()), self._calc_depth,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._frame)})
        self.DeclareStateOutputPort("frame", self._frame)

    def _init(self, context, state):
        self.stereo_ms.clear()
        state.get_mutable_abstract_state(self._frame).set_value(StereoFrame())
        state.get_mutable_abstract_state(self._rng).set_value(np.random.default_rng(self._seed))

    def frame(self, context) -> StereoFrame:
        """The last frame (a :class:`StereoFrame`; no depth before the first), from
        ``context`` (this system's or the root's)."""
        context = own_context(self, context)
        return context.get_abstract_state(self._frame).get_value()

    def match(self, left_rgba: np.ndarray, right_rgba: np.ndarray,
              rng: np.random.Generator | None = None) -> StereoFrame:
        """The frame of one pair (its time NaN); ``rng`` draws the camera noise (when
        ``camera_noise``; None: a generator seeded with ``seed``)."""
        cfg = self._cfg
        gl, gr = st.to_grey(left_rgba), st.to_grey(right_rgba)
        if cfg.camera_noise:
            rng = np.random.default_rng(self._seed) if rng is None else rng
            gl = st.degrade(gl, cfg.noise_sigma, cfg.motion_blur_px, rng)
            gr = st.degrade(gr, cfg.noise_sigma, cfg.motion_blur_px, rng)
        t0 = time.perf_counter()
        disp, depth = st.depth_from_pair(self._matcher, gl, gr, cfg, self._intr.fx,
                                         self._baseline)
        self.stereo_ms.append(1e3 * (time.perf_counter() - t0))
        return StereoFrame(math.nan, disp, depth, gl, gr)

    def _update(self, context, state):
        left = image_array(self._left.Eval(context))
        right = image_array(self._right.Eval(context))
        # the generator of the state being written (a copy of the context's): drawn in place
        rng = state.get_mutable_abstract_state(self._rng).get_value()
        frame = self.match(left, right, rng)
        frame.t = context.get_time()
        state.get_mutable_abstract_state(self._frame).set_value(frame)

    def _calc_depth(self, context, out):
        from pydrake.systems.sensors import ImageDepth32F

        frame = context.get_abstract_state(self._frame).get_value()
        h, w = self._intr.height, self._intr.width
        img = ImageDepth32F(w, h)
        if frame.depth is not None:
            img.mutable_data[:, :, 0] = frame.depth
        else:
            img.mutable_data[:] = np.nan
        out.set_value(img)


class TsdfEstimator(LeafSystem):
    """KinectFusion on the stereo depth (thesis 6.2; :class:`vbdrake.perception.tsdf.KinectFusion`).

    .. pydrake_system::

        name: TsdfEstimator
        input_ports: [stereo_frame, X_WC_odometry]
        output_ports: [X_WC, status, raycast_depth, raycast_normals, heightmap]

    Every ``period`` s (from ``offset``, just after StereoDepth's update) a new stereo frame is
    filtered, tracked (ICP, frame to model), fused and raycast. ``X_WC`` is the estimated
    left camera pose (a ``RigidTransform``); ``status`` = (frames fused, frames rejected, 1 if
    the last frame was accepted, its capture time).
    ``raycast_depth`` (ImageDepth32F, z-depth from X_WC) and ``raycast_normals`` ((H, W, 3)
    world, unit) are the surface prediction at the last pose, at the resolution of the finest
    tracking level (``track_level``: 320x240 by default); ``heightmap`` a
    :class:`~vbdrake.perception.heightmap.HeightGrid` of the ground (x, y grid in world, z, NaN
    unknown).

    ``X_WC_odometry`` (optional, a ``RigidTransform``): the camera pose from the robot's own
    odometry (joint encoders and the kinematics). When connected, ICP starts from the motion
    it reports since the last fused frame, applied to the last estimate, instead of from a
    constant-velocity guess; the estimate still comes from ICP against the model.

    State in the Context: the pose and the counters (discrete), the odometry pose of the last
    fused frame (discrete, NaN before one), and the per-frame log (:meth:`history`: time,
    pose, accepted, reason, stage times; abstract, an append-only
    :class:`~vbdrake.locomotion.gait.History` whose copy does not grow with the run). The one
    exception is the TSDF volume with its raycast (``pipeline``, tens of MB), which lives in
    this system: a context copy per update would cost more than the fusion. An initialization
    event starts a new volume, so one context at a time simulates this system.
    """

    def __init__(self, cfg: ReconstructionConfig, intr: st.Intrinsics, bounds, X_WC0: np.ndarray,
                 period: float, offset: float):
        super().__init__()
        self._cfg = cfg
        self._intr = intr
        self._bounds = bounds
        self._X_WC0 = np.array(X_WC0, float)
        self.pipeline = None
        self._new_pipeline()
        self._frame_port = self.DeclareAbstractInputPort("stereo_frame", Value[object](StereoFrame()))
        self._odometry_port = self.DeclareAbstractInputPort("X_WC_odometry",
                                                            Value(RigidTransform()))
        self._pose = self.DeclareDiscreteState(np.concatenate([self._X_WC0[:3, :4].ravel(),
                                                               [0, 0, 0, math.nan]]))
        self._odometry = self.DeclareDiscreteState(np.full(12, math.nan))
        self._log = self.DeclareAbstractState(Value[object](History()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._init)
        ticket = {self.discrete_state_ticket(self._pose)}
        self.DeclareAbstractOutputPort("X_WC", lambda: Value(RigidTransform()), self._calc_pose,
                                       prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("status", 4, self._calc_status, prerequisites_of_calc=ticket)
        from pydrake.systems.sensors import ImageDepth32F

        self.DeclareAbstractOutputPort("raycast_depth", lambda: Value(ImageDepth32F()),
                                       self._calc_raycast_depth, prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("raycast_normals", lambda: Value[object](None),
                                       self._calc_raycast_normals, prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("heightmap", lambda: Value[object](None),
                                       self._calc_heightmap, prerequisites_of_calc=ticket)

    @property
    def config(self) -> ReconstructionConfig:
        """The reconstruction's configuration (the stereo head's and the TSDF's)."""
        return self._cfg

    def _new_pipeline(self):
        from vbdrake.perception.tsdf import KinectFusion, TsdfVolume

        cfg = self._cfg
        vol = TsdfVolume(self._bounds[0], self._bounds[1], cfg.voxel_size, cfg.truncation,
                         cfg.max_weight)
        self.pipeline = KinectFusion(
            self._intr, vol, self._X_WC0, sigma_depth=cfg.bilateral_sigma_depth,
            sigma_px=cfg.bilateral_sigma_px, diameter=cfg.bilateral_diameter,
            icp_iterations=cfg.icp_iterations, icp_distance=cfg.icp_distance,
            icp_angle=math.radians(cfg.icp_angle_deg), min_valid_fraction=cfg.min_valid_fraction,
            track_level=cfg.track_level)

    def _init(self, context, state):
        self._new_pipeline()
        state.get_mutable_discrete_state(self._pose).set_value(
            np.concatenate([self._X_WC0[:3, :4].ravel(), [0, 0, 0, math.nan]]))
        state.get_mutable_discrete_state(self._odometry).set_value(np.full(12, math.nan))
        state.get_mutable_abstract_state(self._log).set_value(History())

    def history(self, context) -> list[dict]:
        """One dict per frame processed (t, X_WC, accepted, reason, times_ms, valid_fraction),
        from ``context`` (this system's or the root's)."""
        context = own_context(self, context)
        return list(context.get_abstract_state(self._log).get_value())

    def _update(self, context, state):
        frame = self._frame_port.Eval(context)
        # the capture time of the last frame processed (NaN before one)
        if frame.depth is None or frame.t == context.get_discrete_state(self._pose).value()[15]:
            return
        guess, odo = None, None
        last_odo = context.get_discrete_state(self._odometry).value()
        if self._odometry_port.HasValue(context):
            odo = self._odometry_port.Eval(context).GetAsMatrix4()
            if np.all(np.isfinite(last_odo)):
                last = np.vstack([last_odo.reshape(3, 4), [0.0, 0.0, 0.0, 1.0]])
                guess = self.pipeline.X_WC @ (np.linalg.inv(last) @ odo)
        res = self.pipeline.process(frame.depth, guess)
        if res.accepted and odo is not None:
            state.get_mutable_discrete_state(self._odometry).set_value(odo[:3, :4].ravel())
        state.get_mutable_abstract_state(self._log).get_value().append(
            {"t": frame.t, "X_WC": res.X_WC, "accepted": res.accepted, "reason": res.reason,
             "times_ms": res.times_ms, "valid_fraction": res.valid_fraction})
        p = self.pipeline
        state.get_mutable_discrete_state(self._pose).set_value(np.concatenate(
            [res.X_WC[:3, :4].ravel(), [p.frames, p.rejected, float(res.accepted), frame.t]]))

    def _calc_pose(self, context, out):
        out.set_value(pose_from_vector(context.get_discrete_state(self._pose).value()[:12]))

    def _calc_status(self, context, out):
        out.SetFromVector(context.get_discrete_state(self._pose).value()[12:])

    def _calc_raycast_depth(self, context, out):
        from pydrake.systems.sensors import ImageDepth32F

        k = self.pipeline.intrinsics[self.pipeline.track_level]
        img = ImageDepth32F(k.width, k.height)
        pred = self.pipeline.prediction
        img.mutable_data[:, :, 0] = np.nan if pred is None else pred.depth
        out.set_value(img)

    def _calc_raycast_normals(self, context, out):
        pred = self.pipeline.prediction
        out.set_value(None if pred is None else pred.normals.copy())

    def _calc_heightmap(self, context, out):
        out.set_value(heightmap_of(self.pipeline.volume, self._cfg))


def heightmap_of(volume, cfg: ReconstructionConfig) -> HeightGrid:
    """The ground ahead for the footstep controller, from the TSDF volume."""
    x, y, z = volume.heightmap(cfg.heightmap_cell, cfg.min_fused_weight)
    return HeightGrid(x, y, z)


class FrameRecorder(LeafSystem):
    """Evaluation only: at each stereo frame, the true left camera pose, the rendered depth
    (ground truth, at half resolution), the stereo bad-pixel rate against it, and the grey
    stereo depth when ``keep_images`` (for the benchmark's replay). Publishes only; its
    recording (:meth:`frames`) is kept in each Context
    (:func:`vbdrake.values.declare_context_log`)."""

    def __init__(self, cfg: ReconstructionConfig, intr: st.Intrinsics, period: float,
                 offset: float, keep_images: bool = False, baseline: float | None = None):
        super().__init__()
        from pydrake.systems.sensors import ImageDepth32F

        self._baseline = CameraParameters().baseline if baseline is None else float(baseline)
        self._cfg = cfg
        self._intr = intr
        self._keep = keep_images
        self._X = self.DeclareAbstractInputPort("X_WC_true", Value(RigidTransform()))
        self._depth = self.DeclareAbstractInputPort("depth_true", Value(ImageDepth32F()))
        self._stereo = self.DeclareAbstractInputPort("stereo_frame", Value[object](StereoFrame()))
        self._log = declare_context_log(self, "frames", list)
        self.DeclarePeriodicPublishEvent(period, offset, self._record)

    def frames(self, context) -> list[dict]:
        """The recorded frames (t, X_WC, depth_true_half, bad_pixel_rate, stereo_density and,
        with ``keep_images``, the images), from ``context`` (this system's or the root's)."""
        return list(context_log(self, self._log, context))

    def _record(self, context):
        frame = self._stereo.Eval(context)
        log = context_log(self, self._log, context)
        if frame.depth is None or (len(log) and log[-1]["t"] == frame.t):
            return
        X = self._X.Eval(context).GetAsMatrix4()
        z = image_array(self._depth.Eval(context)).astype(np.float32)
        z[~np.isfinite(z) | (z <= 0)] = np.nan
        bad, density = st.bad_pixel_rate(frame.disparity, z, self._intr.fx, self._baseline,
                                         1.0, self._cfg.max_depth)
        rec = {"t": frame.t, "X_WC": X, "depth_true_half": z[::2, ::2].copy(),
               "bad_pixel_rate": bad, "stereo_density": density}
        if self._keep:
            rec["depth_stereo"] = frame.depth
            rec["left"] = frame.left
            rec["right"] = frame.right
            rec["depth_true"] = z
        log.append(rec)
