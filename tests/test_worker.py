"""A sweep's case worker (vibrobowl.worker): a process that runs cases one after another,
keeping its compiled kernels between cases of one shape, giving each the results a process
of its own gives, and surviving a case whose process dies."""

import json
import threading
import time

import h5py
import numpy as np
import pytest

from helpers import QUICK
from vibrobowl import budget, worker

# test_sweep.py's tiny case (300 grains, no parts, 0.05 s of vibration, one thread)
TINY = [
    "media.count=300",
    "parts=[]",
    "simulation.settle_time=0.02",
    "simulation.duration=0.05",
    "simulation.measure_from=0.01",
    "simulation.threads=1",
]
# the same at the other angle: a case of the same shape
AT_270 = TINY + ["machine.unbalance.separation_deg=270"]
# and of other contact properties, grains of another material, a bowl of a fourth one, a
# material's other density and another time step: numbers the kernels read at run time, a
# shape of the same (and the shape of TINY coupled too: the mode is read at run time)
RECALIBRATED = AT_270 + [
    "contacts.default.friction=0.3",
    "contacts.default.restitution=0.7",
    "media.material=steel",
    "materials.glass={density: 2500, youngs_modulus: 6.0e7, poisson_ratio: 0.22}",
    "bowl.material=glass",
    "materials.steel.density=7000",
    "simulation.rayleigh_fraction=0.15",
]
# the summary's keys that are timings or the file written, not results
TIMINGS = {"wall_time_s", "particle_steps_per_s", "output"}


def _datasets(path) -> dict:
    found = {}
    with h5py.File(path) as f:
        f.visititems(lambda n, o: found.__setitem__(n, o[()]) if hasattr(o, "shape") else None)
    return found


def test_signatures_follow_the_shape_not_the_angle_the_seed_the_counts_sizes_or_contacts():
    base = worker.signature(QUICK, TINY)
    assert base is not None
    for same in (
        "machine.unbalance.separation_deg=270",
        "motion.mode=coupled",
        "motion.mode=startup",
        "simulation.seed=7",
        "media.count=3000",
        "media.radius=0.002",
        "simulation.skin=0.4",
        "bowl.tube_radius=0.047",
        "contacts.default.friction=0.3",
        "contacts={default: {restitution: 0.6}, ceramic-steel: {friction: 0.2}}",
        "media.material=steel",
        "materials.steel.youngs_modulus=1.0e9",
        "simulation.time_step=1.0e-5",
        "simulation.max_overlap=0.1",
        "output.energy_map.toroidal_bins=36",
    ):
        assert worker.signature(QUICK, TINY + [same]) == base, same
    # a fourth material keeps the tables' four rows, a fifth makes them eight (compiled in)
    glass = "materials.glass={density: 2500, youngs_modulus: 1.0e8, poisson_ratio: 0.25}"
    brass = "materials.brass={density: 8500, youngs_modulus: 1.0e8, poisson_ratio: 0.34}"
    assert worker.signature(QUICK, TINY + [glass]) == base
    for other in (
        ["simulation.precision=f64"],
        ["simulation.wall_slots=4"],
        ["simulation.neighbor_slots=24"],
        [glass, brass],
    ):
        assert worker.signature(QUICK, TINY + other) != base, other
    assert worker.signature(QUICK, TINY + ["media.count=-1"]) is None  # (the run says why)
    # the parts' counts alone do not change it, their kinds do; the size orders the cases
    parts = worker.shape(QUICK, [])
    more = worker.shape(QUICK, ["parts.0.count=2"])
    cell = 2 * 0.003 + 0.5 * 0.003  # (the broad-phase cell of 3 mm grains and a skin of r/2)
    assert more[0] == parts[0] and (more[1], parts[1]) == ((2000, 4, cell), (2000, 3, cell))
    assert worker.signature(QUICK, ["parts.0.shape=distal_phalanx"]) != parts[0]
    assert worker.signature(QUICK, ["parts.0.material=ceramic"]) == parts[0]
    filled = worker.shape(QUICK, TINY + ["media.count=null", "media.fill_level=0.2"])
    assert filled[0] == base and filled[1][0] > 300


def test_a_case_takes_the_rows_of_the_counts_it_is_given():
    """vibrobowl.dem.setup.rows_as: a sweep's counts of the largest case of a shape as the
    (particles, clumps) a case's model has rows for; none given, or for other part groups,
    the case's own (True)."""
    from types import SimpleNamespace

    from vibrobowl import config
    from vibrobowl.dem.setup import rows_as

    s = config.load(QUICK, [])
    templates = [SimpleNamespace(radii=np.ones(k)) for k in (40, 30, 20)]
    counts = {"media": {"count": 5000, "fill_level": None}, "parts": [2, 1, 3]}
    got = rows_as(json.dumps(counts), s.bowl, s.media, None, templates)
    assert got == (5000 + 80 + 30 + 60, 6)
    counts["media"] = {"count": None, "fill_level": 0.2}
    grains = rows_as(json.dumps(counts), s.bowl, s.media, None, templates)[0] - 170
    assert grains == worker.shape(QUICK, ["media.count=null", "media.fill_level=0.2"])[1][0]
    assert rows_as("", s.bowl, s.media, None, templates) is True
    assert rows_as(json.dumps(counts), s.bowl, s.media, None, templates[:2]) is True
    for junk in ("{", "[]", '{"media": {}, "parts": []}', '{"media": 3, "parts": [1]}'):
        assert rows_as(junk, s.bowl, s.media, None, templates) is True, junk
    # with the run's own estimate: not for 10 times its particles or more, nor for rows the
    # machine has no memory for, as many runs at once as the sweep runs
    counts["media"] = {"count": 5000, "fill_level": None}
    own = SimpleNamespace(grains=900, members=100, rows=1536, particle_bytes=3000, bytes=10**7)
    assert rows_as(json.dumps(counts), s.bowl, s.media, None, templates, own) == (5170, 6)
    small = SimpleNamespace(**{**vars(own), "grains": 400})  # (5 170 > 10 × 500)
    assert rows_as(json.dumps(counts), s.bowl, s.media, None, templates, small) is True
    big = SimpleNamespace(**{**vars(own), "bytes": 10**15})
    assert rows_as(json.dumps(counts), s.bowl, s.media, None, templates, big) is True
    memory = budget.machine_memory()
    assert memory is not None  # (Linux: /proc/meminfo)
    half = (memory - 2**20) // 2 - (budget.rows_for(5170) - 1536) * 3000
    twice = SimpleNamespace(**{**vars(own), "bytes": half})
    assert rows_as(json.dumps(counts), s.bowl, s.media, None, templates, twice, 2) == (5170, 6)
    assert rows_as(json.dumps(counts), s.bowl, s.media, None, templates, twice, 3) is True


def _equal_results(a, b) -> None:
    x, y = _datasets(a), _datasets(b)
    assert sorted(x) == sorted(y) and len(x) > 20
    for name in x:
        assert np.array_equal(x[name], y[name], equal_nan=True), name


@pytest.mark.slow
def test_a_kept_worker_serves_fewer_grains_from_its_model_and_starts_anew_for_more(tmp_path):
    """A case of fewer grains than the one before runs in the model that case left (its
    rows to spare) and compiles nothing; one that model cannot serve starts Taichi anew, as
    a process of its own would; each gives the bits of a worker that ran it first. (Rows:
    500 grains 512, 300 grains 384 — both of serial loops —, 600 grains 768, of parallel
    ones: vibrobowl.budget.rows_for, vibrobowl.dem.model.SERIAL_BELOW.)"""
    cases = {n: TINY + [f"media.count={n}"] for n in (500, 300, 600)}
    one, two = (worker.Worker(set(), threading.Lock()) for _ in range(2))
    out = {}

    def run(w, n, name):
        out[name] = tmp_path / f"{name}.h5"
        got = w.run(str(QUICK), cases[n], str(out[name]), False, {})
        assert got.returncode == 0, got.stderr
        return got

    try:
        assert not run(one, 500, "a").kept
        fewer = run(one, 300, "b")
        assert fewer.kept and fewer.compiled == 0, fewer.compiled
        assert not run(one, 600, "c").kept  # (768 rows: more, and parallel loops)
        assert not run(two, 600, "d").kept
        assert not run(two, 300, "e").kept  # (a model of parallel loops cannot serve it)
    finally:
        one.close()
        two.close()
    _equal_results(out["c"], out["d"])
    _equal_results(out["b"], out["e"])


@pytest.mark.slow
def test_a_kept_worker_serves_larger_grains_in_a_smaller_bowl_and_gives_their_bits(tmp_path):
    """A case of 3.3 mm grains in a bowl of a 47 mm tube after one of 3 mm grains in the
    50 mm tube: other grids and raster, whose fields the model the first case left holds
    (vibrobowl.dem.model._rounded). It runs in that model and compiles nothing, with the bits
    of a worker that ran it first."""
    coarse = TINY + ["media.radius=0.0033", "bowl.tube_radius=0.047"]
    one, two = (worker.Worker(set(), threading.Lock()) for _ in range(2))
    out = {name: tmp_path / f"{name}.h5" for name in "abc"}
    try:
        assert one.run(str(QUICK), TINY, str(out["a"]), False, {}).returncode == 0
        kept = one.run(str(QUICK), coarse, str(out["b"]), False, {})
        assert kept.returncode == 0, kept.stderr
        assert kept.kept and kept.compiled == 0, kept.compiled
        alone = two.run(str(QUICK), coarse, str(out["c"]), False, {})
        assert alone.returncode == 0 and not alone.kept, alone.stderr
    finally:
        one.close()
        two.close()
    _equal_results(out["b"], out["c"])


@pytest.mark.slow
def test_a_kept_worker_compiles_nothing_for_a_same_shaped_case_and_gives_its_bits(tmp_path):
    """The second case, one-way after a coupled one, at another angle and of other contact
    properties, materials and time step (RECALIBRATED), runs in the model the first left,
    compiles nothing and gives the bits of a worker that ran it first."""
    live, guard = set(), threading.Lock()
    kept = worker.Worker(live, guard)
    try:
        coupled = TINY + ["motion.mode=coupled"]
        first = kept.run(str(QUICK), coupled, str(tmp_path / "a.h5"), False, {})
        assert first.returncode == 0, first.stderr
        assert not first.kept
        second = kept.run(str(QUICK), RECALIBRATED, str(tmp_path / "b.h5"), False, {})
        assert second.returncode == 0, second.stderr
        assert second.kept and second.compiled == 0, second.compiled
        assert not live  # (a process is in the set only while a case runs)

        # a case whose process dies (killed mid-run): a clear failure, and the next case
        # starts a new worker
        timer = threading.Timer(1.5, lambda: kept.proc.kill())
        timer.start()
        long = ["simulation.duration=30", "simulation.measure_from=1"]
        t0 = time.monotonic()
        dead = kept.run(str(QUICK), TINY + long, str(tmp_path / "c.h5"), False, {})
        timer.join()
        assert dead.returncode == -9 and time.monotonic() - t0 < 60
        assert "worker process ended (signal 9)" in dead.stderr
        assert kept.proc is None
        assert not (tmp_path / "c.h5").exists()

        # the second case again, now in a worker of its own: the same results, bit for bit
        alone = kept.run(str(QUICK), RECALIBRATED, str(tmp_path / "alone.h5"), False, {})
        assert alone.returncode == 0, alone.stderr
        assert not alone.kept
    finally:
        kept.close()
    a, b = json.loads(second.stdout), json.loads(alone.stdout)
    assert {k: v for k, v in a.items() if k not in TIMINGS} == {
        k: v for k, v in b.items() if k not in TIMINGS
    }
    _equal_results(tmp_path / "b.h5", tmp_path / "alone.h5")


def test_a_failed_case_ends_its_worker_with_the_message_a_run_prints(tmp_path):
    w = worker.Worker(set(), threading.Lock())
    try:
        bad = w.run(str(QUICK), TINY + ["media.count=-1"], str(tmp_path / "x.h5"), False, {})
        assert bad.returncode == 2
        assert "vibrobowl run: " in bad.stderr and "media.count" in bad.stderr
        assert bad.stdout == "" and w.proc is None
    finally:
        w.close()


def test_a_worker_retired_while_its_case_runs_closes_when_the_case_ends(monkeypatch):
    """``close_workers`` at a sweep's end (on a Dask worker, which may run another sweep's
    case meanwhile) retires a worker: closed at once when idle, else after its case."""
    w = worker.Worker(set(), threading.Lock())
    started, release, closed = threading.Event(), threading.Event(), []

    def case(*args):
        started.set()
        release.wait(10)
        return worker.Outcome(0, "{}", "")

    monkeypatch.setattr(w, "_run", case)
    monkeypatch.setattr(w, "close", lambda: closed.append(time.monotonic()))
    thread = threading.Thread(target=w.run, args=("c.yaml", [], "o.h5", False, {}))
    thread.start()
    assert started.wait(10)
    w.retire()
    assert closed == []  # (its case still runs)
    release.set()
    thread.join(10)
    assert len(closed) == 1
    w.retire()  # idle: at once
    assert len(closed) == 2
