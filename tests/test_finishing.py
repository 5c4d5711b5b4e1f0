"""The finishing estimate (vibrobowl.metrics.finishing, config section ``finishing``,
``run_finishing.png``) against its closed form, on results files built here with known
per-face shear work."""

import json
import math

import h5py
import numpy as np
import pytest
import trimesh

from vibrobowl import cli, config
from vibrobowl.errors import ConfigError, UserError
from vibrobowl.metrics.energy_maps import face_areas
from vibrobowl.metrics.finishing import (
    HOUR,
    MICROMETRE,
    Calibration,
    area_reached,
    area_time,
    estimate,
    roughness,
    time_constant,
    time_to_roughness,
)
from vibrobowl.report.run import report

WINDOW = 0.4  # s, the measuring window of the constructed runs
FINISHING = {
    "initial_ra_um": 6.0,
    "plateau_ra_um": 0.8,
    "coupon": {"ra_um": 2.5, "hours": 2.0, "shear_power_W_m2": 3.0},
    "target_ra_um": 1.6,
    "after_hours": 4.0,
}
MECHANISMS = ("shear_work", "archard_work", "impact_energy", "impact_count", "dissipated")


def _scenario(finishing=FINISHING, parts=2, overrides=()):
    data = {"parts": [{"shape": "proximal_phalanx", "count": parts}], "finishing": finishing}
    return config.from_mapping(data, overrides)


def _tau_hours(ra0=6.0, ra_inf=0.8, ra_t=2.5, hours=2.0):
    """τ_ref (h) of the coupon, written out again from the model's definition."""
    return hours / math.log((ra0 - ra_inf) / (ra_t - ra_inf))


@pytest.fixture(scope="module")
def mesh():
    """A closed cylinder 30 mm long, Ø8 mm, its axis along body x, in faces of at most
    2 mm (vertices m, faces)."""
    c = trimesh.creation.cylinder(radius=4e-3, height=30e-3, sections=24)
    c.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
    vertices, faces = trimesh.remesh.subdivide_to_size(c.vertices, c.faces, max_edge=2e-3)
    return np.asarray(vertices), np.asarray(faces)


def _write_run(path, scenario, mesh, powers, window=WINDOW, maps=True):
    """A run results file as `vibrobowl run` writes one (the datasets the report reads),
    part k's shear work per face being powers[k] (W/m², per face) × window × face area."""
    vertices, faces = mesh
    areas = face_areas(vertices, faces)
    t = np.linspace(0.0, 1.0, 21)
    rng = np.random.default_rng(3)
    with h5py.File(path, "w") as f:
        f.attrs["config"] = scenario.to_yaml()
        f.attrs["summary"] = json.dumps(
            {
                "circulation_rate_rad_s": 0.5,
                "poloidal_rate_rad_s": 1.0,
                "circulation_speed_mm_s": 67.5,
                "charge_mass_kg": 1.0,
            }
        )
        f["metrics/time"] = t
        f["metrics/toroidal_angle"] = 0.5 * t
        f["metrics/poloidal_angle"] = 1.0 * t
        f["maps/torus_energy"] = rng.random((12, 6))
        if maps:
            f["maps"].attrs["window_s"] = window
        f["media/position"] = rng.normal([0.135, 0.0, -0.02], 0.01, (50, 3))
        f["media/velocity"] = rng.normal(0.0, 0.05, (50, 3))
        for k, power in enumerate(powers):
            g = f.create_group(f"parts/{k}")
            g["vertices"], g["faces"] = vertices, faces
            g["energy"] = np.ones((len(faces), 3)) * areas[:, None]
            g["time"] = t
            g["trajectory"] = np.tile([0.135, 0.0, -0.02, 1.0, 0.0, 0.0, 0.0], (len(t), 1))
            g.attrs["name"] = "cylinder"
            g.attrs["energy_cov"] = 0.0
            if maps:
                work = np.broadcast_to(power, areas.shape) * window * areas
                for name in MECHANISMS:
                    g[f"maps/{name}"] = work if name == "shear_work" else np.zeros_like(areas)
    return path


def _ramp(mesh, low, high):
    """A shear power rising linearly along the part's axis, from ``low`` to ``high``
    (W/m²), per face."""
    vertices, faces = mesh
    x = vertices[faces].mean(axis=1)[:, 0]
    return low + (high - low) * (x - x.min()) / (x.max() - x.min())


# ---------------------------------------------------------------------------------------
# the closed form
# ---------------------------------------------------------------------------------------
def test_the_coupon_is_reproduced():
    """Ra at the coupon's time and power is the coupon's Ra, and τ_ref is its definition."""
    tau = time_constant(6.0, 0.8, 2.5, 2.0)
    assert tau == pytest.approx(_tau_hours(), rel=1e-15)
    cal = Calibration(6.0, 0.8, 3.0, tau)
    assert float(roughness(2.0, 3.0, cal)) == pytest.approx(2.5, rel=1e-12)
    assert float(time_to_roughness(2.5, 3.0, cal)) == pytest.approx(2.0, rel=1e-12)
    # twice the power, half the time; no power, no change; at t → ∞ the plateau
    assert float(time_to_roughness(2.5, 6.0, cal)) == pytest.approx(1.0, rel=1e-12)
    assert float(roughness(1e6, 0.0, cal)) == 6.0
    assert float(roughness(1e6, 3.0, cal)) == pytest.approx(0.8, rel=1e-12)
    assert float(time_to_roughness(1.6, 0.0, cal)) == math.inf


def test_estimate_on_a_constructed_map_is_the_closed_form(tmp_path, mesh):
    """Shear power rising along the part from 0.5 to 9 W/m² (P_ref = 3): every face's Ra
    after 4 h and its time to 1.6 µm equal the model written out here, to 1e-9."""
    power = _ramp(mesh, 0.5, 9.0)
    path = _write_run(tmp_path / "r.h5", _scenario(), mesh, [power, 2.0 * power])
    with h5py.File(path) as f:
        est = estimate(f)
    tau = _tau_hours()
    assert est.calibration.time_constant / HOUR == pytest.approx(tau, rel=1e-12)
    assert est.window == WINDOW and [p.index for p in est.parts] == [0, 1]
    for part, p in zip(est.parts, (power, 2.0 * power)):
        np.testing.assert_allclose(part.power, p, rtol=1e-12)
        ra = 0.8 + (6.0 - 0.8) * np.exp(-4.0 * p / (3.0 * tau))  # µm
        np.testing.assert_allclose(part.roughness_after / MICROMETRE, ra, rtol=1e-9)
        hours = 3.0 * tau / p * math.log((6.0 - 0.8) / (1.6 - 0.8))
        np.testing.assert_allclose(part.time_to_target / HOUR, hours, rtol=1e-9)
        areas = face_areas(*mesh)
        reached = areas[hours <= 4.0].sum() / areas.sum()
        assert part.reached_after == pytest.approx(reached, rel=1e-12)


# ---------------------------------------------------------------------------------------
# time to 90 % of the area
# ---------------------------------------------------------------------------------------
def test_area_time_of_two_valued_faces():
    """Faces of 70 % of the area at the target after 1 h, 30 % after 5 h (or never)."""
    areas, times = np.array([0.7, 0.3]), np.array([1.0, 5.0])
    assert area_time(times, areas, 0.9) == 5.0
    assert area_time(times, areas, 0.7) == 1.0  # reached exactly: not lost to rounding
    assert area_time(times, areas, 0.5) == 1.0
    assert area_time(np.array([1.0, math.inf]), areas, 0.9) == math.inf
    assert area_time(np.array([1.0, math.inf]), areas, 0.6) == 1.0
    np.testing.assert_allclose(area_reached(times, areas, [0.5, 1.0, 4.9, 5.0]), [0, 0.7, 0.7, 1])
    # a face that never reaches it does not, even at t = ∞
    assert area_reached(np.array([1.0, math.inf]), areas, math.inf) == pytest.approx(0.7)


@pytest.mark.parametrize("hot_share_at_least_90", [False, True])
def test_time_to_90_percent_on_a_two_valued_map(tmp_path, mesh, hot_share_at_least_90):
    """Faces on one side of a plane along the part at 6 W/m², the rest at 1.5 W/m²: 90 % of
    the area is at the target when the 1.5 W/m² faces are — unless the 6 W/m² faces alone
    hold 90 % of it. With the slow side at 0 W/m², never."""
    vertices, faces = mesh
    x = vertices[faces].mean(axis=1)[:, 0]
    areas = face_areas(vertices, faces)
    cut = np.quantile(x, 0.02) if hot_share_at_least_90 else 0.0
    hot = x > cut
    share = areas[hot].sum() / areas.sum()
    assert (share >= 0.9) == hot_share_at_least_90
    power = np.where(hot, 6.0, 1.5)
    path = _write_run(tmp_path / "r.h5", _scenario(), mesh, [power, np.where(hot, 6.0, 0.0)])
    with h5py.File(path) as f:
        est = estimate(f)
    log = math.log((6.0 - 0.8) / (1.6 - 0.8))
    expected = 3.0 * _tau_hours() * log / (6.0 if hot_share_at_least_90 else 1.5)
    assert est.parts[0].target_time / HOUR == pytest.approx(expected, rel=1e-9)
    if hot_share_at_least_90:
        assert est.parts[1].target_time / HOUR == pytest.approx(expected, rel=1e-9)
    else:
        assert est.parts[1].target_time == math.inf


# ---------------------------------------------------------------------------------------
# the reference part
# ---------------------------------------------------------------------------------------
def test_reference_part_mode(tmp_path, mesh):
    """P_ref = part 1's area-weighted mean shear power: its faces, all at that power and
    finished for the coupon's hours, end at the coupon's Ra; part 0's estimate is the one
    given that power as a number."""
    ramp = _ramp(mesh, 0.5, 9.0)
    uniform = 2.2  # W/m²
    by_part = dict(FINISHING, coupon={"ra_um": 2.5, "hours": 2.0, "reference_part": 1})
    by_part["after_hours"] = 2.0
    by_power = dict(by_part, coupon={"ra_um": 2.5, "hours": 2.0, "shear_power_W_m2": uniform})
    path = _write_run(tmp_path / "r.h5", _scenario(by_part), mesh, [ramp, uniform])
    with h5py.File(path) as f:
        est = estimate(f)
        again = estimate(f, _scenario(by_power).finishing)
    assert est.calibration.reference_power == pytest.approx(uniform, rel=1e-12)
    assert est.parts[1].mean_power == pytest.approx(uniform, rel=1e-12)
    np.testing.assert_allclose(est.parts[1].roughness_after / MICROMETRE, 2.5, rtol=1e-9)
    np.testing.assert_allclose(
        est.parts[0].roughness_after, again.parts[0].roughness_after, rtol=1e-12
    )


def test_a_reference_part_the_media_never_slid_on_is_refused(tmp_path, mesh):
    by_part = dict(FINISHING, coupon={"ra_um": 2.5, "hours": 2.0, "reference_part": 0})
    path = _write_run(tmp_path / "r.h5", _scenario(by_part), mesh, [0.0, 2.0])
    with h5py.File(path) as f, pytest.raises(UserError, match="part 0 did no shear work"):
        estimate(f)


def test_a_reference_part_the_file_does_not_hold_is_refused(tmp_path, mesh):
    by_part = dict(FINISHING, coupon={"ra_um": 2.5, "hours": 2.0, "reference_part": 1})
    path = _write_run(tmp_path / "r.h5", _scenario(by_part), mesh, [2.0])
    with h5py.File(path) as f, pytest.raises(UserError, match="reference_part = 1: the file"):
        estimate(f)


def test_a_file_without_the_maps_is_named(tmp_path, mesh):
    path = _write_run(tmp_path / "r.h5", _scenario(), mesh, [2.0, 2.0], maps=False)
    with h5py.File(path) as f, pytest.raises(UserError, match="no /maps attribute window_s"):
        estimate(f)
    assert cli.main(["report", str(path), "--out", str(tmp_path / "rep")]) == 2


def test_a_file_without_a_shear_work_map_is_named(tmp_path, mesh):
    path = _write_run(tmp_path / "r.h5", _scenario(), mesh, [2.0, 2.0])
    with h5py.File(path, "a") as f:
        del f["parts/1/maps/shear_work"]
    with h5py.File(path) as f, pytest.raises(UserError, match="no /parts/1/maps/shear_work"):
        estimate(f)


def test_no_finishing_section_no_estimate(tmp_path, mesh):
    path = _write_run(tmp_path / "r.h5", config.from_mapping({}), mesh, [])
    with h5py.File(path) as f:
        assert estimate(f) is None


# ---------------------------------------------------------------------------------------
# the config section
# ---------------------------------------------------------------------------------------
def test_the_section_round_trips_and_defaults():
    s = _scenario()
    assert s.finishing.area_fraction == 0.9
    assert config.from_mapping(config.parse_yaml(s.to_yaml())) == s
    assert config.from_mapping({}).finishing is None


BAD = [
    (["finishing.coupon.ra_um=7"], "finishing.coupon.ra_um = 7", "strictly between"),
    (["finishing.coupon.ra_um=0.8"], "finishing.coupon.ra_um = 0.8", "strictly between"),
    (["finishing.plateau_ra_um=-0.1"], "finishing.plateau_ra_um = -0.1", "at least 0"),
    (["finishing.target_ra_um=0.5"], "finishing.target_ra_um = 0.5", "strictly between"),
    (["finishing.target_ra_um=6"], "finishing.target_ra_um = 6", "strictly between"),
    (
        ["finishing.coupon.reference_part=0"],
        "finishing.coupon.shear_power_W_m2 = 3.0",
        "exactly one of finishing.coupon.shear_power_W_m2 and finishing.coupon.reference_part",
    ),
    (
        ["finishing.coupon.shear_power_W_m2=null"],
        "finishing.coupon.shear_power_W_m2 = None",
        "exactly one of",
    ),
    (
        ["finishing.coupon.shear_power_W_m2=null", "finishing.coupon.reference_part=2"],
        "finishing.coupon.reference_part = 2",
        "one of the run's 2 parts (0 to 1",
    ),
    (["finishing.coupon.shear_power_W_m2=0"], "finishing.coupon.shear_power_W_m2 = 0", "than 0"),
    (["finishing.coupon.hours=0"], "finishing.coupon.hours = 0", "greater than 0"),
    (["finishing.area_fraction=1.5"], "finishing.area_fraction = 1.5", "at most 1"),
    (["finishing.after_hours=-1"], "finishing.after_hours = -1", "greater than 0"),
    (["finishing.target_ra_um=fine"], "finishing.target_ra_um = 'fine'", "must be a number"),
    (["finishing.hours=2"], "finishing.hours = 2", "unknown key; allowed here: after_hours"),
    (["parts=[]"], "finishing = {...}", "the scenario has no parts"),
]


@pytest.mark.parametrize("overrides,where,allowed", BAD, ids=["+".join(b[0]) for b in BAD])
def test_bad_finishing_values_name_the_key(overrides, where, allowed):
    with pytest.raises(ConfigError) as err:
        _scenario(overrides=overrides)
    assert where in str(err.value) and allowed in str(err.value), str(err.value)


def test_a_bad_finishing_value_exits_2_naming_the_key(tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_text(config.dump_yaml(_scenario().to_dict()))
    assert cli.main(["design", str(path), "--set", "finishing.target_ra_um=9"]) == 2
    err = capsys.readouterr().err
    assert "finishing.target_ra_um = 9.0: must lie strictly between" in err
    assert "Traceback" not in err


# ---------------------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------------------
def test_report_draws_the_finishing_figure(tmp_path, mesh):
    path = _write_run(
        tmp_path / "r.h5", _scenario(), mesh, [_ramp(mesh, 0.5, 9.0), _ramp(mesh, 0.0, 1.0)]
    )
    figures = report(path, tmp_path / "rep")
    assert {p.name for p in figures} >= {"run_finishing.png", "part_energy.png"}
    png = tmp_path / "rep" / "run_finishing.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    # without the section, no such figure
    plain = _write_run(tmp_path / "p.h5", _scenario(None), mesh, [1.0, 1.0])
    assert "run_finishing.png" not in {p.name for p in report(plain, tmp_path / "rep2")}
