"""The textured scenes of the reconstruction experiments (thesis Figs. 6.3 and 6.4).

A scene is a floor (the plane z = 0, drawn as an OBJ of textured 0.5 m tiles) and boxes:
books and boxes lying on it, and for ``stairs`` one solid block per step. Every box is a Drake
``Box`` whose perception properties carry a procedural texture (``('phong', 'diffuse_map')``,
stretched per face, REFERENCE.md section 4); the floor is tiled because a single quad would
stretch its texture far below a pixel's footprint (the renderer has no mipmapping, so the
textures keep detail above the footprint of a pixel at 1-2.5 m: features of 4-30 mm).

The same boxes are the ground truth of the metrics: :func:`scene_signed_distance` (distance to
the union of the floor half-space and the boxes) and :func:`sample_scene_surface` (points on the
exposed surface).

``python -m vbdrake.perception.scenes`` rewrites the textures and the floor OBJ in
``models/scenes`` (grey PNGs, deterministic, about 0.6 MB in all).
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np

from vbdrake import resources
from vbdrake.geometry import rot_z
from vbdrake.perception.config import ReconstructionConfig, SceneObject

SCENES_DIR = resources.scenes_dir()
FLOOR_OBJ = SCENES_DIR / "floor.obj"
FLOOR_TILE = 0.5  # m, one texture repeat on the floor
FLOOR_SIZE = (8.0, 5.0)  # m, the floor of every scene (x from -1 to 7, y from -2.5 to 2.5)
FLOOR_CENTER = (3.0, 0.0)
FLOOR_THICKNESS = 0.02  # m, the ground-truth floor slab below z = 0
TEXTURES = {  # name: (size px, seed, mean grey, contrast)
    "floor": (512, 11, 120, 42),
    "tread": (512, 12, 140, 40),
    "book_a": (256, 21, 100, 50),
    "book_b": (256, 22, 150, 45),
    "box_a": (256, 31, 125, 48),
    "box_b": (256, 32, 90, 40),
}


# ----------------------------------------------------------------------------------------
# Assets
# ----------------------------------------------------------------------------------------
def make_texture(n: int, seed: int, mean: float, contrast: float) -> np.ndarray:
    """A grey texture: smooth noise summed over octaves of 16 to 4 texels' period (features
    of 4 to 30 mm on a 0.5 m tile of 512 texels, above a pixel's footprint from 1 to 2.5 m)
    with a little of the coarser octaves for shading; uint8 (n, n)."""
    import cv2

    rng = np.random.default_rng(seed)
    acc = np.zeros((n, n), np.float32)
    for cells, w in ((8, 0.4), (16, 0.5), (32, 0.8), (64, 1.0), (128, 1.0)):
        cells = max(2, cells * n // 512)
        g = rng.standard_normal((cells, cells)).astype(np.float32)
        acc += w * cv2.resize(g, (n, n), interpolation=cv2.INTER_CUBIC)
    acc = (acc - acc.mean()) / acc.std()
    return np.clip(mean + contrast * acc, 0, 255).astype(np.uint8)


def floor_obj(size=FLOOR_SIZE, center=FLOOR_CENTER, tile: float = FLOOR_TILE) -> str:
    """An OBJ of the floor at z = 0: square tiles of side ``tile``, each carrying the whole
    texture (UVs 0..1), normals +z; one mesh so that the renderer draws it in one call."""
    nx, ny = int(round(size[0] / tile)), int(round(size[1] / tile))
    x0, y0 = center[0] - size[0] / 2, center[1] - size[1] / 2
    lines = ["# vbdrake floor: %d x %d tiles of %.2f m, one texture repeat each" % (nx, ny, tile),
             "mtllib floor.mtl", "vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "vn 0 0 1", "usemtl floor"]
    faces = []
    k = 1
    for i in range(nx):
        for j in range(ny):
            xa, ya = x0 + i * tile, y0 + j * tile
            for x, y in ((xa, ya), (xa + tile, ya), (xa + tile, ya + tile), (xa, ya + tile)):
                lines.append(f"v {x:.3f} {y:.3f} 0")
            faces += [f"f {k}/1/1 {k + 1}/2/1 {k + 2}/3/1", f"f {k}/1/1 {k + 2}/3/1 {k + 3}/4/1"]
            k += 4
    return "\n".join(lines + faces) + "\n"


def write_scene_assets(directory: Path | None = None) -> list[Path]:
    """Write the textures and the floor OBJ and MTL to ``directory`` (by default the
    checkout's models/scenes, the committed files)."""
    import cv2

    if directory is None:
        directory = resources.checkout_models_dir() / "scenes"
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for name, (n, seed, mean, contrast) in TEXTURES.items():
        path = directory / f"{name}.png"
        cv2.imwrite(str(path), make_texture(n, seed, mean, contrast))
        out.append(path)
    (directory / "floor.obj").write_text(floor_obj())
    (directory / "floor.mtl").write_text("newmtl floor\nKa 1 1 1\nKd 1 1 1\nmap_Kd floor.png\n")
    out += [directory / "floor.obj", directory / "floor.mtl"]
    return out


def texture_path(name: str) -> Path:
    path = SCENES_DIR / f"{name}.png"
    if not path.exists():
        raise ValueError(f"unknown texture {name!r} (known: {', '.join(TEXTURES)})")
    return path


# ----------------------------------------------------------------------------------------
# Scene geometry
# ----------------------------------------------------------------------------------------
@dc.dataclass(frozen=True)
class SceneBox:
    """A box of ``size`` (along its x, y, z) centred at ``center`` (world), turned by ``yaw``."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    texture: str = "box_a"
    name: str = "box"

    def R_WB(self) -> np.ndarray:
        return rot_z(self.yaw)


def object_box(o: SceneObject, name: str) -> SceneBox:
    return SceneBox((o.position[0], o.position[1], o.z + o.size[2] / 2), tuple(o.size),
                    math.radians(o.yaw_deg), o.texture, name)


def scene_boxes(scene) -> list[SceneBox]:
    """The boxes of a scenario's scene (:class:`vbdrake.scenario.schema.Scene`; not the
    floor): the stairs' steps (``terrain: stairs``), then the objects; none on flat ground."""
    boxes = []
    if scene.terrain == "flat":
        return boxes
    if scene.terrain == "stairs":
        s = scene.stairs
        for i in range(s.count):
            top = (i + 1) * s.rise
            run = s.top_run if (i == s.count - 1 and s.top_run > 0) else s.run
            boxes.append(SceneBox((s.start + i * s.run + 0.5 * run, 0.0, top / 2),
                                  (run, s.width, top), 0.0, "tread", f"step_{i}"))
    boxes += [object_box(o, f"object_{i}") for i, o in enumerate(scene.objects)]
    return boxes


def floor_extent() -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the floor."""
    (lx, ly), (cx, cy) = FLOOR_SIZE, FLOOR_CENTER
    return cx - lx / 2, cx + lx / 2, cy - ly / 2, cy + ly / 2


def add_scene(scene_graph, scene):
    """Register the floor tiles and the ``scene``'s boxes as anchored geometry with perception (textured)
    and illustration (grey) properties; returns the source id."""
    from pydrake.geometry import (
        Box,
        GeometryInstance,
        IllustrationProperties,
        Mesh,
        PerceptionProperties,
        Rgba,
    )
    from pydrake.math import RigidTransform, RotationMatrix

    source = scene_graph.RegisterSource("reconstruction_scene")

    def props(texture: str, grey: float):
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(1.0, 1.0, 1.0, 1.0))
        perception.AddProperty("phong", "diffuse_map", str(texture_path(texture)))
        illustration = IllustrationProperties()
        illustration.AddProperty("phong", "diffuse", Rgba(grey, grey, grey * 0.95, 1.0))
        return perception, illustration

    x0, x1, y0, y1 = floor_extent()
    g = GeometryInstance(RigidTransform(), Mesh(str(FLOOR_OBJ)), "floor")
    g.set_perception_properties(PerceptionProperties())  # the OBJ's material has the texture
    scene_graph.RegisterAnchoredGeometry(source, g)
    # One illustration box for the whole floor (Meshcat draws it, the cameras do not).
    floor = GeometryInstance(RigidTransform([(x0 + x1) / 2, (y0 + y1) / 2, -FLOOR_THICKNESS / 2]),
                             Box(x1 - x0, y1 - y0, FLOOR_THICKNESS), "floor_illustration")
    il = IllustrationProperties()
    il.AddProperty("phong", "diffuse", Rgba(0.75, 0.72, 0.65, 1.0))
    floor.set_illustration_properties(il)
    scene_graph.RegisterAnchoredGeometry(source, floor)
    for k, b in enumerate(scene_boxes(scene)):
        X = RigidTransform(RotationMatrix(b.R_WB()), list(b.center))
        g = GeometryInstance(X, Box(*b.size), b.name)
        perception, illustration = props(b.texture, 0.35 + 0.1 * (k % 4))
        g.set_perception_properties(perception)
        g.set_illustration_properties(illustration)
        scene_graph.RegisterAnchoredGeometry(source, g)
    return source


# ----------------------------------------------------------------------------------------
# Ground truth
# ----------------------------------------------------------------------------------------
def box_signed_distance(p_W: np.ndarray, b: SceneBox) -> np.ndarray:
    """Signed distance of points (N, 3) to the box (negative inside), exact."""
    p_B = (p_W - np.asarray(b.center)) @ b.R_WB()  # rows: R_WB^T (p - c)
    q = np.abs(p_B) - np.asarray(b.size) / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside


def scene_signed_distance(p_W: np.ndarray, boxes: list[SceneBox]) -> np.ndarray:
    """Signed distance to the union of the floor half-space z <= 0 and the boxes (exact
    outside the union; inside, the largest of the depths, which is exact near the surface)."""
    p_W = np.atleast_2d(np.asarray(p_W, float))
    d = p_W[:, 2].copy()
    for b in boxes:
        d = np.minimum(d, box_signed_distance(p_W, b))
    return d


def sample_scene_surface(boxes: list[SceneBox], x_range, y_range, spacing: float = 0.01):
    """Points (N, 3) and outward normals (N, 3) on the exposed surface of the scene: the floor
    in the rectangle x_range x y_range and the faces of the boxes (not their bottoms), less
    the points inside another solid (the floor under a book, a step's hidden faces)."""
    pts, nrm = [], []
    xs = np.arange(x_range[0], x_range[1] + 1e-9, spacing)
    ys = np.arange(y_range[0], y_range[1] + 1e-9, spacing)
    X, Y = np.meshgrid(xs, ys)
    pts.append(np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)]))
    nrm.append(np.tile([0.0, 0.0, 1.0], (X.size, 1)))
    for b in boxes:
        R = b.R_WB()
        half = np.asarray(b.size) / 2
        for axis in range(3):
            for sign in (-1.0, 1.0):
                if axis == 2 and sign < 0:
                    continue  # bottoms rest on the floor or a step
                a1, a2 = [k for k in range(3) if k != axis]
                u = np.arange(-half[a1] + spacing / 2, half[a1], spacing)
                v = np.arange(-half[a2] + spacing / 2, half[a2], spacing)
                U, V = np.meshgrid(u, v)
                p_B = np.zeros((U.size, 3))
                p_B[:, a1], p_B[:, a2] = U.ravel(), V.ravel()
                p_B[:, axis] = sign * half[axis]
                n_B = np.zeros(3)
                n_B[axis] = sign
                pts.append(p_B @ R.T + np.asarray(b.center))
                nrm.append(np.tile(R @ n_B, (U.size, 1)))
    P, N = np.vstack(pts), np.vstack(nrm)
    # Exposed: a small step outward along the normal leaves every solid.
    exposed = scene_signed_distance(P + 1e-3 * N, boxes) > 0.5e-3
    return P[exposed], N[exposed]


if __name__ == "__main__":
    for p in write_scene_assets():
        print(p, p.stat().st_size)


def render_depth(boxes: list[SceneBox], intr, X_WC: np.ndarray, floor: bool = True) -> np.ndarray:
    """Exact z-depth image of the floor plane z = 0 and the boxes seen from X_WC (ray-box
    slab intersection per pixel centre): the test oracle of the stereo-free pipeline."""
    rays = intr.rays().reshape(-1, 3).astype(np.float64)
    d_W = rays @ X_WC[:3, :3].T  # per unit z-depth
    o = X_WC[:3, 3]
    t = np.full(len(rays), np.inf)
    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = -o[2] / d_W[:, 2]
        t = np.where(tf > 0, tf, t)
    for b in boxes:
        R = b.R_WB()
        o_B = R.T @ (o - np.asarray(b.center))
        d_B = d_W @ R
        half = np.asarray(b.size) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - o_B) / d_B
            t2 = (half - o_B) / d_B
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tmax >= tmin) & (tmin > 0)
        t = np.where(hit & (tmin < t), tmin, t)
    t[~np.isfinite(t)] = np.nan
    return t.reshape(intr.height, intr.width).astype(np.float32)
