"""Closest point on a triangle against a direct construction (projection and segments)."""

import numpy as np
import taichi as ti

from vibrobowl.kernels import runtime, triangle, views


def _segment(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return a + t * (b - a), t


def _reference(p, a, b, c):
    """Closest point and region by construction: inside the face's prism → the projection;
    else the nearest of the three edges, a vertex where the edge parameter is clamped."""
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    proj = p - np.dot(p - a, n) * n
    inside = all(
        np.dot(np.cross(v1 - v0, proj - v0), n) >= 0 for v0, v1 in ((a, b), (b, c), (c, a))
    )
    if inside:
        return proj, triangle.REGION_FACE
    best = None
    for k, (v0, v1) in enumerate(((a, b), (b, c), (c, a))):
        q, t = _segment(p, v0, v1)
        d = np.linalg.norm(p - q)
        if best is None or d < best[0] - 1e-12:
            region = (
                triangle.REGION_EDGE_AB + k
                if 0 < t < 1
                else [triangle.REGION_VERTEX_A, triangle.REGION_VERTEX_B, triangle.REGION_VERTEX_C][
                    (k + (t >= 1)) % 3
                ]
            )
            best = (d, q, region)
    return best[1], best[2]


def test_closest_point_and_region_match_the_construction():
    runtime.init(precision="f64", threads=1)
    rng = np.random.default_rng(7)
    n = 4000
    tri = rng.normal(size=(n, 3, 3))
    pts = rng.normal(size=(n, 3)) * 1.5
    tri_f = ti.Vector.field(3, ti.f64, (n, 3))
    p_f = ti.Vector.field(3, ti.f64, n)
    q_f = ti.Vector.field(3, ti.f64, n)
    r_f = ti.field(ti.i32, n)
    tri_f.from_numpy(tri)
    p_f.from_numpy(pts)

    @ti.kernel
    def run():
        for i in range(n):
            q, r = triangle.closest_point(p_f[i], tri_f[i, 0], tri_f[i, 1], tri_f[i, 2])
            q_f[i] = q
            r_f[i] = r

    run()
    q, r = views.read(q_f), views.read(r_f)
    regions = set()
    for i in range(n):
        q_ref, r_ref = _reference(pts[i], *tri[i])
        np.testing.assert_allclose(q[i], q_ref, atol=1e-9)
        assert r[i] == r_ref, (i, r[i], r_ref)
        regions.add(int(r[i]))
    assert regions == set(range(7))  # every region was exercised
