"""Keeping the cores of Taichi's CPU threads awake while the engine steps.

Taichi's thread pool puts its workers to sleep on a condition variable at the end of every
parallel loop, and a DEM step is two such loops of 1–2 ms. A core left with nothing to run
halts, and on a virtual machine waking a halted core goes through the hypervisor, which
can cost a loop of a millisecond a large fraction of its length (measured in
benchmarks/HISTORY.md). OpenMP runtimes spin before they sleep
for the same reason (``KMP_BLOCKTIME``, ``GOMP_SPINCOUNT``); MPI ranks poll. Taichi's pool
cannot be told to, so while :meth:`~vibrobowl.dem.engine.Engine.run` runs, one small
process per Taichi thread spins — at ``SCHED_IDLE``, Linux's lowest class, which any other
thread (Taichi's workers, the machine's other jobs) takes the core from at once (where a
container forbids it, at nice 19, the lowest nice level). Between
runs they sleep (a 5 ms poll of a shared flag); they exit with the process that started
them, also when it is killed (they watch their parent).

Linux only (``SCHED_IDLE``, ``memfd_create``); elsewhere, or with
``simulation.keep_awake: false``, nothing is started.
"""

from __future__ import annotations

import atexit
import contextlib
import mmap
import os
import subprocess
import sys
import warnings

# The spinner: spins while byte 0 of the shared page is set, sleeps while it is not, and
# exits when its parent is gone. Standard library only (started with -S: no site imports).
_SPINNER = """
import mmap, os, sys, time
fd, parent = int(sys.argv[1]), int(sys.argv[2])
try:
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
except OSError:  # (a container may forbid it: the lowest nice level then)
    os.nice(19)
flag = mmap.mmap(fd, mmap.PAGESIZE)
os.close(fd)
while os.getppid() == parent:
    n = 0
    while flag[0]:
        n += 1
        if n == 1 << 16:  # (~9 ms of spinning here: at idle priority on a busy machine that
            # can take long, and the parent's end should not)
            if os.getppid() != parent:
                sys.exit()
            n = 0
    time.sleep(0.005)
"""

_config = {"count": 0}
_spinners: "_Spinners | None" = None


def supported() -> bool:
    """Whether this platform can keep cores awake (Linux: ``SCHED_IDLE``, ``memfd_create``)."""
    return (
        sys.platform.startswith("linux")
        and hasattr(os, "SCHED_IDLE")
        and hasattr(os, "memfd_create")
    )


def configure(count: int) -> None:
    """Keep ``count`` cores awake during :func:`held` (0: none). Spinners of another count
    already running are stopped; new ones start at the next :func:`held`."""
    global _spinners
    count = max(0, int(count)) if supported() else 0
    if _spinners is not None and _spinners.count != count:
        _spinners.close()
        _spinners = None
    _config["count"] = count


def count() -> int:
    """How many cores :func:`held` keeps awake."""
    return _config["count"]


class _Spinners:
    """``count`` spinner processes sharing one flag page with this process."""

    def __init__(self, count: int):
        self.count, self.owner, self.depth = count, os.getpid(), 0
        fd = os.memfd_create("vibrobowl-awake")
        try:
            os.ftruncate(fd, mmap.PAGESIZE)
            self.flag = mmap.mmap(fd, mmap.PAGESIZE)
            self.procs = []
            try:
                for _ in range(count):
                    self.procs.append(
                        subprocess.Popen(
                            [sys.executable, "-S", "-c", _SPINNER, str(fd), str(os.getpid())],
                            pass_fds=(fd,),
                            stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL,
                        )
                    )
            except BaseException:
                self.close()
                raise
        finally:
            os.close(fd)
        atexit.register(self.close)

    def set(self, on: bool) -> None:
        self.flag[0] = 1 if on else 0

    def close(self) -> None:
        if os.getpid() != self.owner:  # a forked child: the spinners are its parent's
            return
        for p in self.procs:
            if p.poll() is None:
                p.kill()
        for p in self.procs:
            with contextlib.suppress(Exception):
                p.wait(timeout=5)
        self.procs = []


def _current() -> "_Spinners | None":
    global _spinners
    if _config["count"] == 0:
        return None
    if _spinners is not None and _spinners.owner != os.getpid():
        _spinners = None  # forked: start this process's own
    if _spinners is None:
        try:
            _spinners = _Spinners(_config["count"])
        except OSError as err:  # run on, only slower: say so once
            warnings.warn(
                f"could not start the processes that keep the cores awake ({err}); "
                "running without them",
                RuntimeWarning,
                stacklevel=3,
            )
            _config["count"] = 0
            return None
    return _spinners


@contextlib.contextmanager
def held():
    """Keep the configured cores awake inside the block (nests)."""
    sp = _current()
    if sp is None:
        yield
        return
    sp.depth += 1
    sp.set(True)
    try:
        yield
    finally:
        sp.depth -= 1
        if sp.depth == 0:
            sp.set(False)


def pids() -> list[int]:
    """Process ids of the running spinners (for tests and diagnostics)."""
    if _spinners is None or _spinners.owner != os.getpid():
        return []
    return [p.pid for p in _spinners.procs if p.poll() is None]
