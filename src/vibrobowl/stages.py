"""The stages of a run: fill → settle → vibrate → measure (:func:`vibrobowl.simulate.run`
chains them).

1. :func:`fill` — the bowl motion solved; ``media.count`` grains (or ``media.fill_level``
   of the channel) and the parts placed in the bowl where the motion has it at t = 0
   (:func:`vibrobowl.dem.setup.media_in_bowl`);
2. :func:`settle` — the bowl held in that pose, for at most ``simulation.settle_time``,
   ending early once the translational kinetic energy is below ``SETTLED`` of Σ m·g·r;
3. :func:`vibrate` — ``simulation.duration`` of the bowl motion (``motion.mode``), the
   observers (:mod:`vibrobowl.observers`) sampled every ``1/SAMPLES_PER_CYCLE`` of a shaft
   revolution, the measuring window opened at ``simulation.measure_from``;
4. :func:`measure` — the metrics of the window: circulation rates, the energy on each bowl
   and part face with its maps and uniformity, the energy balance; the
   :class:`~vibrobowl.summary.RunResult`.

Between chunks of steps a stage reports progress and lets the checkpointer save.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .checkpoint import Checkpointer, Progress, stop_requested
from .config import Scenario
from .summary import RunResult, RunSummary

# Circulation samples per shaft revolution: well below the half-turn a grain may move between
# two samples, and enough for a least-squares rate over a window of tenths of a second.
SAMPLES_PER_CYCLE = 4
# Settled: translational kinetic energy below this fraction of Σ m·g·r.
SETTLED = 1e-6
# Settling runs in chunks of this many seconds between checks.
SETTLE_CHUNK = 0.01
# The most steps the engine runs before a signal is looked at: a signal's checkpoint is
# taken there, and at a time step far below the automatic one (1e-9 s: 10⁷ steps to 0.01 s
# of settling or a quarter revolution of vibration) a chunk would take hours. (The
# automatic step is 10–20 µs: 500–1 000 steps a settling chunk, 500–2 500 a vibration's
# sample; the bound applies below about 5e-7 s.)
CHUNK_STEPS = 20_000


# Two blocks' circulation rates closer than this agree, whatever their ratio (rad/s): a
# bowl that drives no circulation has rates either side of zero. 1e-3 rad/s is 0.14 mm/s
# at the seed bowl's mean radius, a lap in 1.7 hours.
STEADY_RATE_FLOOR = 1e-3


# The machine's state is kept this many times a shaft revolution (/machine/*): enough for
# a plot of the motion and its first harmonic.
MACHINE_SAMPLES_PER_CYCLE = 16


@dataclass(frozen=True)
class Setup:
    """What :func:`fill` built, fixed for the run: the scenario, the bowl motion (the
    unloaded one in coupled mode: where the drive starts from, what the loaded motion is
    compared with), the DEM model, the time step (s), the bowl mesh (body frame) and the
    machine (:class:`vibrobowl.dem.machine.Machine`: coupled or not)."""

    scenario: Scenario
    motion: object  # vibrobowl.dynamics.motion.BowlMotion
    model: object  # vibrobowl.dem.model.Model
    dt: float
    mesh: object  # trimesh.Trimesh
    machine: object  # vibrobowl.dem.machine.Machine

    @property
    def coupled(self) -> bool:
        return self.machine.coupled

    @property
    def charge_mass(self) -> float:
        """The media's and the parts' mass, kg."""
        model = self.model
        return float(model.mass_np[: model.n_grains].sum() + np.sum(model.clump_mass_np))


def fill(scenario: Scenario, base: Path | None = None, count: int | None = None, sized=None):
    """Solve the motion and place the charge: (:class:`Setup`, the initial State). First the
    run's size is checked (:mod:`vibrobowl.budget`) and handed to ``sized(estimate)``, if
    given."""
    from . import budget
    from .dem.machine import MODE_FREE, Machine, sagged_pose
    from .dem.setup import media_in_bowl
    from .dynamics import MachineModel, solve
    from .geometry.channel import channel_fill_count

    if count is None and scenario.media.count is None and scenario.bowl.mesh is not None:
        count = channel_fill_count(scenario, base)  # (fill_level of the mesh's own channel)
    size = budget.check(budget.estimate(scenario, count))  # steps and memory, before any is spent
    if sized is not None:
        sized(size)
    sim = scenario.simulation
    # (the last step may end up to half a time step past the duration: a millisecond spare)
    motion = solve(scenario, t_end=sim.longest * (1 + 1e-9) + 1e-3)
    if scenario.motion.mode != "coupled":
        model, state, dt, mesh = media_in_bowl(scenario, base, count, motion=motion)
        return Setup(scenario, motion, model, dt, mesh, Machine.prescribed()), state
    # coupled: the charge is placed in the bowl sagged under its weight, where the drive
    # starts (the unloaded steady state's pose at t = 0, or at rest); the bowl is held there
    # while the charge settles (start: steady) or free on its springs (start: rest)
    machine = MachineModel.from_config(scenario.machine)
    k_z = float(machine.stiffness[2])
    model, state, dt, mesh = media_in_bowl(scenario, base, count, motion=motion, sag=k_z)
    setup = Setup(scenario, motion, model, dt, mesh, Machine(machine))
    q = sagged_pose(motion, setup.charge_mass, k_z, scenario.machine.gravity)
    free = scenario.motion.start == "rest"
    Machine.set_state(state, q, np.zeros(6), (0.0, 0.0), MODE_FREE if free else 0)
    return setup, state


def start_drive(setup: Setup, eng) -> None:
    """The vibration starts now (its t = 0): a prescribed motion takes the wall from here;
    a coupled machine's drive is switched on, from the unloaded steady state's velocities
    and shaft speed (start: steady) or from rest."""
    from .dem.machine import MODE_DRIVE, MODE_FREE

    if not setup.coupled:
        eng.set_motion(setup.motion, 0.0)
        return
    eng.set_time(0.0)
    if setup.scenario.motion.start == "steady":
        _, qd = setup.motion.coordinates(0.0)
        shaft = setup.motion.shaft(0.0)
        eng.set_machine(
            qd=qd, shaft=(float(shaft[0]), float(shaft[1])), mode=MODE_FREE | MODE_DRIVE
        )
    else:
        eng.set_machine(mode=MODE_FREE | MODE_DRIVE)


def revolution(motion) -> float:
    """One shaft revolution of ``motion``'s steady speed, s (0.05 s for a shaft at rest)."""
    speed = motion.shaft_speed
    return 2.0 * math.pi / speed if speed > 0 else 0.05


def machine_every(setup: Setup) -> int:
    """Steps between two kept states of the machine (``MACHINE_SAMPLES_PER_CYCLE``)."""
    return max(int(round(revolution(setup.motion) / MACHINE_SAMPLES_PER_CYCLE / setup.dt)), 1)


def _weight(setup: Setup) -> float:
    """Σ m·g·r of the grains and parts (r: a part's largest member sphere), J: the scale of
    'at rest'."""
    from .kernels import views

    model, g = setup.model, setup.scenario.machine.gravity
    grains, parts = model.n_grains, model.parts
    radius = views.read(model.radius)
    part_size = (
        np.array([t.radii.max() for t in parts.templates])[parts.group]
        if (parts.count)
        else np.zeros(0)
    )
    return float(
        np.sum(model.mass_np[:grains] * g * radius[:grains])
        + np.sum(model.clump_mass_np * g * part_size)
    )


def settle_chunk(dt: float) -> int:
    """The steps of one chunk of settling at time step ``dt`` (s): ``SETTLE_CHUNK`` s, at most
    ``CHUNK_STEPS`` steps."""
    return min(max(int(round(SETTLE_CHUNK / dt)), 1), CHUNK_STEPS)


def settle(
    setup: Setup, eng, progress: Progress, checkpoints: Checkpointer, observers, report=None
) -> None:
    """Let the charge settle in the held bowl (coupled with ``motion.start: rest``: on the
    bowl free on its springs), from ``progress.settled``; then start the vibration, its
    t = 0 (:func:`start_drive`)."""
    sim, dt = setup.scenario.simulation, setup.dt
    weight = _weight(setup)
    chunk = settle_chunk(dt)
    while progress.settled < sim.settle_time - 0.5 * dt:
        steps = min(chunk, max(int(round((sim.settle_time - progress.settled) / dt)), 1))
        eng.run(steps)
        progress.settled += steps * dt
        if report:
            report("settle", progress.settled, sim.settle_time, None)
        kinetic = eng.translational_kinetic()
        if setup.coupled:  # (a bowl free on its springs settles too)
            kinetic += setup.machine.energy(eng.state)["bowl_kinetic"]
        if kinetic < SETTLED * weight:
            break
        checkpoints.maybe_save(eng.state, progress, observers)
    progress.stage = "vibrate"
    start_drive(setup, eng)


def window_steps(sim, dt: float) -> tuple[int, int]:
    """(the steps of the vibration before the measuring window, the window's steps) for the
    simulation section ``sim`` at time step ``dt`` (s)."""
    window = int(round(sim.measure_from / dt))
    return window, int(round(sim.duration / dt)) - window


def check_window(setup: Setup) -> None:
    """Refuse, before any step, a measuring window that cannot hold its blocks: each of
    ``simulation.blocks`` needs at least one time step of the window, which runs from
    ``simulation.measure_from`` to ``simulation.duration`` in steps of the run's time step."""
    from .errors import ConfigError

    sim = setup.scenario.simulation
    _, span = window_steps(sim, setup.dt)
    if span < sim.blocks:
        raise ConfigError(
            f"the measuring window, simulation.measure_from = {sim.measure_from:g} s to "
            f"simulation.duration = {sim.duration:g} s, is {max(span, 0)} time step(s) of "
            f"{setup.dt:.3g} s, fewer than its simulation.blocks = {sim.blocks}: lower "
            "simulation.measure_from or raise simulation.duration"
        )


def wall_speed(setup: Setup) -> float:
    """The fastest a point of the bowl's wall moves in the vibration, m/s: over the vertices
    of the mesh's convex hull (where the largest speed of a rigid body's points is), 64
    times a shaft revolution (a peak is missed by 1 − cos(π/64) = 0.12 % at most) over one
    revolution of the steady state, or over the run-up's whole duration."""
    from .dynamics.motion import StartupMotion

    motion, sim = setup.motion, setup.scenario.simulation
    period = revolution(motion)
    span = sim.longest if isinstance(motion, StartupMotion) else period
    count = max(int(math.ceil(64 * span / period)), 64)
    times = np.arange(count) * (span / count)
    hull = np.asarray(setup.mesh.convex_hull.vertices, dtype=float)
    fastest = 0.0
    for chunk in np.array_split(times, max(count // 256, 1)):  # (memory: times × vertices)
        _, rot, v, w = motion.frames(chunk)
        arm = np.einsum("tij,nj->tni", rot, hull)  # (the lab-frame arms)
        speed = np.linalg.norm(v[:, None, :] + np.cross(w[:, None, :], arm), axis=2)
        fastest = max(fastest, float(speed.max()))
    return fastest


def check_wall_speed(setup: Setup) -> None:
    """Refuse, before any step, a bowl whose wall moves so fast that a resting grain it
    strikes would overlap it by more than ``simulation.max_overlap`` of its radius: the
    overlap the engine would stop the run for (after the settle, at the first such blow).

    Hertz's undamped impact at speed v: ½·m·v² = (8/15)·E*·√r·δ^{5/2} with m = ρ·(4/3)·π·r³
    gives δ/r = (5π·ρ·v² / (4·E*))^{2/5}, the same for every grain size. (A damped impact
    overlaps a little less; the limit is far above any finisher's wall, at 7 m/s for the
    default media.)"""
    from .dem.materials import effective_moduli
    from .errors import ModelError

    scenario = setup.scenario
    media = scenario.materials[scenario.media.material]
    e_star, _ = effective_moduli(media, scenario.materials[scenario.bowl.material])
    v = wall_speed(setup)
    overlap = (1.25 * math.pi * media.density * v**2 / e_star) ** 0.4
    if overlap > scenario.simulation.max_overlap:
        raise ModelError(
            f"the bowl's wall moves at up to {v:.3g} m/s in this motion (its amplitudes and "
            f"tilts, with bowl.center_height = {scenario.bowl.center_height:g} m from the "
            "centre of mass as the tilts' lever): a grain struck at that speed would overlap "
            f"it by about {overlap:.0%} of its radius, more than simulation.max_overlap = "
            f"{scenario.simulation.max_overlap:g}; check the bowl's placement and the "
            "machine's unbalance, or raise the Young's moduli"
        )


def vibrate(
    setup: Setup, eng, progress: Progress, checkpoints: Checkpointer, observers, energy, report=None
) -> None:
    """Vibrate the bowl from ``progress.done`` steps to ``simulation.duration``, sampling
    ``observers`` after each chunk (and once at the start); ``energy`` (the
    :class:`~vibrobowl.observers.EnergyObserver` among them) opens the measuring window at
    ``simulation.measure_from`` and marks the end of each of its ``simulation.blocks``
    blocks. With ``simulation.until_steady`` the vibration goes on a block at a time while
    the last two blocks disagree (:func:`blocks_agree`), up to its ``max_duration``;
    ``progress.steady`` says whether they agreed at the end."""
    from .observers import Sample

    sim, dt, motion = setup.scenario.simulation, setup.dt, setup.motion
    every = max(int(round(revolution(motion) / SAMPLES_PER_CYCLE / dt)), 1)
    window, span = window_steps(sim, dt)
    if not progress.total:
        progress.total = window + span
    # a block is whole sampling chunks where the window allows (the samples keep their
    # grid), else an even share of the window
    block = (span // sim.blocks // every) * every or max(span // sim.blocks, 1)
    longest = int(round(sim.longest / dt))
    circulation = next(o for o in observers if o.name == "circulation")

    def next_mark():  # the window's start, its blocks' ends, the last at the end
        k = len(energy.mark_times)
        return window + k * block if k < sim.blocks else progress.total

    def sample():
        s = Sample(eng, motion)
        for obs in observers:
            obs.sample(s)

    eng.record(machine_every(setup))  # (the machine's state, for /machine)
    if energy.start is None:  # (a resumed run has sampled the start already)
        sample()
    while progress.done < progress.total or progress.done >= next_mark():
        if progress.done >= next_mark():  # (a chunk ends at each mark)
            energy.mark(eng)
            ended = len(energy.mark_times) > sim.blocks and progress.done >= progress.total
            if ended or (len(energy.mark_times) > 2 and sim.until_steady is not None):
                progress.steady = blocks_agree(setup, energy, circulation)
            if ended and sim.until_steady is not None and not progress.steady:
                if progress.total + block <= longest:
                    progress.total += block  # one block more
            if progress.done >= progress.total:
                break
            continue
        # to the next sample (or mark): that chunk's planned end, or the end of a chunk a
        # signal cut short, kept in its checkpoint, so that the samples fall where an
        # uninterrupted run has them
        target = progress.chunk_end or progress.done + min(
            every, progress.total - progress.done, next_mark() - progress.done
        )
        while progress.done < target:  # in pieces of CHUNK_STEPS at most
            steps = min(target - progress.done, CHUNK_STEPS)
            t0 = time.perf_counter()
            eng.run(steps)
            progress.vib_time += time.perf_counter() - t0
            progress.done += steps
            if progress.done < target and stop_requested():
                progress.chunk_end = target
                checkpoints.maybe_save(eng.state, progress, observers)  # (saves and stops)
        progress.chunk_end = 0
        sample()
        if report:
            report(
                "vibrate",
                progress.done * dt,
                progress.total * dt,
                setup.model.n * progress.done / max(progress.vib_time, 1e-12),
            )
        checkpoints.maybe_save(eng.state, progress, observers)


def blocks_agree(setup: Setup, energy, circulation) -> bool:
    """Whether the last two blocks of the window agree within ``until_steady.tolerance``
    (0.05 without it): the circulation rate and, with parts, the parts' shear CoV."""
    from .metrics import blocks, exposure

    sim = setup.scenario.simulation
    tol = 0.05 if sim.until_steady is None else sim.until_steady.tolerance
    edges = np.asarray(energy.mark_times)[-3:]
    rates = exposure.block_rates(circulation.media.times, circulation.media.toroidal, edges)
    if not np.all(np.isfinite(rates)):  # (no grain left in play to measure)
        return False
    agree = blocks.steady(rates, tol, floor=STEADY_RATE_FLOOR)
    if setup.model.n_part_faces:
        covs = exposure.block_part_covs(setup.model, np.stack(energy.parts[-3:]))
        agree = agree and bool(np.all(np.isfinite(covs))) and blocks.steady(covs, tol)
    return agree


def measure(
    setup: Setup,
    eng,
    progress: Progress,
    circulation,
    energy,
    snapshots,
    trajectory,
    machine,
    started: float,
) -> RunResult:
    """The run's metrics over the measuring window, and what the results file holds
    (``started``: the run's ``time.perf_counter()`` at its start, for its wall time)."""
    from .dynamics import MachineModel
    from .geometry.channel import channel_of
    from .metrics import blocks, exposure
    from .metrics import machine as machine_metrics
    from .metrics.circulation import laps_per_minute, spiral_pitch
    from .metrics.energy_maps import face_areas, profile_map, torus_map, uniformity

    scenario, model, mesh, dt = setup.scenario, setup.model, setup.mesh, setup.dt
    sim, bowl = scenario.simulation, scenario.bowl
    channel = channel_of(bowl, mesh)  # (R_t, z_c: the keys', or derived from bowl.mesh)
    grains, parts = model.n_grains, model.parts
    e_start, e_end = energy.start, eng.energies()
    planes = model.n_planes
    wall = (energy.walls[-1] - energy.walls[0])[planes : planes + model.n_faces]  # (F, N_MAP)
    mark_times = np.asarray(energy.mark_times)
    window_s = float(mark_times[-1] - mark_times[0])

    # (from the window's first mark, which a sample shares: sim.measure_from rounded to
    # whole steps may fall just after it)
    tor, pol = circulation.media.rates(since=mark_times[0])
    rates_b = exposure.block_rates(circulation.media.times, circulation.media.toroidal, mark_times)
    series = np.asarray(energy.series, dtype=float).reshape(-1, 4)
    series = series - series[:1]  # since the vibration started
    times = np.asarray(circulation.media.times)
    rates = np.gradient(series, times, axis=0) if len(times) > 1 else np.zeros_like(series)
    wall_maps = exposure.named(wall)
    per_face = wall_maps["dissipated"]
    cfg = scenario.output.energy_map
    density, _ = torus_map(
        mesh.triangles_center,
        mesh.area_faces,
        per_face,
        channel.mean_radius,
        channel.center_height,
        cfg.toroidal_bins,
        cfg.poloidal_bins,
    )
    profile = profile_map(
        mesh.triangles_center,
        mesh.area_faces,
        per_face,
        channel.profile,
        cfg.toroidal_bins,
        cfg.profile_bins,
    )
    stats = uniformity(per_face, mesh.area_faces) if per_face.sum() > 0 else {"cov": math.nan}
    wetted = (wall_maps["impact_count"] > 0) | (per_face > 0) | (wall_maps["shear_work"] > 0)
    areas = np.asarray(mesh.area_faces)
    wall_shear = exposure.exposure_stats(wall_maps["shear_work"][wetted], areas[wetted], window_s)
    part_marks = np.stack(energy.parts)
    part_window = part_marks[-1] - part_marks[0]
    spectra = energy.spectra[-1] - energy.spectra[0]
    part_results = _part_results(model, part_window, spectra, window_s, trajectory)
    part_faces = exposure.named(part_window)["dissipated"]
    part_areas = exposure.part_areas(model)
    part_stats = uniformity(part_faces, part_areas) if part_faces.sum() > 0 else {"cov": math.nan}
    shear = _part_shear(model, part_marks, mark_times)
    part_rate = circulation.parts.rates(since=sim.measure_from)[0] if parts.count else None
    work = e_end["wall_work"] - e_start["wall_work"]
    imbalance = e_end["total"] - e_start["total"]
    vib_time = progress.vib_time
    rows = machine.table
    machine_model = MachineModel.from_config(scenario.machine)
    loaded = machine_metrics.window_metrics(rows, sim.measure_from, machine_model)
    summary = RunSummary(
        circulation_rate_rad_s=tor,
        circulation_speed_mm_s=1e3 * tor * channel.mean_radius,
        poloidal_rate_rad_s=pol,
        part_circulation_rate_rad_s=part_rate,
        media_count=grains,
        part_count=parts.count,
        lost_particles=eng.lost + eng.lost_clumps,
        simulated_time_s=eng.steps * dt,
        steps=eng.steps,
        time_step_s=dt,
        wall_time_s=time.perf_counter() - started,
        particle_steps_per_s=model.n * progress.done / vib_time if vib_time > 0 else None,
        wall_energy_J=float(per_face.sum()),
        part_energy_J=float(part_faces.sum()),
        wall_energy_cov=None if math.isnan(stats["cov"]) else stats["cov"],
        part_energy_cov=None if math.isnan(part_stats["cov"]) else part_stats["cov"],
        energy_balance_error=abs(imbalance) / work if work > 0 else None,
        charge_mass_kg=setup.charge_mass,
        **loaded,
        circulation_rate_stderr_rad_s=_finite(blocks.block_estimate(rates_b).stderr)
        if len(rates_b) > 1 and np.all(np.isfinite(rates_b))
        else None,
        steady=progress.steady,
        **shear,
        wall_wetted_area_m2=float(areas[wetted].sum()),
        wall_shear_power_W_m2=_finite(wall_shear["mean"]),
        wall_shear_cov=_finite(wall_shear["cov"]),
    )
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    return RunResult(
        summary=summary,
        time=times,
        toroidal=np.asarray(circulation.media.toroidal),
        poloidal=np.asarray(circulation.media.poloidal),
        vertices=vertices,
        faces=faces,
        wall_energy=wall[:, :3],
        wall_maps=wall_maps,
        wall_energy_density=per_face / face_areas(vertices, faces),
        torus_energy=density,
        positions=eng.grain_positions(),
        velocities=eng.grain_velocities(),
        radii=eng.grain_radii(),
        snapshot_time=np.array(snapshots.times),
        snapshot_position=np.stack(snapshots.positions),
        snapshot_velocity=np.stack(snapshots.velocities),
        parts=part_results,
        machine=_machine_record(setup, rows, machine_model),
        extra={
            "settle_time_s": progress.settled,
            "dissipated": series[:, :3],
            "wall_work": series[:, 3],
            "dissipation_rate": rates[:, :3],
            "wall_power": rates[:, 3],
            "spiral_pitch": spiral_pitch(tor, pol, channel.mean_radius),
            "laps_per_minute": laps_per_minute(tor),
            "part_laps_per_minute": (None if part_rate is None else laps_per_minute(part_rate)),
            "window_s": window_s,
            "mark_times": mark_times,
            "block_circulation_rate": rates_b,
            "block_part_shear_cov": exposure.block_part_covs(model, part_marks)
            if model.n_part_faces
            else np.zeros(0),
        },
        profile_map={
            **profile,
            "mean_radius": channel.mean_radius,
            "center_height": channel.center_height,
            "top": channel.top,
            "floor_arc": channel.floor_arc,
        },
    )


def _machine_record(setup: Setup, rows: np.ndarray, machine_model) -> dict:
    """The machine's kept rows as the results file's ``/machine`` holds them."""
    from .metrics import machine as mm

    t = rows[:, mm.T]
    return {
        "shaft": _shaft_under_load(setup, rows, machine_model),
        "mode": setup.scenario.motion.mode,
        "time": t,
        "pose": rows[:, mm.Q],
        "velocity": rows[:, mm.QD],
        "shaft_angle": rows[:, mm.ALPHA],
        "shaft_speed": rows[:, mm.SPEED],
        "wall_force": rows[:, mm.WALL],
        "drive_power": mm.drive_power(machine_model, rows[:, mm.SPEED]),
        "unloaded_pose": setup.motion.coordinates(t)[0] if len(t) else np.zeros((0, 6)),
    }


def _shaft_under_load(setup: Setup, rows: np.ndarray, machine_model) -> dict | None:
    """The drive shaft's check (:func:`vibrobowl.shaft.shaft_check`) at the window's mean
    shaft speed and mean motor torque (the run's, loaded in coupled mode); None without a
    window."""
    from .metrics import machine as mm
    from .shaft import shaft_check

    scenario = setup.scenario
    win = rows[rows[:, mm.T] >= scenario.simulation.measure_from - 1e-12]
    if len(win) < 4:
        return None
    speed = win[:, mm.SPEED]
    check = shaft_check(
        scenario.machine,
        scenario.machine.unbalance.separation_deg,
        speed=float(speed.mean()),
        torque=float(np.mean(machine_model.motor_torque(speed))),
    )
    return check.to_dict()


def _finite(value) -> float | None:
    """``value`` as a float, None where it is not finite (JSON null)."""
    return float(value) if value is not None and math.isfinite(value) else None


def _part_shear(model, marks: np.ndarray, times: np.ndarray) -> dict:
    """The summary's part_shear_* keys and their ``_stderr``
    (:func:`vibrobowl.metrics.exposure.part_figures`; None without parts)."""
    from .metrics import exposure

    keys = {
        "part_shear_power_W_m2": "mean",
        "part_shear_cov": "cov",
        "part_p5_p95": ("p5", "p95"),
        "part_underexposed_fraction": "underexposed",
    }
    if not model.n_part_faces or len(times) < 2:
        return {k: None for key in keys for k in (key, f"{key}_stderr")}
    value, error = exposure.part_figures(model, marks, times)
    out = {}
    for key, name in keys.items():
        for k, source in ((key, value), (f"{key}_stderr", error)):
            out[k] = (
                [_finite(source[n]) for n in name]
                if isinstance(name, tuple)
                else _finite(source[name])
            )
    return out


def _part_results(model, window, spectra, seconds, trajectory) -> list[dict]:
    """Per part: its group's template data, its maps over the window by mechanism
    (``metrics.exposure.MECHANISMS``, J per face of its mesh), the dissipated works (faces ×
    3: normal, tangential, rolling) and their density (J/m²) and CoV, its shear power's
    uniformity (W/m²; ``metrics.exposure.exposure_stats``), its impact spectrum, and its
    trajectory; from the parts' map entries over the window (``window``, (part faces,
    N_MAP)) and their spectra (clumps, bins) over its ``seconds``."""
    from .metrics import exposure
    from .metrics.energy_maps import uniformity

    parts = model.parts
    out = []
    steps = np.array(trajectory.times)
    poses = trajectory.poses(parts.count)
    for c, k in enumerate(parts.group):
        t = parts.templates[k]
        first, count = model.clump_faces_np[c]
        entries = window[first : first + count]
        area = np.asarray(t.mesh.area_faces)
        maps = exposure.named(entries)
        total = maps["dissipated"]
        out.append(
            {
                "name": t.name,
                "group": int(k),
                "mesh": t.mesh,
                "energy": entries[:, :3],
                "maps": maps,
                "energy_density": total / area,
                "energy_cov": uniformity(total, area)["cov"] if total.sum() > 0 else np.nan,
                "shear": exposure.exposure_stats(maps["shear_work"], area, seconds),
                "window_s": seconds,
                "impact_spectrum": spectra[c],
                "impact_spectrum_edges": exposure.spectrum_edges(),
                "time": steps,
                "trajectory": poses[:, c],
                "mass": t.mass,
                "inertia": t.inertia,
                "spheres": len(t.radii),
                "deviation": t.deviation,
                "volume_ratio": t.volume_ratio,
                "member_centers": t.centers,
                "member_radii": t.radii,
            }
        )
    return out
