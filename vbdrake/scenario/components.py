"""The components of the robot and of the velocity task, and the registry of every component
(:func:`registry`: schema type -> component class; the chapters' live with their chapters)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from vbdrake.scenario.build import Component, command_schedule


def registry() -> dict:
    """Schema type -> its component class."""
    from vbdrake.drive import DriveTask
    from vbdrake.mission.task import MissionTask
    from vbdrake.perception.task import FootholdConstraint, StereoPerception
    from vbdrake.planning.task import PlannerTask
    from vbdrake.scenario import schema as s
    from vbdrake.servo.task import MarkerPerception, ServoTask

    return {s.Reduced: ReducedRobot, s.Humanoid: HumanoidRobot, s.Velocity: VelocityTask,
            s.Planner: PlannerTask, s.Servo: ServoTask, s.Drive: DriveTask, s.Mission: MissionTask,
            s.MarkerFeatures: MarkerPerception, s.StereoTsdf: StereoPerception,
            s.Footholds: FootholdConstraint}


class ReducedRobot(Component):
    """The cart-table robot's station (:func:`vbdrake.stations.MakeReducedStation`): with
    cameras, a SceneGraph with the scene's floor, boxes, posters and occluder, the cameras on
    the head frame (the one camera model's mount, :class:`~vbdrake.parameters.
    CameraParameters`)."""

    def make_station(self, asm, cameras):
        from vbdrake.stations import MakeReducedStation

        sc = self.scenario
        scene = sc.scene
        add_scene = occluder = head_mount = None
        if cameras or scene.terrain != "flat" or scene.posters:
            def add_scene(sg):  # noqa: F811
                from vbdrake.servo.features import add_poster
                from vbdrake.perception.scenes import add_scene as add_floor

                if scene.terrain != "flat":
                    add_floor(sg, scene)
                for i, poster in enumerate(scene.posters):
                    add_poster(sg, poster, source_name="poster" if i == 0 else f"poster_{i}")
        if scene.occlusions:
            if not scene.posters:
                raise ValueError("scene.occlusions hide the first poster: the scene has none")

            def occluder(sg):  # noqa: F811
                from vbdrake.servo.systems import Occluder

                return Occluder(sg, scene.occlusions, scene.posters[0].center, sc.initial_com)
        if cameras:
            head_mount = cameras[0].head_mount
            if any(not np.array_equal(c.head_mount, head_mount) for c in cameras):
                raise ValueError("the reduced robot's cameras must share one head mount")
        return MakeReducedStation(sc.walking, time_step=sc.control_period,
                                  initial_com_xy=sc.initial_com, cameras=cameras,
                                  head_mount=head_mount, add_scene=add_scene, occluder=occluder)

    def connect(self, asm):
        from vbdrake.scenario.build import push_schedule, zoh_source

        b, gen, st = asm.builder, asm.generator, asm.station_system
        pt, pf = push_schedule(self.scenario)
        asm.push = b.AddNamedSystem("push", zoh_source(pt, pf))
        b.Connect(st.GetOutputPort("com_state"), gen.get_com_state_input_port())
        b.Connect(gen.GetOutputPort("zmp_reference"), st.GetInputPort("zmp_reference"))
        b.Connect(asm.push.get_output_port(), st.GetInputPort("applied_force"))
        if asm.station.cameras:
            b.Connect(gen.GetOutputPort("trunk_yaw"), st.GetInputPort("trunk_yaw"))

    def add_loggers(self, asm):
        from vbdrake.scenario.build import standard_loggers

        asm.loggers.update(standard_loggers(
            asm.builder, self.scenario.control_period, asm.port("com_state"), asm.port("zmp"),
            asm.generator, asm.reference_port(), asm.push.get_output_port()))

    def add_meshcat(self, asm):
        from pydrake.systems.primitives import Demultiplexer

        from vbdrake.viz.meshcat_walking import WalkingMeshcatVisualizer

        b, gen, st = asm.builder, asm.generator, asm.station_system
        viz = b.AddNamedSystem("walking_visualizer",
                               WalkingMeshcatVisualizer(asm.meshcat, self.scenario.walking.foot))
        demux = b.AddSystem(Demultiplexer([3, 3, 3]))  # the plant's CoM position
        b.Connect(st.GetOutputPort("com_state"), demux.get_input_port())
        b.Connect(demux.get_output_port(0), viz.GetInputPort("com_position"))
        b.Connect(st.GetOutputPort("zmp"), viz.GetInputPort("zmp"))
        b.Connect(gen.GetOutputPort("left_foot_pose"), viz.GetInputPort("left_foot_pose"))
        b.Connect(gen.GetOutputPort("right_foot_pose"), viz.GetInputPort("right_foot_pose"))
        if asm.station.scene_graph is not None:
            from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

            MeshcatVisualizer.AddToBuilder(b, st.GetOutputPort("query_object"), asm.meshcat,
                                           MeshcatVisualizerParams(role=Role.kIllustration,
                                                                   prefix="scene"))

    def initialize(self, asm, root_context):
        pass


class HumanoidRobot(Component):
    """The humanoid's station (:func:`vbdrake.stations.MakeHumanoidStation`) on its ground and
    scene (the boxes and stairs as collision geometry, textured for the cameras; the posters),
    its loop, loggers, measured footsteps and metrics (:mod:`vbdrake.control.experiment`)."""

    def posture(self) -> dict:
        """The nominal posture with the robot's neck tilt (held by the controller)."""
        from vbdrake.control import humanoid_model as hm

        q = hm.nominal_posture()
        q["neck_tilt"] = math.radians(self.config.neck_tilt_deg)
        return q

    def make_station(self, asm, cameras):
        from vbdrake.control import humanoid_model as hm
        from vbdrake.stations import MakeHumanoidStation

        sc, cfg = self.scenario, self.config
        if not (-30.0 <= cfg.neck_tilt_deg <= 45.0):
            raise ValueError(f"robot.neck_tilt_deg must be within the neck's limits [-30, 45] "
                             f"deg, got {cfg.neck_tilt_deg}")
        boxes = asm.systems.setdefault("boxes", [])

        def add_scene(plant, sg):
            from vbdrake.servo.features import add_poster

            if sc.scene.terrain == "flat":
                hm.add_ground(plant)
            else:
                from vbdrake.terrain.experiment import add_terrain

                boxes.extend(add_terrain(plant, sg, sc.scene))
            for i, poster in enumerate(sc.scene.posters):
                add_poster(sg, poster, source_name="poster" if i == 0 else f"poster_{i}")
            for c in asm.components[1:]:  # a component's own geometry (the mission's landmark)
                c.add_geometry(plant, sg)

        station = MakeHumanoidStation(
            sc.walking, plant_time_step=cfg.plant_time_step,
            controller_period=cfg.controller_period, initial_com_xy=sc.initial_com,
            initial_yaw=sc.initial_yaw, posture=self.posture(), cameras=cameras,
            add_scene=add_scene)
        asm.systems.update({"plant": station.plant, "wbc": station.systems["wbc"],
                            "q0": station.q0, "com0": station.com0,
                            "scene_graph": station.scene_graph, "station": station})
        return station

    def connect(self, asm):
        from vbdrake.scenario.build import push_schedule, zoh_source

        b, gen, st = asm.builder, asm.generator, asm.station_system
        pt, pf = push_schedule(self.scenario)
        asm.push = b.AddNamedSystem("push", zoh_source(pt, pf))
        b.Connect(st.GetOutputPort("com_state"), gen.get_com_state_input_port())
        for name in ("com_reference", "trunk_yaw", "support_phase", "swing_foot_reference",
                     "foot_tilts"):
            b.Connect(gen.GetOutputPort(name), st.GetInputPort(name))
        b.Connect(asm.push.get_output_port(), st.GetInputPort("applied_force"))
        if self.scenario.scene.terrain != "flat":  # a swing foot hitting the terrain
            from vbdrake.terrain.systems import ToeStubMonitor

            stubs = b.AddNamedSystem("toe_stubs", ToeStubMonitor(asm.station.plant,
                                                                 asm.station.scene_graph))
            b.Connect(st.GetOutputPort("contact_results"), stubs.get_input_port())
            asm.systems["stubs"] = stubs

    def add_loggers(self, asm):
        from vbdrake.scenario.build import standard_loggers

        out = asm.port
        asm.loggers.update(standard_loggers(
            asm.builder, self.scenario.control_period, out("com_state"), out("zmp"),
            asm.generator, asm.reference_port(), asm.push.get_output_port(),
            soles=out("sole_poses"), fn=out("foot_normal_forces"), u=out("actuation"),
            other=out("other_contact")))

    def add_meshcat(self, asm):
        from vbdrake.control.experiment import add_humanoid_meshcat

        add_humanoid_meshcat(asm.builder, asm.station_system, asm.meshcat)

    def initialize(self, asm, root_context):
        from vbdrake.control import humanoid_model as hm

        plant = asm.station.plant
        sc = self.scenario
        hm.set_standing_pose(plant, plant.GetMyContextFromRoot(root_context), *sc.initial_com,
                             sc.initial_yaw, posture=self.posture())
        asm.systems["wall0"] = time.perf_counter()  # for the time budget

    def columns(self, asm, context):
        from vbdrake.control.experiment import humanoid_columns

        return humanoid_columns(asm.loggers, context)

    def metrics(self, asm, table, context):
        if self.scenario.scene.terrain != "flat":  # landings, toe stubs, perception, time
            from vbdrake.terrain.experiment import rough_metrics

            return rough_metrics(self.scenario, table, context, asm)
        from vbdrake.control.experiment import humanoid_metrics

        return humanoid_metrics(self.scenario, table, context, asm)

    def outputs(self, asm, out, table, context):
        if self.scenario.scene.terrain != "flat":  # with landings.csv, rough_walk.png
            from vbdrake.terrain.experiment import write_outputs

            write_outputs(Path(out), self.scenario, table, context, asm, asm.meshcat)
            return
        from vbdrake.control.experiment import write_measured_footsteps

        write_measured_footsteps(out, table)


class VelocityTask(Component):
    """Track the reference velocity (eq. 3.14): the velocity piece in the generator, and on its
    ``reference_velocity`` input the system :meth:`reference_source` makes (here the commands,
    piecewise constant; :class:`vbdrake.drive.DriveTask`: Meshcat sliders)."""

    drives_reference = True

    def pieces(self, asm):
        from vbdrake.locomotion.pieces import VelocityPiece

        return [VelocityPiece()]

    def reference_source(self, asm):
        """The system whose one output port is the reference velocity (vx, vy, yaw rate)."""
        from vbdrake.scenario.build import zoh_source

        sched = command_schedule(self.config)
        return zoh_source([t for t, _ in sched], [v for _, v in sched])

    def add(self, asm):
        asm.reference = asm.builder.AddNamedSystem("reference_velocity",
                                                   self.reference_source(asm))
        asm.builder.Connect(asm.reference.get_output_port(),
                            asm.generator.get_reference_velocity_input_port())
