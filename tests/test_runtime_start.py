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
