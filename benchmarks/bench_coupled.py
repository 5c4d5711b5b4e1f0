"""Coupled against one-way on the same scene: what advancing the machine with the DEM costs
(not a test: prints figures).

    python benchmarks/bench_coupled.py [--n 5000 ...] [--gamma 90] [--threads 2]
                                       [--steps 1000] [--repeat 3] [--rounds 2]
                                       [--settle 0.2] [--warm 0.5] [--set K=V ...]

configs/paper.yaml's machine and bowl, media only, ``--n`` grains at separation angle
``--gamma``: filled, settled ``--settle`` s in the bowl held where the vibration starts,
vibrated ``--warm`` s (by default long enough for the loaded machine's start transient to
die out: timed during it, the coupled bed is more agitated than the one-way one), then
``--repeat`` timed windows of ``--steps`` steps. One-way: the unloaded steady state
prescribed (``motion.mode: steady``); coupled: the machine advanced
with the DEM from the unloaded steady state (``motion.mode: coupled``, ``start: steady``;
the charge placed sagged by its weight). Each measurement runs in a fresh process, the two
modes alternating for ``--rounds`` rounds (A B A B …), so that a drift of the machine's
speed hits both; the best window of each mode is compared, the medians beside it.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from common import PAPER, bowl_scenario, emit, print_machine


def measure(mode: str, n: int, gamma: float, threads: int, settle, warm, steps, repeat, sets):
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dem.machine import MODE_DRIVE, MODE_FREE, Machine, sagged_pose
    from vibrobowl.dem.order import sort_every
    from vibrobowl.dem.setup import media_in_bowl
    from vibrobowl.dynamics import HeldMotion, MachineModel, solve

    scenario = bowl_scenario(PAPER, n, gamma, threads, None, tuple(sets))
    motion = solve(scenario)
    if mode == "one-way":
        model, state, dt, _ = media_in_bowl(scenario, count=n, motion=motion)
        every = sort_every(scenario.simulation.sort_every, n)
        eng = Engine(model, state, dt, HeldMotion.at(motion, 0.0), sort_every=every)
        eng.run(int(round(settle / dt)))
        eng.set_motion(motion, 0.0)
    else:
        mm = MachineModel.from_config(scenario.machine)
        k_z = float(mm.stiffness[2])
        model, state, dt, _ = media_in_bowl(scenario, count=n, motion=motion, sag=k_z)
        q = sagged_pose(motion, float(model.mass_np.sum()), k_z, scenario.machine.gravity)
        Machine.set_state(state, q, np.zeros(6), (0.0, 0.0), 0)  # held while settling
        every = sort_every(scenario.simulation.sort_every, n)
        eng = Engine(model, state, dt, machine=Machine(mm), sort_every=every)
        eng.run(int(round(settle / dt)))
        _, qd = motion.coordinates(0.0)
        eng.set_time(0.0)
        eng.set_machine(qd=qd, shaft=(0.0, motion.shaft_speed), mode=MODE_FREE | MODE_DRIVE)
    eng.run(int(round(warm / dt)))
    windows, rebuilds = [], []
    for _ in range(repeat):
        before = eng.rebuilds
        t = time.perf_counter()
        eng.run(steps)
        windows.append(time.perf_counter() - t)
        rebuilds.append(eng.rebuilds - before)
    rates = [model.n * steps / w for w in windows]
    return {
        "mode": mode,
        "n": n,
        "gamma_deg": gamma,
        "threads": threads,
        "dt_s": dt,
        "steps": steps,
        "particle_steps_per_s": max(rates),
        "median_particle_steps_per_s": float(np.median(rates)),
        "us_per_step": 1e6 * min(windows) / steps,
        "rebuilds_per_window": rebuilds,
        "lost": eng.lost,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[5000])
    p.add_argument("--gamma", type=float, default=90.0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--settle", type=float, default=0.2, help="s of settling")
    p.add_argument(
        "--warm",
        type=float,
        default=0.5,
        help="s of vibration before timing (the loaded machine settles in about 0.3 s)",
    )
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--rounds", type=int, default=2, help="alternations of the two modes")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    a = p.parse_args()
    print_machine(a.json)
    rows = []
    for n in a.n:
        got: dict[str, list[dict]] = {"one-way": [], "coupled": []}
        for _ in range(a.rounds):
            for mode in got:
                ctx = multiprocessing.get_context("spawn")
                with ProcessPoolExecutor(1, mp_context=ctx) as pool:
                    args = (mode, n, a.gamma, a.threads, a.settle, a.warm, a.steps, a.repeat)
                    row = pool.submit(measure, *args, tuple(a.set)).result()
                got[mode].append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
        best = {m: max(r["particle_steps_per_s"] for r in rs) for m, rs in got.items()}
        median = {
            m: float(np.median([r["median_particle_steps_per_s"] for r in rs]))
            for m, rs in got.items()
        }
        rows.append(
            {
                "n": n,
                "threads": a.threads,
                "gamma_deg": a.gamma,
                "one_way_best": best["one-way"],
                "coupled_best": best["coupled"],
                "one_way_median": median["one-way"],
                "coupled_median": median["coupled"],
                "coupled_over_one_way": best["coupled"] / best["one-way"],
                "lost": [r["lost"] for rs in got.values() for r in rs],
            }
        )
    emit(
        rows,
        a.json,
        [
            ("N", 7, lambda r: r["n"]),
            ("threads", 7, lambda r: r["threads"]),
            ("one-way M/s", 12, lambda r: f"{r['one_way_best'] / 1e6:.3f}"),
            ("coupled M/s", 12, lambda r: f"{r['coupled_best'] / 1e6:.3f}"),
            ("ratio", 6, lambda r: f"{r['coupled_over_one_way']:.3f}"),
            (
                "medians M/s",
                14,
                lambda r: f"{r['one_way_median'] / 1e6:.2f}/{r['coupled_median'] / 1e6:.2f}",
            ),
        ],
    )


if __name__ == "__main__":
    main()
