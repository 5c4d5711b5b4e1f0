"""`vibrobowl run`: the JSON contract, the HDF5 file, and the paper's circulation claim."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from vibrobowl import config
from vibrobowl.simulate import run

QUICK = Path(__file__).resolve().parents[1] / "configs" / "quick.yaml"
KEYS = {"circulation_rate_rad_s", "circulation_speed_mm_s", "poloidal_rate_rad_s",
        "part_circulation_rate_rad_s", "media_count", "part_count", "lost_particles",
        "simulated_time_s", "steps", "time_step_s", "wall_time_s", "particle_steps_per_s",
        "wall_energy_J", "part_energy_J", "wall_energy_cov", "part_energy_cov",
        "energy_balance_error", "output"}
SMALL = ["media.count=300", "simulation.settle_time=0.1", "simulation.duration=0.2",
         "simulation.measure_from=0.05", "simulation.threads=1"]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "vibrobowl", *args], capture_output=True,
                          text=True, timeout=600)


def test_run_prints_one_json_object_and_writes_the_file(tmp_path):
    out = tmp_path / "r.h5"
    sets = [a for s in SMALL for a in ("--set", s)]
    p = _cli("run", str(QUICK), *sets, "--out", str(out), "--json")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert set(summary) == KEYS
    assert summary["media_count"] == 300 and summary["lost_particles"] == 0
    assert summary["output"] == str(out)
    dt = summary["time_step_s"]
    assert summary["steps"] * dt == pytest.approx(summary["simulated_time_s"])
    assert summary["simulated_time_s"] <= 0.3 + 2 * dt
    with h5py.File(out) as f:
        for name in ("metrics/time", "metrics/circulation_rate", "metrics/poloidal_rate",
                     "maps/wall_energy", "maps/torus_energy", "bowl/vertices", "bowl/faces"):
            assert name in f
        assert f["maps/wall_energy"].shape == (len(f["bowl/faces"]), 3)
        assert float(f["metrics/circulation_rate"][()]) == summary["circulation_rate_rad_s"]
        assert yaml.safe_load(f.attrs["config"])["media"]["count"] == 300
        # the wall energy of the window is what the summary says
        assert f["maps/wall_energy"][()].sum() == pytest.approx(summary["wall_energy_J"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5", "r.xdmf"]  # no temporary
    _check_xdmf(tmp_path / "r.xdmf", out)
    # and its report
    p = _cli("report", str(out), "--out", str(tmp_path / "rep"), "--json")
    assert p.returncode == 0, p.stderr
    figures = [Path(f) for f in json.loads(p.stdout)["figures"]]
    assert sorted(f.name for f in figures) == ["circulation.png", "media_views.png",
                                               "torus_energy.png"]
    for f in figures:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000


def _check_xdmf(xdmf, h5):
    """Every HDF reference of the XDMF names a dataset of the results file, of the shape the
    XDMF declares; both grids are there."""
    import xml.etree.ElementTree as ET

    root = ET.parse(xdmf).getroot()
    grids = {g.get("Name") for g in root.iter("Grid")}
    assert grids == {"media", "bowl"}
    items = [d for d in root.iter("DataItem") if d.get("Format") == "HDF"]
    assert len(items) == 6
    with h5py.File(h5) as f:
        for d in items:
            file, dataset = d.text.strip().split(":", 1)
            assert (xdmf.parent / file).resolve() == h5.resolve()
            assert dataset.lstrip("/") in f
            shape = tuple(int(v) for v in d.get("Dimensions").split())
            assert f[dataset].shape == shape


def test_report_of_a_file_that_is_not_a_run_result(tmp_path):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1.0
    for target, message in ((other, "not a vibrobowl run results file"),
                            (tmp_path / "none.h5", "no such results file")):
        p = _cli("report", str(target), "--out", str(tmp_path / "rep"))
        assert p.returncode == 2 and message in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "rep").exists()


def test_run_to_a_directory_is_a_clear_error(tmp_path):
    p = _cli("run", str(QUICK), "--out", str(tmp_path))
    assert p.returncode == 2
    assert "is a directory" in p.stderr and "Traceback" not in p.stderr


@pytest.fixture(scope="module")
def gamma_runs():
    sets = ["media.count=600", "simulation.settle_time=0.2", "simulation.duration=0.3",
            "simulation.measure_from=0.1"]
    return {g: run(config.load(QUICK, [*sets, f"machine.unbalance.separation_deg={g}"]))
            for g in (90, 270)}


def test_90_and_270_degrees_circulate_in_opposite_directions(gamma_runs):
    """The paper's claim: mirroring the unbalances' separation reverses the media's drift.
    (600 grains, 0.2 s of 0.3 s of vibration measured: −0.50 and +0.82 rad/s when written.)"""
    r90, r270 = (gamma_runs[g].summary["circulation_rate_rad_s"] for g in (90, 270))
    assert r90 < -0.05 and r270 > 0.05  # rad/s: clockwise at 90°, counter-clockwise at 270°
    for g in (90, 270):
        s = gamma_runs[g].summary
        assert s["lost_particles"] == 0
        assert s["energy_balance_error"] < 0.05
        assert np.isfinite(gamma_runs[g].torus_energy).any()
