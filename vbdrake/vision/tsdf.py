"""KinectFusion's maps and volume (thesis ch. 6.2, Newcombe et al. 2011), in numpy.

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

import numpy as np

from vbdrake.vision.stereo import Intrinsics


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
    N = np.full_like(V, np.nan)
    c = V[1:-1, 1:-1]
    dx = V[1:-1, 2:] - V[1:-1, :-2]
    dy = V[2:, 1:-1] - V[:-2, 1:-1]
    ax, ay, az = dy[..., 0], dy[..., 1], dy[..., 2]
    bx, by, bz = dx[..., 0], dx[..., 1], dx[..., 2]
    nx = ay * bz - az * by
    ny = az * bx - ax * bz
    nz = ax * by - ay * bx
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = 1.0 / np.sqrt(nx * nx + ny * ny + nz * nz)
        # face the camera (n . V < 0) and drop depth edges
        facing = nx * c[..., 0] + ny * c[..., 1] + nz * c[..., 2]
        inv = np.where(facing > 0, -inv, inv)
        z = c[..., 2]
        edge = (np.abs(bz) > 0.1 * z) | (np.abs(az) > 0.1 * z)
    inv[edge] = np.nan
    N[1:-1, 1:-1, 0] = nx * inv
    N[1:-1, 1:-1, 1] = ny * inv
    N[1:-1, 1:-1, 2] = nz * inv
    return N


def incidence_weight(V: np.ndarray, N: np.ndarray) -> np.ndarray:
    """The fusion weight W_D = cos(theta) / D of 6.2.2: theta between the pixel's ray and
    the surface normal, D the depth (1/m); NaN where unknown."""
    rng = np.linalg.norm(V, axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = -np.sum(N * V, axis=2) / rng
        return (cos / V[..., 2]).astype(np.float32)


def downsample_depth(depth: np.ndarray, sigma_depth: float = 0.03) -> np.ndarray:
    """Half resolution: each 2x2 block's mean over its pixels within 3 sigma of the block's
    first known pixel (KinFu's pyrDown keeps depth edges sharp); NaN if none."""
    h, w = depth.shape[0] // 2 * 2, depth.shape[1] // 2 * 2
    b = depth[:h, :w].reshape(h // 2, 2, w // 2, 2).transpose(0, 2, 1, 3).reshape(h // 2, w // 2, 4)
    ref = b[..., 0].copy()
    for k in (1, 2, 3):
        m = np.isnan(ref)
        ref[m] = b[..., k][m]
    with np.errstate(invalid="ignore"):
        keep = np.abs(b - ref[..., None]) <= 3 * sigma_depth
    s = np.where(keep, b, 0.0).sum(axis=2)
    c = keep.sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (s / c).astype(np.float32)
    out[c == 0] = np.nan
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

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.voxel_size * (np.asarray(self.shape) - 1)

    def copy(self) -> "TsdfVolume":
        out = object.__new__(TsdfVolume)
        out.__dict__.update(self.__dict__)
        out.tsdf = self.tsdf.copy()
        out.weight = self.weight.copy()
        out._block_stamp = np.zeros_like(self._block_stamp)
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

    def candidate_blocks(self, depth: np.ndarray, intr: Intrinsics, X_WC: np.ndarray,
                         stride: int = 4, carve: float = 1.0) -> np.ndarray:
        """The blocks of BLOCK^3 voxels that the measured band [D - ``carve`` mu, D + mu] of
        some ray (every ``stride``-th pixel, sampled half a block apart) meets, each once:
        (n, 3) block coordinates. Fusion visits their voxels only (the rest of the frustum is
        empty space); it stays voxel-centred, each voxel projecting to its own pixel."""
        d = depth[::stride, ::stride]
        ok = np.isfinite(d)
        if not ok.any():
            return np.zeros((0, 3), np.int64)
        r = intr.rays()[::stride, ::stride][ok]  # (n, 3), z = 1
        z = d[ok]
        B = self.BLOCK
        inv = 1.0 / (self.voxel_size * B)
        dirs = (r @ X_WC[:3, :3].T.astype(np.float32)) * np.float32(inv)  # blocks per unit z
        o = ((X_WC[:3, 3] - self.origin + 0.5 * self.voxel_size) * inv).astype(np.float32)
        dt = (0.5 / np.linalg.norm(dirs, axis=1)).astype(np.float32)  # half a block
        mu = self.truncation
        n_steps = int(math.ceil((1.0 + carve) * mu / float(dt.min()))) + 1
        nb = np.array(self.shape) // B
        keys = []
        for k in range(n_steps):
            t = np.minimum(z - carve * mu + k * dt, z + mu)
            ijk = np.floor(o + t[:, None] * dirs).astype(np.int64)
            inside = np.all((ijk >= 0) & (ijk < nb), axis=1)
            ijk = ijk[inside]
            keys.append((ijk[:, 2] * nb[1] + ijk[:, 1]) * nb[0] + ijk[:, 0])
        keys = np.concatenate(keys)
        order = np.arange(len(keys), dtype=np.int32)
        stamp = self._block_stamp
        stamp[keys] = order
        blocks = keys[stamp[keys] == order]
        return np.column_stack([blocks % nb[0], (blocks // nb[0]) % nb[1], blocks // (nb[0] * nb[1])])

    def integrate(self, depth: np.ndarray, intr: Intrinsics, X_WC: np.ndarray,
                  weights: np.ndarray | None = None, blocks: np.ndarray | None = None,
                  carve: float = 1.0) -> int:
        """Fuse one depth map taken from X_WC (6.2.2): for every voxel p near the surface,
        x = pi(K X_CW p), eta = D(x) - lambda^-1 ||t_WC - p|| (= D(x) minus the voxel's
        z-depth), F_D = clip(eta / mu, -1, 1) if eta >= -mu (else null), and the weighted
        running average F = (W F + W_D F_D) / (W + W_D), W = W + W_D, with W_D = ``weights``
        at x (cos(theta) / D; 1 if None), W capped at max_weight. D(x) is interpolated
        bilinearly between the four pixels around x (their nearest one at a depth edge: see
        :func:`sample_image`). ``weights`` may be at a lower resolution (sampled at x scaled).
        Returns the number of voxels updated."""
        if blocks is None:
            blocks = self.candidate_blocks(depth, intr, X_WC, carve=carve)
        if len(blocks) == 0:
            return 0
        B = self.BLOCK
        nx, ny, nz = self.shape
        v = self.voxel_size
        # p_C = R_CW (origin + v ijk - p_WC), separable over block base + offset in block
        R_CW = X_WC[:3, :3].T
        c0 = R_CW @ (self.origin - X_WC[:3, 3])
        off = np.stack(np.meshgrid(np.arange(B), np.arange(B), np.arange(B), indexing="ij"),
                       -1).reshape(-1, 3)[:, ::-1]  # (B^3, 3) as (x, y, z), x fastest
        base = blocks * B
        Pb = (base @ (v * R_CW).T + c0).astype(np.float32)  # (nb, 3)
        Po = (off @ (v * R_CW).T).astype(np.float32)  # (B^3, 3)
        pc = [(Pb[:, k:k + 1] + Po[None, :, k]).ravel() for k in range(3)]
        flat = ((base[:, 2:3] * ny + base[:, 1:2]) * nx + base[:, 0:1]
                + ((off[:, 2] * ny + off[:, 1]) * nx + off[:, 0])[None, :]).ravel()
        zc = pc[2]
        with np.errstate(invalid="ignore", divide="ignore"):
            iz = np.where(zc > 0.05, 1.0 / zc, np.nan).astype(np.float32)
        u = intr.fx * pc[0] * iz + intr.cx
        vv = intr.fy * pc[1] * iz + intr.cy
        ok = (u >= -0.5) & (u < intr.width - 0.5) & (vv >= -0.5) & (vv < intr.height - 0.5)
        flat, u, vv, zc = flat[ok], u[ok], vv[ok], zc[ok]
        D, w = sample_image(depth, u, vv, weights)
        eta = D - zc
        mu = self.truncation
        with np.errstate(invalid="ignore"):
            ok = (eta >= -mu) & (w > 0)  # NaN depth or weight fails too
        flat, eta, w = flat[ok], eta[ok], w[ok]
        f = np.clip(eta * np.float32(1.0 / mu), -1.0, 1.0)
        F = self.tsdf.reshape(-1)
        W = self.weight.reshape(-1)
        W0 = W[flat]
        F0 = np.nan_to_num(F[flat], nan=0.0)
        Wn = W0 + w
        F[flat] = (W0 * F0 + w * f) / Wn
        W[flat] = np.minimum(Wn, self.max_weight)
        return len(flat)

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
        the normal is nu grad F at t* (eq. 6.2, central differences over one voxel)."""
        H, W = intr.height, intr.width
        mu = np.float32(self.truncation)
        inv = np.float32(1.0 / self.voxel_size)
        seed = fill_holes(seed_depth.astype(np.float32))
        rays = intr.rays()
        R = X_WC[:3, :3].astype(np.float32)
        o = ((X_WC[:3, 3] - self.origin) * inv).astype(np.float32)  # voxel coordinates
        d = [(rays[..., 0] * R[k, 0] + rays[..., 1] * R[k, 1] + R[k, 2]) * inv for k in range(3)]

        def F_at(t):
            return self.interpolate_grid(o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2])

        t_a = seed
        F_a = F_at(t_a)
        t_b = np.full_like(t_a, np.nan)
        F_b = np.full_like(t_a, np.nan)
        active = np.isfinite(F_a)
        for _ in range(iterations):
            if not active.any():
                break
            step = np.clip(F_a, -1.0, 1.0) * mu
            small = np.abs(step) < 0.05 * mu
            step[small] = np.where(step[small] >= 0, 0.05 * mu, -0.05 * mu)
            t_n = np.where(active, t_a + step, np.nan)
            F_n = F_at(t_n)
            ok = active & np.isfinite(F_n)
            cross = ok & (np.sign(F_n) != np.sign(F_a))
            fwd = cross & (step > 0)  # t_a nearer, t_n farther
            bwd = cross & (step <= 0)
            t_b[fwd], F_b[fwd] = t_n[fwd], F_n[fwd]
            t_b[bwd], F_b[bwd] = t_a[bwd], F_a[bwd]
            t_a[bwd], F_a[bwd] = t_n[bwd], F_n[bwd]
            move = ok & ~cross
            t_a[move], F_a[move] = t_n[move], F_n[move]
            active = move
        with np.errstate(invalid="ignore"):
            hit = (F_a > 0) & (F_b < 0)  # + (nearer) to - (farther): a visible surface
            t_star = np.where(hit, t_a - (t_b - t_a) * F_a / (F_b - F_a), np.nan)  # eq. 6.3
        px, py, pz = o[0] + t_star * d[0], o[1] + t_star * d[1], o[2] + t_star * d[2]
        h = self.NORMAL_SPAN
        g = [self.interpolate_grid(px + h * (k == 0), py + h * (k == 1), pz + h * (k == 2))
             - self.interpolate_grid(px - h * (k == 0), py - h * (k == 1), pz - h * (k == 2))
             for k in range(3)]
        gn = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
        with np.errstate(invalid="ignore", divide="ignore"):
            N = np.stack([g[0] / gn, g[1] / gn, g[2] / gn], axis=2)  # eq. 6.2
        ok = hit & np.isfinite(gn) & (gn > 0)
        t_star[~ok] = np.nan
        V = np.stack([px, py, pz], axis=2) * np.float32(self.voxel_size) + self.origin.astype(np.float32)
        V[~ok] = np.nan
        N[~ok] = np.nan
        return RaycastResult(t_star, V.astype(np.float32), N.astype(np.float32))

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
        F = self.tsdf[:, iy][:, :, ix]  # (nz, ny', nx')
        Wt = self.weight[:, iy][:, :, ix]
        known = Wt > max(min_weight, 0.0)
        above, below = F[1:], F[:-1]
        cross = (above > 0) & (below <= 0) & known[1:] & known[:-1]
        nz = cross.shape[0]
        top = nz - 1 - np.argmax(cross[::-1], axis=0)  # highest crossing index (below cell)
        has = cross.any(axis=0)
        jj, ii = np.meshgrid(np.arange(len(ys)), np.arange(len(xs)), indexing="ij")
        fb = below[top, jj, ii]
        fa = above[top, jj, ii]
        with np.errstate(invalid="ignore", divide="ignore"):
            z = lo[2] + v * (top + fb / (fb - fa))
        z = np.where(has, z, np.nan)
        return xs, ys, z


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

        from vbdrake.vision.icp import downsample_maps, icp_frame_to_model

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
