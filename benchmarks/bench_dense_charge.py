"""A dense charge resting in the bowl against beds at rest in a box, timed in turns in one
process (not a test: prints figures).

    python benchmarks/bench_dense_charge.py [--n 12000] [--unbalance 0.02] [--settle 0.2]
                                            [--warm 0.02] [--steps 500] [--rounds 8]
                                            [--threads 2] [--json]

The charge: ``--n`` grains of configs/paper.yaml's media filled into its bowl and settled
``--settle`` s (as ``bench_bowl.py``), then the machine at γ = 0 with an unbalance of
``--unbalance`` kg, so that the bed rides with the bowl, for ``--warm`` s. The beds in a
box (``bench_dem_bed.py``): the same grains, material and time step, poured at random and
settled as long (about the charge's contact density), and the lattice (a lighter load: one
touching pair a grain where a random bed has two). The three engines run ``--steps``-step
windows in turn, ``--rounds`` times, so that a machine whose speed wanders does not favour
one of them (the charge and the poured box go first in turns, the lattice last); a ratio
is of the best windows and, beside it, the median of the ratios of windows timed one after
the other. Each row also gives the load (``common.contacts``):
neighbour-list entries, touching pairs and wall contacts a grain, and the grains touching
the bowl's mesh.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_bowl import scenario_for
from bench_dem_bed import build
from common import contacts, emit, print_machine, settled_bed


def beds(n: int, unbalance: float, settle: float, warm: float, threads: int) -> dict:
    """{name: engine} of the charge in the bowl and the two beds in a box, settled."""
    from taichi.lang import impl

    scenario = scenario_for(
        n, "96x24", 0.0, threads, None, (f"machine.unbalance.mass={unbalance}",)
    )
    motion, _, bowl, dt, _, _ = settled_bed(scenario, n, settle)
    bowl.set_motion(motion, 0.0)
    bowl.run(int(round(warm / dt)))
    program = impl.get_runtime().prog
    poured, lattice = build(n, "f32", threads, poured=True), build(n, "f32", threads)
    if impl.get_runtime().prog is not program or not np.isclose(poured.dt, dt):
        raise SystemExit("the box beds need the bowl's Taichi program and time step")
    poured.run(int(round((settle + warm) / dt)))
    lattice.run(1500)
    return {"bowl": bowl, "box, poured": poured, "box, lattice": lattice}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, default=12000)
    p.add_argument("--unbalance", type=float, default=0.02, help="kg at γ = 0")
    p.add_argument("--settle", type=float, default=0.2, help="s of settling")
    p.add_argument("--warm", type=float, default=0.02, help="s of the bowl's motion before timing")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    a = p.parse_args()
    print_machine(a.json)
    engines = beds(a.n, a.unbalance, a.settle, a.warm, a.threads)
    rates = {name: [] for name in engines}
    rebuilds = {name: 0 for name in engines}
    order = list(engines)
    swapped = [order[1], order[0], *order[2:]]
    for k in range(a.rounds):
        # the charge and the poured box take turns at going first, the lattice last: each
        # of the two follows the lattice in half the rounds and the other in the rest, and
        # no engine runs twice in a row (a reversed round would let the first and the last
        # run twice, on caches holding their own data)
        for name in order if k % 2 == 0 else swapped:
            eng = engines[name]
            before = eng.rebuilds
            t = time.perf_counter()
            eng.run(a.steps)
            rates[name].append(a.n * a.steps / (time.perf_counter() - t))
            rebuilds[name] += eng.rebuilds - before
    bowl = np.array(rates["bowl"])
    rows = []
    for name, eng in engines.items():
        load = contacts(eng)
        mine = np.array(rates[name])
        rows.append(
            {
                "bed": name,
                "n": a.n,
                "precision": "f32",
                "threads": a.threads,
                "dt_s": eng.dt,
                "particle_steps_per_s": float(mine.max()),
                "median_particle_steps_per_s": float(np.median(mine)),
                "windows": [float(r) for r in mine],
                "bowl_over_this_best": float(bowl.max() / mine.max()),
                "bowl_over_this_median_pair": float(np.median(bowl / mine)),
                "rebuilds_per_window": rebuilds[name] / a.rounds,
                **load,
                "grains_on_the_mesh": int((eng.state.wall_id.to_numpy() >= 0).any(axis=1).sum())
                if name == "bowl"
                else None,
            }
        )
    emit(
        rows,
        a.json,
        [
            ("bed", 12, lambda r: r["bed"]),
            ("M p-steps/s", 12, lambda r: f"{r['particle_steps_per_s'] / 1e6:.2f}"),
            ("median", 7, lambda r: f"{r['median_particle_steps_per_s'] / 1e6:.2f}"),
            ("bowl/this", 9, lambda r: f"{r['bowl_over_this_best']:.2f}"),
            ("pairwise", 8, lambda r: f"{r['bowl_over_this_median_pair']:.2f}"),
            ("rebuilds", 8, lambda r: f"{r['rebuilds_per_window']:.1f}"),
            ("entries", 7, lambda r: f"{r['entries_per_grain']:.2f}"),
            ("touching", 8, lambda r: f"{r['touching_pairs_per_grain']:.2f}"),
            (
                "on mesh",
                7,
                lambda r: "" if r["grains_on_the_mesh"] is None else r["grains_on_the_mesh"],
            ),
        ],
    )


if __name__ == "__main__":
    main()
