"""Checkpoints that cannot be resumed (issue 24, item 4): damaged, truncated, foreign (any
.npz, a text file, pickled objects) or written for another config — each refused by
``vibrobowl run CONFIG --resume`` (the installed console script) with exit 2 and one line
that says which, no traceback and no pickle advice; pickled objects are never loaded."""

import json
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from helpers import QUICK, VIBROBOWL
from vibrobowl import checkpoint, config
from vibrobowl.errors import UserError

SMALL = [
    "media.count=300",
    "parts=[]",
    "simulation.threads=1",
    "simulation.settle_time=0.05",
    "simulation.duration=0.1",
    "simulation.measure_from=0.05",
]


def _resume(out: Path, *extra):
    args = [a for s in [*SMALL, *extra] for a in ("--set", s)]
    p = subprocess.run(
        [VIBROBOWL, "run", str(QUICK), *args, "--out", str(out), "--resume"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 2, p.stderr
    ours = [line for line in p.stderr.splitlines() if not line.startswith("[Taichi]")]
    assert len(ours) == 1 and ours[0].startswith("vibrobowl run: error: --resume: "), p.stderr
    said = ours[0].replace(str(checkpoint.path_for(out)), "CHECKPOINT")
    for word in ("Traceback", "pickle", "trust", "Error"):  # only our words
        assert word not in said, said
    assert not out.exists()
    return said


class _Fake:
    """A state's arrays as State.to_numpy gives them (no Taichi needed to write a record)."""

    def __init__(self, x=None):
        self.x = np.zeros((3, 3)) if x is None else x

    def to_numpy(self):
        return {"x": self.x, "steps": np.array(0), "time_origin": np.array(0.0)}


def _observers():
    """A run's observers as they start."""
    from vibrobowl.observers import (
        CirculationObserver,
        EnergyObserver,
        MachineObserver,
        SnapshotObserver,
        TrajectoryObserver,
    )

    return (
        CirculationObserver(None, 0.135, 0.0),
        EnergyObserver(),
        SnapshotObserver(0.05, 1e-5),
        TrajectoryObserver(),
        MachineObserver(),
    )


def _record(path: Path, sets=(), progress=None, state=None):
    """A checkpoint file of the config with SMALL (+ ``sets``): the record of a run that has
    not begun (its observers' as they start, or ``progress``), fake state arrays."""
    scenario = config.load(QUICK, [*SMALL, *sets])
    progress = checkpoint.Progress() if progress is None else progress
    checkpoint.save(path, scenario, state or _Fake(), progress, _observers())
    return path


@pytest.fixture
def out(tmp_path):
    return tmp_path / "r.h5"


def test_random_bytes_and_a_text_file(out):
    saved = checkpoint.path_for(out)
    saved.write_bytes(np.random.default_rng(5).bytes(4096))
    assert "is not a vibrobowl checkpoint (not an .npz archive)" in _resume(out)
    saved.write_text("my notes on the last run\n")
    assert "is not a vibrobowl checkpoint (not an .npz archive)" in _resume(out)


def test_an_npz_of_something_else(out):
    saved = checkpoint.path_for(out)
    with open(saved, "wb") as fh:
        np.savez(fh, a=np.arange(5), b=np.eye(3))
    assert "is not a vibrobowl checkpoint (no run record in it)" in _resume(out)
    with open(saved, "wb") as fh:  # a "meta" that is no record of ours
        np.savez(fh, meta=json.dumps({"hello": 1}))
    assert "no run record" in _resume(out)


class _Payload:
    """Unpickling this runs a command: a checkpoint must never be unpickled."""

    def __init__(self, mark):
        self.mark = mark

    def __reduce__(self):
        return (Path.touch, (Path(self.mark),))


def test_pickled_objects_are_not_loaded(out, tmp_path):
    mark = tmp_path / "unpickled"
    saved = checkpoint.path_for(out)
    with open(saved, "wb") as fh:
        np.savez(fh, meta=np.array([_Payload(str(mark))], dtype=object))
    assert "no run record" in _resume(out)
    with open(saved, "wb") as fh:  # a whole file that is a pickle (np.load's other path)
        np.save(fh, np.array([_Payload(str(mark))], dtype=object), allow_pickle=True)
    assert "not a vibrobowl checkpoint" in _resume(out)
    assert not mark.exists()


def test_a_truncated_checkpoint(out, tmp_path):
    whole = _record(tmp_path / "whole.npz")
    data = whole.read_bytes()
    checkpoint.path_for(out).write_bytes(data[: len(data) // 2])
    assert "is truncated" in _resume(out)


def test_a_damaged_record(out, tmp_path):
    """Bytes changed inside the record: the archive's checksum finds it."""
    saved = _record(checkpoint.path_for(out))
    with zipfile.ZipFile(saved) as z:
        info = z.getinfo("meta.npy")
    data = bytearray(saved.read_bytes())
    at = info.header_offset + 30 + len(info.filename) + 200  # inside meta.npy's data
    data[at] ^= 0xFF
    saved.write_bytes(bytes(data))
    assert "is damaged or truncated" in _resume(out)


def test_a_checkpoint_of_another_config(out):
    _record(checkpoint.path_for(out), ["simulation.seed=7"])
    assert "different scenario" in _resume(out)


@pytest.mark.parametrize(
    "edit,named",
    [
        ({"done": "5"}, "done"),
        ({"done": -5}, "done"),
        ({"done": 9, "total": 4}, "done"),
        ({"stage": "measure"}, "stage"),
        ({"settled": float("nan")}, "settled"),
        ({"steady": 1}, "steady"),
        ({"later": 1}, "later"),
    ],
)
def test_a_progress_record_out_of_kind_or_range(tmp_path, edit, named):
    """A record edited or damaged (its JSON still valid): each value checked, where a string
    raised a TypeError and a negative count resumed a run from before its start."""
    progress = checkpoint.Progress(stage="vibrate", settled=0.05, done=4, total=100)
    path = _record(tmp_path / "c.npz", progress=progress)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"][()]))
    meta["progress"].update(edit)
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    with pytest.raises(UserError, match=rf"is damaged \(its progress record: {named}\)"):
        checkpoint.load(path, config.load(QUICK, SMALL), _observers())


def test_a_state_that_is_not_finite(tmp_path):
    x = np.zeros((3, 3))
    x[1, 2] = np.nan
    path = _record(tmp_path / "c.npz", state=_Fake(x))
    with pytest.raises(UserError, match="values of state/x that are not finite"):
        checkpoint.load(path, config.load(QUICK, SMALL), _observers())
    path = _record(tmp_path / "c.npz")  # (and the record as written resumes)
    _, progress = checkpoint.load(path, config.load(QUICK, SMALL), _observers())
    assert progress == checkpoint.Progress()


@pytest.mark.slow
def test_a_record_whose_arrays_do_not_fit_the_run(out):
    """The right record with arrays of nothing like the run's state (found once the run is
    set up, before a step)."""
    _record(checkpoint.path_for(out))
    message = _resume(out)
    assert "is damaged (its state does not fit the run)" in message


def test_the_load_itself_reads_without_pickles(tmp_path, monkeypatch):
    """checkpoint.load asks numpy for allow_pickle=False, whatever numpy's default."""
    seen = {}
    real = np.load

    def spy(*args, **kwargs):
        seen.update(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(checkpoint.np, "load", spy)
    path = _record(tmp_path / "c.npz")
    checkpoint.check(path, config.load(QUICK, SMALL))
    assert seen.get("allow_pickle") is False


@pytest.mark.slow
def test_a_sweep_case_starts_afresh_from_a_damaged_checkpoint(tmp_path):
    """A case whose checkpoint is damaged (a sweep killed while writing it, say) runs
    again from the start instead of failing on every --resume."""
    from vibrobowl import sweep

    spec = tmp_path / "s.yaml"
    sets = {k: config.parse_yaml(v) for k, v in (s.split("=") for s in SMALL)}
    spec.write_text(
        json.dumps(
            {"base": str(QUICK), "set": sets, "axes": {"machine.unbalance.separation_deg": [90]}}
        )
    )
    s = sweep.load(spec)
    (case,) = s.cases
    folder = sweep.case_dir(tmp_path / "out", case)
    folder.mkdir(parents=True)
    saved = checkpoint.path_for(folder / "results.h5")
    saved.write_bytes(b"PK\x03\x04" + np.random.default_rng(1).bytes(2000))
    record = sweep.run_case(str(s.base), str(tmp_path / "out"), case, threads=1)
    assert record["status"] == "done", record["error"]
    assert not saved.exists() and (folder / "summary.json").is_file()
