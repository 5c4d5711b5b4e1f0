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

Each spinner is pinned to one of the CPUs the process may use, one a CPU, so that the
spinners do not crowd onto one core while another halts.

The spinners cost CPU time, which is free only on cores that would otherwise idle. So
``simulation.keep_awake: auto`` (the default, :func:`decide`) keeps cores awake only when the
engine's threads are as many as the CPUs the process may use (``sched_getaffinity``), no
cgroup CPU quota applies (the spinners' time would count against it), and no other case of a
sweep runs at once (the sweep says so in ``VIBROBOWL_CASES_AT_ONCE``). ``true`` and ``false``
force it.

Linux only (``SCHED_IDLE``, ``memfd_create``); elsewhere, or when off, nothing is started.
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
fd, parent, cpu = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
if cpu >= 0:
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError:  # (a CPU taken away since: run unpinned)
        pass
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

_config = {"count": 0, "cpus": ()}
# Set by a sweep for its cases' processes: how many cases run at once on this machine
CASES_AT_ONCE = "VIBROBOWL_CASES_AT_ONCE"
_spinners: "_Spinners | None" = None


def supported() -> bool:
    """Whether this platform can keep cores awake (Linux: ``SCHED_IDLE``, ``memfd_create``)."""
    return (
        sys.platform.startswith("linux")
        and hasattr(os, "SCHED_IDLE")
        and hasattr(os, "memfd_create")
    )


def usable_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity mask; every CPU where there is none)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return list(range(os.cpu_count() or 1))


def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return None


def cpu_quota(root: str = "/sys/fs/cgroup", own: str = "/proc/self/cgroup") -> float | None:
    """The CPUs' worth of time a cgroup quota allows this process (the tightest over its
    cgroup and the cgroups above it), or None when no quota applies. cgroup v2
    (``cpu.max``: "QUOTA PERIOD" or "max PERIOD") and v1 (``cpu.cfs_quota_us``, −1 for
    none, over ``cpu.cfs_period_us``)."""
    lines = (_read(own) or "").splitlines()
    limits = []
    for line in lines:
        hierarchy, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if hierarchy == "0" and controllers == "":  # v2: one unified tree
            base, files = root, ("cpu.max",)
        elif "cpu" in controllers.split(","):  # v1: the cpu controller's own tree
            base = next(
                (
                    f"{root}/{d}"
                    for d in (controllers, "cpu,cpuacct", "cpu")
                    if os.path.isdir(f"{root}/{d}")
                ),
                None,
            )
            if base is None:
                continue
            files = ("cpu.cfs_quota_us", "cpu.cfs_period_us")
        else:
            continue
        parts = [p for p in path.split("/") if p]
        for depth in range(len(parts), -1, -1):  # the process's cgroup, then its ancestors
            here = "/".join([base, *parts[:depth]])
            if len(files) == 1:
                words = (_read(f"{here}/{files[0]}") or "").split()
                if len(words) == 2 and words[0] != "max":
                    limits.append(int(words[0]) / int(words[1]))
            else:
                quota, period = _read(f"{here}/{files[0]}"), _read(f"{here}/{files[1]}")
                if quota and period and int(quota) > 0:
                    limits.append(int(quota) / int(period))
    return min(limits) if limits else None


def decide(setting: bool | str, threads: int) -> tuple[int, str]:
    """How many cores to keep awake for an engine of ``threads`` threads, and why: ``setting``
    is ``simulation.keep_awake`` (True, False or "auto")."""
    cpus = usable_cpus()
    if not supported():
        return 0, "not supported on this platform (Linux only)"
    if setting is False or threads <= 0:
        return 0, "off (simulation.keep_awake: false)"
    if setting is True:
        return min(threads, len(cpus)), "on (simulation.keep_awake: true)"
    if threads != len(cpus):
        return 0, f"auto: off, {threads} threads on {len(cpus)} usable CPUs"
    quota = cpu_quota()
    if quota is not None:
        return 0, f"auto: off, a cgroup CPU quota of {quota:g} CPUs applies"
    together = cases_at_once()
    if together > 1:
        return 0, f"auto: off, {together} sweep cases run at once"
    return threads, f"auto: on, {threads} threads on all {len(cpus)} usable CPUs"


def cases_at_once() -> int:
    """How many cases the sweep that runs this process's case runs at once, as it says in
    ``VIBROBOWL_CASES_AT_ONCE`` (1 outside a sweep, or for a value that does not read)."""
    together = os.environ.get(CASES_AT_ONCE, "")
    return int(together) if together.isdigit() and int(together) > 0 else 1


def configure(count: int, cpus=None) -> None:
    """Keep ``count`` cores awake during :func:`held` (0: none), a spinner pinned to each of
    the first ``count`` of ``cpus`` (default: the CPUs the process may use). Spinners set up
    otherwise already running are stopped; new ones start at the next :func:`held`."""
    global _spinners
    count = max(0, int(count)) if supported() else 0
    cpus = tuple(usable_cpus() if cpus is None else cpus)[:count]
    if _spinners is not None and (_spinners.count, _spinners.cpus) != (count, cpus):
        _spinners.close()
        _spinners = None
    _config["count"], _config["cpus"] = count, cpus


def count() -> int:
    """How many cores :func:`held` keeps awake."""
    return _config["count"]


class _Spinners:
    """``count`` spinner processes sharing one flag page with this process."""

    def __init__(self, count: int, cpus: tuple = ()):
        self.count, self.cpus, self.owner, self.depth = count, cpus, os.getpid(), 0
        fd = os.memfd_create("vibrobowl-awake")
        try:
            os.ftruncate(fd, mmap.PAGESIZE)
            self.flag = mmap.mmap(fd, mmap.PAGESIZE)
            self.procs = []
            try:
                for k in range(count):
                    cpu = str(cpus[k]) if k < len(cpus) else "-1"
                    self.procs.append(
                        subprocess.Popen(
                            [sys.executable, "-S", "-c", _SPINNER, str(fd), str(os.getpid()), cpu],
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
            _spinners = _Spinners(_config["count"], _config["cpus"])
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


def cpu_seconds() -> float:
    """The CPU time the running spinners have used, s (Linux ``/proc``; 0 where it cannot
    be read): what keeping cores awake costs, beside the process's own time."""
    total = 0
    for pid in pids():
        words = (_read(f"/proc/{pid}/stat") or ")").rsplit(")", 1)[1].split()
        if len(words) > 12:
            total += int(words[11]) + int(words[12])
    return total / os.sysconf("SC_CLK_TCK")
