"""Finger parts: their shapes, mass properties, and the sphere clumps the DEM moves.

Shapes (m): the built-in phalanges of an adult prosthetic finger are solids of revolution
about their long axis — a shaft (a capsule of ``diameter_mm``, tapered to
``tip_diameter_mm`` for the distal phalanx) with spherical joint heads of
``joint_diameter_mm`` at the ends that articulate (both ends of the proximal and middle
phalanx, the proximal end of the distal one). Or any closed STL/OBJ/PLY (``parts[].mesh``).

Mass properties come from the closed mesh itself (divergence theorem over the tetrahedra
each face spans with the origin), never from the overlapping sphere union. A part's body
frame has its origin at the centre of mass and its axes along the principal axes of
inertia (ascending moments), so the DEM integrates Euler's equations with a diagonal
inertia.

The sphere fill (:func:`sphere_fill`) is greedy: candidate spheres are centred on an
interior grid with the largest radius that stays inside (the distance to the surface);
while some surface point is farther than the allowed deviation from the union, the
largest candidate that reaches that point (within the deviation) joins the clump. The
deviation reported is the larger of how far the surface lies outside the union and how
far a sphere pokes out of the surface (mm); the volume ratio is that of the union to the
part, on the interior grid.

The DEM books each contact of a member sphere at its contact point onto the nearest face of
the part's mesh (``vibrobowl.kernels.maps``). :func:`face_lookup` makes that cheap: a grid
over the part in its body frame lists, per cell, every face that can be nearest to some
point of the cell, so the kernel finds the exact nearest face among a handful.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from ..config import PartGroup
from ..errors import ConfigError
from .meshfile import read_mesh

# Built-in phalanx dimensions, mm: length, shaft diameter, joint-head diameter, tip diameter.
# A prosthetic finger's parts are thicker than the bones (printed PA12 walls around pins and
# tendon channels); lengths follow an adult index finger (proximal ~45, middle ~28,
# distal ~22 mm).
PHALANX_DEFAULTS = {
    "proximal_phalanx": dict(
        length_mm=45.0, diameter_mm=14.0, joint_diameter_mm=17.0, tip_diameter_mm=None
    ),
    "middle_phalanx": dict(
        length_mm=28.0, diameter_mm=13.0, joint_diameter_mm=15.0, tip_diameter_mm=None
    ),
    "distal_phalanx": dict(
        length_mm=22.0, diameter_mm=12.0, joint_diameter_mm=14.0, tip_diameter_mm=8.0
    ),
}
# A part outside 2 mm – 0.5 m across is almost certainly in the wrong units.
_PLAUSIBLE_SPAN_M = (0.002, 0.5)
_PROFILE_POINTS = 64  # along the axis
_SECTIONS = 32  # around it
_GRID_POINTS = 20000  # interior candidates of a sphere fill, about
_SURFACE_SPACING = 0.5  # surface samples' spacing, in deviations


# --------------------------------------------------------------------------------------
# shapes
# --------------------------------------------------------------------------------------
def phalanx_mesh(
    shape: str,
    length_mm: float | None = None,
    diameter_mm: float | None = None,
    joint_diameter_mm: float | None = None,
    tip_diameter_mm: float | None = None,
    key: str = "parts",
) -> trimesh.Trimesh:
    """The built-in ``shape`` (a key of :data:`PHALANX_DEFAULTS`; None = its default),
    along +z from z = 0, in m; ``key`` names the config group in messages."""
    dims = dict(PHALANX_DEFAULTS[shape])
    given = dict(
        length_mm=length_mm,
        diameter_mm=diameter_mm,
        joint_diameter_mm=joint_diameter_mm,
        tip_diameter_mm=tip_diameter_mm,
    )
    dims.update({k: v for k, v in given.items() if v is not None})
    length, rs = dims["length_mm"] * 1e-3, 0.5e-3 * dims["diameter_mm"]
    rj = 0.5e-3 * dims["joint_diameter_mm"]
    distal = shape == "distal_phalanx"
    rt = 0.5e-3 * (dims["tip_diameter_mm"] or dims["diameter_mm"])
    if 2 * max(rj, rs, rt) > length:
        # (the widest of the diameters a shape of this kind has is the one to lower)
        widest = max(
            ("joint_diameter_mm", rj),
            ("diameter_mm", rs),
            ("tip_diameter_mm", rt if distal and dims["tip_diameter_mm"] else 0.0),
            key=lambda kv: kv[1],
        )[0]
        raise ConfigError(
            f"{key}.length_mm = {dims['length_mm']:g}: a {shape} that short "
            f"cannot have heads of {2e3 * max(rj, rs, rt):g} mm diameter; lower "
            f"{key}.{widest} = {dims[widest]:g} or raise {key}.length_mm"
        )
    z = np.linspace(0.0, length, _PROFILE_POINTS)

    def ball(centre, radius):
        return np.sqrt(np.clip(radius**2 - (z - centre) ** 2, 0.0, None))

    # the shaft: a capsule whose radius runs from rs (proximal) to rt (distal)
    r_end = rt if distal else rs
    lo, hi = rs, length - r_end
    t = np.clip((z - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    radius = np.where((z >= lo) & (z <= hi), rs + (r_end - rs) * t, 0.0)
    radius = np.maximum(radius, np.maximum(ball(lo, rs), ball(hi, r_end)))
    radius = np.maximum(radius, ball(rj, rj))  # proximal joint head
    if not distal:
        radius = np.maximum(radius, ball(length - rj, rj))
    radius[0] = radius[-1] = 0.0
    mesh = trimesh.creation.revolve(np.column_stack([radius, z]), sections=_SECTIONS)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    mesh.fix_normals()
    return mesh


def part_mesh(group: PartGroup, base: Path | None = None, key: str = "parts") -> trimesh.Trimesh:
    """The closed mesh of a part group (m): its built-in shape or its file, checked."""
    if group.shape is not None:
        mesh = phalanx_mesh(
            group.shape,
            group.length_mm,
            group.diameter_mm,
            group.joint_diameter_mm,
            group.tip_diameter_mm,
            key,
        )
        return check_closed(mesh, f"{key}.shape = {group.shape}")
    mesh = read_mesh(group.mesh, f"{key}.mesh", base, group.mesh_units, _PLAUSIBLE_SPAN_M)
    return check_closed(mesh, f"{key}.mesh = '{group.mesh}'")


def _shell_points(shell: trimesh.Trimesh) -> np.ndarray:
    """Points of a closed, outward-facing shell to test against another: vertices and points
    spread over its faces (two crossed beams have no vertex inside each other), each a hair
    inside it (a point on a face that two touching shells share is on neither side)."""
    rng = np.random.default_rng(11)
    vertices = np.asarray(shell.vertices)
    pick = rng.choice(len(vertices), min(len(vertices), _SHELL_SAMPLES), replace=False)
    spread, faces = trimesh.sample.sample_surface(shell, _SHELL_SAMPLES, seed=11)
    hair = 1e-6 * float(np.linalg.norm(shell.extents))
    return np.concatenate(
        [
            vertices[pick] - hair * np.asarray(shell.vertex_normals)[pick],
            spread - hair * np.asarray(shell.face_normals)[faces],
        ]
    )


def check_closed(mesh: trimesh.Trimesh, what: str) -> trimesh.Trimesh:
    """``mesh`` if it is closed with an interior (outward normals made so), else a
    ConfigError naming ``what``."""
    if not mesh.is_watertight:
        raise ConfigError(
            f"{what}: the mesh is not closed (it has holes or open edges); a "
            f"part needs a closed surface to have an inside and a mass"
        )
    mesh = _oriented(mesh.copy(), what)
    if not mesh.is_winding_consistent or mesh.volume <= 1e-15:
        raise ConfigError(
            f"{what}: the mesh encloses no volume (inconsistent faces or a flat surface)"
        )
    return mesh


# the most separate shells a part's mesh may have (each pair is compared below), and the
# points spread over a shell's faces for the comparison
MAX_SHELLS = 32
_SHELL_SAMPLES = 512


def _oriented(mesh: trimesh.Trimesh, what: str) -> trimesh.Trimesh:
    """``mesh`` with each of its shells facing out of the solid: a shell inside an odd
    number of others bounds a cavity and faces in. (Trimesh's fix_normals turns every shell
    outward, which fills a cavity and counts its volume twice over.) Shells that cross one
    another are refused: the solid they mean is their union, which a mesh of overlapping
    shells does not describe (its volume counts the overlap twice, and the inside test a
    sphere fill uses leaves the overlap out)."""
    if mesh.body_count <= 1:
        mesh.fix_normals(multibody=False)
        return mesh
    shells = mesh.split(only_watertight=False)
    if len(shells) > MAX_SHELLS:
        raise ConfigError(
            f"{what}: the mesh has {len(shells)} separate shells, more than {MAX_SHELLS}; a "
            "part is one solid: join its pieces into one closed surface first"
        )
    for shell in shells:
        shell.fix_normals(multibody=False)
    depth = [0] * len(shells)
    for i, shell in enumerate(shells):
        points = _shell_points(shell)
        for j, other in enumerate(shells):
            lo, hi = other.bounds
            if i == j or not np.any(np.all((points >= lo) & (points <= hi), axis=1)):
                continue  # (none of its points within the other's bounds: outside it)
            w = winding_numbers(points, np.asarray(other.triangles))
            inside, outside = w > 0.75, w < 0.25  # (between: on the other's surface)
            if inside.any() and outside.any():
                raise ConfigError(
                    f"{what}: two of the mesh's {len(shells)} shells cross each other (of "
                    f"{len(points)} points on shell {i + 1}, {int(inside.sum())} lie inside "
                    f"shell {j + 1} and {int(outside.sum())} outside); a part is one solid: "
                    "join the shells into one closed surface (a boolean union) first"
                )
            depth[i] += int(inside.any())
    for shell, d in zip(shells, depth):
        if d % 2:
            shell.invert()  # (a cavity's wall: facing into it, out of the solid)
    return trimesh.util.concatenate(shells)


# --------------------------------------------------------------------------------------
# mass properties
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MassProperties:
    mass: float  # kg
    center: np.ndarray  # (3,) m, centre of mass in the mesh's frame
    inertia: np.ndarray  # (3, 3) kg·m², about the centre of mass, mesh axes
    volume: float  # m³


def mass_properties(mesh: trimesh.Trimesh, density: float) -> MassProperties:
    """Of the solid a closed, outward-oriented mesh bounds, at ``density`` (kg/m³).

    Each face (a, b, c) spans a tetrahedron with the origin of signed volume
    det[a b c]/6; its first moment is vol·(a+b+c)/4 and its second moment
    ∫ x xᵀ dV = vol/20·(a aᵀ + b bᵀ + c cᵀ + s sᵀ), s = a + b + c (the moments of a
    simplex; e.g. Tonon, J. Math. Stat. 1 (2005) 8–11). Summed, the outside parts cancel.
    """
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    shift = tri.reshape(-1, 3).mean(axis=0)  # a centred origin keeps the sums well scaled
    a, b, c = (tri - shift).transpose(1, 0, 2)
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    volume = float(vol.sum())
    s = a + b + c
    first = (vol[:, None] * s).sum(axis=0) / 4.0
    outer = sum(np.einsum("i,ij,ik->jk", vol, p, p) for p in (a, b, c, s)) / 20.0
    com = first / volume
    second = outer - volume * np.outer(com, com)  # about the centre of mass
    inertia = density * (np.trace(second) * np.eye(3) - second)
    return MassProperties(density * volume, com + shift, inertia, volume)


# --------------------------------------------------------------------------------------
# sphere fill and face map
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SphereFillResult:
    centers: np.ndarray  # (k, 3) m
    radii: np.ndarray  # (k,) m
    deviation: float  # m, worst of surface outside the union and sphere outside the surface
    volume_ratio: float  # union / part


def winding_numbers(points: np.ndarray, triangles: np.ndarray, chunk: int = 128) -> np.ndarray:
    """Generalised winding number of each point with respect to a closed surface: 1 inside,
    0 outside (the solid angles of the faces, Van Oosterom & Strackee 1983)."""
    out = np.empty(len(points))
    for lo in range(0, len(points), chunk):
        p = points[lo : lo + chunk, None, :]
        a, b, c = (triangles[None, :, k, :] - p for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("pfi,pfi->pf", a, b) * lc
            + np.einsum("pfi,pfi->pf", a, c) * lb
            + np.einsum("pfi,pfi->pf", b, c) * la
        )
        out[lo : lo + chunk] = np.arctan2(num, den).sum(axis=1) / (2.0 * np.pi)
    return out


def _inside_grid(tri: np.ndarray, xs, ys, zs, chunk: int = 64) -> np.ndarray:
    """The points of the grid xs × ys × zs inside the closed surface ``tri`` (F, 3, 3): along
    each vertical column, a point is inside when an odd number of faces cross the column
    above it. A column that crosses an odd number in all (through an edge) falls back to
    winding numbers."""
    cols = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = np.abs(det) > 1e-30  # faces seen edge-on from above cross no column
    a, b, c, det = a[ok], b[ok], c[ok], det[ok]
    out = []
    for lo in range(0, len(cols), chunk):
        p = cols[lo : lo + chunk, None, :]
        u = (
            (b[:, 0] - p[..., 0]) * (c[:, 1] - p[..., 1])
            - (c[:, 0] - p[..., 0]) * (b[:, 1] - p[..., 1])
        ) / det
        v = (
            (c[:, 0] - p[..., 0]) * (a[:, 1] - p[..., 1])
            - (a[:, 0] - p[..., 0]) * (c[:, 1] - p[..., 1])
        ) / det
        wgt = 1.0 - u - v
        hit = (u >= 0) & (v >= 0) & (wgt >= 0)
        zhit = u * a[:, 2] + v * b[:, 2] + wgt * c[:, 2]
        for k in range(hit.shape[0]):
            z_cross = np.sort(zhit[k][hit[k]])
            x, y = cols[lo + k]
            pts = np.column_stack([np.full(len(zs), x), np.full(len(zs), y), zs])
            if len(z_cross) % 2:
                pts = pts[winding_numbers(pts, tri) > 0.5]
            else:
                above = len(z_cross) - np.searchsorted(z_cross, zs)
                pts = pts[above % 2 == 1]
            out.append(pts)
    return np.concatenate(out) if out else np.zeros((0, 3))


def _surface_samples(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Points covering the surface about ``spacing`` apart (vertices included)."""
    count = int(min(max(mesh.area / spacing**2, 2000), 200000))
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=7)
    return np.concatenate([np.asarray(mesh.vertices), points])


def sphere_fill(mesh: trimesh.Trimesh, max_spheres: int, max_deviation: float) -> SphereFillResult:
    """A clump of at most ``max_spheres`` spheres inside the closed ``mesh`` (m), stopping
    early once the surface lies within ``max_deviation`` (m) of their union."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    lo, hi = mesh.bounds
    h = float(np.prod(hi - lo) / _GRID_POINTS) ** (1.0 / 3.0)
    # an irrational offset keeps the grid's columns off the mesh's edges and vertices
    axes = [np.arange(lo[d] + 0.5 * h + 0.0123 * math.sqrt(2.0) * h, hi[d], h) for d in range(3)]
    inside = _inside_grid(tri, *axes)
    if len(inside) == 0:
        raise ConfigError(
            f"the part is too thin to fill with spheres: none of the {len(axes[0])} × "
            f"{len(axes[1])} × {len(axes[2])} points of the fill's grid over its bounds "
            f"(spacing {h * 1e3:.3g} mm) lies inside it"
        )
    surface = _surface_samples(mesh, _SURFACE_SPACING * max_deviation)
    # the distance to the nearest sample overestimates the distance to the surface by up to
    # about the samples' spacing; the chosen spheres are trimmed to the exact one below
    cand_r, _ = cKDTree(surface).query(inside)
    gap = np.full(len(surface), np.inf)  # per surface point: min over members |p − c| − r
    chosen: list[int] = []
    while len(chosen) < max_spheres:
        worst = int(np.argmax(gap))
        if gap[worst] <= max_deviation:
            break
        reach = np.linalg.norm(inside - surface[worst], axis=1) - cand_r
        ok = np.flatnonzero(reach <= max_deviation)
        pick = int(ok[np.argmax(cand_r[ok])]) if len(ok) else int(np.argmin(reach))
        if pick in chosen:  # the grid cannot do better at that point
            break
        chosen.append(pick)
        gap = np.minimum(gap, np.linalg.norm(surface - inside[pick], axis=1) - cand_r[pick])
    centers = inside[chosen]
    radii = np.minimum(cand_r[chosen], _distance_to_surface(mesh, centers))
    gap = np.full(len(surface), np.inf)  # again, with the trimmed radii
    for c, r in zip(centers, radii):
        gap = np.minimum(gap, np.linalg.norm(surface - c, axis=1) - r)
    covered = np.zeros(len(inside), dtype=bool)
    for c, r in zip(centers, radii):
        covered |= np.linalg.norm(inside - c, axis=1) < r
    return SphereFillResult(centers, radii, max(float(np.max(gap)), 0.0), float(covered.mean()))


def _distance_to_surface(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Unsigned distance of each point to the mesh's surface (exact closest points)."""
    from trimesh.triangles import closest_point as tri_closest

    tri = np.asarray(mesh.triangles)
    out = np.empty(len(points))
    for i, p in enumerate(points):
        q = tri_closest(tri, np.repeat(p[None], len(tri), axis=0))
        out[i] = np.linalg.norm(q - p, axis=1).min()
    return out


# Lookup cells: a quarter of the median edge of the mesh, but never more than _LOOKUP_CELLS
# cells a part. A cell within the shell about the surface lists the _LOOKUP_FACES faces
# nearest its centre, the kernel the nearest of them to the contact point: on the built-in
# phalanges (0.25 edge, 6 faces) that is the exact nearest face for 99.99 % of points
# within the fill's deviation of the surface, against 73 % for the single face nearest the
# cell's centre (tests/test_part_maps.py). Cells beyond the shell (no contact point lies
# there: a member's surface stays within the fill's deviation of the part's, up to the
# contact's overlap) list the face nearest their centre only.
_LOOKUP_CELLS = 600_000
_LOOKUP_FACES = 6
_LOOKUP_SHELL = 2.0  # the shell's half-thickness, in deviations (plus two cells)


@dataclass(frozen=True)
class FaceLookup:
    """A part mesh's faces (``triangles``, (F, 3, 3), body frame, m) and a grid over it:
    cell (i, j, k) spans ``lo`` + (i, j, k)·``cell`` (m), ``dims`` cells along x, y, z,
    numbered (k·dims[1] + j)·dims[0] + i; cell g's candidate faces are
    ``ids[start[g]:start[g + 1]]`` (never empty; see :func:`face_lookup`)."""

    triangles: np.ndarray
    lo: np.ndarray
    cell: float
    dims: tuple[int, int, int]
    start: np.ndarray
    ids: np.ndarray

    def nearest(self, points: np.ndarray) -> np.ndarray:
        """The nearest face to each body-frame point (n, 3), by the lookup (as the kernel
        finds it; for tests and the host)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        idx = np.clip(np.floor((p - self.lo) / self.cell).astype(int), 0, np.array(self.dims) - 1)
        g = (idx[:, 2] * self.dims[1] + idx[:, 1]) * self.dims[0] + idx[:, 0]
        out = np.empty(len(p), dtype=np.int64)
        for k, (point, cell) in enumerate(zip(p, g)):
            cand = self.ids[self.start[cell] : self.start[cell + 1]]
            q = closest_on_triangles(
                self.triangles[cand], np.repeat(point[None], len(cand), axis=0)
            )
            out[k] = cand[np.argmin(np.linalg.norm(q - point, axis=1))]
        return out


def face_lookup(mesh: trimesh.Trimesh, deviation: float) -> FaceLookup:
    """The :class:`FaceLookup` of ``mesh`` (body frame, m) for a sphere fill of
    ``deviation`` (m): per cell within the shell the ``_LOOKUP_FACES`` faces nearest its
    centre (exact distances, among the faces of the nearest centroids), beyond it the face
    of the nearest centroid."""
    tri = np.asarray(mesh.triangles, dtype=float)
    centroid = tri.mean(axis=1)
    cell = 0.25 * float(np.median(mesh.edges_unique_length))
    shell = _LOOKUP_SHELL * deviation
    lo = tri.reshape(-1, 3).min(axis=0) - shell - 2.0 * cell
    hi = tri.reshape(-1, 3).max(axis=0) + shell + 2.0 * cell
    while np.prod(np.ceil((hi - lo) / cell)) > _LOOKUP_CELLS:
        cell *= 1.1
    dims = tuple(int(d) for d in np.maximum(np.ceil((hi - lo) / cell), 1))
    axes = [lo[a] + (np.arange(dims[a]) + 0.5) * cell for a in range(3)]
    zz, yy, xx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    centres = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])  # cell g's centre
    tree = cKDTree(centroid)
    _, nearest = tree.query(centres)
    # the shell, by the distance to the face of the nearest centroid (an upper bound on the
    # distance to the surface, within a cell of it here)
    gap = np.empty(len(centres))
    for a in range(0, len(centres), 1 << 16):
        rows = slice(a, a + (1 << 16))
        p = centres[rows]
        gap[rows] = np.linalg.norm(closest_on_triangles(tri[nearest[rows]], p) - p, axis=1)
    near = np.flatnonzero(gap <= shell + 3.0 * cell)
    k = min(3 * _LOOKUP_FACES, len(tri))
    counts = np.ones(len(centres), dtype=np.int64)
    best = np.zeros((0, 1), dtype=np.int64)
    if len(near) and len(tri) > 1:
        _, cand = tree.query(centres[near], k)
        cand = cand.reshape(len(near), k)
        dist = np.empty(cand.shape)
        # (blocks of 4 096 cells, 73 728 face tests: the arrays stay in cache, a fifth
        # quicker than blocks eight times larger; the same values)
        for a in range(0, len(near), 1 << 12):
            rows = slice(a, a + (1 << 12))
            c = cand[rows].ravel()
            p = np.repeat(centres[near[rows]], k, axis=0)
            dist[rows] = np.linalg.norm(closest_on_triangles(tri[c], p) - p, axis=1).reshape(-1, k)
        best = np.take_along_axis(cand, np.argsort(dist, axis=1)[:, :_LOOKUP_FACES], axis=1)
        counts[near] = best.shape[1]
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    ids = np.repeat(nearest, counts).astype(np.int32)  # (beyond the shell: one each)
    if len(best):
        slots = start[near][:, None] + np.arange(best.shape[1])[None]
        ids[slots.ravel()] = best.ravel()
    return FaceLookup(tri, lo, float(cell), dims, start, ids)


def closest_on_triangles(tri: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The closest point of each triangle (n, 3, 3) to its point (n, 3)."""
    from trimesh.triangles import closest_point as tri_closest

    return tri_closest(tri, points)


# --------------------------------------------------------------------------------------
# the template the DEM uses
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PartTemplate:
    """A part in its body frame (centre of mass, principal axes), m and kg."""

    name: str
    mesh: trimesh.Trimesh  # body frame
    mass: float  # kg
    inertia: np.ndarray  # (3,) principal moments, kg·m², ascending
    centers: np.ndarray  # (k, 3) member sphere centres, body frame
    radii: np.ndarray  # (k,)
    deviation: float  # m
    volume_ratio: float
    faces: FaceLookup  # where its contacts are booked

    @property
    def extent(self) -> float:
        """Radius of the part's bounding sphere about its centre of mass, m."""
        return float(np.linalg.norm(self.mesh.vertices, axis=1).max())


def template(
    mesh: trimesh.Trimesh,
    density: float,
    max_spheres: int,
    max_deviation: float,
    name: str = "part",
) -> PartTemplate:
    """A closed ``mesh`` (m) at ``density`` (kg/m³) moved to its principal frame and filled
    with spheres (``max_spheres``, ``max_deviation`` in m); from the disk cache
    (:mod:`.template_cache`) when it was built before."""
    from . import template_cache

    tag = template_cache.key(mesh.vertices, mesh.faces, density, max_spheres, max_deviation)
    cached = template_cache.load(tag)
    if cached is not None:
        try:
            return _from_arrays(name, cached)
        except (KeyError, ValueError):
            pass  # (a file of another layout: built again below)
    built = _build(mesh, density, max_spheres, max_deviation, name)
    template_cache.store(tag, _to_arrays(built))
    return built


def _build(mesh, density, max_spheres, max_deviation, name) -> PartTemplate:
    props = mass_properties(mesh, density)
    moments, axes = np.linalg.eigh(props.inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    body = mesh.copy()
    body.vertices = (np.asarray(mesh.vertices) - props.center) @ axes
    fill = sphere_fill(body, max_spheres, max_deviation)
    return PartTemplate(
        name,
        body,
        props.mass,
        moments,
        fill.centers,
        fill.radii,
        fill.deviation,
        fill.volume_ratio,
        face_lookup(body, fill.deviation),
    )


def _to_arrays(t: PartTemplate) -> dict[str, np.ndarray]:
    """A template as plain arrays (the disk cache's file)."""
    lookup = t.faces
    return {
        "vertices": np.asarray(t.mesh.vertices),
        "faces": np.asarray(t.mesh.faces),
        "numbers": np.array([t.mass, t.deviation, t.volume_ratio, lookup.cell]),
        "inertia": np.asarray(t.inertia),
        "centers": np.asarray(t.centers),
        "radii": np.asarray(t.radii),
        "lookup_lo": np.asarray(lookup.lo),
        "lookup_dims": np.asarray(lookup.dims),
        "lookup_start": lookup.start,
        "lookup_ids": lookup.ids,
    }


def _from_arrays(name: str, a: dict[str, np.ndarray]) -> PartTemplate:
    """The template :func:`_to_arrays` stored (its mesh rebuilt as it was, unprocessed)."""
    body = trimesh.Trimesh(a["vertices"], a["faces"], process=False)
    mass, deviation, volume_ratio, cell = (float(x) for x in a["numbers"])
    lookup = FaceLookup(
        np.asarray(body.triangles, dtype=float),
        a["lookup_lo"],
        cell,
        tuple(int(d) for d in a["lookup_dims"]),
        a["lookup_start"],
        a["lookup_ids"],
    )
    return PartTemplate(
        name, body, mass, a["inertia"], a["centers"], a["radii"], deviation, volume_ratio, lookup
    )


def group_template(
    group: PartGroup, density: float, base: Path | None = None, key: str = "parts"
) -> PartTemplate:
    """The template of a config's part group."""
    name = group.shape or Path(group.mesh).stem
    what = f"{key}.shape = {group.shape}" if group.shape else f"{key}.mesh = '{group.mesh}'"
    mesh = part_mesh(group, base, key)
    try:
        return template(
            mesh, density, group.fill.max_spheres, 1e-3 * group.fill.max_deviation_mm, name
        )
    except ConfigError as exc:  # (the fill's own message, without the key that chose it)
        raise ConfigError(f"{what}: {exc}") from None
