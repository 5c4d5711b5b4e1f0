"""The bowl's wall mesh: shape against the analytic surface, files, and clean errors."""

import math

import numpy as np
import pytest
import trimesh

from vibrobowl.config import from_mapping
from vibrobowl.errors import ConfigError
from vibrobowl.geometry import bowl as geo

RT, A, H = 0.135, 0.05, 0.04


def bowl(*sets):
    return from_mapping({}, list(sets)).bowl


def test_parametric_bowl_matches_the_analytic_surface():
    b = bowl("bowl.resolution={toroidal: 192, poloidal: 48}")
    mesh = geo.parametric_mesh(b)
    rho = np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1])
    z = mesh.vertices[:, 2]
    on_tube = z < -1e-12
    # every tube vertex on the torus (ρ − R_t)² + z² = a², below the centre circle
    np.testing.assert_allclose(np.hypot(rho[on_tube] - RT, z[on_tube]), A, rtol=1e-9)
    # rims: vertical walls at R_t ± a from 0 to the rim height
    rim = ~on_tube
    assert np.all(np.isclose(rho[rim], RT - A) | np.isclose(rho[rim], RT + A))
    assert z.max() == pytest.approx(H) and z.min() == pytest.approx(-A, rel=1e-3)
    # area: half torus 2π²·R_t·a plus rims 4π·R_t·h (Pappus), to the chord error
    exact = 2 * math.pi**2 * RT * A + 4 * math.pi * RT * H
    assert mesh.area == pytest.approx(exact, rel=2e-3)


def test_normals_point_into_the_channel():
    mesh = geo.parametric_mesh(bowl())
    c = mesh.triangles_center
    phi = np.arctan2(c[:, 1], c[:, 0])
    centre = np.stack([RT * np.cos(phi), RT * np.sin(phi), np.full_like(phi, 0.5 * H)], axis=1)
    assert np.all(np.einsum("ij,ij->i", mesh.face_normals, centre - c) > 0)
    assert mesh.is_winding_consistent


def test_default_resolution_is_about_7k_faces():
    assert 6000 < len(geo.parametric_mesh(bowl()).faces) < 8000


def test_central_column_closes_the_middle():
    mesh = geo.parametric_mesh(bowl("bowl.central_column=true", "bowl.column_height=0.1"))
    assert mesh.vertices[:, 2].max() == pytest.approx(0.1)
    assert np.all(mesh.area_faces > 0)
    top = np.abs(mesh.triangles_center[:, 2] - 0.1) < 1e-9
    assert mesh.area_faces[top].sum() == pytest.approx(math.pi * (RT - A) ** 2, rel=2e-3)


@pytest.mark.parametrize(
    "suffix,units,scale", [("stl", "m", 1.0), ("obj", "mm", 1e3), ("ply", "m", 1.0)]
)
def test_mesh_file_in_either_unit_gives_the_same_bowl(tmp_path, suffix, units, scale):
    ref = geo.parametric_mesh(bowl())
    path = tmp_path / f"bowl.{suffix}"
    scaled = ref.copy()
    scaled.apply_scale(scale)
    scaled.export(path)
    loaded = geo.bowl_mesh(bowl(f"bowl.mesh={path}", f"bowl.mesh_units={units}"))
    assert loaded.area == pytest.approx(ref.area, rel=1e-6)
    np.testing.assert_allclose(loaded.bounds, ref.bounds, atol=1e-9)


def test_units_off_by_1000_are_caught(tmp_path):
    path = tmp_path / "bowl_mm.stl"
    mesh = geo.parametric_mesh(bowl())
    mesh.apply_scale(1e3)
    mesh.export(path)
    with pytest.raises(ConfigError, match="set bowl.mesh_units: mm"):
        geo.bowl_mesh(bowl(f"bowl.mesh={path}"))
    small = tmp_path / "bowl_m.stl"
    geo.parametric_mesh(bowl()).export(small)
    with pytest.raises(ConfigError, match="set bowl.mesh_units: m"):
        geo.bowl_mesh(bowl(f"bowl.mesh={small}", "bowl.mesh_units=mm"))
    # a size that no unit makes plausible: no hint to set the units the run has already
    tiny = tmp_path / "bowl_tiny.stl"
    mesh = geo.parametric_mesh(bowl())
    mesh.apply_scale(0.02)  # 7.4 mm across in m, 7.4 µm in mm
    mesh.export(tiny)
    for units in ("m", "mm"):
        with pytest.raises(ConfigError, match="no better: check the file's coordinates") as err:
            geo.bowl_mesh(bowl(f"bowl.mesh={tiny}", f"bowl.mesh_units={units}"))
        assert "set bowl.mesh_units" not in str(err.value)


def test_unreadable_or_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        geo.bowl_mesh(bowl(f"bowl.mesh={tmp_path / 'nope.stl'}"))
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"this is not a mesh")
    with pytest.raises(ConfigError, match="bowl.mesh = .*junk.stl"):
        geo.bowl_mesh(bowl(f"bowl.mesh={junk}"))


def test_degenerate_faces_are_an_error(tmp_path):
    mesh = geo.parametric_mesh(bowl())
    faces = np.vstack([mesh.faces, [[0, 0, 1]]])
    path = tmp_path / "bad.ply"
    trimesh.Trimesh(mesh.vertices, faces, process=False).export(path)
    with pytest.raises(ConfigError, match="1 degenerate"):
        geo.bowl_mesh(bowl(f"bowl.mesh={path}"))


def test_a_bowl_that_cannot_hold_the_media():
    s = from_mapping({}, ["media.count=60000"])
    with pytest.raises(ConfigError, match="more than the bowl's channel holds"):
        geo.check_capacity(s.bowl, s.media)
    fits = from_mapping({})
    geo.check_capacity(fits.bowl, fits.media)  # 5 000 grains of 3 mm: 0.94 L in 6.7 L
    assert geo.channel_volume(fits.bowl) == pytest.approx(
        2 * math.pi * RT * (math.pi * A**2 / 2 + 2 * A * H), rel=1e-12
    )
    with pytest.raises(ConfigError, match="smaller than half the channel"):
        geo.check_capacity(fits.bowl, from_mapping({}, ["media.radius=0.03"]).media)


def test_footprint_is_the_annulus_between_the_rims():
    from vibrobowl.geometry.footprint import footprint

    fp = footprint(geo.parametric_mesh(bowl()), 0.00075)
    annulus = math.pi * ((RT + A) ** 2 - (RT - A) ** 2)
    # the 96-gon rims and the one-cell erosion shave the area by a few per cent at most
    assert 0.96 < fp.mask.sum() * fp.cell**2 / annulus <= 1.0
    phi = np.linspace(0, 2 * math.pi, 50, endpoint=False)[:, None]
    rho = np.array([RT - A + 0.003, RT, RT + A - 0.003, RT + A + 0.0015, RT - A - 0.0015, 0.02])
    xy = np.stack([rho * np.cos(phi), rho * np.sin(phi)], axis=-1)
    over = fp.over(xy)
    assert over[:, :3].all() and not over[:, 3:].any()
    assert fp.top == pytest.approx(H)


def test_the_column_top_is_floor_too():
    from vibrobowl.geometry.footprint import footprint

    fp = footprint(
        geo.parametric_mesh(bowl("bowl.central_column=true", "bowl.column_height=0.06")), 0.001
    )
    assert fp.over(np.array([[0.0, 0.0], [0.05, 0.02], [RT, 0.0]])).all()
    assert fp.top == pytest.approx(0.06)


def _torus_gap(x):
    """Distance from a point to the parametric channel's wall (half torus + rims), m."""
    rho = np.hypot(x[:, 0], x[:, 1])
    below = x[:, 2] <= 0.0
    tube = A - np.hypot(rho - RT, x[:, 2])
    rims = A - np.abs(rho - RT)
    return np.where(below, tube, rims)


def test_fill_places_grains_in_the_channel_without_overlaps():
    from scipy.spatial import cKDTree

    from vibrobowl.dem.packing import fill_channel, media_radii

    scenario = from_mapping({}, ["media.radius={min: 0.002, max: 0.003}", "media.count=3000"])
    rng = np.random.default_rng(4)
    r = media_radii(scenario.media, 3000, rng)
    assert r.min() >= 0.002 and r.max() <= 0.003 and r.std() > 1e-4
    x = fill_channel(scenario.bowl, r, rng)
    assert np.all(_torus_gap(x) > r)  # clear of the wall
    assert np.all(x[:, 2] + r < H)  # below the rim top
    pairs = cKDTree(x).query_pairs(2.5 * r.max(), output_type="ndarray")  # lattice neighbours
    gap = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1) - r[pairs].sum(axis=1)
    assert gap.min() > 0.0
    # the bed grows from the bottom: the lowest sites are taken
    assert np.median(x[:, 2]) < -0.02


def test_fill_level_counts_grains_by_channel_volume():
    from vibrobowl.dem.packing import fill_count

    scenario = from_mapping({}, ["media.count=null", "media.fill_level=0.25"])
    grain = 4 / 3 * math.pi * 0.003**3
    expected = 0.25 * geo.channel_volume(scenario.bowl) * 0.6 / grain
    assert fill_count(scenario.bowl, scenario.media) == int(expected)


def test_too_many_grains_for_the_lattice_is_a_clear_error():
    from vibrobowl.dem.packing import fill_channel

    b = bowl("bowl.rim_height=0.0")
    with pytest.raises(ConfigError, match="do not fit the 2"):  # (… lattice sites of the channel)
        fill_channel(b, np.full(40000, 0.003), np.random.default_rng(1))


def test_a_full_channel_is_filled_above_the_rim_to_fall_in():
    """Fill level 0.8 of 5 mm grains (6 164) is more than the loose lattice holds in the
    channel (4 200 sites and more, the rest of the grains): those go above the rim, between
    the rims' lines, clear of each other — while a fill that fits is placed as it was, the
    lowest sites first, all in the channel."""
    from scipy.spatial import cKDTree

    from vibrobowl.dem.packing import fill_channel, fill_count

    b = bowl()
    scenario = from_mapping({}, ["media.fill_level=0.8", "media.radius=0.005"])
    n = fill_count(scenario.bowl, scenario.media)
    r = np.full(n, 0.005)
    x = fill_channel(b, r, np.random.default_rng(3))
    rim = b.center_height + b.rim_height
    high = x[:, 2] > rim - r
    assert 500 < high.sum() < n // 2  # some above the rim, most in the channel
    rho = np.hypot(x[:, 0], x[:, 1])
    assert np.all(np.abs(rho[high] - b.mean_radius) + r[high] < b.tube_radius)  # over it
    assert np.all(x[:, 2] < rim + b.tube_radius)
    pairs = cKDTree(x).query_pairs(2.5 * 0.005, output_type="ndarray")
    gap = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1) - 2 * 0.005
    assert gap.min() > 0.0
    fits = fill_channel(b, r[:3000], np.random.default_rng(3))
    assert np.all(fits[:, 2] + 0.005 < rim)
