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
and uniformity (:mod:`vibrobowl.metrics.energy_maps`); the energy balance of the vibration;
snapshots of the media every ``output.snapshot_interval`` s of vibration (at the first
circulation sample at or after each multiple).
"""

from __future__ import annotations

import json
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
    snapshot_time: np.ndarray = None  # (k,) s since the vibration started
    snapshot_position: np.ndarray = None  # (k, n, 3) m, lab frame, f32
    snapshot_velocity: np.ndarray = None  # (k, n, 3) m/s, f32
    parts: list = field(default_factory=list)  # one dict a part (:func:`_part_results`)
    extra: dict = field(default_factory=dict)


@dataclass
class _Place:
    """Where a run is: what a checkpoint holds besides the DEM state."""

    stage: str = "settle"  # settle | vibrate
    settled: float = 0.0  # s of settling done
    done: int = 0  # vibration steps done
    t_origin: float = 0.0  # the motion's time at step 0 of the engine
    e_start: dict | None = None  # energy ledger when the vibration started
    wall_before: np.ndarray | None = None  # (elements, 3) J at the window's start
    circulation: dict | None = None
    vib_time: float = 0.0  # wall s spent vibrating
    snapshots: list = field(default_factory=list)  # (t, positions, velocities)
    part_circulation: dict | None = None
    trajectory: list = field(default_factory=list)  # (t, part centres (k, 3), quaternions)
    member_before: np.ndarray | None = None  # (members, 3) J at the window's start
    energy_series: list = field(default_factory=list)  # per sample: dissipated ×3, wall work


def checkpoint_path(out: Path) -> Path:
    """The checkpoint beside results file ``out``: FILE.h5 → FILE.checkpoint.npz."""
    return Path(out).with_suffix(".checkpoint.npz")


def _identity(scenario: Scenario) -> str:
    """What a checkpoint must share with the scenario that resumes it: all but ``output``."""
    return json.dumps(scenario.model_dump(mode="json", exclude={"output"}), sort_keys=True)


def _save_checkpoint(path: Path, eng, place: _Place, scenario: Scenario) -> None:
    from .results import atomic_path

    meta = {"scenario": _identity(scenario), "stage": place.stage, "settled": place.settled, "done": place.done,
            "t_origin": place.t_origin, "e_start": place.e_start, "vib_time": place.vib_time,
            "steps": eng.steps, "circulation": place.circulation,
            "part_circulation": place.part_circulation,
            "snapshot_times": [t for t, _, _ in place.snapshots],
            "trajectory_times": [t for t, _, _ in place.trajectory],
            "energy_series": place.energy_series}
    arrays = {f"state/{k}": v for k, v in eng.state.to_numpy().items()}
    for k, (_, x, v) in enumerate(place.snapshots):
        arrays[f"snap/x{k}"], arrays[f"snap/v{k}"] = x, v
    for k, (_, x, q) in enumerate(place.trajectory):
        arrays[f"traj/x{k}"], arrays[f"traj/q{k}"] = x, q
    if place.wall_before is not None:
        arrays["wall_before"] = place.wall_before
    if place.member_before is not None:
        arrays["member_before"] = place.member_before
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=json.dumps(meta), **arrays)


def _load_checkpoint(path: Path, scenario: Scenario):
    from .errors import UserError

    try:
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            if meta["scenario"] != _identity(scenario):
                raise UserError(f"--resume: the checkpoint '{path}' was written by a different "
                                f"scenario (config or --set values); resume with the same ones")
            state = {k[6:]: data[k] for k in data.files if k.startswith("state/")}
            wall_before = data["wall_before"] if "wall_before" in data.files else None
            snapshots = [(t, data[f"snap/x{k}"], data[f"snap/v{k}"])
                         for k, t in enumerate(meta["snapshot_times"])]
            trajectory = [(t, data[f"traj/x{k}"], data[f"traj/q{k}"])
                          for k, t in enumerate(meta["trajectory_times"])]
            member_before = (data["member_before"] if "member_before" in data.files
                             else None)
    except (OSError, ValueError, KeyError) as exc:
        raise UserError(f"cannot resume from '{path}': {exc}") from None
    place = _Place(meta["stage"], meta["settled"], meta["done"], meta["t_origin"],
                   meta["e_start"], wall_before, meta["circulation"], meta["vib_time"],
                   snapshots, meta["part_circulation"], trajectory, member_before,
                   meta["energy_series"])
    return meta["steps"], state, place


def run(scenario: Scenario, base: Path | None = None, count: int | None = None,
        progress=None, checkpoint: Path | None = None, resume: bool = False) -> RunResult:
    """Run ``scenario`` (``bowl.mesh`` relative to ``base``; ``count`` overrides the media
    amount). ``progress(stage, simulated_s, total_s, particle_steps_per_s)`` is called
    between chunks, if given. With ``checkpoint`` (a path) the run saves its place there
    every ``output.checkpoint_interval`` wall seconds; ``resume`` starts from it (the same
    scenario is the caller's to ensure) and gives the result of an uninterrupted run — bit
    for bit with one thread."""
    from .dem.engine import Engine
    from .dem.setup import media_in_bowl
    from .dynamics import HeldMotion, solve
    from .errors import UserError
    from .kernels.broadphase import STATUS_ESCAPED
    from .metrics.circulation import Circulation, laps_per_minute, spiral_pitch
    from .metrics.energy_maps import torus_map, uniformity

    started = time.perf_counter()
    sim, bowl = scenario.simulation, scenario.bowl
    # (the last step may end up to half a time step past the duration: a millisecond spare)
    motion = solve(scenario, t_end=sim.duration * (1 + 1e-9) + 1e-3)
    model, state, dt, mesh = media_in_bowl(scenario, base, count, motion=motion)
    n = model.n  # particles stepped: grains and the parts' member spheres
    grains, parts = model.n_grains, model.parts
    place, steps = _Place(), 0
    if resume:
        if checkpoint is None or not Path(checkpoint).is_file():
            raise UserError(f"--resume: no checkpoint '{checkpoint}' to resume from")
        steps, saved, place = _load_checkpoint(Path(checkpoint), scenario)
        state.from_numpy(saved)
    held = HeldMotion.at(motion, 0.0)
    eng = Engine(model, state, dt, held if place.stage == "settle" else motion,
                 t0=place.t_origin, steps=steps)
    mass = model.mass_np[:grains]
    radius = model.radius.to_numpy()
    part_mass = model.clump_mass_np
    part_size = np.array([t.radii.max() for t in parts.templates])[parts.group] if (
        parts.count) else np.zeros(0)
    weight = float(np.sum(mass * 9.81 * radius[:grains]) + np.sum(part_mass * 9.81 * part_size))
    last_save = time.perf_counter()

    def save_if_due():
        nonlocal last_save
        if checkpoint is not None and time.perf_counter() - last_save >= (
                scenario.output.checkpoint_interval):
            place.t_origin = eng.time_origin
            place.circulation = circ.to_dict() if place.stage == "vibrate" else None
            place.part_circulation = (part_circ.to_dict() if place.stage == "vibrate"
                                      else None)
            _save_checkpoint(Path(checkpoint), eng, place, scenario)
            last_save = time.perf_counter()

    circ = Circulation(bowl.mean_radius, bowl.center_height)
    part_circ = Circulation(bowl.mean_radius, bowl.center_height)
    if place.stage == "settle":
        chunk = max(int(round(_SETTLE_CHUNK / dt)), 1)
        while place.settled < sim.settle_time - 0.5 * dt:
            steps = min(chunk, max(int(round((sim.settle_time - place.settled) / dt)), 1))
            eng.run(steps)
            place.settled += steps * dt
            if progress:
                progress("settle", place.settled, sim.settle_time, None)
            v = eng.state.v.to_numpy()[:grains]
            kinetic = 0.5 * np.sum(mass * np.sum(v * v, axis=1))
            if parts.count:
                vp = eng.state.clump_v.to_numpy()
                kinetic += 0.5 * np.sum(part_mass * np.sum(vp * vp, axis=1))
            if kinetic < _SETTLED * weight:
                break
            save_if_due()
        place.stage = "vibrate"
        eng.set_motion(motion, 0.0)
    else:
        circ.from_dict(place.circulation)
        if place.part_circulation is not None:
            part_circ.from_dict(place.part_circulation)

    period = 2.0 * math.pi / motion.shaft_speed if motion.shaft_speed > 0 else 0.05
    every = max(int(round(period / _SAMPLES_PER_CYCLE / dt)), 1)
    total = int(round(sim.duration / dt))
    window = int(round(sim.measure_from / dt))

    snap_every = scenario.output.snapshot_interval

    def sample():
        c, rot, _, _ = motion.frames(eng.time)
        x = eng.state.x.to_numpy()[:grains]
        status = eng.state.status.to_numpy()
        circ.sample(eng.time, (x - c) @ rot, keep=status[:grains] != STATUS_ESCAPED)
        if parts.count:
            xp, qp = eng.state.clump_x.to_numpy(), eng.state.clump_q.to_numpy()
            first = model.clump_members_np[:, 0]
            part_circ.sample(eng.time, (xp - c) @ rot, keep=status[first] != STATUS_ESCAPED)
            place.trajectory.append((eng.time, xp, qp))
        e = eng.energies()
        place.energy_series.append([e["normal"], e["tangential"], e["rolling"],
                                    e["wall_work"]])
        if eng.time >= len(place.snapshots) * snap_every - 0.5 * dt:
            place.snapshots.append((eng.time, x.astype(np.float32),
                                    eng.state.v.to_numpy()[:grains].astype(np.float32)))
        return e

    if place.e_start is None:
        place.e_start = sample()
    while place.done < total:
        steps = min(every, total - place.done)
        if place.wall_before is None and place.done + steps > window:
            steps = max(window - place.done, 0) or steps
        if place.wall_before is None and place.done >= window:
            place.wall_before = eng.wall_energy()
            place.member_before = eng.member_energy()
        t0 = time.perf_counter()
        eng.run(steps)
        place.vib_time += time.perf_counter() - t0
        place.done += steps
        sample()
        if progress:
            progress("vibrate", place.done * dt, total * dt,
                     n * place.done / max(place.vib_time, 1e-12))
        save_if_due()
    if place.wall_before is None:
        place.wall_before = eng.wall_energy()
        place.member_before = eng.member_energy()
    e_start, e_end = place.e_start, eng.energies()
    planes = model.n_planes
    wall = (eng.wall_energy() - place.wall_before)[planes:planes + model.n_faces]
    vib_time = place.vib_time

    tor, pol = circ.rates(since=sim.measure_from)
    series = np.asarray(place.energy_series, dtype=float).reshape(-1, 4)
    series = series - series[:1]  # since the vibration started
    times = np.asarray(circ.times)
    rates = (np.gradient(series, times, axis=0) if len(times) > 1
             else np.zeros_like(series))
    per_face = wall.sum(axis=1)
    cfg = scenario.output.energy_map
    density, _ = torus_map(mesh.triangles_center, mesh.area_faces, per_face, bowl.mean_radius,
                           bowl.center_height, cfg.toroidal_bins, cfg.poloidal_bins)
    stats = uniformity(per_face, mesh.area_faces) if per_face.sum() > 0 else {"cov": math.nan}
    part_results = _part_results(model, eng.member_energy() - place.member_before, place)
    part_faces = np.concatenate([p["energy"].sum(axis=1) for p in part_results]) if (
        part_results) else np.zeros(0)
    part_areas = np.concatenate([p["mesh"].area_faces for p in part_results]) if (
        part_results) else np.zeros(0)
    part_stats = (uniformity(part_faces, part_areas) if part_faces.sum() > 0
                  else {"cov": math.nan})
    part_rate = part_circ.rates(since=sim.measure_from)[0] if parts.count else None
    work = e_end["wall_work"] - e_start["wall_work"]
    imbalance = e_end["total"] - e_start["total"]
    summary = {
        "circulation_rate_rad_s": tor,
        "circulation_speed_mm_s": 1e3 * tor * bowl.mean_radius,
        "poloidal_rate_rad_s": pol,
        "part_circulation_rate_rad_s": part_rate,
        "media_count": grains,
        "part_count": parts.count,
        "lost_particles": eng.lost + eng.lost_clumps,
        "simulated_time_s": eng.steps * dt,
        "steps": eng.steps,
        "time_step_s": dt,
        "wall_time_s": time.perf_counter() - started,
        "particle_steps_per_s": n * total / vib_time if vib_time > 0 else None,
        "wall_energy_J": float(per_face.sum()),
        "part_energy_J": float(part_faces.sum()),
        "wall_energy_cov": None if math.isnan(stats["cov"]) else stats["cov"],
        "part_energy_cov": None if math.isnan(part_stats["cov"]) else part_stats["cov"],
        "energy_balance_error": abs(imbalance) / work if work > 0 else None,
        "output": None,
    }
    return RunResult(summary, np.asarray(circ.times), np.asarray(circ.toroidal),
                     np.asarray(circ.poloidal), np.asarray(mesh.vertices),
                     np.asarray(mesh.faces), wall, density,
                     eng.state.x.to_numpy()[:grains], eng.state.v.to_numpy()[:grains],
                     radius[:grains], np.array([t for t, _, _ in place.snapshots]),
                     np.stack([x for _, x, _ in place.snapshots]),
                     np.stack([v for _, _, v in place.snapshots]), part_results,
                     extra={"settle_time_s": place.settled,
                            "dissipated": series[:, :3], "wall_work": series[:, 3],
                            "dissipation_rate": rates[:, :3], "wall_power": rates[:, 3],
                            "spiral_pitch": spiral_pitch(tor, pol, bowl.mean_radius),
                            "laps_per_minute": laps_per_minute(tor),
                            "part_laps_per_minute": (None if part_rate is None
                                                     else laps_per_minute(part_rate))})


def _part_results(model, member_energy: np.ndarray, place: _Place) -> list[dict]:
    """Per part: its group's template data, the energy its faces took over the window
    (J, faces × 3, through the template's face map) and its trajectory."""
    parts = model.parts
    out = []
    times = np.array([t for t, _, _ in place.trajectory])
    # (samples, parts, 7): centre of mass and quaternion of every part at every sample
    poses = np.array([np.concatenate([x, q], axis=1) for _, x, q in place.trajectory])
    poses = poses.reshape(len(times), parts.count, 7)
    for c, k in enumerate(parts.group):
        t = parts.templates[k]
        first, count = model.clump_members_np[c]
        first -= model.n_grains
        energy = t.faces.faces_energy(member_energy[first:first + count])
        out.append({"name": t.name, "group": int(k), "mesh": t.mesh, "energy": energy,
                    "time": times, "trajectory": poses[:, c], "mass": t.mass,
                    "inertia": t.inertia, "spheres": len(t.radii),
                    "deviation": t.deviation, "volume_ratio": t.volume_ratio,
                    "member_centers": t.centers, "member_radii": t.radii})
    return out
