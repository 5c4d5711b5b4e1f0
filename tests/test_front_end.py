"""Taichi's front end doing less of the same work again (vibrobowl.kernels.front_end): every
answer it keeps is Taichi's own — the text each node gets in the IR's debug information and
in a compile error, a function's source, a line's rewrap, whether a decoration is in a class
body — and it is in place before any kernel module's function is decorated; Taichi's vector
and matrix helpers built from their elements give the bits of Taichi's own."""

import importlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import taichi as ti
from taichi.lang import kernel_impl
from taichi.lang.ast import ast_transformer_utils
from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

from vibrobowl.kernels import front_end, runtime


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


@pytest.fixture
def checked():
    """Every kept answer handed out again is compared with Taichi's own (and raises if it
    differs)."""
    runtime.init(precision="f64", threads=1)
    assert front_end.state["originals"]  # (Taichi 1.7: the front end's answers are kept)
    front_end.state["check"] = True
    yield
    front_end.state["check"] = False


def test_kept_answers_are_taichis_and_kernels_compute_the_same(checked):
    @ti.kernel
    def first(x: ti.f64) -> ti.f64:
        return _sum_of_twice(x, x) + _twice(x)

    @ti.kernel
    def second(x: ti.f64) -> ti.f64:
        return _sum_of_twice(x, 3.0)

    hits = front_end.state["hits"]
    assert first(1.5) == 9.0 and second(1.0) == 8.0
    # (the functions' sources, lines and nodes again: kept, and compared)
    assert front_end.state["hits"] > hits


def test_a_compile_error_reads_as_taichis():
    runtime.init(precision="f64", threads=1)

    @ti.func
    def _broken(a):
        return a * undefined_name  # noqa: F821

    def failing():
        @ti.kernel
        def k(x: ti.f64) -> ti.f64:
            return _twice(x) + _broken(x)

        return k

    kept = _compile_error(failing())
    assert _compile_error(failing()) == kept  # (the second from what was kept)
    originals = front_end.state["originals"]
    # Taichi's own positions, source lookups and rewrap for a moment
    swapped = [(ASTTransformerContext, "get_pos_info"), (ast_transformer_utils, "TextWrapper")]
    swapped += [(kernel_impl, name) for name in ("getsourcelines", "getsourcefile", "textwrap")]
    patched = [getattr(owner, name) for owner, name in swapped]
    for owner, name in swapped:
        setattr(owner, name, originals[name])
    try:
        assert _compile_error(failing()) == kept  # Taichi's own text
    finally:
        for (owner, name), value in zip(swapped, patched):
            setattr(owner, name, value)
    assert "undefined_name" in kept and "^" in kept and "test_front_end.py" in kept


def test_a_position_line_wraps_as_textwrap_wraps_it():
    """The quick wrap of a node's line and caret line is textwrap's at Taichi's width: on
    every line of the kernels' sources, each as a caret line too, and on lines that it must
    leave to textwrap (tabs, other whitespace, longer than the width)."""
    reference = textwrap.TextWrapper(width=80)
    quick = ast_transformer_utils.TextWrapper(width=80)
    assert type(quick) is not textwrap.TextWrapper  # (the quick one is in place)
    kernels = Path(front_end.__file__).parent
    lines = [line for f in sorted(kernels.glob("*.py")) for line in f.read_text().splitlines()]
    carets = [" " * (len(line) - len(line.lstrip())) + "^" * len(line.strip()) for line in lines]
    odd = ["", " ", "    ", "x" * 80, "x" * 81, " " * 79 + "^", "a\tb", "\tindented", "a\rb"]
    odd += ["trailing   ", "  lead and trail  ", "a\x0cb", "x " * 45, "non\xa0breaking"]
    for text in lines + carets + [c + " " * 20 for c in carets[:200]] + odd:
        assert quick.wrap(text) == reference.wrap(text), repr(text)
    assert len(lines) > 1000


def test_class_bodies_are_told_from_module_level_as_taichi_tells_them(checked, tmp_path):
    # a kernel in a class body: Taichi binds it to the instance only if it is found there
    @ti.data_oriented
    class Doubler:
        def __init__(self):
            self.factor = 2.0

        @ti.kernel
        def apply(self, x: ti.f64) -> ti.f64:
            return x * self.factor

    assert Doubler().apply(4.0) == 8.0
    # a module's top level, decorated while the module is imported (the calling frame is
    # the import machinery's, with no source file): each answer compared with Taichi's
    (tmp_path / "front_end_probe.py").write_text(
        "import taichi as ti\n\n\n@ti.func\ndef f(a):\n    return a + 1.0\n\n\n"
        "@ti.kernel\ndef k(x: ti.f64) -> ti.f64:\n    return f(x)\n"
    )
    sys.path.insert(0, str(tmp_path))
    try:
        probe = importlib.import_module("front_end_probe")
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("front_end_probe", None)
    assert probe.k(1.0) == 2.0


def _declared(depth):
    """Fields and an ndarray made ``depth`` calls deep (a recursion past 3 repeats: the
    stack text that traceback folds)."""
    if depth > 0:
        return _declared(depth - 1)
    return ti.field(ti.f64, shape=3), ti.Vector.field(3, ti.f32, shape=2), ti.ndarray(ti.i32, 4)


def test_a_declaration_stack_reads_as_taichis(checked):
    """Each field's, gradient's, layout's and ndarray's stack text is Taichi's own (the
    check compares every one), from kept frames when a stack is made again."""
    from taichi.lang import _ndarray, impl, matrix, snode, util

    original = front_end.state["originals"]["get_traceback"]
    assert all(m.get_traceback is not original for m in (util, impl, snode, matrix, _ndarray))
    kept = len(front_end._kept["frames"])
    for depth in (0, 2, 0, 6):  # (6: a folded recursion, Taichi's own text)
        made = _declared(depth)
    assert len(front_end._kept["frames"]) > kept
    assert made[0].to_numpy().shape == (3,)
    # the text itself as Taichi gives it, down to this test's frame and line (stacklevel 0)
    text, taichis = util.get_traceback(0), original(0)
    assert text == taichis
    assert "test_a_declaration_stack_reads_as_taichis" in text and "get_traceback(0)" in text


# in a fresh interpreter, by the imports a run makes (vibrobowl.dem.engine imports the
# kernel modules; the HDF5 writer's exposure maps import kernels.maps), the functions and
# kernels of every vibrobowl.kernels module with their counters, and the counters at which
# the front end was eased
_DECORATED = """
import json, sys
import vibrobowl.dem.engine, vibrobowl.metrics.exposure
from vibrobowl.kernels import front_end
made = [
    ("func", name, obj.func.func_id)
    if getattr(obj, "_is_taichi_function", False)
    else ("kernel", name, obj._primal.kernel_counter)
    for mod_name, mod in list(sys.modules.items())
    if mod_name.startswith("vibrobowl.kernels.")
    for name, obj in vars(mod).items()
    if getattr(obj, "_is_taichi_function", False) or getattr(obj, "_is_wrapped_kernel", False)
    if getattr(obj, "__module__", None) == mod_name
]
print(json.dumps({"made": made, "first": front_end.state["first"]}))
"""


def test_in_place_before_the_kernel_modules_decorate_anything():
    """Every function and kernel of vibrobowl.kernels, imported as a run imports them, was
    decorated after the front end was eased (Taichi counts both from its import)."""
    out = subprocess.run(
        [sys.executable, "-c", _DECORATED], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    found = json.loads(out.stdout.strip().splitlines()[-1])
    made, first = found["made"], found["first"]
    assert sum(kind == "func" for kind, _, _ in made) > 50
    assert any(kind == "kernel" for kind, _, _ in made)
    assert [name for kind, name, n in made if n < first[kind]] == []


def _every_helper():
    """A kernel that writes, per row, what each vector and matrix helper makes of an f32
    vector pair ``a``, ``b`` and f64 matrices ``m``, ``n`` (as f64: an f32's cast is exact)."""

    @ti.func
    def put(out: ti.template(), i, at: ti.template(), v: ti.template()):
        for q in ti.static(range(len(v))):
            out[i, at + q] = ti.cast(v[q], ti.f64)

    @ti.kernel
    def run(
        a: ti.template(), b: ti.template(), m: ti.template(), n: ti.template(), out: ti.template()
    ):
        for i in range(a.shape[0]):
            x, y, big, other = a[i], b[i], m[i], n[i]
            flat = big.transpose()
            put(out, i, 0, [x.dot(y), x.norm(), x.norm_sqr(), x.sum(), big.sum(), big.norm()])
            put(out, i, 6, x.cross(y))
            put(out, i, 9, [ti.Vector([x[0], x[1]]).cross(ti.Vector([y[0], y[1]]))])
            put(out, i, 10, big @ x)
            put(out, i, 13, x @ big)
            put(out, i, 16, [x @ y, (x - y).norm(), x.dot(big @ y), (big @ other)[1, 2]])
            put(out, i, 20, [flat[r, c] for r in ti.static(range(3)) for c in ti.static(range(3))])
            prod = big @ other
            put(out, i, 29, [prod[r, c] for r in ti.static(range(3)) for c in ti.static(range(3))])

    return run


def test_the_vector_and_matrix_helpers_built_from_elements_give_taichis_bits():
    """dot, norm, norm_sqr, sum, cross, transpose and @ (vectors and matrices, f32 and f64
    mixed) compiled from their elements give, bit for bit, what Taichi's own helpers give:
    on random values and on signed zeros, infinities, NaN, subnormals and overflow."""
    runtime.init(precision="f32", threads=1)
    assert front_end.state["originals"].get("matrix_ops")  # (Taichi 1.7: in place)
    rng = np.random.default_rng(7)
    rows = 64
    x = rng.normal(size=(rows, 3)).astype(np.float32)
    y = rng.normal(size=(rows, 3)).astype(np.float32)
    big = rng.normal(size=(rows, 3, 3))
    other = rng.normal(size=(rows, 3, 3))
    odd = [-0.0, 0.0, np.inf, -np.inf, np.nan, 1e-40, 3e38, -2.5]
    for k, v in enumerate(odd):
        x[k, k % 3], y[k, (k + 1) % 3] = v, -v
        big[k, k % 3, (k + 2) % 3], other[k, 1, k % 3] = v, v
    x[20], y[21], big[22] = -0.0, 0.0, -0.0  # (whole zero vectors and matrices)
    fields = [ti.Vector.field(3, ti.f32, rows) for _ in range(2)]
    fields += [ti.Matrix.field(3, 3, ti.f64, rows) for _ in range(2)]
    for f, values in zip(fields, (x, y, big, other)):
        f.from_numpy(values)
    built = front_end.state["built"]
    elementwise = ti.field(ti.f64, (rows, 38))
    _every_helper()(*fields, elementwise)
    assert front_end.state["built"] > built + 10
    built = front_end.state["built"]
    taichis = ti.field(ti.f64, (rows, 38))
    with front_end.taichis_helpers():
        _every_helper()(*fields, taichis)
    assert front_end.state["built"] == built  # (Taichi's own, all of them)
    ours, theirs = elementwise.to_numpy(), taichis.to_numpy()
    assert (
        np.isnan(theirs).any()
        and np.isinf(theirs).any()
        and (np.signbit(theirs) & (theirs == 0)).any()
    )
    differ = ours.view(np.uint64) != theirs.view(np.uint64)
    assert not differ.any(), (
        f"{differ.sum()} of {differ.size} values differ, the first at {np.argwhere(differ)[0]}"
    )
    # outside a kernel, Taichi's own
    assert ti.Vector([1.0, 2.0, 3.0]).dot(ti.Vector([4.0, 5.0, 6.0])) == 32.0
    assert front_end.state["built"] == built


_TAICHI_AFTER = """
import json, sys
import vibrobowl
assert "taichi" not in sys.modules and "vibrobowl.kernels.front_end" in sys.modules
from vibrobowl.kernels import front_end
import taichi
from taichi.lang import kernel_impl
counts = {"tests": front_end.state["class_tests"], "funcs": kernel_impl.Func.function_counter}
print(json.dumps(dict(counts, kept=sorted(front_end.state["originals"]))))
"""


def test_imported_before_taichi_it_eases_taichis_own_import():
    """vibrobowl imports no Taichi, and a Taichi imported after it finds every part of the
    front end in place, the class-body test from Taichi's own first decoration on."""
    out = subprocess.run(
        [sys.executable, "-c", _TAICHI_AFTER], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert found["funcs"] > 50 and found["tests"] >= found["funcs"]
    assert set(found["kept"]) >= {"_inside_class", "get_pos_info", "getsourcelines", "matrix_ops"}
