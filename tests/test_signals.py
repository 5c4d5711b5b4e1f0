"""Signals and one writer per output (issue 24, item 5): SIGTERM or SIGINT during a run
saves a checkpoint, says how to resume and exits 143 or 130; the resumed run gives the
uninterrupted run's result, bit for bit (one thread); a second run given the same output
is refused while the first holds it. Through the installed console script."""

import json
import os
import shlex
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from helpers import QUICK, VIBROBOWL
from vibrobowl import checkpoint, lock

SMALL = [
    "media.count=300",
    "parts=[]",
    "simulation.threads=1",
    "simulation.settle_time=0.05",
    "simulation.duration=0.4",
    "simulation.measure_from=0.1",
]
TIMED = {"wall_time_s", "particle_steps_per_s", "output"}


def _args(out, *extra):
    sets = [a for s in [*SMALL, *extra] for a in ("--set", s)]
    return [VIBROBOWL, "run", str(QUICK), *sets, "--out", str(out), "--json"]


class _Run:
    """A run in the background whose stderr is read as it comes (tqdm writes no newlines)."""

    def __init__(self, args, group=False):
        self.proc = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=group
        )
        self.err = b""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        while chunk := self.proc.stderr.read1(4096):
            self.err += chunk

    def wait_for(self, text: str, timeout=300):
        deadline = time.monotonic() + timeout
        while text.encode() not in self.err:
            assert self.proc.poll() is None, self.err.decode(errors="replace")
            assert time.monotonic() < deadline, f"no {text!r} in time"
            time.sleep(0.05)

    def finish(self, timeout=300):
        out = self.proc.stdout.read()
        self.proc.wait(timeout)
        self._reader.join(10)
        return self.proc.returncode, out.decode(), self.err.decode(errors="replace")


# the vibration of the SIGTERM test: long enough that the signal, sent after a second run
# (a fresh process, whose start does not get shorter with the stepping) has been refused
# the output, still finds the first one vibrating, not in its last chunk of steps, which
# would end the run with exit 0 (benchmarks/HISTORY.md, the eleventh part of issue 23)
LONG = "simulation.duration=1.6"


@pytest.mark.slow
def test_sigterm_saves_and_resume_gives_the_uninterrupted_result(tmp_path):
    reference = subprocess.run(
        _args(tmp_path / "ref.h5", LONG), capture_output=True, text=True, timeout=600
    )
    assert reference.returncode == 0, reference.stderr
    expected = json.loads(reference.stdout)

    out = tmp_path / "r.h5"
    run = _Run(_args(out, LONG))
    run.wait_for("vibrate:")
    second = subprocess.run(_args(out, LONG), capture_output=True, text=True, timeout=120)
    assert second.returncode == 2
    assert "is being written by another run (process" in second.stderr
    assert "Traceback" not in second.stderr
    run.proc.send_signal(signal.SIGTERM)
    code, stdout, stderr = run.finish()
    assert code == 143, stderr
    assert stdout == ""  # (no JSON: the run has no result)
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("vibrobowl run: interrupted by SIGTERM; its checkpoint")
    assert "of the vibration; resume with: vibrobowl run " in last
    assert "Traceback" not in stderr
    saved = checkpoint.path_for(out)
    assert saved.is_file() and not out.exists() and not lock.for_results(out).exists()
    with np.load(saved, allow_pickle=False) as data:
        assert json.loads(str(data["meta"][()]))["progress"]["stage"] == "vibrate"

    # a lock file left by a killed run (its flock gone with it) holds nothing up
    lock.for_results(out).write_text("99999\n")
    command = shlex.split(last.split("resume with: ", 1)[1])
    assert command[0] == "vibrobowl" and command[-1] == "--resume"
    resumed = subprocess.run([VIBROBOWL, *command[1:]], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    got = json.loads(resumed.stdout)
    for key in set(expected) - TIMED:
        assert got[key] == expected[key], key
    assert not saved.exists() and not lock.for_results(out).exists()


@pytest.mark.slow
def test_sigint_in_the_settling_saves_and_exits_130(tmp_path):
    out = tmp_path / "r.h5"
    run = _Run(_args(out, "simulation.settle_time=0.3"))
    run.wait_for("settle:")
    run.proc.send_signal(signal.SIGINT)
    code, stdout, stderr = run.finish()
    assert code == 130, stderr
    assert "interrupted by SIGINT; its checkpoint" in stderr and "of settling" in stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    with np.load(checkpoint.path_for(out), allow_pickle=False) as data:
        assert json.loads(str(data["meta"][()]))["progress"]["stage"] == "settle"


def test_the_lock_refuses_a_second_holder(tmp_path):
    path = tmp_path / "r.h5.lock"
    with lock.holding(path, "r.h5"):
        assert path.read_text().strip().isdigit()
        code = f"from vibrobowl import lock\nwith lock.holding({str(path)!r}, 'r.h5'): pass\n"
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert p.returncode != 0 and "is being written by another run" in p.stderr
    assert not path.exists()
    with lock.holding(path, "r.h5"):  # free again
        pass


def test_a_lock_path_that_cannot_be_opened_is_named(tmp_path):
    """A folder where the lock file goes: the message names the lock file, not the results
    file (which is not a folder)."""
    from vibrobowl.errors import UserError

    path = tmp_path / "r.h5.lock"
    path.mkdir()
    with pytest.raises(UserError, match=r"its lock file '.*r\.h5\.lock' cannot be opened"):
        with lock.holding(path, "r.h5"):
            pass


def _sweep_spec(tmp_path):
    """A sweep file of two SMALL cases (γ = 90° and 270°)."""
    spec = tmp_path / "s.yaml"
    sets = {k: v for k, v in (s.split("=") for s in SMALL)}
    spec.write_text(
        "base: "
        + str(QUICK)
        + "\nset: {"
        + ", ".join(f"{k}: {v}" for k, v in sets.items())
        + "}\naxes: {machine.unbalance.separation_deg: [90, 270]}\n"
    )
    return spec


def _wait_for_the_first_case(run, out):
    """Until the sweep's first case holds its output (it has started)."""
    deadline = time.monotonic() + 300
    first = out / "cases" / "case_0000" / "results.h5.lock"
    while not first.exists():
        assert run.proc.poll() is None and time.monotonic() < deadline, run.err
        time.sleep(0.05)


def _holder(lock_file) -> int:
    """The process id a lock file names, once written."""
    deadline = time.monotonic() + 60
    while not (text := lock_file.read_text().strip()).isdigit():
        assert time.monotonic() < deadline, f"{lock_file} names no process"
        time.sleep(0.02)
    return int(text)


def _resume_completes(spec, out):
    """``vibrobowl sweep SPEC --out OUT --resume`` finishes both cases."""
    done = subprocess.run(
        [VIBROBOWL, "sweep", str(spec), "--out", str(out), "--resume", "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["done"] == 2


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig, group",
    [(signal.SIGTERM, False), (signal.SIGINT, True)],
    ids=["SIGTERM to the sweep", "SIGINT to its process group (Ctrl-C)"],
)
def test_sigterm_to_a_sweep_stops_its_cases_with_their_checkpoints(tmp_path, sig, group):
    """The sweep passes the signal on: the running case saves its checkpoint, no new case
    starts, the sweep exits 128 + the signal saying how to resume, and --resume completes
    every case. A second sweep in the same folder meanwhile is refused. A terminal's Ctrl-C
    signals the sweep's whole process group: the case is signalled once all the same (twice,
    it would stop at once, unsaved)."""
    spec = _sweep_spec(tmp_path)
    out = tmp_path / "out"
    run = _Run([VIBROBOWL, "sweep", str(spec), "--out", str(out)], group=group)
    _wait_for_the_first_case(run, out)
    # (the case's worker is held still while the second sweep starts and is refused: on a
    # loaded machine that took long enough for the case to end before the signal)
    worker = _holder(out / "cases" / "case_0000" / "results.h5.lock")
    os.kill(worker, signal.SIGSTOP)
    try:
        again = subprocess.run(
            [VIBROBOWL, "sweep", str(spec), "--out", str(out), "--resume"],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        os.kill(worker, signal.SIGCONT)
    assert again.returncode == 2 and "is being written by another run" in again.stderr
    time.sleep(1.0)
    if group:
        os.killpg(run.proc.pid, sig)
    else:
        run.proc.send_signal(sig)
    code, _, stderr = run.finish()
    assert code == 128 + sig, stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"vibrobowl sweep: interrupted by {sig.name}; 0 of 2 cases done")
    assert last.endswith(f"resume with: vibrobowl sweep {spec} --out {out} --resume")
    assert "Traceback" not in stderr
    assert checkpoint.path_for(out / "cases" / "case_0000" / "results.h5").is_file()
    assert not (out / "cases" / "case_0001").exists()  # not started
    assert "pending,," in (out / "summary.csv").read_text()
    _resume_completes(spec, out)
    assert not (out / ".lock").exists()


@pytest.mark.slow
def test_sigterm_to_a_dask_sweep_stops_the_cases_in_its_workers(tmp_path):
    """On a Dask cluster the cases run in the workers' processes: the sweep passes the
    signal on to every worker, whose running case saves its checkpoint and stops while no
    new case starts there; the sweep exits 143, and --resume completes every case."""
    pytest.importorskip("dask.distributed")
    spec = _sweep_spec(tmp_path)
    out = tmp_path / "out"
    run = _Run(
        [VIBROBOWL, "sweep", str(spec), "--out", str(out), "--dask", "local", "--workers", "1"]
    )
    saved = checkpoint.path_for(out / "cases" / "case_0000" / "results.h5")
    _wait_for_the_first_case(run, out)
    # the case's process held still until the signal has come down to it through the
    # sweep, the Dask worker and the case worker: a short case on a fast machine with its
    # kernels on disk ended within the seconds that took (seen with a warm Taichi cache)
    case = _holder(out / "cases" / "case_0000" / "results.h5.lock")
    os.kill(case, signal.SIGSTOP)
    try:
        run.proc.send_signal(signal.SIGTERM)
        time.sleep(3.0)
    finally:
        os.kill(case, signal.SIGCONT)
    code, _, stderr = run.finish()
    assert code == 143, stderr
    assert "interrupted by SIGTERM; 0 of 2 cases done" in stderr.strip().splitlines()[-1]
    assert saved.is_file()  # the case in the worker saved its place
    assert not (out / "cases" / "case_0001" / "summary.json").exists()
    _resume_completes(spec, out)
