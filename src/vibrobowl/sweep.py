"""Batch sweeps: many ``vibrobowl run`` cases from one YAML file, in parallel, resumable.

A sweep file::

    base: configs/quick.yaml            # relative to the sweep file, or absolute
    set: {simulation.duration: 1.0}     # overrides for every case
    axes:                               # key path → values
      machine.unbalance.separation_deg: [0, 30, 60, 90]
      media.radius: [0.002, 0.003]
    combine: product                    # or zip (axes of equal length, taken together)
    repeats: 2                          # seeds simulation.seed, seed + 1, ...

Each case is a ``vibrobowl run`` of the base config with the sweep's ``set``, the case's axis
values and its seed, run in a case worker (:mod:`vibrobowl.worker`): a process of the sweep's,
with its own Taichi and threads, that runs its cases one after another and keeps its Taichi
and compiled kernels between cases of the same shape. Layout of the output folder ``DIR``::

    DIR/sweep.yaml                      the resolved sweep (what --resume must match)
    DIR/cases/<case-id>/results.h5      the run's results (+ results.xdmf)
    DIR/cases/<case-id>/summary.json    the run's JSON summary + the case's axis values,
                                        written last and atomically: a case is complete
                                        exactly when it has one
    DIR/cases/<case-id>/error.txt       why a case failed (the sweep goes on)
    DIR/summary.csv                     one row per case: id, axis values, seed, status,
                                        error, the summary keys (a key holding a
                                        mapping as a column a member:
                                        bowl_amplitude_mm.x …)

``--resume`` runs only the cases without a summary.json (an interrupted case goes on from
its run's checkpoint when it has one). Cases run on a local pool of ``--workers``
processes, each given ``simulation.threads`` = cores // workers (so workers × threads ≤
cores; a ``simulation.threads`` in the sweep's ``set`` or axes wins), or on a Dask cluster
(``--dask ADDRESS``, or ``local`` for a LocalCluster on this machine; the workers must see
the same files).
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import math
import os
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import config
from . import worker as worker_process
from .budget import ROWS_AS_ENV
from .errors import ConfigError, UserError
from .kernels.awake import CASES_AT_ONCE
from .summary import RunSummary

SUMMARY_KEYS = RunSummary.keys()  # summary.csv's columns after the case's own
# More cases than this is a slip (repeats: 1e9, or an axis too many), not a sweep: refused
# before the cases are built (each is a config validated, then a process)
MAX_CASES = 10_000


class SweepSpec(BaseModel):
    """The sweep file's schema."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, populate_by_name=True)

    base: str
    set_: dict[str, Any] = Field(default_factory=dict, alias="set")
    axes: dict[str, list[Any]]
    combine: Literal["product", "zip"] = "product"
    repeats: int = Field(default=1, ge=1)


@dataclass(frozen=True)
class Case:
    id: str
    values: dict  # axis key path → value
    repeat: int
    seed: int
    overrides: tuple  # --set items, the sweep's then the case's


@dataclass
class Sweep:
    spec: SweepSpec
    base: Path  # absolute
    cases: list = field(default_factory=list)

    def resolved(self) -> dict:
        """What DIR/sweep.yaml holds: the spec with the base made absolute, and the cases."""
        return {
            "base": str(self.base),
            "set": dict(self.spec.set_),
            "axes": {k: list(v) for k, v in self.spec.axes.items()},
            "combine": self.spec.combine,
            "repeats": self.spec.repeats,
            "cases": [{"id": c.id, "values": c.values, "seed": c.seed} for c in self.cases],
        }


def _item(key: str, value: Any) -> str:
    """``key=value`` for ``--set``, the value written so that it reads back as it was."""
    return f"{key}={_flow(value)}"


def _flow(value: Any) -> str:
    # JSON is YAML, but for the non-finite floats: JSON's NaN and Infinity read back as
    # strings, YAML's .nan and .inf as the numbers (which the config then names as such)
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    return json.dumps(value, default=str)  # (a YAML date, say: the config names it)


def read_spec(path: str | Path) -> SweepSpec:
    """The sweep file's keys, read as configs and ``--set`` values are
    (:func:`vibrobowl.config.read_yaml`) and checked against :class:`SweepSpec` alone."""
    path = Path(path)
    data = config.read_yaml(path, "sweep file")
    if not isinstance(data, dict):
        raise ConfigError(f"sweep file '{path}' must hold a mapping (base:, axes:, ...)")
    if "base" not in data and set(data) & set(config.Scenario.model_fields):
        raise ConfigError(
            f"sweep file '{path}' is a scenario config (machine:, bowl:, ...), not a sweep: "
            f"run it with `vibrobowl run {path}`, or sweep it from a file of base: {path} "
            "and axes:"
        )
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        problems = []
        for e in exc.errors():
            where = ".".join(str(p) for p in e["loc"]) or "(top level)"
            where = where if where.isprintable() else repr(where)  # (one line a problem)
            if e["type"] == "extra_forbidden":
                problems.append(
                    f"{where}: unknown key (allowed: base, set, axes, combine, repeats)"
                )
            else:
                problems.append(f"{where}: {' '.join(e['msg'].split())}")
        raise ConfigError(f"invalid sweep file '{path}':\n  " + "\n  ".join(problems)) from None
    return spec


def load(path: str | Path) -> Sweep:
    """Read and validate a sweep file; every case's config is validated too (so a wrong key
    path or value fails here, naming it, before anything runs)."""
    path = Path(path)
    spec = read_spec(path)
    base = Path(spec.base)
    if not base.is_absolute():
        base = (path.parent / base).resolve()
    if not base.is_file():
        raise ConfigError(f"sweep file '{path}': base '{spec.base}' is no file ({base})")
    if not spec.axes:
        raise ConfigError(
            f"sweep file '{path}': axes is empty; give at least one key path with its values"
        )
    for key, values in spec.axes.items():
        if not values:
            raise ConfigError(f"sweep file '{path}': axes.{key} is empty; give it values")
    lengths = {k: len(v) for k, v in spec.axes.items()}
    if spec.combine == "zip" and len(set(lengths.values())) > 1:
        raise ConfigError(
            f"sweep file '{path}': combine: zip needs axes of equal length, "
            f"got " + ", ".join(f"{k}: {n}" for k, n in lengths.items())
        )
    combinations = (
        math.prod(lengths.values())
        if spec.combine == "product"
        else len(next(iter(spec.axes.values())))
    )
    if combinations * spec.repeats > MAX_CASES:
        raise ConfigError(
            f"sweep file '{path}': {combinations:,} combinations of the axes × "
            f"{spec.repeats:,} repeats = {combinations * spec.repeats:,} cases, more than "
            f"{MAX_CASES:,}; split the sweep, or lower repeats"
        )
    keys = list(spec.axes)
    combos = (
        list(zip(*spec.axes.values()))
        if spec.combine == "zip"
        else list(itertools.product(*spec.axes.values()))
    )
    common = [_item(k, v) for k, v in spec.set_.items()]
    sweep = Sweep(spec, base)
    for i, combo in enumerate(combos):
        values = dict(zip(keys, combo))
        items = common + [_item(k, v) for k, v in values.items()]
        try:
            scenario = config.load(base, items)
        except ConfigError as exc:
            raise ConfigError(f"sweep file '{path}', case {values}: {exc}") from None
        if scenario.simulation.seed + spec.repeats - 1 > config.MAX_SEED:
            raise ConfigError(
                f"sweep file '{path}', case {values}: repeats = {spec.repeats} take seeds "
                f"up to {scenario.simulation.seed + spec.repeats - 1}, more than "
                f"simulation.seed's most, {config.MAX_SEED}"
            )
        for r in range(spec.repeats):
            seed = scenario.simulation.seed + r
            case_id = f"case_{i:04d}" + (f"_r{r}" if spec.repeats > 1 else "")
            overrides = tuple(items + ([_item("simulation.seed", seed)] if r else []))
            sweep.cases.append(Case(case_id, values, r, seed, overrides))
    _refuse_repeated_runs(path, sweep.cases)
    return sweep


def _refuse_repeated_runs(path: Path, cases: list) -> None:
    """A :class:`ConfigError` for two cases that are one run: the same values of the axes
    (an axis value given twice) with the same seed (a ``simulation.seed`` axis whose
    repeats take each other's seeds). Their results would be the same and counted as two."""
    seen: dict = {}
    for c in cases:
        values = {k: v for k, v in c.values.items() if k != "simulation.seed"}
        key = (_flow(_plain(values)), c.seed)
        first = seen.setdefault(key, c)
        if first is not c:
            raise ConfigError(
                f"sweep file '{path}': cases {first.id} and {c.id} are one run (values "
                f"{values}, seed {c.seed}): give each axis value once, and use repeats "
                "or a simulation.seed axis for the seeds, not both"
            )


def _plain(value: Any) -> Any:
    """``value`` with whole floats as integers (90.0 and 90 are one angle), for comparing."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


# --------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------
def case_dir(out: Path, case: Case) -> Path:
    return Path(out) / "cases" / case.id


def case_summary(out: Path, case: Case) -> dict | None:
    """The case's ``summary.json``, or None when it has none, or one that cannot be read as
    a summary (a damaged file: the case runs again on ``--resume``)."""
    try:
        summary = json.loads((case_dir(out, case) / "summary.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return summary if isinstance(summary, dict) else None


def is_complete(out: Path, case: Case) -> bool:
    return case_summary(out, case) is not None


def _die_with_parent():  # pragma: no cover - runs in the child
    """Linux: a case worker is killed when the thread of the sweep that started it ends (no
    orphan writing a result after a kill; close a worker before its thread ends)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


# The case workers running a case now (this process's threads'), for forward_signal
_live: set = set()
_live_guard = threading.Lock()


def forward_signal(signum: int) -> None:
    """Pass ``signum`` (SIGINT, SIGTERM) on to the cases running now: each saves its
    checkpoint and stops (``vibrobowl run``'s handling), to be resumed with the sweep."""
    with _live_guard:
        running = list(_live)
    for proc in running:
        with contextlib.suppress(OSError):
            proc.send_signal(signum)


def stop_here(signum: int) -> None:
    """In a Dask worker's process: stop as a signal would stop this process's sweep — no new
    case starts, the running ones save their checkpoints and stop (``client.run`` calls it
    on every worker when the sweep is signalled)."""
    from .checkpoint import request_stop

    request_stop(signum)
    forward_signal(signum)


def _stop_workers_on_signal(client, done: threading.Event) -> threading.Thread:
    """A thread that waits for this process's stop request (a signal: the command line's
    handler sets it) and passes it on to every Dask worker (:func:`stop_here`); it ends with
    ``done``. The cases run in the workers' processes, out of this one's reach."""
    from .checkpoint import stop_requested

    def watch():
        while not done.wait(0.2):
            signum = stop_requested()
            if signum:
                with contextlib.suppress(Exception):  # (a cluster going away)
                    client.run(stop_here, signum)
                return

    thread = threading.Thread(target=watch, name="vibrobowl-dask-stop", daemon=True)
    thread.start()
    return thread


def run_case(
    base: str, out: str, case: Case, threads: int, together: int = 1, rows_as: str = ""
) -> dict:
    """Run one case as ``vibrobowl run`` would, in this thread's case worker
    (:mod:`vibrobowl.worker`: a process kept from one case to the next); write its
    summary.json (atomically, last) or error.txt. ``together``: how many cases run at once
    on this machine (``keep_awake: auto`` keeps no cores awake when more than one does);
    ``rows_as``: the counts its model has rows for (:func:`vibrobowl.dem.setup.rows_as`).
    Returns {"id", "status", "error", "summary"}; status "pending" for a case a signal
    stopped (or kept from starting), its checkpoint kept."""
    from .checkpoint import path_for, stop_requested
    from .results import atomic_path

    pending = {"id": case.id, "status": "pending", "error": None, "summary": None}
    if stop_requested():  # the sweep is stopping: start nothing new
        return pending
    folder = case_dir(Path(out), case)
    folder.mkdir(parents=True, exist_ok=True)
    result = folder / "results.h5"
    checkpoint = path_for(result)
    items = list(case.overrides)
    if not any(i.startswith("simulation.threads=") for i in items):  # the sweep's own wins
        items.append(_item("simulation.threads", threads))
    env = {CASES_AT_ONCE: str(together), ROWS_AS_ENV: rows_as}
    worker = _thread_worker()

    def launch(resume):
        return worker.run(str(base), items, str(result), resume, env)

    resume = checkpoint.is_file()
    outcome = launch(resume)
    stale = ("different scenario", "start afresh")  # (checkpoint.load's words)
    if outcome.returncode != 0 and resume and any(w in outcome.stderr for w in stale):
        checkpoint.unlink(missing_ok=True)  # a stale or damaged checkpoint: start afresh
        outcome = launch(False)
    stopped = stop_requested()
    if stopped and outcome.returncode in (128 + stopped, -stopped):
        return pending  # stopped by the sweep's signal (its checkpoint saved, if it began)
    if outcome.returncode != 0:
        lines = [line for line in outcome.stderr.strip().splitlines() if line.strip()]
        error = lines[-1] if lines else f"exit status {outcome.returncode}"
        with atomic_path(folder / "error.txt") as tmp:
            tmp.write_text(outcome.stderr)
        return {"id": case.id, "status": "failed", "error": error, "summary": None}
    summary = json.loads(outcome.stdout)
    record = {
        "case": case.id,
        "values": case.values,
        "repeat": case.repeat,
        "seed": case.seed,
        **summary,
    }
    (folder / "error.txt").unlink(missing_ok=True)
    with atomic_path(folder / "summary.json") as tmp:
        tmp.write_text(json.dumps(record, indent=1))
    return {"id": case.id, "status": "done", "error": None, "summary": summary}


# each thread's case worker (the local pool's threads, a Dask worker's), kept between its
# cases; close_workers ends them
_workers: dict[int, worker_process.Worker] = {}


def _thread_worker() -> worker_process.Worker:
    key = threading.get_ident()
    with _live_guard:
        found = _workers.get(key)
        if found is None:
            preexec = _die_with_parent if sys.platform == "linux" else None
            found = _workers[key] = worker_process.Worker(_live, _live_guard, preexec)
    return found


def close_workers(this_thread: bool = False) -> None:
    """End this process's case workers (each exits as a process does, Taichi writing its
    cache; one running a case, once it ends), or only this thread's; the next case starts
    a new one. A Dask worker's are closed so by the sweep, while the threads that started
    them live (a worker dies with its thread: Linux's PR_SET_PDEATHSIG)."""
    with _live_guard:
        if this_thread:
            mine = _workers.pop(threading.get_ident(), None)
            found = [mine] if mine is not None else []
        else:
            found = list(_workers.values())
            _workers.clear()
    for w in found:
        w.retire()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def run(
    sweep: Sweep,
    out: Path,
    workers: int | None = None,
    dask: str | None = None,
    resume: bool = False,
    progress=None,
) -> list[dict]:
    """Run the sweep's cases into folder ``out``; returns one record per case (in order).

    A sweep that ends in an error before any case began leaves no trace in ``out``: the
    ``sweep.yaml`` it wrote and the folder it made are removed."""
    from . import lock

    out = Path(out)
    made: list[Path] = []
    try:
        made += _folder(out)
        with lock.holding(out / ".lock", str(out)):  # one sweep at a time in this folder
            made += _prepare(sweep, out, resume)
            return _run_cases(sweep, out, workers, dask, progress)
    except BaseException:
        if not (out / "cases").exists():  # no case began (a cluster not reached, say):
            _unmake(made)  # nothing of this sweep is left to resume
        raise


def _run_cases(sweep, out, workers, dask, progress) -> list[dict]:
    todo = [c for c in sweep.cases if not is_complete(out, c)]
    # the cases of a shape next to each other, the most grains and parts first, then
    # the smallest grid cells (the longest grids: small grains, a thin skin), in their
    # order otherwise: a case worker keeps its compiled kernels from one case to the
    # next only within a shape, and for a case no larger than the one before
    shapes, sizes, counts = _shapes(sweep, sweep.cases)

    def order(c):
        return shapes[c.id], -sizes[c.id][0], -sizes[c.id][1], sizes[c.id][2]

    todo.sort(key=order)
    # and each case's model sized as its shape's largest (vibrobowl.dem.setup.rows_as):
    # one model shape a case shape, served by the one before in a worker, and found in
    # Taichi's cache on disk by a fresh worker whichever of the cases it starts with —
    # the largest of the whole sweep, done cases included, so that a resumed sweep
    # builds the model shapes its first run built (and compiled)
    largest: dict = {}
    for c in sorted(sweep.cases, key=order):
        largest.setdefault(shapes[c.id], counts[c.id])
    rows_as = {c.id: largest[shapes[c.id]] for c in todo}
    records: dict[str, dict] = {}
    if dask is None:
        workers = max(1, min(workers or 1, len(todo) or 1))
        threads = max(1, _cores() // workers)
        _run_local(sweep, out, todo, shapes, rows_as, workers, threads, records, progress)
    else:
        _run_dask(sweep, out, todo, rows_as, dask, workers, records, progress)
    return write_table(sweep, out, records)


def _shapes(sweep: Sweep, cases: list) -> tuple[dict, dict, dict]:
    """Each case's shape (:func:`vibrobowl.worker.signature`), as the index of the first
    case of that shape, its size (grains, parts, broad-phase cell) and its counts
    (:func:`vibrobowl.worker.shape`), by case id."""
    first: dict = {}
    signed: dict = {}  # (a seed is shape-free: one config loaded for a case's repeats)
    shapes, sizes, counts = {}, {}, {}
    for i, c in enumerate(cases):
        items = tuple(o for o in c.overrides if not o.startswith("simulation.seed="))
        if items not in signed:
            signed[items] = worker_process.shape(sweep.base, items) or (None, (0, 0, 0.0), "")
        key, sizes[c.id], counts[c.id] = signed[items]
        shapes[c.id] = first.setdefault(key, i)
    return shapes, sizes, counts


class _Plan:
    """Which case a local worker runs next: another of the shape it ran last; else the
    first of a shape no other worker runs; else the first left. So that with several
    workers and shapes each worker stays with a shape (its kernels kept) while the shapes
    last."""

    def __init__(self, cases: list, shapes: list):
        self._left = list(zip(shapes, cases))
        self._running: dict = {}  # worker → the shape it runs
        self._lock = threading.Lock()

    def take(self, me):
        with self._lock:
            if not self._left:
                self._running.pop(me, None)
                return None
            mine = self._running.get(me)
            others = {k for w, k in self._running.items() if w != me}
            pick = next((i for i, (k, _) in enumerate(self._left) if k == mine), None)
            if pick is None:
                pick = next((i for i, (k, _) in enumerate(self._left) if k not in others), 0)
            shape, case = self._left.pop(pick)
            self._running[me] = shape
            return case

    def stop(self) -> None:
        with self._lock:
            self._left.clear()


def _folder(out: Path) -> list[Path]:
    """Make the sweep's folder ``out``; returns ``[out]`` if it was not there before (for
    :func:`_unmake`), else ``[]``."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out '{out}' is a file; give a directory")
    from .results.files import make_folder

    return [out] if make_folder(out, f"--out '{out}': cannot make the folder") else []


def _prepare(sweep: Sweep, out: Path, resume: bool) -> list[Path]:
    """Check folder ``out`` against the sweep (a new one, or the same sweep's with
    ``resume``) and write its ``sweep.yaml``; returns ``[sweep.yaml]`` if it was not there
    before (for :func:`_unmake`), else ``[]``."""
    from .results import atomic_path

    resolved = config.dump_yaml(sweep.resolved())  # (read back alike by vibrobowl report)
    saved = out / "sweep.yaml"
    if saved.is_file():
        if not resume:
            raise UserError(f"'{out}' already holds a sweep; --resume it, or choose another --out")
        try:
            before = saved.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"--resume: '{saved}' cannot be read ({exc})") from None
        if before != resolved:
            try:
                kept = config.parse_yaml(before)
            except yaml.YAMLError:
                kept = None
            if not isinstance(kept, dict) or "cases" not in kept:
                raise UserError(
                    f"--resume: '{saved}' is damaged (not the resolved sweep `vibrobowl "
                    "sweep` writes); the cases' results are kept in cases/: start the sweep "
                    "in another folder"
                )
            raise UserError(
                f"--resume: '{saved}' was written by a different sweep (base, "
                f"set, axes or repeats changed); resume with the same sweep file"
            )
    elif resume and (out / "cases").exists():
        raise UserError(f"--resume: '{out}' has no sweep.yaml; it is not a sweep's folder")
    made = [] if saved.is_file() else [saved]
    with atomic_path(saved) as tmp:
        tmp.write_text(resolved)
    return made


def _unmake(made: list[Path]) -> None:
    """Remove what :func:`_prepare` made, the file before its folder (a folder only if
    nothing else was put in it)."""
    for path in reversed(made):
        with contextlib.suppress(OSError):
            path.rmdir() if path.is_dir() else path.unlink()


def _run_local(sweep, out, todo, shapes, rows_as, workers, threads, records, progress):
    import queue

    plan = _Plan(todo, [shapes[c.id] for c in todo])
    finished: queue.Queue = queue.Queue()

    base = str(sweep.base)

    def drain(me):  # one worker's cases, one after another
        try:
            while (case := plan.take(me)) is not None:
                finished.put(run_case(base, str(out), case, threads, workers, rows_as[case.id]))
        except BaseException as exc:  # (reported by the sweep's thread, once all are done)
            plan.stop()
            finished.put(exc)
        finally:
            # its worker ends while this thread lives: the worker dies with the thread that
            # started it (PR_SET_PDEATHSIG), killed before Taichi could write its cache
            close_workers(this_thread=True)
            finished.put(None)

    # threads only wait on their case workers' processes: the processes are the pool
    pool = [threading.Thread(target=drain, args=(k,), daemon=True) for k in range(workers)]
    errors = []
    try:
        for thread in pool:
            thread.start()
        ended = 0
        while ended < len(pool):
            item = finished.get()
            if item is None:
                ended += 1
            elif isinstance(item, BaseException):
                errors.append(item)
            else:
                _record(item, records, len(todo), progress)
    finally:
        plan.stop()
        for thread in pool:
            thread.join()
    if errors:
        raise errors[0]


def _record(rec: dict, records: dict, total: int, progress) -> None:
    records[rec["id"]] = rec
    if progress:
        progress(len(records), total, rec)


def _run_dask(sweep, out, todo, rows_as, address, workers, records, progress):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise UserError(
            "--dask needs Dask's distributed scheduler: pip install "
            "'dask[distributed]' (or the vibrobowl[dask] extra)"
        ) from None
    cluster = None
    try:
        if address == "local":
            n = max(1, workers or _cores())
            cluster = LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
            )
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout=30)
            except (OSError, TimeoutError) as exc:
                raise UserError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
            except ValueError as exc:  # (no scheme or port: "not a url")
                raise UserError(
                    f"--dask {address!r}: not a scheduler's address ({exc}); give "
                    "tcp://HOST:PORT, or local"
                ) from None
        with client:
            # a LocalCluster shares this machine's cores; on a remote cluster a case takes one
            # thread (run one Dask worker per core there)
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            threads = max(1, _cores() // n_workers) if address == "local" else 1
            futures = [
                client.submit(
                    run_case,
                    str(sweep.base),
                    str(out),
                    c,
                    threads,
                    # a LocalCluster's workers share this machine; a remote cluster's may
                    n_workers,
                    rows_as[c.id],
                    key=f"vibrobowl-{out.resolve()}-{c.id}",
                    pure=False,
                )
                for c in todo
            ]
            done = threading.Event()
            watcher = _stop_workers_on_signal(client, done)
            try:
                for f in as_completed(futures):
                    _record(f.result(), records, len(todo), progress)
            finally:
                done.set()
                watcher.join(5)
                with contextlib.suppress(Exception):  # (a cluster going away)
                    client.run(close_workers)  # the workers' case workers
    finally:
        if cluster is not None:
            cluster.close()


def write_table(sweep: Sweep, out: Path, records: dict | None = None) -> list[dict]:
    """DIR/summary.csv from the cases' folders (atomically); returns its rows."""
    from .results import atomic_path

    rows = []
    for c in sweep.cases:
        folder = case_dir(out, c)
        row = {
            "case": c.id,
            **{k: c.values[k] for k in sweep.spec.axes},
            "repeat": c.repeat,
            "seed": c.seed,
        }
        summary = case_summary(out, c)
        if summary is not None:
            row.update(status="done", error="", **RunSummary.flat(summary))
        else:
            rec = (records or {}).get(c.id)
            error = rec["error"] if rec else ""
            if not error and (folder / "error.txt").is_file():
                lines = (folder / "error.txt").read_text().strip().splitlines()
                error = lines[-1] if lines else "failed"
            row.update(
                status="failed" if error else "pending",
                error=error,
                **RunSummary.flat({}),
            )
        rows.append(row)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    with atomic_path(out / "summary.csv") as tmp:
        tmp.write_text(buf.getvalue())
    return rows
