"""Taichi's front end with its source positions kept (vibrobowl.kernels.runtime): the text
each node gets, in the IR's debug information and in a compile error, is Taichi's own."""

import pytest
import taichi as ti
from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

from vibrobowl.kernels import runtime


@ti.func
def _twice(a):
    return a * 2.0


@ti.func
def _sum_of_twice(a, b):
    # (two unary minus nodes on one line that end at one column: told apart by their start)
    return _twice(a) + --_twice(b)


def _compile_error(kernel) -> str:
    with pytest.raises(ti.TaichiCompilationError) as caught:
        kernel(1.0)
    return str(caught.value)


def test_the_kept_positions_are_taichis_and_the_errors_read_the_same():
    runtime.init(precision="f64", threads=1)
    assert runtime._positions["original"] is not None  # (Taichi 1.7: the memo is on)
    runtime._positions["check"] = True  # every position handed out again is compared
    try:

        @ti.kernel
        def first(x: ti.f64) -> ti.f64:
            return _sum_of_twice(x, x) + _twice(x)

        @ti.kernel
        def second(x: ti.f64) -> ti.f64:
            return _sum_of_twice(x, 3.0)

        hits = runtime._positions["hits"]
        assert first(1.5) == 9.0 and second(1.0) == 8.0
        assert runtime._positions["hits"] > hits  # (the functions' nodes again: kept)
    finally:
        runtime._positions["check"] = False

    @ti.func
    def _broken(a):
        return a * undefined_name  # noqa: F821

    def failing():
        @ti.kernel
        def k(x: ti.f64) -> ti.f64:
            return _twice(x) + _broken(x)

        return k

    kept = _compile_error(failing())
    assert _compile_error(failing()) == kept  # (the second from the memo)
    memoised = ASTTransformerContext.get_pos_info
    ASTTransformerContext.get_pos_info = runtime._positions["original"]
    try:
        assert _compile_error(failing()) == kept  # Taichi's own text
    finally:
        ASTTransformerContext.get_pos_info = memoised
    assert "undefined_name" in kept and "^" in kept and "test_front_end.py" in kept
