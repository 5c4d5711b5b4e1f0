"""A bowl mesh's channel derived from the mesh itself (issue 25): the scaled seed bowl as a
mesh gives what the parametric keys give, the shipped non-toroidal bowls their analytic
floor, width and volume; the profile wall map; the errors that name the cause."""

import math
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from helpers import CONFIGS, QUICK, run_cli
from vibrobowl import config
from vibrobowl.dem.packing import check_clear_of_wall, fill_channel, fill_count, place_parts
from vibrobowl.errors import ConfigError
from vibrobowl.geometry import bowl as geo
from vibrobowl.geometry.channel import channel_of, mesh_channel, parametric_channel, project
from vibrobowl.metrics.energy_maps import profile_map

BOWLS = CONFIGS / "bowls"
SCALED = ["bowl.mean_radius=0.2", "bowl.tube_radius=0.07", "bowl.rim_height=0.05"]


@pytest.fixture(scope="module")
def scaled(tmp_path_factory):
    """The seed profile scaled to R_t = 0.20 m, a = 0.07 m, rims 0.05 m: (parametric bowl,
    the same bowl as an STL file loaded with the default parametric keys, its mesh)."""
    parametric = config.load(QUICK, SCALED).bowl
    path = tmp_path_factory.mktemp("scaled") / "bowl_big.stl"
    geo.parametric_mesh(parametric).export(path)
    as_mesh = config.load(QUICK, [f"bowl.mesh={path}"]).bowl
    return parametric, as_mesh, geo.bowl_mesh(as_mesh)


@pytest.fixture(scope="module")
def shipped():
    """The two shipped bowls: name → (bowl, mesh, channel)."""
    out = {}
    for name in ("flat_floor", "dome"):
        bowl = config.load(BOWLS / f"{name}.yaml").bowl
        mesh = geo.bowl_mesh(bowl, BOWLS)
        out[name] = (bowl, mesh, channel_of(bowl, mesh))
    return out


def test_the_scaled_seed_mesh_gives_the_keys_values(scaled):
    """Radius, centre, width, top and floor of the channel derived from the mesh match the
    keys of the bowl it was built from (to the faceting: 24 segments over the half tube,
    96 sections around), the volume and hence the capacity and the fill count within 1 %."""
    parametric, as_mesh, mesh = scaled
    derived, keys = channel_of(as_mesh, mesh), parametric_channel(parametric)
    assert derived.mean_radius == pytest.approx(0.20, rel=1e-3)
    assert derived.center_height == pytest.approx(0.0, abs=5e-3 * 0.07)
    assert derived.half_width == pytest.approx(0.07, rel=2e-3)
    assert derived.top == pytest.approx(0.05, abs=1e-9)
    assert derived.floor_height == pytest.approx(-0.07, abs=1e-9)
    assert not derived.inner_on_axis
    pappus = 2 * math.pi * 0.2 * (0.5 * math.pi * 0.07**2 + 2 * 0.07 * 0.05)
    assert keys.volume == pytest.approx(pappus, rel=1e-12)
    assert derived.volume == pytest.approx(pappus, rel=0.01)
    media = config.load(QUICK, ["media.count=null", "media.fill_level=0.5"]).media
    n_keys, n_mesh = fill_count(parametric, media), fill_count(as_mesh, media, derived)
    assert n_mesh == pytest.approx(n_keys, rel=0.01)


def test_a_loaded_mesh_is_turned_to_face_the_channel_by_itself(scaled):
    """The normals of a mesh bowl are set from the mesh, not from the parametric keys: the
    scaled bowl, loaded with the default keys (R_t = 0.135 m, outside its channel's middle),
    faces into its channel whichever way its file winds."""
    _, as_mesh, mesh = scaled
    centre = np.array([0.2, 0.0, 0.0])
    bottom = np.argmin(np.linalg.norm(mesh.triangles_center - [0.2, 0, -0.07], axis=1))
    assert np.dot(mesh.face_normals[bottom], centre - mesh.triangles_center[bottom]) > 0
    flipped = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
    again = geo.normals_up_into_channel(flipped)
    np.testing.assert_array_equal(again.faces, mesh.faces)


def test_flat_floor_channel(shipped):
    """configs/bowls/flat_floor.stl: floor at z = −0.05 m from ρ = 0.100 to 0.165 m (between
    the 15 mm corners), inner wall at ρ = 0.085 m; the floor's lowest line is the flat's
    middle, the largest circle on it touches the inner wall; the volume up to the rims equals
    the volume the mesh closes with a lid over its rims (divergence theorem) within 0.5 %."""
    _, mesh, ch = shipped["flat_floor"]
    assert ch.floor_height == pytest.approx(-0.05, abs=1e-9)
    assert ch.mean_radius == pytest.approx(0.5 * (0.100 + 0.165), rel=2e-3)
    assert ch.half_width == pytest.approx(ch.mean_radius - 0.085, rel=2e-3)
    assert ch.center_height == pytest.approx(-0.05 + ch.half_width, abs=5e-3 * ch.half_width)
    assert ch.top == pytest.approx(0.04) and not ch.inner_on_axis
    assert ch.volume == pytest.approx(_lidded_volume(mesh, 0.04), rel=5e-3)


def test_dome_channel(shipped):
    """configs/bowls/dome.stl: a half-round floor (radius 0.05 m about ρ = 0.14 m, z = 0)
    whose inner side rises into a dome (ρ = 0.09·√(1 − (z/0.07)²)) over the axis, outer rim
    to z = 0.04 m. Pappus up to the rim: 2π·[0.14·π·0.05²/2 + ½∫₀^0.04 (0.19² − ρ_dome²) dz]."""
    _, _, ch = shipped["dome"]
    moment = 0.14 * math.pi * 0.05**2 / 2 + 0.5 * (
        (0.19**2 - 0.09**2) * 0.04 + 0.09**2 / 0.07**2 * 0.04**3 / 3
    )
    assert ch.volume == pytest.approx(2 * math.pi * moment, rel=0.01)
    assert ch.inner_on_axis and ch.profile[0, 0] == pytest.approx(0.0, abs=1e-9)
    assert ch.top == pytest.approx(0.04)
    assert ch.mean_radius == pytest.approx(0.14, rel=2e-3)
    assert ch.floor_height == pytest.approx(-0.05, rel=1e-3)
    assert ch.half_width == pytest.approx(0.05, rel=5e-3)
    assert ch.center_height == pytest.approx(0.0, abs=5e-4)


def _lidded_volume(mesh, top):
    """The volume the open bowl ``mesh`` encloses with flat lids spanning each of its rims'
    rings at z = ``top`` (two rings: an annulus between them)."""
    edges = mesh.edges[trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)]
    ring = np.unique(edges)
    v = mesh.vertices
    assert np.allclose(v[ring, 2], top)
    rho = np.hypot(v[ring, 0], v[ring, 1])
    inner, outer = ring[rho < rho.mean()], ring[rho >= rho.mean()]
    inner = inner[np.argsort(np.arctan2(v[inner, 1], v[inner, 0]))]
    outer = outer[np.argsort(np.arctan2(v[outer, 1], v[outer, 0]))]
    assert len(inner) == len(outer)
    k = np.arange(len(inner))
    k1 = (k + 1) % len(inner)
    lid = np.concatenate(
        [
            np.stack([inner[k], outer[k], outer[k1]], 1),
            np.stack([inner[k], outer[k1], inner[k1]], 1),
        ]
    )
    # the lid wound as the bowl's faces are (trimesh's fix_normals would need networkx)
    for faces in (lid, lid[:, ::-1]):
        closed = trimesh.Trimesh(v, np.concatenate([mesh.faces, faces]), process=False)
        if closed.is_winding_consistent:
            return abs(closed.volume)
    raise AssertionError("the lidded bowl is not consistently wound either way")


@pytest.mark.parametrize("name", ["flat_floor", "dome"])
def test_a_clearance_bounded_beyond_a_distance_is_the_same_below_it(shipped, name):
    """``clearance(rz, beyond=d)``, as the fill asks for it: every distance under d the
    same bits as without the bound, every other d or more; the points spread over the
    cross-section's box (most of them deep inside, where the bound saves the most)."""
    _, _, ch = shipped[name]
    lo, hi = ch.profile.min(axis=0), ch.profile.max(axis=0)
    rz = lo + np.random.default_rng(5).random((3000, 2)) * (hi - lo)
    full = ch.clearance(rz)
    for beyond in (1e-3, 3.24e-3, 0.01):
        cut = ch.clearance(rz, beyond=beyond)
        below = full < beyond
        assert 50 < below.sum() < len(rz) - 50  # (both kinds of point are tested)
        np.testing.assert_array_equal(cut[below], full[below])
        assert np.all(cut[~below] >= beyond)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["flat_floor", "dome"])
def test_the_fill_and_the_parts_lie_in_the_channel_clear_of_the_wall(shipped, name):
    """Grains fill the derived channel from its floor up, every one inside the cross-section
    with the lattice's gap to the mesh (exact distance to its faces: no overlap at all);
    parts lie over the floor's lowest line; a full channel's rest goes above the top."""
    from vibrobowl.dem.setup import part_templates

    bowl, mesh, ch = shipped[name]
    rng = np.random.default_rng(3)
    scenario = config.load(BOWLS / f"{name}.yaml")
    templates = part_templates(scenario)
    group, centres, quats = place_parts(bowl, templates, [1, 1, 1], rng, ch)
    rho = np.hypot(centres[:, 0], centres[:, 1])
    assert np.all(np.abs(rho - ch.mean_radius) < 0.01)
    radius = np.full(3000, 0.003)
    x = fill_channel(bowl, radius, rng, None, ch)
    rz = np.stack([np.hypot(x[:, 0], x[:, 1]), x[:, 2]], axis=1)
    assert np.all(ch.inside(rz))
    # the bed starts at the floor: its lowest grains within a lattice pitch (2.16 r) of the
    # lowest centre the gap allows (1.08 r over the floor), jitter (0.03 r) aside
    assert x[:, 2].min() < ch.floor_height + (1.08 + 2.16 + 0.03) * 0.003
    check_clear_of_wall(mesh, x, radius, 0.0, len(x), ch.source)  # not even touching
    brim = int(ch.volume * 0.6 / (4 / 3 * math.pi * 0.003**3))  # (fill_level 1)
    full = fill_channel(bowl, np.full(brim, 0.003), rng, None, ch)
    above = full[full[:, 2] > ch.top]  # the rest above the rim, over the channel, to fall in
    assert len(above) > 0.1 * brim
    below = np.stack([np.hypot(above[:, 0], above[:, 1]), np.full(len(above), ch.top - 0.004)], 1)
    assert np.all(ch.inside(below))


def test_a_fill_into_the_wall_is_blamed_on_the_fill():
    """A grain placed 0.4 radii from a face overlaps it by 60 %: refused before the run with
    a message that says the fill, not the time step, is the cause; 10 % passes at 20 %."""
    plate = trimesh.creation.box((0.2, 0.2, 0.01))
    r = np.array([0.003, 0.003])
    x = np.array([[0.0, 0.0, 0.005 + 0.4 * 0.003], [0.05, 0.0, 0.005 + 0.9 * 0.003]])
    with pytest.raises(ConfigError) as err:
        check_clear_of_wall(plate, x, r, 0.2, 2, "the channel of X")
    message = str(err.value)
    assert "grain 0 overlapping the bowl wall by 60%" in message
    assert "the fill is the cause, not the time step" in message
    assert "1 spheres" in message and "time_step" not in message.replace("time step", "")
    check_clear_of_wall(plate, x[1:], r[1:], 0.2, 1, "the channel of X")


def test_the_profile_map_of_the_half_torus_is_its_poloidal_map(scaled):
    """On the parametric bowl the distance along the profile is h + a·(β − π) for the tube's
    faces (the poloidal angle β from the inner side), and an even energy density maps evenly
    into every bin (none empty: the rims are in the map too)."""
    parametric, _, _ = scaled
    mesh = geo.parametric_mesh(parametric)
    ch = parametric_channel(parametric)
    c = mesh.triangles_center
    rho = np.hypot(c[:, 0], c[:, 1])
    tube = c[:, 2] < -1e-9
    beta = np.arctan2(c[tube, 2], rho[tube] - 0.2) % (2 * math.pi)
    s, d = project(ch.profile, np.stack([rho[tube], c[tube, 2]], 1))
    np.testing.assert_allclose(s, 0.05 + 0.07 * (beta - math.pi), atol=0.07 * (math.pi / 24))
    walls = profile_map(c, mesh.area_faces, 3.0 * mesh.area_faces, ch.profile, 72, 32)
    assert not np.isnan(walls["density"]).any()
    np.testing.assert_allclose(walls["density"], 3.0, rtol=1e-12)
    assert walls["profile_edges"][-1] == pytest.approx(2 * 0.05 + math.pi * 0.07, rel=1e-3)


@pytest.mark.parametrize("name", ["flat_floor", "dome"])
def test_the_profile_map_covers_the_whole_profile(shipped, name):
    """Every bin of the shipped bowls' profile maps holds faces, and energy on the floor's
    lowest line only lands in the bins at the floor's arc length."""
    _, mesh, ch = shipped[name]
    walls = profile_map(mesh.triangles_center, mesh.area_faces, mesh.area_faces, ch.profile, 36, 32)
    assert (walls["area"] > 0).all()
    c = mesh.triangles_center
    s, _ = project(ch.profile, np.stack([np.hypot(c[:, 0], c[:, 1]), c[:, 2]], 1))
    hot = np.abs(s - ch.floor_arc) < 1e-3
    walls = profile_map(c, mesh.area_faces, np.where(hot, 1.0, 0.0), ch.profile, 36, 32)
    rows = np.flatnonzero(np.nansum(walls["density"], axis=0) > 0)
    edges = walls["profile_edges"]
    assert np.all((edges[rows + 1] >= ch.floor_arc - 1e-3) & (edges[rows] <= ch.floor_arc + 1e-3))


def test_a_channel_too_small_for_the_grains(shipped):
    bowl, _, ch = shipped["flat_floor"]
    media = config.load(BOWLS / "flat_floor.yaml", ["media.radius=0.025"]).media
    with pytest.raises(ConfigError, match="half the channel of bowl.mesh = 'flat_floor.stl'"):
        geo.check_capacity(bowl, media.model_copy(update={"count": 10, "fill_level": None}), ch)
    media = config.load(BOWLS / "flat_floor.yaml", ["media.count=400000"]).media
    with pytest.raises(ConfigError, match="more than the channel of bowl.mesh"):
        geo.check_capacity(bowl, media, ch)


def test_a_closed_cross_section_is_no_channel():
    """A torus tube (closed, no open edge: no hole either) holds no channel to fill."""
    with pytest.raises(ConfigError, match="has no open top: its cross-section is a closed loop"):
        mesh_channel(trimesh.creation.torus(0.15, 0.05), "bowl.mesh = 'torus.stl'")


def test_a_bowl_that_is_not_round_is_refused(scaled):
    """The scaled bowl pushed off the axis by 2 cm: its cross-sections differ by about 4 cm."""
    _, _, mesh = scaled
    moved = mesh.copy()
    moved.apply_translation([0.02, 0.0, 0.0])
    with pytest.raises(ConfigError, match="is not a bowl round about the z axis"):
        mesh_channel(moved, "bowl.mesh = 'moved.stl'")


def test_an_open_channel_is_refused_on_the_command_line(tmp_path):
    """A floor with an outer wall and no inner wall: open to the outside at the floor's inner
    edge, below the rim. One line naming the file and where, exit status 2."""
    profile = np.array([[0.09, -0.05], [0.19, -0.05], [0.19, 0.04]])
    mesh = trimesh.creation.revolve(profile, sections=48)
    path = tmp_path / "open.stl"
    mesh.export(path)
    p = run_cli("run", str(QUICK), "--set", f"bowl.mesh={path}", "--json")
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and p.stdout == ""
    line = p.stderr.strip().splitlines()[-1]
    assert "bowl.mesh = " in line and "its channel is not closed below the rims" in line
    assert "ρ = 0.09 m, z = -0.05 m" in line


def test_the_shipped_bowl_files_are_what_the_script_writes(tmp_path):
    subprocess.run(
        [sys.executable, str(BOWLS / "make_bowls.py"), str(tmp_path)], check=True, timeout=120
    )
    for name in ("flat_floor.stl", "dome.stl"):
        assert (tmp_path / name).read_bytes() == (BOWLS / name).read_bytes(), name
