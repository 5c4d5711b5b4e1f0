"""Design calculator against the seed paper's published values and hand arithmetic."""

import math

import pytest

from vibrobowl import config, design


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
