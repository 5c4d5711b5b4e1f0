"""DEM throughput in the vibrating bowl: scaling with N, mesh resolution, memory, start-up
(not a test: prints figures).

    python benchmarks/bench_bowl.py [--n 10000 ...] [--bed-of N0] [--resolution 96x24 ...]
                                    [--precision f32 f64] [--gamma 90] [--threads 2]
                                    [--steps 500] [--repeat 3]
                                    [--settle 0.3] [--warm 0.1] [--startup] [--set K=V ...]
                                    [--alternate [--passes]] [--json]

The paper's machine (configs/paper.yaml, media only) at separation angle ``--gamma`` in its
steady state; ``--n`` grains filled into the channel, settled for ``--settle`` s in the
bowl held at the pose the vibration starts from, then vibrated for ``--warm`` s before
``--repeat`` timed windows of ``--steps`` steps. Particle-steps/s count only the timed
steps (best window, median beside it). ``--bed-of N0`` scales the grain radius to
r₀·(N0/N)^⅓ so that every N makes the same bed as N0 grains of the config's 3 mm (the time
step follows the radius): a scaling study of one bed at finer and finer resolution — 50 000
grains of 3 mm do not fit the channel. The wall grid's size per mesh resolution is printed
with the figures (a grain only looks at the faces binned in its cell). Memory: bytes per
grain of all Taichi fields (model, state, workspace) and the process's peak RSS. CPU time:
the CPU-seconds a particle-step cost in the best window, the process's own (all its threads)
and with the spinners that keep cores awake (``simulation.keep_awake``; compare
``--set simulation.keep_awake=false``) added.
``--alternate``: every N in one process, the timed windows in turn (round k times each N
once), so that a machine whose speed wanders over the minutes one N takes does not bend the
curve; each row then also gives its cost per particle-step over the first N's, of the best
windows and as the median of the rounds' own ratios, and the load of its windows: list
entries, touching pairs and wall contacts a grain (a finer bed is not the same work a
grain). ``--passes`` (with ``--alternate``) also times the step's passes with Taichi's
kernel profiler: the pairs' pass, the gather (walls, the step's end) and the rebuilds, ns a
particle-step, and the pairs' pass a touching pair-step — the cost of the work itself.
``--startup``: seconds from a fresh interpreter to the end of the first vibrating step of
the first N, with an empty Taichi offline cache (cold) and with it filled (warm).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from common import PAPER, bowl_scenario, emit, print_machine, settled_bed


def scenario_for(
    n: int,
    resolution: str,
    gamma: float,
    threads: int,
    bed_of: int | None,
    sets: tuple[str, ...] = (),
):
    """configs/paper.yaml's bowl scenario (common.bowl_scenario) at ``resolution``."""
    tor, pol = (int(v) for v in resolution.split("x"))
    return bowl_scenario(
        PAPER,
        n,
        gamma,
        threads,
        bed_of,
        (f"bowl.resolution={{toroidal: {tor}, poloidal: {pol}}}", *sets),
    )


def vibrating(n, resolution, gamma, threads, settle, warm, sets, bed_of):
    """(scenario, model, engine, dt, mesh, set-up s): the bed of n grains settled
    ``settle`` s and vibrated ``warm`` s."""
    scenario = scenario_for(n, resolution, gamma, threads, bed_of, sets)
    motion, model, eng, dt, mesh, setup = settled_bed(scenario, n, settle)
    eng.set_motion(motion, 0.0)
    eng.run(int(warm / dt))
    return scenario, model, eng, dt, mesh, setup


def measure(
    n: int,
    resolution: str,
    gamma: float,
    threads: int,
    settle: float,
    warm: float,
    steps: int,
    repeat: int,
    sets: tuple[str, ...] = (),
    bed_of: int | None = None,
) -> dict:
    import resource

    from bench_dem_bed import field_bytes

    from vibrobowl.kernels import awake, runtime

    scenario, model, eng, dt, mesh, setup = vibrating(
        n, resolution, gamma, threads, settle, warm, sets, bed_of
    )
    windows = []
    for _ in range(repeat):
        rebuilds = eng.rebuilds
        cpu, spun = time.process_time(), awake.cpu_seconds()
        t = time.perf_counter()
        eng.run(steps)
        wall = time.perf_counter() - t
        cpu, spun = time.process_time() - cpu, awake.cpu_seconds() - spun
        windows.append((wall, eng.rebuilds - rebuilds, cpu, spun))
    rates = [n * steps / w[0] for w in windows]
    best = int(np.argmax(rates))
    cells = np.diff(model.face_cell_start.to_numpy())
    return {
        "n": n,
        "resolution": resolution,
        "faces": len(mesh.faces),
        "gamma_deg": gamma,
        "threads": threads,
        "precision": scenario.simulation.precision,
        "dt_s": dt,
        "steps": steps,
        "particle_steps_per_s": rates[best],
        "median_particle_steps_per_s": float(np.median(rates)),
        "us_per_step": 1e6 * windows[best][0] / steps,
        "rebuilds_per_window": windows[best][1],
        "lost": eng.lost,
        "faces_per_occupied_cell": float(cells[cells > 0].mean()),
        "radius_mm": float(model.radius.to_numpy()[0]) * 1e3,
        "us_per_particle_step": 1e6 * windows[best][0] / (steps * n),
        "cpu_us_per_particle_step": 1e6 * windows[best][2] / (steps * n),
        "cpu_us_per_particle_step_with_spinners": 1e6
        * (windows[best][2] + windows[best][3])
        / (steps * n),
        "keep_awake": runtime.awake_decision(),
        "field_bytes_per_grain": field_bytes(model, eng.state, eng.work) / n,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "setup_and_settle_s": setup,
    }


def pass_times() -> dict:
    """Seconds in each task of the kernels since the profiler was last cleared, by task
    name (Taichi's kernel profiler, ``TI_KERNEL_PROFILER=1``; its public API prints the
    table but returns no totals a task)."""
    import taichi as ti

    profiler = ti.profiler.kernel_profiler.get_default_kernel_profiler()
    profiler._update_records()
    out: dict[str, float] = {}
    for record in profiler._traced_records:
        out[record.name] = out.get(record.name, 0.0) + 1e-3 * record.kernel_time
    return out


def passes_of(times: dict) -> dict:
    """The step's passes in :func:`pass_times`: the step kernel's first two parallel loops
    (the pairs, then the gather with the walls and the step's end; kernels/step.py) and the
    rebuild's two kernels (its count and fill), s."""
    import re

    loops = sorted(
        (int(m.group(1)), t)
        for name, t in times.items()
        if (m := re.match(r"forces_c\d+_\d+_kernel_(\d+)_range_for", name))
    )
    rebuild = sum(t for name, t in times.items() if re.match(r"(count|fill|fill_long)_c\d+_", name))
    if len(loops) < 2:  # (serial loops, a model too small, or Taichi naming its tasks anew)
        raise SystemExit(
            "--passes: the kernel profiler shows no two parallel loops of the step kernel "
            f"(tasks: {sorted(times)[:8]})"
        )
    return {"pairs": loops[0][1], "gather": loops[1][1], "rebuild": rebuild}


def alternate(
    ns: list[int],
    resolution: str,
    gamma: float,
    threads: int,
    settle: float,
    warm: float,
    steps: int,
    repeat: int,
    sets: tuple[str, ...] = (),
    bed_of: int | None = None,
    passes: bool = False,
) -> list[dict]:
    """Every N of ``ns`` settled and vibrated in this process, then ``repeat`` rounds of one
    ``steps``-step window of each in turn: rows of the best and median rates, the cost per
    particle-step over the first N's (best windows, and the median of the rounds'), and the
    load of the windows (:func:`common.contacts`, the mean of each window's start and end).
    With ``passes`` (Taichi's kernel profiler on: a timer around every task, so quote rates
    from a run without it) also the step's passes a particle-step, and the pairs' pass a
    touching pair-step."""
    import taichi as ti
    from common import contacts

    engines = []
    for n in ns:
        scenario, model, eng, dt, _, _ = vibrating(
            n, resolution, gamma, threads, settle, warm, sets, bed_of
        )
        engines.append((n, model, eng, dt, scenario.simulation.precision))
    cost = np.zeros((repeat, len(ns)))  # s a particle-step
    load = np.zeros((repeat, len(ns), 3))  # entries, touching pairs, wall contacts a grain
    spent = np.zeros((repeat, len(ns), 3))  # s a particle-step: pairs, gather, rebuild
    rebuilds = np.zeros(len(ns))
    last = [contacts(eng) for _, _, eng, _, _ in engines]  # (each window's start: the last end)
    for k in range(repeat):
        for j, (n, _, eng, _, _) in enumerate(engines):
            before = eng.rebuilds
            if passes:
                ti.sync()
                ti.profiler.clear_kernel_profiler_info()
            t = time.perf_counter()
            eng.run(steps)
            cost[k, j] = (time.perf_counter() - t) / (n * steps)
            if passes:
                spent[k, j] = list(passes_of(pass_times()).values())
                spent[k, j] /= n * steps
            rebuilds[j] += eng.rebuilds - before
            end = contacts(eng)
            load[k, j] = [0.5 * (last[j][key] + end[key]) for key in end]
            last[j] = end
    rows = []
    for j, (n, model, eng, dt, precision) in enumerate(engines):
        entries, touching, walls = load[:, j].mean(axis=0)
        row = {
            "n": n,
            "precision": precision,
            "threads": threads,
            "dt_s": dt,
            "radius_mm": float(model.radius.to_numpy()[0]) * 1e3,
            "particle_steps_per_s": float(1.0 / cost[:, j].min()),
            "median_particle_steps_per_s": float(1.0 / np.median(cost[:, j])),
            "us_per_particle_step": float(1e6 * cost[:, j].min()),
            "cost_over_first_best": float(cost[:, j].min() / cost[:, 0].min()),
            "cost_over_first_median_round": float(np.median(cost[:, j] / cost[:, 0])),
            "rebuilds_per_window": float(rebuilds[j] / repeat),
            "sorts": eng.sorts,
            "lost": eng.lost,
            "entries_per_grain": float(entries),
            "touching_pairs_per_grain": float(touching),
            "wall_contacts_per_grain": float(walls),
            "kernel_profiler": passes,
        }
        if passes:
            pairs, gather, rebuild = (1e9 * np.median(spent[:, j, c]) for c in range(3))
            row.update(
                {
                    "pairs_ns_per_particle_step": float(pairs),
                    "gather_ns_per_particle_step": float(gather),
                    "rebuild_ns_per_particle_step": float(rebuild),
                    # the rounds' own ratios: a window's pairs' time over its touching pairs
                    "pairs_ns_per_touching_pair_step": float(
                        1e9 * np.median(spent[:, j, 0] / np.maximum(load[:, j, 1], 1e-12))
                    ),
                }
            )
        rows.append(row)
    return rows


def startup(
    n: int, resolution: str, gamma: float, threads: int, bed_of: int | None, cache: str
) -> float:
    """Seconds from a fresh interpreter to the end of the first vibrating step."""
    code = (
        "import time; t = time.perf_counter(); import sys; sys.path.insert(0, %r)\n"
        "from bench_bowl import scenario_for, settled_bed\n"
        "motion, _, eng, _, _, _ = settled_bed(scenario_for(%d, %r, %r, %d, %r), %d, 0.0)\n"
        "eng.set_motion(motion, 0.0)\n"
        "eng.run(1)\n"
        "print(time.perf_counter() - t)\n"
        % (str(Path(__file__).resolve().parent), n, resolution, gamma, threads, bed_of, n)
    )
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache)
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def timing(a, precision: str) -> tuple:
    """The arguments of :func:`measure` and :func:`alternate` after N and the resolution."""
    sets = (*a.set, f"simulation.precision={precision}")
    return (a.gamma, a.threads, a.settle, a.warm, a.steps, a.repeat, sets, a.bed_of)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[10000])
    p.add_argument(
        "--bed-of",
        type=int,
        default=None,
        metavar="N0",
        help="scale the radius so that N grains make the bed of N0 (see above)",
    )
    p.add_argument(
        "--resolution",
        nargs="+",
        default=["96x24"],
        help="toroidal x poloidal sections (96x24, the paper config's: 7 296 "
        "faces; 256x64: 50 176)",
    )
    p.add_argument(
        "--startup",
        action="store_true",
        help="also time a cold and a warm start-up (fresh interpreters)",
    )
    p.add_argument(
        "--precision",
        nargs="+",
        default=["f32"],
        choices=["f32", "f64"],
        help="simulation.precision of each run (f32: the default, mixed with f64 positions)",
    )
    p.add_argument("--gamma", type=float, default=90.0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--settle", type=float, default=0.3, help="s of settling")
    p.add_argument("--warm", type=float, default=0.1, help="s of vibration before timing")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="config overrides, e.g. simulation.skin=0.6",
    )
    p.add_argument(
        "--alternate",
        action="store_true",
        help="every N in one process, timed in turns (see above; one --precision)",
    )
    p.add_argument(
        "--passes",
        action="store_true",
        help="with --alternate: also time the step's passes (Taichi's kernel profiler, "
        "a timer around every task: quote rates from a run without it)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    a = p.parse_args()
    if a.passes and not a.alternate:
        p.error("--passes needs --alternate")
    print_machine(a.json)
    if a.alternate:
        if len(a.precision) != 1 or len(a.resolution) != 1:
            p.error("--alternate takes one --precision and one --resolution")
        if a.passes:  # (read by ti.init in the worker, which inherits the environment)
            os.environ["TI_KERNEL_PROFILER"] = "1"
        args = (a.n, a.resolution[0], *timing(a, a.precision[0]), a.passes)
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            rows = pool.submit(alternate, *args).result()
        emit(
            rows,
            a.json,
            [
                ("N", 7, lambda r: r["n"]),
                ("r mm", 5, lambda r: f"{r['radius_mm']:.2f}"),
                ("prec", 4, lambda r: r["precision"]),
                ("M p-steps/s", 12, lambda r: f"{r['particle_steps_per_s'] / 1e6:.2f}"),
                ("median", 7, lambda r: f"{r['median_particle_steps_per_s'] / 1e6:.2f}"),
                ("µs/p-step", 9, lambda r: f"{r['us_per_particle_step']:.4f}"),
                ("cost/first", 10, lambda r: f"{r['cost_over_first_best']:.2f}"),
                ("by round", 8, lambda r: f"{r['cost_over_first_median_round']:.2f}"),
                ("rebuilds", 8, lambda r: f"{r['rebuilds_per_window']:.1f}"),
                ("sorts", 5, lambda r: r["sorts"]),
                ("lost", 5, lambda r: r["lost"]),
                ("entries", 7, lambda r: f"{r['entries_per_grain']:.2f}"),
                ("touching", 8, lambda r: f"{r['touching_pairs_per_grain']:.3f}"),
                ("walls", 6, lambda r: f"{r['wall_contacts_per_grain']:.3f}"),
            ]
            + (
                [
                    ("pairs ns", 8, lambda r: f"{r['pairs_ns_per_particle_step']:.1f}"),
                    ("gather ns", 9, lambda r: f"{r['gather_ns_per_particle_step']:.1f}"),
                    ("rebuild ns", 10, lambda r: f"{r['rebuild_ns_per_particle_step']:.1f}"),
                    ("ns/touching", 11, lambda r: f"{r['pairs_ns_per_touching_pair_step']:.0f}"),
                ]
                if a.passes
                else []
            ),
        )
        return
    rows = []
    cases = [(n, r, f) for n in a.n for r in a.resolution for f in a.precision]
    for n, r, precision in cases:
        # each case in a fresh process: its own Taichi, its own peak RSS
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            rows.append(pool.submit(measure, n, r, *timing(a, precision)).result())
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    start = None
    if a.startup:
        with tempfile.TemporaryDirectory() as cache:
            args = (a.n[0], a.resolution[0], a.gamma, a.threads, a.bed_of, cache)
            start = {"n": a.n[0], "cold_cache_s": startup(*args), "warm_cache_s": startup(*args)}
    emit(
        rows + ([{"startup": start}] if start and a.json else []),
        a.json,
        [
            ("N", 7, lambda r: r["n"]),
            ("r mm", 5, lambda r: f"{r['radius_mm']:.2f}"),
            ("faces", 6, lambda r: r["faces"]),
            ("prec", 4, lambda r: r["precision"]),
            ("M p-steps/s", 12, lambda r: f"{r['particle_steps_per_s'] / 1e6:.2f}"),
            ("median", 7, lambda r: f"{r['median_particle_steps_per_s'] / 1e6:.2f}"),
            ("µs/p-step", 9, lambda r: f"{r['us_per_particle_step']:.4f}"),
            ("CPU-µs", 7, lambda r: f"{r['cpu_us_per_particle_step']:.3f}"),
            ("+spin", 6, lambda r: f"{r['cpu_us_per_particle_step_with_spinners']:.3f}"),
            ("rebuilds", 8, lambda r: r["rebuilds_per_window"]),
            ("B/grain", 8, lambda r: f"{r['field_bytes_per_grain']:.0f}"),
            ("RSS MB", 7, lambda r: f"{r['peak_rss_mb']:.0f}"),
            ("lost", 5, lambda r: r["lost"]),
        ],
    )
    if a.json:
        return
    if start:
        print(
            f"start-up to the first vibrating step, N = {start['n']}: cold cache "
            f"{start['cold_cache_s']:.1f} s, warm {start['warm_cache_s']:.1f} s"
        )


if __name__ == "__main__":
    main()
