"""Grains in the moving bowl: the wall's velocity, a bed at rest, the paper's vibration,
escapes over the rim and penetrations of the wall."""

import math

import numpy as np
import pytest

from helpers import PAPER, fd
from helpers.dem import R, engine, floor_mesh, taichi_program
from vibrobowl import config
from vibrobowl.dem.engine import Engine
from vibrobowl.dem.setup import media_in_bowl
from vibrobowl.dem.state import State
from vibrobowl.dynamics import HarmonicMotion, HeldMotion, solve
from vibrobowl.errors import ModelError
from vibrobowl.kernels import views
from vibrobowl.kernels.status import STATUS_ESCAPED, STATUS_IN


@pytest.mark.slow
def test_wall_velocity_seen_by_a_grain_is_the_pose_derivative():
    """A grain rolling without slip on a floor that translates and turns: its contact point
    moves with the wall, whose velocity there is d/dt of the pose (finite differences of
    BowlMotion.point), not anything the engine computes itself."""
    omega = 2 * math.pi * 5.0
    amp = np.array([5e-4, 3e-4, 0.0, 0.0, 0.0, 0.02])  # x, y (m) and ψ (rad)
    motion = HarmonicMotion(amp, np.array([0.0, 1.0, 0, 0, 0, 0.4]), omega)
    body = np.array([0.01, 0.004, R])  # the grain's centre on the floor, body frame
    c0, rot0 = motion.pose(0.0)
    eng = engine(
        [c0 + rot0 @ body],
        mesh=floor_mesh(10),
        gravity=(0, 0, -9.81),
        dt=1e-5,
        restitution=0.5,
        friction=0.8,
        box=0.06,
    )
    eng.set_motion(HeldMotion.at(motion, 0.0), 0.0)
    eng.run(5000)  # the contact settles
    eng.set_motion(motion, 0.0)
    eng.run(20000)  # a cycle for the start-up transient to die out
    grain, wall = [], []
    for _ in range(100):
        eng.run(40)
        x, v, w = (
            views.read(eng.state.x)[0],
            views.read(eng.state.v)[0],
            views.read(eng.state.w)[0],
        )
        c, rot = motion.pose(eng.time)
        foot = rot.T @ (x - c) - [0.0, 0.0, R]  # the contact point in the body frame
        n = rot @ [0.0, 0.0, 1.0]
        grain.append(v + np.cross(w, -R * n))
        wall.append(fd(lambda s: motion.point(s, foot), eng.time))
    grain, wall = np.array(grain), np.array(wall)
    scale = np.abs(wall).max()
    assert scale > 1e-2  # the floor really moves (m/s)
    assert np.abs(grain - wall).max() < 0.01 * scale
    # the frame the last step used is the motion at the engine's time, blocks of 256 later
    k, work = eng._frame, eng.work
    c, rot, v, w = motion.frames(eng.time)
    np.testing.assert_allclose(work.frame_c[k].to_numpy(), c, atol=1e-15)
    np.testing.assert_allclose(work.frame_R[k].to_numpy(), rot, atol=1e-15)
    np.testing.assert_allclose(work.frame_v_end[k].to_numpy(), v, atol=1e-12)
    np.testing.assert_allclose(
        work.frame_w[k].to_numpy(), motion.angular_velocity(eng.time - 0.5 * eng.dt), atol=1e-12
    )


def _scenario(*sets):
    """The paper's machine and bowl with media only (the parts: test_dem_clump, test_run)."""
    return config.load(PAPER, ["simulation.threads=0", "parts=[]", *sets])


def _settle(eng, below=1e-6, limit=2.0, chunk=0.05):
    """Run until the translational kinetic energy is ``below`` × Σ m·g·r; that many s."""
    m = eng.model.mass_np
    weight = np.sum(m) * 9.81 * R
    for k in range(int(limit / chunk)):
        eng.run(int(chunk / eng.dt))
        if 0.5 * np.sum(m * np.sum(eng.grain_velocities() ** 2, axis=1)) < below * weight:
            return (k + 1) * chunk
    raise AssertionError(f"the bed did not settle in {limit} s")


@pytest.mark.slow
def test_bed_in_a_bowl_at_rest_stays_at_rest():
    scenario = _scenario()
    model, state, dt, _ = media_in_bowl(scenario, count=400)
    eng = Engine(model, state, dt)
    _settle(eng, below=1e-9)  # jammed (a 400-grain bed takes 0.75 s)
    x0 = eng.grain_positions()
    eng.run(int(0.2 / dt))
    drift = np.linalg.norm(eng.grain_positions() - x0, axis=1)
    m = eng.model.mass_np
    ke = 0.5 * np.sum(m * np.sum(eng.grain_velocities() ** 2, axis=1))
    assert np.median(drift) < 1e-4 * R
    assert drift.max() < 1e-2 * R
    assert ke < 1e-6 * np.sum(m) * 9.81 * R
    assert eng.lost == 0


@pytest.mark.slow
def test_an_engine_started_from_a_checkpoint_goes_on_bit_for_bit():
    """10 000 grains settled in the bowl, then 300 steps of the paper's vibration twice: by
    the engine that settled them and by a fresh one started from its state (which rebuilds
    its neighbour lists at other steps). The positions must be bitwise the same — with
    Taichi's fast-math on they were not (2.5 µm apart: the sums' round-off followed the
    lists' composition), kernels/runtime.py."""
    scenario = _scenario("machine.unbalance.separation_deg=90")
    motion = solve(scenario)
    model, state, dt, _ = media_in_bowl(scenario, count=10000, motion=motion)
    eng = Engine(model, state, dt, HeldMotion.at(motion, 0.0))
    eng.run(int(0.05 / dt))
    saved = state.to_numpy()  # (with its clock: the steps taken)
    eng.set_motion(motion, 0.0)
    eng.run(300)
    going_on = views.read(state.x)
    state.from_numpy(saved)
    fresh = Engine(model, state, dt, HeldMotion.at(motion, 0.0))
    fresh.set_motion(motion, 0.0)
    fresh.run(300)
    np.testing.assert_array_equal(views.read(state.x), going_on)


@pytest.mark.slow
def test_paper_vibration_at_90_degrees_loses_no_grain():
    """1 000 grains, 0.5 s of the paper's steady motion at γ = 90° (3.4 mm vertical,
    1.1 mm horizontal at 23.7 Hz: the bed is thrown up every cycle). No penetration
    (the run would stop with a ModelError), no grain over the rim, every grain still in the
    channel; and the energy ledger, with the wall's work, closes to 5 %."""
    scenario = _scenario("machine.unbalance.separation_deg=90")
    motion = solve(scenario)
    model, state, dt, _ = media_in_bowl(scenario, count=1000, motion=motion)
    eng = Engine(model, state, dt, HeldMotion.at(motion, 0.0))
    _settle(eng)
    e0 = eng.energies()
    z_rest = eng.grain_positions()[:, 2].max()
    eng.set_motion(motion, 0.0)
    highest = z_rest
    for _ in range(10):  # (2 000 grains for 1 s when written: none lost either; smaller
        # for the suite's time)
        eng.run(int(0.05 / dt))
        highest = max(highest, eng.grain_positions()[:, 2].max())
    e1 = eng.energies()
    assert eng.lost == 0
    assert np.all(views.read(eng.state.status)[: eng.model.n] == STATUS_IN)
    assert highest > z_rest + 0.005  # grains were thrown at least 5 mm above the rest bed
    rim_top = scenario.bowl.center_height + scenario.bowl.rim_height
    assert highest < rim_top
    work = e1["wall_work"] - e0["wall_work"]
    assert work > 0.1  # J: the wall drives the bed
    assert abs(e1["total"] - e0["total"]) < 0.05 * work


def _bowl_engine(x, v, built=None):
    """Grains at ``x`` with velocities ``v`` in the paper's bowl, one thread. ``built``: a
    (model, time step) of as many grains to use instead of building one; the grains get a
    fresh State, so the engine starts exactly as on a model of its own."""
    if built is None:
        model, state, dt, _ = media_in_bowl(_scenario("simulation.threads=1"), count=len(x))
    else:
        model, dt = built
        state = State(model)
    state.set(np.asarray(x, float), np.asarray(v, float), np.zeros((len(x), 3)))
    return Engine(model, state, dt)


@pytest.fixture(scope="module")
def one_grain_bowl():
    """``get()`` → (model, time step) of one grain in the paper's bowl, one thread, built once
    for the tests below. A Model holds nothing a run changes (that is all in the State and
    the engine's Workspace, both new for each test), so sharing it changes no result; it is
    built again if Taichi was restarted since, which frees every field."""
    built = {}

    def get():
        if "model" not in built or built["program"] is not taichi_program():
            model, _, dt, _ = media_in_bowl(_scenario("simulation.threads=1"), count=1)
            built.update(model=model, dt=dt, program=taichi_program())
        return built["model"], built["dt"]

    return get


def test_a_grain_thrown_over_the_rim_escapes_and_one_falling_back_does_not():
    rt, a, h = 0.135, 0.05, 0.04
    x = [[rt + a - 0.01, 0.0, h - 0.01], [rt, 0.02, 0.0]]
    v = [[1.0, 0.0, 2.0], [0.0, 0.0, 1.0]]  # over the outer rim, clear of it; straight up
    eng = _bowl_engine(x, v)
    e0 = eng.energies()
    eng.run(int(0.5 / eng.dt))  # the flight over the rim takes 0.42 s
    status = views.read(eng.state.status)
    assert eng.lost == 1
    assert status[0] == STATUS_ESCAPED and status[1] == STATUS_IN
    x_out = views.read(eng.state.x)[0]
    assert np.hypot(x_out[0], x_out[1]) > rt + a and x_out[2] < h
    assert not views.read(eng.state.v)[0].any()  # frozen where it left
    e1 = eng.energies()
    # ballistic: at its escape the grain had its launch energy less the potential it lost
    m = eng.model.mass_np[0]
    launch = 0.5 * m * (1.0**2 + 2.0**2) - m * 9.81 * (x_out[2] - x[0][2])
    assert e1["escaped"] == pytest.approx(launch, rel=1e-3)
    # the other grain's bounces in the channel carry the integrator's O(dt²) ledger error:
    # 0.55 % of the launch energy at the default dt when written (0.04 % at dt = 4e-6 s)
    assert abs(e1["total"] - e0["total"]) < 0.01 * e0["kinetic"]


@pytest.mark.slow
def test_the_wall_slot_mask_follows_the_contacts_as_they_open_and_close(one_grain_bowl):
    """The step releases ended wall contacts by the workspace's bit mask of slots in use
    (Workspace.wall_open), not by reading every slot's id: the mask must equal the slots
    whose wall_id is set after every stretch of steps, through a bounce on the floor (a
    contact opens, then closes) and through a rebuild from a state set from outside."""
    rt = 0.135
    # thrown up, bounces back
    eng = _bowl_engine([[rt, 0.02, 0.0]], [[0.0, 0.0, 1.0]], one_grain_bowl())
    q = eng.model.wall_slots

    def mask_from_ids():
        ids = views.read(eng.state.wall_id)
        return ((ids >= 0) * (1 << np.arange(q))).sum(axis=1)

    seen = set()
    for _ in range(300):  # 0.7 s: up, down, rolling in the channel, at rest
        eng.run(100)
        assert views.read(eng.work.wall_open)[0] == mask_from_ids()[0]
        seen.add(int(mask_from_ids()[0] != 0))
    assert seen == {0, 1}  # it was on the floor and off it
    assert mask_from_ids()[0] != 0  # at rest on the floor by now
    eng.work.wall_open.fill(0)  # a state from outside: rebuild() reads the slots again
    eng.rebuild()
    assert views.read(eng.work.wall_open)[0] == mask_from_ids()[0]


@pytest.mark.parametrize("where", ["floor", "rim"])
def test_a_grain_through_the_wall_stops_the_run(where, one_grain_bowl):
    rt, a = 0.135, 0.05
    if where == "floor":  # straight down through the bottom of the channel, 400 m/s
        x, v = [[rt, 0.0, -a + 0.004]], [[0.0, 0.0, -400.0]]
    else:  # sideways through the outer rim below its top
        x, v = [[rt + a - 0.004, 0.0, 0.02]], [[400.0, 0.0, 0.0]]
    eng = _bowl_engine(x, v, one_grain_bowl())
    with pytest.raises(ModelError, match="grain 0 went through the bowl wall"):
        eng.run(200)


def _near_faces(tri, p, reach, dims):
    """(point, face) index pairs with the face's centroid within ``reach`` + the largest
    face's circumradius of the point (in the first ``dims`` coordinates)."""
    from scipy.spatial import cKDTree

    centre = tri.mean(axis=1)
    bound = np.linalg.norm(tri - centre[:, None], axis=2).max()
    near = cKDTree(centre[:, :dims]).query_ball_point(p[:, :dims], reach + bound)
    point = np.repeat(np.arange(len(p)), [len(f) for f in near])
    return point, np.concatenate([np.asarray(f, dtype=int) for f in near])


def _cells_marked_inside(inside, lo, cell, dims, mesh, reach, top, rng, per_cell=4):
    """Points drawn in the cells marked ``inside`` (of a face grid ``lo``, ``cell``,
    ``dims``): each must be farther than ``reach`` from the mesh, below its top, and inside
    the bowl — a ray down from it crosses the mesh an odd number of times (the floor
    under it, not also the far side of a wall). Returns how many cells were marked."""
    from trimesh.triangles import closest_point

    iz, iy, ix = np.unravel_index(np.flatnonzero(inside), (dims[2], dims[1], dims[0]))
    k = np.repeat(np.column_stack([ix, iy, iz]), per_cell, axis=0)
    p = np.asarray(lo) + cell * (k + rng.random(k.shape))
    assert p[:, 2].max() <= top
    tri = np.asarray(mesh.triangles)
    point, face = _near_faces(tri, p, reach, 3)
    if len(point):
        gap = np.linalg.norm(closest_point(tri[face], p[point]) - p[point], axis=1)
        assert gap.min() > reach
    # crossings of the ray down: faces whose xy projection holds the point, below it
    point, face = _near_faces(tri, p, 0.0, 2)
    a, b, c = (tri[face, j] for j in range(3))
    q = p[point]
    e1, e2, r = b - a, c - a, q - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    u = (r[:, 0] * e2[:, 1] - r[:, 1] * e2[:, 0]) / det
    v = (e1[:, 0] * r[:, 1] - e1[:, 1] * r[:, 0]) / det
    over = (u >= 0) & (v >= 0) & (u + v <= 1)
    below = a[:, 2] + u * e1[:, 2] + v * e2[:, 2] < q[:, 2]
    crossings = np.bincount(point[over & below], minlength=len(p))
    assert np.all(crossings % 2 == 1)
    return len(ix)


def test_a_grain_over_its_cells_floor_is_one_the_footprint_check_leaves_alone():
    """The staggered footprint check skips the raster for a grain of the bowl below the top
    in a cell with a floor (Model.cell_floor) whose height is at least that floor less its
    radius: anywhere in such a cell, at any such height, the raster must say over the floor
    and not through it (kernels/status.follow: status kept, nothing flagged)."""
    scenario = config.load(PAPER, ["simulation.threads=0"])
    model = media_in_bowl(scenario, count=200)[0]
    nx, ny, nz = model.mesh_dims
    floors = views.read(model.cell_floor)[: nx * ny * nz]
    has = floors < 1e38
    # not vacuous: most of the channel (and never the grid's outer columns, into which a
    # grain beyond the grid is clamped)
    assert has.sum() > 0.2 * has.size
    cols = has.reshape(nz, ny, nx)
    assert not (
        cols[:, 0].any() or cols[:, -1].any() or cols[:, :, 0].any() or cols[:, :, -1].any()
    )
    rng = np.random.default_rng(5)
    g = np.repeat(np.flatnonzero(has), 20)
    iz, iy, ix = np.unravel_index(g, (nz, ny, nx))
    lo, cell = views.read(model.mesh_lo), model.mesh_cell[None]
    xy = lo[:2] + cell * (np.column_stack([ix, iy]) + rng.random((len(g), 2)))
    r = float(views.read(model.radius)[: model.n_grains].max())
    top = model.mesh_top[None]
    z = floors[g].astype(np.float64) - r + rng.random(len(g)) * (top - floors[g] + r)
    raster = views.read(model.foot_floor)
    k = np.floor((xy - views.read(model.foot_lo)) / model.foot_cell[None]).astype(np.int64)
    assert np.all((k >= 0) & (k < raster.shape))
    low = raster[k[:, 0], k[:, 1]]
    assert np.all(low < 1e38)  # over the floor
    assert np.all(z >= low.astype(np.float64) - r)  # not through it


def test_cells_marked_inside_the_bowl_are_inside_it_away_from_the_wall():
    """The footprint check skips grains in the cells Model.mesh_inside marks (a grain there
    cannot have left the bowl): those cells, of the grains' face grid and the larger parts'
    members' grid, must lie wholly inside the channel and farther from every face than the
    grid's reach; cells that list faces are never marked."""
    scenario = config.load(PAPER, ["simulation.threads=0"])
    model, _, _, mesh = media_in_bowl(scenario, count=200)
    assert model.n_clumps > 0  # (the members' grid too)
    inside = views.read(model.mesh_inside).astype(bool)
    start = views.read(model.face_cell_start)
    assert inside.shape == start.shape
    assert not np.any(inside[:-1] & (np.diff(start) > 0))
    rng = np.random.default_rng(3)
    top = model.mesh_top[None]
    radius = views.read(model.radius)[: model.n]  # (the model's rows: those in use)
    cells = int(np.prod(model.mesh_dims))
    marked = _cells_marked_inside(
        inside[:cells],
        views.read(model.mesh_lo),
        model.mesh_cell[None],
        model.mesh_dims,
        mesh,
        radius[: model.n_grains].max(),
        top,
        rng,
    )
    # not a vacuous mark: the channel's bulk, 9 042 of the 26 509 cells at 1.75 mm grains
    assert marked > 0.1 * cells
    base = model.member_mesh_base
    members = inside[base : base + int(np.prod(model.member_mesh_dims))]
    marked_b = _cells_marked_inside(
        members,
        views.read(model.member_mesh_lo),
        model.member_mesh_cell[None],
        model.member_mesh_dims,
        mesh,
        radius[model.n_grains :].max(),
        top,
        rng,
    )
    assert marked_b > 0
