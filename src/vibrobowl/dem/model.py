"""The DEM model: everything that does not change during a run (Taichi fields).

Per particle: radius (m), mass (kg), moment of inertia (kg·m², a solid sphere 2/5·m·r²),
material index. Per material pair: the contact-law tables. Walls: analytic planes (point,
unit normal into the granular domain, material), fixed in the lab; and one triangle mesh
(the bowl), given in its body frame and moved by the engine's motion. The broad-phase grid:
a box domain and a cell size of at least the largest contact reach (2·r_max + skin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import taichi as ti

from ..budget import grid_cell, material_rows_for, rows_for, spare_rows
from ..config import Machine, Simulation
from ..geometry.footprint import Footprint
from ..kernels import runtime
from ..kernels.contact import damping_factors
from . import pool
from .materials import PairTables

if TYPE_CHECKING:
    from ..geometry.parts import FaceLookup

# particle rows below which the particles' loops run on one thread (see Model.__init__)
SERIAL_BELOW = 768
# The neighbour lists' default skin, a fraction of the smallest radius: the config's
# (``simulation.skin``, where the choice is explained), one number for both.
SKIN = Simulation.model_fields["skin"].default
# Model.build's default gravity, m/s² along −z: the config's (``machine.gravity``), one number.
GRAVITY = (0.0, 0.0, -Machine.model_fields["gravity"].default)
# a clump's step walks its members (tens): fewer clumps than this go on one thread
SERIAL_CLUMPS_BELOW = 32


# the footprint raster's value of a cell with no floor (kernels/status.py over_floor)
FOOT_NONE = 3.0e38


def _floor_raster(mask: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """The footprint as one f32 per cell: the floor's lowest z (rounded down, so that the
    fell-through test is never stricter than in f64) where ``mask``, else FOOT_NONE."""
    low = np.where(mask, floor, 0.0)
    f32 = low.astype(np.float32)
    f32 = np.where(f32.astype(np.float64) > low, np.nextafter(f32, np.float32(-np.inf)), f32)
    return np.where(mask, f32, np.float32(FOOT_NONE)).astype(np.float32)


def _cell_floors(lo, cell: float, dims, foot, floor: np.ndarray) -> np.ndarray:
    """Per cell of a face grid (origin ``lo``, size ``cell``, ``dims``; numbered as the
    grid's, one entry a cell): the highest floor of the footprint raster ``floor``
    (``_floor_raster`` of ``foot``) under the cell's extent in x and y, padded by a raster
    cell, where the raster has a floor under all of it; elsewhere, and in the grid's outer
    columns (a grain beyond the grid is clamped into them), FOOT_NONE. A grain in the bowl
    below the mesh's top, in a cell whose floor this is, over it less its radius, is where
    the footprint check (kernels/status.follow) would leave it, flagging nothing."""
    nx, ny, nz = (int(d) for d in dims)
    out = np.full((nx, ny), np.float32(FOOT_NONE), dtype=np.float32)

    def spans(axis: int, count: int) -> list[tuple[int, int, int]]:
        """(grid index, first and last raster index) of the inner cells along ``axis``
        whose padded extent lies within the raster."""
        found = []
        for i in range(1, count - 1):
            ends = (lo[axis] + i * cell - foot.cell, lo[axis] + (i + 1) * cell + foot.cell)
            k0, k1 = (int(np.floor((v - foot.lo[axis]) / foot.cell)) for v in ends)
            if k0 >= 0 and k1 < floor.shape[axis]:
                found.append((i, k0, k1))
        return found

    ys = spans(1, ny)
    for ix, kx0, kx1 in spans(0, nx):
        for iy, ky0, ky1 in ys:
            out[ix, iy] = floor[kx0 : kx1 + 1, ky0 : ky1 + 1].max()  # (FOOT_NONE if any has none)
    # cell (ix, iy, iz) is entry (iz·ny + iy)·nx + ix
    return np.broadcast_to(out.T[None, :, :], (nz, ny, nx)).reshape(-1)


def _interior_cells(
    lo, cell: float, dims, start: np.ndarray, foot, floor: np.ndarray, samples: int = 3
) -> np.ndarray:
    """Per cell of a face grid (origin ``lo``, size ``cell``, ``dims``, CSR ``start``):
    whether it lists no face and lies inside the bowl — ``samples``³ points spread over it,
    corners included, all over the footprint raster ``floor`` (``_floor_raster`` of
    ``foot``), not below its floor and not above the mesh's top. A cell that lists no face
    is farther than the grid's reach from every face, so it does not straddle the wall: the
    whole cell is on the side its points show, and a grain in it (in the bowl, below the
    top) is where the footprint check would leave it."""
    dims = tuple(int(d) for d in dims)
    empty = np.diff(start) == 0
    iz, iy, ix = np.unravel_index(np.flatnonzero(empty), (dims[2], dims[1], dims[0]))
    t = np.linspace(0.0, 1.0, samples)
    ok = np.ones(ix.size, dtype=bool)
    for fx in t:
        for fy in t:
            for fz in t:
                p = np.asarray(lo, float) + cell * np.column_stack([ix + fx, iy + fy, iz + fz])
                k = np.floor((p[:, :2] - foot.lo) / foot.cell).astype(np.int64)
                over = np.all((k >= 0) & (k < floor.shape), axis=1)
                k = np.where(over[:, None], k, 0)
                low = floor[k[:, 0], k[:, 1]].astype(np.float64)
                ok &= over & (low < FOOT_NONE) & (p[:, 2] >= low) & (p[:, 2] <= foot.top)
    inside = np.zeros(empty.size, dtype=bool)
    inside[np.flatnonzero(empty)] = ok
    return inside


@dataclass(frozen=True)
class MeshWall:
    """A triangle wall prepared for the kernels: triangles, active-feature bits and a static
    grid of cells (size ``cell``, from ``lo``) listing the faces within ``reach`` of it."""

    faces: np.ndarray  # (F, 3) vertex indices
    triangles: np.ndarray  # (F, 3, 3) m
    normals: np.ndarray  # (F, 3) unit, towards the media
    flags: np.ndarray  # (F,) int32: bit k edge k active, bit 3 + k vertex k active
    lo: np.ndarray  # (3,) m
    cell: float  # m
    dims: tuple[int, int, int]
    cell_start: np.ndarray  # (cells + 1,) int32, CSR over cells
    cell_ids: np.ndarray  # (entries,) int32 face ids
    material_index: int
    footprint: "Footprint"  # where the mesh has a floor (lost grains, penetrations)

    member_grid: tuple | None = None  # (lo, cell, dims, cell_start, cell_ids) for members

    @classmethod
    def build(
        cls,
        mesh,
        reach: float,
        material_index: int,
        resolution: float,
        member_reach: float | None = None,
    ) -> "MeshWall":
        """From a trimesh with normals towards the media; ``reach`` (m) is the largest grain
        radius: a grain can touch a face only if its centre is within that distance;
        ``resolution`` (m) the footprint raster's cell (a quarter of the smallest grain).
        ``member_reach`` (m): the largest clump member's radius, for a second grid the
        members use (so that the grains' cells stay as small as the grains)."""
        from ..geometry.features import active_features
        from ..geometry.footprint import footprint

        edge_active, vertex_active = active_features(mesh)
        tri = np.asarray(mesh.triangles, dtype=np.float64)
        flags = (edge_active.astype(np.int32) << np.arange(3)).sum(axis=1)
        flags += (vertex_active[mesh.faces].astype(np.int32) << (3 + np.arange(3))).sum(axis=1)
        edge = float(np.median(mesh.edges_unique_length))
        lo, cell, dims, start, ids = _face_grid(tri, reach, edge)
        members = None if member_reach is None else _face_grid(tri, member_reach, edge)
        return cls(
            np.asarray(mesh.faces),
            tri,
            np.asarray(mesh.face_normals, dtype=np.float64),
            flags.astype(np.int32),
            lo,
            cell,
            dims,
            start,
            ids,
            material_index,
            footprint(mesh, resolution),
            members,
        )


def _face_grid(tri: np.ndarray, reach: float, edge: float):
    """A static grid over triangles ``tri`` (F, 3, 3): (lo, cell size, dims, CSR start per
    cell, face ids) listing per cell the faces within ``reach`` (m) of it; cells of at least
    2·reach and the median edge ``edge``."""
    cell = max(2.0 * reach, edge)
    lo = tri.reshape(-1, 3).min(axis=0) - reach
    hi = tri.reshape(-1, 3).max(axis=0) + reach
    dims = tuple(int(d) for d in np.maximum(np.ceil((hi - lo) / cell), 1))
    tlo = np.floor((tri.min(axis=1) - reach - lo) / cell).astype(int)
    thi = np.floor((tri.max(axis=1) + reach - lo) / cell).astype(int)
    tlo = np.clip(tlo, 0, np.array(dims) - 1)
    thi = np.clip(thi, 0, np.array(dims) - 1)
    # each face into the cells its reach-padded box overlaps, face after face (so that a
    # cell lists its faces in id order), all at once: a Python loop over the faces took
    # most of a warm start's model build (benchmarks/HISTORY.md, 2026-12-23)
    span = thi - tlo + 1  # (F, 3) cells of each face's box along x, y, z
    size = span.prod(axis=1)
    ids = np.repeat(np.arange(len(tri)), size)
    k = np.arange(len(ids)) - np.repeat(np.cumsum(size) - size, size)  # within the box
    sx, sy = span[ids, 0], span[ids, 1]
    gx, gy, gz = k % sx, (k // sx) % sy, k // (sx * sy)
    cells = ((tlo[ids, 2] + gz) * dims[1] + tlo[ids, 1] + gy) * dims[0] + tlo[ids, 0] + gx
    order = np.argsort(cells, kind="stable")
    counts = np.bincount(cells, minlength=int(np.prod(dims)))
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return lo, cell, dims, start, ids[order].astype(np.int32)


@dataclass(frozen=True)
class ClumpSpec:
    """A rigid clump of spheres (a finger part) for :meth:`Model.build`: member centres in
    its body frame (origin at the centre of mass, axes the principal axes of inertia), m;
    member radii, m; mass, kg; principal moments of inertia, kg·m²; material name."""

    offsets: np.ndarray  # (k, 3)
    radii: np.ndarray  # (k,)
    mass: float
    inertia: np.ndarray  # (3,)
    material: str
    # the part's own mesh in the same body frame with its face lookup, where the clump's
    # contacts are booked (kernels/maps.py); None: no face map
    surface: FaceLookup | None = None


@dataclass(frozen=True)
class Plane:
    """An infinite wall through ``point`` (m) with unit ``normal`` pointing into the domain."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    material: str


@ti.data_oriented
class Model:
    """Static fields of a run; build it with :meth:`build`, after which it is frozen (its
    attributes cannot be rebound; the fields are filled once, by ``build`` — but for the
    order of the free grains' per-particle constants, which follows the engine's spatial
    sort: ``grain_id``, :mod:`vibrobowl.dem.order`)."""

    _frozen = False

    def __setattr__(self, name, value):
        if self._frozen:
            raise AttributeError(f"the DEM model is frozen once built: cannot set '{name}'")
        super().__setattr__(name, value)

    def __init__(
        self,
        n: int,
        material_rows: int,
        n_planes: int,
        slots: int,
        wall_slots: int,
        grid_dims: tuple[int, int, int],
        fp,
        mesh: "MeshWall | None" = None,
        n_clumps: int = 0,
        surfaces: tuple = (),
        n_grains: int | None = None,
        clump_kinds: tuple = (),
        rows: tuple = (None, None, None),
    ):
        # (a reused model, vibrobowl.dem.pool: built anew on its own fields)
        self.__dict__["_frozen"] = False
        F = pool.Fields(self)
        self.n, self.n_planes, self.slots, self.wall_slots = n, n_planes, slots, wall_slots
        # the per-particle fields' length (``rows[0]``, default n): a model with room for
        # more particles than it has shares its kernels with every model of as many rows
        # (vibrobowl.dem.pool), since no kernel compiles n in — they loop over the particles
        # in use, ``count`` (and the free grains, ``grains``); the slots from n on are
        # never read. The same for the clumps (``rows[1]``, ``clumps``) and the faces of
        # their maps (``rows[2]``). ``n``, ``n_grains``, ``n_clumps`` and ``n_part_faces``
        # are for the host only.
        rows = self._pool_key[1]  # (the rows of the key it was made with: Model.__new__)
        used, (self.rows, self.clump_rows, self.face_rows) = _rows(
            n, n_clumps, surfaces, clump_kinds, rows
        )
        # The same for every other length: the grids' and the meshes' fields are as long as
        # those of the key the model was made with (at least this model's, _lengths), and
        # their sizes in use — grid dimensions, cells, the mesh's faces — are read at run
        # time from fields (grid_n, cells, mesh_n, member_n, member_base, foot_n): a model
        # of another bowl or grid whose lengths fit shares the kernels. The plain sizes
        # below (grid_dims, n_cells, n_faces, mesh_dims, …) are for the host only.
        lengths = self._pool_key[2]
        if min(h - w for h, w in zip(lengths, _lengths(grid_dims, mesh, surfaces))) < 0:
            raise ValueError(f"lengths {lengths} too short for this model's")
        (
            self.cell_rows,
            self.mesh_face_rows,
            starts,
            entries,
            foot_x,
            foot_y,
            tri,
            kinds,
            surf_cells,
            surf_ids,
        ) = lengths
        self.n_part_faces = used[2]
        if min(r - u for r, u in zip((self.rows, self.clump_rows, self.face_rows), used)) < 0:
            raise ValueError(f"rows {rows} for {used} particles, clumps and part faces")
        n = self.rows
        self.capacity = n * slots  # neighbour-list entries, shared by all rows
        self.count = F.scalar(ti.i32, ())  # particles in use (the kernels' n)
        self.grains = F.scalar(ti.i32, ())  # free grains in use, slots 0 … grains − 1
        self.grid_dims = tuple(int(g) for g in grid_dims)
        self.n_cells = int(np.prod(self.grid_dims))
        self.grid_n = F.vector(3, ti.i32, ())  # the broad-phase grid's cells along x, y, z
        self.cells = F.scalar(ti.i32, ())  # and in all
        self.fp = fp
        # A parallel loop on the CPU backend costs tens of µs to dispatch, and on one thread
        # it stepped slower than the same loop serialised; on two threads, below about 768
        # rows a serial loop was faster too (benchmarks/HISTORY.md, the eleventh part of
        # issue 23). So: serial on one thread, and below SERIAL_BELOW rows.
        loops = _loops((self.rows, self.clump_rows, self.face_rows))
        self.serial = loops[0] or runtime.threads() == 1
        self.radius = F.scalar(fp, n)
        self.mass = F.scalar(fp, n)
        self.inv_mass = F.scalar(fp, n)
        self.inv_inertia = F.scalar(fp, n)
        self.material = F.scalar(ti.i32, n)
        mm = (material_rows, material_rows)  # (the materials' rows: material_rows_for)
        self.e_star, self.g_star = F.scalar(fp, mm), F.scalar(fp, mm)
        # the damping β as the contact law's factors (vibrobowl.kernels.contact.damping_factors)
        self.damp_n, self.damp_t = F.scalar(fp, mm), F.scalar(fp, mm)
        self.friction, self.rolling_friction = F.scalar(fp, mm), F.scalar(fp, mm)
        self.rolling_model = F.scalar(ti.i32, mm)
        planes = max(n_planes, 1)
        self.plane_point = F.vector(3, ti.f64, planes)
        self.plane_normal = F.vector(3, fp, planes)
        self.plane_material = F.scalar(ti.i32, planes)
        # the wall mesh: triangles (body frame), active-feature bits (edges 0–2, vertices
        # 3–5), and a static grid listing, per cell, the faces within reach of a grain there
        self.n_faces = 0 if mesh is None else len(mesh.faces)
        self.has_mesh = mesh is not None  # (the kernels' test; n_faces is the host's)
        # the bowl's material, an index of the pair tables: read at run time, so that bowls
        # of other materials share the kernels
        self.mesh_material = F.scalar(ti.i32, ())
        self.mesh_dims = (1, 1, 1) if mesh is None else tuple(int(d) for d in mesh.dims)
        self.mesh_n = F.vector(3, ti.i32, ())  # its grid's cells along x, y, z
        faces = self.mesh_face_rows
        self.face_vertex = F.vector(3, ti.f64, (faces, 3))
        self.face_normal = F.vector(3, ti.f64, faces)
        # each face's bounding sphere (centroid, largest vertex distance): a grain farther
        # than its radius from it cannot touch the face (a cheap test before the closest point)
        self.face_centre = F.vector(3, ti.f64, faces)
        self.face_bound = F.scalar(ti.f64, faces)
        self.face_flags = F.scalar(ti.i32, faces)
        self.mesh_lo = F.vector(3, ti.f64, ())
        self.mesh_cell = F.scalar(ti.f64, ())
        # the members' grid (MeshWall.member_grid) follows the grains' in the same arrays
        grid_b = None if mesh is None else mesh.member_grid
        self.member_mesh_dims = (1, 1, 1) if grid_b is None else tuple(int(d) for d in grid_b[2])
        self.member_mesh_base = int(np.prod(self.mesh_dims)) + 1  # its first start entry
        self.member_n = F.vector(3, ti.i32, ())
        self.member_base = F.scalar(ti.i32, ())
        self.face_cell_start = F.scalar(ti.i32, starts)
        # 1 where a cell lists no face and lies inside the bowl, over the floor and below
        # the top: a grain there cannot be out of the footprint (no footprint check)
        self.mesh_inside = F.scalar(ti.i8, starts)
        # per cell: the highest floor under it where it is wholly over the footprint, else
        # FOOT_NONE (_cell_floors): a grain in the bowl over it skips the raster's read
        self.cell_floor = F.scalar(ti.f32, starts)
        self.face_cell_ids = F.scalar(ti.i32, entries)
        self.member_mesh_lo = F.vector(3, ti.f64, ())
        self.member_mesh_cell = F.scalar(ti.f64, ())
        # the mesh's footprint (vibrobowl.geometry.footprint) and top, body frame
        self.foot_dims = (
            (1, 1) if mesh is None else tuple(int(d) for d in mesh.footprint.mask.shape)
        )
        # one f32 per cell (every grain reads it every step; two arrays, a mask and an f64
        # floor, cost two cache lines a grain and 6 MB at 50k grains of 1.75 mm): the floor's
        # lowest z rounded down, or FOOT_NONE where the mesh has no floor
        self.foot_floor = F.scalar(ti.f32, (foot_x, foot_y))
        self.foot_n = F.vector(2, ti.i32, ())  # the raster's cells in use along x, y
        self.foot_lo = F.vector(2, ti.f64, ())
        self.foot_cell = F.scalar(ti.f64, ())
        self.mesh_top = F.scalar(ti.f64, ())
        self.gravity = F.vector(3, fp, ())
        self.domain_lo = F.vector(3, ti.f64, ())
        self.cell_size = F.scalar(ti.f64, ())
        self.skin = F.scalar(fp, ())
        self.max_overlap = F.scalar(fp, ())  # a contact's overlap limit, in the smaller radius
        self.mass_np = np.zeros(self.n)  # kg, host copy
        # the stable id of the grain whose constants each slot holds (host): the per-particle
        # fields follow the order of the state the engine steps (vibrobowl.dem.order), which
        # a spatial sort changes — the one change a built model takes
        self.grain_id = np.arange(self.n)
        # clumps (kernels/clump.py): the particles from n_grains on are their member spheres,
        # stored back to back by clump; a member's mass is its clump's (the contact law's
        # effective mass)
        self.n_clumps = int(n_clumps)
        self.parts = None  # vibrobowl.dem.setup.Parts, when the clumps are a run's parts
        self.serial_clumps = loops[1] or runtime.threads() == 1
        self.n_grains = self.n if n_grains is None else int(n_grains)
        self.clumps = F.scalar(ti.i32, ())  # clumps in use (the kernels' count)
        clumps = max(self.clump_rows, 1)
        self.owner = F.scalar(ti.i32, n)  # clump of the particle, −1 for a free grain
        self.member_offset = F.vector(3, ti.f64, n)  # body frame, m
        self.clump_first = F.scalar(ti.i32, clumps)
        self.clump_count = F.scalar(ti.i32, clumps)
        self.clump_inv_mass = F.scalar(fp, clumps)
        self.clump_inertia = F.vector(3, ti.f64, clumps)  # principal, kg·m²
        self.clump_extent = F.scalar(ti.f64, clumps)  # m, farthest member surface from X
        self.grain_reach = F.scalar(ti.f64, ())  # m, largest grain radius + skin
        self.clump_mass_np = np.zeros(self.n_clumps)
        self.clump_members_np = np.zeros((self.n_clumps, 2), dtype=np.int64)  # first, count
        # the parts' face maps (kernels/maps.py): per distinct surface (a part template) its
        # triangles (body frame) and lookup grid, back to back; per clump its template (−1:
        # none) and its faces' first entry in the state's ``part_face``
        self.n_surfaces = len(surfaces)
        self.surf_vertex = F.vector(3, ti.f64, (tri, 3))
        self.surf_lo = F.vector(3, ti.f64, kinds)
        self.surf_h = F.scalar(ti.f64, kinds)
        self.surf_dims = F.vector(3, ti.i32, kinds)
        self.surf_cell_base = F.scalar(ti.i32, kinds)
        self.surf_face_base = F.scalar(ti.i32, kinds)
        self.surf_start = F.scalar(ti.i32, surf_cells)
        self.surf_ids = F.scalar(ti.i32, surf_ids)
        self.clump_template = F.scalar(ti.i32, clumps)
        self.clump_face_base = F.scalar(ti.i32, clumps)
        # (n_part_faces, above: the faces of all clumps' maps)
        self.clump_faces_np = np.zeros((self.n_clumps, 2), dtype=np.int64)  # first, count
        F.done()

    def __new__(cls, *args, **kwargs):
        # A free model with more rows than this one asks for (particles, clumps, part faces)
        # but the same in every other size serves as well: no kernel compiles the rows in,
        # and the rows from the counts on are never read (tests/validation/test_dem_rows.py:
        # the same bits). What the rows do decide must come out the same: whether the
        # particles' and the clumps' loops run serial, and whether there are clumps and
        # part faces at all. So a test or a session that builds models of several counts
        # compiles for the largest it made first, not for each.
        key = _shape_key(*args, **kwargs)

        def fits(free):
            return _fits(free, key)

        if runtime.take_restart_unless_reused() and not pool.has(cls, key, fits):
            # (a case worker's case that its kept Taichi cannot serve: as a process of its
            # own would, from fields whose ids count from zero, which Taichi's cache on disk
            # keys its kernels by; vibrobowl.worker)
            runtime.restart()
        return pool.take(cls, key, fits=fits)

    @classmethod
    def build(
        cls,
        radius,
        density,
        material,
        tables: PairTables,
        planes=(),
        gravity=GRAVITY,
        domain=((-1, -1, -1), (1, 1, 1)),
        skin: float | None = None,
        slots: int = 16,
        wall_slots: int = 8,
        fp=ti.f32,
        mesh=None,
        mesh_material: str | None = None,
        clumps=(),
        max_overlap: float = 0.2,
        parts=None,
        spare: bool | tuple[int, int] = False,
    ) -> "Model":
        """A model of spheres and rigid clumps of spheres.

        ``radius`` (m), ``density`` (kg/m³) and ``material`` (names in ``tables``) per
        free grain; ``clumps`` a sequence of :class:`ClumpSpec` (their members follow the
        grains); ``domain`` = (lo, hi) box of the broad-phase grid, m (particles outside
        still interact, in the edge cells); ``skin`` (m, default SKIN·r_min); ``max_overlap``:
        a contact overlapping more than this fraction of its smaller radius stops the run;
        ``parts``: what the clumps are, when they are a run's parts (kept as ``model.parts``,
        a :class:`vibrobowl.dem.setup.Parts`); ``spare``: fields with room for more particles,
        clumps and part faces than the model has (:func:`vibrobowl.budget.spare_rows`), so
        that models of other counts in the same rows share their kernels (``spare`` =
        (particles, clumps): room for at least that many too — a sweep's cases of one
        shape, sized as its largest: vibrobowl.sweep); else exactly as many — or, handed
        out again by the pool, a model's with more (:meth:`__new__`): the rows in use are
        ``n``, ``n_clumps`` and ``n_part_faces``.
        """
        radius = np.asarray(radius, dtype=float).ravel()
        n_grains = radius.size
        density = np.broadcast_to(np.asarray(density, dtype=float), (n_grains,))
        names = [material] * n_grains if isinstance(material, str) else list(material)
        grain_mass = density * 4.0 / 3.0 * math.pi * radius**3
        owner = np.full(n_grains, -1, dtype=np.int32)
        offsets = [np.zeros((n_grains, 3))]
        mass, inertia = [grain_mass], [0.4 * grain_mass * radius**2]
        radii, first = [radius], []
        for c, clump in enumerate(clumps):
            k = len(clump.radii)
            first.append(n_grains + sum(len(r) for r in radii[1:]))
            radii.append(np.asarray(clump.radii, dtype=float))
            offsets.append(np.asarray(clump.offsets, dtype=float))
            owner = np.concatenate([owner, np.full(k, c, dtype=np.int32)])
            mass.append(np.full(k, clump.mass))
            inertia.append(np.full(k, float(np.mean(clump.inertia))))  # (not used: the clump's)
            names += [clump.material] * k
        radius = np.concatenate(radii)
        n = radius.size
        mat = np.array([tables.index(k) for k in names], dtype=np.int32)
        skin = SKIN * float(radius.min()) if skin is None else float(skin)
        lo, hi = np.asarray(domain[0], float), np.asarray(domain[1], float)
        # the grid bins the free grains only (clump members, larger and few, find their
        # partners through their clumps: kernels/broadphase.py)
        r_grid = float(radius[:n_grains].max()) if n_grains else float(radius.max())
        cell = grid_cell(r_grid, skin)
        dims = np.maximum(np.ceil((hi - lo) / cell).astype(int), 1)
        wall = None
        if mesh is not None:
            wall = MeshWall.build(
                mesh,
                reach=r_grid,
                material_index=tables.index(mesh_material),
                resolution=0.25 * float(radius.min()),
                member_reach=float(radius[n_grains:].max()) if clumps else None,
            )
        surfaces, kind = [], []  # distinct surfaces (templates, shared by their clumps)
        for clump in clumps:
            if clump.surface is None:
                kind.append(-1)
                continue
            known = [k for k, u in enumerate(surfaces) if u is clump.surface]
            if not known:
                surfaces.append(clump.surface)
            kind.append(known[0] if known else len(surfaces) - 1)
        model = cls(
            n,
            material_rows_for(len(tables.names)),
            len(planes),
            slots,
            wall_slots,
            tuple(dims),
            fp,
            wall,
            n_clumps=len(clumps),
            surfaces=tuple(surfaces),
            n_grains=n_grains,
            clump_kinds=tuple(kind),
            rows=_spare_rows(n, len(clumps), surfaces, spare) if spare else (None, None, None),
        )
        # (the arrays for the fields, loaded by one kernel: pool.load)
        fill = _fill_surfaces(model, surfaces, np.asarray(kind, dtype=np.int32)) if clumps else []
        fill += [(model.count, np.array(n)), (model.grains, np.array(n_grains))]
        fill.append((model.clumps, np.array(len(clumps))))
        # the sizes in use, which the kernels read at run time (the fields may be longer)
        fill += [
            (model.grid_n, np.array(model.grid_dims)),
            (model.cells, np.array(model.n_cells)),
            (model.mesh_n, np.array(model.mesh_dims)),
            (model.member_n, np.array(model.member_mesh_dims)),
            (model.member_base, np.array(model.member_mesh_base)),
            (model.foot_n, np.array(model.foot_dims)),
        ]
        if wall is not None:
            faces = model.mesh_face_rows
            fill.append((model.face_vertex, _padded(wall.triangles, faces)))
            fill.append((model.face_normal, _padded(wall.normals, faces)))
            centre = wall.triangles.mean(axis=1)
            fill.append((model.face_centre, _padded(centre, faces)))
            bound = np.linalg.norm(wall.triangles - centre[:, None], axis=2).max(axis=1)
            fill.append((model.face_bound, _padded(bound * (1 + 1e-9), faces)))
            fill.append((model.face_flags, _padded(wall.flags, faces)))
            floor = _floor_raster(wall.footprint.mask, wall.footprint.floor)
            foot = np.full(model.foot_floor.shape, FOOT_NONE, dtype=np.float32)
            foot[: floor.shape[0], : floor.shape[1]] = floor
            fill.append((model.foot_floor, foot))
            fill += [
                (model.foot_lo, wall.footprint.lo),
                (model.foot_cell, wall.footprint.cell),
                (model.mesh_top, wall.footprint.top),
                (model.mesh_lo, wall.lo),
                (model.mesh_cell, wall.cell),
                (model.mesh_material, np.array(wall.material_index)),
            ]
            start, ids = wall.cell_start, wall.cell_ids
            if wall.member_grid is not None:
                lo_b, cell_b, _, start_b, ids_b = wall.member_grid
                fill += [(model.member_mesh_lo, lo_b), (model.member_mesh_cell, cell_b)]
                start = np.concatenate([start, start_b + len(ids)]).astype(np.int32)
                ids = np.concatenate([ids, ids_b]).astype(np.int32)
            starts = model.face_cell_start.shape[0]
            fill.append((model.face_cell_start, _padded(start, starts, start[-1])))
            inside = [
                _interior_cells(
                    wall.lo, wall.cell, wall.dims, wall.cell_start, wall.footprint, floor
                ),
                [False],
            ]
            if wall.member_grid is not None:
                inside += [
                    _interior_cells(
                        lo_b, cell_b, wall.member_grid[2], start_b, wall.footprint, floor
                    ),
                    [False],
                ]
            fill.append((model.mesh_inside, _padded(np.concatenate(inside), starts)))
            none = np.float32(FOOT_NONE)
            floors = [
                _cell_floors(wall.lo, wall.cell, wall.dims, wall.footprint, floor),
                [none],
            ]
            if wall.member_grid is not None:  # (members: the raster's read, as before)
                floors.append(np.full(len(start_b), none, dtype=np.float32))
            floors = np.concatenate(floors).astype(np.float32)
            fill.append((model.cell_floor, _padded(floors, starts, FOOT_NONE)))
            if len(ids):
                fill.append((model.face_cell_ids, _padded(ids, model.face_cell_ids.shape[0])))
        mass, inertia = np.concatenate(mass), np.concatenate(inertia)
        fill.append((model.owner, model.padded(owner)))
        fill.append((model.member_offset, model.padded(np.concatenate(offsets))))
        if clumps:
            counts = np.array([len(p.radii) for p in clumps], dtype=np.int32)
            model.clump_mass_np = np.array([p.mass for p in clumps], dtype=float)
            model.clump_members_np = np.column_stack([first, counts])
            extent = [np.max(np.linalg.norm(p.offsets, axis=1) + p.radii) for p in clumps]
            per_clump = [
                (model.clump_first, np.array(first)),
                (model.clump_count, counts),
                (model.clump_inv_mass, 1.0 / model.clump_mass_np),
                (model.clump_inertia, np.array([p.inertia for p in clumps])),
                (model.clump_extent, np.array(extent)),
            ]
            fill += [(f, model.padded(a, model.clump_rows)) for f, a in per_clump]
        grain_reach = (float(radius[:n_grains].max()) if n_grains else 0.0) + skin
        fill += [
            (model.grain_reach, grain_reach),
            (model.radius, model.padded(radius)),
            (model.mass, model.padded(mass)),
            (model.inv_mass, model.padded(1.0 / mass)),
            (model.inv_inertia, model.padded(1.0 / inertia)),
            (model.material, model.padded(mat)),
        ]
        rows = model.e_star.shape[0]
        for name in ("e_star", "g_star", "friction", "rolling_friction"):
            fill.append((getattr(model, name), _square(getattr(tables, name), rows)))
        damping = damping_factors(tables.beta, tables.e_star, tables.g_star)
        fill += [(f, _square(d, rows)) for f, d in zip((model.damp_n, model.damp_t), damping)]
        fill.append((model.rolling_model, _square(tables.rolling_model, rows)))
        if planes:
            normals = [np.asarray(p.normal, float) for p in planes]
            fill += [
                (model.plane_point, np.array([p.point for p in planes], dtype=float)),
                (model.plane_normal, np.array([n / np.linalg.norm(n) for n in normals])),
                (model.plane_material, np.array([tables.index(p.material) for p in planes])),
            ]
        fill += [
            (model.gravity, gravity),
            (model.domain_lo, lo),
            (model.cell_size, cell),
            (model.skin, skin),
            (model.max_overlap, max_overlap),
        ]
        # (each array cast to its field's type, as from_numpy casts; the numbers too, one
        # kernel for all: a field's first write from Python compiles an accessor of its own)
        pool.load(fill)
        model.mass_np = mass
        model.parts = parts
        model._frozen = True
        pool.seal(model, run_time=_RUN_TIME)
        return model

    @property
    def wall_elements(self) -> int:
        """The wall elements in use (the kernels' numbering: the planes, then the mesh's
        faces; a field of the elements may be longer, by the mesh's spare face rows)."""
        return self.n_planes + self.n_faces

    def padded(self, a, rows: int | None = None) -> np.ndarray:
        """Per-particle values ``a`` (first axis: the n particles) as long as the fields'
        ``rows`` (or per-clump values as long as ``clump_rows``, say: ``rows``), the rows
        not in use zero."""
        return _padded(a, self.rows if rows is None else rows)


# a model's plain sizes that no kernel reads (the host's; the kernels read them from fields,
# or loop over the counts in use): a model handed out again may differ in them (pool.seal)
_RUN_TIME = (
    "n",
    "n_grains",
    "n_clumps",
    "n_part_faces",
    "grid_dims",
    "n_cells",
    "n_faces",
    "mesh_dims",
    "member_mesh_dims",
    "member_mesh_base",
    "foot_dims",
    "n_surfaces",
)


def _square(a, rows: int) -> np.ndarray:
    """A material-pair table ``a`` (M, M) as the model's (rows, rows), zero past M."""
    a = np.asarray(a)
    out = np.zeros((rows, rows), dtype=a.dtype)
    out[: a.shape[0], : a.shape[1]] = a
    return out


def _padded(a, length: int, value=0) -> np.ndarray:
    """Array ``a`` lengthened along its first axis to ``length`` with ``value`` (``a`` as it
    is where that is its length)."""
    a = np.asarray(a)
    if len(a) == length:
        return a
    pad = np.full((length - len(a),) + a.shape[1:], value, dtype=a.dtype)
    return np.concatenate([a, pad])


def _shape_key(
    n,
    material_rows,
    n_planes,
    slots,
    wall_slots,
    grid_dims,
    fp,
    mesh=None,
    n_clumps=0,
    surfaces=(),
    n_grains=None,
    clump_kinds=(),
    rows=(None, None, None),
) -> tuple:
    """What :class:`Model`'s fields' shapes and compile-time numbers follow from: a model
    built with the same is reused whole (vibrobowl.dem.pool). (rows, lengths, the rest):
    the rows of the particles, clumps and part faces; the grids' and meshes' field
    lengths, each its need rounded up (:func:`_lengths`), and what is compiled in — not
    the counts and sizes in use, which the kernels read at run time."""
    grid_b = None if mesh is None else mesh.member_grid
    compiled = (
        material_rows,
        n_planes,
        slots,
        wall_slots,
        fp,
        mesh is not None,  # (has_mesh: a mesh model's lengths fit a bare one's)
        grid_b is not None,
        bool(surfaces),
    )
    rounded = _rounded(_lengths(grid_dims, mesh, surfaces))
    return (_rows(n, n_clumps, surfaces, clump_kinds, rows)[1], rounded, compiled)


def _rounded(lengths: tuple) -> tuple:
    """The lengths a new model's grid and mesh fields get: each need rounded up as the
    particles' rows are (budget.rows_for, less than 1.5 times it), so that bowls and grids of
    nearby sizes share their kernels, in one process and in Taichi's cache on disk."""
    return tuple(rows_for(k) for k in lengths)


def _lengths(grid_dims, mesh, surfaces) -> tuple:
    """The least lengths of a model's grid and mesh fields: the broad-phase grid's cells;
    the mesh's faces, its cells' start entries (its grid's, then the members' grid's) and
    their face ids, its footprint raster's cells along x and y; the parts' surfaces'
    triangles, surfaces, lookup cells and face ids (each at least 1)."""
    cells = int(np.prod([int(g) for g in grid_dims]))
    faces, starts, entries, foot = 1, 2, 1, (1, 1)
    if mesh is not None:
        grid_b = mesh.member_grid
        faces = len(mesh.faces)
        starts = int(np.prod(mesh.dims)) + 1 + (0 if grid_b is None else len(grid_b[3]))
        entries = len(mesh.cell_ids) + (0 if grid_b is None else len(grid_b[4]))
        foot = tuple(int(d) for d in mesh.footprint.mask.shape)
    return tuple(
        max(int(k), 1)
        for k in (
            cells,
            faces,
            starts,
            entries,
            *foot,
            sum(len(u.triangles) for u in surfaces),
            len(surfaces),
            sum(len(u.start) for u in surfaces),
            sum(len(u.ids) for u in surfaces),
        )
    )


def _loops(rows: tuple) -> tuple[bool, bool, bool, bool]:
    """What a model's rows (particles, clumps, part faces) decide of its kernels: the
    particles' loops serial (on two threads or more), the clumps' loops serial, clumps at
    all, part faces at all."""
    n, clumps, faces = rows
    return n < SERIAL_BELOW, clumps < SERIAL_CLUMPS_BELOW, clumps > 0, faces > 0


def _fits(free: tuple, wanted: tuple) -> bool:
    """Whether a model of shape key ``free`` serves one that asks for ``wanted``
    (:meth:`Model.__new__`): the same compiled-in values, at least as many rows and as
    long grid and mesh fields, and rows that decide the same loops."""
    return (
        free[2] == wanted[2]
        and all(have >= asked for have, asked in zip(free[0] + free[1], wanted[0] + wanted[1]))
        and _loops(free[0]) == _loops(wanted[0])
    )


def _rows(n, n_clumps, surfaces, clump_kinds, rows) -> tuple[tuple, tuple]:
    """The particles, clumps and part faces in use, and the rows of each: ``rows`` where
    given, else as many as in use (the faces of the clumps' maps: ``clump_kinds``, each
    clump's surface index, −1 none)."""
    faces = sum(len(surfaces[k].triangles) for k in clump_kinds if k >= 0)
    used = (int(n), int(n_clumps), faces)
    return used, tuple(u if r is None else int(r) for u, r in zip(used, rows))


def _spare_rows(n: int, n_clumps: int, surfaces, at_least=True) -> tuple:
    """The rows of a model with spare room (``Model.build``'s ``spare``):
    :func:`vibrobowl.budget.spare_rows` of its particles, clumps and largest surface, or
    of ``at_least`` = (particles, clumps) where that is more."""
    if at_least is not True:
        n, n_clumps = max(n, int(at_least[0])), max(n_clumps, int(at_least[1]))
    largest = max((len(u.triangles) for u in surfaces), default=0)
    return spare_rows(n, n_clumps, largest)


def _fill_surfaces(model: Model, surfaces: list, kind: np.ndarray) -> list:
    """The (field, array) pairs, for :func:`pool.load`, of the parts' face lookups
    (``surfaces``, :class:`FaceLookup`) and of each clump's template (``kind``, −1: none)
    and first face entry; sets ``model.clump_faces_np``."""
    face_base = np.cumsum([0] + [len(u.triangles) for u in surfaces]).astype(np.int32)
    cell_base = np.cumsum([0] + [len(u.start) for u in surfaces]).astype(np.int32)
    id_base = np.cumsum([0] + [len(u.ids) for u in surfaces])
    fill = []  # (field, array) pairs for pool.load
    if surfaces:
        put = [
            (model.surf_vertex, np.concatenate([u.triangles for u in surfaces])),
            (model.surf_lo, np.array([u.lo for u in surfaces])),
            (model.surf_h, np.array([u.cell for u in surfaces])),
            (model.surf_dims, np.array([u.dims for u in surfaces])),
            (model.surf_cell_base, cell_base[:-1]),
            (model.surf_face_base, face_base[:-1]),
            # each surface's CSR starts shifted to its ids' place, its ids to its faces'
            (
                model.surf_start,
                np.concatenate([u.start + id_base[k] for k, u in enumerate(surfaces)]),
            ),
            (
                model.surf_ids,
                np.concatenate([u.ids + face_base[k] for k, u in enumerate(surfaces)]),
            ),
        ]  # (each as long as its field: the fields' lengths may be another model's)
        fill += [(f, _padded(a, f.shape[0], a[-1])) for f, a in put]
    counts = np.array([0 if k < 0 else len(surfaces[k].triangles) for k in kind], dtype=np.int64)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fill.append((model.clump_template, model.padded(kind, model.clump_rows)))
    fill.append((model.clump_face_base, model.padded(first, model.clump_rows)))
    model.clump_faces_np = np.column_stack([first, counts])  # (their sum: n_part_faces)
    return fill
