"""Taichi's offline cache as vibrobowl.kernels.runtime sets it up: a kernel compiled in one
program is found on disk by a later one when its fields have the same ids — which
``restart_at_next_init`` gives a program that made other fields first (tests/conftest.py
starts each test file so) — and the cache keeps far more than Taichi's 100 MB default."""

from pathlib import Path

import taichi as ti
from taichi.lang import impl

from vibrobowl.kernels import runtime


@ti.kernel
def _ramp(f: ti.template(), step: ti.f32):
    for i in f:
        f[i] = i * step


def _cached(folder: Path) -> int:
    """Kernels in the offline cache at ``folder``, once the running program has written
    its own (Taichi writes them when a program ends: here, at a restart)."""
    runtime.restart_at_next_init()
    runtime.init(threads=1)
    return len(list(folder.rglob("*.tic")))


def _ramp_in_a_new_program(others_first: int, restart: bool) -> None:
    """A new program that makes ``others_first`` fields (another test file's, say), then —
    with ``restart`` — starts Taichi anew as a test file does, then runs the ramp."""
    runtime.restart_at_next_init()
    runtime.init(threads=1)
    for k in range(others_first):
        ti.field(ti.f32, 3 + k)  # (ids taken; no kernel run on them)
    if restart:
        runtime.restart_at_next_init()
        runtime.init(threads=1)
    f = ti.field(ti.f32, 64)
    _ramp(f, 0.5)
    assert f[3] == 1.5


def test_a_restarted_program_finds_the_kernels_of_a_fresh_one_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("TI_OFFLINE_CACHE_FILE_PATH", str(tmp_path))
    _ramp_in_a_new_program(0, restart=False)
    first = _cached(tmp_path)
    assert first >= 1
    # other fields, then a restart: the ramp's fields get the ids they had, and its kernel
    # is the one on disk
    _ramp_in_a_new_program(4, restart=True)
    assert _cached(tmp_path) == first
    # without the restart the ids differ: Taichi compiles the ramp anew (the reason the
    # test files start Taichi anew; if this stops failing, that restart is not needed)
    _ramp_in_a_new_program(4, restart=False)
    assert _cached(tmp_path) > first


def test_the_offline_cache_keeps_a_gigabyte():
    runtime.init(threads=1)
    assert impl.current_cfg().offline_cache_max_size_of_files == runtime.OFFLINE_CACHE_BYTES
    assert runtime.OFFLINE_CACHE_BYTES >= 1 << 30


_QUICK_END = """
import gc, sys
import taichi as ti
from vibrobowl import cli
from vibrobowl.kernels import runtime

@ti.kernel
def ramp(f: ti.template(), step: ti.f32):
    for i in f:
        f[i] = i * step

runtime.init(threads=1)
f = ti.field(ti.f32, 64)
ramp(f, 0.5)
assert f[3] == 1.5
if sys.argv[1] == "quick":
    cli.end_quickly()  # (what the command's entry point does before it exits)
else:
    gc.freeze()  # (the objects frozen, Taichi not ended)
"""


def test_a_process_ended_quickly_leaves_its_kernels_in_the_cache(tmp_path):
    """vibrobowl.cli.end_quickly: Taichi ended before the objects are frozen out of the
    garbage collector, so that what the process compiled is on disk for the next start.
    Frozen without that, the program is never destroyed and nothing is written (if this
    control stops holding, Taichi writes its cache some other way)."""
    import os
    import subprocess
    import sys

    program = tmp_path / "ramp.py"  # (Taichi reads a kernel's source from its file)
    program.write_text(_QUICK_END)
    found = {}
    for mode in ("quick", "frozen"):
        folder = tmp_path / mode
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(folder))
        done = subprocess.run(
            [sys.executable, str(program), mode], env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        found[mode] = len(list(folder.rglob("*.tic")))
    assert found["quick"] >= 1
    assert found["frozen"] == 0
