"""The robot's pose from the landmark's marker (vbdrake.mission.localizer): the PnP pose
against the closed form (the true corners projected from a known pose), its error statistics
under corner noise, the filter against the recursive mean and its outlier gate, and the
LeafSystem in a small diagram fed by synthetic features; a pillar's faces seen together."""

import math

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from vbdrake.mission.localizer import (
    FilterState,
    LandmarkLocalizer,
    LocalizerConfig,
    MarkerPose,
    PoseEstimate,
    PoseFilter,
    marker_corners_W,
    marker_frame,
    robot_pose_from_marker,
)
from vbdrake.parameters import CameraParameters, WalkingParameters
from vbdrake.servo.features import MarkerDetections, PosterConfig
from vbdrake.servo.model import camera_pose, image_bounds, marker_bearing, project

CAM = CameraParameters()
H = WalkingParameters().com_height
POSTER = PosterConfig()  # at (4, 0.5, 0.3), facing -x
PX = 1.0 / CAM.focal  # one pixel in normalized coordinates


def pose_facing(poster, distance, lateral=0.0, yaw_off=0.0):
    """(x, y, yaw): ``distance`` m in front of the poster along its normal, ``lateral`` m to
    the side, yawed ``yaw_off`` off the line of sight to it."""
    c = np.asarray(poster.center[:2], float)
    n = np.array([math.cos(poster.yaw), math.sin(poster.yaw)])
    p = c + distance * n + lateral * np.array([-n[1], n[0]])
    return np.array([p[0], p[1], math.atan2(c[1] - p[1], c[0] - p[0]) + yaw_off])


def corners_seen(pose, poster=POSTER, com_height=H, cam=CAM):
    """The marker's corners (4, 2) as the camera of the robot at ``pose`` sees them."""
    s, Z = project(poster.marker_corners_W(), *camera_pose(pose[:2], pose[2], cam, com_height))
    assert np.all(Z > 0)
    x0, x1, y0, y1 = image_bounds(cam, 0.0)
    assert np.all((s[:, 0] > x0) & (s[:, 0] < x1) & (s[:, 1] > y0) & (s[:, 1] < y1))
    return s


def pose_error(estimate, truth):
    e = np.asarray(estimate, float) - truth
    e[2] = math.remainder(e[2], 2 * math.pi)
    return e


def test_marker_frame_places_the_detectors_corners():
    for poster in (POSTER, PosterConfig(center=[-1.0, 2.0, 0.9], yaw=-0.7, size=0.5)):
        R_WT, p_WT = marker_frame(poster)
        np.testing.assert_allclose(R_WT.T @ R_WT, np.eye(3), atol=1e-12)
        assert np.linalg.det(R_WT) == pytest.approx(1.0)
        np.testing.assert_allclose(R_WT[:, 2], [math.cos(poster.yaw), math.sin(poster.yaw), 0.0],
                                   atol=1e-12)  # z: the outward normal
        np.testing.assert_allclose(marker_corners_W(poster), poster.marker_corners_W(),
                                   atol=1e-12)


POSES = [(POSTER, pose_facing(POSTER, d, lat, yo))
         for d, lat, yo in ((1.5, 0.0, 0.0), (2.0, 0.8, 0.2), (3.0, -0.6, -0.25), (4.0, 0.3, 0.1))]
POSES.append((PosterConfig(center=[-1.0, 2.0, 0.5], yaw=-0.7, size=0.5),
              pose_facing(PosterConfig(center=[-1.0, 2.0, 0.5], yaw=-0.7), 2.5, 0.4, -0.1)))


@pytest.mark.parametrize("refine", [True, False])
@pytest.mark.parametrize("poster, pose", POSES)
def test_pose_from_the_exact_corners_is_the_true_pose(poster, pose, refine):
    """The true corners projected from a known pose give the pose back (1e-6 m, 1e-6 rad):
    through PnP alone and through the planar refinement; the PnP camera sits on the planar
    model (no tilt, the CoM height) and the yaw agrees with servo.model.marker_bearing."""
    s = corners_seen(pose, poster)
    m = robot_pose_from_marker(s, poster.marker_size, poster, CAM, H, refine=refine)
    assert isinstance(m, MarkerPose)
    e = pose_error(m.pose, pose)
    assert np.all(np.abs(e) < 1e-6), e
    assert np.all(np.abs(pose_error(m.pnp_pose, pose)) < 1e-6)
    assert m.tilt < 1e-6 and abs(m.height_error) < 1e-6 and m.residual_px < 1e-6
    psi = marker_bearing(s, poster.marker_size, CAM)  # the normal's yaw in the trunk frame
    assert math.remainder(poster.yaw - psi - pose[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-6)


def test_the_pnp_check_shows_a_camera_off_the_model():
    """Corners seen by a camera 5 cm higher than the model's: PnP's camera is 5 cm above
    the model's (height_error), the planar fit leaves a residual."""
    pose = pose_facing(POSTER, 2.5, 0.3, 0.1)
    s = corners_seen(pose, com_height=H + 0.05)
    m = robot_pose_from_marker(s, POSTER.marker_size, POSTER, CAM, H)
    assert m.height_error == pytest.approx(0.05, abs=1e-6)
    assert m.tilt < 1e-6
    assert m.residual_px > 0.1


# Measured (500 draws of 0.2 px corner noise per pose, rms along / across the line of sight,
# yaw; refined planar model | PnP alone):
#   1.5 m: 0.06 / 0.72 cm, 0.24 deg | 0.9 / 1.1 cm, 0.30 deg
#   2 m:   0.08 / 1.3 cm,  0.35 deg | 1.3 / 1.9 cm, 0.45 deg
#   3 m:   0.16 / 3.4 cm,  0.62 deg | 2.7 / 4.8 cm, 0.84 deg
#   4 m:   0.26 / 6.7 cm,  0.94 deg | 4.2 / 11 cm,  1.44 deg
# Along the line of sight the known camera height and pitch make the marker's elevation a
# range measurement; across it, a small marker far away cannot tell a sideways step from a
# turn (the error grows as the distance squared).
@pytest.mark.parametrize("distance, across_cm", [(2.0, 1.3), (3.0, 3.4), (4.0, 6.7)])
def test_corner_noise_error_statistics(distance, across_cm):
    """0.2 px of corner noise: the refined estimate is unbiased, its spread is the covariance
    it reports (NEES ~ 3), across the line of sight as measured above, and it beats PnP
    alone."""
    pose = pose_facing(POSTER, distance, 0.8, 0.2)
    s = corners_seen(pose)
    los = pose[2] - 0.2
    u, v = np.array([math.cos(los), math.sin(los)]), np.array([-math.sin(los), math.cos(los)])
    rng = np.random.default_rng(7)
    n = 200
    errors = {True: [], False: []}
    nees = []
    for _ in range(n):
        sn = s + rng.normal(0.0, 0.2 * PX, s.shape)
        for refine in (True, False):
            m = robot_pose_from_marker(sn, POSTER.marker_size, POSTER, CAM, H, refine=refine,
                                       pixel_sigma=0.2)
            e = pose_error(m.pose, pose)
            errors[refine].append(e)
            if refine:
                nees.append(e @ np.linalg.solve(m.cov, e))
    E, E_pnp = np.array(errors[True]), np.array(errors[False])
    std = np.sqrt(np.diag(m.cov))
    assert np.all(np.abs(E.mean(axis=0)) < 4.0 * std / math.sqrt(n))  # unbiased
    assert 2.5 < np.mean(nees) < 3.5
    along, across = E[:, :2] @ u, E[:, :2] @ v
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    assert rms(along) < 0.005
    assert rms(across) == pytest.approx(across_cm / 100, rel=0.2)
    assert rms(np.hypot(E[:, 0], E[:, 1])) < rms(np.hypot(E_pnp[:, 0], E_pnp[:, 1]))
    assert rms(E[:, 2]) < rms(E_pnp[:, 2])


def render_corners(pose, poster=POSTER):
    """The marker's corners as the detector finds them in the image Drake renders (VTK) from
    the camera of the robot at ``pose`` (None: not found)."""
    from vbdrake.servo.experiment import render_image
    from vbdrake.servo.features import add_poster, detect_corners, features_from_corners

    rgb = render_image(lambda sg: add_poster(sg, poster), *camera_pose(pose[:2], pose[2], CAM, H),
                       CAM)
    corners = detect_corners(rgb, poster.marker_id)
    return None if corners is None else features_from_corners(corners, CAM, poster.marker_size)[0]


# Measured on 18 renders (1.5 to 4 m, straight in front and 0.6 m to either side, yawed
# 0 to 0.2 rad off the line of sight): refined 0.63 cm RMS, 1.8 cm max, 0.11 deg RMS, 0.26 deg
# max; PnP alone 4.3 cm RMS, 17 cm max (a frontal view at 4 m: IPPE's pose tilted 7 deg).
@pytest.mark.parametrize("distance, lateral, yaw_off", [
    (1.5, 0.0, 0.0), (2.5, 0.0, 0.0), (3.0, -0.6, -0.2), (3.5, 0.6, 0.15), (4.0, 0.0, 0.0),
    (4.0, -0.6, -0.2)])
def test_pose_from_rendered_pixels(distance, lateral, yaw_off):
    """The corners the detector finds in Drake's render: the refined pose within 2 cm and
    0.3 deg, with a residual below half a pixel; PnP alone, at 4 m straight in front, over
    10 cm off, and the planar model's residual at its pose says so (over 3 px)."""
    pose = pose_facing(POSTER, distance, lateral, yaw_off)
    s = render_corners(pose)
    assert s is not None
    m = robot_pose_from_marker(s, POSTER.marker_size, POSTER, CAM, H)
    e = pose_error(m.pose, pose)
    assert math.hypot(e[0], e[1]) < 0.02 and abs(e[2]) < math.radians(0.3)
    assert m.residual_px < 0.5
    raw = robot_pose_from_marker(s, POSTER.marker_size, POSTER, CAM, H, refine=False)
    e_raw = pose_error(raw.pose, pose)
    if (distance, lateral) == (4.0, 0.0):
        assert math.hypot(e_raw[0], e_raw[1]) > 0.1 and raw.residual_px > 3.0


# -- the filter --------------------------------------------------------------------------
def measurement(pose, std=(0.03, 0.03, 0.02)):
    return MarkerPose(tuple(float(v) for v in pose), tuple(map(tuple, np.diag(np.square(std)))),
                      0.0, 0.0, 0.0, tuple(float(v) for v in pose))


def test_filter_of_a_standing_robot_is_the_recursive_mean():
    """No process noise, no floor, equal measurement covariances R: after n measurements the
    estimate is their mean and its covariance R / n."""
    f = PoseFilter(LocalizerConfig(process_noise=[0.0] * 3, measurement_floor=[0.0] * 3,
                                   gate=1e9))
    rng = np.random.default_rng(3)
    zs = np.array([2.0, 0.5, 0.3]) + rng.normal(0.0, 1.0, (40, 3)) * [0.03, 0.03, 0.02]
    st = FilterState()
    for k, z in enumerate(zs):
        st = f.predict(st, 0.1)
        st, ok = f.update(st, 0.1 * k, measurement(z))
        assert ok
    np.testing.assert_allclose(st.mean, zs.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(st.P, np.diag(np.square([0.03, 0.03, 0.02])) / len(zs), atol=1e-15)


def test_filter_rejects_an_outlier_and_restarts_after_a_real_jump():
    f = PoseFilter(LocalizerConfig(reset_after=5))
    truth = np.array([2.0, 0.5, 0.3])
    rng = np.random.default_rng(4)
    st = FilterState()
    for k in range(20):
        st = f.predict(st, 0.1)
        st, _ = f.update(st, 0.1 * k, measurement(truth + rng.normal(0, 1, 3) * [0.03, 0.03, 0.02]))
    before = st
    st, ok = f.update(f.predict(st, 0.1), 2.0, measurement(truth + [1.0, 0.0, 0.0]))
    assert not ok and st.rejected == 1 and st.rejected_in_a_row == 1
    assert st.mean == before.mean  # unchanged by the outlier
    st, ok = f.update(f.predict(st, 0.1), 2.1, measurement(truth))
    assert ok and st.rejected_in_a_row == 0
    jumped = truth + [1.0, 0.0, 0.0]  # the robot really is elsewhere (pushed, a wrong start)
    results = []
    for k in range(5):
        st, ok = f.update(f.predict(st, 0.1), 2.2 + 0.1 * k, measurement(jumped))
        results.append(ok)
    assert results == [False] * 4 + [True]
    assert st.resets == 1 and st.mean == tuple(jumped)


def test_filter_follows_a_walking_robot_and_uses_the_velocity_when_given():
    """0.2 m/s with 3 cm measurements every 0.1 s: the constant-position filter tracks with
    a lag of a few centimetres and never rejects; with the velocity input, no lag."""
    rng = np.random.default_rng(5)
    v = np.array([0.2, 0.0, 0.05])
    results = {}
    for with_velocity in (False, True):
        f, st = PoseFilter(), FilterState()
        errs = []
        for k in range(300):
            truth = np.array([0.0, 0.5, 0.0]) + v * 0.1 * k
            st = f.predict(st, 0.1 if k else 0.0, v if with_velocity else None)
            st, _ = f.update(st, 0.1 * k, measurement(truth + rng.normal(0, 1, 3)
                                                      * [0.03, 0.03, 0.02]))
            errs.append(pose_error(st.mean, truth))
        results[with_velocity] = (np.array(errs[50:]), st)
    lagging, st = results[False]
    assert st.rejected == 0
    assert np.mean(lagging[:, 0]) < -0.005  # behind the robot
    assert np.sqrt(np.mean(lagging[:, :2] ** 2)) < 0.04
    ahead, st = results[True]
    assert st.rejected == 0
    assert abs(np.mean(ahead[:, 0])) < 0.004
    assert np.sqrt(np.mean(ahead[:, :2] ** 2)) < np.sqrt(np.mean(lagging[:, :2] ** 2))


def test_filter_wraps_the_yaw():
    f, st = PoseFilter(), FilterState()
    for k, yaw in enumerate([math.pi - 0.01, -math.pi + 0.01] * 5):
        st, ok = f.update(f.predict(st, 0.1), 0.1 * k, measurement([1.0, 0.0, yaw]))
        assert ok
    assert abs(math.remainder(st.mean[2] - math.pi, 2 * math.pi)) < 0.011


def test_estimate_is_valid_within_max_age_of_an_accepted_measurement():
    f = PoseFilter(LocalizerConfig(max_age=1.0))
    st = FilterState()
    assert not f.valid(st, 0.0)
    st, _ = f.update(st, 2.0, measurement([1.0, 0.0, 0.0]))
    assert f.valid(st, 2.0) and f.valid(st, 3.0) and not f.valid(st, 3.1)


def test_bad_localizer_config_is_a_clear_error():
    with pytest.raises(ValueError, match="process_noise"):
        PoseFilter(LocalizerConfig(process_noise=[0.1, 0.1]))
    with pytest.raises(ValueError, match="gate"):
        PoseFilter(LocalizerConfig(gate=0.0))


# -- the LeafSystem ----------------------------------------------------------------------
def walk(t):
    """The robot walking towards the poster, 0.1 m/s along x."""
    return np.array([1.0 + 0.1 * t, 0.2, 0.05])


OCCLUDED = (3.0, 4.5)


class SyntheticFeatures(LeafSystem):
    """The FeatureEstimator's ``markers`` (a MarkerDetections of the poster's marker) of the
    robot walking :func:`walk`: the true corners with 0.2 px of noise (seeded per sample),
    lost while OCCLUDED."""

    def __init__(self, period=0.1, seed=0):
        super().__init__()
        self.period, self.seed = period, seed
        none = MarkerDetections.none([POSTER.marker_id])
        self._x = self.DeclareDiscreteState(none.as_vector())
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclareAbstractOutputPort(
            "markers", lambda: Value[object](none),
            lambda context, out: out.set_value(MarkerDetections.from_vector(
                context.get_discrete_state(self._x).get_value())))

    def _sample(self, context, discrete_state):
        t = context.get_time()
        x = discrete_state.get_mutable_vector(self._x)
        if OCCLUDED[0] <= t + 1e-9 < OCCLUDED[1]:
            x.SetFromVector(MarkerDetections.none([POSTER.marker_id]).as_vector())
            return
        k = int(round(t / self.period))
        s = corners_seen(walk(t)) + np.random.default_rng((self.seed, k)).normal(
            0.0, 0.2 * PX, (4, 2))
        x.SetFromVector(MarkerDetections([POSTER.marker_id], [s], [True]).as_vector())


def localizer_diagram(velocity=False):
    b = DiagramBuilder()
    feats = b.AddNamedSystem("features", SyntheticFeatures())
    loc = b.AddNamedSystem("localizer", LandmarkLocalizer(POSTER, CAM, H, period=0.1,
                                                          offset=0.01))
    b.Connect(feats.get_output_port(), loc.GetInputPort("markers"))
    if velocity:
        v = b.AddSystem(ConstantVectorSource([0.1, 0.0, 0.0]))
        b.Connect(v.get_output_port(), loc.GetInputPort("velocity"))
    logs = {k: LogVectorOutput(loc.GetOutputPort(k), b, 0.1) for k in ("pose", "valid")}
    return b.Build(), loc, logs


def simulate(diagram, loc, logs, t_end=8.0):
    context = diagram.CreateDefaultContext()
    Simulator(diagram, context).AdvanceTo(t_end)
    est = loc.GetOutputPort("estimate").Eval(loc.GetMyContextFromRoot(context))
    log = {k: lg.FindLog(context) for k, lg in logs.items()}
    return est, log["pose"].sample_times(), log["pose"].data(), log["valid"].data()[0]


def test_localizer_in_a_diagram_tracks_the_walk_and_flags_the_occlusion():
    """Synthetic features of the robot walking 1.9 to 3 m from the poster: invalid before the
    first image, then within 5 cm and 1.5 deg of the truth (the filter lags the walk by
    about a period); invalid from max_age after the target is hidden until it is back;
    with the velocity input, closer; two fresh contexts give identical results."""
    diagram, loc, logs = localizer_diagram()
    est, t, pose, valid = simulate(diagram, loc, logs)
    assert isinstance(est, PoseEstimate) and est.valid
    assert est.rejected == 0
    assert est.accepted == 80 - 15  # every image but the 15 hidden ones
    assert (est.x, est.y, est.yaw) == tuple(pose[:, -1])
    t = np.round(t, 6)
    assert valid[t == 0.0][0] == 0.0
    seen = (t > 0.0) & ~((t > OCCLUDED[0] + 1.0) & (t <= OCCLUDED[1]))
    assert np.all(valid[seen] == 1.0) and np.all(valid[~seen] == 0.0)
    # the estimate at t is from the images up to t - 0.1 + 0.01 (the last one at kT - 0.09)
    truth = np.array([walk(ti - 0.1) for ti in t]).T
    ok = seen & ((t < OCCLUDED[0]) | (t > OCCLUDED[1] + 1.0)) & (t > 1.0)
    err = pose[:, ok] - truth[:, ok]
    assert np.max(np.hypot(err[0], err[1])) < 0.05
    assert np.max(np.abs(err[2])) < math.radians(1.5)
    again = simulate(diagram, loc, logs)
    assert again[0] == est
    np.testing.assert_array_equal(again[2], pose)
    # with the robot's velocity the filter does not lag
    d2, l2, g2 = localizer_diagram(velocity=True)
    _, _, pose_v, _ = simulate(d2, l2, g2)
    err_v = pose_v[:, ok] - truth[:, ok]
    assert abs(np.mean(err_v[0])) < abs(np.mean(err[0]))


def test_localizer_outputs_do_not_feed_through_and_bad_inputs_are_refused():
    loc = LandmarkLocalizer(POSTER, CAM, H)
    for i in range(loc.num_input_ports()):
        for o in range(loc.num_output_ports()):
            assert not loc.HasDirectFeedthrough(i, o)
    context = loc.CreateDefaultContext()
    s = corners_seen(pose_facing(POSTER, 2.0))
    s[1, 1] = np.nan
    loc.GetInputPort("markers").FixValue(context, MarkerDetections([POSTER.marker_id], [s],
                                                                   [True]))
    with pytest.raises(ValueError, match="markers"):
        Simulator(loc, context).AdvanceTo(0.05)  # the update at t = 0
    with pytest.raises(ValueError, match="com_height"):
        LandmarkLocalizer(POSTER, CAM, -1.0)


# -- a pillar's faces seen together ------------------------------------------------------
def pillar_and_pose(rho, off_deg, pillar=None):
    """The mission's pillar (at the origin unless given) and the robot ``rho`` m from its
    axis, at ``off_deg`` from the first face's normal, facing the axis."""
    from vbdrake.mission.config import Pillar

    pillar = pillar or Pillar(center=[0.0, 0.0])
    a = pillar.yaw + math.radians(off_deg)
    p = np.asarray(pillar.center) + rho * np.array([math.cos(a), math.sin(a)])
    return pillar, np.array([p[0], p[1], a + math.pi])


def faces_seen(pillar, pose, cam=CAM):
    """marker id -> corners (4, 2) of the faces whose front the camera sees (the face's
    normal towards the camera), each inside the image."""
    R, p = camera_pose(pose[:2], pose[2], cam, H)
    out = {}
    for face in pillar.faces():
        n = np.array([math.cos(face.yaw), math.sin(face.yaw), 0.0])
        if n @ (p - np.asarray(face.center)) <= 0:
            continue
        s, Z = project(face.marker_corners_W(), R, p)
        x0, x1, y0, y1 = image_bounds(cam, 0.0)
        if np.all(Z > 0) and np.all((s[:, 0] > x0) & (s[:, 0] < x1) & (s[:, 1] > y0)
                                    & (s[:, 1] < y1)):
            out[face.marker_id] = s
    return out


@pytest.mark.parametrize("rho, off_deg", [(2.0, 0.0), (2.5, 30.0), (3.0, 45.0), (1.6, 135.0)])
def test_pose_from_the_faces_seen_is_the_true_pose(rho, off_deg):
    from vbdrake.mission.localizer import robot_pose_from_markers

    pillar, pose = pillar_and_pose(rho, off_deg)
    seen = faces_seen(pillar, pose)
    rows = len(pillar.marker_rows)  # a marker per row on each face seen
    assert len(seen) == rows * (1 if off_deg % 90 == 0 else 2)
    faces = {f.marker_id: f for f in pillar.faces()}
    m = robot_pose_from_markers(seen, faces, CAM, H)
    assert np.all(np.abs(pose_error(m.pose, pose)) < 1e-6)
    assert m.residual_px < 1e-6
    assert robot_pose_from_markers({}, faces, CAM, H) is None
    assert robot_pose_from_markers({49: next(iter(seen.values()))}, faces, CAM, H) is None


def test_two_faces_pin_the_sideways_error_one_far_marker_leaves():
    """At 3.2 m, 40 deg off the first face (both faces in view, both rows), 0.3 px of corner
    noise: across the line of sight the four markers together are more than twice as
    precise as the more frontal face's lower one alone (measured, 200 draws: 0.96 against
    2.1 cm RMS); unbiased."""
    from vbdrake.mission.localizer import robot_pose_from_markers

    pillar, pose = pillar_and_pose(3.2, 40.0)
    faces = {f.marker_id: f for f in pillar.faces()}
    seen = faces_seen(pillar, pose)
    assert len(seen) == 2 * len(pillar.marker_rows)
    frontal = pillar.ids[0]
    los = pose[:2] - np.asarray(pillar.center)
    across = np.array([-los[1], los[0]]) / np.linalg.norm(los)
    rng = np.random.default_rng(7)
    both, one = [], []
    for _ in range(200):
        noisy = {i: s + rng.normal(0.0, 0.3 * PX, s.shape) for i, s in seen.items()}
        both.append(robot_pose_from_markers(noisy, faces, CAM, H).pose)
        one.append(robot_pose_from_markers({frontal: noisy[frontal]}, faces, CAM, H).pose)
    e_both = np.array([pose_error(p, pose) for p in both])
    e_one = np.array([pose_error(p, pose) for p in one])
    rms_both = math.sqrt(np.mean((e_both[:, :2] @ across) ** 2))
    rms_one = math.sqrt(np.mean((e_one[:, :2] @ across) ** 2))
    assert rms_both < 0.5 * rms_one, (rms_both, rms_one)
    assert abs(np.mean(e_both[:, :2] @ across)) < 3 * rms_both / math.sqrt(200) + 1e-3


def render_pillar(pillar, pose):
    """The camera's image of the pillar (Drake's renderer) at ``pose``: marker id -> detected
    corners (normalized)."""
    from vbdrake.mission.landmark import add_pillar
    from vbdrake.servo.experiment import render_image
    from vbdrake.servo.features import detect_markers, normalized_corners

    rgb = render_image(lambda sg: add_pillar(None, sg, pillar),
                       *camera_pose(pose[:2], pose[2], CAM, H), CAM)
    return {i: normalized_corners(c, CAM) for i, c in detect_markers(rgb).items()}


@pytest.mark.parametrize("rho, off_deg", [(1.5, 0.0), (2.5, 30.0), (2.5, 45.0), (3.5, 50.0)])
def test_the_rendered_pillar_is_seen_round_it_and_gives_the_pose(rho, off_deg):
    """Drake's render of the mission's pillar: its faces are found from head on to 50 deg off
    the first face (the first face within 45 deg, or the next one), the pose within 3 cm
    and 1 deg."""
    from vbdrake.mission.localizer import robot_pose_from_markers

    pillar, pose = pillar_and_pose(rho, off_deg)
    seen = render_pillar(pillar, pose)
    frontal = pillar.ids[int(round(off_deg / 90.0)) % 4]  # within 45 deg of its normal
    assert frontal in seen and set(seen) <= set(faces_seen(pillar, pose))
    m = robot_pose_from_markers(seen, {f.marker_id: f for f in pillar.faces()}, CAM, H)
    e = pose_error(m.pose, pose)
    assert math.hypot(e[0], e[1]) < 0.03 and abs(e[2]) < math.radians(1.0)


def test_an_image_is_measured_once_however_often_the_localizer_runs():
    """Markers of one image (their time t) read by a localizer running five times faster
    than the camera: one measurement, then the estimate is predicted only; a second image
    (a new t) is measured again."""
    loc = LandmarkLocalizer(POSTER, CAM, H, period=0.1)
    context = loc.CreateDefaultContext()
    s = corners_seen(pose_facing(POSTER, 2.0))
    port = loc.GetInputPort("markers")
    port.FixValue(context, MarkerDetections([POSTER.marker_id], [s], [True], 0.0))
    sim = Simulator(loc, context)
    sim.AdvanceTo(0.45)
    est = loc.GetOutputPort("estimate").Eval(context)
    assert est.accepted == 1 and est.valid
    port.FixValue(context, MarkerDetections([POSTER.marker_id], [s], [True], 0.5))
    sim.AdvanceTo(0.95)
    assert loc.GetOutputPort("estimate").Eval(context).accepted == 2
