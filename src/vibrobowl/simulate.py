"""The end-to-end DEM run of a scenario: a pipeline of stages (fill → settle → vibrate →
measure, :mod:`vibrobowl.stages`) with observers (:mod:`vibrobowl.observers`) and
checkpoints (:mod:`vibrobowl.checkpoint`)."""

from __future__ import annotations

import time
from pathlib import Path

from . import stages
from .checkpoint import Checkpointer, Progress
from .config import Scenario
from .summary import RunResult


def run(
    scenario: Scenario,
    base: Path | None = None,
    count: int | None = None,
    progress=None,
    checkpoint: Path | None = None,
    resume: bool = False,
    sized=None,
) -> RunResult:
    """Run ``scenario`` (``bowl.mesh`` relative to ``base``; ``count`` overrides the media
    amount). ``progress(stage, simulated_s, total_s, particle_steps_per_s)`` is called
    between chunks, if given. With ``checkpoint`` (a path) the run saves its place there
    every ``output.checkpoint_interval`` wall seconds; ``resume`` starts from it (the same
    scenario is checked) and gives the result of an uninterrupted run — bit for bit with
    one thread. ``sized(estimate)`` is given the run's :class:`vibrobowl.budget.Estimate`
    before anything is allocated, if given.

    The run's model, state and engine go back to the pool (:mod:`vibrobowl.dem.pool`) at
    the end: the next run of the same shape in this process compiles no kernel."""
    from .dem import pool

    with pool.scope():
        return _run(scenario, base, count, progress, checkpoint, resume, sized)


def _run(scenario, base, count, progress, checkpoint, resume, sized) -> RunResult:
    from . import checkpoint as saved
    from .dem.engine import Engine
    from .dem.order import sort_every
    from .dynamics import HeldMotion
    from .geometry.channel import channel_of
    from .observers import (
        CirculationObserver,
        EnergyObserver,
        MachineObserver,
        SnapshotObserver,
        TrajectoryObserver,
    )

    started = time.perf_counter()
    if resume:
        saved.check(checkpoint, scenario)  # (a wrong checkpoint refused before the set-up)
    setup, state = stages.fill(scenario, base, count, sized)
    stages.check_window(setup)
    stages.check_wall_speed(setup)
    channel = channel_of(scenario.bowl, setup.mesh)  # (R_t, z_c: keys', or bowl.mesh's)
    circulation = CirculationObserver(setup.model, channel.mean_radius, channel.center_height)
    energy, trajectory = EnergyObserver(), TrajectoryObserver()
    snapshots = SnapshotObserver(scenario.output.snapshot_interval, setup.dt)
    machine = MachineObserver()
    observers = (circulation, energy, snapshots, trajectory, machine)
    place = Progress()
    if resume:
        arrays, place = saved.load(checkpoint, scenario, observers)
        saved.restore_state(checkpoint, state, arrays)
    every = sort_every(scenario.simulation.sort_every, setup.model.n_grains)
    if setup.coupled:  # (the state carries the machine: held, free or driven)
        eng = Engine(setup.model, state, setup.dt, machine=setup.machine, sort_every=every)
    else:
        held = HeldMotion.at(setup.motion, 0.0)
        motion = held if place.stage == "settle" else setup.motion
        eng = Engine(setup.model, state, setup.dt, motion, machine=setup.machine, sort_every=every)
    checkpoints = Checkpointer(checkpoint, scenario.output.checkpoint_interval, scenario)
    if place.stage == "settle":
        stages.settle(setup, eng, place, checkpoints, observers, progress)
    stages.vibrate(setup, eng, place, checkpoints, observers, energy, progress)
    return stages.measure(
        setup, eng, place, circulation, energy, snapshots, trajectory, machine, started
    )
