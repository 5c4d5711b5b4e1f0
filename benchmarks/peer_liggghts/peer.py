"""vibrobowl against LIGGGHTS 3.8 on the same vibrating-bowl scenario (not a test: prints figures).

    python benchmarks/peer_liggghts/peer.py [--config configs/paper.yaml] [--n 10000]
        [--gamma 90 270] [--duration 0.6] [--measure-from 0.2] [--ranks 1 2] [--threads 2]
        [--bed-of N0] [--settle 0.2] [--repeat 1] [--set KEY=VALUE ...] [--out DIR] [--json]

For each N and γ: vibrobowl fills N grains of the config's media (no parts: LIGGGHTS-PUBLIC
has no rigid clumps) into the bowl held at the pose the steady vibration starts from and
settles them for ``--settle`` s. That settled bed is the common start: vibrobowl vibrates
it for ``--duration`` s (``--threads`` threads), and LIGGGHTS (``liggghts``, Debian package)
vibrates the same grains in the same bowl — exported STL at its t = 0 pose, stacked
``move/mesh viblin``/``vibrot`` from the steady-state harmonics, the same materials, Hertz
+ tangential history + EPSD2 rolling friction, time step and neighbour skin — with 1 and 2
MPI ranks. Both sample the grains every quarter shaft revolution (vibrobowl in memory,
LIGGGHTS through a dump) and the same code (vibrobowl.metrics.circulation) turns the
samples into toroidal rates, measured from ``--measure-from`` s on.

Particle-steps/s: grains × steps / wall time, over the vibration from ``--timed-from`` s
(default ``--measure-from``: the flow is established) to the end — for LIGGGHTS the "Loop
time" of the deck's second ``run``; both include their sampling. Each LIGGGHTS run also
dumps the moving mesh a few times and the script checks its vertices against vibrobowl's
pose of the bowl (``mesh_error_mm``: the largest vertex distance; the steady displacement is ~3 mm).

``--repeat K`` runs K rounds of every code from the same settled bed (vibrobowl on a fresh
engine after the first round: bit for bit the same vibration) and prints vibrobowl's rate
over the better LIGGGHTS run's per round, and their median: on a VM whose speed wanders by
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
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import liggghts
from common import PAPER, bowl_scenario, emit, settled_bed

from vibrobowl.stages import SAMPLES_PER_CYCLE


def body_frame(motion, t: float, x: np.ndarray) -> np.ndarray:
    c, rot = motion.pose(t)
    return (x - c) @ rot


def run_vibrobowl(
    motion,
    model,
    eng,
    dt: float,
    steps: int,
    every: int,
    mean_radius: float,
    center_height: float,
    timed_from: int,
):
    from vibrobowl.kernels.status import STATUS_ESCAPED
    from vibrobowl.metrics.circulation import Circulation

    n = model.n_grains
    circ = Circulation(mean_radius, center_height)
    eng.set_motion(motion, 0.0)

    def sample():
        x = eng.state.x.to_numpy()[:n]
        keep = eng.state.status.to_numpy()[:n] != STATUS_ESCAPED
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


def run_liggghts(
    workdir: Path,
    ranks: int,
    scenario,
    motion,
    model,
    eng,
    dt: float,
    mesh,
    steps: int,
    every: int,
    timed_from: int,
):
    """Write the deck for the engine's present (settled) grains, run it, read it back."""
    import trimesh

    from vibrobowl.metrics.circulation import Circulation

    workdir.mkdir(parents=True, exist_ok=True)
    n = model.n_grains
    x = eng.state.x.to_numpy()[:n].astype(float)
    v = eng.state.v.to_numpy()[:n].astype(float)
    radius = model.radius.to_numpy()[:n].astype(float)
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
        radius,
        scenario.materials[scenario.media.material].density,
        (lo, hi),
    )
    mesh_every = max(steps // 3 + 7, 1)
    liggghts.write_input(
        workdir / "in.bowl",
        materials=scenario.materials,
        contact=scenario.contact,
        grain_material=scenario.media.material,
        wall_material=scenario.bowl.material,
        dt=dt,
        skin=float(model.skin[None]),
        steps=steps,
        dump_every=every,
        motion=motion,
        centre0=centre0,
        mesh_dump_step=mesh_every,
        timed_from=timed_from,
    )
    for old in workdir.glob("mesh*.stl"):
        old.unlink()
    cmd = ["liggghts", "-in", "in.bowl", "-log", "log.liggghts"]  # (-screen none crashes it)
    if ranks > 1:
        cmd = ["mpirun", "--allow-run-as-root", "--bind-to", "none", "-np", str(ranks)] + cmd
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True)
    log = (workdir / "log.liggghts").read_text() if (workdir / "log.liggghts").exists() else ""
    if proc.returncode != 0 or "Loop time" not in log:
        tail = "\n".join((log or proc.stdout + proc.stderr).splitlines()[-15:])
        raise SystemExit(f"LIGGGHTS failed in {workdir} (exit {proc.returncode}):\n{tail}")
    loop, _, run_steps, atoms = liggghts.loop_time(log)
    circ = Circulation(scenario.bowl.mean_radius, scenario.bowl.center_height)
    for step, xs in liggghts.read_dump(workdir / "dump.grains", n):
        keep = np.isfinite(xs[:, 0])
        xs[~keep] = 0.0
        circ.sample(step * dt, body_frame(motion, step * dt, xs), keep=keep)
    error = mesh_error(workdir, motion, mesh, dt)
    return {
        "circ": circ,
        "loop_s": loop,
        "steps": run_steps,
        "atoms_end": atoms,
        "mesh_error_m": error,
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


def restart(model, eng, settled: dict, motion):
    """A fresh engine on the settled bed (``settled``: its state, with its clock, after
    settling with the bowl held at the vibration's starting pose): the same vibration
    again."""
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dynamics import HeldMotion

    eng.state.from_numpy(settled)
    return Engine(model, eng.state, eng.dt, HeldMotion.at(motion, 0.0))


def one_round(
    a,
    case: Path,
    scenario,
    motion,
    model,
    eng,
    dt: float,
    mesh,
    steps: int,
    every: int,
    timed: int,
    common: dict,
    setup: float,
) -> list[dict]:
    """Every LIGGGHTS run (``a.ranks``) and then vibrobowl's, from the engine's settled bed:
    their rows."""
    n = common["n"]
    rows = []
    for ranks in a.ranks if "liggghts" in a.codes else ():
        res = run_liggghts(
            case / f"liggghts_np{ranks}",
            ranks,
            scenario,
            motion,
            model,
            eng,
            dt,
            mesh,
            steps,
            every,
            timed,
        )
        rows.append(
            {
                **common,
                "code": "LIGGGHTS 3.8",
                "parallel": f"{ranks} MPI",
                "particle_steps_per_s": n * res["steps"] / res["loop_s"],
                "timed_steps": res["steps"],
                "wall_s": res["loop_s"],
                "toroidal_rad_s": res["circ"].rates(since=a.measure_from)[0],
                "lost": n - res["atoms_end"],
                "mesh_error_mm": res["mesh_error_m"] * 1e3,
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    if "vibrobowl" in a.codes:
        circ, wall, lost = run_vibrobowl(
            motion,
            model,
            eng,
            dt,
            steps,
            every,
            scenario.bowl.mean_radius,
            scenario.bowl.center_height,
            timed,
        )
        rows.append(
            {
                **common,
                "code": "vibrobowl",
                "parallel": f"{a.threads} threads",
                "particle_steps_per_s": n * (steps - timed) / wall,
                "wall_s": wall,
                "toroidal_rad_s": circ.rates(since=a.measure_from)[0],
                "lost": lost,
                "setup_and_settle_s": setup,
            }
        )
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def ratios(rows: list[dict]) -> list[str]:
    """Per N, γ: vibrobowl's particle-steps/s over the better LIGGGHTS run's of the same
    round, each round's and their median."""
    ours, theirs = {}, {}
    for r in rows:
        key = (r["n"], r["gamma_deg"], r["round"])
        side = ours if r["code"] == "vibrobowl" else theirs
        side[key] = max(side.get(key, 0.0), r["particle_steps_per_s"])
    per: dict[tuple, list[float]] = {}
    for key in sorted(ours.keys() & theirs.keys()):
        per.setdefault(key[:2], []).append(ours[key] / theirs[key])
    return [
        f"N = {n}, γ = {gamma:g}°: vibrobowl / better LIGGGHTS = "
        + ", ".join(f"{x:.2f}" for x in v)
        + (f" (median {float(np.median(v)):.2f}, {len(v)} rounds)" if len(v) > 1 else "")
        for (n, gamma), v in per.items()
    ]


def main() -> None:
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
    a = p.parse_args()
    if a.repeat < 1:
        raise SystemExit(f"peer.py: --repeat must be at least 1, not {a.repeat}")
    if shutil.which("liggghts") is None:
        raise SystemExit("peer.py: no 'liggghts' on PATH (apt-get install liggghts)")
    rows = []
    for n in a.n:
        for gamma in a.gamma:
            scenario = bowl_scenario(a.config, n, gamma, a.threads, a.bed_of, tuple(a.set))
            motion, model, eng, dt, mesh, setup = settled_bed(scenario, n, a.settle)
            period = 2.0 * math.pi / motion.shaft_speed
            every = max(int(round(period / SAMPLES_PER_CYCLE / dt)), 1)
            steps = int(round(a.duration / dt))
            timed = int(round((a.measure_from if a.timed_from is None else a.timed_from) / dt))
            timed = min(timed, steps - 1)
            if steps - int(round(a.measure_from / dt)) < 2 * every:
                raise SystemExit(
                    f"peer.py: --duration {a.duration} s leaves fewer than two "
                    f"circulation samples (one every {every * dt:.4g} s) after "
                    f"--measure-from {a.measure_from} s"
                )
            radius = float(model.radius.to_numpy()[0])
            common = {
                "n": n,
                "gamma_deg": gamma,
                "radius_mm": radius * 1e3,
                "dt_s": dt,
                "steps": steps,
                "timed_steps": steps - timed,
                "faces": len(mesh.faces),
                "resolution": f"{scenario.bowl.resolution.toroidal}x"
                f"{scenario.bowl.resolution.poloidal}",
            }
            case = a.out / f"n{n}_g{gamma:g}"
            settled = eng.state.to_numpy()
            for round_ in range(a.repeat):
                if round_ > 0:  # the settled bed again on a fresh engine: bit for bit the
                    # same vibration (tests/validation/test_dem_bowl.py, the checkpoint test)
                    eng = restart(model, eng, settled, motion)
                common["round"] = round_ + 1
                rows += one_round(
                    a,
                    case,
                    scenario,
                    motion,
                    model,
                    eng,
                    dt,
                    mesh,
                    steps,
                    every,
                    timed,
                    common,
                    setup,
                )
    emit(
        rows,
        a.json,
        [
            ("N", 7, lambda r: r["n"]),
            ("γ", 5, lambda r: f"{r['gamma_deg']:g}"),
            ("round", 5, lambda r: r["round"]),
            ("code", 13, lambda r: r["code"]),
            ("parallel", 10, lambda r: r["parallel"]),
            ("M p-steps/s", 12, lambda r: f"{r['particle_steps_per_s'] / 1e6:.3f}"),
            ("wall s", 8, lambda r: f"{r['wall_s']:.1f}"),
            ("rad/s", 8, lambda r: f"{r['toroidal_rad_s']:.3f}"),
            ("lost", 5, lambda r: r["lost"]),
        ],
    )
    if not a.json:
        for line in ratios(rows):
            print(line)


if __name__ == "__main__":
    main()
