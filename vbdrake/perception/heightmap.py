"""The height map: the ground's height z(x, y) on a regular grid in world, NaN where unknown.

One type from the camera to the feet: the TSDF estimator's ``heightmap`` output
(:func:`~vbdrake.perception.systems.heightmap_of`) is a :class:`HeightGrid`, and so is what the
footholds read (:mod:`vbdrake.locomotion.footholds`, the ``height_map`` input of the
:class:`~vbdrake.terrain.systems.FootholdPiece`).
"""

import numpy as np


class HeightGrid:
    """z[j, i] at (x[i], y[j]) on a regular grid (world, m), NaN unknown; lookups take the
    nearest cell and are NaN off the grid."""

    def __init__(self, x, y, z):
        self.x = np.asarray(x, float)
        self.y = np.asarray(y, float)
        self.z = np.asarray(z, float)
        if self.z.shape != (len(self.y), len(self.x)) or len(self.x) < 2 or len(self.y) < 2:
            raise ValueError(f"HeightGrid: z must be (ny, nx) = ({len(self.y)}, {len(self.x)}) "
                             f"with at least 2 cells each way, got {self.z.shape}")
        self.dx = float(self.x[1] - self.x[0])
        self.dy = float(self.y[1] - self.y[0])

    @classmethod
    def flat(cls, x_range, y_range, cell: float = 0.02, z: float = 0.0) -> "HeightGrid":
        x = np.arange(x_range[0] + cell / 2, x_range[1], cell)
        y = np.arange(y_range[0] + cell / 2, y_range[1], cell)
        return cls(x, y, np.full((len(y), len(x)), float(z)))

    def heights(self, px, py) -> np.ndarray:
        return self.lookup(px, py)[0]

    def lookup(self, px, py):
        """(z, x, y) of the nearest cell to each point: its height (NaN unknown or off the
        grid) and its centre."""
        px, py = np.broadcast_arrays(np.asarray(px, float), np.asarray(py, float))
        i = np.rint((px - self.x[0]) / self.dx).astype(int)
        j = np.rint((py - self.y[0]) / self.dy).astype(int)
        inside = (i >= 0) & (i < len(self.x)) & (j >= 0) & (j < len(self.y))
        out = np.full(px.shape, np.nan)
        out[inside] = self.z[j[inside], i[inside]]
        return out, self.x[0] + i * self.dx, self.y[0] + j * self.dy

    def fill_unknown(self, polygon: np.ndarray, z: float) -> "HeightGrid":
        """A copy with the unknown cells inside a convex polygon (ccw, (k, 2)) set to z."""
        P = np.asarray(polygon, float)
        # Only the cells of the polygon's bounding box are tested.
        i0, i1 = np.searchsorted(self.x, [P[:, 0].min(), P[:, 0].max()])
        j0, j1 = np.searchsorted(self.y, [P[:, 1].min(), P[:, 1].max()])
        X, Y = np.meshgrid(self.x[i0:i1], self.y[j0:j1])
        inside = np.ones(X.shape, bool)
        for a, b in zip(P, np.roll(P, -1, axis=0)):
            inside &= (b[0] - a[0]) * (Y - a[1]) - (b[1] - a[1]) * (X - a[0]) >= 0
        z_new = self.z.copy()
        box = z_new[j0:j1, i0:i1]
        box[inside & ~np.isfinite(box)] = z
        return HeightGrid(self.x, self.y, z_new)
