"""Design calculator against the seed paper's published values and hand arithmetic."""

import json
import math

import pytest

from helpers import PAPER, run_cli
from vibrobowl import cli, config, design
from vibrobowl.errors import ModelError


def rel(a, b):
    return abs(a - b) / abs(b)


def springs_weight(s):
    return s.machine.springs, s.machine.mass * s.machine.gravity


def test_axial_stiffness_eq15_matches_table2(paper):
    k = design.spring_stiffness(*springs_weight(paper))
    # eq. (15) by hand: 80e9 · 1.25e-3⁴ · 6 / (8 · 0.01³ · 5) = 29 296.875 N/m
    assert k["z"] == pytest.approx(29296.875, rel=1e-12)
    assert rel(k["z"], 29296) < 0.005


def test_table2_reading_of_eqs_16_to_18(paper):
    k = design.spring_stiffness(*springs_weight(paper))
    assert rel(k["x"], 47261) < 1e-3 and k["y"] == k["x"]
    assert rel(k["psi"], 680) < 1e-3
    assert rel(k["phi"], 1384) < 1e-3 and k["theta"] == k["phi"]


def test_printed_eqs_16_to_18(paper):
    k = design.spring_stiffness(*springs_weight(paper), bending_factor=1.0)
    # the seed paper's eqs. (16)–(18) as printed (bending terms not scaled by 8/π) give
    # 18 555, 267 and 900, not Table 2's values (docs/design.md, "Seed paper")
    assert rel(k["x"], 18555) < 0.005
    assert rel(k["psi"], 267) < 0.005
    assert rel(k["phi"], 900) < 0.005


def test_stiffness_from_springs_feeds_the_model(paper_path):
    s = config.load(paper_path, ["machine.stiffness=from_springs"])
    assert s.machine.stiffness is None
    assert rel(design.stiffness(s.machine)["x"], 47261) < 1e-3


@pytest.mark.parametrize(
    "coord,paper_hz",
    [("x", 9.40), ("y", 9.40), ("z", 7.40), ("phi", 15.5), ("theta", 15.5), ("psi", 8.34)],
)
def test_natural_frequencies(paper, coord, paper_hz):
    assert rel(design.natural_frequencies(paper.machine)[coord], paper_hz) < 0.005


def test_required_force_moment_eq10(paper):
    ub = design.unbalance_design(paper.machine, 1e-3, 0.007)
    assert ub.required_force_N == pytest.approx(13.55 * 1e-3 * 150**2, rel=1e-12)  # 304.875 N
    assert ub.required_moment_Nm == pytest.approx(0.14678 * 0.007 * 150**2, rel=1e-12)


def test_design_separation_angle_eq12(paper):
    """X = 1 mm, Φ = 0.007 rad: γ of eq. (12) with F_in of eq. (11).

    Checked against what the two unbalances physically produce: a resultant force
    2·F_in·cos(γ/2) = F_0 and a couple F_in·h_d·sin(γ/2) = M_0.
    """
    ub = design.unbalance_design(paper.machine, 1e-3, 0.007)
    h = paper.machine.unbalance.spacing
    g = math.radians(ub.separation_deg)
    assert 2 * ub.force_per_unbalance_N * math.cos(g / 2) == pytest.approx(
        ub.required_force_N, rel=1e-10
    )
    assert ub.force_per_unbalance_N * h * math.sin(g / 2) == pytest.approx(
        ub.required_moment_Nm, rel=1e-10
    )
    assert ub.separation_deg == pytest.approx(80.23, abs=0.01)
    # eq. (13): the static moment 8.86e-3 kg·m, covered by the built 0.3 kg × 0.03 m = 9e-3
    assert ub.static_moment_kg_m == pytest.approx(ub.force_per_unbalance_N / 150**2, rel=1e-12)
    assert ub.static_moment_kg_m < 0.3 * 0.03


def test_motor_power_eq14_selects_the_180W_motor(paper):
    p = design.required_power(paper.machine, 1e-3, 0.007, efficiency=0.6)
    by_hand = math.sqrt(6) * 150**3 / (2 * 0.6) * (13.55 * 1e-6 + 0.24755 * 0.007**2)
    assert p == pytest.approx(by_hand, rel=1e-12)
    assert 150 < p <= 180  # the paper selects a 180 W motor


def test_damping_eqs19_20_reproduce_table2(paper):
    # Table 2's C_x = 325 and C_z = 256 both imply ξ = 0.2031 by eq. (19)
    c = design.damping_from_ratio(paper.machine, 0.2031)
    assert rel(c["x"], 325) < 0.005
    assert rel(c["z"], 256) < 0.005
    # the rotational entries are printed to one significant figure (5): ξ = 0.2 lands there
    c = design.damping_from_ratio(paper.machine, 0.2)
    assert round(c["phi"]) in (5, 6) and round(c["psi"]) == 5


def test_damping_ratio_config_replaces_the_table(paper_path):
    s = config.load(paper_path, ["machine.damping=null", "machine.damping_ratio=0.1"])
    c = design.damping(s.machine)
    assert c["x"] == pytest.approx(2 * 0.1 * math.sqrt(13.55 * 47261), rel=1e-12)


# --------------------------------------------------------------------------------------
# under load: the charge riding rigidly with the bowl (issue 21, item 6)
# --------------------------------------------------------------------------------------
R_T = 0.135  # bowl.mean_radius, m


def loaded(paper_path, charge, *more):
    s = config.load(paper_path, [f"design.charge_mass={charge}", *more])
    return design.loaded_report(s)


@pytest.mark.parametrize("charge", [0.0, 1.4, 5.0, 8.0])
def test_loaded_natural_frequencies_by_hand(paper_path, charge):
    """f = √(k/(m + M_c))/2π; the rotations with a ring of M_c at R_t, h = 0:
    J_ψ + M_c·R_t², J_φ = J_θ + M_c·R_t²/2 (Table 2's stiffness, unchanged by the charge)."""
    f = loaded(paper_path, charge)["natural_frequencies_hz"]

    def hz(k, m):
        return math.sqrt(k / m) / (2 * math.pi)

    assert f["x"] == pytest.approx(hz(47261, 13.55 + charge), rel=1e-12) and f["y"] == f["x"]
    assert f["z"] == pytest.approx(hz(29296, 13.55 + charge), rel=1e-12)
    assert f["phi"] == pytest.approx(hz(1384, 0.14678 + charge * R_T**2 / 2), rel=1e-12)
    assert f["theta"] == f["phi"]
    assert f["psi"] == pytest.approx(hz(680, 0.24755 + charge * R_T**2), rel=1e-12)


def test_rigid_8kg_charge_moves_fx_from_9_4_to_7_5_hz(paper_path):
    """The issue's figure: a rigid 8 kg charge moves f_x from 9.4 Hz to 7.5 Hz."""
    assert loaded(paper_path, 0)["natural_frequencies_hz"]["x"] == pytest.approx(9.4, abs=0.05)
    assert loaded(paper_path, 8)["natural_frequencies_hz"]["x"] == pytest.approx(7.5, abs=0.05)


def test_no_charge_is_the_empty_machine(paper, paper_path):
    ld, full = loaded(paper_path, 0), design.design_report(paper)
    assert ld["natural_frequencies_hz"] == full["natural_frequencies_hz"]
    assert ld["required_power_W"] == full["required_power_W"]
    assert ld["unbalance"] == full["unbalance"]


def test_ring_off_the_centre_of_mass_adds_h_squared(paper_path):
    h = 0.02
    ld = loaded(paper_path, 8, f"bowl.center_height={h}")
    assert ld["inertia_kg_m2"]["phi"] == pytest.approx(0.14678 + 8 * (R_T**2 / 2 + h**2))
    assert ld["inertia_kg_m2"]["psi"] == pytest.approx(0.24755 + 8 * R_T**2)


def test_loaded_motor_power_eq14_and_unbalance_eq10(paper_path):
    ld = loaded(paper_path, 5)
    m, j_psi, j_phi = 18.55, 0.24755 + 5 * R_T**2, 0.14678 + 5 * R_T**2 / 2
    by_hand = math.sqrt(6) * 150**3 / (2 * 0.6) * (m * 1e-6 + j_psi * 0.007**2)
    assert ld["required_power_W"] == pytest.approx(by_hand, rel=1e-12)
    assert ld["unbalance"]["required_force_N"] == pytest.approx(m * 1e-3 * 150**2, rel=1e-12)
    assert ld["unbalance"]["required_moment_Nm"] == pytest.approx(j_phi * 0.007 * 150**2)


def test_loaded_weight_shortens_the_springs_pitch(paper_path):
    """Eqs. (16)–(18) at the loaded weight: the bending stiffness goes as 1/(loaded pitch)³,
    the pitch being t_0 − 8·Q·D³/(n·G·d⁴); eq. (15) does not see the weight."""

    def pitch(q):
        return 5.45e-3 - 8 * q * 0.01**3 / (6 * 80e9 * 1.25e-3**4)

    empty, full = loaded(paper_path, 0), loaded(paper_path, 8)
    ratio = (pitch(13.55 * 9.81) / pitch(21.55 * 9.81)) ** 3
    k0, k8 = empty["spring_stiffness"], full["spring_stiffness"]
    assert k8["x"] / k0["x"] == pytest.approx(ratio, rel=1e-12)
    assert k8["psi"] / k0["psi"] == pytest.approx(ratio, rel=1e-12)
    assert k8["z"] == k0["z"]


def test_from_springs_stiffness_follows_the_loaded_weight(paper_path):
    ld = loaded(paper_path, 8, "machine.stiffness=from_springs")
    assert ld["stiffness"] == ld["spring_stiffness"]
    f = math.sqrt(ld["stiffness"]["x"] / 21.55) / (2 * math.pi)
    assert ld["natural_frequencies_hz"]["x"] == pytest.approx(f, rel=1e-12)


def test_damping_ratio_of_the_dampers_as_built(paper_path):
    ld = loaded(paper_path, 8)
    assert ld["damping_ratio"]["x"] == pytest.approx(325 / (2 * math.sqrt(21.55 * 47261)))
    # sized by a ratio for the empty bowl, the same dampers give less under load
    ld = loaded(paper_path, 8, "machine.damping=null", "machine.damping_ratio=0.2")
    assert ld["damping_ratio"]["z"] == pytest.approx(0.2 * math.sqrt(13.55 / 21.55))


def test_a_charge_that_compresses_the_springs_solid_exits_2(paper_path):
    # coils touch when the loaded pitch is down to the wire: Q = (t_0 − d)·n·G·d⁴/(8·D³)
    q = (5.45e-3 - 1.25e-3) * 6 * 80e9 * 1.25e-3**4 / (8 * 0.01**3)
    most = q / 9.81 - 13.55
    assert loaded(paper_path, 0)["max_charge_mass_kg"] == pytest.approx(most, rel=1e-12)
    loaded(paper_path, most * 0.99)
    with pytest.raises(ModelError, match=r"design\.charge_mass \(--charge-mass\) = 50 kg"):
        loaded(paper_path, 50)
    # one spring (Q/6 holds 10.5 kg): the empty machine is the cause, not the charge
    with pytest.raises(ModelError, match=r"^machine\.mass = 13\.55 kg alone is too heavy") as err:
        loaded(paper_path, 0, "machine.springs.count=1")
    assert "charge_mass" not in str(err.value)


# --------------------------------------------------------------------------------------
# the command line: vibrobowl design --charge-mass, the shaft table
# --------------------------------------------------------------------------------------
def design_json(capsys, paper_path, *argv):
    code = cli.main(["design", str(paper_path), "--json", *argv])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    return json.loads(cap.out)


def test_charge_mass_option_keeps_the_empty_keys(capsys, paper_path):
    empty = design_json(capsys, paper_path)
    full = design_json(capsys, paper_path, "--charge-mass", "8")
    for key in empty:
        if key != "loaded":
            assert full[key] == empty[key], key  # the existing keys: the empty machine
    assert full["loaded"]["charge"]["mass_kg"] == 8.0
    assert full["loaded"]["natural_frequencies_hz"]["x"] == pytest.approx(
        math.sqrt(47261 / 21.55) / (2 * math.pi), rel=1e-12
    )
    # the option and the config key are the same thing; the option wins over --set
    by_key = design_json(capsys, paper_path, "--set", "design.charge_mass=8")
    assert by_key["loaded"] == full["loaded"]
    both = design_json(capsys, paper_path, "--set", "design.charge_mass=3", "--charge-mass", "8")
    assert both["loaded"] == full["loaded"]


def test_design_json_has_the_shaft_beside_table4(capsys, paper_path):
    sh = design_json(capsys, paper_path, "--set", "machine.unbalance.separation_deg=120")["shaft"]
    rows = sh["checks"]
    assert [r["gamma_deg"] for r in rows] == [0.0, 90.0, 180.0, 120.0]
    assert [r["paper_von_mises_MPa"] for r in rows] == [59.8, 61.4, 62.0, None]
    assert [r["paper_safety_factor"] for r in rows] == [3.0, 2.9, 2.9, None]
    for r in rows:
        assert r["safety_factor"] == pytest.approx(180.0 / r["von_mises_MPa"], rel=1e-12)
        assert r["speed_rad_s"] == 150.0 and r["torque_Nm"] == pytest.approx(1.2)


def test_design_text_shows_the_load_and_the_shaft(capsys, paper_path):
    assert cli.main(["design", str(paper_path), "--charge-mass", "8"]) == 0
    out = capsys.readouterr().out
    assert "Under load: charge M_c = 8 kg" in out and "7.453" in out
    assert "Table 4" in out and "61.4" in out


@pytest.mark.parametrize("value", ["-1", "abc", "nan", "inf", ""])
def test_bad_charge_mass_exits_2_with_one_line(value):
    p = run_cli("design", str(PAPER), "--charge-mass", value, "--json", timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "--charge-mass" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
