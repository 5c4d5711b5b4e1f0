"""Mesh files that are not what a config needs (issue 24, item 3): each is refused with a
message about the file — not a mesh, empty, truncated, non-finite vertices, a bowl with a
hole, an open part — and never a Python module's name; good files read as before."""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import trimesh

from helpers import QUICK, VIBROBOWL
from vibrobowl import config
from vibrobowl.config import PartGroup
from vibrobowl.errors import ConfigError
from vibrobowl.geometry import bowl as geo
from vibrobowl.geometry import parts


def _bowl(path, *sets):
    return geo.bowl_mesh(config.load(QUICK, [f"bowl.mesh={path}", *sets]).bowl)


def _refused(load, path) -> str:
    with pytest.raises(ConfigError) as err:
        load(path)
    message = str(err.value)
    assert str(path.name) in message
    assert "module" not in message.lower() and "Error" not in message, message
    return message


def _box_stl(tmp_path) -> Path:
    path = tmp_path / "box.stl"
    trimesh.creation.box((0.3, 0.3, 0.1)).export(path)
    return path


@pytest.mark.parametrize(
    "suffix,expected",
    [
        ("stl", "not a whole STL file"),
        ("obj", "not an OBJ file: it holds binary data"),
        ("ply", "not a PLY file"),
    ],
)
def test_random_bytes(tmp_path, suffix, expected):
    path = tmp_path / f"random.{suffix}"
    path.write_bytes(np.random.default_rng(7).bytes(5000))
    assert expected in _refused(_bowl, path)


def test_an_empty_file(tmp_path):
    for suffix in ("stl", "obj", "ply"):
        path = tmp_path / f"empty.{suffix}"
        path.write_bytes(b"")
        assert "the file is empty" in _refused(_bowl, path)


def test_a_text_file(tmp_path):
    text = "These are my notes, not a mesh.\nSee you tomorrow.\n"
    stl, obj = tmp_path / "notes.stl", tmp_path / "notes.obj"
    stl.write_text(text)
    obj.write_text(text)
    assert "not an STL file" in _refused(_bowl, stl)
    assert "holds no triangles" in _refused(_bowl, obj)
    junk = tmp_path / "junk.stl"  # says it is an ASCII STL, and holds no facet
    junk.write_text("solid junk\n facet normal 0 0 1\n  outer loop\n   vertex 1 2\nendsolid\n")
    assert "holds no triangles" in _refused(_bowl, junk)


def test_a_truncated_binary_stl(tmp_path):
    whole = tmp_path / "bowl.stl"
    geo.parametric_mesh(config.load(QUICK).bowl).export(whole)
    cut = tmp_path / "cut.stl"
    cut.write_bytes(whole.read_bytes()[:-1000])
    message = _refused(_bowl, cut)
    assert "header counts 7,296 triangles, 364,884 bytes, but the file has 363,884" in message


def test_non_finite_vertices_binary_and_ascii(tmp_path):
    box = trimesh.creation.box((0.3, 0.3, 0.1))
    vertices = box.vertices.copy()
    vertices[0, 0] = np.nan
    binary = tmp_path / "nan.stl"
    trimesh.Trimesh(vertices, box.faces, process=False).export(binary)
    assert "of its 12 triangles have a vertex that is not a finite number" in _refused(
        _bowl, binary
    )
    ascii_stl = tmp_path / "inf_ascii.stl"
    text = trimesh.exchange.stl.export_stl_ascii(box)
    first = text.index("vertex ") + len("vertex ")
    ascii_stl.write_text(text[:first] + "inf " + text[first:].split(" ", 1)[1])
    assert "not a finite number" in _refused(_bowl, ascii_stl)


def _holed(tmp_path, which) -> Path:
    mesh = geo.parametric_mesh(config.load(QUICK).bowl)
    c = mesh.triangles_center
    r = np.hypot(c[:, 0], c[:, 1])
    if which == "floor":
        gone = np.argsort(c[:, 2])[:4]
    else:  # two faces of the outer wall half way up the rim
        gone = np.flatnonzero((r > 0.18) & (np.abs(c[:, 2] - 0.02) < 0.005))[:2]
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[gone] = False
    path = tmp_path / f"holed_{which}.stl"
    trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False).export(path)
    return path


@pytest.mark.parametrize("which", ["floor", "wall"])
def test_a_bowl_with_a_hole_is_refused(tmp_path, which):
    assert "has a hole" in _refused(_bowl, _holed(tmp_path, which))


@pytest.mark.parametrize("sets", [[], ["bowl.rim_height=0"], ["bowl.central_column=true"]])
def test_bowls_open_at_their_rims_only_are_accepted(tmp_path, sets):
    """The parametric bowls, as files: the same mesh as trimesh reads it by default."""
    path = tmp_path / "bowl.obj"
    geo.parametric_mesh(config.load(QUICK, sets).bowl).export(path)
    loaded = _bowl(path, *sets)
    reference = geo._normals_into_channel(
        trimesh.load(path, force="mesh"), config.load(QUICK, sets).bowl
    )
    assert np.array_equal(loaded.vertices, reference.vertices)
    assert np.array_equal(loaded.faces, reference.faces)


def _part(path, units="m"):
    return parts.part_mesh(PartGroup(mesh=str(path), mesh_units=units), key="parts.0")


def test_part_meshes_that_are_open_not_finite_or_not_meshes(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    opened = tmp_path / "open.stl"
    trimesh.Trimesh(sphere.vertices, sphere.faces[:-3], process=False).export(opened)
    assert "not closed" in _refused(_part, opened)
    vertices = sphere.vertices.copy()
    vertices[3] = np.nan
    nan = tmp_path / "nan.ply"
    trimesh.Trimesh(vertices, sphere.faces, process=False).export(nan)
    assert "not a finite number" in _refused(_part, nan)
    noise = tmp_path / "noise.stl"
    noise.write_bytes(np.random.default_rng(3).bytes(3000))
    assert "not a whole STL file" in _refused(_part, noise)
    good = tmp_path / "ball.stl"
    sphere.export(good)
    assert _part(good).is_watertight


def test_a_part_too_thin_to_fill_is_named_by_its_key(tmp_path):
    """A closed sheet (40 × 40 × 0.02 mm): no point of the sphere fill's grid falls inside
    it; the message names the config key and the file."""
    sheet = tmp_path / "sheet.stl"
    trimesh.creation.box(extents=(0.04, 0.04, 2e-5)).export(sheet)
    group = PartGroup(mesh=str(sheet), mesh_units="m")
    with pytest.raises(ConfigError) as err:
        parts.group_template(group, 1000.0, key="parts.2")
    assert str(err.value).startswith(f"parts.2.mesh = '{sheet}': the part is too thin"), err


def test_a_part_of_several_shells(tmp_path):
    """A cavity's shell faces into the cavity (its volume is taken away, whichever way the
    file had it facing), a solid inside the cavity faces out again, separate pieces add up,
    and shells that cross each other are refused: their solid is their union, which such a
    mesh does not describe."""
    outer = trimesh.creation.box(extents=(0.03, 0.03, 0.03))
    cavity = trimesh.creation.box(extents=(0.01, 0.01, 0.01))  # facing out, as a solid's
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.003)
    hollow = tmp_path / "hollow.stl"
    trimesh.util.concatenate([outer, cavity, ball]).export(hollow)
    # (an STL holds f32 coordinates)
    assert _part(hollow).volume == pytest.approx(0.03**3 - 0.01**3 + ball.volume, rel=1e-6)
    bar = trimesh.creation.box(extents=(0.02, 0.01, 0.01))
    apart = bar.copy()
    apart.apply_translation((0.05, 0, 0))
    apart.invert()
    pieces = tmp_path / "pieces.stl"
    trimesh.util.concatenate([bar, apart]).export(pieces)
    assert _part(pieces).volume == pytest.approx(2 * 0.02 * 0.01 * 0.01, rel=1e-6)
    shifted = bar.copy()
    shifted.apply_translation((0.01, 0, 0))  # half of it inside the first
    beam = trimesh.creation.box(extents=(0.004, 0.04, 0.004))  # across the bar
    for k, other in enumerate((shifted, beam)):
        crossed = tmp_path / f"crossed{k}.stl"
        trimesh.util.concatenate([bar, other]).export(crossed)
        assert "shells cross each other" in _refused(_part, crossed)
    touching = bar.copy()
    touching.apply_translation((0.02, 0, 0))  # face to face: two solids side by side
    mesh = parts.check_closed(trimesh.util.concatenate([bar, touching]), "touching")
    assert mesh.volume == pytest.approx(2 * 0.02 * 0.01 * 0.01, rel=1e-12)


def test_a_mesh_of_huge_coordinates_is_named_by_its_size(tmp_path):
    # 1e31 m across: refused by its span before trimesh's vertex merge, which overflows
    # there (with NumPy's warnings) and left "all its vertices are one point"
    import warnings

    huge = tmp_path / "huge.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=5e30).export(huge)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        message = _refused(lambda path: _part(path, "m"), huge)
    assert "spans 1e+31 m with parts.0.mesh_units: m" in message, message


def test_names_and_folders_that_are_no_mesh_files(tmp_path):
    notes = tmp_path / "bowl.txt"
    notes.write_text("v 0 0 0\n")
    assert "not an STL, OBJ or PLY file by its name" in _refused(_bowl, notes)
    folder = tmp_path / "meshes.stl"
    folder.mkdir()
    assert "is a directory" in _refused(_bowl, folder)


def test_an_obj_in_latin_1_reads(tmp_path):
    """A comment that is not UTF-8 (trimesh needs charset-normalizer for it, a dependency
    of ours); and where that package is missing, still a message about the file."""
    path = tmp_path / "latin.obj"
    body = trimesh.exchange.obj.export_obj(geo.parametric_mesh(config.load(QUICK).bowl))
    path.write_bytes("# Schüssel, exportiert\n".encode("latin-1") + body.encode())
    assert len(_bowl(path).faces) == 7296
    script = textwrap.dedent(f"""
        import sys
        sys.modules["charset_normalizer"] = None
        from vibrobowl import config
        from vibrobowl.geometry.bowl import bowl_mesh
        try:
            bowl_mesh(config.load({str(QUICK)!r}, ["bowl.mesh={path}"]).bowl)
        except config.ConfigError as exc:
            print(exc)
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert "latin.obj" in p.stdout and "cannot be read as an OBJ file" in p.stdout, p
    assert "module" not in p.stdout.lower()


def test_the_cli_reports_a_bad_mesh_in_one_line(tmp_path):
    path = tmp_path / "random.stl"
    path.write_bytes(np.random.default_rng(11).bytes(4000))
    p = subprocess.run(
        [
            VIBROBOWL,
            "run",
            str(QUICK),
            "--set",
            f"bowl.mesh={path}",
            "--set",
            "simulation.threads=1",
            "--out",
            str(tmp_path / "r.h5"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 2
    assert p.stderr.startswith("vibrobowl run: error: bowl.mesh = ")
    assert "not a whole STL file" in p.stderr and p.stderr.count("\n") == 1
    assert "Traceback" not in p.stderr and "module" not in p.stderr
    assert not (tmp_path / "r.h5").exists()
