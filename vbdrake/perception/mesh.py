"""The zero level set of the TSDF as a triangle mesh (naive surface nets), and PLY output.

Surface nets (Gibson 1998): every grid cell crossed by the surface gets one vertex, the mean
of the zero crossings on its edges (linear interpolation of F along each edge); every grid
edge with a sign change becomes a quad joining the vertices of the four cells around it.
On a plane every edge crossing lies on the plane, so the vertices do too (exact), and the
mesh needs no case table. Faces are oriented with their normal toward F > 0 (free space).
scikit-image's marching cubes is not a dependency of the project; this is 60 lines of numpy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def surface_nets(F: np.ndarray, valid: np.ndarray, origin, voxel_size: float):
    """Mesh of {F = 0} over voxels where ``valid``: F and valid are (nz, ny, nx) arrays,
    voxel (ix, iy, iz) at origin + voxel_size (ix, iy, iz). Returns (vertices (N, 3) float64
    in world, faces (M, 3) int32)."""
    nz, ny, nx = F.shape
    pos = F > 0
    shape_c = np.array([nz - 1, ny - 1, nx - 1])  # cells, indexed (z, y, x)
    keys, points, quads, signs = [], [], [], []
    # axis index in (z, y, x) order: 2 = x, 1 = y, 0 = z
    for axis in (2, 1, 0):
        a = [slice(None)] * 3
        b = [slice(None)] * 3
        a[axis] = slice(0, -1)
        b[axis] = slice(1, None)
        Fa, Fb = F[tuple(a)], F[tuple(b)]
        cross = valid[tuple(a)] & valid[tuple(b)] & (pos[tuple(a)] != pos[tuple(b)])
        idx = np.argwhere(cross)  # (n, 3) edge start voxel (z, y, x)
        if len(idx) == 0:
            continue
        fa = Fa[cross]
        fb = Fb[cross]
        t = fa / (fa - fb)
        p = idx.astype(np.float64)
        p[:, axis] += t
        others = [k for k in range(3) if k != axis]
        # The 4 cells around the edge: offsets -1/0 along the two other axes.
        cells = []
        for d0, d1 in ((0, 0), (-1, 0), (-1, -1), (0, -1)):
            c = idx.copy()
            c[:, others[0]] += d0
            c[:, others[1]] += d1
            cells.append(c)
        cells = np.stack(cells, axis=1)  # (n, 4, 3)
        inside = np.all((cells >= 0) & (cells < shape_c), axis=(1, 2))
        cells, p, fa = cells[inside], p[inside], fa[inside]
        k = (cells[..., 0] * shape_c[1] + cells[..., 1]) * shape_c[2] + cells[..., 2]  # (n, 4)
        keys.append(k.reshape(-1))
        points.append(np.repeat(p, 4, axis=0))
        quads.append(k)
        normal = np.zeros((len(fa), 3))
        normal[:, axis] = np.where(fa > 0, -1.0, 1.0)  # toward F > 0
        signs.append(normal)
    if not keys:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    keys = np.concatenate(keys)
    points = np.concatenate(points)
    uniq, inv = np.unique(keys, return_inverse=True)
    count = np.bincount(inv)
    verts = np.column_stack([np.bincount(inv, points[:, k]) for k in range(3)]) / count[:, None]
    quads = np.searchsorted(uniq, np.concatenate(quads))  # (m, 4) vertex indices
    signs = np.concatenate(signs)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    want = np.concatenate([signs, signs])
    # vertices are in (z, y, x) voxel units: to world (x, y, z)
    world = origin + voxel_size * verts[:, ::-1]
    want = want[:, ::-1]
    n = np.cross(world[tris[:, 1]] - world[tris[:, 0]], world[tris[:, 2]] - world[tris[:, 0]])
    flip = np.sum(n * want, axis=1) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return world, tris.astype(np.int32)


def volume_mesh(volume, min_weight: float = 0.0):
    """The zero level set of a :class:`vbdrake.perception.tsdf.TsdfVolume` over voxels fused with
    more than ``min_weight``."""
    valid = np.isfinite(volume.tsdf) & (volume.weight > min_weight)
    return surface_nets(np.nan_to_num(volume.tsdf), valid, volume.origin, volume.voxel_size)


def write_ply(path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Binary little-endian PLY: float32 vertices, int32 triangle faces."""
    vertices = np.asarray(vertices, "<f4")
    faces = np.asarray(faces, "<i4")
    header = ("ply\nformat binary_little_endian 1.0\ncomment vbdrake TSDF zero level set\n"
              f"element vertex {len(vertices)}\nproperty float x\nproperty float y\n"
              f"property float z\nelement face {len(faces)}\n"
              "property list uchar int vertex_indices\nend_header\n")
    face_rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["i"] = faces
    with open(Path(path), "wb") as fh:
        fh.write(header.encode())
        fh.write(vertices.tobytes())
        fh.write(face_rec.tobytes())


def read_ply(path):
    """Read back what :func:`write_ply` writes: (vertices (N, 3), faces (M, 3))."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    nv = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    nf = int(next(h for h in header if h.startswith("element face")).split()[-1])
    v = np.frombuffer(data, "<f4", nv * 3, end).reshape(nv, 3)
    rec = np.frombuffer(data, dtype=[("n", "u1"), ("i", "<i4", (3,))], count=nf,
                        offset=end + nv * 12)
    return v.astype(np.float64), rec["i"].copy()
