"""A run's model has room for more particles, clumps and part faces than it holds
(``Model.rows``, ``clump_rows``, ``face_rows``: vibrobowl.budget.spare_rows), so that runs of
nearby counts share their kernels: such a model steps to the same bits as one of exactly
its particles, and a model of another count of grains or parts with the same rows compiles
no kernel — no kernel compiles a count in. So a free model with more rows serves a model
asked for fewer (the pool: vibrobowl.dem.model.Model.__new__), with the bits of a new one.

The same holds for the grids' and the wall mesh's fields (vibrobowl.dem.model._rounded):
their lengths are rounded up and the sizes in use (grid dimensions, cells, faces) are read
at run time, so a free model serves a run of another grain size or bowl — other grids and
footprint raster — when its fields are long enough."""

import numpy as np
import pytest
from taichi.lang import impl

from helpers import QUICK
from vibrobowl import budget, config
from vibrobowl.dem import model as model_module
from vibrobowl.dem import pool
from vibrobowl.dem.engine import Engine
from vibrobowl.dem.setup import media_in_bowl
from vibrobowl.dynamics import HarmonicMotion, HeldMotion
from vibrobowl.kernels.maps import MAP_IMPACT_COUNT as IMPACTS

# the 3 parts of quick.yaml (94 spheres) and 200 grains: 294 particles in rows of 384; 260
# grains, or a fourth part, in the same rows (and the parts in the same 16 clump rows)
FIRST = ["media.count=200"]
# (settings; particles, where known before the parts' spheres are; parts)
OTHERS = {
    "260 grains": (["media.count=260"], 354, 3),
    "4 parts": (
        [
            "media.count=200",
            "parts=[{shape: proximal_phalanx, count: 2}, {shape: middle_phalanx, count: 1}, "
            "{shape: distal_phalanx, count: 1}]",
        ],
        None,
        4,
    ),
}
ROWS = 384
# a bowl shaken hard enough to throw the grains (a cheap stand-in for the machine's motion)
MOTION = HarmonicMotion(
    np.array([1e-3, 1e-3, 3e-3, 0.0, 0.0, 0.01]), np.array([0.0, 0.5, 0.0, 0, 0, 1.0]), 150.0
)


def _compiled() -> int:
    return sum(len(k.compiled_kernels) for k in impl.get_runtime().kernels)


def _run(sets: list, exact: bool, monkeypatch, served: bool = False) -> dict:
    """The grains and parts of quick.yaml with ``sets``, fallen into the bowl and shaken
    (spatial sorts every 200 steps, lists rebuilt), in rows for exactly its particles and
    parts (``exact``) or in the run's rows; what came out. An exact model is a new one of
    those rows unless ``served``: then the pool may hand out a free one with more."""
    scenario = config.load(QUICK, [*sets, "simulation.threads=1"])
    with monkeypatch.context() as patch:
        if exact:  # (the rows of exactly what it holds, fields exactly as long as it needs)
            patch.setattr(model_module, "_spare_rows", lambda *_: (None, None, None))
            patch.setattr(model_module, "_rounded", lambda lengths: lengths)
            if not served:
                patch.setattr(model_module, "_fits", lambda *_: False)
        model, state, dt, mesh = media_in_bowl(scenario, motion=MOTION)
    if not exact:  # (what the budget counted before Taichi started: the same rows)
        est = budget.estimate(scenario, model.n_grains, mesh, model.parts.templates)
        assert (est.rows, est.part_faces) == (model.rows, model.face_rows)
    eng = Engine(model, state, dt, HeldMotion.at(MOTION, 0.0), sort_every=200)
    eng.run(1000)
    eng.set_motion(MOTION, 0.0)
    eng.run(4000)
    saved = state.to_numpy()
    return {
        "rows": (model.rows, model.clump_rows),
        "lengths": model._pool_key[2],
        "grid": (model.grid_dims, model.mesh_dims, model.member_mesh_dims, model.foot_dims),
        "particles": model.n,
        "parts": model.n_clumps,
        "x": eng.grain_positions(),
        "v": eng.grain_velocities(),
        "clumps": eng.clump_positions(),
        "part_maps": eng.part_maps(),
        "walls": eng.wall_energy(),
        "energy": eng.energies(),
        "sorts": eng.sorts,
        "rebuilds": eng.rebuilds,
        "saved": saved,
    }


def _same(a: dict, b: dict) -> None:
    for key in ("x", "v", "clumps", "part_maps", "walls"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert a["energy"] == b["energy"]
    assert (a["sorts"], a["rebuilds"]) == (b["sorts"], b["rebuilds"])
    # a checkpoint holds the particles in use, whatever the rows: the same arrays
    assert a["saved"].keys() == b["saved"].keys()
    for key in a["saved"]:
        np.testing.assert_array_equal(a["saved"][key], b["saved"][key], err_msg=key)


@pytest.mark.slow
def test_a_model_with_spare_rows_steps_to_the_bits_of_one_without(monkeypatch):
    spare = _run(FIRST, False, monkeypatch)
    exact = _run(FIRST, True, monkeypatch)
    assert (spare["rows"], spare["particles"], exact["rows"]) == ((ROWS, 16), 294, (294, 3))
    # (the scene did what it is for: sorted, rebuilt, parts and wall touched)
    assert spare["sorts"] >= 10 and spare["rebuilds"] > 40
    assert spare["walls"][:, IMPACTS].sum() > 100 and spare["part_maps"][:, IMPACTS].sum() > 10
    _same(spare, exact)


@pytest.mark.slow
@pytest.mark.parametrize("other", OTHERS)
def test_another_count_in_the_same_rows_compiles_nothing_and_steps_to_its_own_bits(
    other, monkeypatch
):
    with pool.scope():
        _run(FIRST, False, monkeypatch)
    sets, particles, parts = OTHERS[other]
    before = _compiled()
    with pool.scope():
        run = _run(sets, False, monkeypatch)
    # the first's kernels; the zeroing of the reused fields is the only new one of each of
    # the model, state and workspace (one kernel each, on the first reuse)
    assert _compiled() - before <= 3
    assert run["rows"] == (ROWS, 16)
    assert run["parts"] == parts
    if particles is not None:
        assert run["particles"] == particles
    # what it computed is its own: the bits of a model of exactly its particles and parts
    _same(run, _run(sets, True, monkeypatch))


@pytest.mark.slow
def test_a_free_model_with_more_rows_serves_fewer_compiles_nothing_and_steps_to_its_bits(
    monkeypatch,
):
    """A model asked for exactly 344 particles and 3 parts (no spare rows) is handed a free
    model with more rows made before — this test's run model of 384 and 16 rows, or one
    that an earlier test of the file left, whichever has the fewest rows: its kernels, and
    the bits of a new model of exactly those rows."""
    with pool.scope():
        assert _run(FIRST, False, monkeypatch)["rows"] == (ROWS, 16)
    before = _compiled()
    with pool.scope():
        served = _run(["media.count=250"], True, monkeypatch, served=True)
    assert _compiled() - before <= 3  # (the reused objects' zeroing, as above)
    assert served["particles"] == 344 and served["parts"] == 3
    assert served["rows"][0] > 344  # (not a new model of exactly its rows)
    exact = _run(["media.count=250"], True, monkeypatch)
    assert exact["rows"] == (344, 3)
    _same(served, exact)


@pytest.mark.slow
def test_a_free_model_serves_another_grain_size_compiles_nothing_and_steps_to_its_bits(
    monkeypatch,
):
    """Grains of 3.3 mm instead of 3 mm in a bowl of a 47 mm tube instead of 50 mm: another
    broad-phase grid, wall grid (the grains' and the parts' members') and footprint raster,
    whose fields the first run's model (or a longer one an earlier test left) holds. Served
    that model, the run compiles nothing and gives the bits of a model whose every field is
    exactly as long as it needs."""
    with pool.scope():
        first = _run(FIRST, False, monkeypatch)
    before = _compiled()
    coarse = [*FIRST, "media.radius=0.0033", "bowl.tube_radius=0.047"]
    with pool.scope():
        served = _run(coarse, False, monkeypatch)
    assert _compiled() - before <= 3  # (the reused objects' zeroing, as above)
    exact = _run(coarse, True, monkeypatch)
    # (other grids and raster, served by longer fields than its own)
    assert all(a != b for a, b in zip(exact["grid"], first["grid"]))
    assert served["grid"] == exact["grid"]
    assert all(s >= e for s, e in zip(served["lengths"], exact["lengths"]))
    assert served["lengths"] != exact["lengths"]
    assert served["walls"][:, IMPACTS].sum() > 100
    _same(served, exact)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 100, 257, 384, 385, 2192, 50_000, 200_001])
def test_rows_for_is_the_least_power_of_two_or_three_times_one_at_least_n(n):
    rows = budget.rows_for(n)
    shapes = [1 << k for k in range(40)] + [3 << k for k in range(40)]
    assert rows == min(r for r in shapes if r >= n)
    assert n <= rows < 1.5 * n or n <= 2
