"""What a run will take, from the scenario alone, before anything is allocated: the grains,
faces, grid cells and snapshots it will hold (their memory against this machine's), the
time step and the steps, and a rough wall time.

:func:`check` refuses a run that cannot fit in memory or that asks for an absurd number of
steps, with the figures, as a :class:`~vibrobowl.errors.ModelError` (exit status 2). A run
checks twice: from the scenario before the bowl motion is solved
(:func:`vibrobowl.stages.fill`), and with the bowl mesh and the parts' spheres as built,
before Taichi starts and the grains are placed (:func:`vibrobowl.dem.setup.media_in_bowl`).

The bytes a particle takes are the Taichi fields' sizes as built (measured with
``benchmarks/bench_dem_bed.py``'s ``field_bytes`` on this code, 2 000 and 20 000 grains,
the default bowl and at 112 128 faces): a base, plus each neighbour slot and each wall
slot; a face 242 bytes in either precision; a broad-phase grid cell three int32. On top,
the snapshots the results keep (position and velocity in f32 per grain) and Taichi's
runtime with the program's own (~0.3–0.5 GB resident at 2 000 grains).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from .config import Scenario
from .errors import ModelError

# bytes per particle: base + per neighbour slot · slots + per wall slot · wall slots
# (the base with the wall face list's 25 bytes added by their sizes: an i8 count and
# kernels.walls.WALL_LIST int32 face ids a particle)
_PARTICLE_BYTES = {"f32": (386, 97, 56), "f64": (502, 177, 84)}
FACE_BYTES = 242
CELL_BYTES = 12  # count, start and cursor per broad-phase cell (int32 each)
RASTER_BYTES = 4  # the footprint raster's floor, f32 a cell (geometry.footprint)
SNAPSHOT_BYTES = 24  # position and velocity in f32, per grain and snapshot
# a face of the parts' maps: its N_MAP f64 sums (vibrobowl.kernels.maps, the state's
# part_face), in either precision
PART_FACE_BYTES = 7 * 8
# the least rows for clumps of a run's model: a few hundred bytes a row, and runs of 1 to 16
# parts share their kernels (on one thread: dem.model.SERIAL_CLUMPS_BELOW), and the parts'
# maps have room for as many of the largest part
SPARE_CLUMPS = 16
RUNTIME_BYTES = 500 * 2**20  # Taichi's runtime and the program's own, resident
# More steps than this is no run of this tool (10⁹ steps are 10⁴ s of simulated time at
# the default grains' 10 µs): a duration or a time step mistyped by orders of magnitude.
MAX_STEPS = 10**9
# For the printed wall time only: quick.yaml (2 000 grains, three parts) ran 3.9 M
# particle-steps/s on 2 cores (docs/run.md), the bare bed 7–15 M (benchmarks/HISTORY.md)
RATE = 4e6  # particle-steps/s
LONG = 600.0  # s: a run estimated longer than this says so before it starts
# The run-up from rest (motion.mode: startup, or coupled from rest, whose unloaded
# reference it is) is solved over the whole vibration before the DEM starts: DOP853's dense
# output, at least 24 steps a revolution (dynamics.startup) of 7 × 14 f64 coefficients, and
# the 32 samples a revolution of its history (16 f64 each) — bytes a shaft revolution
ODE_BYTES_PER_REVOLUTION = 24 * (7 * 14 + 1) * 8 + 32 * 16 * 8
# and the solve's time a simulated second (benchmarks/bench_dynamics.py: 0.64 s for 3 s)
ODE_SECONDS_PER_SECOND = 0.21
# the energy maps' arrays of toroidal × poloidal and toroidal × profile bins, f64
# (metrics.energy_maps.torus_map and profile_map, and their results)
MAP_BYTES_PER_BIN = 4 * 8


@dataclass(frozen=True)
class Estimate:
    """A run's size: ``members`` the parts' spheres (an upper bound before the parts are
    built), ``steps`` those of settling (at most ``settle_time``) and vibrating."""

    grains: int
    members: int
    faces: int
    cells: int  # of the broad-phase grid
    raster: int  # cells of the footprint raster
    snapshots: int
    time_step: float  # s
    steps: int
    bytes: int
    particle_bytes: int  # per particle (grain or member sphere)
    map_bins: int = 0  # of the energy maps (output.energy_map: torus and profile)
    ode_time: float = 0.0  # s of run-up from rest solved before the DEM starts
    ode_bytes: int = 0
    rows: int = 0  # the per-particle fields' length (rows_for), ≥ grains + members
    part_faces: int = 0  # rows of the parts' face maps (spare_rows; 0 before the parts are built)

    @property
    def particle_steps(self) -> int:
        return (self.grains + self.members) * self.steps

    @property
    def wall_time(self) -> float:
        """Rough wall time, s, at :data:`RATE`, and the run-up's solve."""
        return self.particle_steps / RATE + self.ode_time * ODE_SECONDS_PER_SECOND

    def figures(self) -> str:
        """The estimate in words (for the messages)."""
        return (
            f"{self.grains + self.members:,} particles in fields for {self.rows:,} × "
            f"{self.particle_bytes:,} B, "
            f"{self.faces:,} faces × {FACE_BYTES} B, {self.cells:,} grid cells × "
            f"{CELL_BYTES} B, {self.raster:,} raster cells × {RASTER_BYTES} B, "
            f"{self.snapshots:,} snapshots of {self.grains:,} grains × "
            f"{SNAPSHOT_BYTES} B, energy maps of {self.map_bins:,} bins × "
            f"{MAP_BYTES_PER_BIN} B, "
            + (
                f"the parts' maps of {self.part_faces:,} faces × {PART_FACE_BYTES} B, "
                if self.part_faces
                else ""
            )
            + (
                f"the run-up's solution over {self.ode_time:.3g} s ({size_words(self.ode_bytes)}), "
                if self.ode_time
                else ""
            )
            + f"and the runtime's {size_words(RUNTIME_BYTES)}"
        )


# a sweep's case: the counts of the largest case of its shape, whose rows its model takes
# (vibrobowl.sweep, vibrobowl.dem.setup.rows_as), as JSON
ROWS_AS_ENV = "VIBROBOWL_ROWS_AS"


def rows_for(n: int) -> int:
    """The rows a run's model of ``n`` particles gets: the least 2^k or 3·2^k that is at
    least n (less than 1.5 times n), so that runs of nearby counts — the cases of a sweep
    over the fill, say — share their compiled kernels, in one process and in Taichi's
    cache on disk."""
    k = 1 << (max(int(n), 1) - 1).bit_length()  # the next power of two ≥ n
    return k * 3 // 4 if k >= 4 and k * 3 // 4 >= n else k


def list_skin(skin: float, smallest_radius: float) -> float:
    """The neighbour lists' skin (m): ``simulation.skin`` (in units of the smallest grain's
    radius) times ``smallest_radius`` (m). The model's (``dem.setup.model_options``), the
    size estimate's and a sweep's order of its cases (``vibrobowl.worker.shape``)."""
    return skin * smallest_radius


def grid_cell(largest_radius: float, skin: float) -> float:
    """The broad-phase grid's cell (m) for free grains of ``largest_radius`` and a list
    skin of ``skin`` (m): a pair within reach lies in neighbouring cells. The model's grid
    (``Model.build``) and a sweep's order of its cases (the smaller the cell, the longer
    the grids: ``vibrobowl.worker.shape``) take it from here."""
    return 2.0 * largest_radius + skin


# the material-pair tables' least rows (material_rows_for)
MATERIAL_ROWS = 4


def material_rows_for(materials: int) -> int:
    """The rows of a model's material-pair tables: ``materials`` rounded up to
    MATERIAL_ROWS·2^k, so that models of one to four materials (the default config has
    three, a box bed one) share the kernels that compile the tables' size in; the rows past
    the materials are never read."""
    rows = MATERIAL_ROWS
    while rows < materials:
        rows *= 2
    return rows


def spare_rows(n: int, clumps: int, largest_faces: int) -> tuple[int, int, int]:
    """The rows of a run's model (``Model.build``'s ``spare``) of ``n`` particles and
    ``clumps`` parts whose largest has ``largest_faces`` map faces: for the particles
    (:func:`rows_for`), the clumps (as many, but at least SPARE_CLUMPS; none without parts)
    and the faces of the parts' maps (room for that many clumps of the largest part), so
    that runs of other numbers of parts of the same shapes share their kernels too."""
    clump_rows = max(rows_for(clumps), SPARE_CLUMPS) if clumps else 0
    return rows_for(n), clump_rows, clump_rows * int(largest_faces)


def size_words(n: float) -> str:
    """``n`` bytes in the largest unit that makes sense (KB, MB, GB, TB)."""
    for unit, scale in (("TB", 2**40), ("GB", 2**30), ("MB", 2**20)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 2**10:.3g} KB"


def duration_words(seconds: float) -> str:
    """``seconds`` as the largest unit that makes sense (s, min, h, days, years)."""
    for unit, scale in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= 2 * scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.3g} s"


def machine_memory() -> int | None:
    """This machine's physical memory in bytes (the smaller of it and a cgroup's limit, where
    one is set), or None where the system does not say."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = None
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            limit = fh.read().strip()
        if limit.isdigit() and (total is None or int(limit) < total):
            total = int(limit)
    except OSError:
        pass
    return total if total and total > 0 else None


def _parametric_faces(scenario: Scenario) -> int:
    """Faces of the parametric bowl (an upper bound: the column top's fan loses a ring)."""
    bowl = scenario.bowl
    a, h, n = bowl.tube_radius, bowl.rim_height, bowl.resolution.poloidal
    seg = math.pi * a / n  # as geometry.bowl.profile
    points = n + 1 + (2 * max(math.ceil(h / seg), 1) if h > 0 else 0)
    if bowl.central_column:
        top = bowl.column_height
        above = top - bowl.center_height - h
        points += 1 + (max(math.ceil(above / seg), 1) if above > 0 else 0)
    return 2 * (points - 1) * bowl.resolution.toroidal


def _parametric_bounds(scenario: Scenario):
    bowl = scenario.bowl
    outer = bowl.mean_radius + bowl.tube_radius
    top = bowl.center_height + bowl.rim_height
    if bowl.central_column:
        top = max(top, bowl.column_height)
    return (-outer, -outer, bowl.center_height - bowl.tube_radius), (outer, outer, top)


def estimate(scenario: Scenario, count: int | None = None, mesh=None, templates=None):
    """The :class:`Estimate` of a run of ``scenario`` (``count``: the media amount, as
    :func:`vibrobowl.simulate.run` takes it). ``mesh`` (the bowl's trimesh) and
    ``templates`` (the parts', :func:`vibrobowl.dem.setup.part_templates`) once built; before,
    the parametric bowl's faces and bounds (none for a ``bowl.mesh`` file) and at most
    ``parts[].fill.max_spheres`` spheres a part, the time step from the grains alone."""
    from .dem.materials import rayleigh_time
    from .dem.packing import fill_count
    from .geometry.footprint import _MAX_CELLS

    sim, media, bowl = scenario.simulation, scenario.media, scenario.bowl
    grains = fill_count(bowl, media) if count is None else int(count)
    radius = media.radius
    r_min, r_max = (radius, radius) if isinstance(radius, float) else (radius.min, radius.max)
    pairs = {(float(r_min), media.material)}
    if templates is None:
        members = sum(g.count * g.fill.max_spheres for g in scenario.parts)
    else:
        members = sum(g.count * len(t.radii) for g, t in zip(scenario.parts, templates))
        pairs |= {(float(t.radii.min()), g.material) for g, t in zip(scenario.parts, templates)}
    if sim.time_step == "auto":
        times = [rayleigh_time(r, scenario.materials[m]) for r, m in pairs]
        dt = sim.rayleigh_fraction * min(times)
    else:
        dt = float(sim.time_step)
    steps = math.ceil((sim.settle_time + sim.longest) / dt)  # (until_steady: at most)
    if mesh is not None:
        if len(mesh.faces) == 0:
            raise ModelError("the bowl's wall mesh has no faces left (check bowl.resolution)")
        faces, (lo, hi) = len(mesh.faces), mesh.bounds
    elif bowl.mesh is None:
        faces, (lo, hi) = _parametric_faces(scenario), _parametric_bounds(scenario)
    else:
        faces, (lo, hi) = 0, _parametric_bounds(scenario)  # (the channel the grains fill)
    # the broad-phase grid of dem.model.Model.build over the domain of dem.setup.media_in_bowl
    r_small = min([r_min] + ([] if templates is None else [r for r, _ in pairs]))
    cell = grid_cell(r_max, list_skin(sim.skin, r_small))
    cells = 1
    for d in range(3):
        span = float(hi[d]) - float(lo[d]) + 2.0 * r_max + (bowl.tube_radius if d == 2 else 0)
        cells *= max(math.ceil(span / cell), 1)
    # the footprint raster at a quarter of the smallest radius, at most _MAX_CELLS a side
    span = max(float(hi[0]) - float(lo[0]), float(hi[1]) - float(lo[1]))
    pixel = max(0.25 * r_small, span / (_MAX_CELLS - 4))
    side = math.ceil(span / pixel + 4.0) + 1
    raster = side**2
    snapshots = math.floor(sim.longest / scenario.output.snapshot_interval) + 1
    base, per_slot, per_wall = _PARTICLE_BYTES[sim.precision]
    particle = base + per_slot * sim.neighbor_slots + per_wall * sim.wall_slots
    emap = scenario.output.energy_map
    bins = emap.toroidal_bins * (emap.poloidal_bins + emap.profile_bins)  # (both maps)
    motion = scenario.motion
    run_up = motion.mode == "startup" or (motion.mode == "coupled" and motion.start == "rest")
    ode_time = sim.longest + 1e-3 if run_up else 0.0  # (stages.fill solves that far)
    revolutions = ode_time * scenario.machine.drive.synchronous_speed / (2.0 * math.pi)
    ode_bytes = math.ceil(revolutions * ODE_BYTES_PER_REVOLUTION)
    # (the fields' lengths, as dem.setup builds them; the parts' faces once they are built)
    parts = sum(g.count for g in scenario.parts)
    used = [t for g, t in zip(scenario.parts, templates or ()) if g.count]
    largest = max((len(t.faces.triangles) for t in used if t.faces is not None), default=0)
    rows, _, part_faces = spare_rows(grains + members, parts, largest)
    total = (
        rows * particle
        + part_faces * PART_FACE_BYTES
        # (the mesh's and the grid's fields are as long as their need rounded up as the
        # rows are: dem.model._rounded)
        + (rows_for(faces) if faces else 0) * FACE_BYTES
        + rows_for(cells) * CELL_BYTES
        + rows_for(side) ** 2 * RASTER_BYTES
        + snapshots * grains * SNAPSHOT_BYTES
        + bins * MAP_BYTES_PER_BIN
        + ode_bytes
        + RUNTIME_BYTES
    )
    return Estimate(
        grains,
        members,
        faces,
        cells,
        raster,
        snapshots,
        dt,
        steps,
        total,
        particle,
        bins,
        ode_time,
        ode_bytes,
        rows,
        part_faces,
    )


def check(est: Estimate, memory: int | None = None) -> Estimate:
    """``est`` if the run fits: at most :data:`MAX_STEPS` steps, and its bytes within
    ``memory`` (default: :func:`machine_memory`); else a :class:`ModelError` with the
    figures and what to change."""
    if est.steps > MAX_STEPS:
        raise ModelError(
            f"the run would take {est.steps:.3g} steps of {est.time_step:.3g} s "
            f"(simulation.settle_time + simulation.duration, or until_steady.max_duration, "
            f"over the time step), more than "
            f"{MAX_STEPS:.0e}; about {duration_words(est.wall_time)} of computing. Lower "
            f"simulation.duration, or raise simulation.time_step or the grains' radius"
        )
    memory = machine_memory() if memory is None else memory
    if memory is not None and est.bytes > memory:
        raise ModelError(
            f"the run needs about {size_words(est.bytes)} of memory, more than this machine's "
            f"{size_words(memory)}: {est.figures()}. Lower media.count (or media.fill_level), "
            f"raise media.radius, or coarsen bowl.resolution (or output.energy_map)"
        )
    return est
