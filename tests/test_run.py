"""`vibrobowl run`: the JSON contract, the HDF5 file, and the paper's circulation claim."""

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from helpers import QUICK, run_cli
from helpers.xdmf import check_references, part_points, read_xdmf
from vibrobowl import config
from vibrobowl.dynamics import MachineModel, steady_state
from vibrobowl.dynamics.rotation import rotation_matrix
from vibrobowl.simulate import run

KEYS = {
    "circulation_rate_rad_s",
    "circulation_speed_mm_s",
    "poloidal_rate_rad_s",
    "part_circulation_rate_rad_s",
    "media_count",
    "part_count",
    "lost_particles",
    "simulated_time_s",
    "steps",
    "time_step_s",
    "wall_time_s",
    "particle_steps_per_s",
    "wall_energy_J",
    "part_energy_J",
    "wall_energy_cov",
    "part_energy_cov",
    "energy_balance_error",
    "charge_mass_kg",
    "bowl_amplitude_mm",
    "tilt_amplitude_rad",
    "shaft_speed_rad_s",
    "drive_power_W",
    # issue 22's contract: the finishing figures and their error bars
    "circulation_rate_stderr_rad_s",
    "steady",
    "part_shear_power_W_m2",
    "part_shear_cov",
    "part_p5_p95",
    "part_underexposed_fraction",
    "part_shear_power_W_m2_stderr",
    "part_shear_cov_stderr",
    "part_p5_p95_stderr",
    "part_underexposed_fraction_stderr",
    "wall_wetted_area_m2",
    "wall_shear_power_W_m2",
    "wall_shear_cov",
    "output",
}
SMALL = [
    "media.count=300",
    "simulation.settle_time=0.1",
    "simulation.duration=0.2",
    "simulation.measure_from=0.05",
    "simulation.threads=1",
]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """An uninterrupted small run through the CLI: (its JSON summary, the results file)."""
    out = tmp_path_factory.mktemp("small") / "r.h5"
    p = run_cli("run", str(QUICK), *_sets(SMALL), "--out", str(out), "--json")
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout), out


def _sets(sets):
    return [a for s in sets for a in ("--set", s)]


@pytest.mark.slow
def test_run_prints_one_json_object_and_writes_the_file(small_run):
    summary, out = small_run
    tmp_path = out.parent
    assert set(summary) == KEYS
    assert summary["media_count"] == 300 and summary["lost_particles"] == 0
    assert summary["part_count"] == 3  # quick.yaml's three phalanges
    assert math.isfinite(summary["part_circulation_rate_rad_s"])
    assert summary["part_energy_J"] > 0 and summary["part_energy_cov"] > 0
    assert summary["output"] == str(out)
    dt = summary["time_step_s"]
    assert summary["steps"] * dt == pytest.approx(summary["simulated_time_s"])
    assert summary["simulated_time_s"] <= 0.3 + 2 * dt
    with h5py.File(out) as f:
        for name in (
            "metrics/time",
            "metrics/circulation_rate",
            "metrics/poloidal_rate",
            "maps/wall_energy",
            "maps/torus_energy",
            "bowl/vertices",
            "bowl/faces",
        ):
            assert name in f
        assert f["maps/wall_energy"].shape == (len(f["bowl/faces"]), 3)
        # the maps by mechanism, per bowl face and per part face (issue 22's contract)
        mechanisms = ("shear_work", "archard_work", "impact_energy", "impact_count", "dissipated")
        for name in mechanisms:
            assert f[f"maps/wall/{name}"].shape == (len(f["bowl/faces"]),)
        assert f["maps"].attrs["window_s"] == pytest.approx(0.15, abs=2 * dt)
        assert f["maps/wall/dissipated"][()].sum() == pytest.approx(summary["wall_energy_J"])
        for k in f["parts"]:
            g = f[f"parts/{k}"]
            for name in mechanisms:
                assert g[f"maps/{name}"].shape == (len(g["faces"]),)
            # every impact counted on a face is one in the part's spectrum
            assert g["impact_spectrum"][()].sum() == g["maps/impact_count"][()].sum()
            assert len(g["impact_spectrum_edges"]) == len(g["impact_spectrum"]) + 1
            shear, work = g["maps/shear_work"][()], g["maps/archard_work"][()]
            assert np.all(shear >= 0) and np.all(work >= 0)
            assert shear.sum() <= g["maps/dissipated"][()].sum()  # (slip is a share of it)
        assert float(f["metrics/circulation_rate"][()]) == summary["circulation_rate_rad_s"]
        assert yaml.safe_load(f.attrs["config"])["media"]["count"] == 300
        # energy series: cumulative from 0, rates their derivative, one value a sample
        k = len(f["metrics/time"])
        assert f["metrics/dissipated"].shape == (k, 3) and f["metrics/wall_power"].shape == (k,)
        assert np.all(f["metrics/dissipated"][0] == 0) and f["metrics/wall_work"][-1] > 0
        assert np.all(np.diff(f["metrics/dissipated"][()], axis=0) >= -1e-12)
        assert float(f["metrics/laps_per_minute"][()]) == pytest.approx(
            summary["circulation_rate_rad_s"] * 60 / (2 * math.pi)
        )
        assert (
            float(f["metrics/part_circulation_rate"][()]) == summary["part_circulation_rate_rad_s"]
        )
        # the wall energy of the window is what the summary says
        assert f["maps/wall_energy"][()].sum() == pytest.approx(summary["wall_energy_J"])
        # snapshots every output.snapshot_interval (0.05 s) of the 0.2 s, the last one the end
        times = f["snapshots/time"][()]
        assert len(times) == 5 and times[0] == 0.0
        np.testing.assert_allclose(np.diff(times), 0.05, atol=0.011)  # within a sample
        assert f["snapshots/position"].shape == (5, 300, 3)
        np.testing.assert_allclose(
            f["snapshots/position"][-1], f["media/position"][()], atol=1e-6 * 0.2
        )
        # the parts: meshes, per-face energy summing to the summary's, trajectories
        assert sorted(f["parts"], key=int) == ["0", "1", "2"]
        total = 0.0
        for k in range(3):
            g = f[f"parts/{k}"]
            n_faces = len(g["faces"])
            assert g["energy"].shape == (n_faces, 3) and g["energy_density"].shape == (n_faces,)
            assert g["vertices"].shape[1] == 3 and g["faces"][()].max() < len(g["vertices"])
            assert g["trajectory"].shape == (len(g["time"]), 7)
            q = g["trajectory"][:, 3:]
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
            assert g.attrs["deviation_mm"] <= 0.4 + 1e-9  # the default fill meets its target
            total += g["energy"][()].sum()
        assert total == pytest.approx(summary["part_energy_J"], rel=1e-9)
        # the machine (one-way: the steady state's), 16 samples a revolution, its summary
        scenario = config.load(QUICK, SMALL)
        steady = steady_state(MachineModel.from_config(scenario.machine))
        g = f["machine"]
        t = g["time"][()]
        assert g["pose"].shape == g["velocity"].shape == g["wall_force"].shape == (len(t), 6)
        np.testing.assert_allclose(np.diff(t), 2 * math.pi / steady.shaft_speed / 16, rtol=0.05)
        np.testing.assert_allclose(g["pose"][()], steady.coordinates(t)[0], atol=1e-12)
        np.testing.assert_allclose(g["unloaded_pose"][()], g["pose"][()], atol=0)
        window = t >= 0.05  # (SMALL's measure_from)
        # the charge rests on the bowl: its weight, on average (within the bed's bouncing)
        weight = -summary["charge_mass_kg"] * 9.81
        assert g["wall_force"][window, 2].mean() == pytest.approx(weight, rel=0.2)
    mass = 300 * 2500 * 4 / 3 * math.pi * 0.003**3  # (plus the parts: 3 PA12 phalanges)
    assert mass < summary["charge_mass_kg"] < mass + 0.05
    amp = dict(zip("x y z phi theta psi".split(), steady.amplitude))
    for c in "xyz":
        assert summary["bowl_amplitude_mm"][c] == pytest.approx(1e3 * amp[c], rel=1e-9, abs=1e-12)
    for c in ("phi", "theta", "psi"):
        assert summary["tilt_amplitude_rad"][c] == pytest.approx(amp[c], rel=1e-9, abs=1e-12)
    w = steady.shaft_speed
    assert summary["shaft_speed_rad_s"] == pytest.approx(w, rel=1e-12)
    power = MachineModel.from_config(scenario.machine).motor_torque(w) * w
    assert summary["drive_power_W"] == pytest.approx(power, rel=1e-9)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5", "r.xdmf"]  # no temporary
    _check_xdmf(tmp_path / "r.xdmf", out, lambda t: steady.coordinates(t)[0])
    # and its report
    p = run_cli("report", str(out), "--out", str(tmp_path / "rep"), "--json")
    assert p.returncode == 0, p.stderr
    figures = [Path(f) for f in json.loads(p.stdout)["figures"]]
    assert sorted(f.name for f in figures) == [
        "circulation.png",
        "energy_rate.png",
        "media_views.png",
        "part_energy.png",
        "profile_energy.png",
        "run_machine.png",
        "torus_energy.png",
    ]
    for f in figures:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000
    # a report whose figure's name is taken by a folder: refused once all are made, before
    # any is moved in, so that no part of a report is left
    taken = tmp_path / "taken" / "torus_energy.png"
    taken.mkdir(parents=True)
    p = run_cli("report", str(out), "--out", str(taken.parent))
    assert p.returncode == 2 and "is a folder" in p.stderr and "Traceback" not in p.stderr
    assert [f.name for f in taken.parent.iterdir()] == ["torus_energy.png"]


def _check_xdmf(xdmf, h5, bowl_pose):
    """The XDMF as VTK's reader sees it: one time step a snapshot, the 300 grains as one
    cell each where the snapshot has them, the bowl at the steady motion's pose
    (``bowl_pose(t)``: x y z φ θ ψ), each part at its trajectory's sample, each mesh with
    its faces as cells and its energy maps (tests/test_xdmf_reader.py: the same in detail,
    on constructed files)."""
    check_references(xdmf, h5)
    times, states = read_xdmf(xdmf)
    with h5py.File(h5) as f:
        assert len(times) == 5 and times == tuple(f["snapshots/time"][()])
        body = f["bowl/vertices"][()]
        for i, t in enumerate(times):
            grids = states[t]
            assert sorted(grids) == ["bowl", "media", "part_0", "part_1", "part_2"]
            media = grids["media"]
            assert len(media["cell_sizes"]) == 300 and set(media["cell_sizes"]) == {1}
            np.testing.assert_array_equal(media["points"], f["snapshots/position"][i])
            bowl = grids["bowl"]
            assert len(bowl["cell_sizes"]) == len(f["bowl/faces"])
            assert {"wall_energy_density", "wall_energy_normal"} <= set(bowl["cell_data"])
            # (past the machine's last sample, at the run's end, the spline extrapolates:
            # 6 µm here; the bowl moves 1.2 mm in the 1.8 ms from that sample to the end)
            q = bowl_pose(t)
            exact = q[:3] + body @ rotation_matrix(q[3:]).T
            atol = 2e-5 if t > f["machine/time"][-1] else 1e-6
            np.testing.assert_allclose(bowl["points"], exact, rtol=0, atol=atol)
            for k in range(3):
                part = grids[f"part_{k}"]
                assert len(part["cell_sizes"]) == len(f[f"parts/{k}/faces"])
                assert {"energy_density", "energy_normal"} <= set(part["cell_data"])
                np.testing.assert_allclose(part["points"], part_points(f, k, t), atol=1e-7)


def test_report_of_a_file_that_is_not_a_run_result(tmp_path):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1.0
    for target, message in (
        (other, "not a vibrobowl run results file"),
        (tmp_path / "none.h5", "no such results file"),
    ):
        p = run_cli("report", str(target), "--out", str(tmp_path / "rep"))
        assert p.returncode == 2 and message in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "rep").exists()


def _kill_in_the_vibration(args, saved):
    """Start ``vibrobowl ARGS`` (a checkpoint after every chunk) and SIGKILL it once a
    checkpoint in the vibration is on disk."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "vibrobowl", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    stage = None
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
        if saved.is_file():
            try:
                with np.load(saved) as data:
                    meta = json.loads(str(data["meta"]))
            except (OSError, ValueError, KeyError):
                continue  # caught between writes: look again
            if meta["progress"]["stage"] == "vibrate" and meta["progress"]["done"] > 0:
                stage = meta
                proc.kill()
                break
    proc.wait()
    assert stage is not None, "the run ended before a checkpoint in the vibration"


@pytest.mark.slow
def test_kill_and_resume_gives_the_uninterrupted_result(small_run, tmp_path):
    """SIGKILL in the vibration (a checkpoint after every chunk), then --resume: the same
    summary and maps, bit for bit (one thread), and the checkpoint gone at the end."""
    reference, ref_file = small_run
    out = tmp_path / "k.h5"
    saved = out.with_suffix(".checkpoint.npz")
    args = [
        "run",
        str(QUICK),
        *_sets(SMALL + ["output.checkpoint_interval=1e-9"]),
        "--out",
        str(out),
        "--json",
    ]
    _kill_in_the_vibration(args, saved)
    assert not out.exists()  # killed: no result file, half-written or not
    other = run_cli(*args, "--set", "simulation.seed=2", "--resume")
    assert other.returncode == 2 and "different scenario" in other.stderr
    assert saved.exists()
    p = run_cli(*args, "--resume")
    assert p.returncode == 0, p.stderr
    resumed = json.loads(p.stdout)
    for key in set(reference) - {"wall_time_s", "particle_steps_per_s", "output"}:
        assert resumed[key] == reference[key], key
    with h5py.File(ref_file) as a, h5py.File(out) as b:
        for name in (
            "maps/wall_energy",
            "maps/torus_energy",
            "media/position",
            "metrics/time",
            "snapshots/position",
            "parts/0/energy",
            "parts/0/maps/shear_work",
            "parts/1/impact_spectrum",
            "maps/wall/impact_count",
            "metrics/mark_times",
            "parts/2/trajectory",
            "machine/pose",
        ):
            np.testing.assert_array_equal(a[name][()], b[name][()])
    assert not saved.exists()


@pytest.mark.slow
def test_a_coupled_run_killed_and_resumed_gives_the_uninterrupted_result(tmp_path):
    """The same in coupled mode, from rest (the bowl free while the charge settles): the
    machine's state rides in the checkpoint, so the bowl's motion, the charge's force on it
    and the summary come out bit for bit (one thread)."""
    sets = SMALL + [
        "media.count=150",
        "motion.mode=coupled",
        "motion.start=rest",
        "output.checkpoint_interval=1e-9",
    ]
    whole, cut = tmp_path / "whole.h5", tmp_path / "cut.h5"
    p = run_cli("run", str(QUICK), *_sets(sets), "--out", str(whole), "--json")
    assert p.returncode == 0, p.stderr
    reference = json.loads(p.stdout)
    args = ["run", str(QUICK), *_sets(sets), "--out", str(cut), "--json"]
    _kill_in_the_vibration(args, cut.with_suffix(".checkpoint.npz"))
    p = run_cli(*args, "--resume")
    assert p.returncode == 0, p.stderr
    resumed = json.loads(p.stdout)
    for key in set(reference) - {"wall_time_s", "particle_steps_per_s", "output"}:
        assert resumed[key] == reference[key], key
    assert reference["charge_mass_kg"] > 0 and reference["shaft_speed_rad_s"] > 0
    with h5py.File(whole) as a, h5py.File(cut) as b:
        assert a["machine"].attrs["mode"] == "coupled"
        for name in ("machine/pose", "machine/wall_force", "machine/shaft_speed", "media/position"):
            np.testing.assert_array_equal(a[name][()], b[name][()])


@pytest.mark.slow
def test_resume_without_a_checkpoint_is_a_clear_error(tmp_path):
    p = run_cli("run", str(QUICK), "--out", str(tmp_path / "x.h5"), "--resume")
    assert p.returncode == 2
    assert "no checkpoint" in p.stderr and "Traceback" not in p.stderr


def test_run_to_a_directory_is_a_clear_error(tmp_path):
    p = run_cli("run", str(QUICK), "--out", str(tmp_path))
    assert p.returncode == 2
    assert "is a directory" in p.stderr and "Traceback" not in p.stderr


@pytest.fixture(scope="module")
def gamma_runs():
    """400 grains at γ = 90° (with quick.yaml's three parts, at half the default time step:
    the ledger's resolution) and at 270° (media only, default time step)."""
    sets = [
        "media.count=400",
        "simulation.settle_time=0.2",
        "simulation.duration=0.3",
        "simulation.measure_from=0.1",
    ]
    extra = {90: ["simulation.rayleigh_fraction=0.1"], 270: ["parts=[]"]}
    return {
        g: run(config.load(QUICK, [*sets, *extra[g], f"machine.unbalance.separation_deg={g}"]))
        for g in (90, 270)
    }


@pytest.mark.slow
def test_90_and_270_degrees_circulate_in_opposite_directions(gamma_runs):
    """The paper's claim: mirroring the unbalances' separation reverses the media's drift.
    (0.2 s of 0.3 s of vibration measured: −0.48 and +0.78 rad/s when written; the parts at
    90° −0.27 rad/s.)"""
    r90, r270 = (gamma_runs[g].summary["circulation_rate_rad_s"] for g in (90, 270))
    assert r90 < -0.05 and r270 > 0.05  # rad/s: clockwise at 90°, counter-clockwise at 270°
    assert gamma_runs[90].summary["part_circulation_rate_rad_s"] < -0.05  # the parts too
    for g in (90, 270):
        s = gamma_runs[g].summary
        assert s["lost_particles"] == 0
        assert np.isfinite(gamma_runs[g].torus_energy).any()


@pytest.mark.slow
def test_energy_ledger_closes_to_one_percent(gamma_runs):
    """At 0.1 of the Rayleigh time (simulation.rayleigh_fraction) the ledger of the vibration
    — kinetic + potential + elastic + dissipated + escaped − the wall's work — closes to 1 %
    of the wall's work, parts included (0.33 % when written, 400 grains; 600 grains alone:
    2.0 % at the default 0.2, 0.67 % at 0.1 — the integrator's error, second order in dt:
    docs/run.md)."""
    s = gamma_runs[90].summary
    assert s["part_count"] == 3
    assert s["energy_balance_error"] < 0.01
    assert gamma_runs[270].summary["energy_balance_error"] < 0.05


@pytest.mark.slow
def test_until_steady_goes_on_a_block_at_a_time_until_the_limit():
    """simulation.until_steady with a tolerance no two blocks meet: the vibration goes on a
    block (whole sampling chunks, about a quarter of the 0.15 s window) at a time past the
    0.2 s duration while another fits within max_duration (0.3 s), and reports steady:
    false; with a tolerance every two blocks of one sign meet, it stops at the duration,
    steady."""
    base = [*SMALL, "parts=[]"]
    never = run(
        config.load(
            QUICK, [*base, "simulation.until_steady={tolerance: 1.0e-9, max_duration: 0.3}"]
        )
    )
    marks = never.extra["mark_times"]
    block = marks[1] - marks[0]
    assert 0.15 / 5 < block <= 0.15 / 4
    more = math.floor(0.1 / block + 1e-9)  # the blocks that fit past the duration
    assert len(marks) == 4 + 1 + more
    assert marks[-1] == pytest.approx(0.2 + more * block, abs=2 * never.summary["time_step_s"])
    assert never.summary["steady"] is False
    rates = never.extra["block_circulation_rate"]
    assert len(rates) == 4 + more and np.all(np.sign(rates) == np.sign(rates[0]))
    loose = run(config.load(QUICK, [*base, "simulation.until_steady={tolerance: 0.99}"]))
    assert loose.extra["mark_times"][-1] == pytest.approx(0.2, abs=loose.summary["time_step_s"])
    assert loose.summary["steady"] is True
    error = loose.summary["circulation_rate_stderr_rad_s"]
    assert error == pytest.approx(np.std(loose.extra["block_circulation_rate"], ddof=1) / 2)


@pytest.mark.slow
def test_startup_mode_runs_the_run_up_from_rest():
    """motion.mode: startup — the bowl starts at rest and passes its resonances (0.10–0.19 s)
    inside the 0.3 s of vibration: the frames stay within the solved run-up, no grain is
    lost, and the wall works the bed."""
    scenario = config.load(
        QUICK, [*SMALL, "parts=[]", "motion.mode=startup", "simulation.duration=0.3"]
    )
    result = run(scenario)
    s = result.summary
    assert s["lost_particles"] == 0
    assert s["steps"] * s["time_step_s"] == pytest.approx(s["simulated_time_s"])
    assert s["wall_energy_J"] > 0 and math.isfinite(s["circulation_rate_rad_s"])


@pytest.mark.slow
def test_a_signal_in_the_last_chunk_says_the_run_is_whole(tmp_path, monkeypatch, capsys):
    """A SIGTERM that comes while the last chunk of steps runs finds nothing left to stop:
    the run writes its results and exits 0, and says so (the handler had said it would save
    a checkpoint and stop). The signal is requested as the pipeline returns."""
    import signal

    from vibrobowl import checkpoint, cli, simulate

    real = simulate.run

    def late(*args, **kwargs):
        result = real(*args, **kwargs)
        checkpoint.request_stop(signal.SIGTERM)
        return result

    monkeypatch.setattr(simulate, "run", late)
    out = tmp_path / "r.h5"
    code = cli.main(["run", str(QUICK), *_sets([*SMALL, "parts=[]"]), "--out", str(out), "--json"])
    err = capsys.readouterr().err
    assert code == 0 and out.is_file()
    assert not checkpoint.path_for(out).exists()
    assert "SIGTERM came as the run ended: its results are whole" in err
    assert checkpoint.stop_requested() == 0  # (cleared for whatever runs next)


def test_a_measuring_window_shorter_than_its_blocks_is_refused():
    # checked before the first step (simulate._run, right after the fill): each block of the
    # window needs a time step at least
    from types import SimpleNamespace

    from vibrobowl import stages
    from vibrobowl.errors import ConfigError

    sim = SimpleNamespace(duration=0.004, measure_from=0.00399, blocks=4)
    setup = SimpleNamespace(scenario=SimpleNamespace(simulation=sim), dt=1.9e-5)
    with pytest.raises(ConfigError, match="simulation.measure_from"):
        stages.check_window(setup)
    sim.measure_from = 0.004 - 4 * 1.9e-5  # four steps: one a block
    stages.check_window(setup)


def test_the_walls_top_speed_and_the_overlap_it_would_give():
    # stages.wall_speed against the rigid body's exact speeds, on a 0.2 × 0.2 × 0.1 m box:
    # a translation of amplitude A at Ω moves every point at A·Ω; a yaw of amplitude a
    # (about the centre of mass, on the box's axis) moves its corners, 0.1·√2 m out, at
    # a·Ω·0.1·√2 at most (ω = ψ̇ exactly for a rotation about one axis)
    from types import SimpleNamespace

    import trimesh

    from vibrobowl import stages
    from vibrobowl.dynamics import HarmonicMotion
    from vibrobowl.errors import ModelError

    omega, box = 150.0, trimesh.creation.box(extents=(0.2, 0.2, 0.1))
    scenario = config.load(QUICK)

    def setup(amplitude, phase=np.zeros(6)):
        motion = HarmonicMotion(amplitude, phase, omega)
        return SimpleNamespace(motion=motion, mesh=box, scenario=scenario)

    def shaken(phase=np.zeros(6)):
        return setup([2e-3, 0, 0, 0, 0, 0], phase)

    # (sampled 64 times a revolution: a peak read up to 0.12 % low; these phases put the
    # peak between two samples)
    phase = np.full(6, 0.5 * 2 * math.pi / 64)
    assert stages.wall_speed(shaken(phase)) == pytest.approx(2e-3 * omega, rel=1.25e-3)
    assert stages.wall_speed(shaken(phase)) < 2e-3 * omega
    turned = setup([0, 0, 0, 0, 0, 4e-3], phase)
    assert stages.wall_speed(turned) == pytest.approx(
        4e-3 * omega * 0.1 * math.sqrt(2), rel=1.25e-3
    )
    stages.check_wall_speed(shaken())  # 0.3 m/s: a few per cent of a radius
    # Hertz: δ/r = (5π·ρ·v²/(4·E*))^(2/5) reaches simulation.max_overlap = 0.2 at v_max;
    # a wall a little below it passes, a little above is refused before any step
    media = scenario.materials[scenario.media.material]
    wall = scenario.materials[scenario.bowl.material]
    e_star = 1.0 / sum((1 - m.poisson_ratio**2) / m.youngs_modulus for m in (media, wall))
    v_max = math.sqrt(0.2**2.5 * 4 * e_star / (5 * math.pi * media.density))
    stages.check_wall_speed(setup([0.99 * v_max / omega, 0, 0, 0, 0, 0]))
    with pytest.raises(ModelError, match=r"wall moves at up to .* m/s.*about 2[01]% of its"):
        stages.check_wall_speed(setup([1.01 * v_max / omega, 0, 0, 0, 0, 0]))


def test_a_settle_chunk_is_bounded_in_steps():
    # 0.01 s a chunk (526 steps at quick.yaml's 1.9e-5 s), but at most 20 000 steps: at
    # 1e-9 s a chunk would be 10^7 steps, hours before a SIGTERM's checkpoint
    from vibrobowl import stages

    assert stages.settle_chunk(1.9e-5) == 526
    assert stages.settle_chunk(1e-9) == stages.CHUNK_STEPS == 20_000
    assert stages.settle_chunk(1.0) == 1


def test_a_signal_inside_a_chunk_of_vibration_resumes_to_the_same_result(tmp_path, monkeypatch):
    # pieces of 7 steps (stages.CHUNK_STEPS, 20 000 in earnest: a chunk is one sample's
    # 500-2 500 steps at the automatic time step): the same bits as whole chunks; a stop
    # asked for in the vibration's first chunk saves the checkpoint after the first piece,
    # with the chunk's end, and the resumed run samples where the uninterrupted one does
    from vibrobowl import checkpoint, stages
    from vibrobowl.checkpoint import Interrupted
    from vibrobowl.dem.engine import Engine

    scenario = config.load(  # (SMALL's grains without parts: the until_steady test's shape)
        QUICK,
        [
            *SMALL,
            "parts=[]",
            "simulation.settle_time=0.01",
            # (blocks of two samples' steps: the first chunk ends at a sample, not a mark)
            "simulation.duration=0.1",
            "simulation.measure_from=0",
        ],
    )
    whole = run(scenario)
    monkeypatch.setattr(stages, "CHUNK_STEPS", 7)
    pieces = run(scenario)
    saved = tmp_path / "r.checkpoint.npz"
    vibrating = []  # (a SIGTERM in the vibration's first piece: asked for as the piece runs)
    start_drive, engine_run = stages.start_drive, Engine.run

    def started(setup, eng):
        start_drive(setup, eng)
        vibrating.append(True)

    def run_piece(self, n_steps):
        engine_run(self, n_steps)
        if vibrating:
            checkpoint.request_stop(15)

    monkeypatch.setattr(stages, "start_drive", started)
    monkeypatch.setattr(Engine, "run", run_piece)
    try:
        with pytest.raises(Interrupted):
            run(scenario, checkpoint=saved)
    finally:
        checkpoint.clear_stop()
        monkeypatch.setattr(Engine, "run", engine_run)
    with np.load(saved) as data:
        progress = json.loads(str(data["meta"][()]))["progress"]
    every = progress["chunk_end"] - (progress["done"] - 7)  # (one sample's steps)
    assert progress["chunk_end"] > progress["done"] and every > 7
    resumed = run(scenario, checkpoint=saved, resume=True)
    for other in (pieces, resumed):
        np.testing.assert_array_equal(other.positions, whole.positions)
        np.testing.assert_array_equal(other.time, whole.time)
        np.testing.assert_array_equal(other.toroidal, whole.toroidal)
        np.testing.assert_array_equal(other.wall_energy, whole.wall_energy)
