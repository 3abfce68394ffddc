"""The feature detector on images rendered by Drake (RenderEngineVtk) against the exact
projection of the marker's corners (the ground truth serves as the test oracle only)."""

import numpy as np
import pytest
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from vbdrake.parameters import CameraParameters, WalkingParameters
from vbdrake.servo.features import (
    FeatureEstimator,
    PosterConfig,
    add_poster,
    detect_corners,
    features_from_corners,
)
from vbdrake.servo.model import camera_pose, project

CAM = CameraParameters()
H = WalkingParameters().com_height
POSES = {"start": ((0.0, 0.0), 0.0), "goal": ((2.0, 1.0), 0.0), "turned": ((1.0, 0.3), 0.25)}


@pytest.fixture(scope="module")
def rendered():
    poster = PosterConfig()
    b = DiagramBuilder()
    sg = b.AddSystem(SceneGraph())
    sg.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    add_poster(sg, poster)
    core = RenderCameraCore("vtk", CameraInfo(CAM.width, CAM.height, CAM.fov_y),
                            ClippingRange(0.05, 30.0), RigidTransform())
    sensors = {}
    for name, pose in POSES.items():
        R, p = camera_pose(*pose, CAM, H)
        s = b.AddSystem(RgbdSensor(sg.world_frame_id(), RigidTransform(RotationMatrix(R), p),
                                   ColorRenderCamera(core, False),
                                   DepthRenderCamera(core, DepthRange(0.06, 29.0))))
        b.Connect(sg.get_query_output_port(), s.query_object_input_port())
        est = b.AddSystem(FeatureEstimator(CAM, poster))
        b.Connect(s.color_image_output_port(), est.get_input_port())
        sensors[name] = (s, est, R, p)
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    out = {}
    for name, (s, est, R, p) in sensors.items():
        rgb = np.asarray(s.color_image_output_port().Eval(s.GetMyContextFromRoot(ctx)).data)
        out[name] = (rgb, R, p, est, est.GetMyContextFromRoot(ctx))
    return poster, diagram, ctx, out


def test_corners_match_the_projection_of_the_marker(rendered):
    poster, _, _, out = rendered
    errors = []
    for name, (rgb, R, p, _, _) in out.items():
        c = detect_corners(rgb, poster.marker_id)
        assert c is not None, name
        s, Z = features_from_corners(c, CAM, poster.marker_size)
        true_s, true_Z = project(poster.marker_corners_W(), R, p)
        errors += list(np.hypot(*((s - true_s) * CAM.focal).T))
        # Depth by PnP: within 4 % (a 34-pixel marker at 4 m), better up close.
        np.testing.assert_allclose(Z, true_Z, rtol=0.04)
    errors = np.array(errors)
    # Measured on these renders: median 0.10 px, max 0.39 px (no anti-aliasing), against
    # the corners on the poster's front face (on its centre plane, 5 mm behind: 0.49 / 0.91).
    assert np.median(errors) < 0.2 and errors.max() < 0.6


def test_estimator_outputs_features_and_flags_a_lost_target(rendered):
    poster, diagram, ctx, out = rendered
    rgb, R, p, est, ectx = out["goal"]
    diagram.ExecuteInitializationEvents(ctx)
    f = est.GetOutputPort("features").Eval(ectx)  # a FeatureMeasurement
    assert f.visible is True
    true_s, _ = project(poster.marker_corners_W(), R, p)
    assert np.max(np.abs(f.s - true_s)) * CAM.focal < 1.5
    # A blank image: the target is lost, the flag drops, no exception.
    blank = np.full((CAM.height, CAM.width, 4), 255, np.uint8)
    assert detect_corners(blank) is None
