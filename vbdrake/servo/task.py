"""The visual servo's components (thesis ch. 4): the marker features as perception
(``perception: [!MarkerFeatures {}]``) and the servo as a task (``tasks: [!Servo {...}]``).

:class:`MarkerPerception` mounts the head camera (the one camera model,
:class:`~vbdrake.parameters.CameraParameters`: on the reduced robot's head frame, on the
humanoid's left camera frame), renders the scene's first poster and detects its marker
(:class:`~vbdrake.servo.features.FeatureEstimator`); on the humanoid, whose head pitches and
rolls with the gait, the features are presented in the model camera's orientation
(:class:`~vbdrake.servo.systems.FeatureStabilizer`). Its ``features`` port is the servo's
input.

:class:`ServoTask`: ``scheme: coupled`` gives the generator the
:class:`~vbdrake.servo.systems.VisualServoPiece` (eq. 4.17); ``decoupled`` adds Dune et al.'s
:class:`~vbdrake.servo.systems.DecoupledVisualServo` driving the velocity-tracking generator's
``reference_velocity``; ``compare`` runs both into sub-folders side by side (Fig. 4.9). The
desired features s* are those detected in the image rendered at the goal pose.
"""

from __future__ import annotations

from pathlib import Path

from vbdrake.scenario.build import Component


def target_poster(scenario):
    if not scenario.scene.posters:
        raise ValueError(f"scenario {scenario.name!r}: the visual servo's target is the scene's "
                         f"first poster, and scene.posters is empty")
    return scenario.scene.posters[0]


class MarkerPerception(Component):
    def camera_model(self):
        """The robot's camera model (:class:`~vbdrake.parameters.CameraParameters`)."""
        return self.scenario.robot.camera

    def cameras(self, asm):
        from pydrake.systems.sensors import CameraInfo

        from vbdrake.stations import CameraMount

        cam = self.camera_model()
        info = CameraInfo(cam.width, cam.height, cam.fov_y)
        if asm.humanoid:
            from vbdrake.control import humanoid_model as hm

            return [CameraMount("camera", info, frame=hm.LEFT_CAMERA)]
        from vbdrake.servo.model import camera_in_head, mount_offset

        return [CameraMount("camera", info, X_HC=camera_in_head(cam), head_mount=mount_offset(cam))]

    def add(self, asm):
        from vbdrake.servo.features import FeatureEstimator
        from vbdrake.servo.systems import FeatureStabilizer

        cam, b = self.camera_model(), asm.builder
        period = self.config.camera_period
        est = b.AddNamedSystem("feature_estimator", FeatureEstimator(
            cam, target_poster(self.scenario), period=period))
        b.Connect(asm.port("camera_rgb"), est.get_input_port())
        features = est.get_output_port()
        asm.systems.update({"estimator": est, "sensor": asm.station.systems["camera"]})
        if asm.humanoid:
            stab = b.AddNamedSystem("feature_stabilizer", FeatureStabilizer(cam, period))
            b.Connect(est.get_output_port(), stab.GetInputPort("features"))
            b.Connect(asm.port("X_WC_camera"), stab.GetInputPort("X_WC"))
            b.Connect(asm.generator.GetOutputPort("trunk_yaw"), stab.GetInputPort("trunk_yaw"))
            features = stab.get_output_port()
            asm.log("raw_features", est.get_output_port())
            asm.log("X_WC", asm.port("X_WC_camera"))
        asm.systems["features"] = features
        asm.log("features", features)


class ServoTask(Component):
    def __init__(self, config, scenario):
        super().__init__(config, scenario)
        if config.scheme not in ("coupled", "decoupled", "compare"):
            raise ValueError(f"servo.scheme must be coupled, decoupled or compare, got "
                             f"{config.scheme!r}")
        self.drives_reference = config.scheme == "decoupled"
        self._desired = None

    @property
    def marker(self) -> MarkerPerception:
        from vbdrake.scenario.build import component_of
        from vbdrake.scenario.schema import MarkerFeatures

        item = self.scenario.find(MarkerFeatures)
        if item is None:
            raise ValueError(f"scenario {self.scenario.name!r}: the !Servo task needs "
                             f"!MarkerFeatures perception (its features)")
        return component_of(item, self.scenario)

    def desired(self):
        """(s*, Z*): the features detected in the image rendered at the goal pose."""
        if self._desired is None:
            from vbdrake.servo.experiment import desired_features, humanoid_desired_features

            cam = self.marker.camera_model()
            self._desired = (humanoid_desired_features(self.scenario, cam)
                             if self.scenario.is_humanoid
                             else desired_features(self.scenario, cam, with_depths=True))
        return self._desired

    def walking_parameters(self, params):
        if self.config.scheme == "decoupled":
            from vbdrake.servo.experiment import decoupled_walking

            return decoupled_walking(params, self.config)
        return params

    def pieces(self, asm):
        if self.scenario.is_humanoid and self.config.scheme != "coupled":
            raise ValueError(f"the humanoid runs the coupled scheme, got servo.scheme "
                             f"{self.config.scheme!r}")
        self.marker  # the features must be there
        if self.config.scheme != "coupled":
            from vbdrake.locomotion.pieces import VelocityPiece

            return [VelocityPiece()]
        from vbdrake.servo.systems import VisualServoPiece

        cfg = self.config
        s_star, _ = self.desired()
        return [VisualServoPiece(
            self.marker.camera_model(), s_star, visual_weight=cfg.visual_weight,
            damping_weight=cfg.damping_weight, ramp=cfg.ramp, vx_max=cfg.vx_max,
            vy_max=cfg.vy_max, standing_damping=cfg.standing_damping,
            image_constraints=cfg.image_constraints, stop_gain=cfg.stop_gain,
            standing_margin=cfg.standing_margin, restart_error=cfg.restart_error,
            zmp_tightening=cfg.zmp_tightening, converged_error=cfg.converged_error,
            marker_size=target_poster(self.scenario).marker_size)]

    def add(self, asm):
        b, gen, cfg = asm.builder, asm.generator, self.config
        features = asm.systems["features"]
        if cfg.scheme == "coupled":
            b.Connect(features, gen.GetInputPort("features"))
            return
        from vbdrake.servo.systems import DecoupledVisualServo

        s_star, Z_star = self.desired()
        p = self.scenario.walking
        dune = b.AddNamedSystem("decoupled_servo", DecoupledVisualServo(
            self.marker.camera_model(), s_star, gain=cfg.decoupled_gain,
            period=self.marker.config.camera_period, sway_period=2 * p.step_period,
            converged_error=cfg.converged_error, v_max=(cfg.vx_max, cfg.vy_mean_max, cfg.wz_max),
            Z_star=Z_star, interaction=cfg.decoupled_interaction))
        b.Connect(features, dune.GetInputPort("features"))
        b.Connect(asm.port("com_state"), dune.GetInputPort("com_state"))
        b.Connect(gen.GetOutputPort("trunk_yaw"), dune.GetInputPort("trunk_yaw"))
        b.Connect(gen.GetOutputPort("support_phase"), dune.GetInputPort("support_phase"))
        b.Connect(dune.get_output_port(), gen.get_reference_velocity_input_port())
        asm.reference = dune
        asm.systems["servo"] = dune

    def view_path(self, asm):
        """The start, the poster and the goal."""
        return [list(self.scenario.initial_com), list(target_poster(self.scenario).center[:2]),
                list(self.config.goal[:2])]

    def metrics(self, asm, table, context):
        import math

        import numpy as np

        from vbdrake.servo.experiment import servo_metrics

        s_star, _ = self.desired()
        m = servo_metrics(self.scenario, table, context, asm, s_star,
                          target_poster(self.scenario), self.marker.camera_model(),
                          asm.systems["estimator"], self.marker.config.camera_period)
        if self.scenario.is_humanoid:  # besides the CoM and trunk yaw: the feet it stands on
            yaw_feet = math.atan2(
                np.sin(table["left_sole_yaw"][-1]) + np.sin(table["right_sole_yaw"][-1]),
                np.cos(table["left_sole_yaw"][-1]) + np.cos(table["right_sole_yaw"][-1]))
            m["final_feet_yaw_error_rad"] = float(abs(math.remainder(
                yaw_feet - self.config.goal[2], 2 * math.pi)))
        return m

    def outputs(self, asm, out, table, context):
        from vbdrake.servo.experiment import write_features
        from vbdrake.viz.plots import plot_features

        s_star, _ = self.desired()
        write_features(Path(out) / "features.csv", table["t"],
                       asm.loggers["features"].FindLog(context).data(), s_star)
        robot = "humanoid" if self.scenario.is_humanoid else self.config.scheme
        plot_features(Path(out) / "features.csv", Path(out) / "features.png",
                      self.marker.camera_model(),
                      title=f"{self.scenario.name}: visual features ({robot})")

    def run(self, out, run_scenario, **kw):
        if self.config.scheme != "compare":
            return None
        from vbdrake.servo.experiment import run_comparison

        return run_comparison(self.scenario, self.config, out, run_scenario, **kw)
