"""Time the machine-dynamics solvers on this machine (not a test: prints figures only).

python benchmarks/bench_dynamics.py [CONFIG]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from common import print_machine

from vibrobowl import config
from vibrobowl.dynamics import MachineModel, solve_startup, steady_state


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    path = (
        Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parents[1] / "configs/paper.yaml"
    )
    print_machine(as_json=False)
    scenario = config.load(path)
    model = MachineModel.from_config(scenario.machine)
    t_end = scenario.motion.startup_time
    print(f"config {path}, γ = {scenario.machine.unbalance.separation_deg:g}°")
    print(
        "steady state (torque balance + response): "
        f"{best_of(lambda: steady_state(model)) * 1e3:8.2f} ms"
    )
    print(
        f"run-up from rest, {t_end:g} s simulated:       "
        f"{best_of(lambda: solve_startup(model, t_end)):8.2f} s"
    )


if __name__ == "__main__":
    main()
