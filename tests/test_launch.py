"""The quick launch of the step's kernel (vibrobowl.kernels.launch.Quick): the results of
Taichi's own launch, and Taichi's launch wherever the quick one cannot be sure."""

import numpy as np
import taichi as ti

from helpers import dem as h
from vibrobowl.dem import pool
from vibrobowl.kernels import runtime
from vibrobowl.kernels.launch import Quick


def _quick_ones():
    runtime.init(precision="f64")
    acc = ti.field(ti.f64, 8)

    @ti.kernel
    def step(dt: float, drift: ti.i32, k: ti.i32, n: ti.u32) -> ti.f64:
        worst = ti.cast(0.0, ti.f64)
        for i in range(8):
            acc[i] += dt * (i + 1) + drift - 0.5 * k + ti.cast(n, ti.f64)
            ti.atomic_max(worst, acc[i])
        return worst

    @ti.kernel
    def count(a: ti.i32, b: ti.i32) -> ti.i32:
        return a * b - 7

    @ti.kernel
    def scale(f: float):
        for i in range(8):
            acc[i] *= f

    return acc, step, count, scale


def test_the_quick_launch_gives_taichis_results_and_skips_taichis_call():
    acc, step, count, scale = _quick_ones()
    quick = Quick(step)
    calls = 0
    primal = step._primal
    taichi_call = type(primal).__call__

    def counted(self, *args, **kwargs):
        nonlocal calls
        calls += 1
        return taichi_call(self, *args, **kwargs)

    type(primal).__call__ = counted
    try:
        got = [quick(0.25 * j, j % 2, j, 3 + j) for j in range(20)]
    finally:
        type(primal).__call__ = taichi_call
    assert calls == 1  # (the first launch only: it compiles and binds)
    acc.fill(0.0)
    want = [step(0.25 * j, j % 2, j, 3 + j) for j in range(20)]
    assert got == want and acc.to_numpy()[7] == want[-1]
    assert all(isinstance(v, float) for v in got)
    q_count, q_scale = Quick(count), Quick(scale)
    assert (
        [q_count(j, -j) for j in range(5)]
        == [count(j, -j) for j in range(5)]
        == [-7 - j * j for j in range(5)]
    )
    before = acc.to_numpy()
    assert q_scale(0.5) is None and q_scale(4.0) is None
    np.testing.assert_array_equal(acc.to_numpy(), before * 2.0)


def test_a_field_made_between_launches_goes_through_taichi_and_is_usable():
    acc, step, _, _ = _quick_ones()
    quick = Quick(step)
    quick(1.0, 0, 0, 0)
    bound = quick._bound
    late = ti.field(ti.f64, 4)  # (not placed yet: the next launch materialises it)
    assert quick(1.0, 0, 0, 0) == step(1.0, 0, 0, 0) - 8.0
    late.fill(2.5)
    np.testing.assert_array_equal(late.to_numpy(), np.full(4, 2.5))
    assert quick._bound is not None and quick._bound[1] is bound[1]
    assert quick(0.0, 1, 0, 0) == acc.to_numpy().max()


def test_a_kernel_with_template_arguments_is_launched_by_taichi():
    runtime.init(precision="f64")
    a, b = ti.field(ti.f64, 3), ti.field(ti.f64, 3)

    @ti.kernel
    def add(x: ti.template(), v: float):
        for i in range(3):
            x[i] += v

    quick = Quick(add)
    for field, v in ((a, 1.5), (b, -2.0), (a, 0.5)):
        quick(field, v)
    assert quick._bound is None
    np.testing.assert_array_equal(a.to_numpy(), np.full(3, 2.0))
    np.testing.assert_array_equal(b.to_numpy(), np.full(3, -2.0))


def test_an_engine_steps_to_the_same_bits_launched_quickly_or_by_taichi():
    with pool.scope():
        eng = h.trio_engine()
        assert all(isinstance(k, Quick) for k in eng._k)
        quick = h.trio_run(eng, 3000)
        # (they did launch quickly; all but the long rows' fill, which this bed never needs,
        # and the coupled machine's kernel, which a one-way engine never launches)
        idle = ("fill_long", "advance")
        assert all(k._bound is not None for n, k in eng._k._asdict().items() if n not in idle)
        assert eng._k.fill_long._bound is None and eng._k.advance._bound is None
    del eng
    with pool.scope():  # (the same objects again, compiled: only the launch differs)
        eng = h.trio_engine()
        eng._k = type(eng._k)(*(k._kernel for k in eng._k))  # (Taichi's launch, all seven)
        taichi = h.trio_run(eng, 3000)
    assert np.all(quick["dissipated"].sum(axis=0) > 0.0)
    for key, value in quick.items():
        if key == "energy":
            assert value == taichi[key]
        else:
            np.testing.assert_array_equal(value, taichi[key], err_msg=key)
