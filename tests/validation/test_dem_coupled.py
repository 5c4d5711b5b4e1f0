"""The machine advanced with the DEM (``motion.mode: coupled``): an empty bowl follows the
machine's ODE, a stuck charge moves with the bowl as one rigid body, the suspension sags
under the charge, momentum and energy balance."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import PAPER
from helpers.dem import taichi_program
from vibrobowl import config, simulate
from vibrobowl.dem.engine import Engine
from vibrobowl.dem.machine import MODE_DRIVE, MODE_FREE, Machine, sagged_pose
from vibrobowl.dem.setup import media_in_bowl
from vibrobowl.dynamics import MachineModel, solve_startup, steady_state
from vibrobowl.kernels import views


def _scenario(*sets):
    return config.load(PAPER, ["simulation.threads=0", "parts=[]", *sets])


@pytest.fixture(scope="module")
def empty():
    """A coupled engine whose one grain is parked far outside the bowl (no contact), dt =
    5e-5 s, one compile for the module's empty-bowl tests: ``empty(scenario, q, qd,
    shaft)`` loads the scenario's machine, sets the state and returns (engine, model)."""
    scenario = _scenario("simulation.threads=1")
    model, state, _, _ = media_in_bowl(scenario, count=1)
    parked = np.array([[0.6, 0.0, -0.3]])
    state.set(parked)
    machine = Machine(MachineModel.from_config(scenario.machine))
    eng = Engine(model, state, 5e-5, machine=machine)
    program = taichi_program()

    def start(scenario, q, qd, shaft):
        assert taichi_program() is program  # (the engine's fields are still alive)
        mm = MachineModel.from_config(scenario.machine)
        machine.load(mm)
        state.set(parked, np.zeros((1, 3)), np.zeros((1, 3)))
        state.steps, state.time_origin = 0, 0.0
        eng.set_machine(q, qd, shaft, MODE_FREE | MODE_DRIVE)
        eng.record(4)
        eng.history()  # (what an earlier test left)
        return eng, mm

    return start


def _relative_error(rows, reference):
    """Largest |coupled − reference| of each coordinate ÷ its largest |reference| (6,)."""
    err = np.abs(rows[:, 1:7] - reference[:, :6]).max(axis=0)
    scale = np.abs(reference[:, :6]).max(axis=0)
    return np.where(scale > 0, err / np.where(scale > 0, scale, 1.0), err)


@pytest.mark.parametrize("gamma", [90, 180])
def test_an_empty_bowl_follows_the_steady_state(empty, gamma):
    """From the unloaded steady state at t = 0, with no charge, the coupled machine stays
    on the machine's ODE (DOP853 from the same state, rtol 1e-11) to 1e-8 of each
    amplitude over 0.3 s — and at γ = 90° on the harmonic steady state itself. (The issue
    asks 1e-6; 4e-11 is reached, and an f32 time step in the machine's step, once, gave
    5e-7: the tighter bound catches that.)"""
    scenario = _scenario(f"machine.unbalance.separation_deg={gamma}")
    steady = steady_state(MachineModel.from_config(scenario.machine))
    q0, qd0 = steady.coordinates(0.0)
    eng, mm = empty(scenario, q0, qd0, (0.0, steady.shaft_speed))
    eng.run(int(round(0.3 / eng.dt)))
    rows = eng.history()
    y0 = np.concatenate([q0, qd0, [0.0, steady.shaft_speed]])
    sol = solve_ivp(
        mm.rhs, (0, rows[-1, 0]), y0, method="DOP853", rtol=1e-11, atol=1e-14, dense_output=True
    )
    reference = sol.sol(rows[:, 0]).T
    assert _relative_error(rows, reference).max() < 1e-8
    assert np.abs(rows[:, 14] - reference[:, 13]).max() < 1e-8 * steady.shaft_speed
    if gamma == 90:  # (a circular orbit: the shaft's load is constant, so is its speed)
        q, _ = steady.coordinates(rows[:, 0])
        assert _relative_error(rows, q).max() < 1e-8


def test_an_empty_bowl_runs_up_as_the_startup(empty):
    """From rest, the coupled run-up equals ``motion.mode: startup``'s solution (DOP853,
    rtol 1e-10) to 1e-8 of each coordinate's largest value over 0.5 s (3e-11 reached)."""
    scenario = _scenario()
    eng, mm = empty(scenario, np.zeros(6), np.zeros(6), (0.0, 0.0))
    eng.run(int(round(0.5 / eng.dt)))
    rows = eng.history()
    startup = solve_startup(mm, rows[-1, 0] + 1e-3, rtol=1e-10).motion
    reference = startup.state(rows[:, 0])
    err = _relative_error(rows, reference)
    assert err[[0, 1, 3, 4]].max() < 1e-8  # (z and ψ are not excited: both stay 0)
    assert np.abs(rows[:, 14] - reference[:, 13]).max() < 1e-8 * mm.synchronous_speed


@pytest.mark.slow
def test_a_stuck_charge_moves_with_the_bowl_as_one_rigid_body():
    """γ = 0 (a rotating force, no moment) with a small unbalance, so the bowl's peak
    acceleration is about 0.2 g and a bed of 1 kg of grains rides with it: the bowl's
    amplitude is that of a rigid body of mass m + M_c under the same force,
    |F| / |k − (m + M_c)·Ω² + i·c·Ω| at the run's shaft speed Ω, within 3 % — where the
    unloaded amplitude is 9 % larger. The charge's weight is carried by the bowl."""
    scenario = _scenario(
        "motion.mode=coupled",
        "motion.start=steady",
        "machine.unbalance.separation_deg=0",
        "machine.unbalance.mass=0.02",
        "media.radius=0.005",
        "media.count=760",
        "contacts.default.friction=0.8",
        "simulation.settle_time=0.3",
        "simulation.duration=0.6",
        "simulation.measure_from=0.35",
    )
    result = simulate.run(scenario)
    s = result.summary
    mass = scenario.machine.mass
    assert 0.95 < s.charge_mass_kg < 1.05
    mm = MachineModel.from_config(scenario.machine)
    w = s.shaft_speed_rad_s
    force = 2 * mm.static_moment * w**2  # eqs. (8)–(9) at γ = 0
    k, c = mm.stiffness[0], mm.damping[0]
    rigid = force / abs(k - (mass + s.charge_mass_kg) * w**2 + 1j * c * w)
    empty = force / abs(k - mass * w**2 + 1j * c * w)
    assert empty > 1.08 * rigid  # (the test can tell the two apart)
    peak = 1e-3 * s.bowl_amplitude_mm["x"] * w**2
    assert peak < 0.3 * 9.81
    for axis in "xy":
        assert s.bowl_amplitude_mm[axis] * 1e-3 == pytest.approx(rigid, rel=0.03)
    window = result.machine["time"] >= scenario.simulation.measure_from
    weight = result.machine["wall_force"][window, 2].mean()
    assert weight == pytest.approx(-s.charge_mass_kg * 9.81, rel=0.02)
    assert s.lost_particles == 0


def _charge_momentum(eng):
    m = eng.model
    p = np.sum(m.mass_np[: m.n_grains, None] * eng.grain_velocities(), axis=0)
    if m.n_clumps:
        p += np.sum(m.clump_mass_np[:, None] * views.read(eng.state.clump_v)[: m.n_clumps], axis=0)
    return p


def _charge(scenario, count=300):
    """``count`` grains settled on the bowl, coupled, the bowl free and the drive off."""
    model, state, dt, _ = media_in_bowl(scenario, count=count)
    mm = MachineModel.from_config(scenario.machine)
    machine = Machine(mm)
    mass = float(model.mass_np.sum() + np.sum(model.clump_mass_np))
    q = sagged_pose(None, mass, mm.stiffness[2], scenario.machine.gravity)
    Machine.set_state(state, q, np.zeros(6), (0.0, 0.0), MODE_FREE)
    # the charge was placed in the bowl at rest: lower it with the bowl
    state.set(views.read(state.x)[: model.n] + [0.0, 0.0, q[2]])
    return Engine(model, state, dt, machine=machine), mm, mass


@pytest.mark.slow
def test_the_suspension_sags_under_the_charge_and_momentum_is_balanced():
    """A charge settled on the free bowl: the bowl sits M_c·g/k_z lower (1 %), carried by
    the contacts alone. Then, the drive on for 0.1 s (f64), the momentum of bowl and
    charge together changes by the impulses of the springs, dampers and unbalances (the
    machine's ledger) and of gravity on the charge only: to 1e-6 of those impulses."""
    scenario = _scenario(
        "simulation.precision=f64", "contacts.default.friction=0.5", "media.radius=0.004"
    )
    eng, mm, mass = _charge(scenario, count=400)
    for _ in range(20):  # settle (the bowl too), at most 0.6 s
        eng.run(int(0.03 / eng.dt))
        if (
            np.abs(views.read(eng.state.bowl_qd)).max() < 1e-5
            and eng.translational_kinetic() < 1e-9
        ):
            break
    q = Machine.read(eng.state)["q"]
    assert q[2] == pytest.approx(-mass * 9.81 / mm.stiffness[2], rel=0.01)
    assert eng.wall_force()[2] == pytest.approx(-mass * 9.81, rel=0.01)

    eng.set_machine(mode=MODE_FREE | MODE_DRIVE)
    before = Machine.read(eng.state)
    p0 = _charge_momentum(eng) + mm.mass[:3] * before["qd"][:3]
    t0 = eng.time
    eng.run(int(round(0.1 / eng.dt)))
    after = Machine.read(eng.state)
    assert eng.lost == 0
    p1 = _charge_momentum(eng) + mm.mass[:3] * after["qd"][:3]
    impulse = after["ledger"][4:7] - before["ledger"][4:7]
    gravity = np.array([0.0, 0.0, -mass * 9.81 * (eng.time - t0)])
    scale = np.abs(impulse).max() + np.abs(gravity).max()
    assert np.abs(p1 - p0 - impulse - gravity).max() < 1e-6 * scale
    # (and the charge's own momentum did change: the bowl pushed it about)
    assert np.abs(_charge_momentum(eng)).max() > 1e-4 * scale
    # the force and moment the bowl feels are what the wall puts on the charge, reversed
    # (the pairs' forces and torques cancel in these sums)
    st = eng.state
    f, tau, x = views.read(st.f), views.read(st.tau), views.read(st.x)
    c, _ = eng.bowl_pose()
    expected = -np.concatenate([f.sum(axis=0), (np.cross(x - c, f) + tau).sum(axis=0)])
    np.testing.assert_allclose(eng.wall_force(), expected, atol=1e-9 * np.abs(expected).max())


@pytest.mark.slow
def test_energy_of_bowl_and_charge_balances_over_a_second():
    """Coupled, driven, rayleigh_fraction 0.1, 1 s: the unbalances' work − the suspension's
    dissipation − the contacts' dissipation = Δ(the bowl's kinetic and spring energy + the
    charge's kinetic, potential and elastic energy), within 1 % of the drive's work — and
    within 2 % of the charge's own exchange (the work the bowl did on it and the charge's
    dissipation), which is what the coupling adds and where an error in the charge's
    moment on the bowl shows (the drive's work is mostly the suspension's dissipation)."""
    scenario = _scenario("simulation.rayleigh_fraction=0.1", "media.radius=0.005")
    eng, mm, _ = _charge(scenario, count=250)
    eng.run(int(0.2 / eng.dt))  # settle on the free bowl
    eng.set_machine(mode=MODE_FREE | MODE_DRIVE)
    machine = eng.machine

    def totals():
        e, b = eng.energies(), machine.energy(eng.state)
        stored = b["bowl_kinetic"] + b["bowl_spring"] + e["kinetic"] + e["potential"]
        stored += e["elastic"]
        dissipated = e["normal"] + e["tangential"] + e["rolling"]
        return stored, dissipated, b["excitation"], b["suspension"], b["charge"]

    s0, d0, w0, c0, q0 = totals()
    eng.run(int(round(1.0 / eng.dt)))
    s1, d1, w1, c1, q1 = totals()
    assert eng.lost == 0
    drive = w1 - w0
    residual = drive - (c1 - c0) - (d1 - d0) - (s1 - s0)
    assert abs(residual) < 0.01 * drive
    exchange = abs(q1 - q0) + (d1 - d0)
    assert exchange > 1e-3 * drive  # (the charge took part)
    assert abs(residual) < 0.02 * exchange
