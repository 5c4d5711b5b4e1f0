"""A run's checkpoint, ``FILE.checkpoint.npz`` beside its results file: the DEM state (which
holds its own clock), where the pipeline is, and what the observers recorded — so that
``--resume`` gives the uninterrupted run's result, bit for bit with one thread.

Written atomically; checked on load against the scenario that resumes it (all but the
``output`` section must be the same).
"""

from __future__ import annotations

import contextlib
import json
import math
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .config import Scenario
from .errors import UserError
from .results import atomic_path


@dataclass
class Progress:
    """Where the pipeline is: the stage (``settle`` | ``vibrate``), the settling done (s),
    the vibration steps done, the wall time spent vibrating (s), the vibration's steps in
    all (0: not yet set; ``simulation.until_steady`` lengthens it), whether the window's
    last blocks agreed, and where a chunk of vibration cut short by a signal was to end
    (``vibrobowl.stages.vibrate``)."""

    stage: str = "settle"
    settled: float = 0.0
    done: int = 0
    vib_time: float = 0.0
    total: int = 0
    steady: bool | None = None
    chunk_end: int = 0  # the vibration step a chunk a signal cut short was to end at (or 0)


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


_AFRESH = "remove it, or run without --resume to start afresh"


class _Foreign(Exception):
    """An archive without a vibrobowl checkpoint's record."""


@contextlib.contextmanager
def _reading(path):
    """Open checkpoint ``path`` as an archive of arrays, without pickled objects; every
    failure on the way a :class:`UserError` that says what is wrong with the file."""
    if path is None or not Path(path).is_file():
        raise UserError(f"--resume: no checkpoint '{path}' to resume from")
    path = Path(path)
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as fh:
            begun = fh.read(4) == b"PK\x03\x04"  # an archive's start without its end
        if begun:
            raise UserError(
                f"--resume: the checkpoint '{path}' is truncated (an .npz archive without "
                f"its end); " + _AFRESH
            )
        raise UserError(
            f"--resume: '{path}' is not a vibrobowl checkpoint (not an .npz archive); " + _AFRESH
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            yield data
    except _Foreign:
        raise UserError(
            f"--resume: '{path}' is not a vibrobowl checkpoint (no run record in it); " + _AFRESH
        ) from None
    except UserError:
        raise
    except Exception:  # a damaged archive, or records that do not fit: numpy's and
        # zipfile's words (pickle advice among them) would not help
        raise UserError(
            f"--resume: the checkpoint '{path}' is damaged or truncated; " + _AFRESH
        ) from None


def _record(path, data, scenario: Scenario) -> dict:
    """The checkpoint's record (its ``meta``), checked to be one and to be ``scenario``'s."""
    if "meta" not in data.files:
        raise _Foreign
    try:
        meta = json.loads(str(data["meta"][()]))
        identity = meta["scenario"]
        if not isinstance(meta["progress"], dict) or not isinstance(meta["observers"], dict):
            raise TypeError
    except (ValueError, KeyError, TypeError, IndexError):
        raise _Foreign from None
    if identity != _identity(scenario):
        raise UserError(
            f"--resume: the checkpoint '{path}' was written by a different "
            f"scenario (config or --set values); resume with the same ones"
        )
    return meta


def check(path: Path, scenario: Scenario) -> None:
    """That ``path`` is a checkpoint of ``scenario`` (its record only, quickly, before a run
    spends its set-up on it); a :class:`UserError` as :func:`load` gives it otherwise."""
    with _reading(path) as data:
        _record(path, data, scenario)


def load(path: Path, scenario: Scenario, observers) -> tuple[dict, Progress]:
    """Read the checkpoint at ``path`` for ``scenario``: restores ``observers`` and returns
    (the state's arrays, the progress). A missing, damaged, truncated or foreign checkpoint,
    or one another scenario wrote, is a :class:`UserError` that says which. Read without
    allowing pickled objects (a checkpoint holds arrays and JSON only)."""
    with _reading(path) as data:
        meta = _record(path, data, scenario)
        state = {k[6:]: data[k] for k in data.files if k.startswith("state/")}
        for obs in observers:
            prefix = f"{obs.name}/"
            obs.restore(
                meta["observers"][obs.name],
                {k[len(prefix) :]: data[k] for k in data.files if k.startswith(prefix)},
            )
        progress = _progress(path, meta["progress"])
        bad = next(
            (k for k, a in state.items() if a.dtype.kind == "f" and not np.isfinite(a).all()),
            None,
        )
        if bad is not None:
            raise UserError(
                f"--resume: the checkpoint '{path}' holds values of state/{bad} that are not "
                "finite numbers (a run that blew up, or a damaged file); " + _AFRESH
            )
    return state, progress


def _progress(path, record: dict) -> Progress:
    """The :class:`Progress` of a checkpoint's record, each value checked for its kind and
    range (a record edited or damaged would resume a run from nowhere)."""

    def count(v):
        return isinstance(v, int) and not isinstance(v, bool) and v >= 0

    def seconds(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v < math.inf

    checks = {
        "stage": lambda v: v in ("settle", "vibrate"),
        "settled": seconds,
        "done": count,
        "vib_time": seconds,
        "total": count,
        "steady": lambda v: v is None or isinstance(v, bool),
        "chunk_end": count,
    }
    # (a key missing is a record of an earlier version: its default; a field of Progress
    # without a check here is refused as unknown, so that none goes unchecked)
    wrong = sorted(set(record) - set(checks)) + [
        k for k, ok in checks.items() if k in record and not ok(record[k])
    ]
    whole = {**asdict(Progress()), **record}
    if not wrong and whole["total"] and whole["done"] > whole["total"]:
        wrong = ["done"]
    if not wrong and whole["chunk_end"] and not whole["done"] < whole["chunk_end"]:
        wrong = ["chunk_end"]
    if wrong:
        raise UserError(
            f"--resume: the checkpoint '{path}' is damaged (its progress record: "
            f"{', '.join(wrong)}); " + _AFRESH
        )
    return Progress(**record)


def restore_state(path: Path, state, arrays: dict) -> None:
    """``state.from_numpy(arrays)`` (the arrays :func:`load` gave), a :class:`UserError`
    where they do not fit the state."""
    try:
        state.from_numpy(arrays)
    except Exception:  # a missing field or one of another shape
        raise UserError(
            f"--resume: the checkpoint '{path}' is damaged (its state does not fit the "
            f"run); " + _AFRESH
        ) from None


# A signal's request to stop (its number; 0: none), set by the command line's handler
# (vibrobowl.cli) and acted on by the Checkpointer at the next chunk's end.
_stop = {"signal": 0}


def request_stop(signum: int) -> None:
    """Ask the running pipeline to save its checkpoint and stop after the current chunk."""
    _stop["signal"] = int(signum)


def stop_requested() -> int:
    """The signal that asked for a stop, or 0."""
    return _stop["signal"]


def clear_stop() -> None:
    _stop["signal"] = 0


class Interrupted(UserError):
    """A run stopped by a signal (SIGINT, SIGTERM) at a chunk's end, its checkpoint saved
    to ``path`` (None: not saved). Exits with 128 + the signal's number (130, 143)."""

    label = ""  # (the command line prints no "error:" before it)

    def __init__(self, signum: int, path: Path | None, simulated: str):
        import signal

        self.signum, self.path, self.simulated = signum, path, simulated
        self.exit_code = 128 + signum
        name = signal.Signals(signum).name
        saved = f"its checkpoint '{path}' holds {simulated}" if path else "no checkpoint saved"
        super().__init__(f"interrupted by {name}; {saved}")


class Checkpointer:
    """Saves the run's checkpoint to ``path`` every ``interval`` wall seconds
    (:meth:`maybe_save`, between chunks of steps); with ``path`` None, never. When a stop
    was requested (:func:`request_stop`) it saves at once and raises :class:`Interrupted`."""

    def __init__(self, path: Path | None, interval: float, scenario: Scenario):
        import time

        self.path, self.interval, self.scenario = path, interval, scenario
        self._clock = time.perf_counter
        self._last = self._clock()

    def maybe_save(self, state, progress: Progress, observers) -> None:
        stop = stop_requested()
        if self.path is not None and (stop or self._clock() - self._last >= self.interval):
            save(Path(self.path), self.scenario, state, progress, observers)
            self._last = self._clock()
        if stop:
            where = (
                f"{progress.settled:.3g} s of settling"
                if progress.stage == "settle"
                else f"{progress.done:,} steps of the vibration"
            )
            raise Interrupted(stop, self.path, where)
