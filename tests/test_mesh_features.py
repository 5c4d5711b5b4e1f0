"""Active edges and vertices: only real ridges and free boundaries make edge contacts."""

import numpy as np
import trimesh

from helpers.dem import floor_mesh
from vibrobowl.config import from_mapping
from vibrobowl.geometry.bowl import parametric_mesh
from vibrobowl.geometry.features import active_features


def _edge_midpoints(mesh, edge_active):
    tri = mesh.triangles
    mids = (
        np.stack(
            [(tri[:, 0] + tri[:, 1]), (tri[:, 1] + tri[:, 2]), (tri[:, 2] + tri[:, 0])], axis=1
        )
        / 2
    )
    return mids[edge_active]


def test_flat_tessellated_plane_has_only_its_border_active():
    n = 6
    mesh = floor_mesh(n, half=0.5)  # [−0.5, 0.5]², normals up
    verts = mesh.vertices
    assert np.all(mesh.face_normals[:, 2] > 0)
    edges, vertices = active_features(mesh)
    mids = _edge_midpoints(mesh, edges)
    on_border = np.isclose(np.abs(mids[:, 0]), 0.5) | np.isclose(np.abs(mids[:, 1]), 0.5)
    assert np.all(on_border) and edges.sum() == 4 * n
    border_vertex = np.isclose(np.abs(verts[:, 0]), 0.5) | np.isclose(np.abs(verts[:, 1]), 0.5)
    np.testing.assert_array_equal(vertices, border_vertex)


def test_the_concave_bowl_is_all_inactive_but_its_rim_tops():
    bowl = from_mapping({}).bowl
    mesh = parametric_mesh(bowl)
    edges, vertices = active_features(mesh)
    mids = _edge_midpoints(mesh, edges)
    assert len(mids) == 2 * bowl.resolution.toroidal  # the two rim top circles
    np.testing.assert_allclose(mids[:, 2], bowl.rim_height)
    assert vertices.sum() == 2 * bowl.resolution.toroidal


def test_a_convex_box_has_its_twelve_ridges_active():
    box = trimesh.creation.box(extents=(1, 1, 1))  # normals outward: the media is outside
    edges, vertices = active_features(box)
    mids = _edge_midpoints(box, edges)
    # each of the 12 ridges appears once per face on either side: 24 face-edges
    assert len(mids) == 24
    assert np.all(np.sum(np.isclose(np.abs(mids), 0.5), axis=1) == 2)  # on ridges, not diagonals
    assert vertices.all()


def test_coarse_convex_folds_of_the_inner_wall_are_ridges():
    """With 16 sections the inner wall folds by 2π/16 = 0.39 rad between them: real ridges."""
    bowl = from_mapping({}, ["bowl.resolution={toroidal: 16, poloidal: 8}"]).bowl
    mesh = parametric_mesh(bowl)
    edges, _ = active_features(mesh)
    mids = _edge_midpoints(mesh, edges)
    rho = np.hypot(mids[:, 0], mids[:, 1])
    ridge = ~np.isclose(mids[:, 2], bowl.rim_height)
    assert ridge.any()
    # every ridge lies on the inner half of the channel (convex around the axis), none outside
    assert np.all(rho[ridge] < bowl.mean_radius)
