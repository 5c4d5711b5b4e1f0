"""The same vibrating-bowl scenario as a LIGGGHTS 3.8 input, and reading back what it wrote.

Everything here is plain text in and out; ``peer.py`` drives it. Conventions that matter:

- the bowl is exported as STL already at its pose at t = 0 of the vibration (LIGGGHTS'
  ``move/mesh`` displaces a mesh *relative to the pose it had when the fix was created*:
  viblin/vibrot move it by C·[cos(ωt + p) − cos(p)]);
- the movers are stacked translations first (``viblin`` x, y, z), then rotations about
  the centre of mass (``rotate/variable`` about x, y, z with the bowl's lab angular
  velocity, :func:`motion_commands` says why not ``vibrot``); each run checks the dumped
  mesh against vibrobowl's pose;
- grains are type 1, the bowl type 2; material properties per type, contact properties per
  type pair, from the vibrobowl config's materials and contacts.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

AXES = ("1 0 0", "0 1 0", "0 0 1")


def write_data(path: Path, x, v, radius, density: float, box) -> None:
    """A ``read_data`` file: grains (type 1) at x (m) with velocity v (m/s)."""
    lo, hi = box
    n = len(x)
    lines = [
        "vibrobowl grains",
        "",
        f"{n} atoms",
        "2 atom types",
        "",
        f"{lo[0]:.9g} {hi[0]:.9g} xlo xhi",
        f"{lo[1]:.9g} {hi[1]:.9g} ylo yhi",
        f"{lo[2]:.9g} {hi[2]:.9g} zlo zhi",
        "",
        "Atoms",
        "",
    ]
    lines += [
        f"{i + 1} 1 {2 * r:.9g} {density:.9g} {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}"
        for i, (r, p) in enumerate(zip(radius, x))
    ]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {u[0]:.9g} {u[1]:.9g} {u[2]:.9g} 0 0 0" for i, u in enumerate(v)]
    path.write_text("\n".join(lines) + "\n")


def motion_commands(motion, centre0, lag: float = 0.0) -> list[str]:
    """``fix move/mesh`` lines (and the variables they read) reproducing a HarmonicMotion
    q_j = a_j·cos(Ω·t + p_j), the mesh loaded at its t = 0 pose (centre c₀).

    Translations: ``viblin`` along x, y, z — LIGGGHTS moves the mesh by
    a_j·[cos(Ω·t + p_j) − cos(p_j)] from its pose at the fix's creation, the exact
    displacement. Rotations: LIGGGHTS turns the mesh each step by its movers' increments
    about their lab axes (the axes are not carried by the other rotations: measured), so
    stacked ``vibrot``s about x and y by Δφ, Δθ integrate ω = (φ̇, θ̇, 0) and drift from
    R = Rz(ψ)·Ry(θ)·Rx(φ) at the mean of its ω_z = ψ̇ − φ̇·sin θ (−43 mrad/s for the
    paper's γ = 90°, a geometric phase). So the rotations are three ``rotate/variable``
    about e_x, e_y, e_z through c₀ (carried by the translations) with the lab angular
    velocity of R(t) as equal-style variables of the simulation time, evaluated at
    ``time + lag``: LIGGGHTS' ``time`` is already the step's end when the movers read it,
    so lag = −dt/2 takes the middle of the step (measured over 8 000 steps of the paper's
    γ = 90°: vertices within 4 µm of vibrobowl's pose, 30 µm with +dt/2, 17 µm with 0;
    2 mm after 8 700 steps with stacked ``vibrot``s).
    """
    period = 2.0 * math.pi / motion.shaft_speed
    w = motion.shaft_speed
    out = []
    for j in range(3):
        a, p = motion.amplitude[j], motion.phase[j]
        if a != 0.0:
            out.append(
                f"fix mv{j} all move/mesh mesh bowl viblin axis {AXES[j]} order 1 "
                f"amplitude {a:.12g} phase {p:.12g} period {period:.12g}"
            )
    arg = f"({w:.12g}*(time+{lag:.12g}))"
    ang, rate = [], []
    for j in range(3, 6):
        a, p = motion.amplitude[j], motion.phase[j]
        ang.append(f"({a:.12g}*cos({arg}+{p:.12g}))")
        rate.append(f"({-w * a:.12g}*sin({arg}+{p:.12g}))")
    (_, t, s_), (fd, td, sd) = ang, rate
    omega = (
        f"{fd}*cos({s_})*cos({t})-{td}*sin({s_})",
        f"{fd}*sin({s_})*cos({t})+{td}*cos({s_})",
        f"{sd}-{fd}*sin({t})",
    )
    origin = " ".join(f"{v:.12g}" for v in centre0)
    for k, expr in enumerate(omega):
        out.append(f"variable wbowl{k} equal {expr}")
        out.append(
            f"fix mr{k} all move/mesh mesh bowl rotate/variable origin {origin} "
            f"axis {AXES[k]} omega v_wbowl{k}"
        )
    return out


def write_input(
    path: Path,
    *,
    materials,
    contact,
    grain_material: str,
    wall_material: str,
    dt: float,
    skin: float,
    steps: int,
    dump_every: int,
    motion,
    centre0,
    timed_from: int = 0,
    mesh_file: str = "bowl.stl",
    data_file: str = "grains.data",
    dump_file: str = "dump.grains",
    mesh_dump_step: int | None = None,
) -> None:
    """The input deck: Hertz + tangential history + EPSD2 rolling, the moving bowl, NVE;
    ``steps`` in two runs split at ``timed_from`` (the last run's "Loop time" is the timed
    window).

    ``materials`` maps names to vibrobowl Materials, ``contact(a, b)`` gives the pair's
    ContactProps (the config's ``Scenario.contact``); ``skin`` in m.
    """
    names = (grain_material, wall_material)
    mat = [materials[k] for k in names]
    for a in names:
        for b in names:
            if contact(a, b).rolling_model != "epsd2":
                raise ValueError(
                    f"contacts {a}-{b}: the peer deck models rolling_model "
                    f"epsd2 only, not {contact(a, b).rolling_model}"
                )

    def pair(key: str) -> str:
        return " ".join(f"{getattr(contact(a, b), key):.9g}" for a in names for b in names)

    lines = [
        "# written by vibrobowl benchmarks/peer_liggghts/peer.py",
        "atom_style granular",
        "atom_modify map array",
        "boundary f f f",
        "newton off",
        "communicate single vel yes",
        "units si",
        f"read_data {data_file}",
        f"neighbor {skin:.9g} bin",
        "neigh_modify delay 0",
        "fix m1 all property/global youngsModulus peratomtype "
        + " ".join(f"{m.youngs_modulus:.9g}" for m in mat),
        "fix m2 all property/global poissonsRatio peratomtype "
        + " ".join(f"{m.poisson_ratio:.9g}" for m in mat),
        "fix m3 all property/global coefficientRestitution peratomtypepair 2 "
        f"{pair('restitution')}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 2 {pair('friction')}",
        "fix m5 all property/global coefficientRollingFriction peratomtypepair 2 "
        + pair("rolling_friction"),
        "pair_style gran model hertz tangential history rolling_friction epsd2",
        "pair_coeff * *",
        f"timestep {dt:.12g}",
        "fix grav all gravity 9.81 vector 0.0 0.0 -1.0",
        f"fix bowl all mesh/surface file {mesh_file} type 2",
        "fix wall all wall/gran model hertz tangential history rolling_friction epsd2 "
        "mesh n_meshes 1 meshes bowl",
        *motion_commands(motion, centre0, lag=-0.5 * dt),
        "fix integr all nve/sphere",
        "thermo_style custom step atoms ke",
        f"thermo {max(steps // 10, 1)}",
        "thermo_modify lost ignore norm no",
    ]
    if dump_every:
        lines += [f"dump d all custom {dump_every} {dump_file} id x y z", "dump_modify d sort id"]
    if mesh_dump_step is not None:
        lines += [f"dump dm all mesh/stl {mesh_dump_step} mesh*.stl bowl"]
    if 0 < timed_from < steps:
        lines += [f"run {timed_from}"]
    lines += [f"run {steps - timed_from if 0 < timed_from < steps else steps}"]
    path.write_text("\n".join(lines) + "\n")


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def loop_time(log: str) -> tuple[float, int, int, int]:
    """(seconds, procs, steps, atoms) of the last ``run`` in a LIGGGHTS log."""
    found = _LOOP.findall(log)
    if not found:
        raise ValueError("no 'Loop time' line in the LIGGGHTS output")
    t, p, s, a = found[-1]
    return float(t), int(p), int(s), int(a)


def read_dump(path: Path, n: int):
    """Yield (timestep, positions (n, 3)) of a ``dump custom ... id x y z`` sorted by id;
    grains lost from the box are NaN."""
    with open(path) as fh:
        while True:
            line = fh.readline()
            if not line:
                return
            if not line.startswith("ITEM: TIMESTEP"):
                continue
            step = int(fh.readline())
            fh.readline()
            count = int(fh.readline())
            for _ in range(4):
                fh.readline()  # box bounds header + 3 lines
            fh.readline()  # ITEM: ATOMS id x y z
            rows = np.loadtxt(fh, max_rows=count, ndmin=2) if count else np.zeros((0, 4))
            x = np.full((n, 3), np.nan)
            x[rows[:, 0].astype(int) - 1] = rows[:, 1:4]
            yield step, x
