"""The reduced robot's head: one frame H that follows the cart-table CoM, yawed with the
trunk, with the cameras mounted on it. One place for the head's pose, used by the visual
servo's camera (:func:`vbdrake.servo.model.camera_pose`) and the stereo head of the
reconstruction (:func:`vbdrake.perception.stereo.X_WH_from_com`). The humanoid's cameras ride its
head body instead (:func:`add_body_cameras`).

    X_WH = (Rz(yaw), c + Rz(yaw) m)

with c the CoM position, yaw the trunk's and m the mount offset in the trunk frame.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import FramePoseVector, GeometryFrame
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from vbdrake.geometry import rot_z


def rigid(X: np.ndarray) -> RigidTransform:
    """A 4x4 pose as a RigidTransform."""
    return RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3])


def head_pose(com_xyz, yaw: float, mount) -> np.ndarray:
    """X_WH (4x4) for the CoM at ``com_xyz``, the trunk yaw and the mount offset (3,) in the
    trunk frame."""
    X = np.eye(4)
    X[:3, :3] = rot_z(yaw)
    X[:3, 3] = np.asarray(com_xyz, float)[:3] + X[:3, :3] @ np.asarray(mount, float)
    return X


class HeadFrame(LeafSystem):
    """A SceneGraph geometry source with one frame, the head H, at :func:`head_pose` of the
    CoM and trunk yaw.

    .. pydrake_system::

        name: HeadFrame
        input_ports: [com_state, trunk_yaw]
        output_ports: [geometry_pose, X_WC_<camera>...]

    ``com_state`` is the cart-table plant's (position, velocity, acceleration; 9),
    ``trunk_yaw`` the generator's (yaw, rate, acceleration; 3). ``cameras`` maps a name to the
    camera's pose in H (4x4); each gets an output ``X_WC_<name>``, its true pose in the world
    (a ``RigidTransform``: ground truth for the metrics, never the controller's input).
    """

    def __init__(self, scene_graph, mount, cameras: dict | None = None, name: str = "head"):
        super().__init__()
        self.mount = np.asarray(mount, float).reshape(3)
        self.cameras = {k: np.asarray(v, float) for k, v in (cameras or {}).items()}
        self.source_id = scene_graph.RegisterSource(name)
        self.frame_id = scene_graph.RegisterFrame(self.source_id, GeometryFrame(name))
        self._com = self.DeclareVectorInputPort("com_state", 9)
        self._yaw = self.DeclareVectorInputPort("trunk_yaw", 3)
        self.DeclareAbstractOutputPort("geometry_pose", lambda: Value(FramePoseVector()),
                                       self._calc_pose)
        for cam in self.cameras:
            self.DeclareAbstractOutputPort(
                f"X_WC_{cam}", lambda: Value(RigidTransform()),
                lambda context, out, cam=cam: out.set_value(self.X_WC(context, cam)))

    def X_WH(self, context) -> np.ndarray:
        c = self._com.Eval(context)
        return head_pose(c[:3], float(self._yaw.Eval(context)[0]), self.mount)

    def X_WC(self, context, camera: str) -> RigidTransform:
        """A camera's pose in the world: X_WH X_HC (the ``X_WC_<camera>`` output)."""
        return rigid(self.X_WH(context) @ self.cameras[camera])

    def X_HC(self, camera: str) -> RigidTransform:
        """A camera's pose in H, for the RgbdSensor mounted on ``frame_id``."""
        return rigid(self.cameras[camera])

    def _calc_pose(self, context, out):
        poses = FramePoseVector()
        poses.set_value(self.frame_id, rigid(self.X_WH(context)))
        out.set_value(poses)


def add_body_cameras(builder, plant, scene_graph, camera_info, frames: dict) -> dict:
    """RgbdSensors (colour and depth, RenderEngineVtk) on a MultibodyPlant's fixed frames:
    ``frames`` maps a system name to a frame name (the humanoid's head cameras,
    :mod:`vbdrake.control.humanoid_model`), each sensor on that frame's body at the frame's
    fixed pose. Returns {name: sensor}."""
    from pydrake.geometry import (
        ClippingRange,
        ColorRenderCamera,
        DepthRange,
        DepthRenderCamera,
        RenderCameraCore,
    )
    from pydrake.systems.sensors import RgbdSensor

    core = RenderCameraCore("vtk", camera_info, ClippingRange(0.05, 30.0), RigidTransform())
    color, depth = ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(0.06, 29.0))
    sensors = {}
    for name, frame_name in frames.items():
        frame = plant.GetFrameByName(frame_name)
        parent = plant.GetBodyFrameIdOrThrow(frame.body().index())
        s = builder.AddNamedSystem(name, RgbdSensor(parent, frame.GetFixedPoseInBodyFrame(),
                                                    color, depth))
        builder.Connect(scene_graph.get_query_output_port(), s.query_object_input_port())
        sensors[name] = s
    return sensors
