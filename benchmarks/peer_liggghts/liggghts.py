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
  type pair, from the vibrobowl config's materials and contacts;
- the deck is a ``run … pre no post yes`` per stretch between samples, the samples
  (``write_dump``) between the runs: a run's "Loop time" and timing table are its stepping
  alone (:func:`write_input`, :func:`read_runs`);
- how LIGGGHTS computes — skin, bins, sorting, MPI grid and binding — is a
  :class:`Settings`, apart from the model.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

AXES = ("1 0 0", "0 1 0", "0 0 1")
# the sections of the timing table LIGGGHTS 3.8 prints after a run (Modfy with modify_timing)
SECTIONS = ("Pair", "Neigh", "Comm", "Outpt", "Modfy", "Other")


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


@dataclass(frozen=True)
class Settings:
    """LIGGGHTS's own run settings: none of them changes the model, only how it is computed.

    ``skin`` is in grain radii (``None``: vibrobowl's, ``simulation.skin``); the bin sizes
    are fractions of the neighbour cutoff 2·r_max + skin (0: LIGGGHTS's default, half the
    cutoff), so that they follow the skin. The neighbour lists are always checked
    (``check yes``: rebuilt when a grain has moved half the skin), so a larger ``every`` or
    ``delay`` can only be wrong where the log counts dangerous builds.
    """

    ranks: int = 2
    bind: str = "none"  # mpirun --bind-to: none or core
    processors: str = "* * *"  # the MPI grid (Px Py Pz); one rank has none
    skin: float | None = None
    neigh_every: int = 1
    neigh_delay: int = 0
    neigh_binsize: float = 0.0
    sort_every: int = 1000  # atom_modify sort Nfreq (0: off); LIGGGHTS's default 1000
    sort_binsize: float = 0.0

    def normal(self) -> "Settings":
        """The same run with one rank's grid written as the default (one rank has none)."""
        return replace(self, processors="* * *") if self.ranks == 1 else self

    def flags(self) -> str:
        """The settings as ``peer.py`` options (a later run can take the best found)."""
        skin = "" if self.skin is None else f"--liggghts-skin {self.skin:g} "
        return (
            f"--ranks {self.ranks} --bind {self.bind} --processors '{self.processors}' {skin}"
            f"--neigh-every {self.neigh_every} --neigh-delay {self.neigh_delay} "
            f"--neigh-binsize {self.neigh_binsize:g} --sort-every {self.sort_every} "
            f"--sort-binsize {self.sort_binsize:g}"
        )

    def label(self) -> str:
        """A short name, usable as a folder name."""
        grid = "auto" if self.processors == "* * *" else self.processors.replace(" ", "x")
        skin = "vib" if self.skin is None else f"{self.skin:g}"
        return (
            f"np{self.ranks}_{self.bind}_{grid}_skin{skin}_n{self.neigh_every}-"
            f"{self.neigh_delay}-{self.neigh_binsize:g}_sort{self.sort_every}-"
            f"{self.sort_binsize:g}"
        )

    def command(self, deck: str, log: str) -> list[str]:
        """The command line: ``liggghts`` alone for one unbound rank, else under mpirun."""
        cmd = ["liggghts", "-in", deck, "-log", log]  # (-screen none crashes it)
        if self.ranks == 1 and self.bind == "none":
            return cmd
        return [
            "mpirun",
            "--allow-run-as-root",
            "--bind-to",
            self.bind,
            "-np",
            str(self.ranks),
        ] + cmd


def segments(steps: int, samples, timed_from: int) -> list[tuple[int, int]]:
    """The deck's runs after step 0 as (first step, steps): split at every sample step and
    at ``timed_from``, so that the samples are written between runs, outside every run's
    loop time, and the runs from ``timed_from`` on are the timed window."""
    cuts = sorted({0, steps, *samples} | ({timed_from} if 0 < timed_from < steps else set()))
    return [(a, b - a) for a, b in zip(cuts, cuts[1:])]


def write_input(
    path: Path,
    *,
    materials,
    contact,
    grain_material: str,
    wall_material: str,
    dt: float,
    skin: float,
    cutoff: float,
    settings: Settings,
    motion,
    centre0,
    steps: int,
    samples,
    mesh_samples=(),
    timed_from: int = 0,
    modify_timing: bool = True,
    mesh_file: str = "bowl.stl",
    data_file: str = "grains.data",
) -> list[tuple[int, int]]:
    """The input deck: Hertz + tangential history + EPSD2 rolling, the moving bowl, NVE;
    returns its runs (:func:`segments`).

    ``materials`` maps names to vibrobowl Materials, ``contact(a, b)`` gives the pair's
    ContactProps (the config's ``Scenario.contact``); ``skin`` and ``cutoff`` (the
    neighbour cutoff, 2·r_max + skin) in m. A ``run 0`` sets the system up; then one ``run
    … pre no post yes`` per segment, each followed by ``write_dump``s where a sample step
    ends it: the grains (``dump.grains.<step>``, id x y z sorted by id) at every step of
    ``samples``, the mesh (``mesh<step>.stl``) at ``mesh_samples``. ``pre no`` continues
    the run as it was (no new neighbour lists, no sort, no force recomputation: the same
    trajectory as one ``run``, to round-off), ``post yes`` prints each run's timing table.
    ``modify_timing`` splits LIGGGHTS's "Other" into its fixes (``Modfy`` and a line per
    fix: two clock reads a fix call).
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

    s = settings.normal()
    neigh = f"neigh_modify every {s.neigh_every} delay {s.neigh_delay} check yes"
    if s.neigh_binsize:
        neigh += f" binsize {s.neigh_binsize * cutoff:.9g}"
    lines = [
        "# written by vibrobowl benchmarks/peer_liggghts/peer.py",
        "atom_style granular",
        "atom_modify map array",
        f"atom_modify sort {s.sort_every} {s.sort_binsize * cutoff:.9g}",
        "boundary f f f",
        "newton off",
        "communicate single vel yes",
        "units si",
        f"processors {s.processors}",
        f"read_data {data_file}",
        f"neighbor {skin:.9g} bin",
        neigh,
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
        "thermo 0",  # (only at each run's first and last step)
        "thermo_modify lost ignore norm no",
    ]
    if modify_timing:
        lines.append("modify_timing on")
    samples, mesh_samples = set(samples), set(mesh_samples)

    def dumps(step: int) -> list[str]:
        out = []
        if step in samples:
            out.append(
                "write_dump all custom dump.grains.* id x y z "
                'modify sort id format "%d %.15g %.15g %.15g"'
            )
        if step in mesh_samples:
            out.append("write_dump all mesh/stl mesh*.stl bowl")
        return out

    runs = segments(steps, samples, timed_from)
    lines += ["run 0 post no", *dumps(0)]
    for first, k in runs:
        lines += [f"run {k} pre no post yes", *dumps(first + k)]
    path.write_text("\n".join(lines) + "\n")
    return runs


_LOOP = re.compile(r"Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms")
_SECTION = re.compile(r"^(\w+) +time \(%\) = (\S+) \((\S+)\)", re.M)
_FIX = re.compile(r"^Fix (\S+) (\S+) time \(%\) = (\S+) \((\S+)\)", re.M)
_BUILDS = re.compile(r"Neighbor list builds = (\d+)")
_DANGER = re.compile(r"Dangerous builds = (\d+)")


def read_runs(log: str) -> list[dict]:
    """Every ``run`` of a LIGGGHTS log, in order: loop_s, procs, steps, atoms and, where
    the run printed its timing table (``post yes``), ``sections`` (name → s: Pair, Neigh,
    Comm, Outpt, Modfy with modify_timing, Other — LIGGGHTS averages each over the ranks),
    ``fixes`` ("id style" → s), ``builds`` and ``dangerous`` (neighbour list builds)."""
    marks = list(_LOOP.finditer(log))
    runs = []
    for k, m in enumerate(marks):
        block = log[m.end() : marks[k + 1].start() if k + 1 < len(marks) else len(log)]
        builds, danger = _BUILDS.search(block), _DANGER.search(block)
        runs.append(
            {
                "loop_s": float(m[1]),
                "procs": int(m[2]),
                "steps": int(m[3]),
                "atoms": int(m[4]),
                "sections": {name: float(t) for name, t, _ in _SECTION.findall(block)},
                "fixes": {f"{i} {style}": float(t) for i, style, t, _ in _FIX.findall(block)},
                "builds": int(builds[1]) if builds else 0,
                "dangerous": int(danger[1]) if danger else 0,
            }
        )
    return runs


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


def breakdown_columns() -> list[tuple]:
    """``common.emit`` columns of a run's timing: its loop time and each section's and the
    movers' (the ``move/mesh`` fixes, part of Modfy) seconds and share of it, from a row's
    ``wall_s``, ``breakdown_s`` (section → s) and ``movers_s``."""

    def share(t, r) -> str:
        return "–" if t is None else f"{t:.2f} ({100 * t / r['wall_s']:.0f}%)"

    def section(name):
        return lambda r: share(r["breakdown_s"].get(name), r)

    return (
        [("loop s", 8, lambda r: f"{r['wall_s']:.2f}")]
        + [(name, 12, section(name)) for name in SECTIONS]
        + [("movers", 12, lambda r: share(r["movers_s"], r))]
    )
