"""The processes that keep the cores of Taichi's threads awake (vibrobowl.kernels.awake):
they spin at the lowest priority only while held, sleep otherwise, and die with their
parent."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from vibrobowl.kernels import awake

pytestmark = pytest.mark.skipif(not awake.supported(), reason="Linux only (SCHED_IDLE)")


def _stat(pid: int) -> list[str]:
    """The fields of /proc/PID/stat after the command name (state first), or [] once the
    process is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return []


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid``, s."""
    fields = _stat(pid)
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _state(pid: int) -> str:
    """Process ``pid``'s state letter (R running or runnable, S sleeping, Z zombie…), or ""
    once it is gone."""
    return (_stat(pid) or [""])[0]


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, which a container's init may leave, does not)."""
    return _state(pid) not in ("", "Z")


def _spinning(pids) -> bool:
    """Whether every process of ``pids`` stays runnable over 0.25 s (a spinner in its loop
    never sleeps; whether it gets a core depends on what else the machine runs — the test
    suite's other worker may take both)."""
    time.sleep(0.1)  # (started, out of their 5 ms poll)
    samples = []
    for _ in range(6):
        samples += [_state(p) for p in pids]
        time.sleep(0.05)
    return set(samples) == {"R"}


@pytest.fixture(autouse=True)
def restored():
    """Each test leaves the process's setting as it found it."""
    before = awake.count()
    yield
    awake.configure(before)


@pytest.fixture
def two():
    awake.configure(2)


def test_spinners_spin_at_idle_priority_only_while_held(two):
    with awake.held():
        pids = awake.pids()
        assert len(pids) == 2
        assert _spinning(pids)
        policies = {os.sched_getscheduler(p) for p in pids}
    assert policies == {os.SCHED_IDLE}
    time.sleep(0.2)
    rest = {p: _cpu_seconds(p) for p in pids}
    time.sleep(0.6)
    idle = {p: _cpu_seconds(p) - rest[p] for p in pids}
    assert max(idle.values()) < 0.05, idle  # released: a 5 ms poll, no spinning
    assert awake.pids() == pids  # kept for the next run


def test_nested_holds_release_at_the_outermost(two):
    with awake.held():
        with awake.held():
            pass
        assert _spinning(awake.pids())


def test_off_starts_nothing():
    awake.configure(0)
    with awake.held():
        assert awake.pids() == []


def test_another_count_replaces_the_spinners(two):
    with awake.held():
        old = awake.pids()
    awake.configure(1)
    assert not any(_alive(p) for p in old)
    with awake.held():
        assert len(awake.pids()) == 1


def test_spinners_die_with_a_killed_parent(tmp_path):
    script = textwrap.dedent("""
        import sys, time
        from vibrobowl.kernels import awake
        awake.configure(2)
        with awake.held():
            print(*awake.pids(), flush=True)
            time.sleep(60)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    pids = [int(p) for p in parent.stdout.readline().split()]
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    assert _spinning(pids)  # killed while they spin
    parent.send_signal(signal.SIGKILL)  # no atexit: the spinners must notice by themselves
    parent.wait()
    deadline = time.monotonic() + 20.0  # (at idle priority on a busy machine they wait)
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(p) for p in pids)


def test_a_run_configures_them_from_the_scenario(monkeypatch):
    from vibrobowl.config import from_mapping
    from vibrobowl.dem import setup

    monkeypatch.delenv(awake.CASES_AT_ONCE, raising=False)
    monkeypatch.setattr(awake, "cpu_quota", lambda: None)  # (whatever this machine's cgroup)
    every = len(awake.usable_cpus())
    auto = from_mapping({"simulation": {"threads": 0}}).simulation  # keep_awake: auto
    setup.start(auto)
    assert awake.count() == every
    fewer = from_mapping({"simulation": {"threads": every + 1}}).simulation
    setup.start(fewer)  # (threads and CPUs differ: auto keeps none awake)
    assert awake.count() == 0
    forced = from_mapping({"simulation": {"threads": 1, "keep_awake": True}}).simulation
    setup.start(forced)
    assert awake.count() == 1
    off = from_mapping({"simulation": {"threads": 0, "keep_awake": False}}).simulation
    setup.start(off)
    assert awake.count() == 0


def test_spinners_are_pinned_one_a_cpu():
    cpus = awake.usable_cpus()[:2]
    awake.configure(len(cpus))
    with awake.held():
        pids = awake.pids()
        time.sleep(0.2)  # (each pins itself as it starts)
        assert [os.sched_getaffinity(p) for p in pids] == [{c} for c in cpus]
        time.sleep(0.3)
    assert awake.cpu_seconds() > 0.0  # their time is counted


def _cgroup(tmp_path, own: str, files: dict) -> tuple[str, str]:
    """A fake cgroup tree under ``tmp_path``: ``files`` maps paths to contents; returns
    (root, the /proc/self/cgroup file)."""
    root = tmp_path / "cgroup"
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    (tmp_path / "self").write_text(own)
    return str(root), str(tmp_path / "self")


def test_cgroup_quotas_are_read_v2_and_v1(tmp_path):
    none = _cgroup(
        tmp_path / "a", "0::/job\n", {"cpu.max": "max 100000", "job/cpu.max": "max 100000"}
    )
    assert awake.cpu_quota(*none) is None
    job = {"cpu.max": "max 100000", "job/cpu.max": "150000 100000"}
    assert awake.cpu_quota(*_cgroup(tmp_path / "b", "0::/job\n", job)) == 1.5
    above = {"cpu.max": "100000 100000", "job/cpu.max": "max 100000"}  # (an ancestor's)
    assert awake.cpu_quota(*_cgroup(tmp_path / "c", "0::/job\n", above)) == 1.0
    v1 = {
        "cpu,cpuacct/job/cpu.cfs_quota_us": "200000",
        "cpu,cpuacct/job/cpu.cfs_period_us": "100000",
    }
    assert awake.cpu_quota(*_cgroup(tmp_path / "d", "4:cpu,cpuacct:/job\n", v1)) == 2.0
    unlimited = {"cpu/cpu.cfs_quota_us": "-1", "cpu/cpu.cfs_period_us": "100000"}
    assert awake.cpu_quota(*_cgroup(tmp_path / "e", "1:cpu:/\n", unlimited)) is None


def test_auto_keeps_cores_awake_only_where_they_would_idle(monkeypatch):
    every = len(awake.usable_cpus())
    monkeypatch.delenv(awake.CASES_AT_ONCE, raising=False)
    monkeypatch.setattr(awake, "cpu_quota", lambda: None)
    assert awake.decide("auto", every)[0] == every
    assert awake.decide("auto", every + 1)[0] == 0  # (not the CPUs it may use)
    monkeypatch.setenv(awake.CASES_AT_ONCE, "2")  # (a sweep's cases side by side)
    count, why = awake.decide("auto", every)
    assert count == 0 and "2 sweep cases" in why
    monkeypatch.setenv(awake.CASES_AT_ONCE, "1")
    monkeypatch.setattr(awake, "cpu_quota", lambda: 2.0)
    count, why = awake.decide("auto", every)
    assert count == 0 and "quota" in why
    assert awake.decide(True, every + 5)[0] == every  # forced: at most one a CPU
    assert awake.decide(False, every)[0] == 0
