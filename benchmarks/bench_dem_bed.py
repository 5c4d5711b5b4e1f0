"""DEM throughput on a bed of spheres at rest in a box (not a test: prints figures only).

    python benchmarks/bench_dem_bed.py [--n 2000 10000 50000 200000] [--precision f32 f64]
                                       [--threads 2] [--steps 500] [--poured]

The bed: 3 mm ceramic grains (the default media) stacked on a simple cubic lattice of
pitch 2r in a box with a floor and four walls, under gravity; it relaxes for ``--relax``
steps before ``--repeat`` timed windows of ``--steps``. The lattice is a light load: its
grains rest on the one below, about one touching pair a grain (``touching`` in the table),
where a random dense bed has about four. ``--poured``: the grains start on a lattice of
pitch 2.2r shaken by up to 0.09r and settle for ``--settle`` s first — a random dense bed,
the contact density of a charge resting in the bowl (``bench_dense_charge.py``).
Particle-steps/s count only the timed steps: the best window, the median beside it. Compile
time is measured cold (an empty Taichi offline cache) and warm (the same cache again) in
child processes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from common import contacts, print_machine


def build(n: int, precision: str, threads: int, poured: bool = False):
    """An engine of the bed of n grains (the lattice, or ``poured``: the shaken lattice the
    grains settle from, not yet settled)."""
    from vibrobowl.config import from_mapping
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dem.materials import auto_time_step, scenario_tables
    from vibrobowl.dem.model import Model, Plane
    from vibrobowl.dem.state import State
    from vibrobowl.kernels import runtime

    fp = runtime.init(precision=precision, threads=threads)
    scenario = from_mapping({})
    r = scenario.media.radius
    per_row = max(int(round((n / 4) ** (1 / 3) * 1.6)), 2)  # a bed about 2.5× wider than deep
    k = np.arange(n)
    pitch = (2.2 if poured else 2.0) * r
    x = np.stack(
        [
            (k % per_row + 0.5) * pitch,
            (k // per_row % per_row + 0.5) * pitch,
            (k // per_row**2 + 0.5) * pitch,
        ],
        axis=1,
    )
    if poured:  # (less than the 0.1r gaps: no overlap at the start)
        x += np.random.default_rng(1).uniform(-0.09 * r, 0.09 * r, x.shape)
    side = per_row * pitch
    planes = [
        Plane((0, 0, 0), (0, 0, 1), "steel"),
        Plane((0, 0, 0), (1, 0, 0), "steel"),
        Plane((side, 0, 0), (-1, 0, 0), "steel"),
        Plane((0, 0, 0), (0, 1, 0), "steel"),
        Plane((0, side, 0), (0, -1, 0), "steel"),
    ]
    model = Model.build(
        np.full(n, r),
        scenario.materials["ceramic"].density,
        "ceramic",
        scenario_tables(scenario),
        planes=planes,
        domain=((0, 0, 0), (side, side, x[:, 2].max() + 2 * r)),
        fp=fp,
    )
    state = State(model)
    state.set(x)
    dt = auto_time_step([r], ["ceramic"], scenario.materials, scenario.simulation.rayleigh_fraction)
    from vibrobowl.dem.order import sort_every

    return Engine(model, state, dt, sort_every=sort_every(scenario.simulation.sort_every, n))


def field_bytes(*holders) -> int:
    import taichi as ti

    total = 0
    for h in holders:
        for f in vars(h).values():
            if isinstance(f, (ti.Field, ti.MatrixField)):
                per = np.dtype(ti.lang.util.to_numpy_type(f.dtype)).itemsize
                per *= (
                    int(np.prod(getattr(f, "n", 1))) * int(np.prod(getattr(f, "m", 1)))
                    if isinstance(f, ti.MatrixField)
                    else 1
                )
                total += per * int(np.prod(f.shape))
    return total


def measure(n, precision, threads, steps, relax, repeat=3, poured=False, settle=0.2) -> dict:
    t0 = time.perf_counter()
    eng = build(n, precision, threads, poured)
    eng.run(1)
    first = time.perf_counter() - t0
    if poured:
        eng.run(int(round(settle / eng.dt)))
    eng.run(relax)
    walls = []
    for _ in range(repeat):  # the VM's timing wanders: keep the best and the median window
        t0 = time.perf_counter()
        eng.run(steps)
        walls.append(time.perf_counter() - t0)
    wall = min(walls)
    return {
        "n": n,
        "precision": precision,
        "threads": threads,
        "steps": steps,
        "particle_steps_per_s": n * steps / wall,
        "us_per_particle_step": wall / (n * steps) * 1e6,
        "median_particle_steps_per_s": n * steps / float(np.median(walls)),
        "rebuilds_per_100_steps": 100 * eng.rebuilds / (repeat * steps + relax + 1),
        "bytes_per_grain": field_bytes(eng.model, eng.state, eng.work) / n,
        "bed": "poured" if poured else "lattice",
        **contacts(eng),
        "build_and_first_step_s": first,
        "dt": eng.dt,
    }


def startup(cache: str) -> float:
    """Seconds from a fresh interpreter to the end of the first step of a 2 000-grain bed."""
    code = (
        "import time; t=time.perf_counter(); import sys; sys.path.insert(0, %r); "
        "from bench_dem_bed import build; e=build(2000,'f32',2); e.run(1); "
        "print(time.perf_counter()-t)" % os.path.dirname(os.path.abspath(__file__))
    )
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache)
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[2000, 10000, 50000, 200000])
    p.add_argument("--precision", nargs="+", default=["f32", "f64"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--relax", type=int, default=1500)
    p.add_argument("--repeat", type=int, default=3, help="timed windows; the best is reported")
    p.add_argument("--no-startup", action="store_true")
    p.add_argument("--poured", action="store_true", help="a random dense bed (see above)")
    p.add_argument("--settle", type=float, default=0.2, help="s the poured bed settles")
    args = p.parse_args()
    print_machine(as_json=True)  # (its rows are JSON, its table after them)
    rows = []
    for prec in args.precision:
        for n in args.n:
            row = measure(
                n,
                prec,
                args.threads,
                args.steps,
                args.relax,
                args.repeat,
                args.poured,
                args.settle,
            )
            rows.append(row)
            print(json.dumps(row), flush=True)
    if not args.no_startup:
        with tempfile.TemporaryDirectory() as cache:
            cold, warm = startup(cache), startup(cache)
        print(json.dumps({"startup_2000_grains_s": {"cold_cache": cold, "warm_cache": warm}}))
    print()
    print(
        f"{'N':>8} {'prec':>5} {'thr':>4} {'M p-steps/s':>12} {'median':>7} {'µs/p-step':>10} "
        f"{'B/grain':>8} {'touching':>8}"
    )
    for r in rows:
        print(
            f"{r['n']:>8} {r['precision']:>5} {r['threads']:>4} "
            f"{r['particle_steps_per_s'] / 1e6:>12.2f} "
            f"{r['median_particle_steps_per_s'] / 1e6:>7.2f} {r['us_per_particle_step']:>10.3f} "
            f"{r['bytes_per_grain']:>8.0f} {r['touching_pairs_per_grain']:>8.2f}"
        )


if __name__ == "__main__":
    main()
