"""What a sweep's cases cost to start (not a test: prints figures).

    python benchmarks/bench_sweep.py [--config configs/quick.yaml] [--cases 4] [--workers 1]
                                     [--shapes 1] [--set K=V ...] [--json]

``--cases`` short runs of ``--config`` (a few milliseconds of vibration, so that each is
mostly its start) at as many separation angles, two ways, with Taichi's offline cache
filled by a first run of each shape beforehand (so that neither pays a cold compile):

- **sweep**: ``vibrobowl sweep`` over the angles, ``--workers`` at a time: the cases run in
  case workers (vibrobowl.worker), which keep Taichi and the compiled kernels from one
  case to the next of the same shape;
- **fresh**: each case as ``vibrobowl run`` in a process of its own, ``--workers`` at a
  time (what a sweep cost before the case workers).

``--shapes 2`` makes every other angle a case of another grain radius (another grid: a
shape of its own), as in a sweep over two axes. Each row gives the wall seconds of all the
cases and per case.

``--spec SWEEP.yaml`` times that sweep file instead (its cases cut to the same few
milliseconds, ``--workers`` at a time): ``vibrobowl sweep`` from an empty Taichi cache
(**cold**: what its compiles cost) and again on the cache it filled (**warm**), e.g.
``--spec configs/fill_study.yaml --workers 2``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml
from common import emit, print_machine

ROOT = Path(__file__).resolve().parent.parent
SHORT = {
    "simulation.settle_time": 0.002,
    "simulation.duration": 0.004,
    "simulation.measure_from": 0.0,
}


def _cli(args: list[str], env: dict) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "vibrobowl", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
    )
    if done.returncode != 0:
        raise SystemExit(f"vibrobowl {args[0]} failed ({done.returncode}):\n{done.stderr}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "quick.yaml"))
    ap.add_argument("--cases", type=int, default=4)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--shapes", type=int, choices=(1, 2), default=1)
    ap.add_argument("--set", action="append", default=[], metavar="K=V")
    ap.add_argument("--spec", metavar="SWEEP.yaml", help="time this sweep file, cold and warm")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    print_machine(a.json)
    threads = max(1, len(os.sched_getaffinity(0)) // a.workers)
    common = {**SHORT, "simulation.threads": threads}
    for item in a.set:
        key, _, value = item.partition("=")
        common[key] = yaml.safe_load(value)
    rows = _spec(a, common) if a.spec else _angles(a, common)
    for r in rows:
        r.update(workers=a.workers, threads=threads)
        r["per_case_s"] = r["seconds"] / r["cases"]
    emit(
        rows,
        a.json,
        [
            ("how", 6, lambda r: r["how"]),
            ("cases", 6, lambda r: str(r["cases"])),
            ("shapes", 7, lambda r: str(r["shapes"])),
            ("workers", 8, lambda r: str(r["workers"])),
            ("threads", 8, lambda r: str(r["threads"])),
            ("wall s", 8, lambda r: f"{r['seconds']:.2f}"),
            ("s a case", 9, lambda r: f"{r['per_case_s']:.2f}"),
        ],
    )


def _spec(a, common: dict) -> list[dict]:
    """``--spec``: the sweep file's cases (its own ``set``, then ``common``), cold and warm."""
    path = Path(a.spec).resolve()
    spec = yaml.safe_load(path.read_text())
    spec["base"] = str((path.parent / spec["base"]).resolve())
    # (the threads the sweep's own, cores // workers, unless --set says)
    told = any(i.startswith("simulation.threads=") for i in a.set)
    ours = {k: v for k, v in common.items() if told or k != "simulation.threads"}
    spec["set"] = {**(spec.get("set") or {}), **ours}
    from vibrobowl import sweep

    rows = []
    with tempfile.TemporaryDirectory(prefix="vibrobowl-bench-sweep-") as tmp:
        tmp = Path(tmp)
        (tmp / "s.yaml").write_text(yaml.safe_dump(spec))
        cases = len(sweep.load(tmp / "s.yaml").cases)
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(tmp / "ticache"))
        for how in ("cold", "warm"):
            t = time.perf_counter()
            _cli(["sweep", str(tmp / "s.yaml"), "--out", str(tmp / how), "--workers",
                  str(a.workers)], env)  # fmt: skip
            rows.append({"how": how, "seconds": time.perf_counter() - t, "cases": cases,
                         "shapes": "-"})  # fmt: skip
    return rows


def _angles(a, common: dict) -> list[dict]:
    """The sweep over ``--cases`` angles against a fresh process a case (the module)."""
    gammas = [(90.0 + 360.0 * k / a.cases) % 360.0 for k in range(a.cases)]
    from vibrobowl import config

    r0 = config.load(a.config).media.radius
    if not isinstance(r0, float):
        raise SystemExit(f"{a.config}: media.radius must be one radius, not a range")
    radii = [r0 if a.shapes == 1 or k % 2 == 0 else 0.8 * r0 for k in range(a.cases)]
    rows = []
    with tempfile.TemporaryDirectory(prefix="vibrobowl-bench-sweep-") as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(tmp / "ticache"))

        def items(k):
            values = {
                **common,
                "machine.unbalance.separation_deg": gammas[k],
                "media.radius": radii[k],
            }
            return [w for key, v in values.items() for w in ("--set", f"{key}={v}")]

        def fresh(k, folder):
            _cli(["run", a.config, *items(k), "--out", str(folder / f"{k}.h5"), "--json"], env)

        for k in sorted({radii.index(r) for r in radii}):  # fill the cache, a run a shape
            fresh(k, tmp)
        spec = {
            "base": str(Path(a.config).resolve()),
            "set": common,
            "axes": {"machine.unbalance.separation_deg": gammas, "media.radius": radii},
            "combine": "zip",
        }
        (tmp / "s.yaml").write_text(yaml.safe_dump(spec))
        t = time.perf_counter()
        _cli(["sweep", str(tmp / "s.yaml"), "--out", str(tmp / "sw"), "--workers",
              str(a.workers)], env)  # fmt: skip
        rows.append({"how": "sweep", "seconds": time.perf_counter() - t})
        (tmp / "fr").mkdir()
        t = time.perf_counter()
        with ThreadPoolExecutor(a.workers) as pool:
            list(pool.map(lambda k: fresh(k, tmp / "fr"), range(a.cases)))
        rows.append({"how": "fresh", "seconds": time.perf_counter() - t})
    for r in rows:
        r.update(cases=a.cases, shapes=a.shapes)
    return rows


if __name__ == "__main__":
    main()
