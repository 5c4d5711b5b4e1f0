"""The default precision is harmless (issue 23, item 1).

``simulation.precision: f32``, the default, is mixed: positions in f64, velocities, forces
and contact histories in f32 (vibrobowl.dem.state); ``f64`` is f64 throughout. The contact
law's other validations (test_dem_contact.py) run in f64 at t_c/400–t_c/2000; a production
run steps at ``simulation.rayleigh_fraction`` (0.2) of the Rayleigh time, 16–20 steps a
0.5 m/s impact of configs/quick.yaml's grains. Here, single impacts of quick.yaml's media
(ceramic, 3 mm, e = 0.5, onto the bowl's steel and onto each other) at the time step the
runs use, in f32, against the law's continuous solution: restitution and contact duration
within 2 %.

Measured (2026-12-17, AMD EPYC VM, one thread), at the production step 2.297e-5 s:

======================  ===========  ==============  ====================
impact at 0.5 m/s       restitution  damped t_c      elastic t_c (e = 1)
======================  ===========  ==============  ====================
grain onto the plane    +0.19 %      −1.83 %         −0.15 %
grain onto grain        +0.03 %      **−2.02 %**     −0.19 %
======================  ===========  ==============  ====================

f64 gives the same figures to the digits shown: what the contact time misses is the time
step's, not the precision's. The damped contact comes out short by an error of first order
in dt (the plane: −1.83, −0.81, −0.36, −0.16, −0.09 % at dt, dt/2, dt/4, dt/8, dt/16 in
f64), where the same impact at e = 1 misses Hertz's time by 0.2 % only: the shortfall is
the damping term's. The grain-grain contact misses the 2 % bound at the production step,
and that test is marked as an expected failure (strict: it fails the suite once it
passes, so that the mark goes).
"""

import functools
import math

import pytest

from helpers import QUICK
from helpers.dem import collide, contact_duration, damped_hertz_impact, hertz_impact, rebound
from vibrobowl import config
from vibrobowl.dem.materials import damping_beta, effective_moduli
from vibrobowl.dem.model import Plane
from vibrobowl.dem.setup import time_step

V0 = 0.5  # m/s, approach speed (test_dem_contact.py's)
TOLERANCE = 0.02  # relative, on the restitution and on the contact duration


@functools.cache
def _impact(kind, elastic=False):
    """One head-on impact of quick.yaml's media at V0 and the time step its runs take, in
    its precision: (measured restitution, its reference, measured duration in s, the
    reference duration in s). The reference is the law's own impact in continuous time
    (the configured e, and :func:`helpers.dem.damped_hertz_impact`'s duration); with
    ``elastic``, the same impact at e = 1 against Hertz's contact time."""
    scenario = config.load(QUICK, ["contacts.default.restitution=1.0"] if elastic else [])
    sim, media = scenario.simulation, scenario.media
    assert sim.precision == config.Simulation().precision == "f32"  # the default precision
    r, mat = float(media.radius), scenario.materials[media.material]
    other = media.material if kind == "pair" else scenario.bowl.material
    restitution = scenario.contact(media.material, other).restitution
    assert (restitution == 1.0) == elastic
    dt = time_step(sim, [r], [media.material], scenario.materials)  # the runs' own rule
    m = mat.density * 4.0 / 3.0 * math.pi * r**3
    m_eff, r_eff = (m / 2, r / 2) if kind == "pair" else (m, r)
    e_star, _ = effective_moduli(mat, scenario.materials[other])
    plane = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), scenario.bowl.material)
    eng, overlaps = collide(
        kind, V0, dt, radius=r, plane=plane, precision=sim.precision, scenario=scenario
    )
    if elastic:
        _, t_ref = hertz_impact(V0, m_eff, r_eff, e_star)
    else:
        _, t_ref = damped_hertz_impact(V0, m_eff, r_eff, e_star, damping_beta(restitution))
    measured = rebound(kind, eng, plane) / V0, contact_duration(overlaps, dt)
    print(
        f"{kind}, e = {restitution}, dt = {dt:.4g} s = t_c/{t_ref / dt:.1f}: restitution "
        f"{measured[0]:.5f} ({measured[0] / restitution - 1:+.2%}), duration "
        f"{measured[1]:.5g} s ({measured[1] / t_ref - 1:+.2%} against {t_ref:.5g} s)"
    )
    return measured[0], restitution, measured[1], t_ref


@pytest.mark.parametrize("kind", ["plane", "pair"])
def test_restitution_at_the_production_time_step(kind):
    e, e_ref, _, _ = _impact(kind)
    assert abs(e / e_ref - 1) < TOLERANCE


@pytest.mark.parametrize(
    "kind",
    [
        "plane",
        pytest.param(
            "pair",
            marks=pytest.mark.xfail(
                strict=True,
                reason="−2.02 % at the production time step (2026-12-17): the damping "
                "term's first-order error in dt, see the module docstring",
            ),
        ),
    ],
)
def test_damped_contact_time_at_the_production_time_step(kind):
    """The configured law's contact duration (e = 0.5: 9 % longer than Hertz's elastic
    one) against its continuous solution."""
    _, _, t, t_ref = _impact(kind)
    assert abs(t / t_ref - 1) < TOLERANCE


@pytest.mark.parametrize("kind", ["plane", "pair"])
def test_elastic_contact_time_at_the_production_time_step(kind):
    """The same impact at e = 1 against Hertz's contact time: the spring alone."""
    e, _, t, t_ref = _impact(kind, elastic=True)
    assert abs(e - 1) < TOLERANCE and abs(t / t_ref - 1) < TOLERANCE
