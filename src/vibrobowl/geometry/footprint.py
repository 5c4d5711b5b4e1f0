"""Where a wall mesh has a floor: the raster the DEM uses to tell lost grains from lost physics.

Seen from above, a bowl holds a grain if there is an upward-facing part of the mesh under
it — for the toroidal channel the annulus between the rims (and the column's top, if any).
A grain that leaves that footprint *above* the mesh's top has gone over a rim: once it is
below the top outside the footprint, it has escaped (a physical outcome of violent
settings). A grain that leaves the footprint *below* the top went through a wall: a
numerical failure.

The raster marks the cells whose centre lies under an upward-facing face (normal towards
the media with a positive z component), then erodes the mark by one cell so that a grain
just outside a rim is never taken as over the floor. Each cell also keeps the lowest z of
the faces over it: a grain whose centre is a radius below that has fallen through the
floor (faster than a step can see it touch). Body frame, m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.ndimage import binary_erosion

# The raster stays below this many cells a side (memory and build time); a coarser cell only
# moves the footprint's edge, never the decision for a grain in contact with a rim.
_MAX_CELLS = 4096


@dataclass(frozen=True)
class Footprint:
    """Cells ``(ix, iy)`` of size ``cell`` from ``lo`` (x, y); ``mask[ix, iy]`` over a floor;
    ``top`` = the mesh's highest z."""

    lo: np.ndarray  # (2,) m
    cell: float  # m
    mask: np.ndarray  # (nx, ny) bool
    top: float  # m
    floor: np.ndarray  # (nx, ny) m: lowest z of the faces over the cell (+inf: none)

    def over(self, xy) -> np.ndarray:
        """Whether body-frame points ``xy`` (..., ≥2) lie over the floor."""
        idx = np.floor((np.asarray(xy)[..., :2] - self.lo) / self.cell).astype(int)
        inside = np.all((idx >= 0) & (idx < self.mask.shape), axis=-1)
        idx = np.where(inside[..., None], idx, 0)
        return inside & self.mask[idx[..., 0], idx[..., 1]]


def footprint(mesh: trimesh.Trimesh, cell: float) -> Footprint:
    """The footprint raster of ``mesh`` (normals towards the media) at about ``cell`` (m)."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    up = np.asarray(mesh.face_normals)[:, 2] > 1e-9
    span = np.ptp(tri[..., :2].reshape(-1, 2), axis=0)
    cell = max(float(cell), float(span.max()) / (_MAX_CELLS - 4))
    lo = tri[..., :2].reshape(-1, 2).min(axis=0) - 2.0 * cell
    dims = np.ceil((span + 4.0 * cell) / cell).astype(int) + 1
    mask = np.zeros(tuple(dims), dtype=bool)
    floor = np.full(tuple(dims), np.inf)
    t = tri[up][..., :2]
    z_low = tri[up][..., 2].min(axis=1)
    if len(t):
        # per face, the cell centres lo + (i + ½)·cell inside its bounding box …
        i0 = np.ceil((t.min(axis=1) - lo) / cell - 0.5).astype(int)
        i1 = np.floor((t.max(axis=1) - lo) / cell - 0.5).astype(int)
        nxy = np.maximum(i1 - i0 + 1, 0)
        count = nxy[:, 0] * nxy[:, 1]
        face = np.repeat(np.arange(len(t)), count)
        local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        ix = i0[face, 0] + local % np.maximum(nxy[face, 0], 1)
        iy = i0[face, 1] + local // np.maximum(nxy[face, 0], 1)
        px = lo[0] + (ix + 0.5) * cell
        py = lo[1] + (iy + 0.5) * cell
        # … that lie in its projection (all three edge functions of one sign, edges
        # included): an edge u → v's function (v − u) × (p − u), each a face's edge
        # vector taken per face and its corner per centre, in one coordinate at a time (a
        # gather of a column is a fraction of one of the rows of (n, 2) arrays)
        eps = 1e-12 * cell * cell
        above, below = None, None
        for u, v in ((0, 1), (1, 2), (2, 0)):
            du_x, du_y = (t[:, v, 0] - t[:, u, 0])[face], (t[:, v, 1] - t[:, u, 1])[face]
            side = du_x * (py - t[face, u, 1]) - du_y * (px - t[face, u, 0])
            above = side >= -eps if above is None else above & (side >= -eps)
            below = side <= eps if below is None else below & (side <= eps)
        inside = above | below
        mask[ix[inside], iy[inside]] = True
        np.minimum.at(floor, (ix[inside], iy[inside]), z_low[face[inside]])
    mask = binary_erosion(mask, structure=np.ones((3, 3), dtype=bool))
    return Footprint(lo, cell, mask, float(tri[..., 2].max()), floor)
