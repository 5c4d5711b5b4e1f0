"""Grains against a triangle-mesh wall, compared with an analytic plane and one triangle;
the grid that lists each cell's faces."""

import math

import numpy as np
import pytest
import trimesh

from helpers.dem import (
    FLOOR,
    R,
    e_star_same,
    engine,
    floor_mesh,
    hertz_impact,
    single_triangle_floor,
    sphere_mass,
)
from vibrobowl.dem.model import _face_grid
from vibrobowl.kernels import views


@pytest.mark.parametrize("e", [0.3, 0.8])
def test_restitution_on_a_mesh_equals_the_plane(e):
    _, t_c = hertz_impact(0.5, sphere_mass(), R, e_star_same())
    # dropped at a face's interior, an edge and a vertex of the 8 × 8 tessellation (tiles of
    # 12.5 mm), two tiles apart so that the three grains never meet: one model, one compile
    drops = [
        [0.0031 - 0.025, 0.0017 - 0.025, R + 1e-6],
        [0.00625, 0.002, R + 1e-6],
        [0.0125 + 0.025, 0.0125 + 0.025, R + 1e-6],
    ]
    rebounds = {}
    for name, walls in (("plane", {"planes": [FLOOR]}), ("mesh", {"mesh": floor_mesh(8)})):
        eng = engine(drops, [[0, 0, -0.5]] * 3, dt=t_c / 400, restitution=e, friction=0.3, **walls)
        eng.run(int(1.5 * t_c / (t_c / 400)))
        rebounds[name] = views.read(eng.state.v)[:, 2] / 0.5
    plane, mesh = rebounds["plane"], rebounds["mesh"]
    assert abs(plane[0] - e) / e < 0.02
    np.testing.assert_allclose(mesh, plane, rtol=0.01)


@pytest.mark.slow
def test_rolling_across_a_tessellated_plane_matches_one_triangle():
    """Same normal force and path within 0.5 %, across edges and past vertices."""
    g = 9.81
    m = sphere_mass()
    delta = (3 * m * g / (4 * e_star_same() * math.sqrt(R))) ** (2 / 3)
    v0 = np.array([0.2, 0.074, 0.0])
    w0 = np.array([-v0[1], v0[0], 0.0]) / (R - delta)  # rolling without slip
    runs = {}
    for name, mesh in (("one", single_triangle_floor()), ("many", floor_mesh(20))):
        eng = engine(
            [[-0.02, -0.0075, R - delta]],
            [v0],
            [w0],
            mesh=mesh,
            gravity=(0, 0, -g),
            dt=1e-5,
            restitution=0.5,
            friction=0.5,
            rolling=0.02,
            model="epsd2",
        )
        eng.run(200)  # settle the contact
        path, normal = [], []
        for _ in range(40):  # 0.2 s: 4 cm across the 5 mm tessellation, 8 edges or more
            eng.run(500)
            path.append(views.read(eng.state.x)[0].copy())
            normal.append(views.read(eng.state.f)[0, 2])
        runs[name] = (np.array(path), np.array(normal))
    (p1, n1), (p2, n2) = runs["one"], runs["many"]
    travelled = np.linalg.norm(p1[-1] - p1[0])
    assert travelled > 0.03
    assert np.abs(p2 - p1).max() < 0.005 * travelled
    np.testing.assert_allclose(n2, n1, rtol=0.005)
    np.testing.assert_allclose(n1, m * g, rtol=0.01)  # the floor carries the weight


@pytest.mark.parametrize("subdivisions, reach", [(2, 0.05), (4, 0.002)])
def test_each_cell_lists_every_face_within_reach_of_its_points_once_in_id_order(
    subdivisions, reach
):
    """The wall grid (Model's face lookup): a point's cell lists, in increasing id and once
    each, every face whose box padded by ``reach`` holds the point (so every face within
    ``reach`` of it), and no face whose padded box misses the cell."""
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.2)
    tri = np.asarray(mesh.triangles)
    lo, cell, dims, start, ids = _face_grid(tri, reach, float(np.median(mesh.edges_unique_length)))
    dims = np.array(dims)
    assert start[-1] == len(ids) and len(start) == dims.prod() + 1
    box_lo, box_hi = tri.min(axis=1) - reach, tri.max(axis=1) + reach
    points = lo + np.random.default_rng(5).random((400, 3)) * dims * cell
    near = 0
    for p in points:
        c = np.minimum(np.floor((p - lo) / cell).astype(int), dims - 1)
        k = (c[2] * dims[1] + c[1]) * dims[0] + c[0]
        listed = ids[start[k] : start[k + 1]]
        assert np.all(np.diff(listed) > 0)
        holding = np.flatnonzero(np.all((box_lo <= p) & (p <= box_hi), axis=1))
        assert np.isin(holding, listed).all()
        near += len(holding)
        c_lo, c_hi = lo + c * cell, lo + (c + 1) * cell  # the cell's box, a rounding wider
        slack = 1e-12 * cell
        assert np.all((box_lo[listed] <= c_hi + slack) & (box_hi[listed] >= c_lo - slack))
    assert near > 50  # (not vacuous: points near the sphere's faces)


def _fan_floor(sectors, half=0.05):
    """The plane z = 0 as ``sectors`` triangles around the origin (every one of them meets
    there), normals up."""
    angles = 2 * np.pi * np.arange(sectors) / sectors
    rim = half * np.stack([np.cos(angles), np.sin(angles), np.zeros(sectors)], axis=1)
    faces = [[0, 1 + k, 1 + (k + 1) % sectors] for k in range(sectors)]
    return trimesh.Trimesh(np.vstack([[0.0, 0.0, 0.0], rim]), faces, process=False)


def test_a_grain_sliding_off_a_vertex_of_many_faces_rides_as_on_the_plane():
    """A grain at rest on the vertex where 16 faces meet (more than a scan lists,
    kernels.walls.WALL_LIST) slides, frictionless, over the 13th face's interior: the
    faces a full scan did not list bound when it must scan again, so it finds every face it
    comes to and rides at the plane's height, with the plane's normal force, all the way."""
    from vibrobowl.kernels import walls

    sectors = 16
    assert sectors > walls.WALL_LIST
    g = 9.81
    m = sphere_mass()
    delta = (3 * m * g / (4 * e_star_same() * math.sqrt(R))) ** (2 / 3)
    heading = 2 * np.pi * 12.5 / sectors  # the bisector of face 12 (ids in scan order)
    v0 = 0.1 * np.array([math.cos(heading), math.sin(heading), 0.0])
    runs = {}
    for name, walls_ in (("plane", {"planes": [FLOOR]}), ("fan", {"mesh": _fan_floor(sectors)})):
        eng = engine(
            [[0.0, 0.0, R - delta]],
            gravity=(0, 0, -g),
            dt=1e-5,
            restitution=0.5,
            friction=0.0,
            **walls_,
        )
        eng.run(300)  # at rest on the vertex
        eng.state.v.from_numpy(np.array([v0]))
        path, normal = [], []
        for _ in range(30):  # 0.15 s: 15 mm out along the face, five radii
            eng.run(500)
            path.append(views.read(eng.state.x)[0].copy())
            normal.append(views.read(eng.state.f)[0, 2])
        runs[name] = (np.array(path), np.array(normal))
    (p1, n1), (p2, n2) = runs["plane"], runs["fan"]
    assert np.linalg.norm(p1[-1, :2]) > 0.014
    np.testing.assert_allclose(p2, p1, rtol=0, atol=1e-4 * delta)
    np.testing.assert_allclose(n2, n1, rtol=1e-4)
    np.testing.assert_allclose(n1, m * g, rtol=1e-3)  # the floor carries the weight
