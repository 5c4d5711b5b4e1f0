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


@pytest.mark.parametrize("suffix,units,scale", [("stl", "m", 1.0), ("obj", "mm", 1e3),
                                                 ("ply", "m", 1.0)])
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
        2 * math.pi * RT * (math.pi * A**2 / 2 + 2 * A * H), rel=1e-12)
    with pytest.raises(ConfigError, match="smaller than half the channel"):
        geo.check_capacity(fits.bowl, from_mapping({}, ["media.radius=0.03"]).media)
