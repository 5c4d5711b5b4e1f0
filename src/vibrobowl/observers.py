"""What a run records while the bowl vibrates: observers of the engine.

The vibrate stage (:mod:`vibrobowl.stages`) takes a :class:`Sample` every quarter shaft
revolution and hands it to each observer. An observer keeps what it records, gives it to a
checkpoint (:meth:`Observer.save`) and takes it back on ``--resume``
(:meth:`Observer.restore`), so a resumed run records what an uninterrupted one would have.

- :class:`CirculationObserver` — the media's (and the parts') toroidal and poloidal angles,
  for the circulation rates (:mod:`vibrobowl.metrics.circulation`);
- :class:`EnergyObserver` — the energy ledger at every sample, and each bowl face's and
  part member's dissipated work at the start of the measuring window, for the energy maps;
- :class:`SnapshotObserver` — the media's positions and velocities every
  ``output.snapshot_interval`` s;
- :class:`TrajectoryObserver` — every part's pose at every sample;
- :class:`MachineObserver` — the machine's state, ``MACHINE_SAMPLES_PER_CYCLE`` times a
  shaft revolution (the engine keeps it, :meth:`~vibrobowl.dem.engine.Engine.record`).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from .metrics.circulation import Circulation
from .metrics.machine import ROW


class Sample:
    """The engine's state at one sample, read from the fields once, when first asked for."""

    def __init__(self, engine, motion):
        self.engine, self.motion = engine, motion
        self.time = engine.time  # s, the motion's time (0 when the vibration started)

    @cached_property
    def frame(self):
        """(centre of mass (3,), rotation body → lab (3, 3)) of the bowl."""
        return self.engine.bowl_pose()

    @cached_property
    def grains(self) -> np.ndarray:
        """(grains, 3) m, lab frame."""
        return self.engine.grain_positions()

    @cached_property
    def grain_velocities(self) -> np.ndarray:
        """(grains, 3) m/s."""
        return self.engine.grain_velocities()

    @cached_property
    def in_play(self) -> np.ndarray:
        """(particles,) bool: not escaped over the rim."""
        return ~self.engine.escaped()

    @cached_property
    def energies(self) -> dict[str, float]:
        """The engine's energy ledger (:meth:`vibrobowl.dem.engine.Engine.energies`), J."""
        return self.engine.energies()

    def to_body(self, x: np.ndarray) -> np.ndarray:
        """Lab positions (n, 3) in the bowl's body frame."""
        c, rot = self.frame
        return (x - c) @ rot


class Observer:
    """Records something at every sample; ``save``/``restore`` carry it through a
    checkpoint as (JSON-able dict, arrays by name)."""

    name = "observer"

    def sample(self, s: Sample) -> None:
        raise NotImplementedError

    def save(self) -> tuple[dict, dict[str, np.ndarray]]:
        return {}, {}

    def restore(self, meta: dict, arrays: dict[str, np.ndarray]) -> None:
        pass


class CirculationObserver(Observer):
    """Mean unwrapped toroidal and poloidal angles of the media and of the parts' centres of
    mass, in the bowl's body frame (only those not escaped)."""

    name = "circulation"

    def __init__(self, model, mean_radius: float, center_height: float):
        self.model = model
        self.media = Circulation(mean_radius, center_height)
        self.parts = Circulation(mean_radius, center_height)

    def sample(self, s: Sample) -> None:
        grains = self.model.n_grains
        self.media.sample(s.time, s.to_body(s.grains), keep=s.in_play[:grains])
        if self.model.n_clumps:
            first = self.model.clump_members_np[:, 0]
            self.parts.sample(s.time, s.to_body(s.engine.clump_positions()), keep=s.in_play[first])

    def save(self):
        return {"media": self.media.to_dict(), "parts": self.parts.to_dict()}, {}

    def restore(self, meta, arrays):
        self.media.from_dict(meta["media"])
        self.parts.from_dict(meta["parts"])


class _Series(Observer):
    """Records ``times`` and, per sample, one array in each of the lists ``_lists`` names
    (attribute, checkpoint key prefix); saves and restores them all alike."""

    _lists: tuple[tuple[str, str], ...] = ()

    def save(self):
        arrays = {}
        for attr, key in self._lists:
            arrays.update({f"{key}{k}": a for k, a in enumerate(getattr(self, attr))})
        return {"times": self.times}, arrays

    def restore(self, meta, arrays):
        self.times = list(meta["times"])
        for attr, key in self._lists:
            setattr(self, attr, [arrays[f"{key}{k}"] for k in range(len(self.times))])


class TrajectoryObserver(_Series):
    """Every part's centre of mass (m, lab) and orientation quaternion at every sample."""

    name = "trajectory"
    _lists = (("positions", "x"), ("quaternions", "q"))

    def __init__(self):
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []  # (parts, 3) a sample
        self.quaternions: list[np.ndarray] = []  # (parts, 4) a sample

    def sample(self, s: Sample) -> None:
        if s.engine.model.n_clumps:
            self.times.append(s.time)
            self.positions.append(s.engine.clump_positions())
            self.quaternions.append(s.engine.clump_orientations())

    def poses(self, parts: int) -> np.ndarray:
        """(samples, parts, 7): centre of mass and quaternion of every part at every
        sample."""
        poses = np.array(
            [np.concatenate([x, q], axis=1) for x, q in zip(self.positions, self.quaternions)]
        )
        return poses.reshape(len(self.times), parts, 7)


class SnapshotObserver(_Series):
    """The media's positions and velocities (f32) at the first sample at or after each
    multiple of ``interval`` (s) since the vibration started."""

    name = "snapshots"
    _lists = (("positions", "x"), ("velocities", "v"))

    def __init__(self, interval: float, dt: float):
        self.interval, self.dt = interval, dt
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []
        self.velocities: list[np.ndarray] = []

    def sample(self, s: Sample) -> None:
        if s.time >= len(self.times) * self.interval - 0.5 * self.dt:
            self.times.append(s.time)
            self.positions.append(s.grains.astype(np.float32))
            self.velocities.append(s.grain_velocities.astype(np.float32))


class EnergyObserver(Observer):
    """The ledger at every sample (dissipated by mechanism, the wall's work), the whole
    ledger at the first sample, and the maps (per wall element and per part face, by
    mechanism, ``vibrobowl.kernels.maps.MAP_*``) with the parts' impact spectra at each
    mark: the measuring window's start (:meth:`open_window`) and the end of each of its
    blocks (:meth:`mark`)."""

    name = "energy"

    def __init__(self):
        self.start: dict | None = None  # the ledger when the vibration started
        self.series: list[list[float]] = []  # per sample: normal, tangential, rolling, wall work
        self.mark_times: list[float] = []  # s since the vibration started
        self.walls: list[np.ndarray] = []  # per mark (elements, N_MAP)
        self.parts: list[np.ndarray] = []  # per mark (part faces, N_MAP)
        self.spectra: list[np.ndarray] = []  # per mark (clumps, SPECTRUM_BINS)

    def sample(self, s: Sample) -> None:
        e = s.energies
        if self.start is None:
            self.start = e
        self.series.append([e["normal"], e["tangential"], e["rolling"], e["wall_work"]])

    @property
    def window_open(self) -> bool:
        return bool(self.mark_times)

    def open_window(self, engine) -> None:
        """The measuring window starts now: the maps count from here."""
        self.mark(engine)

    def mark(self, engine) -> None:
        """The maps as they stand now (a block of the window ends)."""
        self.mark_times.append(engine.time)
        self.walls.append(engine.wall_energy())
        self.parts.append(engine.part_maps())
        self.spectra.append(engine.part_spectra())

    def save(self):
        arrays = {}
        if self.mark_times:
            arrays = {
                "walls": np.stack(self.walls),
                "parts": np.stack(self.parts),
                "spectra": np.stack(self.spectra),
            }
        return {"start": self.start, "series": self.series, "mark_times": self.mark_times}, arrays

    def restore(self, meta, arrays):
        self.start, self.series = meta["start"], meta["series"]
        self.mark_times = list(meta.get("mark_times", []))
        for key in ("walls", "parts", "spectra"):
            setattr(self, key, list(arrays[key]) if key in arrays else [])


class MachineObserver(Observer):
    """The machine's state the engine kept since the vibration started: rows of t (s),
    q (6), q̇ (6), α, α̇, the charge's force and moment on the bowl (6)
    (:meth:`vibrobowl.dem.engine.Engine.history`)."""

    name = "machine"

    def __init__(self):
        self.rows: list[np.ndarray] = []

    def sample(self, s: Sample) -> None:
        rows = s.engine.history()
        rows = rows[rows[:, 0] > -0.5 * s.engine.dt]  # (not the settling's)
        if len(rows):
            self.rows.append(rows)

    @property
    def table(self) -> np.ndarray:
        """(k, 21): every row kept."""
        return np.concatenate(self.rows) if self.rows else np.zeros((0, ROW))

    def save(self):
        return {}, {"rows": self.table}

    def restore(self, meta, arrays):
        rows = arrays.get("rows")
        self.rows = [] if rows is None or not len(rows) else [rows]
