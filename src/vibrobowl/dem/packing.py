"""Initial placement of the media in the bowl's channel, before settling.

Grains go on a jittered cubic lattice inside the channel (lower half tube plus the part
between the rims), the lowest lattice sites first, so the bed grows from the bottom of the
channel with no overlaps; gravity and :func:`vibrobowl.dem.engine.Engine.run` settle it.
The loose lattice (packing 0.42) holds about half the channel's fill at 0.6 packing: a
fuller channel's rest goes above the rim, between the rims' lines, and falls in.
Body frame at rest (= lab frame), m.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Bowl, Media
from ..errors import ConfigError

# Lattice pitch in grain diameters: a small gap, so that the jitter never makes an overlap.
_PITCH = 1.08
# Jitter of the lattice sites, in grain radii (each axis, uniform ±): breaks the lattice's
# symmetry so the bed settles into a random packing.
_JITTER = 0.03


def media_radii(media: Media, count: int, rng: np.random.Generator) -> np.ndarray:
    """Radii (m) of ``count`` grains: ``media.radius``, or uniform in [min, max]."""
    if isinstance(media.radius, float):
        return np.full(count, media.radius)
    return rng.uniform(media.radius.min, media.radius.max, count)


def fill_channel(
    bowl: Bowl,
    radius: np.ndarray,
    rng: np.random.Generator,
    exclude: tuple[np.ndarray, np.ndarray] | None = None,
    channel=None,
) -> np.ndarray:
    """Centres (len(radius), 3) of grains with the given radii, inside the channel of the
    parametric bowl ``bowl`` — or ``channel`` (a :class:`vibrobowl.geometry.channel.Channel`,
    the one derived from a ``bowl.mesh``) —, clear of the spheres ``exclude`` = (centres,
    radii) (the parts' members)."""
    if channel is not None:
        return _fill_derived(channel, radius, rng, exclude)
    n = len(radius)
    r_max = float(np.max(radius))
    pitch = 2.0 * _PITCH * r_max
    rt, a, zc, h = bowl.mean_radius, bowl.tube_radius, bowl.center_height, bowl.rim_height
    clear = a - _PITCH * r_max  # room for a centre from the channel's axis circle
    grid = np.arange(-(rt + a), rt + a + pitch, pitch)
    zs = np.arange(zc - clear, zc + h - r_max, pitch)
    x, y, z = np.meshgrid(grid, grid, zs, indexing="ij")
    sites = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    rho = np.hypot(sites[:, 0], sites[:, 1])
    below = sites[:, 2] <= zc
    in_tube = np.hypot(rho - rt, sites[:, 2] - zc) <= clear
    between_rims = np.abs(rho - rt) <= clear
    sites = sites[np.where(below, in_tube, between_rims)]
    sites = _clear_of(sites, exclude, r_max)
    chosen = _lowest(sites, n, rng, pitch)
    if len(sites) < n:
        # a full channel (a fill level above about half, on this loose lattice): the rest
        # goes above the rim, between the rims' lines, up to a tube radius higher, and falls
        # in as the charge settles (the channel holds it once packed: check_capacity)
        zs = np.arange(zs[-1] + pitch, zc + h + a - r_max, pitch)
        x, y, z = np.meshgrid(grid, grid, zs, indexing="ij")
        above = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
        above = _clear_of(
            above[np.abs(np.hypot(above[:, 0], above[:, 1]) - rt) <= clear], exclude, r_max
        )
        if len(sites) + len(above) < n:
            raise ConfigError(
                f"media: {n} grains of radius up to {r_max:g} m do not fit the "
                f"{len(sites) + len(above)} lattice sites of the channel and the room above "
                f"it up to a tube radius over the rim; lower media.count (or "
                f"media.fill_level) or raise bowl.rim_height"
            )
        chosen = np.concatenate([chosen, _lowest(above, n - len(sites), rng, pitch)])
    return _jittered(chosen, rng, r_max, pitch)


def _fill_derived(channel, radius: np.ndarray, rng: np.random.Generator, exclude) -> np.ndarray:
    """:func:`fill_channel` in a channel derived from a mesh: the same lattice, its sites
    kept where the meridian point (ρ, z) lies inside the cross-section below the top with
    the lattice's gap to the wall (as the parametric fill keeps them 1.08 radii from the
    tube and the rims); the rest, if any, above the top over the channel."""
    n = len(radius)
    r_max = float(np.max(radius))
    pitch = 2.0 * _PITCH * r_max
    clear = _PITCH * r_max * (1.0 - 1e-9)  # a centre's distance from the wall at the least
    outer, low, top = channel.outer_radius, channel.floor_height, channel.top
    grid = np.arange(-outer, outer + pitch, pitch)

    def lattice(z_from, z_to):
        x, y, z = np.meshgrid(grid, grid, np.arange(z_from, z_to, pitch), indexing="ij")
        sites = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
        rz = np.stack([np.hypot(sites[:, 0], sites[:, 1]), sites[:, 2]], axis=1)
        return sites, rz

    sites, rz = lattice(low + clear, top - r_max)
    ok = channel.inside(rz)
    ok[ok] = channel.clearance(rz[ok], beyond=clear) >= clear
    sites = _clear_of(sites[ok], exclude, r_max)
    chosen = _lowest(sites, n, rng, pitch)
    if len(sites) < n:
        # a full channel: the rest above the top, over the part of the channel open at the
        # top, up to its half width higher, to fall in as the charge settles
        z0 = (np.max(sites[:, 2]) + pitch) if len(sites) else low + clear
        above, rz = lattice(z0, top + channel.half_width - r_max)
        below = np.stack([rz[:, 0], np.full(len(rz), top - clear)], axis=1)
        ok = channel.inside(below)
        ok[ok] = (channel.clearance(below[ok], beyond=clear) >= clear) & (
            channel.clearance(rz[ok], beyond=clear) >= clear
        )
        above = _clear_of(above[ok], exclude, r_max)
        if len(sites) + len(above) < n:
            raise ConfigError(
                f"media: {n} grains of radius up to {r_max:g} m do not fit the "
                f"{len(sites) + len(above)} lattice sites of {channel.source} and the room "
                f"above it up to its half width ({channel.half_width:.3g} m) over the rim; "
                f"lower media.count (or media.fill_level) or use a larger bowl"
            )
        chosen = np.concatenate([chosen, _lowest(above, n - len(sites), rng, pitch)])
    return _jittered(chosen, rng, r_max, pitch)


def _lowest(sites: np.ndarray, count: int, rng: np.random.Generator, pitch: float):
    """The ``count`` lowest lattice ``sites`` (layers ``pitch`` apart); ties broken at random,
    so that a top layer left part-filled is not one sector of the bowl."""
    order = np.lexsort((rng.random(len(sites)), np.round(sites[:, 2] / pitch)))
    return sites[order[:count]]


def _jittered(chosen: np.ndarray, rng: np.random.Generator, r_max: float, pitch: float):
    """The sites ``chosen`` jittered by up to ``_JITTER`` radii, in Morton order."""
    chosen = chosen + rng.uniform(-_JITTER * r_max, _JITTER * r_max, chosen.shape)
    return chosen[morton_order(chosen, pitch)]


def _clear_of(sites: np.ndarray, exclude, r_max: float) -> np.ndarray:
    """The lattice ``sites`` a grain of radius up to ``r_max`` placed there (with its jitter
    and the gap) keeps clear of the spheres ``exclude`` = (centres, radii), or all."""
    if exclude is None or not len(exclude[1]):
        return sites
    centres, radii = exclude
    gap = (_PITCH + 2 * _JITTER) * r_max  # a grain's reach from its site, plus the gap
    keep = np.ones(len(sites), dtype=bool)
    for c, r in zip(centres, radii):  # (members are few: tens to hundreds)
        keep &= np.linalg.norm(sites - c, axis=1) >= r + gap
    return sites[keep]


def check_clear_of_wall(
    mesh, centres: np.ndarray, radii: np.ndarray, limit: float, grains: int, source: str
):
    """A ConfigError if a sphere placed by the fill (``centres`` (n, 3) in the body frame,
    ``radii`` (n,), m; the first ``grains`` the media, the rest the parts' members) in
    ``source`` (the channel, for the message) overlaps the wall ``mesh`` by more than
    ``limit`` of its radius (``simulation.max_overlap``): the
    fill, not the time step, would be the cause of the first step's overlap. The exact
    distance to each face within reach (the faces listed by the wall's grid, less those
    whose plane is farther than the sphere's radius)."""
    from trimesh.triangles import closest_point

    from .model import _face_grid

    if not len(radii):
        return
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    reach = float(np.max(radii))
    lo, cell, dims, start, ids = _face_grid(tri, reach, float(np.median(mesh.edges_unique_length)))
    ijk = np.clip(np.floor((centres - lo) / cell).astype(int), 0, np.array(dims) - 1)
    c = (ijk[:, 2] * dims[1] + ijk[:, 1]) * dims[0] + ijk[:, 0]
    count = start[c + 1] - start[c]
    sphere = np.repeat(np.arange(len(centres)), count)
    face = ids[
        np.repeat(start[c], count)
        + np.arange(count.sum())
        - np.repeat(np.cumsum(count) - count, count)
    ]
    # a sphere farther from a face's plane than its radius cannot overlap the face: of the
    # pairs the cells list (128 709 for configs/quick.yaml's fill) a few hundred are nearer
    normal = np.asarray(mesh.face_normals, dtype=np.float64)[face]
    plane = np.abs(np.einsum("ij,ij->i", centres[sphere] - tri[face, 0], normal))
    near = plane < radii[sphere]
    sphere, face = sphere[near], face[near]
    if not len(face):
        return
    gap = np.linalg.norm(closest_point(tri[face], centres[sphere]) - centres[sphere], axis=1)
    depth = np.zeros(len(centres))
    np.maximum.at(depth, sphere, 1.0 - gap / radii[sphere])
    worst = int(np.argmax(depth))
    if depth[worst] > limit:
        kind = f"grain {worst}" if worst < grains else f"a part's sphere ({worst - grains})"
        raise ConfigError(
            f"the fill placed {kind} overlapping the bowl wall by {depth[worst]:.0%} of its "
            f"radius at {np.array2string(centres[worst], precision=4)} m (body frame), more "
            f"than simulation.max_overlap = {limit:g} ({int(np.count_nonzero(depth > limit))} "
            f"spheres overlap so): the fill of {source} does not fit the wall there — the fill "
            "is the cause, not the time step. Check that the bowl mesh is round about the z "
            "axis, without features the channel's cross-section does not show"
        )


def morton_order(x: np.ndarray, cell: float) -> np.ndarray:
    """The order of points x (n, 3) along a Z-order (Morton) curve through cells of size
    ``cell``: grains placed in this order have their neighbours near them in memory, which
    the step's gathers of partner data need (10k-grain beds fit the caches either way; at
    50k a random order left the step memory-bound)."""
    if len(x) == 0:
        return np.zeros(0, dtype=np.int64)
    ijk = np.floor((x - x.min(axis=0)) / cell).astype(np.uint64)
    ijk = np.minimum(ijk, (1 << 21) - 1)  # 21 bits a coordinate
    code = np.zeros(len(x), dtype=np.uint64)
    for bit in range(21):
        for d in range(3):
            code |= ((ijk[:, d] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + d)
    return np.argsort(code, kind="stable")


def fill_count(bowl: Bowl, media: Media, channel=None) -> int:
    """``media.count``, or the grains that make up ``media.fill_level`` of the channel
    volume at loose packing (0.6): the parametric channel's, or ``channel``'s (a
    :class:`vibrobowl.geometry.channel.Channel`, for a ``bowl.mesh``)."""
    from ..geometry.bowl import _PACKING_FRACTION, channel_volume

    if media.count is not None:
        return int(media.count)
    r = (
        media.radius
        if isinstance(media.radius, float)
        else 0.5 * (media.radius.min + media.radius.max)
    )
    grain = 4.0 / 3.0 * math.pi * r**3
    volume = channel_volume(bowl) if channel is None else channel.volume
    return int(media.fill_level * volume * _PACKING_FRACTION / grain)


# Clearance between a part and the wall or another part when placed, in radii of its
# smallest member (the lattice's gap, as for the grains).
_PART_GAP = 0.08


def place_parts(bowl: Bowl, templates, counts, rng: np.random.Generator, channel=None):
    """Places for ``counts[k]`` parts of each template (vibrobowl.geometry.parts
    .PartTemplate) at the bottom of the channel of ``bowl`` (or of ``channel``, the one
    derived from a ``bowl.mesh``: over its floor's lowest line): long axis (body axis 0)
    along the channel, turned at random about it, spread evenly around the bowl; a part
    that finds no room at its angle goes higher (on top of the one there). Body frame at
    rest, m.

    Returns (template index per part, centres of mass (k, 3), orientations (k, 4) as
    quaternions w, x, y, z body → lab).
    """
    from .state import matrix_quaternion

    if channel is None:
        rt, a, zc, h = bowl.mean_radius, bowl.tube_radius, bowl.center_height, bowl.rim_height
        lowest, top = zc - a, zc + h

        def room(x, radii, gap):
            rho = np.hypot(x[:, 0], x[:, 1])
            dist = np.where(x[:, 2] <= zc, np.hypot(rho - rt, x[:, 2] - zc), np.abs(rho - rt))
            return not (np.any(dist > a - radii - gap) or np.any(x[:, 2] + radii > top))

    else:
        rt, lowest, top = channel.mean_radius, channel.floor_height, channel.top

        def room(x, radii, gap):
            rz = np.stack([np.hypot(x[:, 0], x[:, 1]), x[:, 2]], axis=1)
            if np.any(x[:, 2] + radii > top) or not np.all(channel.inside(rz)):
                return False
            need = radii + gap
            return bool(np.all(channel.clearance(rz, beyond=float(np.max(need))) >= need))

    order = [k for k, c in enumerate(counts) for _ in range(c)]
    total = len(order)
    kinds, centres, quats = [], [], []
    placed_c, placed_r = np.zeros((0, 3)), np.zeros(0)
    for slot, k in enumerate(order):
        t = templates[k]
        gap = _PART_GAP * float(t.radii.min())
        phi = 2.0 * np.pi * slot / max(total, 1)
        roll = rng.uniform(0.0, 2.0 * np.pi)
        # body axis 0 along the channel's tangent (−sin φ, cos φ, 0), axis 2 turned by roll
        tangent = np.array([-np.sin(phi), np.cos(phi), 0.0])
        radial = np.array([np.cos(phi), np.sin(phi), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        e1 = np.cos(roll) * radial + np.sin(roll) * up
        rot = np.column_stack([tangent, e1, np.cross(tangent, e1)])
        members = t.centers @ rot.T
        found = None
        for z in np.arange(lowest + float(t.radii.min()), top, 0.25 * float(t.radii.min())):
            x = members + np.array([rt * np.cos(phi), rt * np.sin(phi), z])
            if not room(x, t.radii, gap):
                continue
            if len(placed_r):
                d = np.linalg.norm(x[:, None, :] - placed_c[None], axis=2)
                if np.any(d < t.radii[:, None] + placed_r[None] + gap):
                    continue
            found = z
            break
        if found is None:
            raise ConfigError(
                f"parts: no room in the channel for part {slot + 1} of {total} "
                f"({t.name}, {2e3 * t.extent:.0f} mm long); use fewer or "
                f"smaller parts, or a larger bowl"
            )
        centre = np.array([rt * np.cos(phi), rt * np.sin(phi), found])
        placed_c = np.concatenate([placed_c, members + centre])
        placed_r = np.concatenate([placed_r, t.radii])
        kinds.append(k)
        centres.append(centre)
        quats.append(matrix_quaternion(rot))
    return (
        np.array(kinds, dtype=int),
        np.array(centres).reshape(-1, 3),
        np.array(quats).reshape(-1, 4),
    )
