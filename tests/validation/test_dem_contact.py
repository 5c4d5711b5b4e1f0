"""The contact law against Hertz theory and rigid-body mechanics (spheres, one plane)."""

import math

import pytest

from helpers.dem import (
    FLOOR,
    R,
    collide,
    e_star_same,
    engine,
    hertz_impact,
    rebound,
    sphere_mass,
)
from vibrobowl.kernels import views

V0 = 0.5  # m/s


def _collide(kind, restitution, dt):
    """Head-on impact at V0; returns (engine, overlap history per step)."""
    return collide(kind, V0, dt, restitution=restitution, friction=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["pair", "plane"])
def test_elastic_impact_duration_and_overlap_match_hertz(kind):
    m = sphere_mass()
    m_eff, r_eff = (m / 2, R / 2) if kind == "pair" else (m, R)
    e_star = e_star_same() if kind == "pair" else e_star_same()  # same material both sides
    d_max, t_c = hertz_impact(V0, m_eff, r_eff, e_star)
    dt = t_c / 2000
    eng, delta = _collide(kind, 1.0, dt)
    inside = delta > 0
    assert abs(delta.max() - d_max) / d_max < 0.02
    assert abs(inside.sum() * dt - t_c) / t_c < 0.02


@pytest.mark.parametrize("kind", ["pair", "plane"])
@pytest.mark.parametrize("e", [0.2, 0.5, 0.9])
def test_restitution(kind, e):
    m = sphere_mass()
    _, t_c = hertz_impact(
        V0, m / 2 if kind == "pair" else m, R / 2 if kind == "pair" else R, e_star_same()
    )
    eng, _ = _collide(kind, e, t_c / 400)
    assert abs(rebound(kind, eng) / V0 - e) / e < 0.02


def test_sliding_sphere_ends_rolling_at_five_sevenths():
    """A sphere launched sliding (no spin) on a rough plane: friction spins it up until it
    rolls without slip at 5/7 of the launch speed (solid sphere, I = 2/5·m·r²)."""
    g = 9.81
    m = sphere_mass()
    delta_static = (3 * m * g / (4 * e_star_same() * math.sqrt(R))) ** (2 / 3)
    eng = engine(
        [[0, 0, R - delta_static]],
        [[1.0, 0, 0]],
        planes=[FLOOR],
        gravity=(0, 0, -g),
        dt=1e-5,
        restitution=0.5,
        friction=0.3,
    )
    eng.run(int(0.2 / 1e-5))  # slip ends after 2·v0/(7·μ·g) ≈ 0.1 s
    v = views.read(eng.state.v)[0]
    w = views.read(eng.state.w)[0]
    assert abs(v[0] - 5 / 7) / (5 / 7) < 0.02
    assert abs(w[1] * R - v[0]) / v[0] < 0.01  # rolling: contact point at rest, v = ω_y·R


@pytest.mark.slow
@pytest.mark.parametrize("model", ["cdt", "epsd2"])
def test_rolling_resistance_decelerates_as_predicted(model):
    """Rolling at v0 on a plane with rolling friction μ_r: a resisting torque μ_r·R·F_n
    (CDT at once, EPSD2 once its spring is saturated) decelerates the rolling sphere at
    a = (5/7)·μ_r·g."""
    g, mu_r, v0 = 9.81, 0.05, 0.2
    m = sphere_mass()
    delta_static = (3 * m * g / (4 * e_star_same() * math.sqrt(R))) ** (2 / 3)
    eng = engine(
        [[0, 0, R - delta_static]],
        [[v0, 0, 0]],
        [[0, v0 / (R - delta_static), 0]],
        planes=[FLOOR],
        gravity=(0, 0, -g),
        dt=2e-6,
        restitution=0.5,
        friction=0.5,
        rolling=mu_r,
        model=model,
    )
    eng.run(5000)  # 10 ms: contact settled, EPSD2 spring saturated
    v1 = views.read(eng.state.v)[0, 0]
    span = 0.1
    eng.run(int(span / 2e-6))
    v2 = views.read(eng.state.v)[0, 0]
    decel = (v1 - v2) / span
    assert abs(decel - 5 / 7 * mu_r * g) / (5 / 7 * mu_r * g) < 0.02
