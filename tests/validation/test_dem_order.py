"""The grains' spatial sort (vibrobowl.dem.order): a sort moves each grain with everything it
carries, the physics does not see it, a sorted run resumes bit for bit, and every output is
keyed by the grain's stable id."""

import numpy as np
import pytest

from helpers.dem import R, box_planes, engine, lattice
from vibrobowl.dem import order
from vibrobowl.dem.engine import Engine
from vibrobowl.dem.state import State
from vibrobowl.kernels import views

SIDE = 0.03
DT = 2e-5


def _pile(sort_every=0, n=150, settle_steps=5000):
    """A polydisperse pile (radii 0.8–1.2 R, so the model's per-grain constants differ)
    settling in a box with friction and rolling resistance: contacts with histories of
    every kind, between grains and with the walls."""
    rng = np.random.default_rng(7)
    eng = engine(
        lattice(n, SIDE),
        radius=R * rng.uniform(0.8, 1.2, n),
        planes=box_planes(SIDE),
        gravity=(0, 0, -9.81),
        dt=DT,
        box=SIDE,
        restitution=0.3,
        friction=0.5,
        rolling=0.05,
        model="epsd2",
        sort_every=sort_every,
    )
    eng.run(settle_steps)
    return eng


def _entries(eng):
    """(row i, entry e, partner j) of every entry in the rows in use, and the lists'
    histories (xi, mr, st), as arrays indexed by entry."""
    s = eng.state
    start, count, nbr = (views.read(a) for a in (s.nbr_start, s.nbr_count, s.nbr))
    rows = [
        (i, e, nbr[e]) for i in range(eng.model.n) for e in range(start[i], start[i] + count[i])
    ]
    return rows, tuple(views.read(a) for a in (s.hist_xi, s.hist_mr, s.hist_st))


def _pairs(eng) -> dict:
    """Every touching pair's history, keyed by the stable ids (lower first) and oriented
    as the lower id's springs."""
    rows, (xi, mr, st) = _entries(eng)
    out = {}
    for i, e, j in rows:
        if j > i and st[e] > 0.0:
            a, b = eng.grain_of(i), eng.grain_of(j)
            sign = 1.0 if a < b else -1.0
            out[(min(a, b), max(a, b))] = (sign * xi[e], sign * mr[e], st[e])
    return out


def _histories_off_their_owners(eng) -> int:
    """Entries in the rows in use that hold a history where the pair's lower id is the
    partner (a pair's history lives in its lower id's entry only)."""
    rows, (xi, mr, st) = _entries(eng)
    return sum(1 for i, e, j in rows if j < i and (st[e] != 0.0 or xi[e].any() or mr[e].any()))


def _per_grain(eng, name):
    """State field ``name`` of the free grains in stable-id order."""
    g = eng.model.n_grains
    return order.stable(views.read(eng.state.grain_id, g), views.read(getattr(eng.state, name), g))


def test_a_sort_moves_each_grain_with_its_contacts_and_constants():
    """A random permutation (about half the touching pairs change which grain is the
    lower): the stable-id views of positions, velocities, radii, wall contacts and every
    pair's springs are what they were, exactly; the energy ledger within rounding."""
    eng = _pile()
    before = {
        "x": eng.grain_positions(),
        "v": eng.grain_velocities(),
        "r": eng.grain_radii(),
        "pairs": _pairs(eng),
        "wall_id": _per_grain(eng, "wall_id"),
        "wall_xi": _per_grain(eng, "wall_xi"),
        "energies": eng.energies(),
    }
    assert len(before["pairs"]) > 100 and (before["wall_id"] >= 0).sum() > 20
    perm = np.random.default_rng(3).permutation(eng.model.n_grains)
    eng.sort(perm)
    assert eng.sorts == 1
    np.testing.assert_array_equal(eng.grain_positions(), before["x"])
    np.testing.assert_array_equal(eng.grain_velocities(), before["v"])
    np.testing.assert_array_equal(eng.grain_radii(), before["r"])
    np.testing.assert_array_equal(_per_grain(eng, "wall_id"), before["wall_id"])
    np.testing.assert_array_equal(_per_grain(eng, "wall_xi"), before["wall_xi"])
    after = _pairs(eng)
    assert after.keys() == before["pairs"].keys()
    assert _histories_off_their_owners(eng) == 0  # (not a stale copy in the mirror entry)
    for key, (xi, mr, st) in before["pairs"].items():
        np.testing.assert_array_equal(after[key][0], xi)
        np.testing.assert_array_equal(after[key][1], mr)
        assert after[key][2] == st
    for name, value in eng.energies().items():
        assert value == pytest.approx(before["energies"][name], rel=1e-12, abs=1e-15), name
    m = eng.model  # the host copy of the masses follows the slots
    np.testing.assert_allclose(m.mass_np[: m.n_grains], views.read(m.mass)[: m.n_grains])


def test_sorted_and_unsorted_runs_follow_the_same_trajectories():
    """The same pile stepped 300 steps with a sort every 20 steps (the first one a random
    permutation) and without: every grain where the other run has it, to 1e-9 of a radius
    (f64: the sorts change only the order of the force sums); a wrong spring sign or a
    history left behind would move grains by whole fractions of the overlap."""
    a, b = _pile(), _pile()
    b.sort(np.random.default_rng(5).permutation(b.model.n_grains))
    b.sort_every = 20
    a.run(300)
    b.run(300)
    assert b.sorts >= 5
    gap = np.linalg.norm(a.grain_positions() - b.grain_positions(), axis=1)
    assert gap.max() < 1e-9 * R
    va, vb = a.grain_velocities(), b.grain_velocities()
    assert np.abs(va - vb).max() < 1e-6 * np.abs(va).max()
    assert a.energies()["total"] == pytest.approx(b.energies()["total"], rel=1e-9)


def test_a_sorted_run_resumes_bit_for_bit_from_its_state():
    """A run sorting every 50 steps, its state copied at step 5225 (a checkpoint's arrays)
    into a new model and engine, resumed there: the same state at step 5500 as the run
    that went on, bit for bit — the new model takes the saved order of the slots; saved
    ids that are not a permutation are refused."""
    whole = _pile(sort_every=50)
    whole.run(225)
    saved = whole.state.to_numpy()
    assert not np.array_equal(saved["grain_id"][:150], np.arange(150))
    whole.run(275)
    again = _pile(settle_steps=0)  # a new model in fill order
    state = State(again.model)
    state.from_numpy(saved)
    resumed = Engine(again.model, state, DT, sort_every=50)
    resumed.run(275)
    assert resumed.sorts >= 1
    a, b = whole.state.to_numpy(), resumed.state.to_numpy()
    for name in ("x", "v", "w", "hist_xi", "wall_xi", "dissipated", "grain_id"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    np.testing.assert_array_equal(whole.grain_positions(), resumed.grain_positions())
    np.testing.assert_array_equal(views.read(again.model.radius), views.read(whole.model.radius))
    # a checkpoint whose ids are not a permutation is refused (the resume's "damaged")
    bad = dict(saved, grain_id=np.zeros_like(saved["grain_id"]))
    with pytest.raises(ValueError, match="grain_id"):
        State(again.model).from_numpy(bad)


def test_sort_every_auto_sorts_large_beds_only():
    assert order.sort_every("auto", order.AUTO_FROM) == order.AUTO_EVERY
    assert order.sort_every("auto", order.AUTO_FROM - 1) == 0
    assert order.sort_every(0, 10**6) == 0
    assert order.sort_every(250, 10) == 250


def test_spatial_order_puts_neighbours_near_in_memory():
    """After a sort, a grain's touching partners sit a few slots away on average, against
    about a third of the bed in a random order."""
    eng = _pile(n=400, settle_steps=3000)
    eng.sort(np.random.default_rng(1).permutation(eng.model.n_grains))

    def spread():
        s = eng.state
        start, count, nbr = (views.read(a) for a in (s.nbr_start, s.nbr_count, s.nbr))
        rows = np.repeat(np.arange(eng.model.n), count)
        entries = np.concatenate([np.arange(a, a + c) for a, c in zip(start, count)])
        return np.mean(np.abs(nbr[entries] - rows))

    shuffled = spread()
    eng.sort()
    assert spread() < 0.2 * shuffled
