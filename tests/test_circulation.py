"""Circulation metrics against grains moved along known helices in the channel."""

import math

import numpy as np
import pytest

from vibrobowl.metrics.circulation import Circulation, laps_per_minute, spiral_pitch

RT, ZC = 0.135, 0.01


def helix(t, theta0, beta0, w_tor, w_pol, r=0.03):
    """Grains on circles of radius r about the centre circle, turning at known rates."""
    th = theta0 + w_tor * t
    be = beta0 + w_pol * t
    rho = RT + r * np.cos(be)
    return np.stack([rho * np.cos(th), rho * np.sin(th), ZC + r * np.sin(be)], axis=1)


@pytest.mark.parametrize("w_tor, w_pol", [(0.7, -2.5), (-1.3, 4.0), (0.0, 0.0)])
def test_rates_of_known_motion_over_several_laps(w_tor, w_pol):
    rng = np.random.default_rng(2)
    th0, be0 = rng.uniform(-math.pi, math.pi, (2, 300))
    c = Circulation(RT, ZC)
    for t in np.arange(0.0, 20.0, 0.05):  # 2 laps at 0.7 rad/s, 13 turns at 4 rad/s
        c.sample(t, helix(t, th0, be0, w_tor, w_pol))
    tor, pol = c.rates()
    assert tor == pytest.approx(w_tor, abs=1e-9)
    assert pol == pytest.approx(w_pol, abs=1e-9)
    assert c.speed() == pytest.approx(w_tor * RT, abs=1e-10)


def test_counter_clockwise_from_above_is_positive():
    c = Circulation(RT)
    for t in (0.0, 0.1):
        c.sample(t, [[RT * math.cos(t), RT * math.sin(t), 0.0]])  # +x towards +y
    assert c.rates()[0] == pytest.approx(1.0)


def test_up_the_outer_wall_is_positive_poloidal():
    c = Circulation(RT)
    c.sample(0.0, [[RT + 0.03, 0.0, -0.001]])
    c.sample(0.1, [[RT + 0.03, 0.0, 0.001]])
    assert c.rates()[1] > 0


def test_window_and_lost_grains():
    c = Circulation(RT)
    th0 = np.zeros(2)
    for t in np.arange(0.0, 2.0, 0.01):
        x = helix(t, th0, np.zeros(2), 0.0 if t < 1.0 else 2.0, 0.0)
        x[1] = [RT, 0.0, 0.0]  # a grain that stays put
        c.sample(t, x, keep=[True, False])
    assert c.rates(since=1.0)[0] == pytest.approx(2.0, rel=1e-9)
    with pytest.raises(ValueError, match="fewer than two samples"):
        c.rates(since=5.0)


def test_pitch_and_laps():
    assert spiral_pitch(0.5, 2.0, RT) == pytest.approx(2 * math.pi * RT / 4)
    assert spiral_pitch(0.5, 0.0, RT) == math.inf
    assert laps_per_minute(2 * math.pi) == pytest.approx(60.0)
