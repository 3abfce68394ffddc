"""The reconstruction's math against closed forms (thesis 6.2): pixel geometry, eq. 6.1 maps,
the fusion's running average, the raycast of a plane and a sphere (eq. 6.2-6.3), point-to-
plane ICP on a known rigid motion (eq. 6.4-6.6), the height map and the surface-nets mesh,
stereo depth, and the rejection of bad frames."""

import math

import numpy as np
import pytest

from vbdrake.perception import icp, mesh, scenes, stereo as st, tsdf

INTR = st.Intrinsics.from_fov(160, 120, math.radians(45.0))


def look_down(height=1.0, x=0.0, pitch_deg=90.0):
    """X_WC of a camera at (x, 0, height) looking along +x pitched down by pitch_deg."""
    p = math.radians(pitch_deg)
    z_C = np.array([math.cos(p), 0.0, -math.sin(p)])
    x_C = np.array([0.0, -1.0, 0.0])
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x_C, np.cross(z_C, x_C), z_C])
    X[:3, 3] = [x, 0.0, height]
    return X


def plane_depth(intr, z0):
    """A fronto-parallel plane at depth z0 (camera frame)."""
    return np.full((intr.height, intr.width), z0, np.float32)


def test_intrinsics_pixel_centres_and_levels():
    k = st.Intrinsics.from_fov(640, 480, math.radians(45.0))
    assert k.fx == pytest.approx(240 / math.tan(math.radians(22.5)))
    assert (k.cx, k.cy) == (319.5, 239.5)  # Drake's principal point minus half a pixel
    k1 = k.at_level(1)
    # Pixel (i, j) of level 1 covers pixels 2i, 2i+1: its centre is at 2i + 0.5 of level 0.
    ray0 = ((2 * 7 + 0.5) - k.cx) / k.fx
    ray1 = (7 - k1.cx) / k1.fx
    assert ray1 == pytest.approx(ray0)
    assert k.camera_info().center_x() == 320.0


def test_vertex_and_normal_maps_of_a_tilted_plane():
    # Plane n . p = c in the camera frame; depth along each pixel ray in closed form.
    n = np.array([0.0, -0.6, -0.8])
    c = -1.5
    r = INTR.rays()
    D = (c / (r @ n)).astype(np.float32)
    V = tsdf.vertex_map(D, INTR)  # eq. 6.1
    assert np.allclose(V @ n, c, atol=1e-5)
    N = tsdf.normal_map(V)
    inner = N[1:-1, 1:-1].reshape(-1, 3)
    assert np.allclose(inner, n, atol=1e-4)  # faces the camera: n . V < 0
    w = tsdf.incidence_weight(V, N)
    cos = -(r @ n) / np.linalg.norm(r, axis=2)
    assert np.allclose(w[1:-1, 1:-1], (cos / D)[1:-1, 1:-1], rtol=1e-4)


def test_fusion_of_a_plane_is_the_truncated_projective_distance_and_averages():
    X = np.eye(4)  # camera at the origin looking along +z
    vol = tsdf.TsdfVolume([-0.3, -0.3, 0.8], [0.3, 0.3, 1.2], 0.01, 0.03)
    vol.integrate(plane_depth(INTR, 1.0), INTR, X)
    nz, ny, nx = vol.tsdf.shape
    k = np.argwhere(np.isfinite(vol.tsdf))
    z = vol.origin[2] + 0.01 * k[:, 0]
    assert len(k) > 1000
    # F_D = clip((D - z) / mu, -1, 1), and only eta >= -mu is fused
    assert np.allclose(vol.tsdf[tuple(k.T)], np.clip((1.0 - z) / 0.03, -1, 1), atol=1e-5)
    assert np.all(z <= 1.0 + 0.03 + 1e-9)
    # A second frame with another depth and weight 3: the weighted running average.
    w = np.full((INTR.height, INTR.width), 3.0, np.float32)
    W1 = vol.weight.copy()
    F1 = vol.tsdf.copy()
    vol.integrate(plane_depth(INTR, 1.01), INTR, X, weights=w)
    both = (W1 > 0) & (vol.weight > W1)
    z = vol.origin[2] + 0.01 * np.argwhere(both)[:, 0]
    f2 = np.clip((1.01 - z) / 0.03, -1, 1)
    expected = (W1[both] * F1[both] + 3.0 * f2) / (W1[both] + 3.0)
    assert np.allclose(vol.tsdf[both], expected, atol=1e-5)
    assert np.allclose(vol.weight[both], W1[both] + 3.0)


def test_fusion_covers_the_band_and_keeps_depth_edges():
    # Every voxel within the band D - mu .. D + mu of a fronto-parallel plane, seen inside the
    # image, is fused: the candidate blocks (every 4th pixel's ray) miss none of them.
    X = np.eye(4)
    vol = tsdf.TsdfVolume([-0.3, -0.3, 0.8], [0.3, 0.3, 1.2], 0.01, 0.03)
    vol.integrate(plane_depth(INTR, 1.0), INTR, X)
    nz, ny, nx = vol.tsdf.shape
    iz, iy, ix = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    p = vol.origin + 0.01 * np.stack([ix, iy, iz], -1)
    u = INTR.fx * p[..., 0] / p[..., 2] + INTR.cx
    v = INTR.fy * p[..., 1] / p[..., 2] + INTR.cy
    seen = (u >= 0) & (v >= 0) & (u < INTR.width - 1) & (v < INTR.height - 1)
    band = seen & (np.abs(p[..., 2] - 1.0) < 0.03 - 1e-6)
    assert band.sum() > 5000 and np.isfinite(vol.tsdf[band]).all()
    # A step from 1.0 m (left half) to 1.1 m: no voxel takes a blend of the two depths (the
    # nearest pixel's depth at the edge), so F stays that of one of the two planes.
    D = plane_depth(INTR, 1.0)
    D[:, INTR.width // 2:] = 1.1
    vol = tsdf.TsdfVolume([-0.3, -0.3, 0.8], [0.3, 0.3, 1.2], 0.01, 0.03)
    vol.integrate(D, INTR, X)
    k = np.argwhere(np.isfinite(vol.tsdf))
    z = vol.origin[2] + 0.01 * k[:, 0]
    F = vol.tsdf[tuple(k.T)]
    off = np.minimum(np.abs(F - np.clip((1.0 - z) / 0.03, -1, 1)),
                     np.abs(F - np.clip((1.1 - z) / 0.03, -1, 1)))
    assert off.max() < 1e-5


def test_depth_pyramid_is_the_block_mean_within_three_sigma():
    d = np.array([[1.00, 1.02, np.nan, 2.0],
                  [1.50, np.nan, 2.2, 2.08],
                  [np.nan, np.nan, 3.0, 3.0],
                  [np.nan, np.nan, 3.0, 3.2]], np.float32)
    h = tsdf.downsample_depth(d, sigma_depth=0.03)  # within 9 cm of the first known pixel
    assert h[0, 0] == pytest.approx(1.01) and h[0, 1] == pytest.approx(2.04)
    assert np.isnan(h[1, 0]) and h[1, 1] == pytest.approx(3.0)
    assert tsdf.downsample_depth(d, sigma_depth=np.inf)[0, 0] == pytest.approx(3.52 / 3)
    # Holes take the coarser levels' means (ray seeds only): a hole of 6x6 pixels in a ramp
    # gets the mean of the known pixels of the block around it, the known pixels stay.
    ramp = np.tile(np.linspace(1.0, 2.0, 16, dtype=np.float32), (16, 1))
    holed = ramp.copy()
    holed[4:10, 4:10] = np.nan
    filled = tsdf.fill_holes(holed)
    assert np.array_equal(filled[~np.isnan(holed)], ramp[~np.isnan(holed)])
    assert np.isfinite(filled).all()
    assert np.abs(filled - ramp).max() < 4.5 / 15  # within half the 8-px block of the level


def test_raycast_of_a_fused_plane_and_sphere():
    # Floor seen from 1 m above at 60 deg pitch: depth of the plane z = 0 in closed form.
    X = look_down(1.0, 0.0, 60.0)
    D = scenes.render_depth([], INTR, X)
    vol = tsdf.TsdfVolume([0.2, -1.0, -0.1], [2.5, 1.0, 0.1], 0.01, 0.03)
    for _ in range(2):
        vol.integrate(D, INTR, X)
    pred = vol.raycast(INTR, X, D + 0.01)  # seeds 1 cm off: the march finds the crossing
    ok = np.isfinite(pred.depth)
    assert ok.mean() > 0.6
    assert np.abs(pred.depth[ok] - D[ok]).max() < 1e-3  # eq. 6.3
    assert np.abs(pred.vertices[ok][:, 2]).max() < 1e-3
    assert np.allclose(pred.normals[ok], [0, 0, 1], atol=2e-2)  # eq. 6.2
    # A sphere of radius 0.3 m at 1.2 m: closed-form depth per pixel.
    c, R = np.array([0.0, 0.0, 1.2]), 0.3
    r = INTR.rays().reshape(-1, 3).astype(np.float64)
    a = np.sum(r * r, 1)
    b = -2 * r @ c
    disc = b * b - 4 * a * (c @ c - R * R)
    t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    Ds = np.where(disc > 0, t, np.nan).reshape(INTR.height, INTR.width).astype(np.float32)
    vol = tsdf.TsdfVolume([-0.5, -0.5, 0.7], [0.5, 0.5, 1.6], 0.01, 0.03)
    vol.integrate(Ds, INTR, np.eye(4))
    pred = vol.raycast(INTR, np.eye(4), Ds)
    ok = np.isfinite(pred.depth)
    assert ok.sum() > 0.6 * np.isfinite(Ds).sum()  # the silhouette band of a few voxels is lost
    rad = np.linalg.norm(pred.vertices[ok] - c, axis=1)
    assert np.abs(rad - R).max() < 2e-3
    radial = (pred.vertices[ok] - c) / rad[:, None]
    assert np.median(np.sum(radial * pred.normals[ok], 1)) > 0.995


def test_se3_exp_and_point_to_plane_solution():
    th = 0.3
    T = icp.se3_exp([0, 0, th, 1, 2, 3])
    assert np.allclose(T[:3, :3], [[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    assert np.allclose(T[:3, 3], [1, 2, 3])
    # Three orthogonal planes pinned by points: a small known motion is the exact solution
    # of the linearized system (eq. 6.4-6.6) up to second order.
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (3, 600)).astype(np.float32)
    n = np.zeros((3, 600), np.float32)
    for k in range(3):
        n[k, 200 * k:200 * (k + 1)] = 1.0
        q[k, 200 * k:200 * (k + 1)] = 0.0
    x_true = np.array([0.0, 0.0, 0.0, 0.01, -0.02, 0.005])
    p = q - x_true[3:, None].astype(np.float32)  # the source shifted back: G x = t
    A, b, _ = icp.point_to_plane_system(p, q, n)
    assert np.allclose(icp.solve_increment(A, b), x_true, atol=1e-6)


def _box_scene():
    return [scenes.SceneBox((1.6, 0.25, 0.08), (0.3, 0.2, 0.16), 0.4),
            scenes.SceneBox((1.9, -0.3, 0.1), (0.25, 0.25, 0.2), -0.3),
            scenes.SceneBox((2.2, 0.1, 0.05), (0.2, 0.3, 0.1), 1.0)]


def _maps(depth, intr, levels=3):
    kf = tsdf.KinectFusion(intr, None, np.eye(4), track_level=0, levels=levels)
    return kf.preprocess(depth)[1], kf.intrinsics


def test_icp_recovers_a_known_rigid_motion():
    intr = st.Intrinsics.from_fov(320, 240, math.radians(45.0))
    boxes = _box_scene()
    X_WM = look_down(1.4, 0.0, 40.0)
    dT = icp.se3_exp([0.004, -0.006, 0.02, 0.03, -0.02, 0.01])  # 2 deg, 4 cm
    X_WC = dT @ X_WM
    model_maps, intrs = _maps(scenes.render_depth(boxes, intr, X_WM), intr)
    model = [(V @ X_WM[:3, :3].T + X_WM[:3, 3], N @ X_WM[:3, :3].T) for V, N in model_maps]
    src, _ = _maps(scenes.render_depth(boxes, intr, X_WC), intr)
    res = icp.icp_frame_to_model(src, model, intrs, X_WM, X_WM, (6, 6, 12))
    assert res.converged, res.reason
    err = np.linalg.inv(X_WC) @ res.X_WC
    assert np.linalg.norm(err[:3, 3]) < 1e-3
    assert math.acos(min(1.0, (np.trace(err[:3, :3]) - 1) / 2)) < math.radians(0.05)
    # A floor alone fixes z, roll and pitch only: the damped solve keeps x, y and yaw near the
    # initial guess (the 36 mm of horizontal motion it cannot see are not chased).
    X_WC = icp.se3_exp([0, 0, 0, 0.03, -0.02, 0.01]) @ X_WM
    src_f, _ = _maps(scenes.render_depth([], intr, X_WC), intr)
    mf, _ = _maps(scenes.render_depth([], intr, X_WM), intr)
    model_f = [(V @ X_WM[:3, :3].T + X_WM[:3, 3], N @ X_WM[:3, :3].T) for V, N in mf]
    res = icp.icp_frame_to_model(src_f, model_f, intrs, X_WM, X_WM, (6, 6, 12))
    assert res.converged
    assert res.X_WC[2, 3] == pytest.approx(X_WC[2, 3], abs=1e-3)
    assert np.linalg.norm(res.X_WC[:2, 3] - X_WM[:2, 3]) < 8e-3
    assert np.allclose(res.X_WC[:3, :3], X_WM[:3, :3], atol=2e-3)


def test_icp_sums_are_the_normal_equations_of_the_projective_pairs():
    # One pass of the compiled association and accumulation gives the normal equations of
    # eq. 6.5-6.6 (and, with the normal-space weights, the weighted ones) over the projective
    # pairs, here formed in float64 from a pose 2 cm and 1 deg off the model's.
    intr = st.Intrinsics.from_fov(320, 240, math.radians(45.0))
    X_WM = look_down(1.4, 0.0, 40.0)
    X_WC = icp.se3_exp([0.01, -0.01, 0.005, 0.02, -0.01, 0.005]) @ X_WM
    maps, _ = _maps(scenes.render_depth(_box_scene(), intr, X_WM), intr, levels=1)
    V, N = maps[0]
    mV = (V @ X_WM[:3, :3].T + X_WM[:3, 3]).astype(np.float32)
    mN = (N @ X_WM[:3, :3].T).astype(np.float32)
    src, _ = _maps(scenes.render_depth(_box_scene(), intr, X_WC), intr, levels=1)
    known = np.isfinite(src[0][0][..., 0]) & np.isfinite(src[0][1][..., 0])
    V_C = np.ascontiguousarray(src[0][0][known].T)
    N_C = np.ascontiguousarray(src[0][1][known].T)
    max_d, max_a = 0.1, math.radians(20)
    M, count = icp.associate_accumulate(V_C, N_C, X_WC, np.linalg.inv(X_WM), intr.fx, intr.fy,
                                        intr.cx, intr.cy, mV, mN, max_d ** 2, math.cos(max_a))
    # The pairs: p_W = X_WC V_C projected into the model camera, its nearest pixel's q, n.
    p = X_WC[:3, :3] @ V_C + X_WC[:3, 3:]
    n_W = X_WC[:3, :3] @ N_C
    p_M = np.linalg.inv(X_WM)[:3] @ np.vstack([p, np.ones(p.shape[1])])
    u = np.rint(intr.fx * p_M[0] / p_M[2] + intr.cx)
    v = np.rint(intr.fy * p_M[1] / p_M[2] + intr.cy)
    ok = (p_M[2] > 0) & (u >= 0) & (v >= 0) & (u < intr.width) & (v < intr.height)
    q = np.full_like(p, np.nan)
    n = np.full_like(p, np.nan)
    q[:, ok] = mV[v[ok].astype(int), u[ok].astype(int)].T
    n[:, ok] = mN[v[ok].astype(int), u[ok].astype(int)].T
    with np.errstate(invalid="ignore"):
        good = (np.sum((p - q) ** 2, 0) <= max_d ** 2) & (np.sum(n_W * n, 0) >= math.cos(max_a))
    p, q, n = p[:, good], q[:, good], n[:, good]
    assert count.sum() == p.shape[1] > 10000 and count.min() > 0
    assert abs(count.sum() - icp.associate(V_C, N_C, X_WC, mV, mN, X_WM, intr, max_d,
                                           max_a)[0].shape[1]) < 1e-3 * count.sum()
    J = np.vstack([np.cross(p.T, n.T).T, n])
    r = np.sum((q - p) * n, 0)
    for w, wk in ((np.ones(p.shape[1]), np.ones(3)),
                  (icp.normal_space_weights(n), icp.class_weights(count))):
        S = np.tensordot(wk, M, axes=1)
        assert np.allclose(S[:6, :6], (J * w) @ J.T, rtol=1e-9)
        assert np.allclose(S[:6, 6], (J * w) @ r, rtol=1e-9, atol=1e-12)
    assert M[:, 6, 6].sum() == pytest.approx(r @ r, rel=1e-9)


def test_icp_rejects_a_diverging_alignment():
    intr = st.Intrinsics.from_fov(320, 240, math.radians(45.0))
    X_WM = look_down(1.4, 0.0, 40.0)
    model_maps, intrs = _maps(scenes.render_depth(_box_scene(), intr, X_WM), intr)
    model = [(V @ X_WM[:3, :3].T + X_WM[:3, 3], N @ X_WM[:3, :3].T) for V, N in model_maps]
    # A wall 0.5 m in front of the camera: nothing of it matches the model.
    wall, _ = _maps(plane_depth(intr, 0.5), intr)
    res = icp.icp_frame_to_model(wall, model, intrs, X_WM, X_WM)
    assert not res.converged
    assert np.array_equal(res.X_WC, X_WM)


def test_rejected_frames_leave_the_model_unchanged():
    intr = st.Intrinsics.from_fov(320, 240, math.radians(45.0))
    boxes = _box_scene()
    X0 = look_down(1.4, 0.0, 40.0)
    vol = tsdf.TsdfVolume([0.5, -1.0, -0.1], [3.5, 1.0, 0.4], 0.01, 0.03)
    kf = tsdf.KinectFusion(intr, vol, X0)
    assert kf.process(scenes.render_depth(boxes, intr, X0)).accepted
    before = (vol.tsdf.copy(), vol.weight.copy(), kf.X_WC.copy(), kf.prediction.depth.copy())
    for bad in (np.full((240, 320), np.nan, np.float32), plane_depth(intr, 0.5)):
        res = kf.process(bad)
        assert not res.accepted and res.reason != "ok"
        assert np.array_equal(vol.tsdf, before[0], equal_nan=True)
        assert np.array_equal(vol.weight, before[1])
        assert np.array_equal(kf.X_WC, before[2]) and np.array_equal(res.X_WC, before[2])
        assert np.array_equal(kf.prediction.depth, before[3], equal_nan=True)
    assert "no valid depth" in kf.process(np.full((240, 320), np.nan, np.float32)).reason
    assert kf.rejected == 3
    # ... and tracking goes on from there.
    X1 = icp.se3_exp([0, 0, 0, 0.02, 0.005, 0]) @ X0
    res = kf.process(scenes.render_depth(boxes, intr, X1))
    assert res.accepted
    assert np.linalg.norm(res.X_WC[:3, 3] - X1[:3, 3]) < 2e-3


def test_heightmap_recovers_steps():
    vol = tsdf.TsdfVolume([0.0, -0.3, -0.1], [1.2, 0.3, 0.5], 0.01, 0.03)
    nx, ny, nz = vol.shape
    x = vol.origin[0] + 0.01 * np.arange(nx)
    z = vol.origin[2] + 0.01 * np.arange(nz)
    height = np.where(x < 0.4, 0.0, np.where(x < 0.8, 0.137, 0.262))  # two steps
    F = np.clip((z[:, None, None] - height[None, None, :]) / 0.03, -1, 1)
    vol.tsdf[:] = np.broadcast_to(F, vol.tsdf.shape)
    vol.weight[:] = 10.0
    hx, hy, hz = vol.heightmap(0.02)
    assert hz.shape == (len(hy), len(hx))
    for lo_, hi_, h in ((0.05, 0.35, 0.0), (0.45, 0.75, 0.137), (0.85, 1.15, 0.262)):
        sel = (hx > lo_) & (hx < hi_)
        assert np.allclose(hz[:, sel], h, atol=1e-4)
    vol.weight[:, :, : nx // 2] = 0.0  # unknown half
    hx, hy, hz = vol.heightmap(0.02, min_weight=1.0)
    assert np.all(np.isnan(hz[:, hx < 0.5]))


def test_surface_nets_plane_sphere_and_ply(tmp_path):
    v, n = 0.01, 40
    g = np.arange(n) * v - 0.2
    Z, Y, X = np.meshgrid(g, g, g, indexing="ij")
    F = np.sqrt(X ** 2 + Y ** 2 + Z ** 2) - 0.13  # positive outside
    V, T = mesh.surface_nets(F, np.ones_like(F, bool), np.array([-0.2] * 3), v)
    assert np.abs(np.linalg.norm(V, axis=1) - 0.13).max() < 5e-4
    nrm = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    assert np.mean(np.sum(nrm * V[T].mean(1), 1) > 0) > 0.95  # toward F > 0
    Vp, Tp = mesh.surface_nets(Z - 0.0317, np.ones_like(F, bool), np.array([-0.2] * 3), v)
    assert np.abs(Vp[:, 2] - 0.0317).max() < 1e-12  # a plane's vertices lie on it exactly
    mesh.write_ply(tmp_path / "s.ply", V, T)
    V2, T2 = mesh.read_ply(tmp_path / "s.ply")
    assert np.allclose(V2, V, atol=1e-6) and np.array_equal(T2, T)


def test_stereo_depth_and_block_matching_bias():
    import cv2

    d = np.array([[np.nan, 40.0, 80.0]], np.float32)
    z = st.depth_from_disparity(d, 500.0, 0.14)
    assert np.isnan(z[0, 0]) and z[0, 1] == pytest.approx(500 * 0.14 / 40)
    # Textured pairs shifted by exactly 24 + k/8 px: OpenCV's BM rounds its sub-pixel
    # disparity up by half a 1/16 step on average (+0.03 px); compute_disparity removes it.
    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (240, 420)).astype(np.float32), (0, 0), 1.2)
    left = np.clip(tex[:, 50:370], 0, 255).astype(np.uint8)
    m = st.make_matcher("bm", 9, 16, 32)
    errors = []
    for shift in 24.0 + np.arange(8) / 8:
        M = np.float32([[1, 0, 50 + shift], [0, 1, 0]])
        right = np.clip(cv2.warpAffine(tex, M, (320, 240), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP),
                        0, 255).astype(np.uint8)
        disp = st.compute_disparity(m, left, right, 16)
        ok = np.isfinite(disp)
        assert ok.mean() > 0.5
        e = disp[ok] - shift
        errors.append(np.mean(e[np.abs(e) < 1]))
    assert abs(np.mean(errors)) < 0.01
    assert abs(np.mean(errors) + st.BM_ROUNDING_BIAS) > 0.02  # the raw output's bias
    shift = 24.875
    true = np.full(disp.shape, 500 * 0.14 / shift, np.float32)
    bad, density = st.bad_pixel_rate(disp, true, 500.0, 0.14)
    assert bad < 0.02 and density == pytest.approx(ok.mean())
    edges = st.remove_depth_edges(np.array([[1.0, 1.0, 2.0, 2.0]] * 3, np.float32))
    assert np.isnan(edges[1, 1]) and np.isnan(edges[1, 2])


def test_scene_ground_truth():
    b = scenes.SceneBox((1.0, 0.0, 0.1), (0.4, 0.2, 0.2), math.radians(30))
    assert scenes.scene_signed_distance([[1.0, 0.0, 0.5]], [b])[0] == pytest.approx(0.3)
    assert scenes.scene_signed_distance([[3.0, 0.0, 0.25]], [b])[0] == pytest.approx(0.25)
    P, N = scenes.sample_scene_surface([b], (0.0, 2.0), (-1.0, 1.0), 0.02)
    assert np.abs(scenes.scene_signed_distance(P, [b])).max() < 1e-9
    # The floor under the box is not exposed; the box's top is.
    under = (np.abs(P[:, 2]) < 1e-9) & (scenes.box_signed_distance(P + [0, 0, 1e-3], b) < 0)
    assert not under.any()
    assert np.any(np.isclose(P[:, 2], 0.2) & np.isclose(N[:, 2], 1.0))
