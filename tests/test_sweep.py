"""vibrobowl sweep: cases from a sweep file, kill and resume, Dask, bad sweep files."""

import csv
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from helpers import QUICK, run_cli
from vibrobowl import budget, sweep, worker
from vibrobowl.errors import ConfigError, UserError
from vibrobowl.kernels import awake

# a tiny case: 300 grains (the kernels test_run's media-only runs compile), no parts, 0.05 s
# of vibration (seconds a case)
TINY = {
    "media.count": 300,
    "parts": [],
    "simulation.settle_time": 0.02,
    "simulation.duration": 0.05,
    "simulation.measure_from": 0.01,
    "simulation.threads": 1,
}


def _write(tmp_path, **spec):
    data = {"base": str(QUICK), "set": TINY, **spec}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _table(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_cases_of_product_zip_and_repeats(tmp_path):
    s = sweep.load(
        _write(
            tmp_path,
            axes={"machine.unbalance.separation_deg": [90, 270], "media.radius": [0.002, 0.003]},
            repeats=2,
        )
    )
    assert len(s.cases) == 8
    assert {c.seed for c in s.cases} == {1, 2}
    assert s.cases[1].overrides[-1] == "simulation.seed=2"
    z = sweep.load(
        _write(
            tmp_path,
            axes={"machine.unbalance.separation_deg": [90, 270], "media.radius": [0.002, 0.003]},
            combine="zip",
        )
    )
    assert [c.values for c in z.cases] == [
        {"machine.unbalance.separation_deg": 90, "media.radius": 0.002},
        {"machine.unbalance.separation_deg": 270, "media.radius": 0.003},
    ]


@pytest.mark.slow
def test_kill_after_the_first_case_and_resume(tmp_path):
    """SIGKILL the sweep once its first case is complete: --resume runs the other two, leaves
    the finished one alone, and every case ends complete."""
    spec = _write(tmp_path, axes={"machine.unbalance.separation_deg": [90, 180, 270]})
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vibrobowl",
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 300
    done = []
    while proc.poll() is None and time.monotonic() < deadline:
        done = sorted(out.glob("cases/*/summary.json"))
        if done:
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.05)
    proc.wait()
    assert len(done) == 1, "the sweep ended before it could be killed after one case"
    first = done[0]
    stamp = (first.stat().st_mtime_ns, (first.parent / "results.h5").stat().st_mtime_ns)
    time.sleep(0.5)  # the killed case's process dies with the sweep: nothing writes now
    assert sorted(out.glob("cases/*/summary.json")) == done
    again = run_cli("sweep", str(spec), "--out", str(out), "--json")
    assert again.returncode == 2 and "--resume" in again.stderr  # not silently redone
    p = run_cli("sweep", str(spec), "--out", str(out), "--resume", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["done"] == 3
    log = p.stderr
    assert first.parent.name not in log  # the finished case was not run again
    assert (first.stat().st_mtime_ns, (first.parent / "results.h5").stat().st_mtime_ns) == stamp
    rows = _table(out / "summary.csv")
    assert [r["status"] for r in rows] == ["done"] * 3
    rates = [float(r["circulation_rate_rad_s"]) for r in rows]
    assert rates[0] < 0 < rates[2]  # 90° clockwise, 270° counter-clockwise
    for case in out.glob("cases/*"):
        summary = json.loads((case / "summary.json").read_text())
        assert set(sweep.SUMMARY_KEYS) <= set(summary)
        assert "machine.unbalance.separation_deg" in summary["values"]
    changed = _write(tmp_path, axes={"machine.unbalance.separation_deg": [90, 180]})
    p = run_cli("sweep", str(changed), "--out", str(out), "--resume")
    assert p.returncode == 2 and "different sweep" in p.stderr


@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_pool_values(tmp_path):
    pytest.importorskip("dask.distributed")
    spec = _write(tmp_path, axes={"machine.unbalance.separation_deg": [90, 270]})
    local, dask = tmp_path / "local", tmp_path / "dask"
    p = run_cli("sweep", str(spec), "--out", str(local), "--workers", "2")
    assert p.returncode == 0, p.stderr
    p = run_cli("sweep", str(spec), "--out", str(dask), "--dask", "local", "--workers", "2")
    assert p.returncode == 0, p.stderr
    a, b = _table(local / "summary.csv"), _table(dask / "summary.csv")
    assert len(a) == len(b) == 2
    for ra, rb in zip(a, b):
        for key in set(ra) - {"wall_time_s", "particle_steps_per_s", "output"}:
            assert ra[key] == rb[key], key
    rep = run_cli("report", str(dask), "--out", str(tmp_path / "rep"), "--json")
    assert rep.returncode == 0, rep.stderr
    figures = sorted(Path(f).name for f in json.loads(rep.stdout)["figures"])
    assert figures == [
        "sweep_circulation.png",
        "sweep_machine.png",
        "sweep_throughput.png",
        "sweep_uniformity.png",
    ]


@pytest.mark.slow
def test_a_failing_case_is_recorded_and_the_sweep_goes_on(tmp_path):
    # a grain radius the channel accepts but a fill the channel cannot hold fails that case
    spec = _write(tmp_path, axes={"media.count": [300, 400000]})
    out = tmp_path / "out"
    p = run_cli("sweep", str(spec), "--out", str(out), "--json")
    assert p.returncode == 1
    rows = _table(out / "summary.csv")
    assert [r["status"] for r in rows] == ["done", "failed"]
    assert "media" in rows[1]["error"] and rows[1]["circulation_rate_rad_s"] == ""
    assert not (out / "cases" / rows[1]["case"] / "summary.json").exists()


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"axes": {"machine.unbalance.sepration_deg": [90]}}, "sepration_deg"),
        (
            {"axes": {"machine.unbalance.separation_deg": []}},
            "axes.machine.unbalance.separation_deg is empty",
        ),
        (
            {
                "axes": {"machine.unbalance.separation_deg": [90, 270], "media.radius": [0.002]},
                "combine": "zip",
            },
            "equal length",
        ),
        ({"axes": {}}, "axes is empty"),
        ({"axes": {"media.count": [100]}, "repeat": 2}, "repeat: unknown key"),
        ({"axes": {"media.count": [100]}, "repeats": 0}, "repeats"),
        ({"axes": {"media.count": [-5]}}, "media.count"),
        (  # one value twice (90 and 90.0 are one angle): the same run counted twice
            {"axes": {"machine.unbalance.separation_deg": [90, 270, 90.0]}},
            "cases case_0000 and case_0002 are one run",
        ),
        (  # seeds 1 and 2, each repeated with the next seed: seed 2 run twice
            {"axes": {"simulation.seed": [1, 2]}, "repeats": 2},
            "cases case_0000_r1 and case_0001_r0 are one run",
        ),
    ],
)
def test_bad_sweep_files_are_clear_errors(tmp_path, spec, message):
    path = _write(tmp_path, **spec)
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        sweep.load(path)
    p = run_cli("sweep", str(path), "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()


def test_a_sweep_that_fails_before_its_cases_leaves_nothing(tmp_path, monkeypatch):
    """A Dask scheduler that cannot be reached is a clear error that leaves no sweep.yaml
    or folder behind (a later run without --resume would refuse the folder as holding a
    sweep); a folder that was there before stays as it was. (Dask's Client is made to fail
    at once: a real unreachable address takes its 30 s connect timeout.)"""
    distributed = pytest.importorskip("dask.distributed")

    def unreachable(address, timeout):
        raise OSError(f"Timed out trying to connect to {address} after {timeout} s")

    monkeypatch.setattr(distributed, "Client", unreachable)
    s = sweep.load(_write(tmp_path, axes={"machine.unbalance.separation_deg": [90]}))
    out = tmp_path / "new" / "o"
    with pytest.raises(UserError, match="cannot reach the scheduler"):
        sweep.run(s, out, dask="tcp://127.0.0.1:1")
    assert not out.exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("kept")
    with pytest.raises(UserError, match="cannot reach the scheduler"):
        sweep.run(s, mine, dask="tcp://127.0.0.1:1")
    assert sorted(x.name for x in mine.iterdir()) == ["notes.txt"]


def test_an_address_that_is_no_address_is_a_clear_error(tmp_path):
    pytest.importorskip("dask.distributed")
    s = sweep.load(_write(tmp_path, axes={"machine.unbalance.separation_deg": [90]}))
    with pytest.raises(UserError, match="not a scheduler's address"):
        sweep.run(s, tmp_path / "o", dask="not a url")
    assert not (tmp_path / "o").exists()


def test_a_damaged_case_summary_runs_again_on_resume(tmp_path, monkeypatch):
    """A case whose summary.json cannot be read is not done: --resume runs it again (and the
    table is written), where it raised json's JSONDecodeError; a damaged sweep.yaml is named
    as damaged."""
    ran = []

    def run(self, config, items, out, resume, env):  # a case that ran and printed its summary
        ran.append(Path(out).parent.name)
        return worker.Outcome(0, '{"circulation_rate_rad_s": -0.4}', "")

    monkeypatch.setattr(worker.Worker, "run", run)
    s = sweep.load(_write(tmp_path, axes={"machine.unbalance.separation_deg": [90, 270]}))
    out = tmp_path / "out"
    sweep.run(s, out)
    assert ran == ["case_0000", "case_0001"]
    (out / "cases" / "case_0001" / "summary.json").write_text('{"circulation_rate')
    rows = sweep.run(s, out, resume=True)
    assert ran[2:] == ["case_0001"]
    assert [r["status"] for r in rows] == ["done", "done"]
    assert rows[1]["circulation_rate_rad_s"] == -0.4
    # a damaged sweep.yaml is said to be one, not "written by a different sweep"
    (out / "sweep.yaml").write_text("base: [unclosed\n")
    with pytest.raises(UserError, match="sweep.yaml' is damaged"):
        sweep.run(s, out, resume=True)


def test_missing_base_is_a_clear_error(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": "nope.yaml", "axes": {"media.count": [1]}}))
    with pytest.raises(ConfigError, match="nope.yaml"):
        sweep.load(path)


def test_cases_are_told_how_many_run_at_once(tmp_path, monkeypatch):
    """``keep_awake: auto`` keeps no cores awake in a case that runs beside others: the
    sweep passes the count to each case (vibrobowl.kernels.awake.decide)."""
    seen = []

    def run(self, config, items, out, resume, env):  # a case that ran and printed its summary
        seen.append(env.get(awake.CASES_AT_ONCE))
        return worker.Outcome(0, "{}", "")

    monkeypatch.setattr(worker.Worker, "run", run)
    s = sweep.load(_write(tmp_path, axes={"machine.unbalance.separation_deg": [90, 270]}))
    sweep.run(s, tmp_path / "out", workers=2)
    assert seen == ["2", "2"]
    sweep.run(s, tmp_path / "one", workers=1)
    assert seen[2:] == ["1", "1"]


def test_cases_of_a_shape_run_largest_first_with_its_rows(tmp_path, monkeypatch):
    """A kept case worker serves a case of fewer grains from the model the case before left
    (vibrobowl.worker): so the cases of a shape (here the neighbour slots) run from the largest
    down, one shape after the other in the sweep's order, and each builds its model with
    the rows of its shape's largest (vibrobowl.dem.setup.rows_as)."""
    seen = []

    def run(self, config, items, out, resume, env):
        values = dict(i.split("=", 1) for i in items)
        rows_as = json.loads(env[budget.ROWS_AS_ENV])
        seen.append((int(values["simulation.neighbor_slots"]), int(values["media.count"]), rows_as))
        return worker.Outcome(0, "{}", "")

    monkeypatch.setattr(worker.Worker, "run", run)
    axes = {"simulation.neighbor_slots": [16, 24], "media.count": [300, 500, 400]}
    sweep.run(sweep.load(_write(tmp_path, axes=axes)), tmp_path / "out", workers=1)
    largest = {"media": {"count": 500, "fill_level": None}, "parts": []}
    assert seen == [(k, n, largest) for k in (16, 24) for n in (500, 400, 300)]


def test_cases_of_one_count_run_the_smallest_grid_cells_first(tmp_path, monkeypatch):
    """The grains' radius and the skin are no shape of their own (a kept model with longer
    grids serves larger cells: vibrobowl.worker.SIZES): of a shape's cases of one count,
    those of the smallest broad-phase cell, 2·r + skin·r — the longest grids — run first,
    so that the model they leave serves the rest: a thin skin before a wide one of the same
    grains, and larger grains of a thin skin before smaller ones of a wide skin whose cell
    is the larger."""
    seen = []

    def run(self, config, items, out, resume, env):
        values = dict(i.split("=", 1) for i in items)
        seen.append((float(values["media.radius"]), float(values["simulation.skin"])))
        return worker.Outcome(0, "{}", "")

    monkeypatch.setattr(worker.Worker, "run", run)
    axes = {
        "media.radius": [0.003, 0.0025, 0.0035],
        "simulation.skin": [0.7, 0.3],
        "media.count": [300],
    }
    sweep.run(sweep.load(_write(tmp_path, axes=axes)), tmp_path / "out", workers=1)
    # (cells 5.75, 6.75, 6.9, 8.05, 8.1 and 9.45 mm)
    assert seen == [
        (0.0025, 0.3),
        (0.0025, 0.7),
        (0.003, 0.3),
        (0.0035, 0.3),
        (0.003, 0.7),
        (0.0035, 0.7),
    ]


def test_a_resumed_sweep_sizes_its_cases_as_the_whole_sweep_did(tmp_path, monkeypatch):
    """The rows a case's model takes are those of its shape's largest case in the whole
    sweep, a case done before a --resume included: the resumed cases build the model shape
    the first run built, which Taichi's cache on disk holds, not a smaller one to compile."""
    seen = []

    def run(self, config, items, out, resume, env):
        values = dict(i.split("=", 1) for i in items)
        seen.append((int(values["media.count"]), json.loads(env[budget.ROWS_AS_ENV])))
        return worker.Outcome(0, "{}", "")

    monkeypatch.setattr(worker.Worker, "run", run)
    spec = sweep.load(_write(tmp_path, axes={"media.count": [300, 500, 400]}))
    out = tmp_path / "out"
    sweep.run(spec, out, workers=1)
    largest = {"media": {"count": 500, "fill_level": None}, "parts": []}
    assert seen == [(n, largest) for n in (500, 400, 300)]
    for case in spec.cases:  # (as if stopped after the largest: the others not done)
        if "media.count=500" not in case.overrides:
            (sweep.case_dir(out, case) / "summary.json").unlink()
    seen.clear()
    sweep.run(spec, out, workers=1, resume=True)
    assert seen == [(n, largest) for n in (400, 300)]


class _Recorder:
    """A case worker that runs nothing (each case "prints" an empty summary) and notes which
    thread ran and closed it, and each case's neighbour slots."""

    seen: list = []

    def __init__(self, live, guard, preexec=None):
        self.started = None

    def run(self, config, items, out, resume, env):
        self.started = self.started or threading.get_ident()
        slots = next(i for i in items if i.startswith("simulation.neighbor_slots="))
        _Recorder.seen.append(("run", threading.get_ident(), slots))
        time.sleep(0.5)  # (both threads have taken their first case long before)
        return worker.Outcome(0, "{}", "")

    def retire(self):
        self.close()

    def close(self):
        _Recorder.seen.append(("close", threading.get_ident(), self.started))


def test_local_workers_keep_to_a_shape_and_end_in_the_thread_that_started_them(
    tmp_path, monkeypatch
):
    """Two workers, two shapes (neighbour slots) of two cases each: each worker runs the two
    cases of one shape (its kernels kept between them), and is closed by the thread that
    started it, while that thread lives — a worker dies with it (PR_SET_PDEATHSIG), before
    Taichi has written what it compiled to its cache."""
    _Recorder.seen = []
    monkeypatch.setattr(worker, "Worker", _Recorder)
    axes = {"machine.unbalance.separation_deg": [90, 270], "simulation.neighbor_slots": [16, 24]}
    s = sweep.load(_write(tmp_path, axes=axes))
    sweep.run(s, tmp_path / "out", workers=2)
    runs = [(t, r) for what, t, r in _Recorder.seen if what == "run"]
    assert len(runs) == 4
    by_thread: dict = {}
    for t, r in runs:
        by_thread.setdefault(t, []).append(r)
    assert sorted(len(set(rs)) for rs in by_thread.values()) == [1, 1]
    assert len({rs[0] for rs in by_thread.values()}) == 2
    closes = [(t, started) for what, t, started in _Recorder.seen if what == "close"]
    assert sorted(closes) == sorted((t, t) for t in by_thread)
