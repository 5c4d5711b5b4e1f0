"""Writes the two example bowls of configs/bowls/ as STL files beside this script:

- ``flat_floor.stl``: a channel with a flat floor, rounded corners and an outer wall that
  leans outwards (a vertical inner rim);
- ``dome.stl``: a round channel floor whose inner side rises into a central dome over the
  axis (no inner rim: the middle is closed), with a vertical outer rim.

Each is a surface of revolution of its cross-section (ρ, z) about the z axis, in metres, of
about the seed machine's size (channel between ρ ≈ 0.085 and 0.19 m, rims at z = 0.04 m).
Run it again to rewrite them (the files are byte for byte what it writes):

    python configs/bowls/make_bowls.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
SECTIONS = 72  # around the axis
RIM_TOP = 0.04  # m


def arc(centre, radius, start, stop, n):
    """n + 1 points on a circle of ``radius`` about ``centre`` (ρ, z) from angle ``start``
    to ``stop`` (rad)."""
    t = np.linspace(start, stop, n + 1)
    return np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)


def line(a, b, n):
    """n + 1 points from a to b."""
    return np.linspace(np.asarray(a, float), np.asarray(b, float), n + 1)


def join(*pieces):
    """The pieces one after the other, each shared end once."""
    out = [pieces[0]]
    for p in pieces[1:]:
        out.append(p[1:])
    return np.concatenate(out)


def flat_floor_profile() -> np.ndarray:
    """Inner rim top → down the vertical inner wall → a rounded corner → the flat floor →
    a rounded corner → up the outer wall, leaning 25° outwards, to its top."""
    inner, floor, corner, lean = 0.085, -0.05, 0.015, math.radians(25.0)
    outer_foot = 0.165  # ρ where the outer corner starts on the floor
    # the outer corner turns from the floor to the leaning wall's direction
    c_out = (outer_foot, floor + corner)
    out_corner = arc(c_out, corner, -math.pi / 2, -lean, 6)
    foot = out_corner[-1]
    top = (foot[0] + (RIM_TOP - foot[1]) * math.tan(lean), RIM_TOP)
    return join(
        line((inner, RIM_TOP), (inner, floor + corner), 8),
        arc((inner + corner, floor + corner), corner, math.pi, 1.5 * math.pi, 6),
        line((inner + corner, floor), (outer_foot, floor), 12),
        out_corner,
        line(foot, top, 10),
    )


def dome_profile() -> np.ndarray:
    """The dome's top on the axis → down the dome (a quarter ellipse) to the channel's inner
    side → the half-round floor (radius 0.05 m about ρ = 0.14 m, z = 0) → up the vertical
    outer rim to its top."""
    rt, a, apex = 0.14, 0.05, 0.07
    t = np.linspace(0.5 * math.pi, 0.0, 17)
    dome = np.stack([(rt - a) * np.cos(t), apex * np.sin(t)], axis=1)
    dome[0, 0] = 0.0  # (exactly on the axis)
    return join(
        dome,
        arc((rt, 0.0), a, math.pi, 2.0 * math.pi, 24),
        line((rt + a, 0.0), (rt + a, RIM_TOP), 8),
    )


def revolve(profile: np.ndarray) -> trimesh.Trimesh:
    """The surface of revolution of ``profile`` (ρ, z) about z, ``SECTIONS`` around."""
    mesh = trimesh.creation.revolve(profile, sections=SECTIONS)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())  # (the dome's fan meets on the axis)
    mesh.remove_unreferenced_vertices()
    return mesh


BOWLS = {"flat_floor.stl": flat_floor_profile, "dome.stl": dome_profile}


def write(folder: Path = HERE) -> list[Path]:
    """Both bowls as binary STL files into ``folder``; their paths."""
    paths = []
    for name, make in BOWLS.items():
        path = Path(folder) / name
        path.write_bytes(trimesh.exchange.stl.export_stl(revolve(make())))
        paths.append(path)
    return paths


if __name__ == "__main__":
    for p in write(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE):
        print(p)
