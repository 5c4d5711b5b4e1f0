"""Grains against a triangle-mesh wall, compared with an analytic plane and one triangle."""

import math

import numpy as np
import pytest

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
        rebounds[name] = eng.state.v.to_numpy()[:, 2] / 0.5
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
            path.append(eng.state.x.to_numpy()[0].copy())
            normal.append(eng.state.f.to_numpy()[0, 2])
        runs[name] = (np.array(path), np.array(normal))
    (p1, n1), (p2, n2) = runs["one"], runs["many"]
    travelled = np.linalg.norm(p1[-1] - p1[0])
    assert travelled > 0.03
    assert np.abs(p2 - p1).max() < 0.005 * travelled
    np.testing.assert_allclose(n2, n1, rtol=0.005)
    np.testing.assert_allclose(n1, m * g, rtol=0.01)  # the floor carries the weight
