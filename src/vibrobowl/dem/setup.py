"""From a scenario's ``simulation`` section to a running DEM: Taichi, time step, options."""

from __future__ import annotations

import numpy as np

from ..config import Material, Simulation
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
