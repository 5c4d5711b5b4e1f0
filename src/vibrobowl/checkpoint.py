"""A run's checkpoint, ``FILE.checkpoint.npz`` beside its results file: the DEM state (which
holds its own clock), where the pipeline is, and what the observers recorded — so that
``--resume`` gives the uninterrupted run's result, bit for bit with one thread.

Written atomically; checked on load against the scenario that resumes it (all but the
``output`` section must be the same).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .config import Scenario
from .errors import UserError
from .results import atomic_path


@dataclass
class Progress:
    """Where the pipeline is: the stage (``settle`` | ``vibrate``), the settling done (s),
    the vibration steps done, and the wall time spent vibrating (s)."""

    stage: str = "settle"
    settled: float = 0.0
    done: int = 0
    vib_time: float = 0.0


def path_for(out: Path) -> Path:
    """The checkpoint beside results file ``out``: FILE.h5 → FILE.checkpoint.npz."""
    return Path(out).with_suffix(".checkpoint.npz")


def _identity(scenario: Scenario) -> str:
    """What a checkpoint must share with the scenario that resumes it: all but ``output``."""
    return json.dumps(scenario.model_dump(mode="json", exclude={"output"}), sort_keys=True)


def save(path: Path, scenario: Scenario, state, progress: Progress, observers) -> None:
    """Write the checkpoint of ``state`` (a :class:`vibrobowl.dem.state.State`),
    ``progress`` and ``observers`` (each's :meth:`save`) to ``path``, atomically."""
    meta = {"scenario": _identity(scenario), "progress": asdict(progress), "observers": {}}
    arrays = {f"state/{k}": v for k, v in state.to_numpy().items()}
    for obs in observers:
        data, obs_arrays = obs.save()
        meta["observers"][obs.name] = data
        arrays.update({f"{obs.name}/{k}": v for k, v in obs_arrays.items()})
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=json.dumps(meta), **arrays)


def load(path: Path, scenario: Scenario, observers) -> tuple[dict, Progress]:
    """Read the checkpoint at ``path`` for ``scenario``: restores ``observers`` and returns
    (the state's arrays, the progress). A missing, damaged or foreign checkpoint is a
    :class:`UserError` naming it."""
    if path is None or not Path(path).is_file():
        raise UserError(f"--resume: no checkpoint '{path}' to resume from")
    path = Path(path)
    try:
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            if meta["scenario"] != _identity(scenario):
                raise UserError(
                    f"--resume: the checkpoint '{path}' was written by a different "
                    f"scenario (config or --set values); resume with the same ones"
                )
            state = {k[6:]: data[k] for k in data.files if k.startswith("state/")}
            for obs in observers:
                prefix = f"{obs.name}/"
                obs.restore(
                    meta["observers"][obs.name],
                    {k[len(prefix) :]: data[k] for k in data.files if k.startswith(prefix)},
                )
            progress = Progress(**meta["progress"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"cannot resume from '{path}': {exc}") from None
    return state, progress


class Checkpointer:
    """Saves the run's checkpoint to ``path`` every ``interval`` wall seconds
    (:meth:`maybe_save`, between chunks of steps); with ``path`` None, never."""

    def __init__(self, path: Path | None, interval: float, scenario: Scenario):
        import time

        self.path, self.interval, self.scenario = path, interval, scenario
        self._clock = time.perf_counter
        self._last = self._clock()

    def maybe_save(self, state, progress: Progress, observers) -> None:
        if self.path is not None and self._clock() - self._last >= self.interval:
            save(Path(self.path), self.scenario, state, progress, observers)
            self._last = self._clock()
