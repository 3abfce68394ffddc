"""The reduced robot's head frame: one pose formula for the servo's camera and the stereo
head, against their closed forms."""

import math

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vbdrake.head import HeadFrame, head_pose
from vbdrake.parameters import CameraParameters
from vbdrake.perception import stereo as st
from vbdrake.scenarios import load_scenario
from vbdrake.servo.model import camera_pose, mount_offset


def test_head_pose_is_the_mount_turned_with_the_trunk():
    X = head_pose([1.0, 2.0, 0.8], math.pi / 2, [0.1, 0.02, 0.5])
    np.testing.assert_allclose(X[:3, 3], [1.0 - 0.02, 2.0 + 0.1, 1.3], atol=1e-12)
    np.testing.assert_allclose(X[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_servo_camera_and_stereo_head_follow_the_same_formula():
    cam = CameraParameters()
    h = 0.814
    rng = np.random.default_rng(0)
    for x, y, yaw in rng.normal(size=(5, 3)):
        c, s = math.cos(yaw), math.sin(yaw)
        R, p = camera_pose((x, y), yaw, cam, h)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        np.testing.assert_allclose(R, Rz @ cam.R_MC(), atol=1e-12)
        np.testing.assert_allclose(p, [x, y, h] + Rz @ mount_offset(cam), atol=1e-12)
        # the stereo head rides the same mount: one camera model
        X = st.X_WH_from_com([x, y, h], yaw, cam)
        np.testing.assert_allclose(X[:3, 3], [x, y, h] + Rz @ mount_offset(cam), atol=1e-12)


def test_head_frame_outputs_its_pose_and_the_cameras_poses():
    X_HC = np.eye(4)
    X_HC[:3, 3] = [0.0, 0.07, 0.0]
    b = DiagramBuilder()
    sg = b.AddSystem(SceneGraph())
    head = b.AddSystem(HeadFrame(sg, [0.05, 0.0, 0.6], {"left": X_HC}))
    b.Connect(head.GetOutputPort("geometry_pose"), sg.get_source_pose_port(head.source_id))
    com = b.AddSystem(ConstantVectorSource([0.3, -0.2, 0.814, 0, 0, 0, 0, 0, 0]))
    yaw = b.AddSystem(ConstantVectorSource([0.4, 0.0, 0.0]))
    b.Connect(com.get_output_port(), head.GetInputPort("com_state"))
    b.Connect(yaw.get_output_port(), head.GetInputPort("trunk_yaw"))
    d = b.Build()
    ctx = head.GetMyContextFromRoot(d.CreateDefaultContext())
    X = head_pose([0.3, -0.2, 0.814], 0.4, [0.05, 0.0, 0.6])
    pose = head.GetOutputPort("geometry_pose").Eval(ctx).value(head.frame_id)
    np.testing.assert_allclose(pose.GetAsMatrix4(), X, atol=1e-12)
    np.testing.assert_allclose(head.GetOutputPort("X_WC_left").Eval(ctx).GetAsMatrix4(),
                               X @ X_HC, atol=1e-12)
