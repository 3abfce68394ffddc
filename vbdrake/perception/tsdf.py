"""KinectFusion's maps and volume (thesis ch. 6.2, Newcombe et al. 2011), in numpy, with the
per-pixel, per-voxel and per-ray loops compiled by numba (cached on disk; benchmarks/README.md
has the measurements that chose it over numpy and OpenCV primitives).

Depth maps are camera z-depth in metres (float32, NaN where unknown). Vertex and normal maps
are (H, W, 3) float32 arrays, NaN where unknown. Frames: W world, C camera (Drake's
convention, +z optical axis); ``X_WC`` is a 4x4 pose.

The TSDF F (units of the truncation mu, in [-1, 1]) is positive in front of the surface (free
space) and negative behind it, so that a visible surface is a + to - crossing along a ray
(6.2.3); the formula of 6.2.2 is written with the opposite sign inside Psi, a known misprint of
the KinectFusion paper whose raycast needs this one. Voxels never observed hold NaN, which
propagates through interpolation: a value interpolated from a cell with an unobserved corner
is unknown.

Voxel (ix, iy, iz) has its centre at ``origin + voxel_size * (ix, iy, iz)``; arrays are indexed
``[iz, iy, ix]``.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numba as nb
import numpy as np

from vbdrake.perception.stereo import Intrinsics


# ----------------------------------------------------------------------------------------
# 6.2.1 Pre-processing: bilateral filter, vertex and normal maps, pyramid
# ----------------------------------------------------------------------------------------
def bilateral_filter(depth: np.ndarray, sigma_depth: float = 0.03, sigma_px: float = 4.5,
                     diameter: int = 7) -> np.ndarray:
    """Edge-preserving smoothing of a depth map (KinFu: sigma 30 mm / 4.5 px). Unknown pixels
    enter as 0, which the range kernel gives no weight next to a real depth, and stay
    unknown."""
    import cv2

    valid = np.isfinite(depth)
    d = np.where(valid, depth, 0.0).astype(np.float32)
    out = cv2.bilateralFilter(d, diameter, sigma_depth, sigma_px)
    out[~valid] = np.nan
    return out


def vertex_map(depth: np.ndarray, intr: Intrinsics, rays: np.ndarray | None = None) -> np.ndarray:
    """V(u) = D(u) K^-1 [u, 1] in the camera frame (eq. 6.1)."""
    r = intr.rays() if rays is None else rays
    return r * depth[..., None]


def normal_map(V: np.ndarray) -> np.ndarray:
    """Unit normals from the neighbours of each pixel (cross product of the central
    differences along the row and the column), facing the camera; NaN where a neighbour is
    unknown or at a depth edge (a neighbour more than 10 % of the depth away in z)."""
    return _normal_map(np.ascontiguousarray(V, np.float32))


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _normal_map(V):
    H, W = V.shape[0], V.shape[1]
    N = np.full((H, W, 3), np.nan, np.float32)
    for i in range(1, H - 1):
        for j in range(1, W - 1):
            bx = V[i, j + 1, 0] - V[i, j - 1, 0]  # along the row
            by = V[i, j + 1, 1] - V[i, j - 1, 1]
            bz = V[i, j + 1, 2] - V[i, j - 1, 2]
            ax = V[i + 1, j, 0] - V[i - 1, j, 0]  # along the column
            ay = V[i + 1, j, 1] - V[i - 1, j, 1]
            az = V[i + 1, j, 2] - V[i - 1, j, 2]
            z = V[i, j, 2]
            if abs(bz) > 0.1 * z or abs(az) > 0.1 * z:  # a depth edge
                continue
            nx = ay * bz - az * by
            ny = az * bx - ax * bz
            nz = ax * by - ay * bx
            inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
            if nx * V[i, j, 0] + ny * V[i, j, 1] + nz * z > 0:  # face the camera: n . V < 0
                inv = -inv
            N[i, j, 0], N[i, j, 1], N[i, j, 2] = nx * inv, ny * inv, nz * inv
    return N


def incidence_weight(V: np.ndarray, N: np.ndarray) -> np.ndarray:
    """The fusion weight W_D = cos(theta) / D of 6.2.2: theta between the pixel's ray and
    the surface normal, D the depth (1/m); NaN where unknown."""
    x, y, z = V[..., 0], V[..., 1], V[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = -(N[..., 0] * x + N[..., 1] * y + N[..., 2] * z) / np.sqrt(x * x + y * y + z * z)
        return (cos / z).astype(np.float32)


def downsample_depth(depth: np.ndarray, sigma_depth: float = 0.03) -> np.ndarray:
    """Half resolution: each 2x2 block's mean over its pixels within 3 sigma of the block's
    first known pixel (KinFu's pyrDown keeps depth edges sharp); NaN if none."""
    return _downsample_depth(np.ascontiguousarray(depth, np.float32), 3.0 * sigma_depth)


@nb.njit(cache=True, nogil=True)
def _downsample_depth(depth, limit):
    h, w = depth.shape[0] // 2, depth.shape[1] // 2
    out = np.empty((h, w), np.float32)
    for i in range(h):
        for j in range(w):
            b = (depth[2 * i, 2 * j], depth[2 * i, 2 * j + 1], depth[2 * i + 1, 2 * j],
                 depth[2 * i + 1, 2 * j + 1])
            ref = math.nan
            for x in b:
                if math.isnan(ref):
                    ref = x
            s, n = 0.0, 0
            for x in b:
                if abs(x - ref) <= limit:  # NaN fails
                    s += x
                    n += 1
            out[i, j] = s / n if n else math.nan
    return out


def fill_holes(depth: np.ndarray, levels: int = 4) -> np.ndarray:
    """Unknown pixels filled from coarser levels (push-pull), for ray seeds only."""
    if levels == 0 or depth.shape[0] < 4 or depth.shape[1] < 4:
        return depth
    holes = np.isnan(depth)
    if not holes.any():
        return depth
    coarse = fill_holes(downsample_depth(depth, sigma_depth=np.inf), levels - 1)
    up = np.repeat(np.repeat(coarse, 2, axis=0), 2, axis=1)
    out = depth.copy()
    h, w = up.shape
    sub = out[:h, :w]
    sub[holes[:h, :w]] = up[holes[:h, :w]]
    return out


def _as_map(x: np.ndarray, cols: int = 1024):
    n = len(x)
    rows = -(-n // cols)
    m = np.full(rows * cols, -10.0, np.float32)
    m[:n] = x
    return m.reshape(rows, cols)


def sample_image(depth: np.ndarray, u: np.ndarray, v: np.ndarray, weights=None,
                 edge: float = 0.02):
    """Depth at the continuous pixel positions (u, v) (pixel-index convention): bilinear
    between the four neighbours, or the nearest pixel's where bilinear and nearest differ by
    more than ``edge`` (m; a depth discontinuity, where a blend would be a surface that is not
    there); NaN next to an unknown pixel. Also ``weights`` at the nearest pixel (1 if None).
    Uses cv2.remap (its bilinear weights are quantized to 1/32 px)."""
    import cv2

    n = len(u)
    if n == 0:
        return np.zeros(0, np.float32), np.zeros(0, np.float32)
    mu, mv = _as_map(u), _as_map(v)
    lin = cv2.remap(depth, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=float("nan")).reshape(-1)[:n]
    near = cv2.remap(depth, mu, mv, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=float("nan")).reshape(-1)[:n]
    D = np.where(np.abs(lin - near) <= edge, lin, near)
    D[np.isnan(lin)] = np.nan
    if weights is None:
        return D, np.ones_like(D)
    s = weights.shape[1] / depth.shape[1]  # a weight map at a lower pyramid level
    if s != 1.0:
        mu, mv = (mu + 0.5) * s - 0.5, (mv + 0.5) * s - 0.5
    w = cv2.remap(weights.astype(np.float32), mu, mv, cv2.INTER_NEAREST,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan")).reshape(-1)[:n]
    return D, w


# ----------------------------------------------------------------------------------------
# Compiled loops (numba, cached on disk): one pass per voxel or per ray, no temporaries
# ----------------------------------------------------------------------------------------
@nb.njit(cache=True, nogil=True)
def _trilinear(F, nx, ny, nz, x, y, z):
    """F (flat, [iz, iy, ix]) at voxel coordinates (x, y, z); NaN outside the volume or
    next to an unobserved voxel."""
    if not (x >= 0.0 and y >= 0.0 and z >= 0.0):  # NaN fails too
        return math.nan
    i, j, k = int(x), int(y), int(z)
    if i >= nx - 1 or j >= ny - 1 or k >= nz - 1:
        return math.nan
    fx, fy, fz = x - i, y - j, z - k
    sy, sz = nx, nx * ny
    b = (k * ny + j) * nx + i
    c0, c1, c2, c3 = F[b], F[b + 1], F[b + sy], F[b + sy + 1]
    c4, c5, c6, c7 = F[b + sz], F[b + sz + 1], F[b + sz + sy], F[b + sz + sy + 1]
    a0 = c0 + fx * (c1 - c0)
    a1 = c2 + fx * (c3 - c2)
    a2 = c4 + fx * (c5 - c4)
    a3 = c6 + fx * (c7 - c6)
    b0 = a0 + fy * (a1 - a0)
    b1 = a2 + fy * (a3 - a2)
    return b0 + fz * (b1 - b0)


@nb.njit(cache=True, nogil=True)
def _mark_blocks(depth, stride, fx, fy, cx, cy, R, o, nbx, nby, nbz, lo, hi, stamp, tag):
    """The keys of the blocks that the band [D - lo, D + hi] (z-depth) of every
    ``stride``-th pixel's ray meets, sampled half a block apart, each once (``stamp``
    holds ``tag`` for the blocks already listed). R: R_WC in blocks per metre; o: the
    camera centre in block coordinates (offset by half a voxel)."""
    H, W = depth.shape
    out = np.empty(64, np.int64)
    n = 0
    for r in range(0, H, stride):
        ry = (r - cy) / fy
        for c in range(0, W, stride):
            z = depth[r, c]
            if not (z > 0.0):
                continue
            rx = (c - cx) / fx
            d0 = R[0, 0] * rx + R[0, 1] * ry + R[0, 2]
            d1 = R[1, 0] * rx + R[1, 1] * ry + R[1, 2]
            d2 = R[2, 0] * rx + R[2, 1] * ry + R[2, 2]
            dt = 0.5 / math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            t = z - lo
            t_end = z + hi
            while True:
                bx = int(math.floor(o[0] + t * d0))
                by = int(math.floor(o[1] + t * d1))
                bz = int(math.floor(o[2] + t * d2))
                if 0 <= bx < nbx and 0 <= by < nby and 0 <= bz < nbz:
                    key = (bz * nby + by) * nbx + bx
                    if stamp[key] != tag:
                        stamp[key] = tag
                        if n == len(out):
                            grown = np.empty(2 * n, np.int64)
                            grown[:n] = out
                            out = grown
                        out[n] = key
                        n += 1
                if t >= t_end:
                    break
                t = min(t + dt, t_end)
    return out[:n]


@nb.njit(cache=True, nogil=True)
def _fuse_blocks(F, Wt, blocks, B, nx, ny, A, c0, fx, fy, cx, cy, depth, weights, has_weights,
                 mu, max_weight, edge):
    """The running average of :meth:`TsdfVolume.integrate` over the voxels of ``blocks``
    ((n, 3) block coordinates); A = voxel_size R_CW, c0 = R_CW (origin - p_WC). Returns the
    number of voxels updated."""
    H, W = depth.shape
    wh, ww = weights.shape
    s = ww / W
    count = 0
    for bi in range(blocks.shape[0]):
        x0, y0, z0 = blocks[bi, 0] * B, blocks[bi, 1] * B, blocks[bi, 2] * B
        for iz in range(z0, z0 + B):
            for iy in range(y0, y0 + B):
                px0 = A[0, 1] * iy + A[0, 2] * iz + c0[0]
                py0 = A[1, 1] * iy + A[1, 2] * iz + c0[1]
                pz0 = A[2, 1] * iy + A[2, 2] * iz + c0[2]
                row = (iz * ny + iy) * nx
                for ix in range(x0, x0 + B):
                    z = A[2, 0] * ix + pz0
                    if not (z > 0.05):
                        continue
                    u = fx * (A[0, 0] * ix + px0) / z + cx
                    v = fy * (A[1, 0] * ix + py0) / z + cy
                    if not (u >= 0.0 and v >= 0.0 and u < W - 1 and v < H - 1):
                        continue  # the bilinear sample needs its four pixels
                    u0, v0 = int(u), int(v)
                    a, b = u - u0, v - v0
                    d00, d01 = depth[v0, u0], depth[v0, u0 + 1]
                    d10, d11 = depth[v0 + 1, u0], depth[v0 + 1, u0 + 1]
                    lin = (1 - b) * ((1 - a) * d00 + a * d01) + b * ((1 - a) * d10 + a * d11)
                    if not math.isfinite(lin):
                        continue
                    ur, vr = int(u + 0.5), int(v + 0.5)
                    near = depth[vr, ur]
                    D = lin if abs(lin - near) <= edge else near
                    eta = D - z
                    if not (eta >= -mu):
                        continue
                    w = 1.0
                    if has_weights:
                        w = weights[min(int((v + 0.5) * s), wh - 1), min(int((u + 0.5) * s), ww - 1)]
                        if not (w > 0.0):
                            continue
                    f = min(1.0, eta / mu)
                    k = row + ix
                    W0 = Wt[k]
                    F0 = F[k]
                    if math.isnan(F0):
                        F0 = 0.0
                    Wn = W0 + w
                    F[k] = (W0 * F0 + w * f) / Wn
                    Wt[k] = min(Wn, max_weight)
                    count += 1
    return count


@nb.njit(cache=True, nogil=True)
def _raycast_rays(F, nx, ny, nz, seed, fx, fy, cx, cy, R, o, mu, iterations, h, depth_out):
    """The march of :meth:`TsdfVolume.raycast` for every pixel (R = R_WC / voxel_size, o the
    camera centre, in voxel coordinates; ``mu`` in metres): writes t* (NaN if no hit) to
    ``depth_out`` and returns the hit points (H, W, 3) in voxel coordinates and the
    gradients there (H, W, 3), NaN where no hit."""
    H, W = seed.shape
    P = np.full((H, W, 3), np.nan, np.float32)
    G = np.full((H, W, 3), np.nan, np.float32)
    small = 0.05 * mu
    for r in range(H):
        ry = (r - cy) / fy
        for c in range(W):
            depth_out[r, c] = math.nan
            rx = (c - cx) / fx
            d0 = R[0, 0] * rx + R[0, 1] * ry + R[0, 2]
            d1 = R[1, 0] * rx + R[1, 1] * ry + R[1, 2]
            d2 = R[2, 0] * rx + R[2, 1] * ry + R[2, 2]
            t_a = seed[r, c]
            F_a = _trilinear(F, nx, ny, nz, o[0] + t_a * d0, o[1] + t_a * d1, o[2] + t_a * d2)
            if math.isnan(F_a):
                continue
            t_b, F_b = math.nan, math.nan
            for _ in range(iterations):
                step = min(1.0, max(-1.0, F_a)) * mu
                if abs(step) < small:
                    step = small if step >= 0 else -small
                t_n = t_a + step
                F_n = _trilinear(F, nx, ny, nz, o[0] + t_n * d0, o[1] + t_n * d1, o[2] + t_n * d2)
                if math.isnan(F_n):
                    break
                if np.sign(F_n) != np.sign(F_a):
                    if step > 0:  # t_a nearer, t_n farther
                        t_b, F_b = t_n, F_n
                    else:
                        t_b, F_b = t_a, F_a
                        t_a, F_a = t_n, F_n
                    break
                t_a, F_a = t_n, F_n
            if not (F_a > 0 and F_b < 0):  # + (nearer) to - (farther): a visible surface
                continue
            t = t_a - (t_b - t_a) * F_a / (F_b - F_a)  # eq. 6.3
            px, py, pz = o[0] + t * d0, o[1] + t * d1, o[2] + t * d2
            gx = _trilinear(F, nx, ny, nz, px + h, py, pz) - _trilinear(F, nx, ny, nz, px - h, py, pz)
            gy = _trilinear(F, nx, ny, nz, px, py + h, pz) - _trilinear(F, nx, ny, nz, px, py - h, pz)
            gz = _trilinear(F, nx, ny, nz, px, py, pz + h) - _trilinear(F, nx, ny, nz, px, py, pz - h)
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
            if not (gn > 0.0):  # NaN fails too
                continue
            depth_out[r, c] = t
            P[r, c, 0], P[r, c, 1], P[r, c, 2] = px, py, pz
            G[r, c, 0], G[r, c, 1], G[r, c, 2] = gx / gn, gy / gn, gz / gn
    return P, G


# ----------------------------------------------------------------------------------------
# The volume: fusion (6.2.2) and surface prediction (6.2.3)
# ----------------------------------------------------------------------------------------
@dc.dataclass
class RaycastResult:
    depth: np.ndarray  # (H, W) z-depth in the camera at the raycast pose
    vertices: np.ndarray  # (H, W, 3) world
    normals: np.ndarray  # (H, W, 3) world, unit, facing the camera


class TsdfVolume:
    """A dense TSDF over the axis-aligned box ``lower``..``upper`` (world, m)."""

    def __init__(self, lower, upper, voxel_size: float, truncation: float,
                 max_weight: float = 200.0):
        lower = np.asarray(lower, float)
        upper = np.asarray(upper, float)
        if not np.all(upper > lower):
            raise ValueError(f"volume bounds must have upper > lower, got {lower} .. {upper}")
        self.voxel_size = float(voxel_size)
        self.truncation = float(truncation)
        self.max_weight = float(max_weight)
        self.origin = lower
        B = self.BLOCK  # whole blocks, so that fusion never checks the volume's bounds
        self.shape = tuple(int(math.ceil((int(math.ceil(v)) + 1) / B)) * B
                           for v in (upper - lower) / voxel_size)  # nx, ny, nz
        nx, ny, nz = self.shape
        self.tsdf = np.full((nz, ny, nx), np.nan, np.float32)
        self.weight = np.zeros((nz, ny, nx), np.float32)
        self._block_stamp = np.zeros((nx // B) * (ny // B) * (nz // B), np.int32)
        self._block_tag = 0  # the blocks of the current candidate_blocks call hold this tag

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.voxel_size * (np.asarray(self.shape) - 1)

    def copy(self) -> "TsdfVolume":
        out = object.__new__(TsdfVolume)
        out.__dict__.update(self.__dict__)
        out.tsdf = self.tsdf.copy()
        out.weight = self.weight.copy()
        out._block_stamp = np.zeros_like(self._block_stamp)
        out._block_tag = 0
        return out

    def voxel_centres(self, flat: np.ndarray) -> np.ndarray:
        nx, ny, _ = self.shape
        ix = flat % nx
        iy = (flat // nx) % ny
        iz = flat // (nx * ny)
        return self.origin + self.voxel_size * np.column_stack([ix, iy, iz])

    # -- fusion --------------------------------------------------------------------------
    BLOCK = 4  # voxels per side of the blocks that fusion visits
    NORMAL_SPAN = 1.0  # voxels: the central differences of the raycast normals (eq. 6.2)
    EDGE = 0.02  # m: fusion samples the nearest pixel where bilinear differs more (sample_image)

    def candidate_blocks(self, depth: np.ndarray, intr: Intrinsics, X_WC: np.ndarray,
                         stride: int = 4, carve: float = 1.0) -> np.ndarray:
        """The blocks of BLOCK^3 voxels that the measured band [D - ``carve`` mu, D + mu] of
        some ray (every ``stride``-th pixel, sampled half a block apart) meets, each once:
        (n, 3) block coordinates. Fusion visits their voxels only (the rest of the frustum is
        empty space); it stays voxel-centred, each voxel projecting to its own pixel."""
        B = self.BLOCK
        inv = 1.0 / (self.voxel_size * B)
        o = (X_WC[:3, 3] - self.origin + 0.5 * self.voxel_size) * inv
        nb_ = np.array(self.shape) // B
        self._block_tag += 1
        if self._block_tag == np.iinfo(np.int32).max:
            self._block_stamp[:] = 0
            self._block_tag = 1
        mu = self.truncation
        keys = _mark_blocks(np.ascontiguousarray(depth, np.float32), int(stride), intr.fx,
                            intr.fy, intr.cx, intr.cy, X_WC[:3, :3] * inv, o, int(nb_[0]),
                            int(nb_[1]), int(nb_[2]), carve * mu, mu, self._block_stamp,
                            self._block_tag)
        return np.column_stack([keys % nb_[0], (keys // nb_[0]) % nb_[1], keys // (nb_[0] * nb_[1])])

    def integrate(self, depth: np.ndarray, intr: Intrinsics, X_WC: np.ndarray,
                  weights: np.ndarray | None = None, blocks: np.ndarray | None = None,
                  carve: float = 1.0) -> int:
        """Fuse one depth map taken from X_WC (6.2.2): for every voxel p near the surface,
        x = pi(K X_CW p), eta = D(x) - lambda^-1 ||t_WC - p|| (= D(x) minus the voxel's
        z-depth), F_D = clip(eta / mu, -1, 1) if eta >= -mu (else null), and the weighted
        running average F = (W F + W_D F_D) / (W + W_D), W = W + W_D, with W_D = ``weights``
        at x (cos(theta) / D; 1 if None), W capped at max_weight. D(x) is interpolated
        bilinearly between the four pixels around x, unknown if one of them is, or is their
        nearest one's where the two differ by more than EDGE (a depth discontinuity, as
        :func:`sample_image` but with exact bilinear weights). ``weights`` may be at a lower
        resolution (sampled at the nearest pixel of x scaled). Only the voxels of
        :meth:`candidate_blocks` (or ``blocks``) are visited. Returns the number of voxels
        updated."""
        if blocks is None:
            blocks = self.candidate_blocks(depth, intr, X_WC, carve=carve)
        if len(blocks) == 0:
            return 0
        R_CW = X_WC[:3, :3].T
        c0 = R_CW @ (self.origin - X_WC[:3, 3])
        has_w = weights is not None
        w = np.ascontiguousarray(weights, np.float32) if has_w else np.ones((1, 1), np.float32)
        return int(_fuse_blocks(self.tsdf.reshape(-1), self.weight.reshape(-1),
                                np.ascontiguousarray(blocks, np.int64), self.BLOCK, self.shape[0],
                                self.shape[1], self.voxel_size * R_CW, c0, intr.fx, intr.fy,
                                intr.cx, intr.cy, np.ascontiguousarray(depth, np.float32), w,
                                has_w, self.truncation, self.max_weight, self.EDGE))

    # -- interpolation and raycast -------------------------------------------------------
    def _atlas(self) -> np.ndarray:
        """The TSDF as one image of its z-slices stacked vertically (a view), for OpenCV's
        bilinear remap (which needs fewer than 32767 rows)."""
        nx, ny, nz = self.shape
        return self.tsdf.reshape(nz * ny, nx)

    def interpolate_grid(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Trilinear F at points given in voxel coordinates (any 2D shape, float32): bilinear
        in two z-slices (cv2.remap) and linear between them; NaN outside the volume or next
        to an unobserved voxel (NaN propagates)."""
        import cv2

        nx, ny, nz = self.shape
        if nz * ny >= 32767 or nx >= 32767:
            p = np.stack([x.ravel(), y.ravel(), z.ravel()], 1) * self.voxel_size + self.origin
            return self.interpolate(p.astype(np.float32)).reshape(x.shape)
        iz = np.floor(z)
        fz = z - iz
        bad = ~((iz >= 0) & (iz < nz - 1) & (y >= 0) & (y <= ny - 1))
        iz[bad] = -10  # sends the lookup outside the atlas
        rows = y + iz * ny
        atlas = self._atlas()
        f0 = cv2.remap(atlas, x, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=float("nan"))
        f1 = cv2.remap(atlas, x, rows + ny, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=float("nan"))
        out = f0 + fz * (f1 - f0)
        out[bad] = np.nan
        return out

    def interpolate(self, p_W: np.ndarray, gradient: bool = False):
        """Trilinear F at world points (N, 3) in full precision (numpy); NaN outside or next
        to an unobserved voxel. With ``gradient``, also dF/dp (N, 3) of the interpolant."""
        nx, ny, nz = self.shape
        q = (np.asarray(p_W, np.float64) - self.origin) * (1.0 / self.voxel_size)
        i0 = np.floor(q)
        fr = q - i0
        i0 = i0.astype(np.int64)
        inside = np.all((i0 >= 0) & (i0 < (nx - 1, ny - 1, nz - 1)), axis=1)
        i0[~inside] = 0
        flat = self.tsdf.reshape(-1)
        base = (i0[:, 2] * ny + i0[:, 1]) * nx + i0[:, 0]
        sx, sy, sz = 1, nx, nx * ny
        c = [flat.take(base + o).astype(np.float64)
             for o in (0, sx, sy, sx + sy, sz, sz + sx, sz + sy, sz + sx + sy)]
        fx, fy, fz = fr[:, 0], fr[:, 1], fr[:, 2]
        a0 = c[0] + fx * (c[1] - c[0])
        a1 = c[2] + fx * (c[3] - c[2])
        a2 = c[4] + fx * (c[5] - c[4])
        a3 = c[6] + fx * (c[7] - c[6])
        b0 = a0 + fy * (a1 - a0)
        b1 = a2 + fy * (a3 - a2)
        val = b0 + fz * (b1 - b0)
        val[~inside] = np.nan
        if not gradient:
            return val
        gx0 = (c[1] - c[0]) + fy * ((c[3] - c[2]) - (c[1] - c[0]))
        gx1 = (c[5] - c[4]) + fy * ((c[7] - c[6]) - (c[5] - c[4]))
        gx = gx0 + fz * (gx1 - gx0)
        gy = (a1 - a0) + fz * ((a3 - a2) - (a1 - a0))
        gz = b1 - b0
        g = np.column_stack([gx, gy, gz]) / self.voxel_size
        g[~inside] = np.nan
        return val, g

    def raycast(self, intr: Intrinsics, X_WC: np.ndarray, seed_depth: np.ndarray,
                iterations: int = 3) -> RaycastResult:
        """Surface prediction from X_WC (6.2.3). Each ray t -> p_WC + t R_WC K^-1 [u, 1]
        (t the z-depth) starts at its seed (the depth just fused, holes filled from coarser
        levels: the skipping of 6.2.3 without marching through free space) and steps by
        F mu, at most mu (F, in units of mu, is the distance to the surface along the
        integrating rays, so a step does not jump over a crossing), until two samples
        bracket a + to - crossing; then t* = t - dt F_t / (F_{t+dt} - F_t) (eq. 6.3), and
        the normal is nu grad F at t* (eq. 6.2, central differences over one voxel). F is
        trilinear with exact weights (:meth:`interpolate`; :meth:`interpolate_grid` rounds
        them to 1/32 voxel); steps are at least 0.05 mu, ``iterations`` of them at most."""
        nx, ny, nz = self.shape
        inv = 1.0 / self.voxel_size
        seed = fill_holes(np.ascontiguousarray(seed_depth, np.float32))
        depth = np.empty((intr.height, intr.width), np.float32)
        P, N = _raycast_rays(self.tsdf.reshape(-1), nx, ny, nz, seed, intr.fx, intr.fy, intr.cx,
                             intr.cy, X_WC[:3, :3] * inv, (X_WC[:3, 3] - self.origin) * inv,
                             self.truncation, int(iterations), self.NORMAL_SPAN, depth)
        V = P * np.float32(self.voxel_size)
        V += self.origin.astype(np.float32)
        return RaycastResult(depth, V, N)

    # -- outputs -------------------------------------------------------------------------
    def heightmap(self, cell: float, min_weight: float = 0.0, x_range=None, y_range=None):
        """The ground's height z(x, y) (world): on a grid of ``cell`` (m), the highest + to -
        crossing of F going down each voxel column nearest to the cell centre, linearly
        interpolated; NaN where no column has a known crossing. Returns (x (nx,), y (ny,),
        z (ny, nx))."""
        v = self.voxel_size
        lo, hi = self.origin, self.upper
        x_range = x_range or (lo[0], hi[0])
        y_range = y_range or (lo[1], hi[1])
        xs = np.arange(x_range[0] + cell / 2, x_range[1], cell)
        ys = np.arange(y_range[0] + cell / 2, y_range[1], cell)
        ix = np.clip(np.rint((xs - lo[0]) / v).astype(int), 0, self.shape[0] - 1)
        iy = np.clip(np.rint((ys - lo[1]) / v).astype(int), 0, self.shape[1] - 1)
        z = np.empty((len(ys), len(xs)))
        _heightmap_columns(self.tsdf, self.weight, ix, iy, max(min_weight, 0.0),
                           float(lo[2]), float(v), z)
        return xs, ys, z


@nb.njit(cache=True, nogil=True)
def _heightmap_columns(tsdf, weight, ix, iy, min_weight, z0, voxel, out):
    """out[j, i]: the highest + to - crossing going down the column (ix[i], iy[j]) of F
    ([iz, iy, ix]) between two voxels both fused with weight above ``min_weight``, linearly
    interpolated (z0 + voxel (k + F_k / (F_k - F_k+1)), k the lower voxel); NaN if none."""
    nz = tsdf.shape[0]
    for j in range(iy.shape[0]):
        y = iy[j]
        for i in range(ix.shape[0]):
            x = ix[i]
            out[j, i] = np.nan
            for k in range(nz - 2, -1, -1):
                fa = tsdf[k + 1, y, x]
                fb = tsdf[k, y, x]
                if (fa > 0.0 and fb <= 0.0 and weight[k + 1, y, x] > min_weight
                        and weight[k, y, x] > min_weight):
                    out[j, i] = z0 + voxel * (k + fb / (fb - fa))
                    break


# ----------------------------------------------------------------------------------------
# The pipeline of 6.2: filter, track, fuse, predict
# ----------------------------------------------------------------------------------------
@dc.dataclass
class FrameResult:
    accepted: bool
    reason: str  # "ok", "first frame", or why the frame was rejected
    X_WC: np.ndarray  # the estimate after this frame (the previous one if rejected)
    times_ms: dict
    valid_fraction: float
    icp: object = None  # icp.IcpResult


class KinectFusion:
    """The KinectFusion loop on stereo depth (thesis 6.2): (i) bilateral filter, vertex and
    normal maps over a 3-level pyramid (6.2.1); (ii) frame-to-model ICP against the previous
    surface prediction (6.2.4), from a constant-velocity guess; (iii) fusion into the TSDF
    with the weights cos(theta) / D (6.2.2); (iv) raycast of the new prediction (6.2.3).

    A frame with less than ``min_valid_fraction`` known depth, or whose ICP fails, is
    rejected: the volume, the prediction and the pose are left as they were.
    """

    def __init__(self, intr: Intrinsics, volume: TsdfVolume, X_WC0: np.ndarray, *,
                 sigma_depth: float = 0.03, sigma_px: float = 4.5, diameter: int = 7,
                 icp_iterations=(4, 5, 10), icp_distance: float = 0.10,
                 icp_angle: float = math.radians(20.0), min_valid_fraction: float = 0.02,
                 track_level: int = 0, levels: int = 3):
        self.intr = intr
        self.volume = volume
        self.X_WC = np.array(X_WC0, float)
        self._X_prev = None  # the pose before the last accepted frame
        self.track_level = track_level  # the finest pyramid level ICP uses (0: full size)
        self.levels = levels
        n = track_level + levels
        self.intrinsics = [intr.at_level(k) for k in range(n)]
        self._rays = [k.rays() for k in self.intrinsics]
        self.sigma_depth, self.sigma_px, self.diameter = sigma_depth, sigma_px, diameter
        self.icp_iterations = tuple(icp_iterations)
        self.icp_distance, self.icp_angle = icp_distance, icp_angle
        self.min_valid_fraction = min_valid_fraction
        self.model = None  # [(V_W, N_W)] per tracking level, predicted from self.X_WC
        self.prediction: RaycastResult | None = None  # at the tracking level's resolution
        self.frames = 0
        self.rejected = 0

    def preprocess(self, depth: np.ndarray):
        """Filtered depth, the depth pyramid from the tracking level down, and the (V_C, N_C)
        maps per tracking level."""
        D = bilateral_filter(depth, self.sigma_depth, self.sigma_px, self.diameter)
        maps, depths = [], []
        d = D
        for k in range(self.track_level + self.levels):
            if k:
                d = downsample_depth(d, self.sigma_depth)
            if k >= self.track_level:
                V = vertex_map(d, self.intrinsics[k], self._rays[k])
                maps.append((V, normal_map(V)))
                depths.append(d)
        self._track_depth = depths[0]
        return D, maps

    def predicted_pose(self) -> np.ndarray:
        """Constant velocity: the last motion applied once more (in the camera frame)."""
        if self._X_prev is None:
            return self.X_WC.copy()
        return self.X_WC @ (np.linalg.inv(self._X_prev) @ self.X_WC)

    def process(self, depth: np.ndarray, X_guess: np.ndarray | None = None) -> FrameResult:
        """Track, fuse and predict one depth frame. ``X_guess``: the ICP's starting pose (an
        odometry prediction, e.g. the robot's kinematics); None: the constant-velocity guess."""
        import time

        from vbdrake.perception.icp import downsample_maps, icp_frame_to_model

        times = {}
        valid = float(np.isfinite(depth).mean())
        if valid < self.min_valid_fraction:
            self.rejected += 1
            return FrameResult(False, f"no valid depth ({100 * valid:.1f} % known)",
                               self.X_WC.copy(), times, valid)
        t0 = time.perf_counter()
        D, maps = self.preprocess(depth)
        times["preprocess"] = 1e3 * (time.perf_counter() - t0)
        result = None
        if self.model is None:
            X = self.X_WC.copy()
            reason = "first frame"
        else:
            t0 = time.perf_counter()
            result = icp_frame_to_model(
                maps, self.model, self.intrinsics[self.track_level:], self.X_WC,
                self.predicted_pose() if X_guess is None else np.asarray(X_guess, float),
                self.icp_iterations, self.icp_distance, self.icp_angle)
            times["icp"] = 1e3 * (time.perf_counter() - t0)
            if not result.converged:
                self.rejected += 1
                return FrameResult(False, f"ICP rejected: {result.reason}", self.X_WC.copy(),
                                   times, valid, result)
            X = result.X_WC
            reason = "ok"
        t0 = time.perf_counter()
        self.volume.integrate(D, self.intr, X, incidence_weight(*maps[0]))
        times["integrate"] = 1e3 * (time.perf_counter() - t0)
        t0 = time.perf_counter()
        pred = self.volume.raycast(self.intrinsics[self.track_level], X, self._track_depth)
        model = [(pred.vertices, pred.normals)]
        for _ in range(1, self.levels):
            model.append(downsample_maps(*model[-1]))
        times["raycast"] = 1e3 * (time.perf_counter() - t0)
        self._X_prev = self.X_WC if self.model is not None else None
        self.X_WC = X
        self.model = model
        self.prediction = pred
        self.frames += 1
        return FrameResult(True, reason, X.copy(), times, valid, result)
