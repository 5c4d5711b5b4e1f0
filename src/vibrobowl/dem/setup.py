"""From a scenario to a running DEM: Taichi, time step, options, the media in the bowl."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import Material, Scenario, Simulation
from ..kernels import runtime
from .materials import auto_time_step


def start(simulation: Simulation):
    """Start Taichi as ``simulation`` says (arch, threads — 0 = all cores —, precision,
    seed); returns the real type. The seed also seeds :func:`rng`."""
    return runtime.init(arch=simulation.arch, threads=simulation.threads,
                        precision=simulation.precision, seed=simulation.seed)


def time_step(simulation: Simulation, radius, material, materials: dict[str, Material]) -> float:
    """``simulation.time_step`` in s, or ``rayleigh_fraction`` × the smallest Rayleigh time."""
    if simulation.time_step != "auto":
        return float(simulation.time_step)
    return auto_time_step(np.asarray(radius), list(material), materials,
                          simulation.rayleigh_fraction)


def model_options(simulation: Simulation, radius) -> dict:
    """Keyword arguments of :meth:`vibrobowl.dem.model.Model.build` from ``simulation``."""
    return {"skin": simulation.skin * float(np.min(radius)), "slots": simulation.neighbor_slots,
            "wall_slots": simulation.wall_slots}


def media_in_bowl(scenario: Scenario, base: Path | None = None, count: int | None = None,
                  motion=None, t: float = 0.0):
    """The media of ``scenario`` placed in its bowl, ready to settle.

    Starts Taichi; builds the bowl mesh (``bowl.mesh`` relative to ``base``) and checks
    that the channel holds the media; draws the radii and lattice places from
    ``simulation.seed``. ``count`` overrides ``media.count``/``fill_level``. The grains are
    placed in the bowl where ``motion`` (a BowlMotion; default: at rest) has it at time
    ``t`` (s) — the lattice leaves a gap of 0.08 radii to the wall, less than the bowl's
    steady displacement.

    Returns (model, state, time step in s, bowl mesh).
    """
    from ..geometry.bowl import bowl_mesh, check_capacity
    from .materials import scenario_tables
    from .model import Model
    from .packing import fill_channel, fill_count, media_radii
    from .state import State

    sim, bowl, media = scenario.simulation, scenario.bowl, scenario.media
    n = fill_count(bowl, media) if count is None else int(count)
    check_capacity(bowl, media.model_copy(update={"count": n, "fill_level": None}))
    mesh = bowl_mesh(bowl, base)
    fp = start(sim)
    rng = np.random.default_rng(sim.seed)
    radius = media_radii(media, n, rng)
    x = fill_channel(bowl, radius, rng)
    if motion is not None:
        centre, rot = motion.pose(float(t))
        x = centre + x @ rot.T
    r_max = float(radius.max())
    lo, hi = mesh.bounds[0] - r_max, mesh.bounds[1] + r_max
    hi[2] += bowl.tube_radius  # head room for grains thrown above the rims
    model = Model.build(radius, scenario.materials[media.material].density, media.material,
                        scenario_tables(scenario), gravity=(0.0, 0.0, -9.81), domain=(lo, hi),
                        fp=fp, mesh=mesh, mesh_material=bowl.material,
                        **model_options(sim, radius))
    state = State(model)
    state.set(x, np.zeros_like(x), np.zeros_like(x))
    dt = time_step(sim, radius, [media.material] * n, scenario.materials)
    return model, state, dt, mesh
