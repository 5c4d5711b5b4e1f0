"""The toroidal bowl's wall mesh, in the bowl's body frame (m, z up along the bowl axis).

The parametric bowl is a U-channel: the lower half of a torus tube of radius a =
``bowl.tube_radius`` about the circle of radius R_t = ``bowl.mean_radius`` at height
z_c = ``bowl.center_height``, plus vertical rims of ``bowl.rim_height`` on both sides, and
optionally a central column (the inner rim carried up to ``bowl.column_height`` and closed
by a flat top). It is a surface of revolution of that profile, ``bowl.resolution.toroidal``
sections around the axis and ``bowl.resolution.poloidal`` segments across the half tube.
Or any STL/OBJ/PLY file as ``bowl.mesh`` (``bowl.mesh_units`` m | mm): a bowl round about the
body frame's z axis, whose channel (floor, rims, volume, centre circle) is derived from the
mesh itself (:mod:`.channel`); the parametric keys (``mean_radius``, ``tube_radius``,
``rim_height``, ``center_height``, ``resolution``, ``central_column``, ``column_height``)
are then ignored.

Face normals point into the channel, towards the media.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

from ..config import Bowl, Media
from ..errors import ConfigError
from .meshfile import open_edges, read_mesh

# A bowl outside 1 cm – 10 m across is almost certainly in the wrong units.
_PLAUSIBLE_SPAN_M = (0.01, 10.0)
# Random loose packing of spheres: what a channel volume holds at the most.
_PACKING_FRACTION = 0.6


def profile(bowl: Bowl) -> np.ndarray:
    """The channel's cross-section as (ρ, z) points, m: inner rim top → bottom → outer rim top."""
    rt, a, zc, h = bowl.mean_radius, bowl.tube_radius, bowl.center_height, bowl.rim_height
    n = bowl.resolution.poloidal
    beta = np.linspace(math.pi, 2.0 * math.pi, n + 1)
    tube = np.stack([rt + a * np.cos(beta), zc + a * np.sin(beta)], axis=1)
    rim_segments = max(int(math.ceil(h / (math.pi * a / n))), 1) if h > 0 else 0
    if rim_segments:
        up = np.linspace(0.0, h, rim_segments + 1)[1:]
        inner = np.stack([np.full_like(up, rt - a), zc + up], axis=1)[::-1]
        outer = np.stack([np.full_like(up, rt + a), zc + up], axis=1)
        tube = np.concatenate([inner, tube, outer])
    if bowl.central_column:
        top = bowl.column_height
        if top > zc + h:
            steps = max(int(math.ceil((top - zc - h) / (math.pi * a / n))), 1)
            up = np.linspace(zc + h, top, steps + 1)[1:][::-1]
            column = np.stack([np.full_like(up, rt - a), up], axis=1)
            tube = np.concatenate([column, tube])
        tube = np.concatenate([[[0.0, max(top, zc + h)]], tube])  # the flat top of the column
    return tube


def parametric_mesh(bowl: Bowl) -> trimesh.Trimesh:
    """The parametric U-channel bowl as a triangle mesh, normals into the channel."""
    mesh = trimesh.creation.revolve(profile(bowl), sections=bowl.resolution.toroidal)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())  # the column top's fan meets on the axis
    mesh.remove_unreferenced_vertices()
    return _normals_into_channel(mesh, bowl)


def _normals_into_channel(mesh: trimesh.Trimesh, bowl: Bowl) -> trimesh.Trimesh:
    c = mesh.triangles_center
    phi = np.arctan2(c[:, 1], c[:, 0])
    inside = np.stack(
        [
            bowl.mean_radius * np.cos(phi),
            bowl.mean_radius * np.sin(phi),
            np.full_like(phi, bowl.center_height + 0.5 * bowl.rim_height),
        ],
        axis=1,
    )
    facing = np.einsum("ij,ij->i", mesh.face_normals, inside - c)
    if np.median(facing) < 0:
        # reversed winding (trimesh's invert() leaves revolve()'s cached normals as they were)
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
    return mesh


def load_mesh(bowl: Bowl, base: Path | None = None) -> trimesh.Trimesh:
    """``bowl.mesh`` read and checked (file, faces, units, holes); normals into the channel."""
    mesh = read_mesh(bowl.mesh, "bowl.mesh", base, bowl.mesh_units, _PLAUSIBLE_SPAN_M)
    check_no_holes(mesh, f"bowl.mesh = '{bowl.mesh}'")
    return normals_up_into_channel(mesh)


def normals_up_into_channel(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh with its normals towards the media, told from the mesh alone: seen from
    above, a bowl shows its floor (and a dome's or a column's top), whose normals towards
    the media point up, so the area-weighted sum of the normals' z is positive."""
    if float(np.dot(mesh.area_faces, mesh.face_normals[:, 2])) < 0:
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
    return mesh


def check_no_holes(mesh: trimesh.Trimesh, what: str) -> None:
    """A bowl may be open only along its top edges (the rims', a lip's at the top): an open
    edge whose face goes on *up* from it (its third vertex above the edge), or level with it
    below the mesh's top, borders a hole that grains would reach and fall through. A
    ConfigError naming ``what`` if there is one."""
    rows = open_edges(mesh)
    if not len(rows):
        return
    faces, z = np.asarray(mesh.faces), np.asarray(mesh.vertices)[:, 2]
    edges = np.asarray(mesh.edges)[rows]
    third = faces[rows // 3].sum(axis=1) - edges.sum(axis=1)  # the face's other vertex
    tol = 1e-6 * float(np.max(mesh.extents))
    mean = z[edges].mean(axis=1)
    rises = z[third] > mean + tol
    level = (np.abs(z[third] - mean) <= tol) & (mean < z.max() - tol)
    hole = rises | level
    if hole.any():
        ends = np.asarray(mesh.vertices)[edges[hole].ravel()]
        lowest = ends[int(np.argmin(ends[:, 2]))]
        raise ConfigError(
            f"{what} has a hole: its channel is not closed below the rims — "
            f"{int(hole.sum())} open edges below its top with the wall going on beside or "
            f"above them (the lowest at ρ = {float(np.hypot(*lowest[:2])):.4g} m, z = "
            f"{float(lowest[2]):.4g} m); grains would fall through. Close the mesh there: "
            f"only its top edges (the rims') may be open"
        )


def bowl_mesh(bowl: Bowl, base: Path | None = None) -> trimesh.Trimesh:
    """The bowl's wall mesh: ``bowl.mesh`` if given (relative to ``base``), else parametric."""
    return parametric_mesh(bowl) if bowl.mesh is None else load_mesh(bowl, base)


def channel_volume(bowl: Bowl) -> float:
    """Volume of the parametric channel up to the rim top, m³ (Pappus: 2π·R_t·area)."""
    a, h = bowl.tube_radius, bowl.rim_height
    return 2.0 * math.pi * bowl.mean_radius * (0.5 * math.pi * a * a + 2.0 * a * h)


def media_volume(media: Media) -> float:
    """Solid volume of ``media.count`` grains (of the mean radius for a range), m³."""
    r = (
        media.radius
        if isinstance(media.radius, float)
        else 0.5 * (media.radius.min + media.radius.max)
    )
    return media.count * 4.0 / 3.0 * math.pi * r**3


def check_capacity(bowl: Bowl, media: Media, channel=None) -> None:
    """The channel must hold the media at loose packing, and a grain must fit the channel;
    ``channel`` (a :class:`.channel.Channel`) for a ``bowl.mesh``."""
    r_max = media.radius if isinstance(media.radius, float) else media.radius.max
    if channel is not None:
        return _check_mesh_capacity(bowl, media, channel, r_max)
    if 2.0 * r_max >= bowl.tube_radius:
        raise ConfigError(
            f"media.radius = {r_max:g} m: a grain must be smaller than half the "
            f"channel (bowl.tube_radius = {bowl.tube_radius:g} m)"
        )
    if media.count is None:
        return  # a fill level is a fraction of the channel by definition
    need = media_volume(media) / _PACKING_FRACTION
    room = channel_volume(bowl)
    if need > room:
        raise ConfigError(
            f"media.count = {media.count}: {media.count} grains take {need * 1e3:.3g} L at "
            f"loose packing, more than the bowl's channel holds up to the rim "
            f"({room * 1e3:.3g} L); lower media.count or raise bowl.rim_height"
        )


def _check_mesh_capacity(bowl: Bowl, media: Media, channel, r_max: float) -> None:
    """:func:`check_capacity` for the channel derived from ``bowl.mesh``: a grain smaller than
    half the channel (the radius of the largest circle on its floor, as ``tube_radius`` is for
    the parametric bowl), the media within its volume at loose packing."""
    what = f"bowl.mesh = '{bowl.mesh}'"
    if 2.0 * r_max >= channel.half_width:
        raise ConfigError(
            f"media.radius = {r_max:g} m: a grain must be smaller than half the channel of "
            f"{what}, whose cross-section holds a circle of radius {channel.half_width:.3g} m "
            f"on its floor (a grain's diameter must be less than that); use smaller media or "
            f"a wider channel"
        )
    if media.count is None:
        return
    need = media_volume(media) / _PACKING_FRACTION
    if need > channel.volume:
        raise ConfigError(
            f"media.count = {media.count}: {media.count} grains take {need * 1e3:.3g} L at "
            f"loose packing, more than the channel of {what} holds up to its rim "
            f"({channel.volume * 1e3:.3g} L); lower media.count or use a larger bowl"
        )
