"""The DEM engine: energy, rest, determinism, precision, and its clean failures."""

import numpy as np
import pytest

from helpers.dem import FLOOR, R, box_planes, engine, lattice
from vibrobowl.dem.model import SKIN
from vibrobowl.errors import ModelError
from vibrobowl.kernels import views


def _gas(n=40, side=0.03, seed=3, **law):
    """Spheres with random velocities in a closed box, no gravity."""
    rng = np.random.default_rng(seed)
    x = lattice(n, side, seed=seed, jitter=0.2) + [0, 0, 0.002]
    v = rng.normal(0.0, 0.3, (n, 3))
    planes = box_planes(side) + [type(FLOOR)((0, 0, side), (0, 0, -1), "ceramic")]
    return engine(x, v, planes=planes, dt=2e-6, box=side, **law)


def test_elastic_frictionless_gas_conserves_energy():
    eng = _gas(restitution=1.0, friction=0.0)
    e0 = eng.energies()
    eng.run(25000)  # 50 ms: a few hundred collisions
    e1 = eng.energies()
    collisions = eng.rebuilds  # at least one list rebuild per ~skin/2 of travel
    assert collisions > 20
    assert abs(e1["total"] - e0["total"]) / e0["total"] < 1e-4
    assert e1["normal"] == 0.0 and e1["tangential"] == 0.0


@pytest.mark.slow
def test_energy_ledger_closes_with_damping_friction_and_rolling():
    eng = _gas(restitution=0.5, friction=0.5, rolling=0.05, model="epsd2")
    e0 = eng.energies()
    eng.run(25000)
    e1 = eng.energies()
    lost = e1["normal"] + e1["tangential"] + e1["rolling"]
    assert lost > 0.3 * e0["total"]  # it really dissipated
    assert min(e1["normal"], e1["tangential"], e1["rolling"]) > 0.0
    assert abs(e1["total"] - e0["total"]) / e0["total"] < 1e-3


def _settled_pile(precision="f64", threads=1, n=120, side=0.03, settle=0.4):
    eng = engine(
        lattice(n, side),
        planes=box_planes(side),
        gravity=(0, 0, -9.81),
        dt=2e-5,
        precision=precision,
        threads=threads,
        box=side,
        restitution=0.3,
        friction=0.5,
        rolling=0.05,
        model="epsd2",
    )
    eng.run(int(settle / 2e-5))
    return eng


@pytest.mark.slow
def test_settled_pile_stays_at_rest():
    """No creep, no jitter growing. (A grain may keep spinning about its contact normal:
    the model, like LIGGGHTS's, has no torsional friction; that spin's energy stays
    constant, and it moves nothing.)"""
    eng = _settled_pile(settle=0.3)
    m = eng.model.mass_np
    weight_energy = np.sum(m) * 9.81 * R  # m·g·R summed over the grains
    # settled = translational KE below 1e-9 of m·g·R; how long it takes to rearrange depends
    # on round-off (the pile is chaotic until it is jammed), within 1.5 s
    for _ in range(24):
        if 0.5 * np.sum(m * np.sum(views.read(eng.state.v) ** 2, axis=1)) < 1e-9 * weight_energy:
            break
        eng.run(2500)
    x0 = views.read(eng.state.x)
    kes, translational = [], []
    for _ in range(5):
        eng.run(2500)  # 5 × 0.05 s
        kes.append(eng.energies()["kinetic"])
        translational.append(0.5 * np.sum(m * np.sum(views.read(eng.state.v) ** 2, axis=1)))
    drift = np.linalg.norm(views.read(eng.state.x) - x0, axis=1)
    assert np.median(drift) < 1e-4 * R  # the bed does not creep
    assert drift.max() < 1e-2 * R  # nor does any grain wander
    assert max(translational) < 1e-9 * weight_energy
    assert kes[-1] <= kes[0] * (1 + 1e-3)  # jitter does not grow


@pytest.mark.slow
def test_one_thread_runs_are_bitwise_identical():
    a = _settled_pile(n=60).state.to_numpy()
    b = _settled_pile(n=60).state.to_numpy()
    for name in ("x", "v", "w", "hist_xi", "dissipated"):
        np.testing.assert_array_equal(a[name], b[name])


def test_slow_grain_moves_correctly_in_f32():
    """1 mm/s with dt = 2e-5 s is 2e-8 m a step, below f32's 7.5e-9 m resolution at
    0.1 m: positions are kept in f64, so the grain still moves exactly."""
    x0 = np.array([[0.1, 0.1, 0.1]])
    eng = engine(x0, [[1e-3, 0, 0]], dt=2e-5, precision="f32", box=0.2)
    eng.run(10000)  # 0.2 s
    x = views.read(eng.state.x)[0]
    assert x[0] - 0.1 == pytest.approx(2e-4, rel=1e-6)
    assert x[1] == 0.1 and x[2] == 0.1


def test_full_neighbour_slots_are_an_error_with_advice():
    with pytest.raises(ModelError, match="raise simulation.neighbor_slots"):
        engine(lattice(64, 0.027, jitter=0.0), slots=4, box=0.03)  # 4×4×4 lattice: 4.5 a grain


def test_wall_elements_get_all_the_work_done_against_them():
    """Grains on a floor only: what the floor's ledger holds is what the grains dissipated
    at walls (the grains' ledgers hold pair and wall work alike, and there are no pairs)."""
    x = np.array([[0.01, 0.01, 0.004], [0.03, 0.01, 0.006], [0.01, 0.03, 0.005]])
    eng = engine(
        x,
        [[0.2, 0, -0.3], [0, 0.1, -0.2], [0.1, 0.1, 0.0]],
        planes=[FLOOR],
        gravity=(0, 0, -9.81),
        dt=2e-6,
        restitution=0.5,
        friction=0.5,
        rolling=0.05,
        model="epsd2",
    )
    for _ in range(3):  # the floor's ledger is read with contacts open and after they end
        eng.run(10000)
        floor = eng.wall_energy()[0, :3]  # (the dissipated works; then shear, Archard, impacts)
        grains = views.read(eng.state.dissipated).sum(axis=0)
        np.testing.assert_allclose(floor, grains, rtol=1e-9, atol=1e-15)
    assert floor[0] > 0 and floor[1] > 0 and floor[2] > 0


def test_an_excessive_overlap_stops_the_run_with_a_message():
    """Two grains 30 % of a radius into each other (the limit, simulation.max_overlap, is
    20 %): the engine refuses to go on, naming the grain and the overlap; at 10 % it runs."""
    import pytest

    from vibrobowl.errors import ModelError

    with pytest.raises(ModelError, match=r"grain 0 overlaps .* by 30% .*max_overlap = 0.2"):
        engine([[0, 0, 0], [2 * R - 0.3 * R, 0, 0]])
    eng = engine([[0, 0, 0], [2 * R - 0.1 * R, 0, 0]], dt=1e-7)
    eng.run(10)
    assert views.read(eng.state.v)[1, 0] > 0  # pushed apart


def test_neighbour_lists_are_symmetric_at_the_edge_of_reach():
    """j is in i's list exactly when i is in j's: the higher id of a pair gathers its
    results from the lower id's entry that its own entry points to (Workspace.mirror), so a
    pair listed on one side only would hand a grain another pair's force. Pairs of unequal f32
    radii placed at the edge of the reach r_i + r_j + skin — within the rounding of that
    sum, where (r_i + skin) + r_j and (r_j + skin) + r_i can differ — must be listed on both
    sides or on neither."""
    rng = np.random.default_rng(7)
    k = 1500
    radius = rng.uniform(0.5e-3, 1.0e-3, 2 * k).astype(np.float32).astype(float)
    skin = np.float32(SKIN * radius.min())  # the model's default, as it stores it
    ri, rj = radius[0::2].astype(np.float32), radius[1::2].astype(np.float32)
    one, other = (ri + skin) + rj, (rj + skin) + ri  # f32, the two orders
    lo = np.minimum(one, other).astype(float) ** 2
    hi = np.maximum(one, other).astype(float) ** 2
    d = np.sqrt(lo + rng.uniform(0.0, 1.0, k) * (hi - lo))  # in the band between them
    sites = np.stack(np.meshgrid(*[np.arange(12)] * 3, indexing="ij"), -1).reshape(-1, 3)
    centre = (sites[rng.choice(len(sites), k, replace=False)] - 5.5) * 7e-3
    direction = rng.normal(size=(k, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    x = np.empty((2 * k, 3))
    x[0::2], x[1::2] = centre, centre + d[:, None] * direction
    eng = engine(x, radius=radius, precision="f32", box=0.05, slots=8)
    assert np.float32(eng.model.skin[None]) == skin
    start, count = views.read(eng.state.nbr_start), views.read(eng.state.nbr_count)
    nbr = views.read(eng.state.nbr)
    pairs = {(i, int(j)) for i in range(2 * k) for j in nbr[start[i] : start[i] + count[i]]}
    assert np.count_nonzero(one != other) > 100  # (a band to fall in)
    assert pairs == {(j, i) for i, j in pairs}
    assert pairs <= {(i, i ^ 1) for i in range(2 * k)}  # (only the pairs placed)


def test_parked_pair_marks_follow_the_contacts_as_they_open_and_close():
    """The higher id of a pair gathers the parked force from its lower entries marked in
    contact (Workspace.low_on), through each one's mirror, and skips them all while it
    counts none (low_count): after every stretch of steps of a colliding gas — contacts
    opening and closing, lists rebuilt — each lower entry and the pair's entry in the lower
    id's row must be each other's mirror, each lower entry's mark must equal "the pair's
    history (at that entry of the lower id's row) is in contact", and the counts the marks."""
    eng = _gas(restitution=0.9)
    s, w = eng.state, eng.work
    seen, rebuilds = set(), eng.rebuilds
    for _ in range(60):
        eng.run(250)
        start, count, nbr = views.read(s.nbr_start), views.read(s.nbr_count), views.read(s.nbr)
        hist, upper = views.read(s.hist_st), views.read(w.first_upper)
        mirror, on, touching = views.read(w.mirror), views.read(w.low_on), views.read(w.low_count)
        for i in range(eng.model.n):
            lower = range(start[i], start[i] + upper[i])
            for e in lower:
                j = nbr[e]
                k = start[j] + int(np.searchsorted(nbr[start[j] : start[j] + count[j]], i))
                assert nbr[k] == i and mirror[k] == e and mirror[e] == k
                assert on[e] == (hist[k] > 0)
            assert touching[i] == sum(int(on[e]) for e in lower)
        seen.add(int(touching.sum()))
    assert eng.rebuilds > rebuilds + 5
    assert 0 in seen and len(seen) > 2  # contacts came and went


def _poured_around_boulders(slots):
    """Four grains of 3 r on a box's floor and 150 of r poured over them, in f64: the large
    grains' rows, and some of the small ones', hold more partners than 8 slots take (and
    the bed fewer than 8 a grain: the lists' capacity, slots × grains, holds them)."""
    big = 3 * R
    boulders = np.array([[x, y, big * 1.01] for x in (0.01, 0.03) for y in (0.01, 0.03)])
    small = lattice(150, 0.04, z0=2.2 * big, jitter=0.2)
    x = np.vstack([boulders, small])
    radius = np.r_[np.full(len(boulders), big), np.full(len(small), R)]
    return engine(
        x,
        radius=radius,
        planes=box_planes(0.04),
        gravity=(0, 0, -9.81),
        dt=5e-6,
        box=0.06,
        slots=slots,
        friction=0.5,
        rolling=0.05,
        model="epsd2",
    )


def test_rows_longer_than_the_slots_hold_every_partner_and_carry_their_histories():
    """A rebuild keeps rows of up to ``slots`` partners from its count and searches the
    longer ones again (``fill_long_rows``, a kernel launched only then). Poured around
    four large grains, the rows must hold exactly the partners within reach of the
    rebuild's positions (a search over all pairs), sorted, however long; and an engine whose
    slots hold every row (the long-row search never runs) must step to the same bits,
    contact histories included, through the rebuilds of the pour."""
    long, wide = _poured_around_boulders(8), _poured_around_boulders(64)
    for eng in (long, wide):
        eng.run(25000)  # 0.125 s: the small grains fall and pile up around the large
    assert long.rebuilds > 10
    count = views.read(long.state.nbr_count)
    assert np.count_nonzero(count > 8) > 4  # (long rows: the boulders' and more)
    for name in ("x", "v", "w", "nbr_start", "nbr_count"):
        np.testing.assert_array_equal(
            views.read(getattr(long.state, name)), views.read(getattr(wide.state, name))
        )
    used = int(count.sum())  # (the entries in use; the rest of each engine's capacity differs)
    for name in ("nbr", "hist_xi", "hist_mr", "hist_st"):
        a, b = views.read(getattr(long.state, name)), views.read(getattr(wide.state, name))
        np.testing.assert_array_equal(a[:used], b[:used])
    assert np.count_nonzero(views.read(long.state.hist_st)[:used] > 0) > 150
    # the rows against every pair, at the positions of the last rebuild
    x, r = views.read(long.work.x_ref), views.read(long.model.radius)
    skin = long.model.skin[None]
    reach = (np.maximum.outer(r, r) + np.minimum.outer(r, r)) + skin
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
    start, nbr = views.read(long.state.nbr_start), views.read(long.state.nbr)
    for i in range(len(x)):
        expected = [j for j in np.flatnonzero(d2[i] < reach[i] ** 2) if j != i]
        assert list(nbr[start[i] : start[i] + count[i]]) == expected, i
