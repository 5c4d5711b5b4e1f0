"""The end-to-end DEM run of a scenario: fill, settle, vibrate, measure.

Stages:

1. **fill** — ``media.count`` grains (or ``media.fill_level`` of the channel) on a lattice in
   the bowl, placed where the motion has the bowl at t = 0 (:func:`dem.setup.media_in_bowl`);
2. **settle** — the bowl held in that pose, for at most ``simulation.settle_time``, ending
   early once the translational kinetic energy is below 1e-6 of Σ m·g·r;
3. **vibrate** — ``simulation.duration`` of the bowl motion (``motion.mode``), the metrics
   over the window from ``simulation.measure_from``.

Metrics: the media's toroidal and poloidal circulation rates (body frame,
:mod:`vibrobowl.metrics.circulation`), sampled every ``_SAMPLES_PER_CYCLE``-th of a shaft
revolution; the energy dissipated on each bowl face over the window, its torus map (J/m²)
and uniformity (:mod:`vibrobowl.metrics.energy_maps`); the energy balance of the vibration.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import Scenario

# Circulation samples per shaft revolution: well below the half-turn a grain may move between
# two samples, and enough for a least-squares rate over a window of tenths of a second.
_SAMPLES_PER_CYCLE = 4
# Settled: translational kinetic energy below this fraction of Σ m·g·r.
_SETTLED = 1e-6
# Settling runs in chunks of this many seconds between checks.
_SETTLE_CHUNK = 0.01


@dataclass
class RunResult:
    """What a run measured (SI units); ``summary`` is the JSON contract of ``vibrobowl run``."""

    summary: dict
    time: np.ndarray  # (k,) s since the vibration started, circulation samples
    toroidal: np.ndarray  # (k,) rad, media's mean unwrapped toroidal angle
    poloidal: np.ndarray  # (k,) rad, mean unwrapped poloidal angle
    vertices: np.ndarray  # (V, 3) m, bowl mesh, body frame
    faces: np.ndarray  # (F, 3)
    wall_energy: np.ndarray  # (F, 3) J over the window: normal, tangential, rolling
    torus_energy: np.ndarray  # (toroidal_bins, poloidal_bins) J/m² (NaN: no face)
    positions: np.ndarray  # (n, 3) m, lab frame, at the end
    velocities: np.ndarray  # (n, 3) m/s
    radii: np.ndarray  # (n,) m
    extra: dict = field(default_factory=dict)


def run(scenario: Scenario, base: Path | None = None, count: int | None = None,
        progress=None) -> RunResult:
    """Run ``scenario`` (``bowl.mesh`` relative to ``base``; ``count`` overrides the media
    amount). ``progress(stage, simulated_s, total_s, particle_steps_per_s)`` is called
    between chunks, if given."""
    from .dem.engine import Engine
    from .dem.setup import media_in_bowl
    from .dynamics import HeldMotion, solve
    from .kernels.broadphase import STATUS_ESCAPED
    from .metrics.circulation import Circulation
    from .metrics.energy_maps import torus_map, uniformity

    started = time.perf_counter()
    sim, bowl = scenario.simulation, scenario.bowl
    motion = solve(scenario, t_end=sim.duration * (1 + 1e-9) + 1e-6)
    model, state, dt, mesh = media_in_bowl(scenario, base, count, motion=motion)
    n = model.n
    eng = Engine(model, state, dt, HeldMotion.at(motion, 0.0))
    mass = model.mass_np
    weight = float(np.sum(mass * 9.81 * model.radius.to_numpy()))

    settled = 0.0
    chunk = max(int(round(_SETTLE_CHUNK / dt)), 1)
    while settled < sim.settle_time - 0.5 * dt:
        steps = min(chunk, max(int(round((sim.settle_time - settled) / dt)), 1))
        eng.run(steps)
        settled += steps * dt
        if progress:
            progress("settle", settled, sim.settle_time, None)
        v = eng.state.v.to_numpy()
        if 0.5 * np.sum(mass * np.sum(v * v, axis=1)) < _SETTLED * weight:
            break
    eng.set_motion(motion, 0.0)

    circ = Circulation(bowl.mean_radius, bowl.center_height)
    period = 2.0 * math.pi / motion.shaft_speed if motion.shaft_speed > 0 else 0.05
    every = max(int(round(period / _SAMPLES_PER_CYCLE / dt)), 1)
    total = int(round(sim.duration / dt))
    window = int(round(sim.measure_from / dt))

    def sample():
        c, rot, _, _ = motion.frames(eng.time)
        body = (eng.state.x.to_numpy() - c) @ rot
        circ.sample(eng.time, body, keep=eng.state.status.to_numpy() != STATUS_ESCAPED)

    sample()
    e_start = eng.energies()
    wall_before = None
    vib_time = 0.0
    done = 0
    while done < total:
        steps = min(every, total - done)
        if wall_before is None and done + steps > window:
            steps = max(window - done, 0) or steps
        if wall_before is None and done >= window:
            wall_before = eng.wall_energy()
        t0 = time.perf_counter()
        eng.run(steps)
        vib_time += time.perf_counter() - t0
        done += steps
        sample()
        if progress:
            progress("vibrate", done * dt, total * dt, n * done / max(vib_time, 1e-12))
    if wall_before is None:
        wall_before = eng.wall_energy()
    e_end = eng.energies()
    planes = model.n_planes
    wall = (eng.wall_energy() - wall_before)[planes:planes + model.n_faces]

    tor, pol = circ.rates(since=sim.measure_from)
    per_face = wall.sum(axis=1)
    cfg = scenario.output.energy_map
    density, _ = torus_map(mesh.triangles_center, mesh.area_faces, per_face, bowl.mean_radius,
                           bowl.center_height, cfg.toroidal_bins, cfg.poloidal_bins)
    stats = uniformity(per_face, mesh.area_faces) if per_face.sum() > 0 else {"cov": math.nan}
    work = e_end["wall_work"] - e_start["wall_work"]
    imbalance = e_end["total"] - e_start["total"]
    summary = {
        "circulation_rate_rad_s": tor,
        "circulation_speed_mm_s": 1e3 * tor * bowl.mean_radius,
        "poloidal_rate_rad_s": pol,
        "part_circulation_rate_rad_s": None,
        "media_count": n,
        "part_count": 0,
        "lost_particles": eng.lost,
        "simulated_time_s": eng.steps * dt,
        "steps": eng.steps,
        "time_step_s": dt,
        "wall_time_s": time.perf_counter() - started,
        "particle_steps_per_s": n * total / vib_time if vib_time > 0 else None,
        "wall_energy_J": float(per_face.sum()),
        "part_energy_J": 0.0,
        "wall_energy_cov": None if math.isnan(stats["cov"]) else stats["cov"],
        "part_energy_cov": None,
        "energy_balance_error": abs(imbalance) / work if work > 0 else None,
        "output": None,
    }
    return RunResult(summary, np.asarray(circ.times), np.asarray(circ.toroidal),
                     np.asarray(circ.poloidal), np.asarray(mesh.vertices),
                     np.asarray(mesh.faces), wall, density, eng.state.x.to_numpy(),
                     eng.state.v.to_numpy(), model.radius.to_numpy(),
                     extra={"settle_time_s": settled})
