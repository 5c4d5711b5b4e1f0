"""What the benchmarks share: the scenario, the settled bed, the machine, printing rows."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def bowl_scenario(
    config: Path,
    n: int,
    gamma: float,
    threads: int,
    bed_of: int | None = None,
    sets: tuple[str, ...] = (),
):
    """``config`` without its parts at separation angle ``gamma`` on ``threads`` threads, in
    the steady state; ``bed_of`` N0 scales the grain radius to r0·(N0/n)^⅓ so that n grains
    make the bed of N0 grains of the config's r0; ``sets`` are further ``--set`` overrides."""
    from vibrobowl import config as cfg

    over = [
        "parts=[]",
        f"machine.unbalance.separation_deg={gamma}",
        f"simulation.threads={threads}",
        "motion.mode=steady",
    ]
    if bed_of:
        r0 = cfg.load(config, ["parts=[]"]).media.radius
        if not isinstance(r0, float):
            raise SystemExit("--bed-of needs one media.radius, not a range")
        over.append(f"media.radius={r0 * (bed_of / n) ** (1.0 / 3.0):.9g}")
    return cfg.load(config, over + list(sets))


def settled_bed(scenario, n: int, settle: float):
    """(motion, model, engine, dt, mesh, seconds): n grains of ``scenario`` filled into its
    bowl and settled ``settle`` s with the bowl held at the pose its vibration starts from."""
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dem.order import sort_every
    from vibrobowl.dem.setup import media_in_bowl
    from vibrobowl.dynamics import HeldMotion, solve

    motion = solve(scenario)
    t0 = time.perf_counter()
    model, state, dt, mesh = media_in_bowl(scenario, count=n, motion=motion)
    every = sort_every(scenario.simulation.sort_every, model.n_grains)
    eng = Engine(model, state, dt, HeldMotion.at(motion, 0.0), sort_every=every)
    eng.run(int(round(settle / dt)))
    return motion, model, eng, dt, mesh, time.perf_counter() - t0


def contacts(eng) -> dict:
    """The load of a step, a grain: neighbour-list entries, touching pairs (each once, by
    the history in its lower id's entry; only the rows in use are read) and wall contacts
    (a grain's wall slots in use: keyed by an element; a slot whose contact ended keeps its
    last history, so the history alone counts every slot a grain has used)."""
    import numpy as np

    from vibrobowl.kernels import views

    s, w, n = eng.state, eng.work, eng.model.n
    start, count, first = (
        views.read(f, n).astype(np.int64) for f in (s.nbr_start, s.nbr_count, w.first_upper)
    )
    upper = count - first  # (a row's entries with a higher partner are its last ones)
    total = int(upper.sum())
    at = (
        np.repeat(start + first, upper)
        + np.arange(total)
        - np.repeat(np.cumsum(upper) - upper, upper)
    )
    return {
        "entries_per_grain": float(count.sum()) / n,
        "touching_pairs_per_grain": float((views.read(s.hist_st)[at] > 0.0).sum()) / n,
        "wall_contacts_per_grain": float((views.read(s.wall_id, n) >= 0).sum()) / n,
    }


def cpu() -> dict:
    """The CPU model, its logical CPUs and L3 as ``lscpu`` gives them."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    except OSError:
        out = ""
    fields = {
        k.strip(): v.strip() for k, v in (ln.split(":", 1) for ln in out.splitlines() if ":" in ln)
    }
    return {
        "cpu": fields.get("Model name", "unknown"),
        "cpus": fields.get("CPU(s)", "unknown"),
        "l3": fields.get("L3 cache", "unknown"),
    }


def print_machine(as_json: bool) -> None:
    """Print the CPU the figures that follow were measured on (they do not carry across
    CPUs: docs/performance.md) as one JSON object, ``"kind": "machine"`` (plot_scaling.py
    and the other readers of the rows skip it), or as a line of text."""
    machine = cpu()
    if as_json:
        print(json.dumps({"kind": "machine", **machine}), flush=True)
    else:
        print(f"CPU: {machine['cpu']} ({machine['cpus']} logical CPUs), L3: {machine['l3']}")


def emit(rows: list[dict], as_json: bool, columns: list[tuple]) -> None:
    """``rows`` as one JSON object a line, or as a table of ``columns``: (header, width,
    function of a row giving the cell's text)."""
    if as_json:
        for row in rows:
            print(json.dumps(row))
        return
    print(" ".join(f"{head:>{width}}" for head, width, _ in columns))
    for row in rows:
        print(" ".join(f"{cell(row):>{width}}" for _, width, cell in columns))
