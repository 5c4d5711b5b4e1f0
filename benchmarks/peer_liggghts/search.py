"""LIGGGHTS's run settings at their best on the comparison's own bed (``peer.py --search``).

A speed ratio is only as good as its denominator: the peer must run with the settings that
suit it, not those that suit vibrobowl. What is searched (liggghts.Settings), none of which
changes the model:

- MPI ranks (``--ranks``) and binding (``mpirun --bind-to none`` / ``core``);
- the MPI grid (``processors``): LIGGGHTS's choice, or all ranks along x, y or z — the bed
  lies in a torus around z, so one split may balance the grains (and the mesh's faces)
  better than another;
- the neighbour skin, in grain radii: vibrobowl's and 0.25, 0.5, 1 — contacts are found
  from the grains' distances whatever the skin; it only sets which pairs (and mesh faces)
  are in the lists and how often they are rebuilt;
- ``neigh_modify every/delay`` (always ``check yes``): LIGGGHTS's default delay of 10 steps
  and a check every 2 steps skip distance checks; they are safe only while no grain moves
  half a skin between checks, which the log's "Dangerous builds" counts — a configuration
  with any is shown but never chosen;
- the neighbour bins (× the neighbour cutoff 2·r_max + skin): LIGGGHTS's ½, 1 and ¼;
- ``atom_modify sort Nfreq binsize``: LIGGGHTS's default (every 1 000 steps, bins of half
  the cutoff), off, every 100 steps, and every 1 000 steps in bins of the whole cutoff.

Not a full factorial (1 080 configurations with vibrobowl's skin of 0.5 r): a coordinate
search. From the start (the command line's settings), each setting in the order above is
varied alone, the others at the best so far; the best of its values is kept if it beats the
best so far by more than the threshold (3 %); passes over all settings repeat until one
changes nothing. Every configuration is the best of k runs, and is run once however often
the search meets it.
"""

from __future__ import annotations

import math
from dataclasses import replace

from common import emit
from liggghts import Settings, breakdown_columns

SKINS = (0.25, 0.5, 1.0)  # grain radii, besides vibrobowl's
NEIGH = ((1, 0), (1, 10), (2, 0))  # neigh_modify (every, delay), check yes
BINS = (0.0, 1.0, 0.25)  # × the neighbour cutoff; 0: LIGGGHTS's ½
SORTS = ((1000, 0.0), (0, 0.0), (100, 0.0), (1000, 1.0))  # (Nfreq, bin × cutoff)


def grids(ranks: int) -> list[str]:
    """LIGGGHTS's own grid and every rank along one axis."""
    if ranks == 1:
        return ["* * *"]
    return ["* * *", f"{ranks} 1 1", f"1 {ranks} 1", f"1 1 {ranks}"]


def dimensions(ranks, skin_r: float) -> list[tuple]:
    """(name, candidates given the best so far) of each setting, in the search's order;
    ``ranks`` to try, ``skin_r`` vibrobowl's skin in grain radii."""
    skins = sorted({round(skin_r, 6), *SKINS})
    return [
        ("ranks", lambda b: [replace(b, ranks=r) for r in ranks]),
        ("bind", lambda b: [replace(b, bind=x) for x in ("none", "core")]),
        ("processors", lambda b: [replace(b, processors=g) for g in grids(b.ranks)]),
        ("skin", lambda b: [replace(b, skin=f) for f in skins]),
        ("neigh", lambda b: [replace(b, neigh_every=e, neigh_delay=d) for e, d in NEIGH]),
        ("neigh_binsize", lambda b: [replace(b, neigh_binsize=f) for f in BINS]),
        ("sort", lambda b: [replace(b, sort_every=e, sort_binsize=f) for e, f in SORTS]),
    ]


def coordinate_search(measure, start: Settings, dims, threshold: float, passes: int):
    """The best settings found from ``start`` over ``dims`` (:func:`dimensions`), and the
    score of every configuration measured, in the order measured. ``measure(settings)``
    gives a configuration's score (higher is better), or None where it must not be chosen;
    it is called once a configuration."""
    scores: dict[Settings, float | None] = {}

    def score(s: Settings):
        if s not in scores:
            scores[s] = measure(s)
        return scores[s]

    def key(v):
        return -math.inf if v is None else v

    best = start.normal()
    value = score(best)
    for _ in range(passes):
        moved = False
        for _name, candidates in dims:
            tried = [(score(c.normal()), c.normal()) for c in candidates(best)]
            v, c = max(tried, key=lambda t: key(t[0]))
            if v is not None and (value is None or v > value * (1.0 + threshold)):
                best, value, moved = c, v, True
        if not moved:
            break
    return best, scores


def print_trials(trials: list[dict], best: Settings) -> None:
    """The table of every configuration tried (rows of peer.liggghts_row with the search's
    fields) and its timing table."""

    def note(r):
        s = Settings(**r["settings"])
        return ("best " if s == best else "") + ("unsafe" if r["dangerous_builds"] else "")

    def sort(r):
        s = r["settings"]
        return "off" if s["sort_every"] == 0 else f"{s['sort_every']}/{s['sort_binsize']:g}"

    emit(
        trials,
        False,
        [
            ("#", 3, lambda r: r["trial"]),
            ("np", 2, lambda r: r["settings"]["ranks"]),
            ("bind", 4, lambda r: r["settings"]["bind"]),
            ("grid", 5, lambda r: r["settings"]["processors"].replace(" ", "")),
            ("skin/r", 6, lambda r: f"{r['settings']['skin']:g}"),
            (
                "ev/dl",
                5,
                lambda r: f"{r['settings']['neigh_every']}/{r['settings']['neigh_delay']}",
            ),
            ("bin", 4, lambda r: f"{r['settings']['neigh_binsize']:g}"),
            ("sort", 8, sort),
            ("M p-steps/s", 11, lambda r: f"{r['particle_steps_per_s'] / 1e6:.3f}"),
            ("runs", 15, lambda r: " ".join(f"{x:.2f}" for x in r["runs_m"])),
            ("builds", 6, lambda r: r["neighbor_builds"]),
            ("dang", 4, lambda r: r["dangerous_builds"]),
            ("rad/s", 7, lambda r: f"{r['toroidal_rad_s']:.3f}"),
            ("lost", 4, lambda r: r["lost"]),
            ("mesh µm", 7, lambda r: f"{r['mesh_error_mm'] * 1e3:.1f}"),
            ("dx µm", 8, lambda r: f"{r['dx_um']:.2g}"),
            ("", 11, note),
        ],
    )
    print("\nTheir timing over the timed window (s, % of the loop time; movers: part of Modfy):")
    emit(trials, False, [("#", 3, lambda r: r["trial"])] + breakdown_columns())
