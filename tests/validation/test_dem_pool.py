"""The pool of the DEM's Taichi objects (vibrobowl.dem.pool): a model, state, workspace and
machine of a finished scope are handed to the next same-shaped build, which then compiles no
kernel and steps to the same bits as new objects would."""

import numpy as np
import pytest
from taichi.lang import impl

from helpers import dem as h
from vibrobowl.dem import pool
from vibrobowl.kernels import views

X, V = h.TRIO_X, h.TRIO_V
_engine, _run = h.trio_engine, h.trio_run


# pool.load, pool.read and a reused object's zeroing on the CPU (straight through the
# fields' memory, vibrobowl.kernels.views) and as off the CPU (by a kernel for the set)
PATHS = pytest.mark.parametrize("path", ["memory", "kernel"])


def _path(path, monkeypatch) -> None:
    """Fields moved as on ``path``."""
    if path == "kernel":
        monkeypatch.setattr(views, "available", lambda: False)


def _compiled() -> int:
    return sum(len(k.compiled_kernels) for k in impl.get_runtime().kernels)


def _same(a: dict, b: dict) -> None:
    """Two runs' fields (``_run``) bit for bit, and their energies."""
    for key in a:
        if key == "energy":
            assert a[key] == b[key]
        else:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_a_second_same_shaped_engine_reuses_the_first_compiles_nothing_and_gives_its_bits():
    with pool.scope():
        first = _engine()
        ids = (id(first.model), id(first.state), id(first.work))
        a = _run(first)
    # (the pair and the walls have dissipated by every mechanism; wall springs loaded at the end)
    assert np.all(a["dissipated"].sum(axis=0) > 0.0) and np.any(a["wall_xi"] != 0.0)
    del first
    before = _compiled()
    with pool.scope():
        second = _engine()
        again = (id(second.model), id(second.state), id(second.work))
        b = _run(second)
    assert again == ids  # (the workspace holds the machine's numbers too)
    # its kernels were the first's; its fields are zeroed and loaded through their memory
    assert _compiled() == before
    _same(a, b)
    before = _compiled()
    with pool.scope():
        b3 = _run(_engine())
    assert _compiled() == before  # the third compiles nothing at all
    np.testing.assert_array_equal(a["x"], b3["x"])


def test_a_coupled_engine_on_a_one_way_engines_objects_compiles_the_machines_kernel_alone():
    """Whether the bowl is coupled is a number the step reads (``Workspace.coupled``), and the
    machine's numbers are copied into the workspace: a coupled engine of the shape of a
    one-way one before it runs on that one's objects and kernels, compiling only the
    machine's own (``advance``, which no one-way engine compiles), and its bowl, free on its
    springs and driven, moves; a one-way engine after it, on the same objects again, steps
    to the first one's bits."""
    from vibrobowl.config import Scenario
    from vibrobowl.dem.machine import MODE_DRIVE, MODE_FREE, Machine
    from vibrobowl.dynamics import MachineModel

    with pool.scope():
        one_way = _run(_engine(), 300)
    before = _compiled()
    machine = Machine(MachineModel.from_config(Scenario().machine))
    with pool.scope():
        eng = _engine(machine)
        eng.set_machine(np.zeros(6), np.zeros(6), (0.0, 0.0), MODE_FREE | MODE_DRIVE)
        _run(eng, 300)
        bowl = Machine.read(eng.state)
    assert _compiled() == before + 1
    before += 1
    # (driven from rest: the shaft turns, and the bowl moves on its springs)
    assert bowl["shaft"][1] > 0.0 and np.abs(bowl["q"]).max() > 0.0
    with pool.scope():
        again = _run(_engine(), 300)
    assert _compiled() == before
    _same(one_way, again)


def test_an_engine_whose_fields_move_by_kernels_gives_the_same_bits(monkeypatch):
    """Off the CPU the fields are loaded, read and zeroed by kernels, and an engine's first
    mid-step velocities copied by one (vibrobowl.kernels.views.available false): a new
    engine and a reused one step to the bits of an engine on the CPU's memory path."""
    runs = []
    with pool.scope():
        a = _run(_engine())
        monkeypatch.setattr(views, "available", lambda: False)
        runs.append(_run(_engine()))  # (new objects: the first's are still lent)
    with pool.scope():
        runs.append(_run(_engine()))  # (reused: zeroed and loaded by kernels)
    for b in runs:
        _same(a, b)


@PATHS
def test_a_reused_objects_fields_are_zero_even_where_they_held_nan_or_inf(path, monkeypatch):
    """A pooled object handed out again has every field zero, as a new one: vectors and
    matrices too, where the last user left NaN or infinity (a run that diverged), which
    scaling by zero would keep."""
    import taichi as ti

    from vibrobowl.kernels import runtime

    runtime.init(precision="f64", threads=1)
    _path(path, monkeypatch)

    @ti.data_oriented
    class Owner:
        def __new__(cls):
            return pool.take(cls, ("zeroing test",))

        def __init__(self):
            F = pool.Fields(self)
            self.s = F.scalar(ti.f32, 5)
            self.v = F.vector(3, ti.f64, 5)
            self.m = F.matrix(2, 3, ti.f32, (2, 4))
            self.z = F.vector(2, ti.f64, ())
            F.done()

    bad = [np.nan, np.inf, -np.inf]
    with pool.scope():
        first = Owner()
        fields = (first.s, first.v, first.m, first.z)
        pool.load([(f, np.resize(bad, pool._shape(f))) for f in fields])
        assert np.isnan(first.v.to_numpy()).any()  # (what the zeroing must clear)
    with pool.scope():
        again = Owner()
        assert again is first
        for f, zeros in zip(fields, pool.read(fields), strict=True):
            np.testing.assert_array_equal(zeros, np.zeros(pool._shape(f)))


def test_objects_in_use_are_not_handed_out_and_other_shapes_get_their_own():
    with pool.scope():
        first = _engine()
        second = _engine()  # the first is still in use: new objects
        assert first.model is not second.model and first.work is not second.work
        third = h.engine(X[:2], v=V[:2], gravity=(0.0, 0.0, -9.81))
        assert third.model is not first.model and third.model.n == 2


def test_a_new_seed_keeps_taichi_and_another_precision_empties_the_pool():
    from vibrobowl.kernels import runtime

    runtime.init(precision="f64", threads=1, seed=1)
    with pool.scope():
        _engine()
    program = h.taichi_program()
    assert pool._free  # (the engine's objects, free again)
    runtime.init(precision="f64", threads=1, seed=7)  # (no kernel draws Taichi's numbers)
    assert h.taichi_program() is program and pool._free
    runtime.init(precision="f32", threads=1, seed=7)  # a restart: every field is gone
    assert h.taichi_program() is not program and not pool._free


@PATHS
def test_one_load_stores_what_from_numpy_stores(path, monkeypatch):
    """pool.load: each field holds the bits its own ``from_numpy`` gives (f64 values cast
    to f32 and i8 as Taichi casts them; vectors, matrices, 2-d and 0-d fields); through
    the fields' memory no kernel but one for the fields' tree (its address); by a kernel,
    one for the set, compiled on the first load only. A wrong shape writes nothing."""
    import taichi as ti

    from vibrobowl.kernels import runtime

    runtime.init(precision="f64", threads=1)
    _path(path, monkeypatch)
    rng = np.random.default_rng(3)
    kinds = [
        (lambda: ti.field(ti.f32, 17), rng.normal(size=17) * 1e3),
        (lambda: ti.Vector.field(3, ti.f64, (4, 5)), rng.normal(size=(4, 5, 3))),
        (lambda: ti.Matrix.field(3, 3, ti.f32, 7), rng.normal(size=(7, 3, 3))),
        (lambda: ti.field(ti.i32, 9), rng.integers(-1000, 1000, 9)),
        (lambda: ti.field(ti.i8, 3), np.array([True, False, True])),
        (lambda: ti.Vector.field(6, ti.f64, ()), rng.normal(size=6)),
        (lambda: ti.field(ti.i32, ()), np.array(-4)),
        # (fields of one shape share the kernel's loop: other types and widths)
        (lambda: ti.Vector.field(2, ti.i32, 17), rng.integers(-1000, 1000, (17, 2))),
        (lambda: ti.field(ti.f64, (4, 5)), rng.normal(size=(4, 5))),
        (lambda: ti.field(ti.f64, ()), np.array(2.5)),
    ]
    loaded = [make() for make, _ in kinds]
    direct = [make() for make, _ in kinds]
    for field, (_, values) in zip(direct, kinds):
        field.from_numpy(values)
    before = _compiled()
    pool.load([(f, v) for f, (_, v) in zip(loaded, kinds)])
    compiled = _compiled() - before
    if path == "kernel":
        assert compiled == 1  # one kernel for the ten fields
    else:
        assert compiled <= 1  # at most the fields' tree's address
    for a, b in zip(loaded, direct):
        assert a.to_numpy().dtype == b.to_numpy().dtype
        np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    again = [v * 2 for _, v in kinds[:4]]
    before = _compiled()
    pool.load(list(zip(loaded[:4], again)))  # another set of fields: its own kernel
    pool.load(list(zip(loaded[:4], again)))  # the same set: compiled already
    assert _compiled() - before == (1 if path == "kernel" else 0)
    assert loaded[0].to_numpy()[0] == np.float32(again[0][0])
    with pytest.raises(ValueError, match=r"shape \(16,\) for a field of shape \(17,\)"):
        pool.load([(loaded[3], np.zeros(9)), (loaded[0], np.zeros(16))])
    assert loaded[3].to_numpy()[0] == again[3][0]  # (nothing written)


@PATHS
def test_one_read_gives_what_to_numpy_gives(path, monkeypatch):
    """pool.read: each array is its field's ``to_numpy`` (type, shape, bits), a copy; by a
    kernel, one for the set; through the memory, none; what load stored, read returns."""
    import taichi as ti

    from vibrobowl.kernels import runtime

    runtime.init(precision="f64", threads=1)
    _path(path, monkeypatch)
    rng = np.random.default_rng(5)
    fields = [
        ti.field(ti.f32, 11),
        ti.Vector.field(3, ti.f64, (2, 6)),
        ti.Matrix.field(2, 3, ti.f32, 4),
        ti.field(ti.i8, 5),
        ti.Vector.field(4, ti.f64, ()),
        ti.field(ti.i32, ()),
        ti.Vector.field(2, ti.i32, 11),  # (the shapes above again: their loops are shared)
        ti.field(ti.f64, (2, 6)),
        ti.Matrix.field(3, 2, ti.f64, ()),
    ]
    values = [rng.normal(size=pool._shape(f)) * 100 for f in fields]
    pool.load(zip(fields, values))
    before = _compiled()
    arrays = pool.read(fields)
    assert _compiled() - before == (1 if path == "kernel" else 0)
    for field, array in zip(fields, arrays):
        expected = field.to_numpy()
        assert array.dtype == expected.dtype and array.shape == expected.shape
        np.testing.assert_array_equal(array, expected)
    np.testing.assert_array_equal(arrays[1], values[1])  # (f64: what was loaded, exactly)
    arrays[1][...] = 0.0  # (a copy: the field keeps its values)
    np.testing.assert_array_equal(fields[1].to_numpy(), values[1])


def test_a_fields_memory_as_numpy_is_the_field():
    """vibrobowl.kernels.views.array: the field's ``to_numpy`` in shape, type and values,
    for scalar, vector, matrix and struct fields of 0 to 2 indices in trees made one after
    the other; a write to it is a write to the field (a kernel reads it)."""
    import taichi as ti
    from taichi.lang.matrix import MatrixField

    from vibrobowl.kernels import runtime

    runtime.init(precision="f64", threads=1)
    rng = np.random.default_rng(11)

    @ti.dataclass
    class Pair:
        a: ti.f32
        v: ti.types.vector(3, ti.f64)
        k: ti.i8

    def made():
        pairs = Pair.field(shape=9)
        return [
            ti.field(ti.f32, 13),
            ti.Vector.field(3, ti.f64, 7),
            ti.field(ti.i8, (5, 3)),
            ti.Matrix.field(2, 3, ti.f32, 4),
            ti.field(ti.i32, ()),
            ti.Vector.field(3, ti.f64, (6, 2)),
            ti.Vector.field(2, ti.f64, ()),
            *(pairs.get_member_field(k) for k in pairs.keys),
        ]

    @ti.kernel
    def total(f: ti.template()) -> ti.f64:
        s = 0.0
        for i in ti.grouped(f):
            if ti.static(isinstance(f, MatrixField)):
                s += ti.cast(f[i], ti.f64).sum()
            else:
                s += f[i]
        return s

    for tree in range(2):  # (the second tree's fields after the first's kernels ran)
        fields = made()
        for field in fields:
            expected = rng.integers(-50, 50, pool._shape(field))
            pool.load([(field, expected)])
            got = views.array(field)
            assert got.shape == field.to_numpy().shape and got.dtype == field.to_numpy().dtype
            np.testing.assert_array_equal(got, field.to_numpy(), err_msg=f"{tree}: {field}")
            np.testing.assert_array_equal(got, expected)
            got[...] = 1
            assert total(field) == got.size


def test_a_model_without_a_mesh_is_not_served_by_a_free_one_with_a_mesh():
    # A bare model's grid and mesh lengths (1 face, 2 start entries, …) fit any mesh
    # model's, but whether a mesh is there is compiled in: served by the mesh model's
    # objects it would run on that model's kernels, which test a floor no longer there.
    z0, dt, steps = 0.0031, 2e-6, 20000
    with pool.scope():
        on_mesh = h.engine([[0.0, 0.0, z0]], gravity=(0.0, 0.0, -9.81), dt=dt, mesh=h.floor_mesh(4))
        model = on_mesh.model
        on_mesh.run(steps)
        assert abs(views.read(on_mesh.state.x)[0, 2] - h.R) < 2e-4  # resting on the floor
    with pool.scope():
        bare = h.engine([[0.0, 0.0, z0]], gravity=(0.0, 0.0, -9.81), dt=dt)
        assert bare.model is not model
        bare.run(steps)
        t = steps * dt  # in free fall: no floor
        np.testing.assert_allclose(views.read(bare.state.x)[0, 2], z0 - 9.81 * t * t / 2, atol=1e-6)
