"""What compiling once a process through ndarrays would cost (not a test: prints figures).

    python benchmarks/bench_ndarray.py [--n 10000 50000 200000] [--rounds 8] [--calls 15]
                                       [--threads 2] [--json]

The engine's kernels read fields that each model makes, so Taichi compiles them for every
model (it keys a kernel by the fields it reads), and its offline cache keys them by the
fields' ids, counted from the program's start. A kernel that takes its arrays as ndarray
arguments is compiled once for every size. This script measures both sides of that trade
on a loop shaped like the step's pairs pass (each grain's upper neighbours from CSR lists,
a Hertz-like law with a tangential spring kept per entry, f32 with f64 positions, the
engine's compile settings):

1. **speed** — the same loop over the same random bed of N grains (a packing fraction of
   0.55, lists to 1.25 diameters), once as a kernel over fields (one kernel for each N, as
   the engine's are) and once over ndarrays (one kernel for every N): in ``--rounds``
   rounds that alternate the order, ``--calls`` calls of each, timed as the kernel's own
   tasks (Taichi's kernel profiler, their mean) and as a call from Python (the median);
   the ratio ndarray/field of each round's figures, the compiled instances each N added,
   and whether the forces are the same bits;
2. **the offline cache** — in fresh interpreters sharing an empty cache folder: a field
   kernel alone, again, and after one other field was made first; an ndarray kernel alone,
   at another size, and after another field. Each run's first launch is timed and the
   cache's files counted, so that a hit reads as a launch of tens of ms and no new file.
"""

# (no "from __future__ import annotations": Taichi reads a kernel's annotations as objects)
import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from common import emit, print_machine

_LAW = r'''
import taichi as ti

vec3 = ti.types.vector(3, ti.f32)
pos3 = ti.types.vector(3, ti.f64)


@ti.func
def law(d, ra, rb, va, vb, xi, dt):
    """A Hertz-like contact with a tangential spring and a Coulomb cut (the step's shape)."""
    reach = ra + rb
    f = ti.Vector([0.0, 0.0, 0.0])
    xi_new = ti.Vector([0.0, 0.0, 0.0])
    touching = 0
    dist2 = d.norm_sqr()
    if dist2 < reach * reach:
        dist = ti.sqrt(dist2)
        n = d * (1.0 / dist)
        delta = reach - dist
        sq = ti.sqrt(ra * rb / reach * delta)
        vrel = va - vb
        vn = vrel.dot(n)
        fn = (2.0 / 3.0) * 2.0e7 * sq * delta - 0.1 * ti.sqrt(sq) * vn
        xi_new = xi - xi.dot(n) * n + (vrel - vn * n) * dt
        ft = -8.0e6 * sq * xi_new
        limit = 0.5 * ti.abs(fn)
        if ft.norm_sqr() > limit * limit:
            scale = limit / ti.sqrt(ft.norm_sqr())
            ft *= scale
            xi_new *= scale
        f = fn * n + ft
        touching = 1
    return f, xi_new, touching


@ti.func
def row(i, x: ti.template(), v: ti.template(), rad: ti.template(), start: ti.template(),
        count: ti.template(), nbr: ti.template(), hist: ti.template(), f: ti.template(), dt):
    """Grain i's pairs with its upper neighbours (fields or ndarrays alike): its force
    into f[i], each touching pair's spring into hist; how many touch."""
    acc = ti.Vector([0.0, 0.0, 0.0])
    touched = 0
    for e in range(start[i], start[i] + count[i]):
        j = nbr[e]
        d = ti.cast(x[i] - x[j], ti.f32)
        fij, xi, t = law(d, rad[i], rad[j], v[i], v[j], hist[e], dt)
        if t != 0:
            hist[e] = xi
        acc += fij
        touched += t
    f[i] = acc
    return touched
'''

_CACHE_CHILD = r"""
import os, sys, time
import taichi as ti
folder, case, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
ti.init(arch=ti.cpu, offline_cache=True, offline_cache_file_path=folder, log_level=ti.WARN,
        fast_math=False)
if case.endswith("after another field"):
    other = ti.field(ti.f32, 777)
    other[3] = 1.0
if case.startswith("field"):
    x = ti.field(ti.f32, n)

    @ti.kernel
    def k(a: ti.f32) -> ti.f32:
        s = 0.0
        for i in range(n):
            x[i] = ti.sqrt(a * i) + ti.sin(a * i) * ti.cos(a + i) + ti.exp(-a * i)
            s += x[i]
        return s

    launch = lambda: k(0.5)
else:
    x = ti.ndarray(ti.f32, n)

    @ti.kernel
    def k(x: ti.types.ndarray(dtype=ti.f32, ndim=1), a: ti.f32) -> ti.f32:
        s = 0.0
        for i in range(x.shape[0]):
            x[i] = ti.sqrt(a * i) + ti.sin(a * i) * ti.cos(a + i) + ti.exp(-a * i)
            s += x[i]
        return s

    launch = lambda: k(x, 0.5)
files = len(os.listdir(folder))
t = time.perf_counter()
launch()
print(time.perf_counter() - t, files)
"""

_CACHE_CASES = [
    ("field kernel alone", 1000),
    ("field kernel alone, again", 1000),
    ("field kernel after another field", 1000),
    ("ndarray kernel alone", 1000),
    ("ndarray kernel at another size", 5000),
    ("ndarray kernel after another field", 3000),
]


def bed(n: int, seed: int = 0):
    """n grains of radius 0.5 at random in a cube (packing fraction 0.55), each one's upper
    neighbours within 1.25 diameters as CSR lists, and random velocities."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    side = (n * 1.0 / 0.55) ** (1.0 / 3.0)
    x = rng.uniform(0.0, side, (n, 3))
    pairs = cKDTree(x).query_pairs(1.25, output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    count = np.bincount(pairs[:, 0], minlength=n).astype(np.int32)
    start = (np.cumsum(count) - count).astype(np.int32)
    v = rng.normal(0.0, 0.1, (n, 3)).astype(np.float32)
    return x, v, np.full(n, 0.5, np.float32), start, count, pairs[:, 1].astype(np.int32)


def kernels(law):
    """(a function making the field kernel of one size, the ndarray kernel)."""
    import taichi as ti

    vec3, pos3 = law.vec3, law.pos3

    def over_fields(n, m):
        # (the same fields, one kernel for each N: the engine's kind)
        x, v = ti.Vector.field(3, ti.f64, n), ti.Vector.field(3, ti.f32, n)
        f = ti.Vector.field(3, ti.f32, n)
        rad, start, count = ti.field(ti.f32, n), ti.field(ti.i32, n), ti.field(ti.i32, n)
        nbr, hist = ti.field(ti.i32, m), ti.Vector.field(3, ti.f32, m)

        @ti.kernel
        def step(dt: ti.f32) -> ti.i32:
            total = 0
            for i in range(n):
                total += law.row(i, x, v, rad, start, count, nbr, hist, f, dt)
            return total

        return step, (x, v, rad, start, count, nbr), f

    nd = ti.types.ndarray

    @ti.kernel
    def over_ndarrays(
        x: nd(dtype=pos3, ndim=1),
        v: nd(dtype=vec3, ndim=1),
        rad: nd(dtype=ti.f32, ndim=1),
        start: nd(dtype=ti.i32, ndim=1),
        count: nd(dtype=ti.i32, ndim=1),
        nbr: nd(dtype=ti.i32, ndim=1),
        hist: nd(dtype=vec3, ndim=1),
        f: nd(dtype=vec3, ndim=1),
        dt: ti.f32,
    ) -> ti.i32:
        total = 0
        for i in range(x.shape[0]):
            total += law.row(i, x, v, rad, start, count, nbr, hist, f, dt)
        return total

    return over_fields, over_ndarrays


def timed_calls(fn, calls: int) -> tuple[float, float]:
    """(median wall time of a call, mean time in the kernel's own tasks by Taichi's kernel
    profiler), s, over ``calls`` calls after one untimed."""
    import taichi as ti

    fn()
    ti.profiler.clear_kernel_profiler_info()
    times = []
    for _ in range(calls):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), ti.profiler.get_kernel_profiler_total_time() / calls


def speed(ns, rounds: int, calls: int, threads: int) -> list[dict]:
    import importlib.util

    import taichi as ti

    ti.init(
        arch=ti.cpu,
        cpu_max_num_threads=threads,
        default_fp=ti.f32,
        fast_math=False,
        offline_cache=False,
        log_level=ti.WARN,
        kernel_profiler=True,
    )
    # (the law in a module file of its own, there while kernels compile: Taichi reads a
    # function's source from its file)
    with tempfile.TemporaryDirectory(prefix="bench-ndarray-") as folder:
        path = os.path.join(folder, "bench_ndarray_law.py")
        with open(path, "w") as fh:
            fh.write(_LAW)
        spec = importlib.util.spec_from_file_location("bench_ndarray_law", path)
        law = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(law)
        made = kernels(law)  # (the ndarray kernel one for every N)
        return [one_size(n, law, made, rounds, calls) for n in ns]


def one_size(n: int, law, made, rounds: int, calls: int) -> dict:
    """The speed row of N grains (:func:`speed`)."""
    import taichi as ti

    over_fields, over_ndarrays = made
    x, v, rad, start, count, nbr = bed(n)
    m = len(nbr)
    step, fields, f_field = over_fields(n, m)
    for field, values in zip(fields, (x, v, rad, start, count, nbr)):
        field.from_numpy(values)
    arrays = []
    for dtype, values in zip(
        (law.pos3, law.vec3, ti.f32, ti.i32, ti.i32, ti.i32), (x, v, rad, start, count, nbr)
    ):
        a = ti.ndarray(dtype, values.shape[0])
        a.from_numpy(values)
        arrays.append(a)
    hist, f_nd = ti.ndarray(law.vec3, m), ti.ndarray(law.vec3, n)
    known = len(over_ndarrays._primal.compiled_kernels)
    t = time.perf_counter()
    touching = step(1e-6)
    first_field = time.perf_counter() - t
    t = time.perf_counter()
    touching_nd = over_ndarrays(*arrays, hist, f_nd, 1e-6)
    first_nd = time.perf_counter() - t
    instances = len(over_ndarrays._primal.compiled_kernels) - known
    same = touching == touching_nd and np.array_equal(f_field.to_numpy(), f_nd.to_numpy())
    run = {
        "field": lambda: step(1e-6),
        "ndarray": lambda: over_ndarrays(*arrays, hist, f_nd, 1e-6),
    }
    wall = {k: [] for k in run}
    own = {k: [] for k in run}
    for r in range(rounds):
        for k in run if r % 2 == 0 else reversed(run):
            w, o = timed_calls(run[k], calls)
            wall[k].append(w)
            own[k].append(o)
    row = {
        "kind": "speed",
        "n": n,
        "entries": m,
        "touching": int(touching),
        "same_forces": bool(same),
        "first_call_field_s": round(first_field, 3),
        "first_call_ndarray_s": round(first_nd, 3),
        "ndarray_instances_added": instances,
    }
    for label, times in (("kernel", own), ("call", wall)):
        ratios = np.array(times["ndarray"]) / np.array(times["field"])
        row[f"{label}_field_ms"] = round(1e3 * float(np.median(times["field"])), 3)
        row[f"{label}_ndarray_ms"] = round(1e3 * float(np.median(times["ndarray"])), 3)
        row[f"{label}_ratio_median"] = round(float(np.median(ratios)), 3)
        row[f"{label}_ratio_min"] = round(float(ratios.min()), 3)
        row[f"{label}_ratio_max"] = round(float(ratios.max()), 3)
    print(f"  N = {n}: kernel time ratio {row['kernel_ratio_median']}", file=sys.stderr)
    return row


def offline_cache() -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as folder, tempfile.TemporaryDirectory() as code:
        # (a file: Taichi reads a kernel's source from its file)
        child = os.path.join(code, "bench_ndarray_cache.py")
        with open(child, "w") as fh:
            fh.write(_CACHE_CHILD)
        for case, n in _CACHE_CASES:
            out = subprocess.run(
                [sys.executable, child, folder, case, str(n)],
                capture_output=True,
                text=True,
                check=True,
            )
            seconds, files = out.stdout.split()[-2:]
            # (Taichi writes its cache at the program's end: the files a run found)
            row = {
                "kind": "offline cache",
                "case": case,
                "n": n,
                "first_launch_s": round(float(seconds), 3),
                "cache_files_found": int(files),
            }
            rows.append(row)
    return rows


def _ratio(label):
    def cell(r):
        spread = f"{r[label + '_ratio_min']:.2f}-{r[label + '_ratio_max']:.2f}"
        return f"{r[label + '_ratio_median']:.3f} ({spread})"

    return cell


SPEED_COLUMNS = [
    ("N", 7, lambda r: r["n"]),
    ("entries", 8, lambda r: r["entries"]),
    ("touching", 8, lambda r: r["touching"]),
    ("kernel field ms", 15, lambda r: f"{r['kernel_field_ms']:.2f}"),
    ("ndarray ms", 10, lambda r: f"{r['kernel_ndarray_ms']:.2f}"),
    ("ratio (rounds)", 20, _ratio("kernel")),
    ("call field ms", 13, lambda r: f"{r['call_field_ms']:.2f}"),
    ("ndarray ms", 10, lambda r: f"{r['call_ndarray_ms']:.2f}"),
    ("ratio (rounds)", 20, _ratio("call")),
    ("same bits", 9, lambda r: "yes" if r["same_forces"] else "NO"),
    ("new ndarray kernels", 19, lambda r: r["ndarray_instances_added"]),
]
CACHE_COLUMNS = [
    ("case", 36, lambda r: r["case"]),
    ("N", 5, lambda r: r["n"]),
    ("first launch s", 14, lambda r: f"{r['first_launch_s']:.3f}"),
    ("cache files found", 17, lambda r: r["cache_files_found"]),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10000, 50000, 200000])
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--calls", type=int, default=15)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    print_machine(as_json=args.json)
    emit(speed(args.n, args.rounds, args.calls, args.threads), args.json, SPEED_COLUMNS)
    emit(offline_cache(), args.json, CACHE_COLUMNS)


if __name__ == "__main__":
    main()
