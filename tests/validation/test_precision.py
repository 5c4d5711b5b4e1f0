"""The default precision is harmless (issue 23, item 1).

``simulation.precision: f32``, the default, is mixed: positions in f64, velocities, forces
and contact histories in f32 (vibrobowl.dem.state); ``f64`` is f64 throughout
(:func:`test_the_contact_laws_scalars_are_in_the_runs_precision`). The contact
law's other validations (test_dem_contact.py) run in f64 at t_c/400–t_c/2000; a production
run steps at ``simulation.rayleigh_fraction`` (0.2) of the Rayleigh time, 16–20 steps a
0.5 m/s impact of configs/quick.yaml's grains. Here:

1. single impacts of quick.yaml's media (ceramic, 3 mm, e = 0.5 and others from 0.05 to 1,
   onto the bowl's steel and onto each other) at the time step the runs use, in f32,
   against the law's continuous solution: restitution and contact duration within 2 %;
2. quick.yaml's scene (the seed paper's bowl at γ = 90°, media and its three parts), shrunk
   to what a test affords, 3 seeds in f32 and 3 in f64: the circulation rate, the parts'
   shear CoV and the energy ledger agree within the seeds' spread.

Measured (2026-12-25, AMD EPYC VM, one thread), at the production step 2.297e-5 s, 0.5 m/s:

==========  ================  ================  ================  ===============
e           0.05              0.2               0.5 (quick.yaml)  0.8
==========  ================  ================  ================  ===============
plane       +0.41 %, +0.41 %  −0.58 %, +0.15 %  −0.24 %, −0.15 %  −0.15 %, −0.19 %
grains      −0.94 %, +0.93 %  −1.58 %, +0.46 %  +1.19 %, −0.09 %  +0.26 %, −0.20 %
==========  ================  ================  ================  ===============

(restitution, damped contact time), and at e = 1 the contact time −0.15 % and −0.19 %
against Hertz's; f64 gives the same figures to the digits shown. The normal damping force
takes the velocity predicted for the end of the step (kernels/contact.py). With the
mid-step velocity instead (to 2026-12-24) the damping lagged by half a step, an error of first
order in dt: at e = 0.5 the contact came out −1.83 % and −2.02 % short (the plane: −1.83,
−0.81, −0.36, −0.16, −0.09 % at dt, dt/2, dt/4, dt/8, dt/16), at e = 0.2 −2.51 % and −2.75 %,
and an e = 0.05 contact rebounded 19–23 % too slowly; seven of these cases failed then.

The step is the grains' own by the runs' rule (:func:`vibrobowl.dem.setup.time_step`),
what a run of media alone takes; with quick.yaml's parts a run steps at 1.885e-5 s, set by
their smallest member sphere. The law's continuous restitution is the configured e to
1e-9, so the restitution is compared with e itself.

The bowl's figures are in :func:`bowl_runs`.
"""

import functools
import math

import numpy as np
import pytest

from helpers import QUICK
from helpers.dem import (
    collide,
    contact_duration,
    damped_hertz_impact,
    engine,
    hertz_impact,
    rebound,
)
from vibrobowl import config
from vibrobowl.dem.materials import damping_beta, effective_moduli
from vibrobowl.dem.model import Plane
from vibrobowl.dem.setup import time_step
from vibrobowl.kernels import views
from vibrobowl.simulate import run

V0 = 0.5  # m/s, approach speed (test_dem_contact.py's)
TOLERANCE = 0.02  # relative, on the restitution and on the contact duration


def _quick(sets):
    """quick.yaml with the overrides ``sets``: (scenario, its grains' radius in m, the time
    step its runs take, the bowl's steel as the plane z = 0)."""
    scenario = config.load(QUICK, sets)
    media = scenario.media
    r = float(media.radius)
    dt = time_step(scenario.simulation, [r], [media.material], scenario.materials)
    plane = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), scenario.bowl.material)
    return scenario, r, dt, plane


@functools.cache
def _impact(kind, restitution=None):
    """One head-on impact of quick.yaml's media at V0 and the time step its runs take, in
    its precision: (measured restitution, its reference, measured duration in s, the
    reference duration in s). The reference is the law's own impact in continuous time
    (the configured e, and :func:`helpers.dem.damped_hertz_impact`'s duration); at
    ``restitution`` 1 (else quick.yaml's e, or the one given), Hertz's contact time."""
    sets = [] if restitution is None else [f"contacts.default.restitution={restitution}"]
    scenario, r, dt, plane = _quick(sets)  # (dt: the runs' own rule)
    sim, media = scenario.simulation, scenario.media
    assert sim.precision == config.Simulation().precision == "f32"  # the default precision
    mat = scenario.materials[media.material]
    other = media.material if kind == "pair" else scenario.bowl.material
    e = scenario.contact(media.material, other).restitution
    assert restitution is None or e == restitution
    m = mat.density * 4.0 / 3.0 * math.pi * r**3
    m_eff, r_eff = (m / 2, r / 2) if kind == "pair" else (m, r)
    e_star, _ = effective_moduli(mat, scenario.materials[other])
    eng, overlaps = collide(
        kind, V0, dt, radius=r, plane=plane, precision=sim.precision, scenario=scenario
    )
    if e == 1.0:
        _, t_ref = hertz_impact(V0, m_eff, r_eff, e_star)
    else:
        _, t_ref = damped_hertz_impact(V0, m_eff, r_eff, e_star, damping_beta(e))
    measured = rebound(kind, eng, plane) / V0, contact_duration(overlaps, dt)
    print(
        f"{kind}, e = {e}, dt = {dt:.4g} s = t_c/{t_ref / dt:.1f}: restitution "
        f"{measured[0]:.5f} ({measured[0] / e - 1:+.2%}), duration "
        f"{measured[1]:.5g} s ({measured[1] / t_ref - 1:+.2%} against {t_ref:.5g} s)"
    )
    return measured[0], e, measured[1], t_ref


KINDS = ("plane", "pair")
# quick.yaml's e (0.5) and others across the range a finisher's media take, down to a
# nearly plastic contact (with the damping of the mid-step velocity, e = 0.05 came out
# 19–23 % low at this step, and e = 0.2 2.5–2.8 % short in time)
DAMPED = (None, 0.05, 0.2, 0.8)


@pytest.mark.parametrize("restitution", DAMPED)
@pytest.mark.parametrize("kind", KINDS)
def test_restitution_at_the_production_time_step(kind, restitution):
    e, e_ref, _, _ = _impact(kind, restitution)
    assert abs(e / e_ref - 1) < TOLERANCE


@pytest.mark.parametrize("restitution", DAMPED)
@pytest.mark.parametrize("kind", KINDS)
def test_damped_contact_time_at_the_production_time_step(kind, restitution):
    """The configured law's contact duration (e = 0.5: 9 % longer than Hertz's elastic
    one) against its continuous solution."""
    _, _, t, t_ref = _impact(kind, restitution)
    assert abs(t / t_ref - 1) < TOLERANCE


@pytest.mark.parametrize("kind", KINDS)
def test_elastic_contact_time_at_the_production_time_step(kind):
    """The same impact at e = 1 against Hertz's contact time: the spring alone."""
    e, _, t, t_ref = _impact(kind, 1.0)
    assert abs(e - 1) < TOLERANCE and abs(t / t_ref - 1) < TOLERANCE


@pytest.mark.parametrize("fraction", [0.8, 1.0])
@pytest.mark.parametrize("restitution", [0.01, 0.1])
@pytest.mark.parametrize("kind", KINDS)
def test_no_impact_gains_energy_at_the_coarsest_time_step(kind, restitution, fraction):
    """At the coarsest steps the configuration allows (``rayleigh_fraction`` up to 1: three
    to six steps a contact), a nearly plastic impact is far from its e, but it rebounds
    slower than it came. The normal dashpot on the predicted velocity is unstable once
    γ_n·dt/m* reaches 1, whatever the stiffness, and is held below it
    (``contact.DAMPING_CAP``): without that, four of these eight came out faster than they
    came in (1.18–1.73 of the approach speed; the dashpot on the mid-step velocity, before,
    three: 1.22, 1.73 and 1.22 at 1.0)."""
    sets = [f"contacts.default.restitution={restitution}"]
    scenario, r, dt, plane = _quick([*sets, f"simulation.rayleigh_fraction={fraction}"])
    eng, _ = collide(kind, V0, dt, radius=r, plane=plane, precision="f32", scenario=scenario)
    assert 0.0 < rebound(kind, eng, plane) / V0 < 1.0


@pytest.mark.parametrize("speed", [1.0, 10.0])
def test_a_nearly_plastic_grain_thrown_at_a_rough_plane_comes_off_rolling(speed):
    """quick.yaml's grain (e = 0.01, μ = 1, no rolling resistance) onto the bowl's steel at
    45° and the default step: it sticks, and leaves rolling at 5/7 of its tangential speed
    (the tangential impulse that makes v_t = ω·r) within 3 % (−0.2 % and −1.3 %). The
    tangential dashpot keeps the mid-step velocity: on the predicted one (its γ_t·dt over
    the contact's tangential mass, 2/7 of m*, is 3.5 times the normal's) this fails at 10
    m/s (tests/helpers/dem.py's softer grain left with 1.33 of that speed and 0.28 of the
    spin)."""
    sets = ["restitution=0.01", "friction=1.0", "rolling_friction=0.0"]
    scenario, r, dt, plane = _quick([f"contacts.default.{s}" for s in sets])
    along = speed / math.sqrt(2.0)
    eng = engine(
        [[0.0, 0.0, r + 1e-6]],
        [[along, 0.0, -along]],
        radius=r,
        planes=[plane],
        dt=dt,
        precision="f32",
        scenario=scenario,
    )
    for _ in range(2000):  # (10 steps at a time, until it is off the plane)
        eng.run(10)
        if views.read(eng.state.x)[0, 2] > r + 1e-5:
            break
    v, w = views.read(eng.state.v)[0], views.read(eng.state.w)[0]
    rolling = 5.0 / 7.0 * along
    assert v[2] > 0.0  # off the plane, upwards
    assert abs(v[0] / rolling - 1) < 0.03, v
    assert abs(w[1] * r / rolling - 1) < 0.03, w


@pytest.mark.parametrize("precision", ["f64", "f32"])
def test_the_contact_laws_scalars_are_in_the_runs_precision(precision):
    """``precision: f64`` is f64 throughout: the law's structs made at import (before the
    run chose its precision) take it for their real members — a contact's overlap, the
    law's moduli, the tangential stiffness, the wall's power. Checked in a kernel: 1 +
    1e-10 summed into each kind of member keeps the 1e-10 in f64 (f32 rounds it away)."""
    import taichi as ti

    from vibrobowl.kernels import runtime
    from vibrobowl.kernels.contact import Contact, History, Law
    from vibrobowl.kernels.walls import Totals

    fp = runtime.init(precision=precision, threads=1)
    for struct, name in ((Contact, "delta"), (Law, "e_star"), (History, "s_t")):
        assert struct.members[name] == fp, (struct, name, struct.members[name])

    @ti.kernel
    def kept() -> ti.types.vector(3, ti.f64):
        still = ti.Vector([0.0, 0.0, 0.0])
        t = Totals(
            force=still, torque=still, works=still, power=1.0, touched=0, lab_f=still, lab_t=still
        )
        h = History(xi=still, m_roll=still, s_t=1.0)
        t.power += 1e-10
        h.s_t += 1e-10
        t.force[0] = 1.0
        t.force[0] += 1e-10
        return ti.Vector([t.power - 1.0, h.s_t - 1.0, t.force[0] - 1.0], ti.f64) * 1e10

    got = kept().to_numpy()
    want = 1.0 if precision == "f64" else 0.0
    assert np.allclose(got, want, atol=1e-5), got


# quick.yaml's scene as a test affords it: 300 grains (quick.yaml: 2 000) and its three
# parts, 0.1 s of settling at most, 0.4 s of vibration measured from 0.1 s (quick.yaml:
# 0.3, 1.0 and 0.4 s); one thread, so that each run is reproducible bit for bit
SCENE = [
    "media.count=300",
    "simulation.settle_time=0.1",
    "simulation.duration=0.4",
    "simulation.measure_from=0.1",
    "simulation.threads=1",
    "simulation.keep_awake=false",
]
SEEDS = (1, 2, 3)
PRECISIONS = ("f32", "f64")
# what is compared: the summary's keys, and the ledger's dissipated energy over the
# vibration by mechanism (J) — the tangential and rolling springs are the f32 histories
OBSERVABLES = (
    "circulation_rate_rad_s",
    "part_shear_cov",
    "energy_balance_error",
    "dissipated_normal_J",
    "dissipated_tangential_J",
    "dissipated_rolling_J",
)
# kinetic + potential + elastic + dissipated + escaped − wall work, ÷ the wall's work, at
# the default step: 2.0 % for 600 grains (docs/run.md), 1.2–1.5 % here in both precisions
BALANCE = 0.02


def _observables(result) -> dict:
    s = result.summary
    normal, tangential, rolling = result.extra["dissipated"][-1]
    return {
        **{k: s[k] for k in OBSERVABLES[:3]},
        "dissipated_normal_J": normal,
        "dissipated_tangential_J": tangential,
        "dissipated_rolling_J": rolling,
        "lost_particles": s["lost_particles"],
        "wall_time_s": s["wall_time_s"],
    }


@pytest.fixture(scope="module")
def bowl_runs():
    """The scene (SCENE) for each seed in each precision, through the run the CLI makes:
    {precision: [observables per seed]}; prints them with each precision's mean and range.

    Measured (2026-12-25, one thread; mean and range over seeds 1–3, the dissipated
    energies over the 0.4 s of vibration):

    ========================  ============================  ============================
    observable                f32                           f64
    ========================  ============================  ============================
    circulation, rad/s        −0.470 (−0.485 – −0.445)      −0.479 (−0.513 – −0.445)
    parts' shear CoV          27.3 (21.3 – 36.0)            30.2 (23.0 – 38.7)
    energy balance error      0.0140 (0.0134 – 0.0144)      0.0144 (0.0142 – 0.0145)
    dissipated, normal, J     0.0863 (0.0844 – 0.0882)      0.0863 (0.0830 – 0.0888)
    dissipated, tangential    0.01765 (0.01658 – 0.01845)   0.01786 (0.01772 – 0.01797)
    dissipated, rolling       0.00506 (0.00484 – 0.00526)   0.00501 (0.00483 – 0.00511)
    ========================  ============================  ============================

    (With the lagging normal dashpot, 2026-12-17: circulation −0.472 and −0.491, shear CoV
    40.7 and 30.7, balance error 0.0131 and 0.0135, dissipated normal 0.0857 and 0.0857 J.)

    Five seeds of each (a probe before this test was written): circulation −0.472
    (sd 0.023) against −0.484 (sd 0.060) rad/s, shear CoV 36.1 (sd 11.5) against 29.6
    (sd 4.3), balance error 0.0132 against 0.0135, dissipated 0.1083 against 0.1088 J:
    every difference within 1.2 standard errors. The parts' CoV is that of a 0.3 s window,
    in which most of their faces meet no grain (docs/maps.md: over 10 even in quick.yaml's
    0.6 s).
    """
    runs = {p: [] for p in PRECISIONS}
    for p in PRECISIONS:
        for seed in SEEDS:
            sets = [*SCENE, f"simulation.precision={p}", f"simulation.seed={seed}"]
            runs[p].append(_observables(run(config.load(QUICK, sets))))
    for key in (*OBSERVABLES, "wall_time_s"):
        line = [f"{key:24s}"]
        for p in PRECISIONS:
            v = np.array([r[key] for r in runs[p]])
            line.append(
                f"{p} {v.mean():.4g} (range {np.ptp(v):.3g}: {v.min():.4g} – {v.max():.4g})"
            )
        print(" | ".join(line))
    return runs


@pytest.mark.slow
def test_the_energy_ledger_closes_in_both_precisions(bowl_runs):
    for p in PRECISIONS:
        for seed, r in zip(SEEDS, bowl_runs[p]):
            assert r["lost_particles"] == 0, (p, seed)
            assert r["energy_balance_error"] < BALANCE, (p, seed, r["energy_balance_error"])


@pytest.mark.slow
@pytest.mark.parametrize("key", OBSERVABLES)
def test_the_precisions_agree_within_the_seed_spread(bowl_runs, key):
    """|mean over the f32 seeds − mean over the f64 seeds| ≤ range of the f32 seeds + range
    of the f64 seeds.

    The seeds' spread is the physics' own scatter (the fill's draws; the bed is chaotic),
    so it is the yardstick a precision's effect must stay within. Why this criterion: for
    3 + 3 seeds drawn from one normal distribution it fails with probability 1.2 %
    (Monte Carlo), so the six comparisons together fail about 7 % of the time when a change
    elsewhere redraws every trajectory without changing the physics; and it fails two
    times in three when the precision shifts the mean by 4 standard deviations of one seed
    (86 % at 5). The larger of the two ranges alone would fail 5 % a comparison, a
    quarter of the time for the six; 2 × the difference's standard error 12 % a comparison.
    The range over all six runs would not do: two means always lie within it.

    What it can see, then, is a shift of about four seeds' standard deviations — by the
    probe's (five seeds, f32 and f64): 0.09–0.24 rad/s of circulation (20–50 %), 2–9 % of
    the normal and 6–13 % of the rolling dissipation, 10–35 % of the tangential, 8–25 % of
    the balance error, and only a change of 60–130 % of the parts' shear CoV, which in so
    short a window scatters by 15–30 % (one standard deviation) from seed to seed.
    """
    a, b = (np.array([r[key] for r in bowl_runs[p]]) for p in PRECISIONS)
    gap, spread = abs(a.mean() - b.mean()), np.ptp(a) + np.ptp(b)
    assert gap <= spread, f"{key}: f32 {a}, f64 {b}: |Δ mean| {gap:.3g} > {spread:.3g}"
