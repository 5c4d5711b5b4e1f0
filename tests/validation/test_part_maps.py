"""The parts' finishing maps (vibrobowl.kernels.maps): each contact booked at its contact
point on the nearest face of the part's own mesh — the lookup against brute force, a part
sliding on a floor against μ·F_n·distance, an even exposure against its sampling noise."""

import numpy as np
import pytest
import taichi as ti
import trimesh

from helpers.dem import FLOOR, clump_engine, tables
from vibrobowl.dem.model import ClumpSpec, Model
from vibrobowl.dem.state import State, quaternion_matrix
from vibrobowl.geometry.parts import closest_on_triangles, phalanx_mesh, template
from vibrobowl.kernels import maps, runtime, views
from vibrobowl.metrics.energy_maps import uniformity
from vibrobowl.metrics.exposure import named


@pytest.fixture(scope="module")
def proximal():
    """The built-in proximal phalanx at its default fill: the part with the largest of the
    old per-member patches (up to 218 mm²)."""
    return template(phalanx_mesh("proximal_phalanx"), 1010.0, 64, 0.4e-3, "proximal_phalanx")


def _engine(part, x, q, v=None, **kwargs):
    """One part as a clump with its face lookup (its contacts booked on its mesh)."""
    spec = ClumpSpec(part.centers, part.radii, part.mass, part.inertia, "ceramic", part.faces)
    return clump_engine([spec], [x], [q], None if v is None else [v], **kwargs)


def test_the_lookup_finds_the_nearest_face(proximal):
    """Points within twice the fill's deviation of the surface (where contact points lie):
    the face the lookup gives is the nearest face (brute force over all 3 968) for all but
    a few in ten thousand, and then as near to within 2 µm."""
    lookup = proximal.faces
    rng = np.random.default_rng(2)
    points, faces = trimesh.sample.sample_surface(proximal.mesh, 3000, seed=3)
    normals = proximal.mesh.face_normals[faces]
    dev = proximal.deviation
    points = points + normals * rng.uniform(-2.0 * dev, 2.0 * dev, (len(points), 1))
    got = lookup.nearest(points)
    tri = lookup.triangles
    exact = np.empty(len(points))
    for k, p in enumerate(points):
        exact[k] = np.linalg.norm(
            closest_on_triangles(tri, np.repeat(p[None], len(tri), 0)) - p, axis=1
        ).min()
    found = np.linalg.norm(closest_on_triangles(tri[got], points) - points, axis=1)
    excess = found - exact
    assert np.mean(excess > 1e-12) < 1e-3
    assert excess.max() < 2e-6


@ti.kernel
def _book(m: ti.template(), s: ti.template(), points: ti.types.ndarray()):
    """One unit of shear work at each lab point, booked on clump 0."""
    for k in range(points.shape[0]):
        p = ti.Vector([points[k, 0], points[k, 1], points[k, 2]], ti.f64)
        none = ti.Vector([0.0, 0.0, 0.0])
        maps.book_part(m, s, 0, p, none, ti.Vector([1.0, 0.0, 0.0, 0.0]))


def _exposed_points(part, n, rng):
    """Points uniform by area on the part's contact surface — the member spheres' surface
    outside the other members (where the DEM's contacts touch it)."""
    c, r = part.centers, part.radii
    k = rng.choice(len(r), n, p=r**2 / np.sum(r**2))
    u = rng.normal(size=(n, 3))
    p = c[k] + r[k, None] * u / np.linalg.norm(u, axis=1)[:, None]
    inside = np.zeros(n, dtype=bool)
    for j in range(len(r)):
        inside |= (np.sum((p - c[j]) ** 2, axis=1) < (r[j] * (1 - 1e-9)) ** 2) & (k != j)
    return p[~inside]


@pytest.mark.slow
def test_an_even_exposure_maps_evenly(proximal):
    """Contacts spread evenly over the part's contact surface (the member spheres' outer
    surface), the part at a tilted pose away from the origin: the shear map's area-weighted
    CoV is the sampling noise, halving with each fourfold exposure, and below 0.15 at
    250 000 contacts on the default mesh (63 a face); nor do the old per-member patches
    show: grouped by the member nearest each face, the patches' densities agree within
    3 %. (Most of a member's sphere lies inside its neighbours: a sixteenth of the points
    drawn are kept.)"""
    q = np.array([0.8, 0.2, -0.3, 0.4])
    q /= np.linalg.norm(q)
    x = np.array([0.01, -0.02, 0.03])
    # the model and state alone: the booking needs no engine (whose step kernels would
    # take most of the test's time to compile)
    fp = runtime.init(precision="f64", threads=2)
    spec = ClumpSpec(
        proximal.centers, proximal.radii, proximal.mass, proximal.inertia, "ceramic", proximal.faces
    )
    model = Model.build(np.zeros(0), 2500.0, "ceramic", tables(), fp=fp, clumps=[spec])
    state = State(model)
    state.set_clumps([x], [q])
    rot = quaternion_matrix(q)

    def shear_map():
        return named(views.read(state.part_face)[: model.n_part_faces])["shear_work"]

    rng = np.random.default_rng(1)
    area = np.asarray(proximal.mesh.area_faces)
    covs, booked = [], 0
    for total in (15_625, 62_500, 250_000):
        while booked < total:
            points = _exposed_points(proximal, 250_000, rng) @ rot.T + x
            _book(model, state, np.ascontiguousarray(points))
            booked += len(points)
        covs.append(uniformity(shear_map(), area)["cov"])
    assert covs[1] < 0.6 * covs[0] and covs[2] < 0.6 * covs[1]
    assert covs[2] < 0.15
    shear = shear_map()
    centroid = np.asarray(proximal.mesh.triangles_center)
    gap = np.abs(
        np.linalg.norm(centroid[:, None] - proximal.centers[None], axis=2) - proximal.radii
    )
    patch = np.argmin(gap, axis=1)
    work = np.bincount(patch, weights=shear, minlength=len(proximal.radii))
    patch_area = np.bincount(patch, weights=area, minlength=len(proximal.radii))
    used = patch_area > 0
    assert uniformity(work[used], patch_area[used])["cov"] < 0.03


@pytest.mark.slow
def test_a_part_sliding_on_a_floor_books_mu_fn_distance_on_its_bottom():
    """A 30 × 20 × 10 mm PA12 brick set down on a plane with 0.5 m/s along x, μ = 0.3: it
    slides to a halt against the Coulomb force μ·m·g. The shear work booked on its faces
    over 0.1 s equals μ·m·g times the distance it slid within 2 %, all of it on the faces
    of its bottom (the others book none), and its first touch is an impact there."""
    brick = template(trimesh.creation.box(extents=(0.03, 0.02, 0.01)), 1010.0, 64, 0.3e-3)
    lowest = np.min(brick.centers[:, 2] - brick.radii)
    normals = np.asarray(brick.mesh.face_normals)  # (the box's axes are its principal ones)
    bottom = normals[:, 2] < -0.999
    assert bottom.sum() == 2
    mu, g, v0 = 0.3, 9.81, 0.5
    eng = _engine(
        brick,
        [0.0, 0.0, -lowest],
        [1.0, 0.0, 0.0, 0.0],
        v=[v0, 0.0, 0.0],
        planes=[FLOOR],
        gravity=(0, 0, -g),
        dt=1e-5,
        restitution=0.5,
        friction=mu,
    )
    x0 = views.read(eng.state.clump_x)[0].copy()
    eng.run(10_000)
    x1 = views.read(eng.state.clump_x)[0]
    slid = x1[0] - x0[0]
    assert 0.02 < slid < 0.05  # (still sliding: v0·t − ½μg·t² = 0.035 m)
    shear = named(eng.part_maps())["shear_work"]
    expected = mu * brick.mass * g * slid
    assert shear.sum() == pytest.approx(expected, rel=0.02)
    assert shear[~bottom].sum() == 0.0
    impacts = named(eng.part_maps())["impact_count"]
    assert impacts[bottom].sum() >= 1 and impacts[~bottom].sum() == 0
