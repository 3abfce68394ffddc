"""Drake systems of the visual servoing experiments: the head camera on the reduced robot
and the pattern generator with the visual term (the coupled scheme of thesis ch. 4.4)."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import FramePoseVector, GeometryFrame
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from vbdrake.geometry import rot_z
from vbdrake.head import HeadFrame
from vbdrake.locomotion.constraints import (
    ComVelocityLimit,
    MeanVelocityLimit,
    TightenedZmpSupportConstraint,
)
from vbdrake.locomotion.gait import plan_state_at
from vbdrake.locomotion.pieces import Contribution, Piece
from vbdrake.locomotion.systems import SupportPhase
from vbdrake.locomotion.terms import FootstepVelocityTerm, VelocityTrackingTerm
from vbdrake.parameters import CameraParameters
from vbdrake.servo.features import FeatureMeasurement, MarkerDetections
from vbdrake.servo.model import (
    FinalStanceRestTerm,
    ImageVisibilityConstraint,
    StandingMarginConstraint,
    VisualFeatureTerm,
    camera_in_head,
    ibvs_planar_velocity,
    interaction_estimate,
    marker_bearing,
    mount_offset,
    rotate_features,
)
from vbdrake.values import pose_as_vector


def head_camera(scene_graph, cam: CameraParameters) -> HeadFrame:
    """The reduced robot's head frame with the servo's camera mounted on it
    (:class:`~vbdrake.head.HeadFrame`: the mount offset of
    :class:`~vbdrake.parameters.CameraParameters`, the camera at X_HC = (R_MC, 0), named
    ``camera``)."""
    return HeadFrame(scene_graph, mount_offset(cam), {"camera": camera_in_head(cam)}, name="head")


@dc.dataclass
class ServoMemory:
    """What the visual servo piece remembers (in the generator's state): eq. 4.17's Theta^0
    as last estimated from the features, when the features converged (None: servoing), and
    how often servoing resumed after a stop."""

    theta0: float | None = None
    converged_at: float | None = None
    resumed: int = 0


class VisualServoPiece(Piece):
    """The coupled visual servo (thesis eq. 4.17), a piece of
    :class:`~vbdrake.locomotion.systems.WalkingPatternGenerator`: the visual error over the
    horizon in the position QP instead of a reference velocity (:class:`~vbdrake.servo.model.
    VisualFeatureTerm`), the walking speed bounded (forward its mean over a step,
    :class:`~vbdrake.locomotion.constraints.MeanVelocityLimit`; sideways the instantaneous velocity,
    :class:`~vbdrake.locomotion.constraints.ComVelocityLimit`, above the sway's peak), the predicted
    features kept in the image (eq. 4.21). It declares the generator's input ``features`` (a
    :class:`~vbdrake.servo.features.FeatureMeasurement`, the FeatureEstimator's).

    It walks while the feature error is above the threshold; then it takes the step in
    progress and one more and stands in double support: those last footsteps are placed by
    the visual error of the final stance (the camera over the middle of the feet, where the
    CoM comes to rest; so the robot stops where the features are, not a stopping distance
    beyond), the CoM brought to rest over them; standing, the ZMP is held ``standing_margin``
    inside the support polygon while the visual term leans the CoM within it. It walks again
    only for an error above ``restart_error`` at rest. Features lost make it slow down and
    stop (velocity term to zero, no visual term), and walking resumes when they return.

    The visual weight ramps in over ``ramp`` seconds from the time the piece is switched on
    (its activation; t = 0 for a piece active from the start).

    ``owns_velocity`` (default): the piece owns the ``velocity`` slot: the velocity term
    (against the ``reference_velocity`` input, zero for a servo) is its damping and it decides
    when the robot walks. ``damping_weight``: that damping while servoing (eq. 4.17 has none;
    with one, the visual gradient is balanced by a velocity penalty and the robot approaches
    the goal as a first-order lag instead of at its speed limit; without one, goals to the side
    make the first steps' QPs infeasible, :class:`~vbdrake.servo.config.ServoConfig`).
    Without it the piece adds its terms to another velocity owner's (a planner's field).

    ``owns_yaw`` (default): the piece owns the ``yaw_target`` slot: the yaw QP tracks Theta^0 =
    theta_now + psi_now - psi* (psi the bearing of the target's normal, by PnP from the
    features, ``marker_size``) with light yaw-rate damping; re-estimated at every sighting, or
    once at the start as the thesis does (``track_theta0=False``).

    ``zmp_tightening``: > 0, the piece owns the ``zmp_constraint`` slot: the ZMP bounds from
    the second sample on shrunk by that much (:class:`~vbdrake.locomotion.constraints.
    TightenedZmpSupportConstraint`), dropped for a tick that is infeasible with it (the MPC's
    ``relax_soft``, also on with ``standing_margin``): room for the next tick's measured state
    to be off the plan when the visual term holds the plan on the edge of the soles
    (vs-coupled-beta).
    """

    def __init__(self, cam: CameraParameters, s_star, *, visual_weight: float,
                 damping_weight: float = 0.04, ramp: float = 1.6, vx_max: float = 0.3,
                 vy_max: float = 0.35, image_constraints: bool = True,
                 converged_error: float = 0.02, marker_size: float | None = None,
                 yaw_weight: float = 1.0, track_theta0: bool = True,
                 standing_damping: float = 0.1, standing_margin: float = 0.025,
                 stop_gain: float = 10.0, restart_error: float | None = None,
                 zmp_tightening: float = 0.0, owns_velocity: bool = True,
                 owns_yaw: bool = True, name: str = "visual"):
        self.name = name
        self.cam = cam
        self.s_star = np.asarray(s_star, float).reshape(-1)
        self.beta, self.damping, self.ramp = visual_weight, damping_weight, ramp
        self.vx_max, self.vy_max = vx_max, vy_max
        self.image_constraints = image_constraints
        self.converged_error = converged_error
        self.marker_size = marker_size
        self.yaw_weight, self.track_theta0 = yaw_weight, track_theta0
        self.standing_damping, self.standing_margin = standing_damping, standing_margin
        self.stop_gain = stop_gain
        self.restart_error = 2.0 * converged_error if restart_error is None else restart_error
        self.zmp_tightening = zmp_tightening
        self.owns_velocity, self.owns_yaw = owns_velocity, owns_yaw
        self.slots = tuple(s for s, own in (("velocity", owns_velocity), ("yaw_target", owns_yaw),
                                            ("zmp_constraint", zmp_tightening > 0.0)) if own)
        self.relax_soft = zmp_tightening > 0.0 or standing_margin > 0.0
        self._features_port = None

    # -- the MPC's terms and constraint sets ---------------------------------------------
    def position_terms(self, params):
        terms = []
        if self.owns_velocity:  # the damping: eq. 3.14's velocity term against a zero reference
            terms.append(VelocityTrackingTerm(params.velocity_weight))
            if params.footstep_velocity_weight > 0.0:
                terms.append(FootstepVelocityTerm(params.footstep_velocity_weight))
        visual = VisualFeatureTerm(self.beta, self.cam, self.s_star)
        visual.stop_gain = self.stop_gain
        return terms + [visual, FinalStanceRestTerm(params.velocity_weight)]

    def constraint_sets(self, params):
        step = max(1, int(round(params.step_period / params.sampling_period)))
        # The ZMP constraint: with zmp_tightening > 0 the soles shrunk by that much from the
        # second sample on (this piece owns the slot); the instantaneous lateral bound only if
        # finite.
        sets = [TightenedZmpSupportConstraint(self.zmp_tightening)] if self.zmp_tightening > 0 else []
        sets.append(MeanVelocityLimit(self.vx_max, math.inf, step, 2 * step))
        if math.isfinite(self.vy_max):
            sets.append(ComVelocityLimit(math.inf, self.vy_max, soft=True))
        if self.image_constraints:
            sets.append(ImageVisibilityConstraint(self.cam))
        sets.append(StandingMarginConstraint(self.standing_margin))
        return sets

    def declare(self, generator) -> None:
        if self._features_port is not None:
            raise ValueError(f"piece {self.name!r} already belongs to a generator")
        self._features_port = generator.DeclareAbstractInputPort(
            "features", Value[object](FeatureMeasurement.lost()))

    def initial_memory(self):
        return ServoMemory()

    # -- each tick ------------------------------------------------------------------------
    def measurement(self, context):
        """(s (4, 2), Z (4,), visible) from the ``features`` input."""
        f: FeatureMeasurement = self._features_port.Eval(context)
        return f.s, f.Z, f.visible

    def feature_error(self, context) -> float:
        s, _, visible = self.measurement(context)
        return float(np.linalg.norm(s.reshape(-1) - self.s_star)) if visible else float("nan")

    def tick(self, generator, context, inputs, memory: ServoMemory, activation) -> Contribution:
        s, Z, visible = self.measurement(context)
        st, t = inputs.state, inputs.t
        p = generator.params
        _, _, th = plan_state_at(st, t)
        com = inputs.com_state
        extras = {"features": {"s": s, "Z": Z, "com": np.array(com[:2]), "yaw": float(th[0]),
                               "visible": visible}}
        # Theta^0 as estimated before this tick (eq. 4.17), then re-estimated below.
        yaw_target = memory.theta0 if memory.theta0 is not None else st.theta_hat[0]
        mem = dc.replace(memory)
        settled = mem.converged_at is not None and st.schedule.is_standing(t)
        # Theta^0 is held once stopped: re-estimated from images a period old, the yaw QP
        # chasing it in the double support starts a +-0.01 rad oscillation.
        if (visible and self.marker_size and not settled
                and (self.track_theta0 or mem.theta0 is None)):
            psi, psi_star = (marker_bearing(s, self.marker_size, self.cam),
                             marker_bearing(self.s_star.reshape(4, 2), self.marker_size, self.cam))
            if psi is not None and psi_star is not None:
                mem.theta0 = float(st.theta_hat[0] + math.remainder(psi - psi_star, 2 * math.pi))
        err = float(np.linalg.norm(s.reshape(-1) - self.s_star))
        if visible and err < self.converged_error:
            if mem.converged_at is None:
                mem.converged_at = t
        elif visible and settled and err >= self.restart_error:
            # Stopped, at rest, and the error well above the threshold again (a push, the
            # target moved): servo again. Not for an error just above the threshold, which
            # the lean within the stance (below) is there to take up.
            if math.hypot(com[3], com[4]) < 0.01:
                mem.converged_at = None
                mem.resumed += 1
        converged = mem.converged_at is not None
        # Servoing: the visual term (ramped in from the piece's activation) and the light
        # damping. Converged, the stop's steps: only the error of the final stance, the camera
        # over the middle of the last two footsteps, where the CoM comes to rest, weighted as
        # a terminal cost (VisualFeatureTerm under the ``stopping`` flag, stop_gain): the last
        # footsteps are placed where the robot, standing, sees the desired features; the CoM
        # is not damped during those steps (the damping's price, a wider last step, left the
        # robot 4 cm short) but brought to rest after the last landing (FinalStanceRestTerm).
        # Standing after the stop: the visual term leans the CoM within the stance to take up
        # what the footsteps left, the velocity term damps it, and the ZMP is held
        # standing_margin further inside the support polygon from the second sample on
        # (StandingMarginConstraint under the ``standing`` flag): without that margin the
        # visual term pulled the CoM to the edge of the polygon, towards a goal outside it,
        # until it tipped (vs-rotation --set duration=40 fell at 35 s). Lost: the velocity
        # term stops the robot.
        standing = converged and st.schedule.is_standing(t)
        ramp = min(1.0, (t - activation.since) / self.ramp) if self.ramp > 0 else 1.0
        weights = {"visual_features": self.beta * ramp if visible else 0.0}
        c = Contribution(extras=extras, weights=weights, memory=mem,
                         flags={"stopping": converged and not standing, "standing": standing})
        if self.owns_velocity:
            weights["velocity"] = (p.velocity_weight if not visible else
                                   self.standing_damping if standing else
                                   0.0 if converged else self.damping)
            c.walk = visible and not converged
            c.lateral_hint = (ibvs_planar_velocity(s, Z, self.s_star.reshape(4, 2), self.cam,
                                                   1.0)[1] if visible else 0.0)
        if self.owns_yaw:
            c.yaw_target = yaw_target
            weights["yaw_rate"] = 0.1 * p.yaw_rate_weight
            weights["yaw_angle"] = self.yaw_weight
        return c


class DecoupledVisualServo(LeafSystem):
    """The decoupled scheme of Dune et al. (thesis eq. 4.1-4.5): the IBVS law for the planar
    twist of the robot, corrected for the sway, fed to the velocity-tracking pattern generator
    as its reference velocity.

    .. pydrake_system::

        name: DecoupledVisualServo
        input_ports: [features, com_state, trunk_yaw, support_phase]
        output_ports: [reference_velocity]

    Sway correction (eq. 4.3-4.5): v_b is the part of the CoM velocity that the reference does
    not explain (the sway), in the trunk frame; I(t) = integral of L G v_b dt, its mean E over
    the last sway period (two steps); the law uses e - (I - E). The reference is held between
    updates, clipped to ``v_max`` (the walking speed limits, the same as the coupled scheme's);
    it is zero (stop) once the error is below the threshold or the target is lost. Stopped
    (``support_phase``, the generator's :class:`~vbdrake.locomotion.systems.SupportPhase`,
    standing; the CoM at rest) with the error above the threshold again, it servos again from a
    fresh sway estimate.

    ``interaction``: the estimate L_e^ of eq. 4.3-4.5 (:func:`~vbdrake.servo.model.
    interaction_estimate`). ``desired`` (default), L at s* and the depths Z* seen from the
    goal: for the planar twist, a small target far away makes lateral motion and yaw nearly
    indistinguishable (L G's smallest singular value is 0.002 at 5 m from the 0.225 m marker,
    0.023 at 2 m), so with the current L the pseudo-inverse turns sub-pixel residuals of the
    sway into lateral and yaw references at their limits, switching sign at every update.
    """

    def __init__(self, cam: CameraParameters, s_star, *, gain: float = 0.5, period: float = 0.1,
                 sway_period: float = 1.6, converged_error: float = 0.02,
                 v_max=(0.3, 0.15, 0.3), Z_star=None, interaction: str = "desired"):
        super().__init__()
        self.cam = cam
        self.s_star = np.asarray(s_star, float).reshape(4, 2)
        if interaction != "current" and Z_star is None:
            raise ValueError(f"DecoupledVisualServo: interaction {interaction!r} needs Z_star")
        self.Z_star = None if Z_star is None else np.asarray(Z_star, float)
        self.interaction = interaction
        # Validate the kind now (raises on an unknown one).
        interaction_estimate(interaction, self.s_star, self.Z_star if self.Z_star is not None
                             else np.ones(4), self.s_star, self.Z_star, cam)
        self.gain, self.period, self.converged_error = gain, period, converged_error
        self.v_max = np.asarray(v_max, float)
        self.n_sway = max(1, int(round(sway_period / period)))
        self._features = self.DeclareAbstractInputPort(
            "features", Value[object](FeatureMeasurement.lost()))
        self._com = self.DeclareVectorInputPort("com_state", 9)
        self._yaw = self.DeclareVectorInputPort("trunk_yaw", 3)
        self._phase = self.DeclareAbstractInputPort("support_phase",
                                                    Value[object](SupportPhase.standing()))
        # State: v_ref (3), I (8), ring of the last n_sway I's (8 n), count, converged flag.
        self._n = 3 + 8 + 8 * self.n_sway + 2
        self._state = self.DeclareDiscreteState(np.zeros(self._n))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("reference_velocity", 3, self._calc,
                                     prerequisites_of_calc={self.xd_ticket()})
        # The record: when it last converged (NaN: not yet) and how often it resumed.
        self._record = self.DeclareDiscreteState(np.array([math.nan, 0.0]))

    def converged_at(self, context) -> float | None:
        """The time the error last fell below the threshold, or None."""
        t = float(context.get_discrete_state(self._record).get_value()[0])
        return None if math.isnan(t) else t

    def resumed(self, context) -> int:
        """How often servoing resumed after a stop."""
        return int(context.get_discrete_state(self._record).get_value()[1])

    def _update(self, context, discrete_state):
        record = context.get_discrete_state(self._record).get_value().copy()
        self._update_servo(context, discrete_state, record)
        discrete_state.get_mutable_vector(self._record).SetFromVector(record)

    def _update_servo(self, context, discrete_state, record):
        x = context.get_discrete_state(self._state).get_value().copy()
        f: FeatureMeasurement = self._features.Eval(context)
        s, Z, visible = f.s, f.Z, f.visible
        v_ref, I = x[0:3], x[3:11]
        ring = x[11:11 + 8 * self.n_sway].reshape(self.n_sway, 8)
        count, done = int(x[-2]), x[-1] > 0.5
        err = s.reshape(-1) - self.s_star.reshape(-1)
        if done and visible and np.linalg.norm(err) >= self.converged_error:
            c = self._com.Eval(context)
            ph = self._phase.Eval(context) if self._phase.HasValue(context) else None
            standing = ph is not None and ph.is_standing
            if standing and math.hypot(c[3], c[4]) < 0.01:
                x[:] = 0.0  # servo again: no reference, no sway integral, not converged
                done, count = False, 0
                record[1] += 1
        if not visible or done:
            x[0:3] = 0.0
            discrete_state.get_mutable_vector(self._state).SetFromVector(x)
            return
        # The sway: measured CoM velocity in the trunk frame minus the reference.
        c = self._com.Eval(context)
        yaw = float(self._yaw.Eval(context)[0])
        cy, sy = math.cos(yaw), math.sin(yaw)
        v_meas = np.array([cy * c[3] + sy * c[4], -sy * c[3] + cy * c[4], self._yaw.Eval(context)[1]])
        v_b = v_meas - v_ref
        v_b[2] = 0.0
        LG = interaction_estimate(self.interaction, s, Z, self.s_star, self.Z_star, self.cam)
        I = I + LG @ v_b * self.period  # eq. 4.3's integral
        ring[count % self.n_sway] = I
        count += 1
        E = ring[:min(count, self.n_sway)].mean(axis=0)  # re-estimated over the last period
        # Converged: the measured error below the threshold (the coupled scheme's rule; the
        # sway-free error e - (I - E) of eq. 4.4 as the rule took more steps on vs-compare).
        if np.linalg.norm(err) < self.converged_error:
            x[0:3] = 0.0
            x[-1] = 1.0
            record[0] = context.get_time()
            discrete_state.get_mutable_vector(self._state).SetFromVector(x)
            return
        v = ibvs_planar_velocity(s, Z, self.s_star, self.cam, self.gain, correction=I - E,
                                 LG=LG)  # eq. 4.5
        v = np.clip(v, -self.v_max, self.v_max)
        x[0:3], x[3:11] = v, I
        x[11:11 + 8 * self.n_sway] = ring.reshape(-1)
        x[-2] = count
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc(self, context, out):
        out.SetFromVector(context.get_discrete_state(self._state).get_value()[0:3])


class FeatureStabilizer(LeafSystem):
    """The head camera's features as the coupled scheme's camera model would see them: the
    humanoid's head pitches, rolls and yaws with the gait (by degrees, moving the features by
    hundredths), and the model's camera is fixed to the trunk frame (R_WC = R_z(yaw) R_MC). From
    the camera's orientation in the robot's kinematics (``X_WC``) at the time of the image and
    the generator's trunk yaw then, each feature's bearing is rotated into the model camera at
    the same optical centre (:func:`~vbdrake.servo.model.rotate_features`); the head's
    translation is left in (it is where the robot is).

    .. pydrake_system::

        name: FeatureStabilizer
        input_ports: [features, X_WC, trunk_yaw, markers (landmark_ids)]
        output_ports: [features, markers (landmark_ids)]

    ``features`` in and out: :class:`~vbdrake.servo.features.FeatureMeasurement` (lost
    features pass unchanged); ``X_WC``: a ``RigidTransform``. Samples ``X_WC`` and the yaw at
    the FeatureEstimator's update times (same period and offset): the features it then
    outputs are those of the image taken at that time. With ``landmark_ids`` (the
    estimator's), the landmark's :class:`~vbdrake.servo.features.MarkerDetections` are
    presented the same way (``markers`` in and out).
    """

    def __init__(self, cam: CameraParameters, period: float, offset: float = 0.0,
                 landmark_ids=()):
        super().__init__()
        self.cam = cam
        self._features = self.DeclareAbstractInputPort(
            "features", Value[object](FeatureMeasurement.lost()))
        self._X = self.DeclareAbstractInputPort("X_WC", Value(RigidTransform()))
        self._yaw = self.DeclareVectorInputPort("trunk_yaw", 3)
        self._state = self.DeclareDiscreteState(np.r_[np.eye(3, 4).ravel(), 0.0])
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclareAbstractOutputPort(
            "features", lambda: Value[object](FeatureMeasurement.lost()), self._calc)
        if landmark_ids:
            none = MarkerDetections.none(landmark_ids)
            self._markers = self.DeclareAbstractInputPort("markers", Value[object](none))
            self.DeclareAbstractOutputPort("markers", lambda: Value[object](none),
                                           self._calc_markers)

    def _sample(self, context, discrete_state):
        x = np.r_[pose_as_vector(self._X.Eval(context)), self._yaw.Eval(context)[0]]
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def model_rotation(self, context) -> np.ndarray:
        """R_BA: the camera A of the image in the model camera B (the trunk's yaw, R_MC)."""
        x = context.get_discrete_state(self._state).get_value()
        R_WA = x[:12].reshape(3, 4)[:, :3]
        R_WB = rot_z(float(x[12])) @ self.cam.R_MC()
        return R_WB.T @ R_WA

    def _calc(self, context, out):
        f: FeatureMeasurement = self._features.Eval(context)
        if f.visible:
            s, Z = rotate_features(f.s, f.Z, self.model_rotation(context))
            f = FeatureMeasurement(s, Z, True)
        out.set_value(f)

    def _calc_markers(self, context, out):
        m: MarkerDetections = self._markers.Eval(context)
        out.set_value(m.rotated(self.model_rotation(context)) if m.any_visible else m)


class Occluder(LeafSystem):
    """A panel that hides the target during the given intervals (a physical occlusion: the
    camera really sees the panel), parked far away otherwise.

    .. pydrake_system::

        name: Occluder
        output_ports: [geometry_pose]
    """

    def __init__(self, scene_graph, intervals, target_xyz, toward_xy, size: float = 0.8):
        super().__init__()
        from pydrake.geometry import Box, GeometryInstance, PerceptionProperties, Rgba

        self.intervals = [tuple(iv) for iv in intervals]
        self.source_id = scene_graph.RegisterSource("occluder")
        self.frame_id = scene_graph.RegisterFrame(self.source_id, GeometryFrame("occluder"))
        geom = GeometryInstance(RigidTransform(), Box(0.02, size, size), "occluder_panel")
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(0.3, 0.3, 0.35, 1.0))
        geom.set_perception_properties(perception)
        scene_graph.RegisterGeometry(self.source_id, self.frame_id, geom)
        target = np.asarray(target_xyz, float)
        d = np.asarray(toward_xy, float) - target[:2]
        d = d / max(np.linalg.norm(d), 1e-9)
        self._in_view = RigidTransform(RotationMatrix.MakeZRotation(math.atan2(d[1], d[0])),
                                       target + 0.4 * np.r_[d, 0.0])
        self._parked = RigidTransform([0.0, 0.0, -50.0])
        self.DeclareAbstractOutputPort("geometry_pose", lambda: Value(FramePoseVector()),
                                       self._calc)

    def active(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.intervals)

    def _calc(self, context, out):
        poses = FramePoseVector()
        poses.set_value(self.frame_id,
                        self._in_view if self.active(context.get_time()) else self._parked)
        out.set_value(poses)
