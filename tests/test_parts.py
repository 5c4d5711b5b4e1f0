"""Finger parts: built-in shapes, mass properties, sphere fills and face maps."""

import numpy as np
import pytest
import trimesh

from helpers import QUICK, run_cli
from vibrobowl.config import PartGroup
from vibrobowl.errors import ConfigError
from vibrobowl.geometry import parts

SHAPES = list(parts.PHALANX_DEFAULTS)


@pytest.fixture(scope="module")
def templates():
    return {s: parts.template(parts.phalanx_mesh(s), 1010.0, 64, 0.4e-3, s) for s in SHAPES}


@pytest.mark.parametrize("shape", SHAPES)
def test_phalanx_is_closed_and_has_its_dimensions(shape):
    d = parts.PHALANX_DEFAULTS[shape]
    mesh = parts.phalanx_mesh(shape)
    assert mesh.is_watertight and mesh.volume > 0
    ext = mesh.extents * 1e3
    assert ext[2] == pytest.approx(d["length_mm"], rel=1e-6)
    # across: the joint heads (polygon of 32 sides: within cos(π/32) of the diameter)
    assert ext[0] == pytest.approx(d["joint_diameter_mm"], rel=5e-3)
    custom = parts.phalanx_mesh(shape, length_mm=50.0, joint_diameter_mm=20.0)
    assert custom.extents[2] == pytest.approx(0.05) and custom.extents[0] == pytest.approx(
        0.02, rel=5e-3
    )


def _rotated_box():
    box = trimesh.creation.box(extents=[0.03, 0.02, 0.01])
    rot = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3], point=[0, 0, 0])
    box.apply_transform(rot)
    box.apply_translation([0.01, -0.02, 0.03])
    return box


@pytest.mark.parametrize(
    "mesh", [parts.phalanx_mesh(s) for s in SHAPES] + [_rotated_box()], ids=SHAPES + ["box"]
)
def test_mass_properties_match_trimesh(mesh):
    density = 1010.0
    props = parts.mass_properties(mesh, density)
    mesh.density = density
    ref = mesh.mass_properties
    assert props.mass == pytest.approx(ref["mass"], rel=5e-3)
    assert np.allclose(props.center, ref["center_mass"], atol=1e-3 * np.max(mesh.extents))
    scale = np.max(np.abs(ref["inertia"]))
    assert np.max(np.abs(props.inertia - ref["inertia"])) < 5e-3 * scale


def test_box_inertia_is_the_textbook_one():
    a, b, c = 0.03, 0.02, 0.01
    props = parts.mass_properties(trimesh.creation.box(extents=[a, b, c]), 1000.0)
    m = 1000.0 * a * b * c
    assert props.mass == pytest.approx(m, rel=1e-12)
    assert np.allclose(
        np.diag(props.inertia),
        m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]),
        rtol=1e-12,
    )


@pytest.mark.parametrize("shape", SHAPES)
def test_sphere_fill_stays_inside_and_meets_its_deviation(templates, shape):
    t = templates[shape]
    assert len(t.radii) <= 64
    assert t.deviation <= 0.4e-3  # met before the sphere budget ran out
    # independent check, on fresh surface samples: every point within the reported
    # deviation (plus the samples' spacing) of the union, every sphere inside the part
    pts, _ = trimesh.sample.sample_surface(t.mesh, 20000, seed=99)
    gap = np.min(np.linalg.norm(pts[:, None] - t.centers[None], axis=2) - t.radii, axis=1)
    assert gap.max() < t.deviation + 0.1e-3
    inside = parts._distance_to_surface(t.mesh, t.centers)
    assert np.all(inside >= t.radii - 1e-9)
    assert parts.winding_numbers(t.centers, np.asarray(t.mesh.triangles)).min() > 0.5
    assert 0.85 < t.volume_ratio <= 1.0


def test_a_finer_fill_is_closer(templates):
    coarse = parts.template(parts.phalanx_mesh("middle_phalanx"), 1010.0, 8, 0.1e-3)
    fine = templates["middle_phalanx"]
    assert len(coarse.radii) == 8
    assert coarse.deviation > fine.deviation
    assert coarse.volume_ratio < fine.volume_ratio


def test_body_frame_is_principal(templates):
    t = templates["proximal_phalanx"]
    props = parts.mass_properties(t.mesh, 1010.0)
    assert np.allclose(props.center, 0.0, atol=1e-9)
    assert np.allclose(props.inertia, np.diag(t.inertia), atol=1e-6 * t.inertia.max())
    assert t.mass == pytest.approx(props.mass)
    assert np.all(np.diff(t.inertia) >= 0)


@pytest.mark.parametrize("shape", SHAPES)
def test_face_lookup_covers_the_part(templates, shape):
    """Every cell of the part's lookup lists a face, every face is listed somewhere, and the
    face the lookup finds for a face's centroid is that face (the contact booking's
    nearest face: vibrobowl.kernels.maps)."""
    t = templates[shape]
    lookup = t.faces
    counts = np.diff(lookup.start)
    assert counts.min() >= 1 and len(counts) == np.prod(lookup.dims)
    assert set(lookup.ids.tolist()) == set(range(len(t.mesh.faces)))
    centroids = np.asarray(t.mesh.triangles_center)
    assert np.array_equal(lookup.nearest(centroids), np.arange(len(centroids)))


def test_open_or_flat_meshes_are_refused(tmp_path):
    box = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    opened = trimesh.Trimesh(box.vertices, box.faces[:-2])
    opened.export(tmp_path / "open.stl")
    group = PartGroup(mesh=str(tmp_path / "open.stl"), mesh_units="m")
    with pytest.raises(ConfigError, match="not closed"):
        parts.part_mesh(group)
    with pytest.raises(ConfigError, match="no such file"):
        parts.part_mesh(PartGroup(mesh=str(tmp_path / "missing.stl")))
    box.export(tmp_path / "box.stl")
    with pytest.raises(ConfigError, match="mesh_units"):  # 0.02 mm across: not in mm
        parts.part_mesh(PartGroup(mesh=str(tmp_path / "box.stl"), mesh_units="mm"))
    flat = trimesh.Trimesh(
        [[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0]],
        [[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]],
    )
    flat.export(tmp_path / "flat.stl")
    with pytest.raises(ConfigError):  # two sheets back to back: no inside
        parts.part_mesh(PartGroup(mesh=str(tmp_path / "flat.stl"), mesh_units="m"))


def test_parts_are_placed_inside_the_channel_clear_of_each_other_and_of_the_media(templates):
    from vibrobowl.config import Bowl
    from vibrobowl.dem.packing import fill_channel, place_parts
    from vibrobowl.dem.state import quaternion_matrix

    bowl = Bowl()
    rng = np.random.default_rng(1)
    temps = [templates[s] for s in SHAPES]
    group, centres, quats = place_parts(bowl, temps, [3, 3, 3], rng)
    assert list(np.bincount(group)) == [3, 3, 3]
    rot = quaternion_matrix(quats)
    x = np.concatenate([centres[c] + temps[k].centers @ rot[c].T for c, k in enumerate(group)])
    r = np.concatenate([temps[k].radii for k in group])
    owner = np.concatenate([np.full(len(temps[k].radii), c) for c, k in enumerate(group)])
    rho = np.hypot(x[:, 0], x[:, 1])
    wall = np.where(
        x[:, 2] <= 0, np.hypot(rho - bowl.mean_radius, x[:, 2]), np.abs(rho - bowl.mean_radius)
    )
    assert np.all(wall + r <= bowl.tube_radius)  # inside the channel
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    other = owner[:, None] != owner[None]
    assert np.all(d[other] >= (r[:, None] + r[None])[other])  # parts do not overlap
    grains = fill_channel(bowl, np.full(3000, 0.003), rng, (x, r))
    gap = np.linalg.norm(grains[:, None] - x[None], axis=2) - r[None] - 0.003
    assert gap.min() > 0  # nor do the grains overlap them
    # the long axes lie along the channel
    tangent = np.stack(
        [
            -np.sin(np.arctan2(centres[:, 1], centres[:, 0])),
            np.cos(np.arctan2(centres[:, 1], centres[:, 0])),
            0 * centres[:, 0],
        ],
        1,
    )
    assert np.all(np.abs(np.einsum("ki,ki->k", rot[:, :, 0], tangent)) > 0.999)


def test_too_many_parts_is_a_clear_error(templates):
    from vibrobowl.config import Bowl
    from vibrobowl.dem.packing import place_parts

    with pytest.raises(ConfigError, match="no room in the channel"):
        place_parts(Bowl(), [templates["proximal_phalanx"]], [400], np.random.default_rng(1))


def test_part_config_errors_name_the_key():
    from vibrobowl.config import from_mapping

    with pytest.raises(ConfigError, match="parts.0.length_mm"):
        from_mapping({"parts": [{"mesh": "a.stl", "length_mm": 30}]})
    with pytest.raises(ConfigError, match="parts.0.shape"):
        from_mapping({"parts": [{"shape": "thumb"}]})
    with pytest.raises(ConfigError, match="parts.0.fill.max_deviation_mm"):
        from_mapping({"parts": [{"shape": "distal_phalanx", "fill": {"max_deviation_mm": 0}}]})


@pytest.mark.slow
def test_parts_command_reports_the_fills(tmp_path):
    import json
    from pathlib import Path

    p = run_cli(
        "parts",
        str(QUICK),
        "--json",
        "--set",
        "parts.2.fill.max_spheres=5",
        "--out",
        str(tmp_path),
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    names = [g["name"] for g in out["parts"]]
    assert names == ["proximal_phalanx", "middle_phalanx", "distal_phalanx"]
    assert out["parts"][2]["spheres"] == 5 and out["parts"][2]["deviation_mm"] > 0.4
    assert all(g["deviation_mm"] <= 0.4 + 1e-9 for g in out["parts"][:2])
    assert Path(out["figures"][0]).read_bytes()[:4] == b"\x89PNG"
    bad = run_cli("parts", str(QUICK), "--set", "parts.0.length_mm=5", timeout=300)
    assert bad.returncode == 2 and "parts.0.length_mm" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_a_cached_template_is_the_built_one_and_a_bad_file_is_built_again(tmp_path, monkeypatch):
    """The disk cache (vibrobowl.geometry.template_cache): the second template comes from the
    file and equals the first to the bit; a damaged file is built again and replaced; with
    VIBROBOWL_CACHE=off nothing is written."""
    from vibrobowl.geometry import template_cache

    monkeypatch.setenv("VIBROBOWL_CACHE", str(tmp_path))
    mesh = trimesh.creation.box(extents=(0.03, 0.02, 0.01))
    built = parts.template(mesh, 1010.0, 16, 0.5e-3)
    files = list((tmp_path / "parts").glob("*.npz"))
    assert len(files) == 1
    cached = parts.template(mesh, 1010.0, 16, 0.5e-3)
    for name in ("centers", "radii", "inertia"):
        assert np.array_equal(getattr(built, name), getattr(cached, name))
    assert (built.mass, built.deviation, built.volume_ratio) == (
        cached.mass,
        cached.deviation,
        cached.volume_ratio,
    )
    assert np.array_equal(built.mesh.vertices, cached.mesh.vertices)
    assert np.array_equal(built.mesh.faces, cached.mesh.faces)
    for name in ("triangles", "lo", "start", "ids"):
        assert np.array_equal(getattr(built.faces, name), getattr(cached.faces, name))
    assert (built.faces.cell, built.faces.dims) == (cached.faces.cell, cached.faces.dims)
    files[0].write_bytes(b"not a template")
    again = parts.template(mesh, 1010.0, 16, 0.5e-3)
    assert np.array_equal(again.centers, built.centers)
    assert template_cache.load(files[0].stem) is not None  # (replaced by a good one)
    monkeypatch.setenv("VIBROBOWL_CACHE", "off")
    assert template_cache.cache_dir() is None
    parts.template(mesh, 1010.0, 16, 0.4e-3)  # (another key: it would be a second file)
    assert len(list((tmp_path / "parts").glob("*.npz"))) == 1


def test_the_template_cache_keeps_the_recently_used_within_its_limit(tmp_path, monkeypatch):
    """Past template_cache.LIMIT bytes, each new file sends the least recently used away
    (a read counts as a use), never itself; an old temporary file of a write cut short goes
    too, a fresh one (a write under way) stays."""
    import os
    import time

    from vibrobowl.geometry import template_cache

    monkeypatch.setenv("VIBROBOWL_CACHE", str(tmp_path))
    block = {"a": np.zeros(125_000)}  # (1 MB and the header)
    folder = tmp_path / "parts"
    template_cache.store("first", block)
    size = (folder / "first.npz").stat().st_size
    monkeypatch.setattr(template_cache, "LIMIT", 3 * size)
    old = time.time() - 7200
    for k, name in enumerate(("second", "third")):
        template_cache.store(name, block)
        os.utime(folder / f"{name}.npz", (old + k, old + k))
    os.utime(folder / "first.npz", (old - 1, old - 1))  # the oldest written …
    assert template_cache.load("first") is not None  # … but the last used
    (folder / "cut.tmp").write_bytes(b"x")
    os.utime(folder / "cut.tmp", (old, old))
    (folder / "writing.tmp").write_bytes(b"x")
    template_cache.store("fourth", block)
    assert sorted(p.name for p in folder.iterdir()) == [
        "first.npz",
        "fourth.npz",
        "third.npz",
        "writing.tmp",
    ]
    monkeypatch.setattr(template_cache, "LIMIT", size // 2)  # (smaller than one file)
    template_cache.store("fifth", block)
    assert sorted(p.name for p in folder.glob("*.npz")) == ["fifth.npz"]


@pytest.mark.parametrize(
    "given,blamed",
    [
        ({"tip_diameter_mm": 100}, "tip_diameter_mm = 100"),
        ({"joint_diameter_mm": 100}, "joint_diameter_mm = 100"),
        ({"diameter_mm": 100}, "diameter_mm = 100"),
        ({"length_mm": 5}, "joint_diameter_mm = 14"),  # (the distal's widest default)
    ],
)
def test_a_phalanx_too_short_for_its_heads_names_the_widest(given, blamed):
    with pytest.raises(ConfigError, match=f"lower parts.0.{blamed} or raise parts.0.length_mm"):
        parts.phalanx_mesh("distal_phalanx", key="parts.0", **given)
