"""vibrobowl against LIGGGHTS 3.8 on the same vibrating-bowl scenario (not a test: prints figures).

    python benchmarks/peer_liggghts/peer.py [--config configs/paper.yaml] [--n 10000]
        [--gamma 90 270] [--duration 0.6] [--measure-from 0.2] [--ranks 1 2] [--threads 2]
        [--precision f32 f64] [--bed-of N0] [--settle 0.2] [--repeat 1] [--set KEY=VALUE ...]
        [LIGGGHTS settings: --bind none --processors '* * *' --liggghts-skin F
         --neigh-every 1 --neigh-delay 0 --neigh-binsize 0 --sort-every 1000
         --sort-binsize 0 --modify-timing on]
        [--search [--search-k 2] [--search-threshold 0.03] [--search-passes 3]
         [--search-duration 0.15] [--search-timed-from 0.05]] [--out DIR] [--json]

For each N and γ: vibrobowl fills N grains of the config's media (no parts: LIGGGHTS-PUBLIC
has no rigid clumps) into the bowl held at the pose the steady vibration starts from and
settles them for ``--settle`` s (in the config's precision). That settled bed is the common
start: vibrobowl vibrates it for ``--duration`` s (``--threads`` threads) in each
``--precision`` (f32 is vibrobowl's mixed precision, positions in f64), and LIGGGHTS
(``liggghts``, Debian package; f64 throughout) vibrates the same grains in the same bowl —
exported STL at its t = 0 pose, ``move/mesh`` from the steady-state harmonics, the same
materials, Hertz + tangential history + EPSD2 rolling friction and time step — with each
``--ranks``. Both sample the grains every quarter shaft revolution, at the same steps, and
the same code (vibrobowl.metrics.circulation) turns the samples into toroidal rates,
measured from ``--measure-from`` s on.

What is timed: both codes' stepping only, over the vibration from ``--timed-from`` s
(default ``--measure-from``) to the end. vibrobowl samples between timed ``Engine.run``
calls; LIGGGHTS's deck is a ``run … pre no post yes`` per stretch between samples with its
``write_dump``s (grains, and the mesh three times) between the runs, and its time is the
sum of those runs' "Loop time" from ``--timed-from`` on; each run's timing table (Pair,
Neigh, Comm, Outpt, Modfy and the fixes with ``--modify-timing on``, Other) is summed over
the same runs and printed beside the LIGGGHTS rows. The dumped mesh is checked against
vibrobowl's pose of the bowl (``mesh_error_mm``: the largest vertex distance; the steady
displacement is ~3 mm).

LIGGGHTS's settings (neighbour skin in grain radii — default vibrobowl's —, neighbour bins,
``every``/``delay`` with ``check yes``, ``atom_modify sort``, the MPI grid and binding)
change how it computes, not the model (liggghts.Settings; search.py says why each is safe).
``--search`` first searches them on the settled bed (search.py: one setting at a time from
the best so far, each configuration the best of ``--search-k`` runs of ``--search-duration``
s timed from ``--search-timed-from``), prints every configuration tried and the best as
options of this script, and then runs the comparison with the best alone: its LIGGGHTS run
is the denominator of the ratio.

``--repeat K`` runs K rounds of every code from the same settled bed (vibrobowl on a fresh
engine after the first round: bit for bit the same vibration) and prints vibrobowl's rate
over the best LIGGGHTS run's per round, and their median: on a VM whose speed wanders by
tens of per cent within an hour, a round's ratio compares runs a few minutes apart.

``--bed-of N0`` scales the grain radius so that N grains make the same bed as N0 grains of
the config's radius (r = r0·(N0/N)^⅓; the time step follows the radius): 50 000 grains of
3 mm do not fit the paper's channel.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import liggghts
import search
from common import PAPER, bowl_scenario, emit, print_machine, settled_bed

from vibrobowl.stages import SAMPLES_PER_CYCLE


def body_frame(motion, t: float, x: np.ndarray) -> np.ndarray:
    c, rot = motion.pose(t)
    return (x - c) @ rot


def sample_steps(steps: int, every: int) -> list[int]:
    """The steps both codes sample the grains at: 0, every multiple of ``every``, the end."""
    return sorted(set(range(0, steps, every)) | {steps})


@dataclass
class Case:
    """One N and γ: the settled bed both codes start from, and vibrobowl's engine on it."""

    scenario: object
    motion: object
    mesh: object
    dt: float
    n: int
    steps: int  # of the comparison's vibration
    every: int  # steps between samples
    timed: int  # the first timed step
    settled: dict  # the engine's state after settling (State.to_numpy)
    radius: np.ndarray  # (n,) m
    skin_r: float  # vibrobowl's neighbour skin in grain radii
    common: dict  # the row fields of the case
    out: Path
    model: object
    eng: object
    precision: str  # of model and eng
    fresh: bool = True  # eng is still at the settled state


def prepare(a, n: int, gamma: float) -> Case:
    """The case of N = ``n`` grains at γ = ``gamma``: its scenario, settled bed and steps."""
    scenario = bowl_scenario(a.config, n, gamma, a.threads, a.bed_of, tuple(a.set))
    motion, model, eng, dt, mesh, setup = settled_bed(scenario, n, a.settle)
    period = 2.0 * math.pi / motion.shaft_speed
    every = max(int(round(period / SAMPLES_PER_CYCLE / dt)), 1)
    steps = int(round(a.duration / dt))
    timed = int(round((a.measure_from if a.timed_from is None else a.timed_from) / dt))
    # not the first step: a fresh engine (every round but the first, every precision but the
    # settling one) compiles Taichi's kernels on its first run
    timed = min(max(timed, 1), steps - 1)
    if steps - int(round(a.measure_from / dt)) < 2 * every:
        raise SystemExit(
            f"peer.py: --duration {a.duration} s leaves fewer than two "
            f"circulation samples (one every {every * dt:.4g} s) after "
            f"--measure-from {a.measure_from} s"
        )
    radius = model.radius.to_numpy()[:n].astype(float)
    common = {
        "n": n,
        "gamma_deg": gamma,
        "radius_mm": float(radius[0]) * 1e3,
        "dt_s": dt,
        "steps": steps,
        "timed_steps": steps - timed,
        "faces": len(mesh.faces),
        "resolution": f"{scenario.bowl.resolution.toroidal}x{scenario.bowl.resolution.poloidal}",
        "setup_and_settle_s": setup,
    }
    return Case(
        scenario,
        motion,
        mesh,
        dt,
        n,
        steps,
        every,
        timed,
        eng.state.to_numpy(),
        radius,
        float(model.skin[None]) / float(radius.min()),
        common,
        a.out / f"n{n}_g{gamma:g}",
        model,
        eng,
        scenario.simulation.precision,
    )


def run_vibrobowl(case: Case, eng, mean_radius: float, center_height: float):
    """Vibrate ``eng`` (at the settled bed) for the case's steps; (circulation, seconds of
    the timed steps, lost grains). Samples are taken between the timed runs."""
    from vibrobowl.metrics.circulation import Circulation

    n, motion, steps, every, timed_from = case.n, case.motion, case.steps, case.every, case.timed
    circ = Circulation(mean_radius, center_height)
    eng.set_motion(motion, 0.0)

    def sample():  # (in stable grain ids: the engine sorts its slots in space)
        x = eng.grain_positions()
        keep = ~eng.escaped()[:n]
        circ.sample(eng.time, body_frame(motion, eng.time, x), keep=keep)

    sample()
    done, wall = 0, 0.0
    while done < steps:
        k = min(every - done % every, steps - done)  # samples on multiples of every
        if done < timed_from:
            k = min(k, timed_from - done)
        t = time.perf_counter()
        eng.run(k)
        if done >= timed_from:
            wall += time.perf_counter() - t
        done += k
        if done % every == 0 or done == steps:
            sample()
    return circ, wall, eng.lost


def sorting(case: Case) -> int:
    """Steps between vibrobowl's spatial sorts of its grains for ``case`` (its config's
    ``simulation.sort_every``)."""
    from vibrobowl.dem.order import sort_every

    return sort_every(case.scenario.simulation.sort_every, case.n)


def vibrobowl_engine(case: Case, precision: str):
    """An engine in ``precision`` at the settled bed: the settling engine itself at first,
    then a fresh one (bit for bit the same vibration); another precision restarts Taichi
    and builds the model again, the settled state loaded into it. A fresh engine's first
    run compiles its kernels (seconds): the first step is never timed (:func:`prepare`)."""
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dem.setup import media_in_bowl
    from vibrobowl.dynamics import HeldMotion

    if precision == case.precision:
        if case.fresh:
            case.fresh = False
        else:
            case.eng = restart(case.model, case.eng, case.settled, case.motion)
        return case.eng
    sim = case.scenario.simulation.model_copy(update={"precision": precision})
    scenario = case.scenario.model_copy(update={"simulation": sim})
    model, state, dt, _ = media_in_bowl(scenario, count=case.n, motion=case.motion)
    if dt != case.dt:
        raise SystemExit(f"peer.py: {precision} gives dt {dt} s, not {case.dt} s")
    state.from_numpy(case.settled)
    eng = Engine(model, state, dt, HeldMotion.at(case.motion, 0.0), sort_every=sorting(case))
    case.model, case.precision, case.fresh = model, precision, False
    case.eng = eng
    return eng


def restart(model, eng, settled: dict, motion):
    """A fresh engine on the settled bed (``settled``: its state, with its clock, after
    settling with the bowl held at the vibration's starting pose): the same vibration
    again."""
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dynamics import HeldMotion

    eng.state.from_numpy(settled)
    return Engine(model, eng.state, eng.dt, HeldMotion.at(motion, 0.0), sort_every=eng.sort_every)


def run_liggghts(
    workdir: Path,
    case: Case,
    settings: liggghts.Settings,
    steps: int,
    timed_from: int,
    modify_timing: bool = True,
    keep_dumps: bool = True,
) -> dict:
    """Write the deck for the case's settled grains, run it for ``steps`` (timed from
    ``timed_from``), read it back: the circulation, the timed window's loop time, steps,
    timing table (sections and fixes, s) and neighbour builds, the dangerous builds of the
    whole run, the grains left, the mesh's largest distance from vibrobowl's pose (m) and
    the positions of the first sample after step 0."""
    import trimesh

    from vibrobowl.metrics.circulation import Circulation

    scenario, motion, mesh, dt, n = case.scenario, case.motion, case.mesh, case.dt, case.n
    workdir.mkdir(parents=True, exist_ok=True)
    for old in [*workdir.glob("mesh*.stl"), *workdir.glob("dump.grains*")]:
        old.unlink()
    x = case.settled["x"][:n].astype(float)
    v = case.settled["v"][:n].astype(float)
    centre0, rot0 = motion.pose(0.0)
    placed = mesh.copy()
    placed.vertices = centre0 + mesh.vertices @ rot0.T
    # LIGGGHTS reads ASCII STL only
    (workdir / "bowl.stl").write_text(trimesh.exchange.stl.export_stl_ascii(placed))
    reach = float(
        np.abs(motion.amplitude[:3]).max()
        + np.abs(motion.amplitude[3:]).max() * np.linalg.norm(mesh.bounds, axis=1).max()
    )
    lo = mesh.bounds[0] - reach - 0.01
    hi = mesh.bounds[1] + reach + 0.01
    hi[2] += scenario.bowl.tube_radius
    liggghts.write_data(
        workdir / "grains.data",
        x,
        v,
        case.radius,
        scenario.materials[scenario.media.material].density,
        (lo, hi),
    )
    r_min, r_max = float(case.radius.min()), float(case.radius.max())
    skin = (case.skin_r if settings.skin is None else settings.skin) * r_min
    samples = sample_steps(steps, case.every)
    # the mesh at three samples over the run (its pose at step 0 is the exported one)
    mesh_samples = {min(samples, key=lambda s: abs(s - steps * f)) for f in (1 / 3, 2 / 3, 1)}
    runs = liggghts.write_input(
        workdir / "in.bowl",
        materials=scenario.materials,
        contact=scenario.contact,
        grain_material=scenario.media.material,
        wall_material=scenario.bowl.material,
        dt=dt,
        skin=skin,
        cutoff=2.0 * r_max + skin,
        settings=settings,
        motion=motion,
        centre0=centre0,
        steps=steps,
        samples=samples,
        mesh_samples=mesh_samples,
        timed_from=timed_from,
        modify_timing=modify_timing,
    )
    cmd = settings.command("in.bowl", "log.liggghts")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True)
    log = (workdir / "log.liggghts").read_text() if (workdir / "log.liggghts").exists() else ""
    done = liggghts.read_runs(log)
    if proc.returncode != 0 or len(done) != len(runs) + 1:
        tail = "\n".join((log or proc.stdout + proc.stderr).splitlines()[-15:])
        raise SystemExit(f"LIGGGHTS failed in {workdir} (exit {proc.returncode}):\n{tail}")
    timed = [r for (first, _), r in zip(runs, done[1:]) if first >= timed_from]
    sections: dict[str, float] = {}
    fixes: dict[str, float] = {}
    for r in timed:
        for name, t in r["sections"].items():
            sections[name] = sections.get(name, 0.0) + t
        for name, t in r["fixes"].items():
            fixes[name] = fixes.get(name, 0.0) + t
    circ = Circulation(scenario.bowl.mean_radius, scenario.bowl.center_height)
    first = None
    for step in samples:
        path = workdir / f"dump.grains.{step}"
        ((_, xs),) = liggghts.read_dump(path, n)
        if step == samples[1]:
            first = xs.copy()
        keep = np.isfinite(xs[:, 0])
        xs[~keep] = 0.0
        circ.sample(step * dt, body_frame(motion, step * dt, xs), keep=keep)
        if not keep_dumps:
            path.unlink()
    error = mesh_error(workdir, motion, mesh, dt)
    if not keep_dumps:
        for f in workdir.glob("mesh*.stl"):
            f.unlink()
    return {
        "circ": circ,
        "loop_s": sum(r["loop_s"] for r in timed),
        "steps": sum(r["steps"] for r in timed),
        "sections": sections,
        "fixes": fixes,
        "builds": sum(r["builds"] for r in timed),
        "dangerous": sum(r["dangerous"] for r in done),
        "atoms_end": done[-1]["atoms"],
        "mesh_error_m": error,
        "first_sample": first,
    }


def mesh_error(workdir: Path, motion, mesh, dt: float) -> float:
    """Largest distance (m) of a dumped LIGGGHTS mesh vertex (``mesh<step>.stl``) from the
    nearest vertex of the bowl where vibrobowl's motion has it at that step."""
    import trimesh
    from scipy.spatial import cKDTree

    worst = 0.0
    for f in sorted(workdir.glob("mesh*.stl")):
        step = int("".join(ch for ch in f.stem if ch.isdigit()))
        dumped = trimesh.load(f, force="mesh", process=False)
        c, rot = motion.pose(step * dt)
        expected = c + mesh.vertices @ rot.T
        d, _ = cKDTree(expected).query(np.asarray(dumped.vertices).reshape(-1, 3))
        worst = max(worst, float(d.max()))
    return worst


def liggghts_row(res: dict, case: Case, settings: liggghts.Settings, since: float) -> dict:
    """A LIGGGHTS run's row (``res`` from :func:`run_liggghts`)."""
    s = settings.normal()
    skin = case.skin_r if s.skin is None else s.skin
    t = np.asarray(res["circ"].times)
    pick = since if np.count_nonzero(t >= since) >= 2 else -math.inf
    return {
        **case.common,
        "code": "LIGGGHTS 3.8",
        "precision": "f64",
        "parallel": f"{s.ranks} MPI",
        "settings": {**asdict(s), "skin": skin},
        "particle_steps_per_s": case.n * res["steps"] / res["loop_s"],
        "timed_steps": res["steps"],
        "wall_s": res["loop_s"],
        "breakdown_s": res["sections"],
        "fixes_s": res["fixes"],
        "movers_s": sum(v for k, v in res["fixes"].items() if k.endswith(" move/mesh")),
        "neighbor_builds": res["builds"],
        "dangerous_builds": res["dangerous"],
        "toroidal_rad_s": res["circ"].rates(since=pick)[0],
        "samples": int(np.count_nonzero(t >= pick)),
        "lost": case.n - res["atoms_end"],
        "mesh_error_mm": res["mesh_error_m"] * 1e3,
    }


def one_round(a, case: Case, settings: list) -> list[dict]:
    """Every LIGGGHTS run (one a settings) and then vibrobowl's in each precision, from the
    case's settled bed: their rows. Both codes' circulation must come from samples at the
    same times."""
    rows, times = [], []
    for s in settings if "liggghts" in a.codes else ():
        res = run_liggghts(
            case.out / f"liggghts_{s.label()}",
            case,
            s,
            case.steps,
            case.timed,
            a.modify_timing == "on",
        )
        times.append(res["circ"].times)
        rows.append(liggghts_row(res, case, s, a.measure_from))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    for precision in a.precision if "vibrobowl" in a.codes else ():
        eng = vibrobowl_engine(case, precision)
        bowl = case.scenario.bowl
        circ, wall, lost = run_vibrobowl(case, eng, bowl.mean_radius, bowl.center_height)
        times.append(circ.times)
        t = np.asarray(circ.times)
        rows.append(
            {
                **case.common,
                "code": "vibrobowl",
                "precision": precision,
                "parallel": f"{a.threads} threads",
                "particle_steps_per_s": case.n * (case.steps - case.timed) / wall,
                "wall_s": wall,
                "toroidal_rad_s": circ.rates(since=a.measure_from)[0],
                "samples": int(np.count_nonzero(t >= a.measure_from)),
                "lost": lost,
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    for other in times[1:]:
        if len(other) != len(times[0]) or not np.allclose(other, times[0], rtol=0, atol=1e-9):
            raise SystemExit("peer.py: the codes' circulation samples are not at the same times")
    return rows


def ratios(rows: list[dict]) -> list[str]:
    """Per N, γ and vibrobowl precision: vibrobowl's particle-steps/s over the best
    LIGGGHTS run's of the same round, each round's and their median."""
    ours, theirs = {}, {}
    for r in rows:
        key = (r["n"], r["gamma_deg"], r["round"])
        if r["code"] == "vibrobowl":
            ours[key + (r["precision"],)] = r["particle_steps_per_s"]
        else:
            theirs[key] = max(theirs.get(key, 0.0), r["particle_steps_per_s"])
    per: dict[tuple, list[float]] = {}
    for key in sorted(ours):
        if key[:3] in theirs:
            per.setdefault((key[0], key[1], key[3]), []).append(ours[key] / theirs[key[:3]])
    return [
        f"N = {n}, γ = {gamma:g}°: vibrobowl {prec} / best LIGGGHTS (f64) = "
        + ", ".join(f"{x:.2f}" for x in v)
        + (f" (median {float(np.median(v)):.2f}, {len(v)} rounds)" if len(v) > 1 else "")
        for (n, gamma, prec), v in per.items()
    ]


CASE_COLUMNS = [
    ("N", 7, lambda r: r["n"]),
    ("γ", 5, lambda r: f"{r['gamma_deg']:g}"),
    ("round", 5, lambda r: r["round"]),
]


def comparison_table(rows: list[dict], as_json: bool) -> None:
    """Every row, LIGGGHTS's timing tables and the ratios (or the rows as JSON)."""

    def mesh(r):
        return f"{r['mesh_error_mm'] * 1e3:.1f}" if "settings" in r else "–"

    emit(
        rows,
        as_json,
        CASE_COLUMNS
        + [
            ("code", 13, lambda r: r["code"]),
            ("parallel", 10, lambda r: r["parallel"]),
            ("prec", 4, lambda r: r["precision"]),
            ("M p-steps/s", 12, lambda r: f"{r['particle_steps_per_s'] / 1e6:.3f}"),
            ("wall s", 8, lambda r: f"{r['wall_s']:.1f}"),
            ("rad/s", 8, lambda r: f"{r['toroidal_rad_s']:.3f}"),
            ("lost", 5, lambda r: r["lost"]),
            ("mesh µm", 7, mesh),
        ],
    )
    if as_json:
        return
    print("(prec: f32 is vibrobowl's mixed precision, positions in f64; LIGGGHTS runs in f64)")
    ours = [r for r in rows if "settings" in r]
    if ours:
        print("\nLIGGGHTS's timing over the timed window (s, % of its loop time; movers: its")
        print("move/mesh fixes, part of Modfy):")
        label = ("settings", 62, lambda r: liggghts.Settings(**r["settings"]).label())
        emit(ours, False, CASE_COLUMNS + [label] + liggghts.breakdown_columns())
    print()
    for line in ratios(rows):
        print(line)


def search_settings(a, case: Case, start: liggghts.Settings) -> liggghts.Settings:
    """LIGGGHTS's best settings on the case's bed (search.py), each configuration the best
    of ``--search-k`` runs of ``--search-duration`` s timed from ``--search-timed-from``;
    prints every configuration tried and the best as options of this script. ``dx_um``: the
    largest distance of a grain at the first sample from where the first configuration
    had it (the same model computed otherwise differs by round-off grown chaotically)."""
    steps = int(round(a.search_duration / case.dt))
    timed = int(round(a.search_timed_from / case.dt))
    if not 0 <= timed < steps or len(sample_steps(steps, case.every)) < 3:
        raise SystemExit(
            f"peer.py: --search-duration {a.search_duration} s must pass --search-timed-from "
            f"and hold two samples (one every {case.every * case.dt:.4g} s)"
        )
    trials: list[dict] = []
    first: list[np.ndarray] = []
    began = time.perf_counter()

    def measure(s: liggghts.Settings):
        runs = [
            run_liggghts(
                case.out / "search" / s.label() / f"run{j + 1}",
                case,
                s,
                steps,
                timed,
                a.modify_timing == "on",
                keep_dumps=False,
            )
            for j in range(a.search_k)
        ]
        res = max(runs, key=lambda r: r["steps"] / r["loop_s"])
        if not first:
            first.append(runs[0]["first_sample"])
        row = {
            **liggghts_row(res, case, s, a.search_timed_from),
            "kind": "search",
            "trial": len(trials) + 1,
            "runs_m": [case.n * r["steps"] / r["loop_s"] / 1e6 for r in runs],
            "dangerous_builds": max(r["dangerous"] for r in runs),
            "dx_um": max(float(np.nanmax(np.abs(r["first_sample"] - first[0]))) for r in runs)
            * 1e6,
        }
        trials.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
        return None if row["dangerous_builds"] else row["particle_steps_per_s"]

    dims = search.dimensions(a.ranks, case.skin_r)
    best, _ = search.coordinate_search(measure, start, dims, a.search_threshold, a.search_passes)
    minutes = (time.perf_counter() - began) / 60.0
    head = f"N = {case.n}, γ = {case.common['gamma_deg']:g}°"
    if a.json:
        for row in trials:
            print(json.dumps(row))
        print(
            json.dumps(
                {
                    "kind": "best",
                    "n": case.n,
                    "gamma_deg": case.common["gamma_deg"],
                    "settings": asdict(best),
                    "flags": best.flags(),
                }
            )
        )
    else:
        print(
            f"\nLIGGGHTS settings search, {head}: {len(trials)} configurations, "
            f"{len(trials) * a.search_k} runs of {steps} steps timed from step {timed}, "
            f"{minutes:.1f} min"
        )
        search.print_trials(trials, best)
        print(f"\nbest, {head}: {best.flags()}\n", flush=True)
    return best


def settings_from(a) -> liggghts.Settings:
    """The LIGGGHTS settings of the command line (ranks: the largest of ``--ranks``)."""
    return liggghts.Settings(
        ranks=max(a.ranks),
        bind=a.bind,
        processors=a.processors,
        skin=a.liggghts_skin,
        neigh_every=a.neigh_every,
        neigh_delay=a.neigh_delay,
        neigh_binsize=a.neigh_binsize,
        sort_every=a.sort_every,
        sort_binsize=a.sort_binsize,
    )


def arguments():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--config", type=Path, default=PAPER)
    p.add_argument("--n", type=int, nargs="+", default=[10000])
    p.add_argument("--gamma", type=float, nargs="+", default=[90.0, 270.0])
    p.add_argument("--duration", type=float, default=0.6, help="s of vibration")
    p.add_argument(
        "--measure-from",
        type=float,
        default=0.2,
        help="s into the vibration the circulation rate is fitted from",
    )
    p.add_argument(
        "--timed-from",
        type=float,
        default=None,
        help="s into the vibration the speed is timed from (default: --measure-from)",
    )
    p.add_argument("--settle", type=float, default=0.2, help="s of settling (vibrobowl)")
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument(
        "--precision",
        nargs="+",
        choices=["f32", "f64"],
        default=["f32", "f64"],
        help="vibrobowl's simulation.precision, a run each (f32: positions in f64)",
    )
    p.add_argument(
        "--codes",
        nargs="+",
        choices=["liggghts", "vibrobowl"],
        default=["liggghts", "vibrobowl"],
        help="which codes vibrate the bed",
    )
    p.add_argument("--bed-of", type=int, default=None, metavar="N0")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", type=Path, default=Path("peer_runs"))
    p.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="rounds per N and γ, each every LIGGGHTS run then vibrobowl from the "
        "same settled bed (the ratio of a round compares runs minutes apart)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object per row")
    g = p.add_argument_group("LIGGGHTS's settings (liggghts.Settings)")
    g.add_argument("--bind", choices=["none", "core"], default="none", help="mpirun --bind-to")
    g.add_argument("--processors", default="* * *", help="the MPI grid, e.g. '2 1 1'")
    g.add_argument(
        "--liggghts-skin",
        type=float,
        default=None,
        metavar="F",
        help="neighbour skin, grain radii (default: vibrobowl's simulation.skin)",
    )
    g.add_argument("--neigh-every", type=int, default=1)
    g.add_argument("--neigh-delay", type=int, default=0)
    g.add_argument(
        "--neigh-binsize",
        type=float,
        default=0.0,
        metavar="F",
        help="neighbour bins, × the neighbour cutoff (0: LIGGGHTS's ½)",
    )
    g.add_argument("--sort-every", type=int, default=1000, help="atom_modify sort Nfreq, 0: off")
    g.add_argument(
        "--sort-binsize",
        type=float,
        default=0.0,
        metavar="F",
        help="sort bins, × the neighbour cutoff (0: LIGGGHTS's ½)",
    )
    g.add_argument(
        "--modify-timing",
        choices=["on", "off"],
        default="on",
        help="LIGGGHTS's per-fix timing (Modfy and a line a fix in its table)",
    )
    s = p.add_argument_group("the settings search (search.py)")
    s.add_argument("--search", action="store_true", help="search LIGGGHTS's settings first")
    s.add_argument("--search-k", type=int, default=2, help="runs a configuration, best taken")
    s.add_argument("--search-threshold", type=float, default=0.03, help="least gain to move")
    s.add_argument("--search-passes", type=int, default=3, help="most passes over the settings")
    s.add_argument("--search-duration", type=float, default=0.15, help="s of vibration a run")
    s.add_argument("--search-timed-from", type=float, default=0.05, help="s, timed from")
    a = p.parse_args()
    if a.repeat < 1:
        raise SystemExit(f"peer.py: --repeat must be at least 1, not {a.repeat}")
    if a.search_k < 1:
        raise SystemExit(f"peer.py: --search-k must be at least 1, not {a.search_k}")
    if "liggghts" in a.codes and shutil.which("liggghts") is None:
        raise SystemExit("peer.py: no 'liggghts' on PATH (apt-get install liggghts)")
    if a.search and "liggghts" not in a.codes:
        raise SystemExit("peer.py: --search searches LIGGGHTS's settings: --codes liggghts")
    return a


def main() -> None:
    a = arguments()
    print_machine(a.json)
    if not a.json:
        print(
            "Timed: each code's stepping only; both sample between timed runs (LIGGGHTS: "
            "write_dump between `run … pre no` segments, the segments' loop times summed)",
            flush=True,
        )
    rows = []
    for n in a.n:
        for gamma in a.gamma:
            case = prepare(a, n, gamma)
            given = settings_from(a)
            if given.skin is None:  # vibrobowl's, in grain radii
                given = replace(given, skin=round(case.skin_r, 6))
            if a.search:
                chosen = [search_settings(a, case, given)]
            else:
                chosen = [replace(given, ranks=r).normal() for r in a.ranks]
            for round_ in range(a.repeat):
                case.common["round"] = round_ + 1
                rows += one_round(a, case, chosen)
    comparison_table(rows, a.json)


if __name__ == "__main__":
    main()
