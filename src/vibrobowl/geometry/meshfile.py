"""Reading a triangle mesh a config names (the bowl's, a part's), with the checks a user can
act on: the file exists and is an STL, OBJ or PLY file that holds triangles, its vertices
are finite numbers, it has a plausible size in the stated units, and no zero-area faces.

Every problem is a :class:`~vibrobowl.errors.ConfigError` that says what is wrong with the
file (never what went wrong inside the reader).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from ..errors import ConfigError

FORMATS = {".stl": "STL", ".obj": "OBJ", ".ply": "PLY"}


def read_mesh(
    name: str, key: str, base: Path | None, units: str, plausible: tuple[float, float]
) -> trimesh.Trimesh:
    """The mesh in file ``name`` (relative to ``base``), scaled to metres from ``units``
    (m | mm); ``key`` is the config key that named it (for the messages); ``plausible``
    the (smallest, largest) span in m that is not a units mistake."""
    path = Path(name)
    if base is not None and not path.is_absolute():
        path = base / path
    what = f"{key} = '{name}'"
    if path.is_dir():
        raise ConfigError(f"{what}: {path} is a directory, not a mesh file")
    if not path.is_file():
        raise ConfigError(f"{what}: no such file ({path})")
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise ConfigError(
            f"{what}: not an STL, OBJ or PLY file by its name (it ends in "
            f"'{path.suffix or 'no suffix'}'); give one of .stl, .obj, .ply"
        )
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{what}: the file cannot be read ({exc.strerror or exc})") from None
    if not data.strip():
        raise ConfigError(f"{what}: the file is empty")
    problem = _format_problem(kind, data)
    if problem:
        raise ConfigError(f"{what}: {problem}")
    try:
        mesh = trimesh.load(path, file_type=kind.lower(), force="mesh", process=False)
    except Exception:  # the reader's own reasons name its internals, not the file
        raise ConfigError(
            f"{what}: cannot be read as an {kind} file; it is damaged or not a mesh"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ConfigError(f"{what}: the file holds no triangles (is it a mesh?)")
    faces, vertices = np.asarray(mesh.faces), np.asarray(mesh.vertices)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ConfigError(
            f"{what}: faces name vertices the file does not have (it holds "
            f"{len(vertices)}); the file is damaged"
        )
    bad = int(np.sum(~np.isfinite(vertices[faces]).all(axis=(1, 2))))
    if bad:
        raise ConfigError(
            f"{what}: {bad} of its {len(faces)} triangles have a vertex that is not a finite "
            f"number (NaN or infinity); repair or export the mesh again"
        )
    # the size in metres, checked before trimesh's vertex merge (which overflows on
    # coordinates of 1e31 and would leave "one point")
    used = vertices[faces].reshape(-1, 3)
    span = float(np.max(used.max(axis=0) - used.min(axis=0))) * (1e-3 if units == "mm" else 1.0)
    if span <= 0:
        raise ConfigError(f"{what}: all its vertices are one point; it encloses nothing")
    units_key = key.rsplit(".", 1)[0] + ".mesh_units"
    if span > plausible[1] or span < plausible[0]:
        other = {"m": "mm", "mm": "m"}[units]
        in_other = span * (1e3 if units == "mm" else 1e-3)
        fits = plausible[0] <= in_other <= plausible[1]
        raise ConfigError(
            f"{what} spans {span:g} m with {units_key}: {units}, outside "
            f"{plausible[0]:g}–{plausible[1]:g} m; "
            + (
                f"if the file is in {_UNIT_WORDS[other]} set {units_key}: {other}"
                if fits
                else f"in {_UNIT_WORDS[other]} it would span {in_other:g} m, no better: "
                "check the file's coordinates"
            )
        )
    mesh.process()  # (what trimesh.load does by default: vertices merged)
    if units == "mm":
        mesh.apply_scale(1e-3)
    areas = mesh.area_faces
    degenerate = int(np.sum(areas <= 1e-12 * span**2))
    if degenerate:
        raise ConfigError(
            f"{what} has {degenerate} degenerate (zero-area) faces of "
            f"{len(areas)}; repair the mesh (e.g. merge duplicate vertices) and "
            f"try again"
        )
    return mesh


_UNIT_WORDS = {"m": "metres", "mm": "millimetres"}


def _format_problem(kind: str, data: bytes) -> str | None:
    """What makes ``data`` no file of format ``kind`` at a glance, or None."""
    if kind == "STL":
        if len(data) >= 84:
            count = int.from_bytes(data[80:84], "little")
            if len(data) == 84 + 50 * count:
                return None  # a binary STL whose size agrees with its triangle count
        if data.lstrip()[:5].lower() == b"solid" and b"\0" not in data:
            return None  # an ASCII STL
        if len(data) < 84:
            return (
                f"not an STL file: {len(data)} bytes, no ASCII STL ('solid ...') and "
                f"shorter than a binary STL's 84-byte header"
            )
        return (
            f"not a whole STL file: as a binary STL its header counts {count:,} triangles, "
            f"{84 + 50 * count:,} bytes, but the file has {len(data):,} (truncated, damaged "
            f"or not an STL), and it is no ASCII STL ('solid ...') either"
        )
    if kind == "PLY":
        if not data.startswith((b"ply\n", b"ply\r\n")):
            return "not a PLY file (it does not begin with a 'ply' line)"
        return None
    if b"\0" in data:  # OBJ is text
        return "not an OBJ file: it holds binary data, and OBJ is text"
    return None


def open_edges(mesh: trimesh.Trimesh) -> np.ndarray:
    """Per edge used by one face only (an open edge): (edge row in ``mesh.edges``); its face
    is row // 3."""
    edges = mesh.edges_sorted
    _, inverse, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    return np.flatnonzero(counts[inverse.ravel()] == 1)
