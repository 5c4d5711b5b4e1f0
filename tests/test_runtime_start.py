"""Taichi as vibrobowl.kernels.runtime starts it: without Taichi's check for a newer version
(a thread that posts a random id of the machine to Taichi's server at every start until a
day's answer comes). (``TI_SKIP_VERSION_CHECK=OFF`` lets Taichi ask; not tested: it would
go to the network.)"""

import os
import subprocess
import sys

# the threads started while Taichi starts twice, by their functions' names
_START = """
import threading
started = []
_start = threading.Thread.start
def start(self):
    target = getattr(self, "_target", None)
    started.append(getattr(target, "__name__", ""))
    _start(self)
threading.Thread.start = start
from vibrobowl.kernels import runtime
runtime.init(threads=1)
runtime.restart_at_next_init()
runtime.init(threads=1, precision="f64")
print(sum("check_version" in n for n in started))
"""


def test_taichi_starts_without_asking_for_a_newer_version():
    env = {k: v for k, v in os.environ.items() if k != "TI_SKIP_VERSION_CHECK"}
    out = subprocess.run(
        [sys.executable, "-c", _START], capture_output=True, text=True, timeout=120, env=env
    )
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) == 0  # (version checks started)


def test_arch_gpu_picks_a_gpu_taichi_has_or_the_cpu(monkeypatch):
    # `simulation.arch: gpu` is resolved here, not by Taichi's ti.gpu, whose OpenGL probe
    # ends the process on a machine without OpenGL: the first of CUDA, Vulkan and Metal
    # Taichi supports, else the CPU with a warning (Taichi's probe itself is replaced here)
    import warnings

    import pytest
    import taichi as ti
    import taichi.lang.misc as misc

    from vibrobowl.kernels import runtime

    asked = []

    def supported(only):
        def probe(arch):
            asked.append(arch)
            return arch == only

        return probe

    monkeypatch.setattr(misc, "is_arch_supported", supported(ti.vulkan))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert runtime._gpu() == ti.vulkan
    assert ti.opengl not in asked
    monkeypatch.setattr(misc, "is_arch_supported", supported(None))
    with pytest.warns(UserWarning, match="running on the CPU"):
        assert runtime._gpu() == ti.cpu
    assert ti.opengl not in asked
