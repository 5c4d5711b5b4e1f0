"""The two ways vibrobowl.kernels.runtime compiles the kernels give the same run: "full" (a
user's run) and "fast" (without Taichi's own IR passes: the test suite's, tests/conftest.py).
So the suite, compiled "fast", checks what a user's run computes."""

import os

import h5py
import numpy as np
import pytest

from helpers import QUICK, run_cli

# sums of atomic adds over the threads: their order, and so their last bits, follow the
# threads' timing (two runs of one mode differ so too); every other dataset is the same bits
ATOMIC_SUMS = {
    "metrics/dissipated",
    "metrics/dissipation_rate",
    "metrics/wall_power",
    "metrics/wall_work",
}
# configs/quick.yaml (grains, three parts with their face maps, the moving bowl) made short
SHORT = [
    "simulation.settle_time=0.02",
    "simulation.duration=0.03",
    "simulation.measure_from=0",
]


def _run(mode: str, out) -> dict:
    sets = [a for s in SHORT for a in ("--set", s)]
    env = dict(os.environ, VIBROBOWL_COMPILE=mode)
    p = run_cli("run", str(QUICK), "--out", str(out), *sets, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    data = {}

    def keep(name, obj):  # (a value returned would stop the visit)
        if isinstance(obj, h5py.Dataset):
            data[name] = obj[()]

    with h5py.File(out) as f:
        f.visititems(keep)
    return data


def test_a_run_compiled_fast_gives_the_results_of_one_compiled_full(tmp_path):
    full = _run("full", tmp_path / "full.h5")
    fast = _run("fast", tmp_path / "fast.h5")
    assert full.keys() == fast.keys()
    assert ATOMIC_SUMS <= full.keys()
    for name, a in full.items():
        b = fast[name]
        if name in ATOMIC_SUMS:
            scale = max(float(np.max(np.abs(a))), 1e-300)
            # (2.1e-15 of the largest value at most, measured; 1.7e-13 in the full run)
            assert float(np.max(np.abs(a - b))) <= 1e-12 * scale, name
        else:
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    # what was compared did happen: contacts dissipated energy, the moving wall did work on
    # the media, and contacts were booked on the bowl's and the parts' face maps
    assert float(np.sum(full["metrics/dissipated"][-1])) > 0
    assert float(np.max(np.abs(full["metrics/wall_work"]))) > 0
    assert float(np.sum(full["maps/wall_energy"])) > 0
    assert all(float(np.sum(full[f"parts/{k}/energy"])) > 0 for k in range(3))


def test_an_unknown_compile_mode_is_refused_with_a_message(tmp_path):
    env = dict(os.environ, VIBROBOWL_COMPILE="quick")
    p = run_cli("run", str(QUICK), "--out", str(tmp_path / "x.h5"), timeout=300, env=env)
    assert p.returncode == 2
    assert "VIBROBOWL_COMPILE='quick'" in p.stderr and "full, fast" in p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("mode, advanced", [("full", True), ("fast", False)])
def test_the_mode_sets_taichis_ir_optimisation(monkeypatch, mode, advanced):
    from taichi.lang import impl

    from vibrobowl.kernels import runtime

    monkeypatch.setenv("VIBROBOWL_COMPILE", mode)
    runtime.init(threads=1)
    assert impl.current_cfg().advanced_optimization is advanced
    # (the CFG pass is off in both: it was most of a full compile, for no speed measured)
    assert impl.current_cfg().cfg_optimization is False
