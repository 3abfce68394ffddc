"""A station per robot: the robot, its scene and its cameras as one Drake Diagram with exported
ports, the way RussTedrake/manipulation's ``MakeHardwareStation`` builds a HardwareStation.

:func:`MakeReducedStation`: the cart-table robot (:class:`~vbdrake.locomotion.systems.
CartTablePlant`) with, when it has cameras, a SceneGraph with the scene and a head frame that
follows the CoM and the trunk yaw, the cameras mounted on it.

:func:`MakeHumanoidStation`: the MultibodyPlant humanoid on its ground and scene, held by the
:class:`~vbdrake.control.systems.WholeBodyController`, with the CoM estimator, the foot-force
estimator, the measured sole poses and the pelvis push; its cameras on its head.

Both take the pattern generator's references as inputs and give the CoM state, the measured
ZMP/CoP and every camera's images and true pose as outputs, so a user's own diagram (the
generator, the perception chain, Meshcat) is wired around a station by port name::

    station = builder.AddNamedSystem("station", MakeHumanoidStation(params, scene=scene).diagram)
    builder.Connect(generator.GetOutputPort("com_reference"),
                    station.GetInputPort("com_reference"))

Inputs (exported):

- reduced: ``zmp_reference`` (2), ``trunk_yaw`` (3, the head's yaw; cameras only),
  ``applied_force`` (2, N on the CoM, world; optional);
- humanoid: ``com_reference`` (9), ``trunk_yaw`` (3), ``support_phase`` (a
  :class:`~vbdrake.locomotion.systems.SupportPhase`), ``swing_foot_reference`` (a
  :class:`~vbdrake.locomotion.systems.SwingFootReference`), ``foot_tilts`` (4),
  ``applied_force`` (2, N on the pelvis, world; optional).

Outputs (exported): ``com_state`` (9: the cart-table's state; the humanoid's estimated CoM),
``zmp`` (2: the ZMP applied; the humanoid's measured CoP), ``query_object`` (with a
SceneGraph, for Meshcat), each camera's ``<name>_rgb``, ``<name>_depth`` (32F) and
``X_WC_<name>`` (a ``RigidTransform``, the true pose). The humanoid adds ``state``,
``contact_results``, ``sole_poses`` (13), ``foot_normal_forces`` (2), ``other_contact`` (1)
and ``actuation``.

Cameras are :class:`CameraMount` records: the reduced robot's ride its head frame at a pose
X_HC, the humanoid's a frame of the plant. (Drake's ``ApplyCameraConfig`` mounts cameras on
plant frames and opens LCM publishers; the reduced robot has no plant, and the stations do
not publish, so they add RgbdSensors directly.)
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from vbdrake.parameters import WalkingParameters

RENDERER = "vtk"


@dc.dataclass
class CameraMount:
    """One camera of a station: its name (the ports ``<name>_rgb``, ``<name>_depth``,
    ``X_WC_<name>``), its ``CameraInfo``, and where it sits: ``X_HC`` (4x4) on the reduced
    robot's head frame, mounted at ``head_mount`` (3, trunk frame, from the CoM), or ``frame``
    (a frame name of the humanoid's plant)."""

    name: str
    camera_info: object  # pydrake.systems.sensors.CameraInfo
    X_HC: np.ndarray | None = None
    frame: str | None = None
    head_mount: np.ndarray | None = None


@dc.dataclass
class Station:
    """A station's diagram and what its builder knows that a user may need: the plant (the
    humanoid's MultibodyPlant, or the CartTablePlant) and the SceneGraph (or None), both inside
    the diagram; the systems inside by name; the cameras."""

    diagram: object
    plant: object
    scene_graph: object | None
    systems: dict
    cameras: tuple = ()
    q0: np.ndarray | None = None  # the humanoid's initial (and nominal) configuration
    com0: np.ndarray | None = None  # its CoM there

    def subsystem_context(self, name: str, root_context, station_system):
        """The context of the station's subsystem ``name`` from a root context of the
        diagram the station was added to as ``station_system``."""
        return self.systems[name].GetMyContextFromRoot(
            station_system.GetMyContextFromRoot(root_context) if station_system is not None
            else root_context)


def _export_cameras(builder, sensors: dict, poses: dict) -> None:
    for name, sensor in sensors.items():
        builder.ExportOutput(sensor.color_image_output_port(), f"{name}_rgb")
        builder.ExportOutput(sensor.depth_image_32F_output_port(), f"{name}_depth")
        builder.ExportOutput(poses[name], f"X_WC_{name}")


def _render_cameras(camera_info):
    from pydrake.geometry import (
        ClippingRange,
        ColorRenderCamera,
        DepthRange,
        DepthRenderCamera,
        RenderCameraCore,
    )
    from pydrake.math import RigidTransform

    core = RenderCameraCore(RENDERER, camera_info, ClippingRange(0.05, 30.0), RigidTransform())
    return ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(0.06, 29.0))


def MakeReducedStation(params: WalkingParameters | None = None, *, time_step: float = 0.005,
                       initial_com_xy=(0.0, 0.0), cameras=(), head_mount=None,
                       add_scene=None, occluder=None, name: str = "reduced_station") -> Station:
    """The cart-table robot as a station.

    ``cameras`` (CameraMount with ``X_HC``) ride a head frame at ``head_mount`` (3, in the
    trunk frame, above the CoM; :func:`vbdrake.head.head_pose`). With cameras, a
    SceneGraph holds the scene: ``add_scene(scene_graph)`` registers its geometry (floor,
    boxes, posters); ``occluder(scene_graph)`` may give a moving panel (a geometry source
    with a ``geometry_pose`` output, or None)."""
    params = params if params is not None else WalkingParameters()
    from vbdrake.locomotion.systems import CartTablePlant

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("cart_table", CartTablePlant(params, time_step, initial_com_xy))
    builder.ExportInput(plant.get_zmp_input_port(), "zmp_reference")
    builder.ExportInput(plant.get_external_force_input_port(), "applied_force")
    builder.ExportOutput(plant.GetOutputPort("com_state"), "com_state")
    builder.ExportOutput(plant.GetOutputPort("zmp"), "zmp")
    systems = {"cart_table": plant}
    scene_graph = None
    cameras = tuple(cameras)
    if cameras or add_scene is not None:
        from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams, SceneGraph
        from pydrake.systems.sensors import RgbdSensor

        from vbdrake.head import HeadFrame

        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
        if add_scene is not None:
            add_scene(scene_graph)
        if occluder is not None:
            occ = occluder(scene_graph)
            if occ is not None:
                builder.AddNamedSystem("occluder", occ)
                builder.Connect(occ.get_output_port(), scene_graph.get_source_pose_port(occ.source_id))
                systems["occluder"] = occ
        if cameras:
            head = builder.AddNamedSystem("head", HeadFrame(
                scene_graph, head_mount, {c.name: c.X_HC for c in cameras}, name="head"))
            builder.Connect(head.GetOutputPort("geometry_pose"),
                            scene_graph.get_source_pose_port(head.source_id))
            builder.Connect(plant.GetOutputPort("com_state"), head.GetInputPort("com_state"))
            builder.ExportInput(head.GetInputPort("trunk_yaw"), "trunk_yaw")
            systems["head"] = head
            sensors = {}
            for c in cameras:
                color, depth = _render_cameras(c.camera_info)
                sensors[c.name] = builder.AddNamedSystem(c.name, RgbdSensor(
                    head.frame_id, head.X_HC(c.name), color, depth))
                builder.Connect(scene_graph.get_query_output_port(),
                                sensors[c.name].query_object_input_port())
            systems.update(sensors)
            _export_cameras(builder, sensors,
                            {c.name: head.GetOutputPort(f"X_WC_{c.name}") for c in cameras})
        builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    diagram = builder.Build()
    diagram.set_name(name)
    return Station(diagram, plant, scene_graph, systems, cameras)


def MakeHumanoidStation(params: WalkingParameters | None = None, *, plant_time_step: float = 0.001,
                        controller_period: float = 0.001, initial_com_xy=(0.0, 0.0),
                        initial_yaw: float = 0.0, posture=None, cameras=(), add_scene=None,
                        name: str = "humanoid_station") -> Station:
    """The MultibodyPlant humanoid (:mod:`vbdrake.control.humanoid_model`) as a station.

    ``add_scene(plant, scene_graph)`` registers the ground and the scene (default: flat ground,
    :func:`~vbdrake.control.humanoid_model.add_ground`) before the plant is finalized; the
    whole-body controller's nominal posture is the standing pose at ``initial_com_xy``,
    ``initial_yaw`` with ``posture`` (joint name -> angle). ``cameras`` (CameraMount with
    ``frame``) are RgbdSensors on the plant's frames, with a renderer added to the
    SceneGraph."""
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

    from vbdrake.control import humanoid_model as hm
    from vbdrake.control.experiment import PelvisPush, SolePoses
    from vbdrake.control.systems import (
        CenterOfMassEstimator,
        FootForceEstimator,
        WholeBodyController,
    )

    params = params if params is not None else WalkingParameters()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=plant_time_step, discrete_contact_approximation="lagged"), builder)
    hm.add_humanoid(plant)
    if add_scene is not None:
        add_scene(plant, scene_graph)
    else:
        hm.add_ground(plant)
    plant.Finalize()
    plant.set_name("plant")
    ctx0 = plant.CreateDefaultContext()
    hm.set_standing_pose(plant, ctx0, *initial_com_xy, initial_yaw, posture=posture)
    q0 = plant.GetPositions(ctx0)

    wbc = builder.AddNamedSystem("whole_body_controller", WholeBodyController(
        plant, params.foot, control_period=controller_period, nominal_q=q0))
    com_est = builder.AddNamedSystem("com_estimator", CenterOfMassEstimator(plant))
    ffe = builder.AddNamedSystem("foot_forces", FootForceEstimator(plant))
    soles = builder.AddNamedSystem("sole_poses", SolePoses(plant))
    push = builder.AddNamedSystem("push", PelvisPush(plant))
    state = plant.get_state_output_port()
    builder.Connect(state, com_est.get_input_port())
    builder.Connect(state, soles.get_input_port())
    builder.Connect(state, wbc.GetInputPort("estimated_state"))
    builder.Connect(plant.get_contact_results_output_port(), ffe.get_input_port())
    builder.Connect(ffe.GetOutputPort("foot_normal_forces"), wbc.GetInputPort("foot_normal_forces"))
    builder.Connect(wbc.GetOutputPort("actuation"), plant.get_actuation_input_port())
    builder.Connect(push.GetOutputPort("spatial_forces"),
                    plant.get_applied_spatial_force_input_port())
    for port in ("com_reference", "trunk_yaw", "support_phase", "swing_foot_reference",
                 "foot_tilts"):
        builder.ExportInput(wbc.GetInputPort(port), port)
    builder.ExportInput(push.GetInputPort("force"), "applied_force")
    builder.ExportOutput(com_est.get_output_port(), "com_state")
    builder.ExportOutput(ffe.GetOutputPort("cop"), "zmp")
    builder.ExportOutput(state, "state")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(soles.get_output_port(), "sole_poses")
    builder.ExportOutput(ffe.GetOutputPort("foot_normal_forces"), "foot_normal_forces")
    builder.ExportOutput(ffe.GetOutputPort("other_contact"), "other_contact")
    builder.ExportOutput(wbc.GetOutputPort("actuation"), "actuation")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    systems = {"plant": plant, "scene_graph": scene_graph, "wbc": wbc, "com_estimator": com_est,
               "foot_forces": ffe, "sole_poses": soles, "push": push}
    cameras = tuple(cameras)
    if cameras:
        from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams
        from pydrake.systems.sensors import RgbdSensor

        from vbdrake.terrain.systems import CameraPoses

        if not scene_graph.HasRenderer(RENDERER):
            scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
        sensors, poses = {}, {}
        for c in cameras:
            frame = plant.GetFrameByName(c.frame)
            parent = plant.GetBodyFrameIdOrThrow(frame.body().index())
            color, depth = _render_cameras(c.camera_info)
            sensors[c.name] = builder.AddNamedSystem(c.name, RgbdSensor(
                parent, frame.GetFixedPoseInBodyFrame(), color, depth))
            builder.Connect(scene_graph.get_query_output_port(),
                            sensors[c.name].query_object_input_port())
            pose = builder.AddNamedSystem(f"X_WC_{c.name}", CameraPoses(plant, c.frame))
            builder.Connect(state, pose.get_input_port())
            poses[c.name] = pose.get_output_port()
            systems[f"X_WC_{c.name}"] = pose
        systems.update(sensors)
        _export_cameras(builder, sensors, poses)
    diagram = builder.Build()
    diagram.set_name(name)
    return Station(diagram, plant, scene_graph, systems, cameras, q0,
                   plant.CalcCenterOfMassPositionInWorld(ctx0))
