"""DEM throughput in the vibrating bowl, at two mesh resolutions (not a test: prints figures).

    python benchmarks/bench_bowl.py [--n 10000] [--resolution 88x22 256x64] [--gamma 90]
                                    [--threads 2] [--steps 500] [--repeat 3] [--set K=V ...]

The paper's machine (configs/paper.yaml) at separation angle ``--gamma`` in its steady
state; ``--n`` default 3 mm grains filled into the channel, settled for ``--settle`` s in
the bowl held at the pose the vibration starts from, then vibrated for ``--warm`` s before
``--repeat`` timed windows of ``--steps`` steps. Particle-steps/s count only the timed
steps (best window, median beside it). The wall grid's size per resolution is printed with
the figures: the claim is that the step cost does not depend on the face count, because a
grain only looks at the faces binned in its cell.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def measure(n: int, resolution: str, gamma: float, threads: int, settle: float, warm: float,
            steps: int, repeat: int, sets: tuple[str, ...] = ()) -> dict:
    from vibrobowl import config
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dem.setup import media_in_bowl
    from vibrobowl.dynamics import HeldMotion, solve

    tor, pol = (int(v) for v in resolution.split("x"))
    scenario = config.load(PAPER, [f"machine.unbalance.separation_deg={gamma}",
                                   f"simulation.threads={threads}",
                                   f"bowl.resolution={{toroidal: {tor}, poloidal: {pol}}}",
                                   *sets])
    motion = solve(scenario)
    t0 = time.perf_counter()
    model, state, dt, mesh = media_in_bowl(scenario, count=n, motion=motion)
    eng = Engine(model, state, dt, HeldMotion.at(motion, 0.0))
    setup = time.perf_counter() - t0
    eng.run(int(settle / dt))
    eng.set_motion(motion, 0.0)
    eng.run(int(warm / dt))
    windows = []
    for _ in range(repeat):
        rebuilds = eng.rebuilds
        t = time.perf_counter()
        eng.run(steps)
        windows.append((time.perf_counter() - t, eng.rebuilds - rebuilds))
    rates = [n * steps / w for w, _ in windows]
    best = int(np.argmax(rates))
    cells = np.diff(model.face_cell_start.to_numpy())
    return {"n": n, "resolution": resolution, "faces": len(mesh.faces), "gamma_deg": gamma,
            "threads": threads, "dt_s": dt, "steps": steps,
            "particle_steps_per_s": rates[best], "median_particle_steps_per_s":
            float(np.median(rates)), "us_per_step": 1e6 * windows[best][0] / steps,
            "rebuilds_per_window": windows[best][1], "lost": eng.lost,
            "faces_per_occupied_cell": float(cells[cells > 0].mean()),
            "setup_s": setup}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, default=10000)
    p.add_argument("--resolution", nargs="+", default=["88x22", "256x64"],
                   help="toroidal x poloidal sections (88x22: 5 984 faces, 256x64: 50 176)")
    p.add_argument("--gamma", type=float, default=90.0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--settle", type=float, default=0.3, help="s of settling")
    p.add_argument("--warm", type=float, default=0.1, help="s of vibration before timing")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="config overrides, e.g. simulation.skin=0.6")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    a = p.parse_args()
    rows = [measure(a.n, r, a.gamma, a.threads, a.settle, a.warm, a.steps, a.repeat,
                    tuple(a.set)) for r in a.resolution]
    if a.json:
        for row in rows:
            print(json.dumps(row))
        return
    print(f"{'faces':>7} {'resolution':>10} {'M p-steps/s':>12} {'median':>8} {'µs/step':>8} "
          f"{'faces/cell':>10} {'lost':>5}")
    for r in rows:
        print(f"{r['faces']:>7} {r['resolution']:>10} {r['particle_steps_per_s'] / 1e6:>12.2f} "
              f"{r['median_particle_steps_per_s'] / 1e6:>8.2f} {r['us_per_step']:>8.0f} "
              f"{r['faces_per_occupied_cell']:>10.1f} {r['lost']:>5}")
    if len(rows) == 2:
        a0, a1 = rows[0]["particle_steps_per_s"], rows[1]["particle_steps_per_s"]
        print(f"difference: {abs(a1 - a0) / max(a0, a1) * 100:.1f} % "
              f"(n = {rows[0]['n']}, {rows[0]['threads']} threads, γ = {rows[0]['gamma_deg']}°)")


if __name__ == "__main__":
    main()
