"""Reading a triangle mesh a config names (the bowl's, a part's), with the checks a user can
act on: the file exists, holds triangles, has a plausible size in the stated units, and no
zero-area faces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from ..errors import ConfigError


def read_mesh(
    name: str, key: str, base: Path | None, units: str, plausible: tuple[float, float]
) -> trimesh.Trimesh:
    """The mesh in file ``name`` (relative to ``base``), scaled to metres from ``units``
    (m | mm); ``key`` is the config key that named it (for the messages); ``plausible``
    the (smallest, largest) span in m that is not a units mistake."""
    path = Path(name)
    if base is not None and not path.is_absolute():
        path = base / path
    if not path.is_file():
        raise ConfigError(f"{key} = '{name}': no such file ({path})")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise ConfigError(f"{key} = '{name}': cannot read it as STL/OBJ/PLY ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ConfigError(f"{key} = '{name}': the file holds no triangles")
    if units == "mm":
        mesh.apply_scale(1e-3)
    span = float(np.max(mesh.extents))
    units_key = key.rsplit(".", 1)[0] + ".mesh_units"
    if span > plausible[1]:
        raise ConfigError(
            f"{key} = '{name}' spans {span:g} m with {units_key}: {units}; if "
            f"the file is in millimetres set {units_key}: mm"
        )
    if span < plausible[0]:
        raise ConfigError(
            f"{key} = '{name}' spans {span:g} m with {units_key}: {units}; if "
            f"the file is in metres set {units_key}: m"
        )
    areas = mesh.area_faces
    degenerate = int(np.sum(areas <= 1e-12 * span**2))
    if degenerate:
        raise ConfigError(
            f"{key} = '{name}' has {degenerate} degenerate (zero-area) faces of "
            f"{len(areas)}; repair the mesh (e.g. merge duplicate vertices) and "
            f"try again"
        )
    return mesh
