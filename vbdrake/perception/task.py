"""The stereo reconstruction's components (thesis ch. 6): ``perception: [!StereoTsdf {...}]`` and
the footholds of its height map, ``constraints: [!Footholds {...}]``.

:class:`StereoPerception` mounts the stereo pair (on the reduced robot's head frame; on the
humanoid's camera frames), computes disparity and depth (:class:`~vbdrake.perception.systems.
StereoDepth`) and fuses it into a TSDF (:class:`~vbdrake.perception.systems.TsdfEstimator`;
on the humanoid its ICP starts from the robot's kinematic odometry of the left camera). Its
``heightmap`` is the footholds' map. With ``evaluate`` it records the true frames
(:class:`~vbdrake.perception.systems.FrameRecorder`) and the run measures the reconstruction
against the scene (:func:`vbdrake.perception.experiment.evaluate`: surface error,
completeness, ATE; ``surface.ply``, ``heightmap.npz``, the plots).

:class:`FootholdConstraint` gives the generator the :class:`~vbdrake.terrain.systems.
FootholdPiece` on that height map.
"""

from __future__ import annotations

import math
from pathlib import Path

from vbdrake.scenario.build import Component


class StereoPerception(Component):
    """``bounds`` ((lower, upper) corners in world): the TSDF's box (default, on the humanoid:
    :func:`~vbdrake.terrain.experiment.map_bounds`, a walk along +x); ``base_offset`` (s):
    the frames' time within their period (default 0, a mission puts them just before its
    planner's update)."""

    def __init__(self, config, scenario, bounds=None, base_offset: float = 0.0):
        super().__init__(config, scenario)
        self.bounds = bounds
        self.base_offset = float(base_offset)

    @property
    def camera(self):
        """The robot's camera model (:class:`~vbdrake.parameters.CameraParameters`)."""
        return self.scenario.robot.camera

    def intrinsics(self):
        from vbdrake.perception import stereo as st

        return st.intrinsics_of(self.camera)

    def cameras(self, asm):
        from vbdrake.perception import stereo as st
        from vbdrake.stations import CameraMount

        info = self.intrinsics().camera_info()
        if asm.humanoid:
            from vbdrake.control import humanoid_model as hm

            return [CameraMount("left_camera", info, frame=hm.LEFT_CAMERA),
                    CameraMount("right_camera", info, frame=hm.RIGHT_CAMERA)]
        mount = st.head_mount(self.camera)
        return [CameraMount(f"{side}_camera", info, X_HC=st.X_HC(self.camera, side),
                            head_mount=mount)
                for side in ("left", "right")]

    def timing(self, asm) -> tuple[float, float]:
        """(offset of the stereo frames, offset of their fusion) within a step: the images,
        the ground truth and the fusion all see one robot state."""
        b = self.base_offset
        if asm.humanoid:  # between two plant steps
            offset = 0.4 * self.scenario.robot.plant_time_step
            return b + offset, b + 1.5 * offset
        dt = self.scenario.control_period  # the cart-table's step
        return b + 0.4 * dt, b + 0.6 * dt

    def add(self, asm):
        from vbdrake.perception.systems import FrameRecorder, StereoDepth, TsdfEstimator

        cfg, sc, b = self.config, self.scenario, asm.builder
        intr = self.intrinsics()
        period = cfg.camera_period
        offset, fusion = self.timing(asm)
        stereo = b.AddNamedSystem("stereo_depth", StereoDepth(
            cfg, intr, period, offset, seed=sc.seed, baseline=self.camera.baseline))
        b.Connect(asm.port("left_camera_rgb"), stereo.GetInputPort("left_image"))
        b.Connect(asm.port("right_camera_rgb"), stereo.GetInputPort("right_image"))
        if asm.humanoid:
            from vbdrake.control import humanoid_model as hm
            from vbdrake.terrain.experiment import map_bounds

            plant = asm.station.plant
            ctx0 = plant.CreateDefaultContext()
            plant.SetPositions(ctx0, asm.station.q0)
            X_WC0 = plant.GetFrameByName(hm.LEFT_CAMERA).CalcPoseInWorld(ctx0).GetAsMatrix4()
            bounds = map_bounds(sc, cfg) if self.bounds is None else self.bounds
        else:
            from vbdrake.perception.experiment import initial_camera_pose, volume_bounds

            X_WC0, bounds = initial_camera_pose(sc), volume_bounds(sc)
        est = b.AddNamedSystem("tsdf_estimator", TsdfEstimator(cfg, intr, bounds, X_WC0, period,
                                                               fusion))
        b.Connect(stereo.GetOutputPort("frame"), est.GetInputPort("stereo_frame"))
        if asm.humanoid:  # the robot's kinematic odometry of its left camera: the ICP prior
            b.Connect(asm.port("X_WC_left_camera"), est.GetInputPort("X_WC_odometry"))
            asm.log("camera_true", asm.port("X_WC_left_camera"), period)  # its ATE's truth
        asm.systems.update({"stereo": stereo, "tsdf_estimator": est,
                            "left_camera": asm.station.systems["left_camera"],
                            "right_camera": asm.station.systems["right_camera"]})
        asm.systems["heightmap"] = est.GetOutputPort("heightmap")
        if cfg.evaluate:
            rec = b.AddNamedSystem("frame_recorder", FrameRecorder(
                cfg, intr, period, fusion, keep_images=cfg.record_frames,
                baseline=self.camera.baseline))
            b.Connect(asm.port("X_WC_left_camera"), rec.GetInputPort("X_WC_true"))
            b.Connect(asm.port("left_camera_depth"), rec.GetInputPort("depth_true"))
            b.Connect(stereo.GetOutputPort("frame"), rec.GetInputPort("stereo_frame"))
            asm.systems["recorder"] = rec

    def metrics(self, asm, table, context):
        if not self.config.evaluate:
            return {}  # the humanoid's terrain metrics include perception's
        from vbdrake.perception.experiment import evaluate

        self._evaluation = evaluate(self.scenario, asm, context)
        return self._evaluation["metrics"]

    def outputs(self, asm, out, table, context):
        if not self.config.evaluate:
            return
        from vbdrake.perception.experiment import evaluate, write_outputs

        ev = getattr(self, "_evaluation", None) or evaluate(self.scenario, asm, context)
        write_outputs(Path(out), self.scenario, asm, ev, asm.meshcat, context)


class FootholdConstraint(Component):
    def pieces(self, asm):
        from vbdrake.scenario.schema import StereoTsdf

        if self.scenario.find(StereoTsdf) is None:
            raise ValueError(f"scenario {self.scenario.name!r}: the !Footholds constraint needs "
                             f"a height map: add !StereoTsdf perception")
        return [self.piece()]

    def piece(self):
        """The FootholdPiece (its map: the ``heightmap`` that :meth:`add` connects)."""
        from vbdrake.terrain.experiment import start_polygon
        from vbdrake.terrain.systems import FootholdPiece

        cfg = self.config
        return FootholdPiece(self.scenario.walking, cfg,
                             known_ground=[(start_polygon(self.scenario, cfg.known_start), 0.0)],
                             height_bias=cfg.map_height_bias)

    def add(self, asm):
        asm.builder.Connect(asm.systems["heightmap"], asm.generator.GetInputPort("height_map"))
