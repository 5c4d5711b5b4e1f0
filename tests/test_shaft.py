"""The drive shaft's beam model (vibrobowl.shaft) against hand statics and the seed paper's
Table 4 (a finite-element run: von Mises 59.8 / 61.4 / 62 MPa at γ = 0 / 90 / 180°)."""

import math

import numpy as np
import pytest

from vibrobowl import config, shaft
from vibrobowl.errors import ConfigError

F = 0.3 * 0.03 * 150.0**2  # m_d·r_d·ω², one unbalance of Table 2 at ω = 150 rad/s: 202.5 N
T = 180.0 / 150.0  # rated torque P/ω, N·m


def test_simply_supported_shaft_one_load_peaks_at_Fab_over_L():
    span, a, load = 0.3, 0.1, 500.0
    s = np.linspace(0.0, span, 301)
    m = np.hypot(*shaft.bending_moment(s, (0.0, span), [(a, (load, 0.0))]).T)
    assert m.max() == pytest.approx(load * a * (span - a) / span, rel=1e-12)
    assert s[m.argmax()] == pytest.approx(a)
    assert m[0] == pytest.approx(0.0, abs=1e-9) and m[-1] == pytest.approx(0.0, abs=1e-9)
    r_a, r_b = shaft.reactions((0.0, span), [(a, (load, 0.0))])
    assert r_a[0] == pytest.approx(-load * (span - a) / span, rel=1e-12)  # F·b/L, opposing
    assert r_b[0] == pytest.approx(-load * a / span, rel=1e-12)  # F·a/L


def test_load_in_the_v_plane_bends_in_the_v_plane():
    m = shaft.bending_moment([0.1], (0.0, 0.3), [(0.1, (0.0, 500.0))])[0]
    assert m[0] == 0.0 and abs(m[1]) == pytest.approx(500.0 * 0.1 * 0.2 / 0.3, rel=1e-12)


def test_deflection_centre_load_and_overhung_load():
    ei, load = 200.0, 300.0  # N·m², N
    span = 0.2
    y = shaft.deflection([span / 2], (0.0, span), [(span / 2, (load, 0.0))], ei)
    assert abs(y[0, 0]) == pytest.approx(load * span**3 / (48 * ei), rel=1e-12)  # F·L³/48EI
    c = 0.05  # a load c beyond the second support: tip deflection F·c²·(L + c)/(3EI)
    y = shaft.deflection([span + c, 0.0], (0.0, span), [(span + c, (load, 0.0))], ei)
    assert abs(y[0, 0]) == pytest.approx(load * c**2 * (span + c) / (3 * ei), rel=1e-12)
    assert y[1, 0] == pytest.approx(0.0, abs=1e-15)  # a support does not move


@pytest.mark.parametrize("gamma", [0.0, 60.0, 90.0, 135.0, 180.0])
def test_resultant_moment_of_two_loads_at_gamma(paper_path, gamma):
    """Bearings at the shaft's ends (unbalances inboard): at the first plane s₁ the two loads'
    moments M₁ = F·s₁·(L − s₁)/L and M₂ = F·s₁·(L − s₂)/L add as vectors γ apart,
    |M|² = M₁² + M₂² + 2·M₁·M₂·cos γ."""
    s = config.load(
        paper_path,
        ["machine.shaft.lower_bearing=0.0", "machine.shaft.upper_bearing=0.24"],
    )
    s1, s2, span = 0.03, 0.21, 0.24
    m1, m2 = F * s1 * (span - s1) / span, F * s1 * (span - s2) / span
    expected = math.sqrt(m1**2 + m2**2 + 2 * m1 * m2 * math.cos(math.radians(gamma)))
    got = shaft.profile(s.machine, gamma, s=[s1])["moment"][0]
    assert got == pytest.approx(expected, rel=1e-12)


def test_torsion_alone_gives_sqrt3_tau(paper):
    d = paper.machine.shaft.diameter
    tau = 16 * T / (math.pi * d**3)
    assert shaft.von_mises(0.0, T, d) == pytest.approx(math.sqrt(3) * tau, rel=1e-12)
    # the coupling end (s = 0) carries the torque and no bending moment
    p = shaft.profile(paper.machine, 90.0, s=[0.0])
    assert p["moment"][0] == pytest.approx(0.0, abs=1e-12)
    assert p["von_mises"][0] == pytest.approx(math.sqrt(3) * tau, rel=1e-12)
    # beyond the farther unbalance plane the shaft carries neither
    assert shaft.profile(paper.machine, 90.0, s=[0.23])["von_mises"][0] < 1.0  # Pa: round-off


@pytest.mark.parametrize("gamma", [0.0, 45.0, 90.0, 180.0, 270.0])
def test_overhung_unbalances_peak_at_the_bearings_whatever_gamma(paper, gamma):
    """The default layout: each unbalance overhangs its bearing by c = 51 mm, so the moment
    at a bearing is F·c from that unbalance alone, at every γ; the torque adds 3τ²."""
    sh = paper.machine.shaft
    c = sh.lower_bearing - (sh.unbalance_center - paper.machine.unbalance.spacing / 2)
    assert c == pytest.approx(0.051)
    chk = shaft.shaft_check(paper.machine, gamma)
    assert chk.load_N == pytest.approx(F, rel=1e-12) and chk.torque_Nm == pytest.approx(T)
    assert chk.bending_moment_Nm == pytest.approx(F * c, rel=1e-9)
    expected = 32 / (math.pi * sh.diameter**3) * math.sqrt((F * c) ** 2 + 0.75 * T**2)
    assert chk.von_mises_Pa == pytest.approx(expected, rel=1e-9)
    assert chk.position_m in (sh.lower_bearing, sh.upper_bearing)
    # bearing reactions: F at γ = 0; the couple's F·h/(h − 2c) at 180°
    h = paper.machine.unbalance.spacing
    if gamma == 0.0:
        assert chk.bearing_reactions_N == pytest.approx((F, F), rel=1e-9)
    if gamma == 180.0:
        assert chk.bearing_reactions_N == pytest.approx((F * h / (h - 2 * c),) * 2, rel=1e-9)


def test_speed_scales_the_bending_load_as_its_square(paper):
    """The call a coupled run makes with its mean shaft speed: the load m_d·r_d·Ω²."""
    slow = shaft.shaft_check(paper.machine, 90.0, speed=140.0, torque=0.3)
    assert slow.load_N == pytest.approx(F * (140 / 150) ** 2, rel=1e-12)
    fast = shaft.shaft_check(paper.machine, 90.0, torque=0.3)
    assert slow.bending_moment_Nm / fast.bending_moment_Nm == pytest.approx((140 / 150) ** 2)
    assert slow.torque_Nm == 0.3


def test_table4_calibrated_at_90_predicted_at_0_and_180(paper):
    """The overhang c = 51 mm is calibrated so that γ = 90° lands on Table 4's 61.4 MPa (to
    0.5 %, the nearest millimetre). γ = 0° and 180° are then predictions: the beam model's
    peak does not depend on γ, the finite-element run's rises by 3.7 % from 0° to 180°; both
    within 3 % of the table. The safety factor, printed to one decimal, within 0.1."""
    checks = {g: shaft.shaft_check(paper.machine, g) for g in (0.0, 90.0, 180.0)}
    assert checks[90.0].von_mises_Pa * 1e-6 == pytest.approx(61.4, rel=0.005)  # calibrated
    for g in (0.0, 180.0):  # predictions
        assert checks[g].von_mises_Pa * 1e-6 == pytest.approx(shaft.TABLE4[g][0], rel=0.03)
    for g, chk in checks.items():
        assert abs(chk.safety_factor - shaft.TABLE4[g][1]) <= 0.1


def test_yield_strength_is_the_papers(paper):
    # the text under Table 4: "approximately 180 MPa"; Table 4's own pairs imply 178–180 MPa
    assert paper.machine.shaft.yield_strength == 180e6
    for stress, factor in shaft.TABLE4.values():
        assert stress * factor == pytest.approx(180.0, rel=0.015)


def test_bad_layouts_name_the_key(paper_path):
    with pytest.raises(ConfigError, match=r"machine\.shaft\.lower_bearing = 0\.2: must be below"):
        config.load(paper_path, ["machine.shaft.lower_bearing=0.2"])
    with pytest.raises(ConfigError, match=r"machine\.shaft\.coupling = 0\.5: must lie on"):
        config.load(paper_path, ["machine.shaft.coupling=0.5"])
    s = config.load(paper_path, ["machine.shaft.unbalance_center=0.05"])
    with pytest.raises(ConfigError, match=r"machine\.shaft\.unbalance_center = 0\.05"):
        shaft.shaft_check(s.machine, 90.0)
