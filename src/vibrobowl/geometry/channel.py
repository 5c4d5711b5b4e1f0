"""The bowl's channel in the meridian plane (ρ, z): what the fill, the capacity, the
circulation and the wall map need to know of the bowl, for the parametric bowl from its keys
and for a ``bowl.mesh`` from the mesh itself.

A bowl is taken to be a surface of revolution about the body frame's z axis (a mesh whose
cross-sections differ by more than a tenth of the channel's half width is refused). Its
**profile** is one cross-section, a polyline of (ρ, z) points from the inner end (the inner
rim's top, or the axis where a dome or a column closes the middle) over the floor to the
outer end (the outer rim's top). From it:

- the **top**: the lowest of the profile's open ends (a rim's top edge; an end on the axis is
  closed by symmetry) — the channel holds media up to there;
- the **floor's lowest line**: the middle of the stretch of the profile at its lowest z (the
  lowest point of a round floor, the middle of a flat one), at ρ = ``mean_radius``: the
  radius whose circle the circulation speed is measured on (R_t for the parametric bowl);
- the **centre circle**: the centre of the largest circle that stands on the floor's lowest
  line inside the walls, at ``center_height`` with radius ``half_width`` (for the parametric
  U-channel: the tube's centre circle and radius) — the centre of the poloidal angle;
- the **volume** up to the top (Pappus: 2π × the first moment of the cross-section about the
  axis), hence the capacity and ``media.fill_level``'s count;
- the **region** a grain's centre may take: inside the cross-section below the top, at least
  a given clearance from the wall.

The wall near a site is the union of cross-sections of the mesh at many angles, so that a
faceted mesh's flat faces (which lie inside the circle through their vertices) are seen
where they are. Body frame, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from ..errors import ConfigError

# Cross-sections of a mesh taken for its wall: at this many angles, spread by the golden
# ratio so that they fall at every phase of a revolved mesh's sections (on its vertices, on
# its faces' middles, between).
_SECTIONS = 48
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)
# The first (the profile's) at an irrational share of a turn: through no vertex of a mesh
# revolved in a whole number of sections, so that no edge lies in its plane.
_START = math.sqrt(2.0) - 1.0
# A mesh whose cross-sections differ by more than this share of the channel's half width is
# not taken for a surface of revolution.
_ROUND_TOLERANCE = 0.1
# Wall points for the clearance: sampled this fine along the sections, in half widths; the
# distance is taken exactly to the segments of the nearest _NEAREST of them.
_SAMPLE = 0.01
_NEAREST = 8


@dataclass(frozen=True)
class Channel:
    """The channel's cross-section: ``profile`` (K, 2) (ρ, z) in m, inner end → floor →
    outer end; ``walls`` (S, 2, 2) the wall's segments in the meridian plane (the union of
    the cross-sections; the profile's own segments for the parametric bowl)."""

    profile: np.ndarray
    walls: np.ndarray
    top: float  # m, the lowest open end's z
    mean_radius: float  # m, ρ of the floor's lowest line
    floor_height: float  # m, z of the floor's lowest line
    center_height: float  # m, z of the centre circle
    half_width: float  # m, the radius of the largest circle on the floor's lowest line
    volume: float  # m³ up to the top
    inner_on_axis: bool  # the profile starts on the axis (a dome or column top)
    source: str = "the bowl's channel"  # for messages
    _tree: object = field(default=None, repr=False, compare=False)

    @property
    def arc_length(self) -> np.ndarray:
        """(K,) m: distance along the profile from its inner end."""
        step = np.linalg.norm(np.diff(self.profile, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(step)])

    @property
    def floor_arc(self) -> float:
        """Arc length (m) of the floor's lowest line from the inner end."""
        return float(project(self.profile, [[self.mean_radius, self.floor_height]])[0][0])

    @property
    def outer_radius(self) -> float:
        """The largest ρ of the profile, m."""
        return float(self.profile[:, 0].max())

    def region(self) -> np.ndarray:
        """The cross-section below the top as a closed polygon (M, 2) (ρ, z)."""
        return _region(self.profile, self.top, self.inner_on_axis)

    def inside(self, rz: np.ndarray) -> np.ndarray:
        """Whether meridian points ``rz`` (n, 2) lie in the cross-section below the top."""
        return _in_polygon(self.region(), np.asarray(rz, dtype=float))

    def clearance(self, rz: np.ndarray, beyond: float | None = None) -> np.ndarray:
        """(n,) m: the distance of meridian points ``rz`` (n, 2) from the wall: exact to the
        wall segments of the nearest few of its sample points. With ``beyond`` (m), a
        distance of ``beyond`` or more may come out larger (infinite), the others the same:
        for a test against a clearance of at most ``beyond``, much quicker for points deep
        in a round cross-section, whose nearest sample points the tree cannot tell from the
        many about as far (a wall segment lies within half a sample spacing of its samples,
        so one with no sample within ``beyond`` plus a spacing is farther than ``beyond``,
        and the nearest sample points within that reach are the same few)."""
        tree, owner, spacing = self._tree
        p = np.asarray(rz, dtype=float).reshape(-1, 2)
        if not len(p):
            return np.zeros(0)
        if beyond is None:
            _, near = tree.query(p, k=_NEAREST, workers=1)
            found = None
        else:
            reach = float(beyond) + spacing
            _, near = tree.query(p, k=_NEAREST, workers=1, distance_upper_bound=reach)
            found = near < tree.n  # (the others: none within the reach)
            near = np.where(found, near, 0)
        seg = self.walls[owner[near]]  # (n, k, 2, 2)
        a, d = seg[..., 0, :], seg[..., 1, :] - seg[..., 0, :]
        length2 = np.maximum(np.einsum("nkj,nkj->nk", d, d), 1e-300)
        t = np.clip(np.einsum("nkj,nkj->nk", p[:, None] - a, d) / length2, 0.0, 1.0)
        gap = np.linalg.norm(p[:, None] - (a + t[..., None] * d), axis=2)
        if found is not None:
            gap[~found] = np.inf
        return gap.min(axis=1)


def _with_tree(channel: Channel) -> Channel:
    """The channel with its wall's sample points' tree and their segments (for
    :meth:`Channel.clearance`)."""
    seg = channel.walls
    spacing = _SAMPLE * channel.half_width
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    n = np.maximum(np.ceil(length / spacing).astype(int), 1)
    idx = np.repeat(np.arange(len(seg)), n + 1)
    t = np.concatenate([np.linspace(0.0, 1.0, k + 1) for k in n])
    points = seg[idx, 0] + t[:, None] * (seg[idx, 1] - seg[idx, 0])
    object.__setattr__(channel, "_tree", (cKDTree(points), idx, spacing))
    return channel


def parametric_channel(bowl) -> Channel:
    """The parametric bowl's channel from its keys: the profile of
    :func:`vibrobowl.geometry.bowl.profile`, the centre circle (R_t, z_c), the tube radius,
    the volume of :func:`vibrobowl.geometry.bowl.channel_volume`."""
    from .bowl import channel_volume, profile

    points = profile(bowl)
    zc, a = bowl.center_height, bowl.tube_radius
    return _with_tree(
        Channel(
            profile=points,
            walls=np.stack([points[:-1], points[1:]], axis=1),
            top=zc + bowl.rim_height,
            mean_radius=bowl.mean_radius,
            floor_height=zc - a,
            center_height=zc,
            half_width=a,
            volume=channel_volume(bowl),
            inner_on_axis=bool(bowl.central_column),
            source="the bowl's channel (bowl.mean_radius, tube_radius, rim_height)",
        )
    )


def channel_of(bowl, mesh: trimesh.Trimesh) -> Channel:
    """The channel of ``bowl``: from its keys (parametric) or from ``mesh`` (``bowl.mesh``),
    derived once a mesh and kept in its metadata."""
    if bowl.mesh is None:
        return parametric_channel(bowl)
    kept = mesh.metadata.get("vibrobowl_channel")
    if kept is None:
        kept = mesh_channel(mesh, f"bowl.mesh = '{bowl.mesh}'")
        mesh.metadata["vibrobowl_channel"] = kept
    return kept


def channel_fill_count(scenario, base=None) -> int:
    """The grains of ``media.fill_level`` (or ``media.count``) of ``scenario``'s bowl, its
    mesh's channel read from ``bowl.mesh`` (relative to ``base``) if it has one."""
    from ..dem.packing import fill_count
    from .bowl import bowl_mesh

    bowl, media = scenario.bowl, scenario.media
    if bowl.mesh is None or media.count is not None:
        return fill_count(bowl, media)
    return fill_count(bowl, media, channel_of(bowl, bowl_mesh(bowl, base)))


def mesh_channel(mesh: trimesh.Trimesh, what: str) -> Channel:
    """The channel of a bowl mesh (normals into the channel, m); ``what`` names the mesh in
    the messages (a ConfigError if it holds no closed channel or is not round)."""
    span = float(np.max(mesh.extents))
    angles = 2.0 * math.pi * ((_START + _GOLDEN * np.arange(_SECTIONS)) % 1.0)
    chains = [_section(mesh, phi, span) for phi in angles]
    if not chains[0]:
        raise ConfigError(
            f"{what} has no channel: a cross-section through the bowl axis (z) meets no wall; "
            "the bowl's axis must be the body frame's z axis (x = y = 0)"
        )
    profile = max(chains[0], key=_length)
    if np.allclose(profile[0], profile[-1], atol=1e-9 * span):
        raise ConfigError(
            f"{what} has no open top: its cross-section is a closed loop; a bowl is open at "
            "its rims' top edges, where the media go in"
        )
    if profile[0, 0] > profile[-1, 0]:
        profile = profile[::-1]
    on_axis = profile[0, 0] <= 1e-6 * span
    ends = [profile[-1]] if on_axis else [profile[0], profile[-1]]
    top = float(min(p[1] for p in ends))
    low = int(np.argmin(profile[:, 1]))
    z_low = float(profile[low, 1])
    if z_low >= top - 1e-6 * span:
        rho, z = min(ends, key=lambda p: p[1])
        raise ConfigError(
            f"{what} has no closed channel: it is open to the outside at ρ = {rho:.4g} m, "
            f"z = {z:.4g} m, which is its lowest point (the floor must lie below the rims' "
            "top on both sides, or meet the axis); grains would run out there"
        )
    flat = set(np.flatnonzero(profile[:, 1] <= z_low + 1e-6 * span).tolist())
    first, last = low, low  # the stretch of the floor at its lowest, around the lowest point
    while first - 1 in flat:
        first -= 1
    while last + 1 in flat:
        last += 1
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(profile, axis=0), axis=1))])
    r_floor = float(np.interp(0.5 * (s[first] + s[last]), s, profile[:, 0]))
    rise, width = _largest_circle(profile, r_floor, z_low, top)
    walls = np.concatenate(
        [np.stack([c[:-1], c[1:]], axis=1) for chain in chains for c in chain if len(c) > 1]
    )
    region = _region(profile, top, on_axis)
    volume = 2.0 * math.pi * _first_moment(region)
    channel = _with_tree(
        Channel(
            profile=profile,
            walls=walls,
            top=top,
            mean_radius=r_floor,
            floor_height=z_low,
            center_height=z_low + rise,
            half_width=width,
            volume=volume,
            inner_on_axis=bool(on_axis),
            source=f"the channel of {what}",
        )
    )
    worst = max(
        float(np.max(project(profile, max(c, key=_length))[1])) if c else math.inf
        for c in chains[1:]
    )
    if worst > _ROUND_TOLERANCE * width:
        raise ConfigError(
            f"{what} is not a bowl round about the z axis: its cross-sections at different "
            f"angles differ by up to {worst * 1e3:.3g} mm, more than a tenth of the channel's "
            f"half width ({width * 1e3:.3g} mm); the fill, the capacity and the maps are "
            "derived from one cross-section. Centre the bowl on x = y = 0, its axis along z"
        )
    return channel


def _length(chain: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1)))


def _section(mesh: trimesh.Trimesh, phi: float, span: float) -> list[np.ndarray]:
    """The mesh's cross-section in the half plane at toroidal angle ``phi``: its polylines
    in (ρ, z), each ordered along itself."""
    from trimesh.intersections import mesh_plane

    radial = np.array([math.cos(phi), math.sin(phi), 0.0])
    normal = np.array([-math.sin(phi), math.cos(phi), 0.0])
    seg = mesh_plane(mesh, normal, np.zeros(3))
    if not len(seg):
        return []
    rz = np.stack([seg @ radial, seg[..., 2]], axis=-1)  # (n, 2, 2)
    # the half plane ρ ≥ 0: a segment across the axis (a dome's apex) is cut there
    a, b = rz[:, 0], rz[:, 1]
    keep = (a[:, 0] >= 0) | (b[:, 0] >= 0)
    a, b = a[keep], b[keep]
    cross = (a[:, 0] < 0) != (b[:, 0] < 0)
    t = np.where(cross, a[:, 0] / np.where(cross, a[:, 0] - b[:, 0], 1.0), 0.0)
    cut = a + t[:, None] * (b - a)
    a = np.where((cross & (a[:, 0] < 0))[:, None], cut, a)
    b = np.where((cross & (b[:, 0] < 0))[:, None], cut, b)
    good = np.linalg.norm(b - a, axis=1) > 1e-12 * span
    return _chains(a[good], b[good], 1e-7 * span)


def _chains(a: np.ndarray, b: np.ndarray, tol: float) -> list[np.ndarray]:
    """Segments a[i]–b[i] joined where their ends meet (within ``tol``) into polylines."""
    points = np.concatenate([a, b])
    node = np.arange(len(points))
    for i, j in sorted(cKDTree(points).query_pairs(tol)):
        ri, rj = _root(node, i), _root(node, j)
        node[max(ri, rj)] = min(ri, rj)
    node = np.array([_root(node, i) for i in range(len(points))])
    n = len(a)
    links: dict[int, list[tuple[int, int]]] = {}
    seen = set()
    for k in range(n):
        u, v = int(node[k]), int(node[k + n])
        if u == v or (min(u, v), max(u, v)) in seen:
            continue  # (an edge in the plane, reported by both of its faces)
        seen.add((min(u, v), max(u, v)))
        links.setdefault(u, []).append((v, k))
        links.setdefault(v, []).append((u, k))
    used: set[int] = set()
    out = []
    starts = [u for u, nb in links.items() if len(nb) == 1] + list(links)
    for start in starts:
        if all(k in used for _, k in links[start]):
            continue
        path, here = [start], start
        while True:
            step = next(((v, k) for v, k in links[here] if k not in used), None)
            if step is None:
                break
            used.add(step[1])
            here = step[0]
            path.append(here)
            if here == start:
                break
        out.append(points[path])
    return out


def _root(node: np.ndarray, i: int) -> int:
    while node[i] != i:
        node[i] = node[node[i]]
        i = node[i]
    return int(i)


def project(profile: np.ndarray, rz) -> tuple[np.ndarray, np.ndarray]:
    """(arc length along ``profile`` of the nearest point, distance to it) for meridian
    points ``rz`` (n, 2), m."""
    p = np.asarray(rz, dtype=float).reshape(-1, 2)
    a, b = profile[:-1], profile[1:]
    d = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    s0 = np.concatenate([[0.0], np.cumsum(np.sqrt(length2))])[:-1]
    arc, dist = np.empty(len(p)), np.empty(len(p))
    for lo in range(0, len(p), 2048):
        q = p[lo : lo + 2048, None, :]
        t = np.clip(np.einsum("nkj,kj->nk", q - a, d) / length2, 0.0, 1.0)
        gap = np.linalg.norm(q - (a + t[..., None] * d), axis=2)
        k = np.argmin(gap, axis=1)
        rows = np.arange(len(k))
        arc[lo : lo + 2048] = s0[k] + t[rows, k] * np.sqrt(length2[k])
        dist[lo : lo + 2048] = gap[rows, k]
    return arc, dist


def _largest_circle(profile: np.ndarray, rho: float, z_low: float, top: float):
    """(height above z_low of its centre, radius), m, of the largest circle inside the walls
    with its centre on the vertical through (rho, z_low), below ``top``: the lowest such
    centre where the walls' distance stays level (vertical rims above a round floor, or
    the side walls of a flat one), within 0.2 % (a faceted round floor's
    polygon lies inside its circle by about that)."""
    depth = top - z_low
    r = np.linspace(0.0, depth, 4001)[1:]
    _, dist = project(profile, np.stack([np.full_like(r, rho), z_low + r], axis=1))
    best = float(dist.max())
    return float(r[np.flatnonzero(dist >= best * (1.0 - 2e-3))[0]]), best


def _region(profile: np.ndarray, top: float, on_axis: bool) -> np.ndarray:
    """The cross-section below ``top``: the profile closed above its higher end (and down
    the axis if it starts there), clipped at z = top."""
    high = max(float(profile[:, 1].max()), top) + 1.0
    closing = [[profile[-1, 0], high], [0.0 if on_axis else profile[0, 0], high]]
    poly = np.concatenate([profile, closing])
    return _clip_below(poly, top)


def _clip_below(poly: np.ndarray, z: float) -> np.ndarray:
    """The polygon ``poly`` (closed implicitly) clipped to z ≤ ``z`` (Sutherland–Hodgman)."""
    out = []
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        pin, qin = p[1] <= z, q[1] <= z
        if pin:
            out.append(p)
        if pin != qin:
            t = (z - p[1]) / (q[1] - p[1])
            out.append(p + t * (q - p))
    return np.array(out)


def _first_moment(poly: np.ndarray) -> float:
    """∫∫ ρ dA over the polygon (ρ, z) (closed implicitly), m³ (its sign: orientation-free)."""
    x, y = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    return abs(float(np.sum((x + x1) * cross)) / 6.0)


def _in_polygon(poly: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Even-odd test of points ``p`` (n, 2) against the polygon ``poly`` (closed implicitly)."""
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    out = np.zeros(len(p), dtype=bool)
    for lo in range(0, len(p), 4096):
        x, y = p[lo : lo + 4096, :1], p[lo : lo + 4096, 1:]
        span = (y0 > y) != (y1 > y)
        dy = np.where(span, y1 - y0, 1.0)
        at = x0 + (y - y0) * (x1 - x0) / dy
        out[lo : lo + 4096] = np.count_nonzero(span & (x < at), axis=1) % 2 == 1
    return out
