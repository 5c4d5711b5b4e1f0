"""The command-line contract: JSON keys, files written, clean errors."""

import csv
import json

import h5py
import numpy as np
import pytest

from vibrobowl import cli
from vibrobowl.report import dynamics as dynamics_figures

COORDS = ["x", "y", "z", "phi", "theta", "psi"]


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_motion_json_contract(capsys, paper_path):
    code, out, err = run(capsys, "motion", paper_path, "--gamma", 0, 90, 180, "--json")
    assert code == 0
    data = json.loads(out)  # exactly one JSON object, nothing else on stdout
    assert isinstance(data, dict) and out.count("\n") == 1
    assert data["gamma_deg"] == [0.0, 90.0, 180.0]
    for key in ("amplitude_mm", "cm_amplitude_mm", "tilt_amplitude_rad"):
        assert np.shape(data[key]) == (3, 3)
    assert len(data["shaft_speed_rad_s"]) == 3
    assert all(140 < w < 150 for w in data["shaft_speed_rad_s"])
    assert list(data["natural_frequencies_hz"]) == COORDS
    # γ = 90°: the paper's A_z1 = 3.41 mm at the mean radius
    assert data["amplitude_mm"][1][2] == pytest.approx(3.41, rel=0.05)


def test_motion_default_gamma_is_the_configs(capsys, paper_path):
    code, out, _ = run(
        capsys, "motion", paper_path, "--json", "--set", "machine.unbalance.separation_deg=120"
    )
    assert code == 0 and json.loads(out)["gamma_deg"] == [120.0]


def test_motion_table(capsys, paper_path):
    code, out, _ = run(capsys, "motion", paper_path, "--gamma", 90)
    assert code == 0
    assert "Natural frequencies" in out and "149." in out


def test_design_json_contract(capsys, paper_path):
    code, out, _ = run(capsys, "design", paper_path, "--json")
    assert code == 0
    data = json.loads(out)
    assert set(data["unbalance"]) >= {
        "force_per_unbalance_N",
        "separation_deg",
        "static_moment_kg_m",
    }
    assert isinstance(data["required_power_W"], float) and data["efficiency"] == 0.6
    for key in (
        "spring_stiffness",
        "spring_stiffness_printed",
        "damping",
        "natural_frequencies_hz",
    ):
        assert list(data[key]) == COORDS
    assert data["spring_stiffness"]["z"] == pytest.approx(29296, rel=0.005)


def test_set_works_on_design(capsys, paper_path):
    code, out, _ = run(capsys, "design", paper_path, "--json", "--set", "design.efficiency=0.5")
    assert code == 0 and json.loads(out)["efficiency"] == 0.5


def test_motion_writes_hdf5_plots_and_table3(capsys, paper_path, tmp_path):
    h5 = tmp_path / "out" / "motion.h5"
    plots = tmp_path / "figs"
    code, out, _ = run(
        capsys,
        "motion",
        paper_path,
        "--gamma",
        90,
        270,
        "--out",
        h5,
        "--plots",
        plots,
        "--set",
        "motion.startup_time=1.0",
    )
    assert code == 0
    with h5py.File(h5) as f:
        assert "machine:" in f.attrs["config"]
        np.testing.assert_array_equal(f["gamma_deg"][:], [90.0, 270.0])
        assert f["steady/amplitude"].shape == (2, 6)
        assert f["steady/point_amplitude"][0, 2] == pytest.approx(3.41e-3, rel=0.05)
        g = f["startup/gamma_90"]
        assert g["time"][-1] == pytest.approx(1.0)
        assert g["q"].shape == (len(g["time"]), 6)
        assert g["shaft_speed"][0] == 0.0 and g["shaft_speed"][-1] > 140
    names = {p.name for p in plots.iterdir()}
    assert names == {
        "fig4_displacement.png",
        "fig5_drive.png",
        "fig6_trajectories.png",
        "frequency_response.png",
        "table3.csv",
        "table3.md",
    }
    assert set(dynamics_figures.FIGURES) == names  # (what --out is checked against)
    for p in plots.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (plots / "table3.md").read_text()
    assert "| 90 | 1.09" in table and "3.410 |" in table
    assert not list(tmp_path.rglob("*.tmp"))  # nothing half-written left behind


@pytest.mark.parametrize("gamma", ["360", "-1", "nan"])
def test_bad_gamma_flag(capsys, paper_path, gamma):
    code, out, err = run(capsys, "motion", paper_path, "--gamma", gamma, "--json")
    assert code == 2 and out == ""
    assert "--gamma" in err and "[0, 360)" in err


def test_out_that_is_a_directory(capsys, paper_path, tmp_path):
    code, out, err = run(capsys, "motion", paper_path, "--out", tmp_path)
    assert code == 2 and "is a directory" in err


def test_weak_motor_exits_2(capsys, paper_path):
    code, out, err = run(
        capsys, "motion", paper_path, "--json", "--set", "machine.drive.rated_power=0.5"
    )
    assert code == 2 and out == "" and "raise machine.drive.rated_power" in err


def test_unknown_command_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["fly"])
    assert exc.value.code == 2


def test_output_files_get_the_usual_permissions(capsys, paper_path, tmp_path):
    import os

    h5 = tmp_path / "m.h5"
    assert (
        run(capsys, "motion", paper_path, "--out", h5, "--set", "motion.startup_time=0.2")[0] == 0
    )
    mask = os.umask(0)
    os.umask(mask)
    assert h5.stat().st_mode & 0o777 == 0o666 & ~mask


@pytest.mark.parametrize(
    "setting",
    [
        "machine.mass=1e160",
        "machine.drive.synchronous_speed=1e-300",
        "machine.unbalance.mass=1e300",
    ],
)
def test_design_out_of_range_values_exit_2(capsys, paper_path, setting):
    # an overflow, a zero divisor, and results that are not finite (which JSON cannot hold):
    # a clear error, no traceback, nothing on stdout
    code, out, err = run(capsys, "design", paper_path, "--set", setting, "--json")
    assert code == 2 and out == ""
    assert "design calculation" in err and "Traceback" not in err


@pytest.mark.parametrize("name", ["r.xdmf", "config"])
def test_run_out_that_would_overwrite_its_own_files(capsys, paper_path, tmp_path, name):
    # FILE.xdmf is the XDMF's own name, and the config is an input: both refused before the
    # run, and nothing written
    config = tmp_path / "run.yaml"
    config.write_text(paper_path.read_text())
    out = config if name == "config" else tmp_path / name
    code, _, err = run(capsys, "run", config, "--out", out)
    assert code == 2 and "--out" in err and "Traceback" not in err
    assert config.read_text() == paper_path.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.yaml"]


def test_run_out_whose_xdmf_is_a_directory(capsys, paper_path, tmp_path):
    (tmp_path / "r.xdmf").mkdir()
    code, _, err = run(capsys, "run", paper_path, "--out", tmp_path / "r.h5")
    assert code == 2 and "r.xdmf" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.xdmf"]


def test_sweep_out_that_cannot_be_made(capsys, tmp_path, paper_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"base: {paper_path}\naxes:\n  machine.unbalance.separation_deg: [0, 90]\n")
    (tmp_path / "afile").write_text("")
    code, _, err = run(capsys, "sweep", sweep, "--out", tmp_path / "afile" / "sub")
    assert code == 2 and "cannot make the folder" in err and "Traceback" not in err


@pytest.mark.parametrize("damage", ["summary", "config", "data"])
def test_report_of_a_damaged_results_file(capsys, tmp_path, damage):
    # a file with the datasets a report looks for, damaged one way: a clear error naming it,
    # and no report folder (not half a report)
    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as f:
        f["metrics/time"] = np.arange(3.0)
        f["maps/torus_energy"] = np.zeros((2, 2))
        f["media/position"] = np.zeros((2, 3))
        f.attrs["summary"] = "{not json" if damage == "summary" else "{}"
        if damage != "config":
            f.attrs["config"] = "machine: {mass: 1}\n"
    if damage == "data":  # (random bytes over the datasets' storage)
        raw = bytearray(path.read_bytes())
        raw[len(raw) // 2 :] = bytes(len(raw) - len(raw) // 2)
        path.write_bytes(bytes(raw))
    out = tmp_path / "figures"
    code, _, err = run(capsys, "report", path, "--out", out)
    assert code == 2 and "r.h5" in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("bad", ["abc", "nan", "inf"])
def test_report_of_a_sweep_whose_table_is_damaged(capsys, tmp_path, bad):
    # summary.csv holds numbers or nothing in its metric columns (the summaries are JSON,
    # which has no NaN): anything else is a damaged table, named with its line and column,
    # not a figure drawn from it
    from vibrobowl.summary import RunSummary

    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "sweep.yaml").write_text("axes:\n  machine.unbalance.separation_deg: [0, 90]\n")
    header = ["case", "machine.unbalance.separation_deg", "repeat", "seed", "status", "error"]
    header += list(RunSummary.flat({}))
    rows = []
    for k, gamma in enumerate((0, 90)):
        row = dict.fromkeys(header, "")
        row.update(case=f"c{k}", repeat=0, seed=1, status="done", steady="True")
        row.update({"machine.unbalance.separation_deg": gamma, "circulation_rate_rad_s": 0.1})
        rows.append(row)
    rows[1]["circulation_rate_rad_s"] = bad
    with open(folder / "summary.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=header)
        writer.writeheader()
        writer.writerows(rows)
    out = tmp_path / "figures"
    code, _, err = run(capsys, "report", folder, "--out", out)
    assert code == 2 and "Traceback" not in err
    assert f"damaged: line 3: circulation_rate_rad_s = '{bad}' is not a finite number" in err, err
    assert not out.exists()


@pytest.mark.parametrize("bad", ["too long", "under a file"])
@pytest.mark.parametrize("command", ["motion", "run", "parts", "report", "sweep"])
def test_an_output_path_the_system_refuses(capsys, tmp_path, paper_path, command, bad):
    # a name of 300 characters (the system's limit is 255 a name): the system's words and
    # the path cut short; a path through a file: that file named (the system's mkdir says
    # "File exists"); exit 2 whichever check first touches the path
    first = {"report": tmp_path / "none.h5", "sweep": tmp_path / "s.yaml"}.get(command, paper_path)
    if command == "report":
        with h5py.File(first, "w") as f:
            f.attrs["summary"] = "{}"
    if command == "sweep":
        first.write_text(f"base: {paper_path}\naxes:\n  machine.unbalance.separation_deg: [0]\n")
    suffix = ".h5" if command in ("motion", "run") else ""
    (tmp_path / "afile").write_text("")
    out = tmp_path / ("x" * 300) if bad == "too long" else tmp_path / "afile" / "sub"
    code, stdout, err = run(capsys, command, first, "--out", f"{out}{suffix}")
    assert code == 2 and stdout == "" and "Traceback" not in err
    if bad == "too long":
        assert "File name too long" in err and "characters)" in err, err
    else:
        assert f"'{tmp_path / 'afile'}' is a file, not a folder" in err, err


@pytest.mark.parametrize(
    "case", ["same angle", "config", "a figure", "the plots folder", "a figure's name taken"]
)
def test_motion_outputs_that_would_collide(capsys, tmp_path, paper_path, case):
    # each refused with exit 2 and nothing written: two angles of one group name (the first
    # would be lost, or h5py fail), --out naming the config, one of the figures or the
    # --plots folder, and a figure's name taken by a folder (the other figures not left)
    config = tmp_path / "c.yaml"
    config.write_text(paper_path.read_text())
    plots, out, gammas = tmp_path / "plots", tmp_path / "m.h5", ["90"]
    if case == "same angle":
        gammas = ["90", "90.0000001"]
    elif case == "config":
        out = config
    elif case == "a figure":
        out = plots / "table3.csv"
    elif case == "the plots folder":
        out = plots = tmp_path / "both"
    else:
        (plots / "table3.md").mkdir(parents=True)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    code, _, err = run(capsys, "motion", config, "--gamma", *gammas, "--out", out, "--plots", plots)
    assert code == 2 and "Traceback" not in err, err
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    assert config.read_text() == paper_path.read_text()


def test_report_of_a_sweep_whose_table_has_no_header(capsys, tmp_path):
    # an empty (or cut) summary.csv is a damaged table, not a sweep with no case done
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "sweep.yaml").write_text("axes:\n  machine.unbalance.separation_deg: [0, 90]\n")
    (folder / "summary.csv").write_text("")
    code, _, err = run(capsys, "report", folder, "--out", tmp_path / "figures")
    assert code == 2 and "Traceback" not in err
    assert "damaged: its header lacks case, status, machine.unbalance.separation_deg" in err, err
    assert not (tmp_path / "figures").exists()
