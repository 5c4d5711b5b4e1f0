"""From a scenario to a running DEM: Taichi, time step, options, the media in the bowl."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..budget import list_skin
from ..config import Material, Scenario, Simulation
from ..kernels import runtime
from ..kernels.awake import cases_at_once
from .materials import auto_time_step


def start(simulation: Simulation):
    """Start Taichi as ``simulation`` says (arch, threads — 0 = all cores —, precision,
    seed, keep_awake); returns the real type. The seed also seeds :func:`rng`."""
    return runtime.init(
        arch=simulation.arch,
        threads=simulation.threads,
        precision=simulation.precision,
        seed=simulation.seed,
        keep_awake=simulation.keep_awake,
    )


def time_step(simulation: Simulation, radius, material, materials: dict[str, Material]) -> float:
    """``simulation.time_step`` in s, or ``rayleigh_fraction`` × the smallest Rayleigh time."""
    if simulation.time_step != "auto":
        return float(simulation.time_step)
    return auto_time_step(
        np.asarray(radius), list(material), materials, simulation.rayleigh_fraction
    )


def model_options(simulation: Simulation, radius) -> dict:
    """Keyword arguments of :meth:`vibrobowl.dem.model.Model.build` from ``simulation``."""
    return {
        "skin": list_skin(simulation.skin, float(np.min(radius))),
        "slots": simulation.neighbor_slots,
        "wall_slots": simulation.wall_slots,
        "max_overlap": simulation.max_overlap,
    }


@dataclass(frozen=True)
class Parts:
    """The parts of a run: one template per config group, and per clump of the model (in
    order) the group it belongs to."""

    templates: tuple  # vibrobowl.geometry.parts.PartTemplate per parts[] group
    group: np.ndarray  # (clumps,) int

    @property
    def count(self) -> int:
        return len(self.group)


# the most rows a sweep's case takes for the largest case of its shape, over its own
# (configs/fill_study.yaml's fill levels span 8×, its grains alone 8.005×): beyond, a case
# far smaller than the largest (or than one too large to run at all) keeps to its own
ROWS_AS_MAX_FACTOR = 10


def rows_as(
    counts: str, bowl, media, channel, templates, own=None, at_once: int = 1
) -> bool | tuple[int, int]:
    """``Model.build``'s ``spare`` for a run: True (rows to spare for its own counts), or
    (particles, clumps) of ``counts`` — JSON of ``{"media": {"count": …, "fill_level": …},
    "parts": [a count a parts group]}``, a sweep's largest case of this run's shape — so
    that the sweep's cases of one shape build models of one shape (each served by the one
    before in a case worker, each found in Taichi's cache on disk by a fresh one). Not
    used for counts that do not fit this run (another number of part groups), nor, given
    the run's own :class:`vibrobowl.budget.Estimate` ``own``, for more than
    :data:`ROWS_AS_MAX_FACTOR` times its particles or for rows whose memory ``at_once``
    such runs at once would not find on this machine."""
    from .. import budget
    from .packing import fill_count

    try:  # (a hint of the sweep's, for speed alone: one that does not read is not used)
        c = json.loads(counts)
        parts = [int(k) for k in c["parts"]]
        hint = media.model_copy(update={k: c["media"][k] for k in ("count", "fill_level")})
        grains = fill_count(bowl, hint, channel)
    except (ValueError, TypeError, KeyError, AttributeError):
        return True
    if len(parts) != len(templates):
        return True
    wanted = grains + sum(k * len(t.radii) for k, t in zip(parts, templates))
    if own is not None:
        mine = own.grains + own.members
        if wanted > ROWS_AS_MAX_FACTOR * mine:
            return True
        extra = max(budget.rows_for(wanted) - own.rows, 0) * own.particle_bytes
        memory = budget.machine_memory()
        if memory is not None and (own.bytes + extra) * max(at_once, 1) > memory:
            return True
    return wanted, sum(parts)


def part_templates(scenario: Scenario, base: Path | None = None) -> tuple:
    """A :class:`~vibrobowl.geometry.parts.PartTemplate` per ``parts[]`` group."""
    from ..geometry.parts import group_template

    return tuple(
        group_template(g, scenario.materials[g.material].density, base, f"parts.{k}")
        for k, g in enumerate(scenario.parts)
    )


def media_in_bowl(
    scenario: Scenario,
    base: Path | None = None,
    count: int | None = None,
    motion=None,
    t: float = 0.0,
    sag: float | None = None,
):
    """The media and parts of ``scenario`` placed in its bowl, ready to settle.

    Starts Taichi; builds the bowl mesh (``bowl.mesh`` relative to ``base``) and checks
    that the channel holds the media; builds the parts (sphere clumps of their meshes) and
    lays them at the bottom of the channel (:func:`.packing.place_parts`); draws the radii
    and lattice places from ``simulation.seed``. ``count`` overrides
    ``media.count``/``fill_level``. Everything is placed in the bowl where ``motion`` (a
    BowlMotion; default: at rest) has it at time ``t`` (s) — the lattice leaves a gap of
    0.08 radii to the wall, less than the bowl's steady displacement. With ``sag`` (a
    vertical stiffness, N/m) the bowl is lowered by the charge's weight ÷ ``sag`` besides
    (where a suspension carrying the charge settles).

    Returns (model, state, time step in s, bowl mesh); ``model.parts`` is a :class:`Parts`.
    """
    from .. import budget
    from ..geometry.bowl import bowl_mesh, check_capacity
    from ..geometry.channel import channel_of
    from .materials import scenario_tables
    from .model import ClumpSpec, Model
    from .packing import check_clear_of_wall, fill_channel, fill_count, media_radii, place_parts
    from .state import State, matrix_quaternion, quaternion_matrix

    sim, bowl, media = scenario.simulation, scenario.bowl, scenario.media
    if bowl.mesh is None:
        channel = None  # (the parametric fill, from the keys)
        n = fill_count(bowl, media) if count is None else int(count)
        check_capacity(bowl, media.model_copy(update={"count": n, "fill_level": None}))
        mesh = bowl_mesh(bowl, base)
    else:
        mesh = bowl_mesh(bowl, base)
        channel = channel_of(bowl, mesh)  # (the channel derived from the mesh)
        n = fill_count(bowl, media, channel) if count is None else int(count)
        check_capacity(bowl, media.model_copy(update={"count": n, "fill_level": None}), channel)
    templates = part_templates(scenario, base)
    est = budget.check(budget.estimate(scenario, n, mesh, templates))  # as built, before Taichi
    fp = start(sim)
    rng = np.random.default_rng(sim.seed)
    counts = [g.count for g in scenario.parts]
    group, centres, quats = place_parts(bowl, templates, counts, rng, channel)
    rots = quaternion_matrix(quats) if len(group) else np.zeros((0, 3, 3))
    member_x = [centres[c] + templates[k].centers @ rots[c].T for c, k in enumerate(group)]
    member_r = [templates[k].radii for k in group]
    exclude = (np.concatenate(member_x), np.concatenate(member_r)) if len(group) else None
    radius = media_radii(media, n, rng)
    x = fill_channel(bowl, radius, rng, exclude, channel)
    check_clear_of_wall(
        mesh,
        np.concatenate([x] + member_x),
        np.concatenate([radius] + member_r),
        sim.max_overlap,
        n,
        channel_of(bowl, mesh).source,
    )
    if sag is not None:
        from ..dynamics.motion import HeldMotion
        from .machine import sagged_pose

        charge = np.sum(scenario.materials[media.material].density * 4 / 3 * np.pi * radius**3)
        charge += sum(templates[k].mass for k in group)
        held = HeldMotion.at(motion, float(t)) if motion is not None else None
        motion, t = HeldMotion(sagged_pose(held, charge, sag, scenario.machine.gravity)), 0.0
    if motion is not None:
        centre, rot = motion.pose(float(t))
        x = centre + x @ rot.T
        centres = centre + centres @ rot.T
        rots = rot[None] @ rots
        quats = matrix_quaternion(rots)
    all_r = np.concatenate([radius] + member_r)
    r_max = float(all_r.max())
    lo, hi = mesh.bounds[0] - r_max, mesh.bounds[1] + r_max
    # head room for grains thrown above the rims
    hi[2] += bowl.tube_radius if channel is None else channel.half_width
    specs = [
        ClumpSpec(
            templates[k].centers,
            templates[k].radii,
            templates[k].mass,
            templates[k].inertia,
            scenario.parts[k].material,
            templates[k].faces,
        )
        for k in group
    ]
    model = Model.build(
        radius,
        scenario.materials[media.material].density,
        media.material,
        scenario_tables(scenario),
        gravity=(0.0, 0.0, -scenario.machine.gravity),
        domain=(lo, hi),
        fp=fp,
        mesh=mesh,
        mesh_material=bowl.material,
        clumps=specs,
        parts=Parts(templates, np.asarray(group, dtype=int)),
        # (rows to spare: kernels shared with runs of nearby counts, and a sweep's case
        # with the other cases of its shape)
        spare=rows_as(
            os.environ.get(budget.ROWS_AS_ENV, ""),
            bowl,
            media,
            channel,
            templates,
            est,
            cases_at_once(),
        ),
        **model_options(sim, all_r),
    )
    state = State(model)
    zeros = np.zeros((model.n, 3))
    state.set(np.concatenate([x, zeros[n:]]), zeros, zeros)
    if len(group):
        state.set_clumps(centres, quats)
    materials = [media.material] * n + [
        scenario.parts[k].material for k in group for _ in templates[k].radii
    ]
    dt = time_step(sim, all_r, materials, scenario.materials)
    return model, state, dt, mesh
