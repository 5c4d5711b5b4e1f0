"""A sweep's case worker: one process that runs ``vibrobowl run`` cases one after another.

A fresh process per case paid Python's imports and Taichi's start (several seconds) for
every case, and compiled every kernel again or loaded it from Taichi's cache on disk. A
worker keeps its Python, its Taichi and its pool of Taichi objects
(:mod:`vibrobowl.dem.pool`) from one case to the next, so that a case of the shape of the
one before compiles nothing. Each case is ``vibrobowl run`` itself (:func:`vibrobowl.cli
.main`, with the command line a process of its own would get); its stdout and stderr go to
files of its own, as a process's would.

Taichi is kept only between cases whose configs differ in nothing but :data:`SHAPE_FREE`
(the machine, its motion and whether the charge loads it, the contact properties, the
materials' properties and names — their number is compiled in, rounded up to 4, 8, … —,
the seed, the durations, the time step …), the counts of :data:`COUNTS` (the grains, the
fill level; and the parts of each kind, whose material is free too: :data:`PART_FREE`)
and the sizes of :data:`SIZES` (the grains' radius, the lists' skin, the bowl). Cases that
differ in shape-free keys alone build models of the same shape; a model with rows for more
particles and parts, and grid and mesh fields at least as long, serves a case of fewer or
larger grains (vibrobowl.dem.model), so a case of fewer grains or parts, or of larger
grains, than the one before finds its kernels compiled too
(:func:`vibrobowl.sweep.run` orders a sweep's cases so, the largest first); one that the
model left by the case before cannot serve starts Taichi anew when it builds its model
(:func:`vibrobowl.kernels.runtime.restart_unless_reused`), as before any other case:
Taichi's cache on disk keys a kernel by its fields' ids, which count from Taichi's start,
so a process that had made other fields first would miss the cache and compile
everything. Which keys are listed changes the speed only: a case that could have kept
Taichi restarts it, one that keeps it and needs other shapes compiles them; the pool gives
a reused object the bits of a new one.

A worker stops after a case that did not end well (an error, a signal: the process may be
left in any state) and when its input closes. A signal while no case runs stops it too.

The protocol (private to :mod:`vibrobowl.sweep`): one JSON request a line on stdin
(``config``, ``set``, ``out``, ``resume``, ``stdout``, ``stderr`` file paths, ``env``), one
JSON reply a line on the worker's stdout (``code``: the exit status ``vibrobowl run`` would
have had; ``compiled``: kernels compiled for the case; ``kept``: whether Taichi was kept).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

# the key paths whose values decide no field's shape and no number a kernel compiles in:
# cases that differ only in these keep Taichi and the pool (see the module)
SHAPE_FREE = (
    "machine",
    # one-way or coupled: the kernels read the mode (vibrobowl.dem.machine), the rest is the
    # host's
    "motion",
    "design",
    "finishing",
    # the contact law's numbers: the material-pair tables are fields, and a material's
    # properties fill them (of the materials only their number, rounded up, is compiled in:
    # the tables' rows, vibrobowl.budget.material_rows_for); which material the grains are
    # is a number a particle
    "contacts",
    "media.material",
    "simulation.seed",
    "simulation.duration",
    "simulation.settle_time",
    "simulation.measure_from",
    "simulation.until_steady",
    # the time step is a kernel's argument, the overlap limit a field; the sort, the
    # spinners, the blocks and the maps are the host's
    "simulation.time_step",
    "simulation.rayleigh_fraction",
    "simulation.max_overlap",
    "simulation.sort_every",
    "simulation.keep_awake",
    "simulation.blocks",
    "output.path",
    "output.snapshot_interval",
    "output.checkpoint_interval",
    "output.energy_map",
)
# the counts a case worker keeps Taichi across as well (a kept model's rows serve fewer):
# the grains (or the fill level) and each kind of part's
COUNTS = ("media.count", "media.fill_level")
# and the sizes: the grains' radius, the lists' skin and the bowl decide the lengths of the
# grids' and the mesh's fields, which a kept model's longer ones serve
# (vibrobowl.dem.model._rounded; the bowl's material is a number the kernels read); a case
# whose fields the kept model's are too short for starts Taichi anew. (So the sweep runs a
# shape's cases of one count from the smallest broad-phase cell on, which the radius and
# the skin set together: the size :func:`shape` gives.)
SIZES = ("media.radius", "simulation.skin", "bowl")
# a part group's keys of no shape: its count (rows a kept model's serve) and its material
PART_FREE = ("count", "material")


# --------------------------------------------------------------------------------------
# the sweep's side
# --------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """A case's end, as a process of its own would have given it."""

    returncode: int
    stdout: str
    stderr: str
    compiled: int | None = None  # kernels compiled for it (None: the worker died)
    kept: bool = False  # whether it ran in the Taichi of the case before


class Worker:
    """A worker process, started at the first case; ``run`` hands it a case. Not for use
    from several threads at once. ``live``: a set (with ``guard``, its lock) that holds
    the process while a case runs, for the sweep's signal forwarding."""

    def __init__(self, live: set, guard: threading.Lock, preexec=None):
        self.proc: subprocess.Popen | None = None
        self._live, self._guard, self._preexec = live, guard, preexec
        self._busy = self._retiring = False

    def _start(self) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "-m", "vibrobowl.worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,  # (each case's stderr goes to its own file)
            text=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            preexec_fn=self._preexec,
            # a session of its own: a terminal's Ctrl-C (SIGINT to its process group) reaches
            # the sweep alone, which passes it on once; a case that got it twice, from the
            # terminal and from the sweep, stopped at once without saving its checkpoint
            start_new_session=True,
        )

    def run(self, config: str, items: list, out: str, resume: bool, env: dict) -> Outcome:
        """Run one case; ``items``: its ``--set`` values; ``env``: variables it sees."""
        with self._guard:
            self._busy, self._retiring = True, False
        try:
            return self._run(config, items, out, resume, env)
        finally:
            with self._guard:
                self._busy = False
                retiring = self._retiring
            if retiring:
                self.close()

    def retire(self) -> None:
        """Close the worker now if no case runs in it, else once its case ends (a Dask
        worker's may be running another sweep's case)."""
        with self._guard:
            self._retiring = self._busy
        if not self._retiring:
            self.close()

    def _run(self, config, items, out, resume, env) -> Outcome:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        proc = self.proc
        files = [_Output() for _ in range(2)]  # the case's stdout and stderr
        request = dict(config=config, set=items, out=out, resume=resume, env=env)
        request.update(stdout=files[0].path, stderr=files[1].path)
        with self._guard:
            self._live.add(proc)
        try:
            reply = None
            from .checkpoint import stop_requested  # (h5py and the results: not at import)

            stop = stop_requested()
            if stop:  # (the sweep's signal came before it could pass it on: run nothing)
                return Outcome(128 + stop, "", "")
            with contextlib.suppress(BrokenPipeError, OSError):
                proc.stdin.write(json.dumps(request) + "\n")
                proc.stdin.flush()
                line = proc.stdout.readline()
                reply = json.loads(line) if line else None
            if reply is None:  # the worker died (killed, out of memory, a crash)
                code = proc.wait()
                self.proc = None
            else:
                code = int(reply["code"])
            texts = [f.text() for f in files]
        finally:
            with self._guard:
                self._live.discard(proc)
            for f in files:
                f.close()
        if reply is None:
            how = f"signal {-code}" if code < 0 else f"status {code}"
            texts[1] += f"\nvibrobowl sweep: the case's worker process ended ({how})\n"
            return Outcome(code, texts[0], texts[1])
        if code != 0:  # the worker ends after such a case: reap it
            self.close()
        return Outcome(code, texts[0], texts[1], int(reply["compiled"]), bool(reply["kept"]))

    def close(self) -> None:
        """End the worker (it finishes as a process does: Taichi writes its cache)."""
        proc, self.proc = self.proc, None
        if proc is None:
            return
        with contextlib.suppress(OSError):
            proc.stdin.close()
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        with contextlib.suppress(OSError):
            proc.stdout.close()


class _Output:
    """A temporary file a case's worker writes to (``path``): nameless where /proc lets the
    worker open this process's descriptor, so that nothing is left on disk whoever is
    killed; else a named file, removed by :meth:`close`."""

    def __init__(self):
        self._file = tempfile.TemporaryFile("w+b")
        self.path = f"/proc/{os.getpid()}/fd/{self._file.fileno()}"
        self._named = not os.path.exists(self.path)
        if self._named:
            self._file.close()
            fd, self.path = tempfile.mkstemp(prefix="vibrobowl-case-")
            os.close(fd)

    def text(self) -> str:
        if self._named:
            return Path(self.path).read_text(errors="replace")
        self._file.seek(0)
        return self._file.read().decode(errors="replace")

    def close(self) -> None:
        self._file.close()
        if self._named:
            Path(self.path).unlink(missing_ok=True)


# --------------------------------------------------------------------------------------
# the worker's side
# --------------------------------------------------------------------------------------
_signalled = {"signum": 0}


def _on_signal(signum, _frame):  # pragma: no cover - runs in the worker
    """No case runs (a run's own handler is in place while one does): stop here."""
    from .checkpoint import request_stop

    _signalled["signum"] = signum
    request_stop(signum)


def _without(data: dict, paths) -> dict:
    """``data`` (a nested mapping) without the key paths ``paths``."""
    out = dict(data)
    heads: dict[str, list] = {}
    for path in paths:
        head, _, rest = path.partition(".")
        if rest:
            heads.setdefault(head, []).append(rest)
        else:
            out.pop(head, None)
    for head, rests in heads.items():
        if isinstance(out.get(head), dict):
            out[head] = _without(out[head], rests)
    return out


def signature(config: str, items) -> str | None:
    """Which cases a worker keeps Taichi between: the config without :data:`SHAPE_FREE`,
    the counts (:data:`COUNTS`, each part's) and the sizes (:data:`SIZES`), as text (None:
    the config does not load; the run will say why)."""
    found = shape(config, items)
    return None if found is None else found[0]


def shape(config: str, items) -> tuple[str, tuple[int, int, float], str] | None:
    """(:func:`signature`, the case's size: its grains — as the parametric channel's fill
    level gives them for a mesh bowl, in the order of the fill levels —, its parts and its
    broad-phase cell (m, the largest grain's diameter and the skin: the smaller, the longer
    its grids — the particles' and, with the grain's reach, the mesh's), its counts as
    :func:`vibrobowl.dem.setup.rows_as` takes them), or None where the config does not
    load."""
    from . import config as configs
    from .budget import grid_cell, list_skin, material_rows_for
    from .dem.packing import fill_count
    from .errors import UserError

    try:
        scenario = configs.load(config, items)
    except UserError:
        return None
    data = scenario.model_dump(mode="json")
    # (a relative path in the config resolves against its folder)
    data["_folder"] = str(Path(config).resolve().parent)
    data = _without(data, SHAPE_FREE + COUNTS + SIZES)
    # (the materials' properties and names are free: the tables' rows are compiled in)
    data["materials"] = material_rows_for(len(data["materials"]))
    data["parts"] = [{k: v for k, v in g.items() if k not in PART_FREE} for g in data["parts"]]
    media, parts = scenario.media, [g.count for g in scenario.parts]
    largest, smallest = (getattr(media.radius, k, media.radius) for k in ("max", "min"))
    cell = grid_cell(largest, list_skin(scenario.simulation.skin, smallest))
    size = fill_count(scenario.bowl, media), sum(parts), cell
    counts = {"media": {"count": media.count, "fill_level": media.fill_level}, "parts": parts}
    return json.dumps(data, sort_keys=True), size, json.dumps(counts)


def _compiled() -> int:
    if "taichi" not in sys.modules:
        return 0
    from taichi.lang import impl

    try:
        return sum(len(k.compiled_kernels) for k in impl.get_runtime().kernels)
    except Exception:  # (no program yet)
        return 0


@contextlib.contextmanager
def _output_to(stdout: str, stderr: str):
    """The process's stdout and stderr (the file descriptors: Taichi's own messages too)
    into these files, for the time of a case."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    opened = [os.open(p, os.O_WRONLY | os.O_TRUNC) for p in (stdout, stderr)]
    os.dup2(opened[0], 1)
    os.dup2(opened[1], 2)
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, old in zip((1, 2), saved):
            os.dup2(old, fd)
            os.close(old)
        for fd in opened:
            os.close(fd)


def _case(request: dict, previous: str | None) -> tuple[dict, str | None]:
    """Run one request; returns the reply and the case's signature."""
    import traceback

    from . import cli
    from .kernels import runtime

    os.environ.update(request["env"])
    with _output_to(request["stdout"], request["stderr"]):
        mine = signature(request["config"], request["set"])
        kept = mine is not None and mine == previous
        if kept:  # (unless the model left by the case before cannot serve this one)
            runtime.restart_unless_reused()
        else:
            runtime.restart_at_next_init()  # (its fields' ids count from zero: see the module)
        argv = ["run", request["config"], "--out", request["out"], "--json"]
        for item in request["set"]:
            argv += ["--set", item]
        argv += ["--resume"] if request["resume"] else []
        starts, before = runtime.starts(), _compiled()
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # (argparse)
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:  # a defect: what a process of its own would have printed
            traceback.print_exc()
            code = 1
        finally:
            runtime.take_restart_unless_reused()  # (a case that built no model)
        if runtime.starts() != starts:  # (a restart forgets what was compiled)
            kept, before = False, 0
        compiled = _compiled() - before
    return {"code": code, "compiled": compiled, "kept": kept}, mine


def main() -> int:  # pragma: no cover - runs in the worker
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    quiet = os.open(os.devnull, os.O_WRONLY)
    os.dup2(quiet, 1)  # (between cases nothing may reach the replies)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)
    from . import cli, simulate  # noqa: F401  (imported while no case waits)

    previous = None
    for line in sys.stdin:
        if _signalled["signum"]:
            break
        reply, previous = _case(json.loads(line), previous)
        replies.write(json.dumps(reply) + "\n")
        if reply["code"] != 0 or _signalled["signum"]:
            break
    return 128 + _signalled["signum"] if _signalled["signum"] else 0


if __name__ == "__main__":  # pragma: no cover
    from .cli import run_and_exit

    run_and_exit(main)  # (as the command: Taichi's cache written, no last walk over objects)
