"""Two settings of the engine on one bed, timed in turns, with the yardstick's own scatter
(not a test: prints figures).

    python benchmarks/bench_ab.py --a simulation.skin=0.5 --b simulation.skin=0.4
                                  [--n 50000] [--bed-of 10000] [--settle 0.15] [--warm 0.05]
                                  [--rounds 150] [--steps 100] [--control] [--json]

One bed of ``--n`` grains in the paper's vibrating bowl (bench_bowl.py's: settled
``--settle`` s, vibrated ``--warm`` s) is the start of every engine here: each is built
from that state with the overrides ``--a`` or ``--b`` (settings that leave the grains, the
time step, the motion and the state's arrays as they are: the neighbour skin, the spatial
sort; not the list slots, which size the lists).
A comparison is a pair of engines run in turns, ``--rounds`` rounds of one ``--steps``-step
window each (A B, then B A, …), in one process, so that both see the same minutes of a VM
whose speed wanders; its figure is the median of the rounds' ratios B/A, with their range
and the ratio of the total times.

Each comparison is made twice, with the engines built in either order (memory placed
another way can move a median by several per cent), and with ``--control`` also with two
engines of ``--a``: an A/A pair, whose distance from 1 is what the yardstick cannot tell
apart. The engines' final positions are compared too: the same bits where the settings
change neither the lists' partners nor the grains' order (a spatial sort's order follows
the particles' grid, which the skin sizes).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_bowl import scenario_for, vibrating
from common import emit, print_machine

RESOLUTION = "96x24"


def engine(n: int, sets: tuple[str, ...], a, snapshot: dict):
    """An engine of ``sets`` from the bed's state ``snapshot``, its kernels compiled."""
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dem.order import sort_every
    from vibrobowl.dem.setup import media_in_bowl
    from vibrobowl.dynamics import solve

    scenario = scenario_for(n, RESOLUTION, a.gamma, a.threads, a.bed_of, sets)
    motion = solve(scenario)
    model, state, dt, _ = media_in_bowl(scenario, count=n, motion=motion)
    try:
        state.from_numpy(snapshot)
    except ValueError as e:  # (another number of grains or list slots than the bed's)
        raise SystemExit(f"bench_ab.py: {' '.join(sets)} does not fit the bed's state: {e}")
    every = sort_every(scenario.simulation.sort_every, model.n_grains)
    eng = Engine(model, state, dt, motion, sort_every=every)
    eng.rebuild()
    eng.run(1)
    return eng


def in_turns(first, second, rounds: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Seconds of each round's window of ``first`` and ``second``, run in turns."""
    times = ([], [])
    for k in range(rounds):
        for which in (0, 1) if k % 2 == 0 else (1, 0):
            eng = (first, second)[which]
            t = time.perf_counter()
            eng.run(steps)
            times[which].append(time.perf_counter() - t)
    return np.array(times[0]), np.array(times[1])


def compare(label: str, sets_a, sets_b, b_first: bool, a, snapshot: dict) -> dict:
    """One comparison (see the module): B/A of the rounds, engines built in that order."""
    if b_first:
        eng_b = engine(a.n, sets_b, a, snapshot)
        eng_a = engine(a.n, sets_a, a, snapshot)
    else:
        eng_a = engine(a.n, sets_a, a, snapshot)
        eng_b = engine(a.n, sets_b, a, snapshot)
    if eng_a.dt != eng_b.dt:
        raise SystemExit(f"--a and --b give other time steps ({eng_a.dt} and {eng_b.dt} s)")
    t_a, t_b = in_turns(eng_a, eng_b, a.rounds, a.steps)
    ratio = t_b / t_a
    return {
        "comparison": label,
        "built_first": "B" if b_first else "A",
        "n": a.n,
        "rounds": a.rounds,
        "steps": a.steps,
        "median_ratio": float(np.median(ratio)),
        "min_ratio": float(ratio.min()),
        "max_ratio": float(ratio.max()),
        "total_ratio": float(t_b.sum() / t_a.sum()),
        "a_ms_per_step": 1e3 * float(np.median(t_a)) / a.steps,
        "b_ms_per_step": 1e3 * float(np.median(t_b)) / a.steps,
        "rebuilds_a": eng_a.rebuilds,
        "rebuilds_b": eng_b.rebuilds,
        "same_positions": bool(np.array_equal(eng_a.grain_positions(), eng_b.grain_positions())),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--a", nargs="*", default=[], metavar="KEY=VALUE", help="engine A's overrides")
    p.add_argument("--b", nargs="*", default=[], metavar="KEY=VALUE", help="engine B's overrides")
    p.add_argument("--n", type=int, default=50000)
    p.add_argument("--bed-of", type=int, default=10000, metavar="N0")
    p.add_argument("--gamma", type=float, default=90.0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--settle", type=float, default=0.15, help="s of settling")
    p.add_argument("--warm", type=float, default=0.05, help="s of vibration before timing")
    p.add_argument("--rounds", type=int, default=150)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--control", action="store_true", help="also an A/A pair (see above)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    a = p.parse_args()
    if a.rounds < 2 or a.steps < 1:
        p.error("--rounds must be at least 2 and --steps at least 1")
    print_machine(a.json)
    sets_a, sets_b = tuple(a.a), tuple(a.b)
    _, _, bed, *_ = vibrating(
        a.n, RESOLUTION, a.gamma, a.threads, a.settle, a.warm, sets_a, a.bed_of
    )
    snapshot = bed.state.to_numpy()
    rows = []
    if a.control:
        rows.append(compare("A/A", sets_a, sets_a, False, a, snapshot))
    rows.append(compare("B/A", sets_a, sets_b, False, a, snapshot))
    rows.append(compare("B/A", sets_a, sets_b, True, a, snapshot))
    print(f"A: {' '.join(sets_a) or '(defaults)'}; B: {' '.join(sets_b) or '(defaults)'}")
    emit(
        rows,
        a.json,
        [
            ("pair", 4, lambda r: r["comparison"]),
            ("first", 5, lambda r: r["built_first"]),
            ("median", 7, lambda r: f"{r['median_ratio']:.3f}"),
            ("range", 13, lambda r: f"{r['min_ratio']:.2f}–{r['max_ratio']:.2f}"),
            ("totals", 7, lambda r: f"{r['total_ratio']:.3f}"),
            ("A ms/step", 9, lambda r: f"{r['a_ms_per_step']:.3f}"),
            ("B ms/step", 9, lambda r: f"{r['b_ms_per_step']:.3f}"),
            ("rebuilds", 11, lambda r: f"{r['rebuilds_a']}/{r['rebuilds_b']}"),
            ("same bits", 9, lambda r: "yes" if r["same_positions"] else "no"),
        ],
    )


if __name__ == "__main__":
    main()
