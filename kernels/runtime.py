"""Starting Taichi for the DEM: backend, threads, precision, seed — quietly.

Taichi prints a line on ``ti.init`` to stdout, which would spoil ``--json`` output; it goes
to stderr instead (the import banner is switched off in ``vibrobowl/__init__.py``).
"""

from __future__ import annotations

import contextlib
import os
import sys

import taichi as ti

from ..errors import UserError
from . import awake, real

_ARCHS = {"cpu": "cpu", "cuda": "cuda", "vulkan": "vulkan", "metal": "metal", "gpu": "gpu"}
_state: dict = {}
# the most Taichi's offline cache of compiled kernels keeps on disk (see init)
OFFLINE_CACHE_BYTES = 1 << 30
# how the kernels are compiled: the environment variable and its values (Taichi's own IR
# optimisations on or off; see init)
COMPILE_ENV = "VIBROBOWL_COMPILE"
COMPILE_MODES = ("full", "fast")
# Taichi's own switch of its version check at every start (see init)
VERSION_CHECK_ENV = "TI_SKIP_VERSION_CHECK"
# called after Taichi restarts (every field made before is gone): vibrobowl.dem.pool's forget
_restart_hooks: list = []


def on_restart(hook) -> None:
    """Call ``hook()`` whenever :func:`init` restarts Taichi."""
    _restart_hooks.append(hook)


def restart_at_next_init() -> None:
    """Make the next :func:`init` start Taichi anew even with the settings it runs with
    now (the fields' ids then count from zero again; tests/conftest.py)."""
    _state.pop("key", None)


def restart_unless_reused() -> None:
    """Let the next model built (vibrobowl.dem.model.Model) start Taichi anew, with the
    settings it runs with, if no free model serves it: a sweep's case worker keeps Taichi
    for a case of fewer grains or parts than the one before, which finds its kernels
    compiled in the model it leaves, and starts anew for one that does not, as a process
    of its own would (vibrobowl.worker)."""
    _state["restart_unless_reused"] = True


def take_restart_unless_reused() -> bool:
    """Whether :func:`restart_unless_reused` was called since the last model was built
    (and no longer: it holds for one model)."""
    return _state.pop("restart_unless_reused", False)


def restart() -> None:
    """Start Taichi anew now, with the settings of the last :func:`init` (every field made
    before is gone)."""
    restart_at_next_init()
    init(**_state["settings"])


def shut_down() -> None:
    """End Taichi, if this process started it, for the process's end: Taichi writes what it
    compiled to its cache on disk and frees its memory here (which the process's end does
    too, but only once Python's last garbage collection reaches Taichi's program). Nothing
    of Taichi may be used after it."""
    if starts():
        ti.reset()
        restart_at_next_init()


def starts() -> int:
    """How many times :func:`init` has started Taichi in this process."""
    return _state.get("starts", 0)


def init(
    arch: str = "cpu",
    threads: int = 0,
    precision: str = "f32",
    seed: int = 1,
    keep_awake: bool | str = "auto",
):
    """(Re)start Taichi; returns the real type of the run (``ti.f32`` or ``ti.f64``).

    ``threads`` = 0 uses every CPU the process may use. Positions are kept in f64 whatever
    ``precision`` says (see ``vibrobowl.dem.state``). Re-initialising (another arch, thread
    count or precision; a new seed alone does not) discards every field allocated before.
    ``keep_awake`` (True, False or "auto"): on the CPU, keep the threads' cores from halting
    while an engine runs (:mod:`vibrobowl.kernels.awake`; :func:`awake_decision` says what
    "auto" chose and why).
    """
    fp = ti.f64 if precision == "f64" else ti.f32
    _state["settings"] = dict(
        arch=arch, threads=threads, precision=precision, seed=seed, keep_awake=keep_awake
    )
    mode = compile_mode()
    n_threads = (threads if threads > 0 else len(awake.usable_cpus())) if arch == "cpu" else 0
    count, why = awake.decide(keep_awake, n_threads)
    awake.configure(count)
    _state["awake"] = why
    _state["threads"] = n_threads
    # (not the seed: no kernel draws Taichi's random numbers — the fill's come from numpy,
    # vibrobowl.dem.setup.rng —, so a new seed keeps the compiled kernels and pooled fields;
    # Taichi's generator is seeded at the start, for a kernel that would)
    key = (arch, threads, precision, mode)
    if _state.get("key") == key:
        return fp
    # fast_math off: with it an engine started from a checkpoint, which rebuilds its
    # neighbour lists at other steps than the run that wrote it, drifted from that run (most
    # likely the reassociated sums' round-off followed the lists' composition: entries not
    # touching add zeros); off, the two are bitwise the same
    # (tests/validation/test_dem_bowl.py), and no speed cost was measured
    # (benchmarks/HISTORY.md)
    # the offline cache's cap: Taichi's default, 100 MB, trims its least recently used
    # quarter whenever it is exceeded, and a shape of configs/quick.yaml's takes about 3 MB
    # on disk, the test suite's models more than 100 MB in all: with that cap the suite's
    # second run on a machine found next to nothing of its first (benchmarks/HISTORY.md)
    kwargs = dict(
        arch=_gpu() if arch == "gpu" else getattr(ti, _ARCHS[arch]),
        default_fp=fp,
        random_seed=seed,
        log_level=ti.WARN,
        offline_cache=True,
        offline_cache_max_size_of_files=OFFLINE_CACHE_BYTES,
        fast_math=False,
        # "fast" (VIBROBOWL_COMPILE=fast, the test suite's): without Taichi's own passes
        # over its IR (constant extraction, algebraic simplification, loop-invariant code
        # motion, whole-kernel CSE, the CFG pass's store forwarding), about half of a cold
        # compile; LLVM still optimises what is left. A run gives the same bits
        # either way but for the sums of atomic adds, whose order follows the threads
        # (tests/test_compile_modes.py). Runs compile "full": without those passes the 10k
        # bowl stepped up to a fifth slower in some of the measurements (docs/performance.md),
        # a cost a long run would pay for seconds saved at its start
        advanced_optimization=mode == "full",
        # and of those passes not the CFG pass (store-to-load forwarding and dead-store
        # removal over the whole kernel, run only with the others): it was most of a full
        # compile of the step's kernel (15-19 s of configs/quick.yaml's first launches
        # against 5 s without it), and without it the step ran as fast (2-3 % faster in the
        # 10k and 50k bowls) and configs/quick.yaml gave the same bits (benchmarks/HISTORY.md)
        cfg_optimization=False,
    )
    if arch == "cpu":
        kwargs["cpu_max_num_threads"] = n_threads
    # Taichi asks its server for a newer version at every start, in a thread of its own
    # (sending a random id of the machine), until a day's answer came: without a network,
    # at every start of every run, at a cost in CPU (benchmarks/HISTORY.md). A simulation
    # has no business on the network; TI_SKIP_VERSION_CHECK=OFF in the environment lets
    # Taichi ask
    os.environ.setdefault(VERSION_CHECK_ENV, "ON")
    with contextlib.redirect_stdout(sys.stderr):
        ti.init(**kwargs)
    real.retype(fp)  # (the structs made at import took the default real type then)
    _state["key"] = key
    _state["starts"] = starts() + 1
    for hook in _restart_hooks:
        hook()
    return fp


def compile_mode() -> str:
    """How :func:`init` compiles the kernels: ``VIBROBOWL_COMPILE``, "full" (the default)
    or "fast" (half the compile time, for the test suite: see init)."""
    mode = os.environ.get(COMPILE_ENV, "full").strip() or "full"
    if mode not in COMPILE_MODES:
        raise UserError(
            f"environment variable {COMPILE_ENV}={mode!r}: must be one of "
            + ", ".join(COMPILE_MODES)
        )
    return mode


def _gpu():
    """The arch of ``arch: gpu``: CUDA, Vulkan or Metal, the first Taichi finds here, else
    the CPU (as Taichi itself falls back from an arch it lacks, with a warning). Not Taichi's
    own ``ti.gpu``, which tries OpenGL too: on a machine without it that probe ends the
    process with a segmentation fault."""
    import warnings

    from taichi.lang.misc import is_arch_supported

    for name in ("cuda", "vulkan", "metal"):
        if is_arch_supported(getattr(ti, name)):
            return getattr(ti, name)
    warnings.warn("simulation.arch = gpu: no CUDA, Vulkan or Metal here; running on the CPU")
    return ti.cpu


def threads() -> int:
    """The CPU threads the last :func:`init` gave Taichi (0: not started, or not the CPU)."""
    return _state.get("threads", 0)


def awake_decision() -> str:
    """Whether the last :func:`init` keeps cores awake, and why (for logs and results)."""
    return _state.get("awake", "off (Taichi not started)")
