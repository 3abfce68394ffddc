"""The mission task (``tasks: [!Mission {...}]``, issue 15): the whole thesis in one loop on the
humanoid, from rendered pixels.

One component composes the chapters' systems around one
:class:`~vbdrake.locomotion.systems.WalkingPatternGenerator`:

- **perception**: the head's stereo pair (:class:`~vbdrake.perception.task.StereoPerception`:
  StereoDepth -> TsdfEstimator -> height map, the whole mission, its box the layout's); the
  left camera's image also feeds one marker detector
  (:class:`~vbdrake.servo.features.FeatureEstimator` with the pillar's ids: the target's
  features and the landmark's markers from one detection, presented in the model camera by
  the :class:`~vbdrake.servo.systems.FeatureStabilizer`);
- **localization**: :class:`~vbdrake.mission.localizer.LandmarkLocalizer` (PnP on every face
  seen, filtered, moved between images by the robot's own CoM velocity and yaw rate);
- **plan** (ch. 5): :class:`~vbdrake.planning.systems.PlannerVectorField` with
  ``localization="estimate"`` (the holonomic correction on) and its
  :class:`~vbdrake.planning.systems.VectorFieldPiece`;
- **terrain** (ch. 6): a :class:`~vbdrake.locomotion.pieces.VelocityPiece` (turn to the
  stairs, walk up them) and the :class:`~vbdrake.terrain.systems.FootholdPiece` on the height
  map; :class:`~vbdrake.mission.supervisor.TerrainMonitor` says when both feet stand on top;
- **servo** (ch. 4): the coupled :class:`~vbdrake.servo.systems.VisualServoPiece`, its desired
  features those of the image rendered with the robot standing at the final pose;
- :class:`~vbdrake.mission.supervisor.MissionSupervisor` drives the pieces' ``_active``
  ports and the reference velocity; the phase pieces share the velocity and yaw-target
  slots (``exclusive``).

The footholds are on from the terrain phase on (and kept on if the mission aborts there):
the plan phase walks backward and sideways (the synthesis' backward spirals, the holonomic
correction) onto floor its forward-pitched cameras have not seen, which the foothold
constraint refuses (a foot never lands on unknown cells); the reconstruction itself runs
the whole mission.

The layout (:class:`~vbdrake.scenario.schema.Mission`) is checked before anything is built
(:meth:`MissionTask.check_layout`): a start, landmark, goal, stairs or target that the
planner or the cameras cannot serve is a ValueError of one line. Ground truth (the plant's
CoM and camera poses) is logged for the metrics only; no system of the loop reads it.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from vbdrake.scenario.build import Component

VIEW_MARGIN_PX = 12.0  # the markers' edges kept this far inside the image for the layout check
# a face seen further off its normal is not counted as seen by the layout check (ArUco found
# the pillar's faces to 50 deg, tests/test_mission_localizer.py; one at 79 deg was not)
MAX_FACE_ANGLE = math.radians(55.0)
HEADING_SLACK = 0.05  # rad the trunk may be off the synthesis' heading in the layout check
# rad the head camera pitches with the gait, kept free at the image's top and bottom by the
# layout check (measured walking the default layout: +-4.5 deg, up to 7 deg in the first steps)
HEAD_PITCH = math.radians(6.0)
STEREO_REACH = 2.6  # m of floor ahead the stereo's depth reaches (its max_depth, 3 m, slanted)
GROUND_SEEN = 0.95  # the fraction of the goal's floor and the way to the stairs to be seen


class MissionTask(Component):
    drives_reference = True

    def __init__(self, config, scenario):
        super().__init__(config, scenario)
        from vbdrake.perception.task import FootholdConstraint, StereoPerception

        self._plan = None
        self._desired = None
        self._checked = False
        self.stereo = StereoPerception(config.stereo, scenario, bounds=self.map_bounds(),
                                       base_offset=self.frame_offset())
        self.footholds = FootholdConstraint(config.footholds, scenario)

    # -- the layout ------------------------------------------------------------------------
    @property
    def stairs(self):
        return self.scenario.scene.stairs

    def top_height(self) -> float:
        """The landing's height: the stairs' count x rise."""
        return self.stairs.count * self.stairs.rise

    def top_riser(self) -> float:
        """x of the last riser (the landing's front edge)."""
        s = self.stairs
        return s.start + (s.count - 1) * s.run

    def landing_end(self) -> float:
        s = self.stairs
        return self.top_riser() + (s.top_run if s.top_run > 0 else s.run)

    def goal(self) -> list[float]:
        """The planner's goal: the mission's, or on the stairs' axis ``approach`` m before
        the first riser."""
        if self.config.goal:
            return [float(v) for v in self.config.goal]
        return [self.stairs.start - self.config.approach, 0.0]

    def target_pose(self) -> list[float]:
        t = self.config.target
        if t.pose:
            return [float(v) for v in t.pose]
        return [self.top_riser() + t.past_top, 0.0, 0.0]

    def ground_height(self, x, y) -> float:
        """The scene's height at (x, y) (the layout's geometry, for placing things)."""
        from vbdrake.perception.scenes import scene_boxes
        from vbdrake.terrain.experiment import true_height

        return float(true_height(scene_boxes(self.scenario.scene), x, y))

    def target_poster(self):
        from vbdrake.servo.features import PosterConfig

        t = self.config.target
        x, y, yaw = self.target_pose()
        px, py = x + t.distance * math.cos(yaw), y + t.distance * math.sin(yaw)
        return PosterConfig(center=[px, py, self.ground_height(px, py) + t.center_z],
                            yaw=float(math.remainder(yaw + math.pi, 2 * math.pi)), size=t.size,
                            marker_id=t.marker_id)

    def planner_config(self):
        """The mission's planner: its block with the landmark and the goal of the layout."""
        return dc.replace(self.config.planner, landmark=list(self.config.landmark.center),
                          goal=self.goal())

    def supervisor_config(self):
        """The supervisor's block with the mission's pieces and the stairs' direction."""
        return dc.replace(self.config.supervisor, terrain=True, plan_pieces=["vector_field"],
                          terrain_pieces=["velocity", "footholds"],
                          servo_pieces=["visual", "footholds"], stand_piece="velocity",
                          always_active=[], keep_on_abort=["footholds"], terrain_heading=0.0)

    def camera(self):
        """The camera the markers are seen by: the robot's camera model at the humanoid's left
        camera (``baseline / 2`` to the left of the model's mid-point)."""
        cam = self.scenario.robot.camera
        return dc.replace(cam, mount_y=0.5 * cam.baseline)

    def map_bounds(self):
        """The TSDF's box: from behind the goal to the end of the landing, the stairs' width
        and some floor each side, floor to above the landing."""
        cfg, s = self.config.stereo, self.stairs
        x0 = min(self.goal()[0], s.start) - 0.6
        x1 = max(self.landing_end(), self.target_pose()[0] + 0.5) + 0.1
        half = 0.5 * s.width + cfg.map_half_width - 0.5
        m = cfg.volume_margin
        return (np.array([x0, -half, -m]), np.array([x1, half, self.top_height() + m]))

    def frame_offset(self) -> float:
        """The cameras' frames within the MPC's period: just before the planner's update
        (at T - control_period), so the field reads the estimate of this period's image."""
        return self.scenario.walking.sampling_period - 2 * self.scenario.control_period

    def localizer_offset(self) -> float:
        """The localizer's update within the MPC's period: after the frames', before the
        planner's (it runs at the MPC's rate, measuring each new image once, predicting by
        the odometry in between)."""
        T, dt = self.scenario.walking.sampling_period, self.scenario.control_period
        frame = self.frame_offset() + 0.4 * self.scenario.robot.plant_time_step
        return frame + 0.5 * (T - dt - frame)

    def view_range(self) -> tuple[float, float]:
        """(rho_min, rho_max): the distances from the robot's CoM to the pillar's axis between
        which the camera model (its height over the floor, its pitch and vertical field of
        view) sees the whole of some marker of a face, facing it, VIEW_MARGIN_PX and the
        head's pitch (HEAD_PITCH) inside the image: the highest row's up close, the lowest
        row's from afar."""
        cam, lm = self.camera(), self.config.landmark
        h = self.scenario.walking.com_height + cam.mount_z
        half = 0.5 * cam.fov_y - VIEW_MARGIN_PX / cam.focal - HEAD_PITCH
        top = min(lm.marker_rows) + 0.5 * lm.marker_size  # the lowest marker's top edge
        bottom = max(lm.marker_rows) - 0.5 * lm.marker_size  # the highest's bottom edge
        up = cam.pitch - half  # the highest ray's depression
        d_min = (h - bottom) / math.tan(cam.pitch + half)
        d_max = (h - top) / math.tan(up) if up > 0 else math.inf
        # the face is width / 2 nearer than the axis; seen corner-on, width / sqrt(2)
        return (d_min + cam.mount_x + lm.width / math.sqrt(2.0),
                d_max + cam.mount_x + 0.5 * lm.width)

    def markers_in_view(self, x: float, y: float, yaw: float,
                        margin_px: float = VIEW_MARGIN_PX, margin_v_px: float | None = None
                        ) -> bool:
        """Whether the camera model of the robot at (x, y, yaw) (the trunk-fixed camera of
        the planar model, :func:`~vbdrake.servo.model.camera_pose`) sees the whole of some
        marker, ``margin_px`` inside the image's sides and ``margin_v_px`` (default the same)
        inside its top and bottom, at most MAX_FACE_ANGLE off the face's normal (a face seen
        nearly edge-on is not detected)."""
        from vbdrake.servo.model import camera_pose, image_bounds, project

        cam = self.camera()
        R, p = camera_pose((x, y), yaw, cam, self.scenario.walking.com_height)
        x0, x1, _, _ = image_bounds(cam, margin_px)
        _, _, y0, y1 = image_bounds(cam, margin_px if margin_v_px is None else margin_v_px)
        for face in self.config.landmark.faces():
            n = np.array([math.cos(face.yaw), math.sin(face.yaw)])
            d = p[:2] - np.asarray(face.center[:2])
            if n @ d < math.cos(MAX_FACE_ANGLE) * np.linalg.norm(d):
                continue  # its back, or too far round
            s, Z = project(face.marker_corners_W(), R, p)
            if np.all(Z > 0) and np.all((s[:, 0] >= x0) & (s[:, 0] <= x1) & (s[:, 1] >= y0)
                                        & (s[:, 1] <= y1)):
                return True
        return False

    def check_layout(self) -> None:
        """Refuse a layout that the planner or the cameras cannot serve (one line each)."""
        if self._checked:
            return
        from vbdrake.perception.scenes import floor_extent
        from vbdrake.planning.synthesis import wrap_angle
        from vbdrake.scenario.schema import Humanoid

        sc, cfg = self.scenario, self.config
        if not isinstance(sc.robot, Humanoid):
            raise ValueError("the mission runs on the humanoid: robot: !Humanoid")
        if sc.scene.terrain != "stairs":
            raise ValueError(f"the mission crosses stairs: scene.terrain must be stairs, got "
                             f"{sc.scene.terrain!r}")
        if abs(sc.robot.neck_tilt_deg) > 1e-9:
            raise ValueError("the mission's camera model is the head's at neck_tilt_deg 0 (the "
                             "localizer's planar model and the servo's stabilized features)")
        s = self.stairs
        x0, x1, y0, y1 = floor_extent()
        lm = np.asarray(cfg.landmark.center, float)
        start, goal = np.asarray(sc.initial_com, float), np.asarray(self.goal(), float)
        target = np.asarray(self.target_pose(), float)
        poster = self.target_poster()
        half_w = 0.5 * s.width

        def on_floor(p, name, margin=0.3):
            if not (x0 + margin <= p[0] <= x1 - margin and y0 + margin <= p[1] <= y1 - margin):
                raise ValueError(f"{name} {np.round(p[:2], 3).tolist()} is off the textured "
                                 f"floor (x {x0:g} to {x1:g}, y {y0:g} to {y1:g}, {margin} m in)")

        def off_stairs(p, name, margin):
            if s.start - margin < p[0] < self.landing_end() + margin and abs(p[1]) < half_w + margin:
                raise ValueError(f"{name} {np.round(p[:2], 3).tolist()} is on or within "
                                 f"{margin:.2f} m of the stairs (x {s.start:g} to "
                                 f"{self.landing_end():g}, |y| < {half_w:g})")

        for p, name in ((start, "the start (initial_com)"), (goal, "the goal"),
                        (lm, "landmark.center"), (np.asarray(poster.center), "the target poster")):
            on_floor(p, name)
        off_stairs(start, "the start (initial_com)", 0.3)
        off_stairs(goal, "the goal", 0.3)
        off_stairs(lm, "landmark.center", 0.5 * cfg.landmark.width * math.sqrt(2) + 0.05)
        if not (goal[0] < s.start - 0.5 and abs(goal[1]) < half_w - 0.3):
            raise ValueError(f"the goal {goal.round(3).tolist()} must face the stairs: at least "
                             f"0.5 m before the first riser (x {s.start:g}) and within "
                             f"{half_w - 0.3:g} m of their axis y = 0")
        # the final pose on the landing, both feet on it, and its poster there
        tx, ty = target[:2]
        margin = 0.3
        if not (self.top_riser() + margin <= tx <= self.landing_end() - margin
                and abs(ty) <= half_w - margin):
            raise ValueError(f"the target pose {target.round(3).tolist()} must be on the landing "
                             f"(x {self.top_riser() + margin:g} to "
                             f"{self.landing_end() - margin:g}, |y| <= {half_w - margin:g})")
        # the start: the landmark in view
        cam = self.camera()
        rho0, rho1 = self.view_range()
        b0 = float(wrap_angle(math.atan2(*(lm - start)[::-1]) - sc.initial_yaw))
        facing = math.atan2(*(lm - start)[::-1])
        phi = cfg.planner.phi_max - cfg.planner.visibility_margin
        if abs(b0) > phi:
            raise ValueError(f"initial_yaw {sc.initial_yaw:g} leaves the landmark out of view: "
                             f"bearing {b0:.3f} rad beyond {phi:.3f} (facing it: initial_yaw "
                             f"{facing:.3f})")
        # the planner's path: serve it, keep the markers in view, keep off the stairs
        try:
            plan = self.plan()
        except ValueError as exc:
            raise ValueError(f"the planner cannot serve this layout: {exc}") from None
        path = np.vstack([seg.path for seg in plan.segments])
        rho = np.hypot(*(path - lm).T)
        if rho.min() < rho0 or rho.max() > rho1:
            k = int(np.argmin(rho)) if rho.min() < rho0 else int(np.argmax(rho))
            raise ValueError(f"the planned path passes {rho[k]:.2f} m from the landmark at "
                             f"{path[k].round(2).tolist()}: the camera (pitch "
                             f"{math.degrees(cam.pitch):.0f} deg) sees its markers only from "
                             f"{rho0:.2f} to {rho1:.2f} m; move the start, the goal or the "
                             f"landmark")
        for p in path[::5]:
            on_floor(p, "the planned path", margin=0.25)
            off_stairs(p, "the planned path", 0.25)
        # along it, with the trunk on the synthesis' heading give or take HEADING_SLACK
        # (within the visibility constraint's limit), a face's marker inside the image with
        # the margin and the head's sway (2 deg)
        from vbdrake.planning.synthesis import synthesis_at

        wobble = VIEW_MARGIN_PX + math.radians(2.0) * cam.focal
        pitch = VIEW_MARGIN_PX + HEAD_PITCH * cam.focal
        pts = path[::5]
        heading = np.asarray(synthesis_at(pts[:, 0], pts[:, 1], goal, lm, plan.phi)["heading"])
        for p, h in zip(pts, heading):
            if not math.isfinite(h):
                continue  # the goal itself
            los = math.atan2(lm[1] - p[1], lm[0] - p[0])
            nominal = float(wrap_angle(los - h))
            for b in {min(phi, max(-phi, nominal + d)) for d in (-HEADING_SLACK, HEADING_SLACK)}:
                if not self.markers_in_view(p[0], p[1], los - b, wobble, pitch):
                    raise ValueError(
                        f"at {p.round(2).tolist()} on the planned path the landmark's markers "
                        f"leave the camera's image with the landmark {b:.3f} rad off the "
                        f"trunk's axis (planner.phi_max {cfg.planner.phi_max:g}, the synthesis "
                        f"{plan.phi:.3f}): lower phi_max or move the start, the goal or the "
                        f"landmark")
        self.check_ground_seen(path, goal, lm, plan)
        self._checked = True

    def check_ground_seen(self, path, goal, lm, plan) -> None:
        """The stereo pair must have seen the floor round the goal and from it to the first
        riser before the terrain phase walks there on its footholds (which refuse unknown
        cells): along the planned path, with the synthesis' heading, the floor the camera
        model sees (from its lowest ray's reach to STEREO_REACH m, within the image's sides)
        must cover GROUND_SEEN of those points. The pitched cameras never see the floor
        within about 1.1 m of the feet: a goal nearer than that to the start is refused."""
        from vbdrake.planning.synthesis import synthesis_at

        cam, s = self.camera(), self.stairs
        h = self.scenario.walking.com_height + cam.mount_z
        near = h / math.tan(cam.pitch + 0.5 * cam.fov_y)
        far = min(STEREO_REACH, h / math.tan(max(cam.pitch - 0.5 * cam.fov_y, 1e-3)))
        half = 0.9 * math.atan(0.5 * cam.width / cam.focal)
        gx, gy = np.meshgrid(np.arange(-0.3, 0.31, 0.1), np.arange(-0.3, 0.31, 0.1))
        pts = [np.column_stack([goal[0] + gx.ravel(), goal[1] + gy.ravel()])]
        cx = np.arange(goal[0] + 0.3, s.start, 0.1)
        cy = np.arange(-0.2, 0.21, 0.1)
        X, Y = np.meshgrid(cx, cy)
        pts.append(np.column_stack([X.ravel(), Y.ravel()]))
        pts = np.vstack(pts)
        seen = np.zeros(len(pts), bool)
        sample = path[::3]
        heading = np.asarray(synthesis_at(sample[:, 0], sample[:, 1], goal, lm,
                                          plan.phi)["heading"])
        for p, th in zip(sample, heading):
            if not math.isfinite(th):
                continue
            c = p + cam.mount_x * np.array([math.cos(th), math.sin(th)])
            d = np.hypot(*(pts - c).T)
            b = np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]) - th
            b = (b + math.pi) % (2 * math.pi) - math.pi
            seen |= (d >= near) & (d <= far) & (np.abs(b) <= half)
        if seen.mean() < GROUND_SEEN:
            raise ValueError(
                f"on the planned path the stereo pair sees {100 * seen.mean():.0f} % of the "
                f"floor round the goal {np.round(goal, 2).tolist()} and from it to the stairs "
                f"(at least {100 * GROUND_SEEN:.0f} %: the footholds refuse unknown ground; "
                f"the pitched cameras see the floor from {near + cam.mount_x:.2f} m ahead): "
                f"start farther from the goal")

    def plan(self):
        """The planner's plan from the start to the goal (made once)."""
        if self._plan is None:
            from vbdrake.planning.experiment import make_plan

            self._plan = make_plan(self.scenario, self.planner_config())
        return self._plan

    def desired(self):
        """(s*, Z*): the target's features in the image rendered with the robot standing at
        the final pose (on the landing)."""
        if self._desired is None:
            from vbdrake.servo.experiment import humanoid_desired_features

            x, y, yaw = self.target_pose()
            self._desired = humanoid_desired_features(
                self.scenario, self.scenario.robot.camera, goal=[x, y, yaw],
                poster=self.target_poster(), z=self.ground_height(x, y))
        return self._desired

    # -- the component's hooks -----------------------------------------------------------
    def cameras(self, asm):
        self.check_layout()  # the first hook: before the station is built
        return self.stereo.cameras(asm)

    def add_geometry(self, plant, scene_graph) -> None:
        from vbdrake.mission.landmark import add_pillar
        from vbdrake.servo.features import add_poster

        add_pillar(plant, scene_graph, self.config.landmark)
        add_poster(scene_graph, self.target_poster(), source_name="mission_target",
                   name="mission_target")

    def pieces(self, asm):
        from vbdrake.locomotion.pieces import VelocityPiece
        from vbdrake.planning.systems import VectorFieldPiece
        from vbdrake.servo.systems import VisualServoPiece

        self.check_layout()  # before anything is built
        cfg = self.config.servo
        s_star, _ = self.desired()
        visual = VisualServoPiece(
            self.scenario.robot.camera, s_star, visual_weight=cfg.visual_weight,
            damping_weight=cfg.damping_weight, ramp=cfg.ramp, vx_max=cfg.vx_max,
            vy_max=cfg.vy_max, standing_damping=cfg.standing_damping,
            image_constraints=cfg.image_constraints, stop_gain=cfg.stop_gain,
            standing_margin=cfg.standing_margin, restart_error=cfg.restart_error,
            zmp_tightening=cfg.zmp_tightening, converged_error=cfg.converged_error,
            marker_size=self.target_poster().marker_size)
        return [VectorFieldPiece(self.planner_config()), VelocityPiece(), visual,
                self.footholds.piece()]

    def exclusive(self, asm):
        return [("vector_field", "velocity", "visual")]

    def add(self, asm):
        from pydrake.systems.primitives import MatrixGain, Multiplexer

        from vbdrake.mission.localizer import LandmarkLocalizer
        from vbdrake.mission.supervisor import MissionSupervisor, TerrainMonitor
        from vbdrake.planning.systems import PlannerVectorField
        from vbdrake.servo.features import FeatureEstimator
        from vbdrake.servo.systems import FeatureStabilizer

        sc, cfg = self.scenario, self.config
        b, gen = asm.builder, asm.generator
        T, dt = sc.walking.sampling_period, sc.control_period
        self.stereo.add(asm)
        self.footholds.add(asm)
        frame, _ = self.stereo.timing(asm)  # the marker frames share the stereo's renders
        period = cfg.marker_period
        cam = sc.robot.camera
        ids = cfg.landmark.ids
        est = b.AddNamedSystem("marker_estimator", FeatureEstimator(
            cam, self.target_poster(), period=period, offset=frame, landmark_ids=ids,
            refinement=cfg.marker_refinement))
        b.Connect(asm.port("left_camera_rgb"), est.get_input_port())
        stab = b.AddNamedSystem("feature_stabilizer", FeatureStabilizer(
            cam, period, frame, landmark_ids=ids))
        b.Connect(est.GetOutputPort("features"), stab.GetInputPort("features"))
        b.Connect(est.GetOutputPort("markers"), stab.GetInputPort("markers"))
        b.Connect(asm.port("X_WC_left_camera"), stab.GetInputPort("X_WC"))
        b.Connect(gen.GetOutputPort("trunk_yaw"), stab.GetInputPort("trunk_yaw"))
        loc = b.AddNamedSystem("landmark_localizer", LandmarkLocalizer(
            cfg.landmark.faces(), self.camera(), sc.walking.com_height, cfg.localizer,
            period=T, offset=self.localizer_offset()))
        b.Connect(stab.GetOutputPort("markers"), loc.GetInputPort("markers"))
        # the robot's own velocity between images: the CoM's (its estimator's) and the yaw rate
        mux = b.AddSystem(Multiplexer([9, 3]))
        b.Connect(asm.port("com_state"), mux.get_input_port(0))
        b.Connect(gen.GetOutputPort("trunk_yaw"), mux.get_input_port(1))
        D = np.zeros((3, 12))
        D[0, 3] = D[1, 4] = D[2, 10] = 1.0
        vel = b.AddNamedSystem("odometry_velocity", MatrixGain(D))
        b.Connect(mux.get_output_port(), vel.get_input_port())
        b.Connect(vel.get_output_port(), loc.GetInputPort("velocity"))
        # the plan
        plan = self.plan()
        vf = b.AddNamedSystem("planner_vector_field", PlannerVectorField(
            plan.fields, plan.subgoals, self.planner_config(), seed=sc.seed, period=T,
            offset=T - dt, average_samples=round(2 * sc.walking.step_period / T),
            localization="estimate"))
        b.Connect(asm.port("com_state"), vf.GetInputPort("com_state"))  # not read: "estimate"
        b.Connect(gen.GetOutputPort("trunk_yaw"), vf.GetInputPort("trunk_yaw"))
        b.Connect(loc.GetOutputPort("pose"), vf.GetInputPort("pose_estimate"))
        b.Connect(loc.GetOutputPort("valid"), vf.GetInputPort("pose_valid"))
        b.Connect(vf.GetOutputPort("vector_field"), gen.GetInputPort("vector_field"))
        # the servo's features
        b.Connect(stab.GetOutputPort("features"), gen.GetInputPort("features"))
        # the terrain's end
        mon = b.AddNamedSystem("terrain_monitor", TerrainMonitor(
            self.top_height(), period=T, offset=T - 0.75 * dt))
        for name in ("left_foot_pose", "right_foot_pose", "support_phase"):
            b.Connect(gen.GetOutputPort(name), mon.GetInputPort(name))
        # the supervisor: after the planner's update, before the generator's
        s_star, _ = self.desired()
        sup_cfg = self.supervisor_config()
        sup = b.AddNamedSystem("mission_supervisor", MissionSupervisor(
            sup_cfg, focal=cam.focal, s_star=s_star, period=T, offset=T - 0.5 * dt))
        b.Connect(vf.GetOutputPort("status"), sup.GetInputPort("planner_status"))
        b.Connect(vf.GetOutputPort("command"), sup.GetInputPort("planner_command"))
        b.Connect(stab.GetOutputPort("features"), sup.GetInputPort("target_features"))
        b.Connect(mon.GetOutputPort("crossed"), sup.GetInputPort("terrain_crossed"))
        b.Connect(gen.GetOutputPort("trunk_yaw"), sup.GetInputPort("trunk_yaw"))
        b.Connect(sup.GetOutputPort("reference_velocity"),
                  gen.get_reference_velocity_input_port())
        for name in sup_cfg.piece_names():
            b.Connect(sup.get_active_output_port(name), gen.get_active_input_port(name))
        asm.reference, asm.reference_output = sup, sup.GetOutputPort("reference_velocity")
        asm.systems.update({"mission_supervisor": sup, "landmark_localizer": loc,
                            "planner_vector_field": vf, "estimator": est,
                            "feature_stabilizer": stab, "terrain_monitor": mon, "plan": plan,
                            "features": stab.GetOutputPort("features")})
        # logs: the control loop's at the control rate, the frames' once per frame
        self.logs = {name: asm.log(f"planner_{name}", vf.GetOutputPort(name))
                     for name in ("vector_field", "localization", "status")}
        self.logs["mission"] = asm.log("mission_status", sup.GetOutputPort("status"))
        self.logs["pose"] = asm.log("localizer_pose", loc.GetOutputPort("pose"))
        self.logs["valid"] = asm.log("localizer_valid", loc.GetOutputPort("valid"))
        asm.log("features", stab.GetOutputPort("features"))
        asm.log("raw_features", est.GetOutputPort("features"))
        for name, port in (("markers", est.GetOutputPort("markers")),
                           ("frame_pose", loc.GetOutputPort("pose")),
                           ("frame_valid", loc.GetOutputPort("valid")),
                           ("frame_status", sup.GetOutputPort("status")),
                           ("frame_X_WC", asm.port("X_WC_left_camera")),
                           ("frame_com", asm.port("com_state"))):
            asm.log(name, port, period)

    def view_path(self, asm):
        """The start, the landmark, the goal, the top of the stairs and the target."""
        return [list(self.scenario.initial_com), list(self.config.landmark.center),
                self.goal(), [self.top_riser(), 0.0], self.target_pose()[:2]]

    def add_meshcat(self, asm):
        pass

    def columns(self, asm, context):
        from vbdrake.mission.experiment import mission_columns

        return mission_columns(self, asm, context)

    def metrics(self, asm, table, context):
        from vbdrake.mission.experiment import mission_metrics

        return mission_metrics(self, asm, table, context)

    def outputs(self, asm, out, table, context):
        from vbdrake.mission.experiment import mission_outputs

        mission_outputs(self, asm, out, table, context)
