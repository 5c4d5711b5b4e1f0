"""What compiling costs a run (not a test: prints figures).

    python benchmarks/bench_compile.py [--config configs/quick.yaml] [--runs 3] [--warm 3]
                                       [--other K=V ...] [--set K=V ...] [--json]

Three ways to start the same short run of ``--config`` (its vibration cut to a few
milliseconds, so that the run is mostly its start): in a fresh interpreter with an empty
Taichi offline cache (**cold**), in a fresh interpreter with the cache that run filled
(**warm**), and as the second and later runs in one interpreter (**pooled**: the run's
model, state and engine objects are the first run's, vibrobowl.dem.pool, so that no kernel
compiles). Each figure is seconds from the interpreter's start (or, pooled, from the call
of ``simulate.run``) to the end of the run, with the kernels' first launches (compiles and
cache loads) timed apart. Every run of the process is a new γ (``--runs`` of them, 90° and
on by 45°): a sweep's cases differ in the motion, not in the model's shape. Each
``--other K=V`` (one setting, or several joined by commas) is also a fresh interpreter with
that cache running the config so changed (**warm, K=V**: the next case of a sweep over the
fill, ``media.count=2600``, or over the parts, ``parts.0.count=2``; it finds its kernels
in the cache when its particles, clumps and part faces fit the same rows,
vibrobowl.dem.model's ``spare``).

The warm start is run ``--warm`` times (a VM's speed wanders by tenths of a second from one
start to the next): each figure, and their median. **warm, command line** is the same cut
run as a user starts it, ``vibrobowl run CONFIG --set …`` in a fresh process with the filled
cache, timed by this script from the process's start to its exit (the command line's own
imports and the results file included), as often.

Every interpreter started here keeps Python's bytecode cache as Python does by default
(``PYTHONDONTWRITEBYTECODE`` is dropped from its environment): a user's second start reads
the ``.pyc`` files its first one wrote, and a sandbox that sets that variable would make
every start compile vibrobowl's own modules again (about a tenth of a second), which no
user's warm start pays.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import emit, print_machine

ROOT = Path(__file__).resolve().parent.parent
SHORT = [
    "simulation.settle_time=0.002",
    "simulation.duration=0.004",
    "simulation.measure_from=0",
]

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import taichi.lang.kernel_impl as K
first = [0.0]
_call = K.Kernel.__call__
def call(self, *a, **k):
    known = len(self.compiled_kernels)
    t = time.perf_counter()
    out = _call(self, *a, **k)
    if len(self.compiled_kernels) > known:
        first[0] += time.perf_counter() - t
    return out
K.Kernel.__call__ = call
from vibrobowl import config, simulate
config_path, sets, runs = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3])
rows = []
for k in range(runs):
    gamma = 90.0 + 45.0 * k
    scenario = config.load(config_path, sets + [f"machine.unbalance.separation_deg={gamma}"])
    t = t0 if k == 0 else time.perf_counter()
    first[0] = 0.0
    simulate.run(scenario, base=None)
    rows.append({"run": k, "gamma": gamma, "seconds": time.perf_counter() - t,
                 "first_launches_s": first[0]})
print(json.dumps(rows))
"""


def _env(cache: str) -> dict:
    """A child's environment: the Taichi cache ``cache``, Python's bytecode cache on."""
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def child(config: str, sets: list[str], runs: int, cache: str) -> list[dict]:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, config, json.dumps(sets), str(runs)],
        capture_output=True,
        text=True,
        env=_env(cache),
        check=True,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def command_line(config: str, sets: list[str], cache: str, gamma: float = 90.0) -> dict:
    """``vibrobowl run`` of ``config`` with ``sets`` at ``gamma`` in a fresh process: seconds
    from its start to its exit."""
    cli = Path(sys.executable).with_name("vibrobowl")
    with tempfile.TemporaryDirectory(prefix="vibrobowl-out-") as out:
        argv = [str(cli), "run", config, "--out", str(Path(out) / "run.h5")]
        for s in [*sets, f"machine.unbalance.separation_deg={gamma}"]:
            argv += ["--set", s]
        t = time.perf_counter()
        subprocess.run(argv, capture_output=True, env=_env(cache), check=True, cwd=ROOT)
        seconds = time.perf_counter() - t
    return {"run": 0, "gamma": gamma, "seconds": seconds, "first_launches_s": None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "quick.yaml"))
    ap.add_argument("--runs", type=int, default=3, help="runs in the pooled process (≥ 2)")
    ap.add_argument("--warm", type=int, default=3, help="warm starts of each kind (≥ 1)")
    ap.add_argument(
        "--other",
        action="append",
        default=[],
        metavar="K=V[,K=V]",
        help="also warm with these settings (repeatable)",
    )
    ap.add_argument("--set", action="append", default=[], metavar="K=V")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    print_machine(a.json)
    sets = SHORT + a.set
    rows = []
    with tempfile.TemporaryDirectory(prefix="vibrobowl-ticache-") as cache:
        cold = child(a.config, sets, a.runs, cache)  # (fills the cache)
        warm, cli = [], []
        for _ in range(max(1, a.warm)):  # (in turns: the VM's drift falls on both alike)
            warm.append(child(a.config, sets, 1, cache)[0])
            cli.append(command_line(a.config, sets, cache))
        others = [(o, child(a.config, sets + o.split(","), 1, cache)) for o in a.other]
    rows.append({"start": "cold", **cold[0]})
    rows += [{"start": "warm", **r} for r in warm]
    rows += [{"start": "warm, command line", **r} for r in cli]
    rows += [{"start": f"warm, {o}", **r[0]} for o, r in others]
    rows += [{"start": "pooled", **r} for r in cold[1:]]
    for name, runs in (("warm", warm), ("warm, command line", cli)):
        median = statistics.median(r["seconds"] for r in runs)
        rows.append(
            {**runs[0], "start": f"{name}, median", "seconds": median, "first_launches_s": None}
        )
    emit(
        rows,
        a.json,
        [
            ("start", max(18, *(len(r["start"]) + 1 for r in rows)), lambda r: r["start"]),
            ("γ °", 5, lambda r: f"{r['gamma']:.0f}"),
            ("s to the end", 13, lambda r: f"{r['seconds']:.2f}"),
            ("first launches s", 17, _first),
        ],
    )


def _first(row: dict) -> str:
    """The first launches' cell: not timed in a command-line run, nor a median's."""
    value = row["first_launches_s"]
    return "" if value is None else f"{value:.2f}"


if __name__ == "__main__":
    main()
