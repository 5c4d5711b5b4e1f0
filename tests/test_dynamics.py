"""The 6-DOF + drive model against the seed paper (Table 3) and against theory."""

import math

import numpy as np
import pytest

from helpers import fd
from vibrobowl import config
from vibrobowl.dynamics import MachineModel, solve_startup, steady_state
from vibrobowl.dynamics.rotation import angular_velocity, rotation_matrix
from vibrobowl.dynamics.study import run_study
from vibrobowl.dynamics.trajectory import mean_radius_point, point_amplitude
from vibrobowl.errors import ModelError

# Table 3 of the seed paper, mm: γ → (A_x1, A_y1, A_z1)
TABLE3 = {
    0: (1.5, 1.5, 0.0),
    20: (1.47, 1.47, 0.81),
    90: (1.06, 1.06, 3.41),
    120: (0.75, 1.75, 4.18),
    180: (0.04, 0.0, 4.82),
    270: (1.06, 1.06, 3.41),
}


@pytest.fixture(scope="module")
def study(paper):
    return {r.gamma_deg: r for r in run_study(paper, list(TABLE3))}


@pytest.fixture(scope="module")
def startup90(paper):
    model = MachineModel.from_config(paper.machine, 90.0)
    return model, solve_startup(model, 2.0)


# Every entry but A_y1 at 120°, which Table 3 prints as 1.75 mm against its own x/y
# symmetry; test_table3_120_is_symmetric checks what the model gives there.
ENTRIES = [(g, a) for g in TABLE3 for a in range(3) if (g, a) != (120, 1)]


@pytest.mark.parametrize("gamma,axis", ENTRIES, ids=[f"{g}deg-A_{'xyz'[a]}1" for g, a in ENTRIES])
def test_table3(study, gamma, axis):
    model_mm = study[float(gamma)].point_amplitude[axis] * 1e3
    paper_mm = TABLE3[gamma][axis]
    if paper_mm < 0.1:
        assert abs(model_mm - paper_mm) < 0.05
    else:
        assert abs(model_mm - paper_mm) / paper_mm < 0.05


def test_table3_120_is_symmetric(study):
    a = study[120.0].point_amplitude * 1e3
    assert a[1] == pytest.approx(a[0], rel=1e-3)  # ≈ 0.77 mm, as Table 3's A_x1 = 0.75
    assert abs(a[0] - 0.75) / 0.75 < 0.05


def test_rotating_force_alone_matches_single_dof_theory(study, paper):
    """γ = 0: no moment; x and y answer like one mass-spring-damper to the rotating force."""
    r = study[0.0]
    w = r.steady.shaft_speed
    m, k, c = paper.machine.mass, 47261, 325
    amp = 2 * 0.3 * 0.03 * w**2 / math.hypot(k - m * w**2, c * w)
    np.testing.assert_allclose(r.steady.amplitude[:2], amp, rtol=1e-12)
    np.testing.assert_allclose(r.cm_amplitude[:2], amp, rtol=1e-5)  # sampled over a period
    assert np.all(r.tilt_amplitude < 1e-12)


def test_gamma_180_second_order_x_and_z(study, paper):
    """γ = 180°: pure rocking by Θ; the point on R_t moves R_t·sin Θ up and R_t·(1 − cos Θ)/2
    radially (half peak-to-peak) — the second-order A_x1 ≈ 0.04 mm of Table 3."""
    r = study[180.0]
    theta = r.tilt_amplitude[1]
    rt = paper.bowl.mean_radius
    assert r.point_amplitude[0] == pytest.approx(rt * (1 - math.cos(theta)) / 2, rel=1e-4)
    assert r.point_amplitude[2] == pytest.approx(rt * math.sin(theta), rel=1e-4)
    assert r.point_amplitude[1] < 1e-9


def test_gamma_90_and_270_tilt_the_orbit_opposite_ways(study, paper):
    """The paper's Fig. 6e/6f: same amplitudes, opposite inclination of the elliptical orbit."""
    pt = mean_radius_point(paper.bowl.mean_radius)
    corr = []
    for g in (90.0, 270.0):
        m = study[g].steady
        t = np.linspace(0, m.period, 400, endpoint=False)
        p = m.point(t, pt) - pt
        corr.append(np.mean(p[:, 0] * p[:, 2]))
    assert np.allclose(study[90.0].point_amplitude, study[270.0].point_amplitude, rtol=1e-9)
    assert corr[0] * corr[1] < 0 and abs(corr[0] + corr[1]) < 1e-3 * abs(corr[0])


def _dissipated(steady, damping):
    """Σ ½·c_j·Ω²·|Q_j|², W: the mean power the bowl's dampers take, per coordinate."""
    return 0.5 * np.asarray(damping) * steady.shaft_speed**2 * steady.amplitude**2


def _drive_losses(w):
    return 0.001 * w + 0.004 * 0.3 * 0.03 * w**2 * 0.02 / 2  # c_α·Ω + M_b (eq. 7)


@pytest.mark.parametrize("gamma", [20.0, 90.0, 180.0])
def test_steady_speed_balances_motor_and_load(paper, study, gamma):
    """The paper's eq. (6): the shaft pays for the x, y damping only (not the rocking)."""
    model = MachineModel.from_config(paper.machine, gamma)
    steady = study[gamma].steady
    w = steady.shaft_speed
    assert 0 < (150 - w) / 150 < 0.02  # just below synchronous, far below s_m = 0.15
    p = _dissipated(steady, [325, 325, 256, 5, 5, 5])
    assert model.motor_torque(w) == pytest.approx(_drive_losses(w) + p[:2].sum() / w, rel=1e-8)


@pytest.mark.parametrize("gamma", [20.0, 90.0, 180.0])
def test_tilt_reaction_closes_the_drive_energy_balance(paper_path, gamma):
    """With the rocking's reaction the mean shaft power equals all the bowl dissipates."""
    s = config.load(paper_path, ["machine.drive.tilt_reaction=true"])
    model = MachineModel.from_config(s.machine, gamma)
    steady = steady_state(model)
    w = steady.shaft_speed
    assert 0 < (150 - w) / 150 < 0.05
    p = _dissipated(steady, [325, 325, 256, 5, 5, 5])
    assert model.motor_torque(w) == pytest.approx(_drive_losses(w) + p.sum() / w, rel=1e-8)


def test_startup_passes_resonances_and_settles(startup90, paper):
    model, h = startup90
    steady = steady_state(model)
    speed = h.shaft_speed
    # starts from rest and ends at the steady speed
    assert speed[0] == 0.0
    assert speed[-1] == pytest.approx(steady.shaft_speed, rel=1e-6)
    # crosses the band of natural frequencies (7.4–15.5 Hz) on the way up, in well under 1 s
    t_in = h.time[np.argmax(speed > 2 * np.pi * 7.0)]
    t_out = h.time[np.argmax(speed > 2 * np.pi * 16.0)]
    assert 0 < t_in < t_out < 0.5
    # the passage through resonance shows as a transient larger than the steady amplitude
    steady_x = steady.amplitude[0]
    assert np.abs(h.q[h.time < 0.5, 0]).max() > 1.3 * steady_x
    # after the transient dies the ODE's motion is the harmonic steady state
    late = h.time > 1.5
    assert np.abs(h.q[late, 0]).max() == pytest.approx(steady_x, rel=2e-3)
    pt = mean_radius_point(paper.bowl.mean_radius)
    t = h.time[-1] - steady.period + np.linspace(0, steady.period, 512, endpoint=False)
    np.testing.assert_allclose(
        point_amplitude(h.motion, pt, t), point_amplitude(steady, pt), rtol=2e-3
    )


def test_motor_torque_peaks_at_breakdown_slip(paper):
    model = MachineModel.from_config(paper.machine)
    m_max = 2.2 * 180 / 150
    assert model.motor_torque(150 * (1 - 0.15)) == pytest.approx(m_max, rel=1e-12)
    assert model.motor_torque(150.0) == 0.0
    assert model.motor_torque(0.0) == pytest.approx(2 * m_max * 0.15 / (0.15**2 + 1), rel=1e-12)


@pytest.mark.parametrize("kind", ["steady", "startup"])
def test_velocities_are_time_derivatives_of_the_pose(startup90, kind):
    model, h = startup90
    motion = steady_state(model) if kind == "steady" else h.motion
    t = np.array([0.0137, 0.2, 0.731, 1.5]) if kind == "steady" else np.array([0.12, 0.25, 1.3])
    rb = np.array([0.135, 0.02, -0.03])
    np.testing.assert_allclose(
        motion.velocity(t), fd(lambda s: motion.pose(s)[0], t), rtol=1e-5, atol=1e-9
    )
    rot = motion.pose(t)[1]
    rdot = fd(lambda s: motion.pose(s)[1], t)
    skew = rdot @ np.swapaxes(rot, -1, -2)
    w_fd = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
    np.testing.assert_allclose(motion.angular_velocity(t), w_fd, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(
        motion.point_velocity(t, rb), fd(lambda s: motion.point(s, rb), t), rtol=1e-5, atol=1e-9
    )


def test_rotation_order_is_rz_ry_rx():
    f, t, p = 0.3, -0.2, 0.5
    rx = np.array([[1, 0, 0], [0, math.cos(f), -math.sin(f)], [0, math.sin(f), math.cos(f)]])
    ry = np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
    rz = np.array([[math.cos(p), -math.sin(p), 0], [math.sin(p), math.cos(p), 0], [0, 0, 1]])
    np.testing.assert_allclose(rotation_matrix(np.array([f, t, p])), rz @ ry @ rx, atol=1e-15)
    # and the angular velocity of a pure ψ rotation is ψ̇ about z
    np.testing.assert_allclose(
        angular_velocity(np.array([0, 0, p]), np.array([0, 0, 2.0])), [0, 0, 2.0]
    )


def test_physical_moment_convention_halves_the_rocking(paper_path):
    paper = config.load(paper_path)
    half = config.load(paper_path, ["machine.unbalance.moment_convention=physical"])
    a = steady_state(MachineModel.from_config(paper.machine, 180.0)).amplitude
    b = steady_state(MachineModel.from_config(half.machine, 180.0)).amplitude
    # nearly half: the steady speed (hence the excitation) shifts a little with the load
    assert b[4] / a[4] == pytest.approx(0.5, rel=0.01)


def test_weak_motor_is_a_clear_error(paper_path):
    s = config.load(paper_path, ["machine.drive.rated_power=0.5"])
    with pytest.raises(ModelError, match="cannot reach a steady speed"):
        steady_state(MachineModel.from_config(s.machine))


def test_startup_with_tilt_reaction_reaches_its_steady_state(paper_path):
    s = config.load(paper_path, ["machine.drive.tilt_reaction=true"])
    model = MachineModel.from_config(s.machine, 120.0)
    h = solve_startup(model, 1.5)
    assert h.shaft_speed[-1] == pytest.approx(steady_state(model).shaft_speed, rel=1e-6)


def test_frames_and_held_motion(startup90):
    from vibrobowl.dynamics import HeldMotion

    model, _ = startup90
    motion = steady_state(model)
    t = np.array([0.01, 0.3])
    c, rot, v, w = motion.frames(t)
    np.testing.assert_array_equal(c, motion.pose(t)[0])
    np.testing.assert_array_equal(rot, motion.pose(t)[1])
    np.testing.assert_array_equal(v, motion.velocity(t))
    np.testing.assert_array_equal(w, motion.angular_velocity(t))
    held = HeldMotion.at(motion, 0.01)
    hc, hrot, hv, hw = held.frames(t)
    np.testing.assert_array_equal(hc, np.broadcast_to(c[0], (2, 3)))
    np.testing.assert_array_equal(hrot, np.broadcast_to(rot[0], (2, 3, 3)))
    assert not hv.any() and not hw.any()
    rest = HeldMotion().frames(0.5)
    np.testing.assert_array_equal(rest[1], np.eye(3))


def test_startup_mode_gives_the_run_up_as_the_dem_motion(paper_path):
    from vibrobowl import config
    from vibrobowl.dynamics import StartupMotion, solve

    scenario = config.load(paper_path, ["motion.mode=startup", "motion.startup_time=0.3"])
    motion = solve(scenario)
    assert isinstance(motion, StartupMotion)
    c, rot, v, w = motion.frames(np.array([0.0, 0.15, 0.3]))
    np.testing.assert_allclose(c[0], 0.0, atol=1e-12)  # from rest
    np.testing.assert_allclose(rot[0], np.eye(3), atol=1e-12)
    assert np.abs(c[1:]).max() > 1e-4  # and moving by 0.15 s
    with pytest.raises(ValueError, match="motion.startup_time"):
        motion.frames(0.31)
