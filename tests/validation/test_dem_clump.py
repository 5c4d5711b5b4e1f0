"""Rigid clumps of spheres (finger parts) against rigid-body mechanics: free rotation
(Euler's equations, the intermediate-axis instability), impacts, resting on a plane."""

import math

import numpy as np
import pytest
import trimesh
from scipy.integrate import solve_ivp

from helpers.dem import FLOOR, clump_engine
from vibrobowl.dem.model import ClumpSpec
from vibrobowl.dem.state import quaternion_matrix
from vibrobowl.geometry.parts import template
from vibrobowl.kernels import views


def clumps_in_use(eng, field):
    """A per-clump field's rows of the clumps in use (a model may have more rows: one made
    with more, handed out again by the pool)."""
    return views.read(field)[: eng.model.n_clumps]


def body_omega(eng):
    rot = quaternion_matrix(clumps_in_use(eng, eng.state.clump_q))
    return np.einsum("kji,kj->ki", rot, clumps_in_use(eng, eng.state.clump_w))


def lab_momentum(eng):
    """Total linear and angular momentum (about the origin) of the clumps, from their
    velocities, angular velocities and orientations (L = R I Rᵀ ω + X × M V)."""
    m, s = eng.model, eng.state
    mass = m.clump_mass_np[:, None]
    x, v = clumps_in_use(eng, s.clump_x), clumps_in_use(eng, s.clump_v)
    rot = quaternion_matrix(clumps_in_use(eng, s.clump_q))
    inertia = clumps_in_use(eng, m.clump_inertia)
    spin = np.einsum("kij,kj,klj,kl->ki", rot, inertia, rot, clumps_in_use(eng, s.clump_w))
    return (mass * v).sum(axis=0), (spin + np.cross(x, mass * v)).sum(axis=0)


def _brick():
    """Five overlapping members (they must not push each other apart) and distinct
    principal moments I1 < I2 < I3."""
    offsets = np.array([[0.008, 0, 0], [-0.008, 0, 0], [0, 0.004, 0], [0, -0.004, 0], [0, 0, 0]])
    return ClumpSpec(
        offsets, np.full(5, 0.004), 0.02, np.array([1.0e-7, 2.0e-7, 3.0e-7]), "ceramic"
    )


@pytest.mark.slow
def test_free_tumbling_conserves_momentum_and_energy_and_flips_about_the_middle_axis():
    """Three bricks spun about their minor, intermediate and major axes, each with a 0.1 %
    perturbation, 1e5 steps: energy and angular momentum kept to 1e-4; the spins about the
    minor and major axes stay, the intermediate one flips (Dzhanibekov) when Euler's
    equations say it does."""
    spec = _brick()
    inertia = spec.inertia
    w0 = 10.0  # rad/s
    eps = 1e-3 * w0
    spins = np.array([[w0, eps, eps], [eps, w0, eps], [eps, eps, w0]])
    x = np.array([[-0.1, 0, 0], [0, 0, 0], [0.1, 0, 0]])
    q = np.tile([1.0, 0, 0, 0], (3, 1))
    dt = 2e-5  # ω·dt = 2e-4 rad
    eng = clump_engine([spec] * 3, x, q, w=spins, dt=dt)
    e0 = eng.energies()["kinetic"]
    p0, l0 = lab_momentum(eng)
    block, blocks = 250, 400  # 1e5 steps, 2 s (~3 turns)
    omega, energy, momentum = [], [], []
    for _ in range(blocks):
        eng.run(block)
        omega.append(body_omega(eng))
        energy.append(eng.energies()["kinetic"])
        momentum.append(lab_momentum(eng)[1])
    assert eng.steps == 100_000
    omega = np.array(omega)
    assert np.max(np.abs(np.array(energy) / e0 - 1.0)) < 1e-4
    assert np.max(np.linalg.norm(np.array(momentum) - l0, axis=1)) / np.linalg.norm(l0) < 1e-4
    # stable spins about the minor and major axes
    assert np.min(omega[:, 0, 0]) > 0.99 * w0
    assert np.min(omega[:, 2, 2]) > 0.99 * w0
    # the intermediate axis: its spin reverses; the first reversal when Euler's equations
    # put it (their solution to 1e-10)

    def euler(_, om):
        i1, i2, i3 = inertia
        return [
            (i2 - i3) / i1 * om[1] * om[2],
            (i3 - i1) / i2 * om[2] * om[0],
            (i1 - i2) / i3 * om[0] * om[1],
        ]

    t = dt * block * np.arange(1, blocks + 1)
    ref = solve_ivp(euler, (0, t[-1]), spins[1], t_eval=t, rtol=1e-10, atol=1e-12).y[1]
    assert np.min(omega[:, 1, 1]) < -0.99 * w0

    def first_reversal(series):
        k = int(np.argmax(series < 0))
        return t[k - 1] + (t[k] - t[k - 1]) * series[k - 1] / (series[k - 1] - series[k])

    t_ref = first_reversal(ref)
    assert 0.2 < t_ref < 1.5  # the set-up shows it inside the run
    assert abs(first_reversal(omega[:, 1, 1]) - t_ref) < 0.01 * t_ref


def test_clump_collision_conserves_momentum_and_closes_the_ledger():
    """Two bricks collide off-centre and spinning, with friction and damping: linear and
    angular momentum about the origin kept to 1e-9, energy ledger to 1e-3 of the kinetic."""
    spec = _brick()
    x = [[-0.012, 0.003, 0.0], [0.012, -0.002, 0.001]]
    q = [[1.0, 0, 0, 0], [math.cos(0.4), 0, 0, math.sin(0.4)]]
    v = [[0.4, 0, 0], [-0.3, 0.05, 0]]
    w = [[0, 0, 3.0], [1.0, 0, -2.0]]
    eng = clump_engine([spec, spec], x, q, v, w, dt=2e-6, restitution=0.5, friction=0.4)
    p0, l0 = lab_momentum(eng)
    e0 = eng.energies()
    eng.run(20000)  # 40 ms: in contact and apart again
    p1, l1 = lab_momentum(eng)
    e1 = eng.energies()
    dissipated = e1["normal"] + e1["tangential"]
    assert dissipated > 0.05 * e0["kinetic"]  # they did collide
    assert e1["elastic"] == 0.0  # and separated
    assert np.linalg.norm(p1 - p0) < 1e-9 * np.linalg.norm(p0)
    assert np.linalg.norm(l1 - l0) < 1e-9 * np.linalg.norm(l0)
    assert abs(e1["total"] - e0["total"]) < 1e-3 * e0["kinetic"]


def _capsule(radius=0.005, length=0.03):
    mesh = trimesh.creation.capsule(height=length - 2 * radius, radius=radius, count=[32, 32])
    return template(mesh, 1010.0, 64, 0.1e-3)


@pytest.fixture(scope="module")
def capsule():
    return _capsule()


def _spec(part):
    return ClumpSpec(part.centers, part.radii, part.mass, part.inertia, "ceramic")


@pytest.mark.slow
def test_capsule_rebounds_on_end_with_the_pair_restitution(capsule):
    """A capsule falling on its end, axis vertical, onto a plane: one member hits, right
    below the centre of mass; it leaves at e times its impact speed (e = 0.5, as a sphere
    does, test_dem_contact), hardly spinning (the fill's lowest member sits a fraction of a
    millimetre off the axis)."""
    long_axis = 0  # the smallest moment: along the capsule
    # turn body axis 0 onto lab z: a rotation of −90° about y
    q = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]
    rot = quaternion_matrix(np.array(q))
    lowest = np.min((capsule.centers @ rot.T)[:, 2] - capsule.radii)
    assert abs(rot[:, long_axis] @ [0, 0, 1]) > 0.999
    v0 = 0.5
    eng = clump_engine(
        [_spec(capsule)],
        [[0, 0, -lowest + 1e-6]],
        [q],
        [[0, 0, -v0]],
        planes=[FLOOR],
        dt=2e-6,
        restitution=0.5,
        friction=0.3,
    )
    eng.run(5000)
    v = views.read(eng.state.clump_v)[0]
    assert eng.energies()["elastic"] == 0.0  # left the floor
    assert abs(v[2] / v0 - 0.5) < 0.02 * 0.5
    spin = np.linalg.norm(views.read(eng.state.clump_w)[0])
    assert spin * 0.015 < 0.02 * 0.5 * v0  # the ends move < 2 % of the rebound speed


@pytest.mark.slow
def test_capsule_settles_lying_on_a_plane(capsule):
    """Dropped tilted 30° from the vertical onto a rough plane under gravity, a capsule tips
    over and comes to rest lying: axis horizontal, centre of mass one radius up, and it stays
    there."""
    tilt = math.radians(60.0)  # body axis 0 (the long one) 30° from the vertical
    q = [math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0]
    eng = clump_engine(
        [_spec(capsule)],
        [[0, 0, 0.02]],
        [q],
        planes=[FLOOR],
        gravity=(0, 0, -9.81),
        dt=2e-5,
        restitution=0.3,
        friction=0.5,
        rolling=0.05,
        model="epsd2",
    )
    eng.run(40_000)  # 0.8 s
    x0 = views.read(eng.state.clump_x)[0].copy()
    eng.run(10_000)
    x1 = views.read(eng.state.clump_x)[0]
    rot = quaternion_matrix(views.read(eng.state.clump_q)[0])
    axis = rot[:, 0]
    assert abs(axis[2]) < math.sin(math.radians(1.0))  # lying flat
    radius = 0.005
    assert abs(x1[2] - radius) < 0.02 * radius  # on its side (members within 0.1 mm)
    weight = capsule.mass * 9.81 * radius
    assert eng.energies()["kinetic"] < 1e-6 * weight
    assert np.linalg.norm(x1 - x0) < 1e-3 * radius  # and stays
