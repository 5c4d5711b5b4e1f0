"""The scaling curve: cost per particle-step against N, from the benchmarks' JSON lines
(not a test: draws a figure).

    python benchmarks/plot_scaling.py BOWL.jsonl [BED.jsonl] [--peer PEER.jsonl ...]
        [--out docs/img/scaling.png] [--title TEXT]

Each input is what ``bench_bowl.py --json`` or ``bench_dem_bed.py --json`` printed (one JSON
object a line; rows without ``n`` and ``particle_steps_per_s`` are skipped); ``--peer``
files are ``peer_liggghts/peer.py --json`` output, whose LIGGGHTS rows (the best run at
each N) are drawn beside them. One line per input file and precision: µs a particle-step
(wall time, 2 threads or ranks as recorded) at the best window. A flat line is a code whose
cost per grain does not grow as the bed outgrows the caches.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path


def rows_of(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line.startswith("{"):
            continue
        row = json.loads(line)
        if "n" in row and "particle_steps_per_s" in row:
            out.append(row)
    return out


def load_panel(ax, rows: list[dict]) -> None:
    """The windows' load a grain against N and, where timed, the pairs' pass a touching
    pair-step (right axis)."""
    by_n: dict[int, dict] = {}
    for r in rows:  # (one row an N: a timed one where there is one; the load is the same)
        if r["n"] not in by_n or "pairs_ns_per_touching_pair_step" in r:
            by_n[r["n"]] = r
    rows = [by_n[n] for n in sorted(by_n)]
    ns = [r["n"] for r in rows]
    ax.plot(ns, [r["touching_pairs_per_grain"] for r in rows], marker="o", label="touching pairs")
    ax.plot(ns, [r["wall_contacts_per_grain"] for r in rows], marker="^", label="wall contacts")
    ax.set_xscale("log")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("grains N")
    ax.set_ylabel("a grain, mean over the windows")
    ax.grid(True, which="both", alpha=0.3)
    timed = [r for r in rows if "pairs_ns_per_touching_pair_step" in r]
    if timed:
        right = ax.twinx()
        right.plot(
            [r["n"] for r in timed],
            [r["pairs_ns_per_touching_pair_step"] for r in timed],
            marker="s",
            color="k",
            label="pairs' pass, ns a touching pair-step (right)",
        )
        right.set_ylim(bottom=0)
        right.set_ylabel("ns a touching pair-step (kernel profiler)")
        lines = ax.get_legend_handles_labels()
        more = right.get_legend_handles_labels()
        ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=8, loc="lower right")
    else:
        ax.legend(fontsize=8)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("inputs", nargs="+", type=Path)
    p.add_argument("--peer", nargs="*", type=Path, default=[])
    p.add_argument("--out", type=Path, default=Path("docs/img/scaling.png"))
    p.add_argument("--title", default="")
    a = p.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = {path: rows_of(path) for path in a.inputs}  # (each file read once)
    loaded = [r for path in a.inputs for r in rows[path] if "touching_pairs_per_grain" in r]
    if loaded:
        fig, (ax, ax_load) = plt.subplots(1, 2, figsize=(11.0, 4.0), layout="constrained")
        load_panel(ax_load, loaded)
    else:
        fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    for path in a.inputs:
        lines = defaultdict(dict)
        for row in rows[path]:
            if row.get("code", "vibrobowl").startswith("LIGGGHTS"):
                continue
            best = lines[row.get("precision", "f32")]
            n, rate = row["n"], row["particle_steps_per_s"]
            best[n] = max(best.get(n, 0.0), rate)
        for precision, points in sorted(lines.items()):
            ns = sorted(points)
            ax.plot(
                ns,
                [1e6 / points[n] for n in ns],
                marker="o",
                label=f"vibrobowl {precision}, {path.stem}",
            )
            if path == a.inputs[0] and precision == min(lines):  # (the first line's goal)
                ax.axhline(
                    1.25e6 / points[ns[0]],
                    color="grey",
                    linestyle="--",
                    linewidth=1,
                    label=f"1.25 × its cost at {ns[0]:,}: the goal",
                )
    peer = defaultdict(float)
    for path in a.peer:
        for row in rows_of(path):
            if row.get("code", "").startswith("LIGGGHTS"):
                peer[row["n"]] = max(peer[row["n"]], row["particle_steps_per_s"])
    if peer:
        ns = sorted(peer)
        ax.plot(ns, [1e6 / peer[n] for n in ns], marker="s", color="k", label="LIGGGHTS 3.8 best")
    ax.set_xscale("log")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("grains N")
    ax.set_ylabel("µs per particle-step (wall)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if a.title:
        fig.suptitle(a.title, fontsize=9)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=120)
    print(a.out)


if __name__ == "__main__":
    main()
