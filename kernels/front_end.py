"""Taichi's Python front end made to do less of the same work again: for Taichi 1.7 only.

Taichi turns every kernel into its IR by walking the Python source's AST, and inlines each
``ti.func`` by walking its source again at every place it is called. In a fresh process
(every command-line run, every sweep case) that walk runs for every kernel even when the
offline cache then answers with the compiled kernel, and it repeats work whose result
depends on nothing that changes within a process:

1. **source positions** — for every AST node it formats the source line with a caret
   marker (a compile error's position, the IR's debug information), most of them again
   and again (a function inlined in several places, the same function in several
   kernels). The text is a function of the source and the node's span alone, so it is
   kept and handed out again;
2. **the source of a function** — each inlining looks the function up in its file again
   (``inspect``'s source lookup runs the tokenizer to find the block's end) and rewraps
   every line (``textwrap.fill``). A code object's source does not change in a process,
   so both are kept;
3. **a position's rewrap** — the first time a node's text is made, Taichi wraps its
   source line and its caret line at 80 columns with ``textwrap``, whose chunking is most
   of that text's cost; a line that fits in the width and holds no whitespace but spaces
   comes out of it as itself less its trailing spaces, so such a line is given that way
   (any other goes to ``textwrap`` once, its answer kept for the line's other nodes);
4. **class or not** — each ``@ti.func`` and ``@ti.kernel`` asks whether it is applied in
   a class body by reading the line of the calling frame with ``inspect.getframeinfo``;
   at a module's top level that frame is the import machinery's, whose file does not
   exist, and each such lookup then walks every loaded module. The same line is read here
   straight from ``linecache``;
5. **Taichi's vector and matrix helpers** — ``dot``, ``norm``, ``norm_sqr``, ``sum``,
   ``cross``, ``transpose`` and ``@`` are ``ti.func``\\ s of Taichi's own (``matrix_ops``),
   so each use walks their source again, static loops and all: in the step's kernel about
   half of the front end's time went to them. In a kernel they are built here straight
   from their elements, as Python: the arguments copied as an inlined function's are, the
   same operations on the same elements in the same order, so the kernel computes the same
   bits (outside a kernel, and for any argument they are not written for, Taichi's own
   runs). :func:`taichis_helpers` switches them back;
6. **a declaration's stack** — every field Taichi makes (its gradient's too, every
   ``dense`` of its layout, every ndarray) keeps the text of the stack that made it, for an
   error that names where a field was declared: ``traceback.extract_stack`` looks up and
   formats every frame's line again, at each of hundreds of fields a model. A frame's text
   is a function of its code and line alone, so each is kept and the stack's text joined
   from them (a stack with a recursion that ``traceback`` would fold goes to Taichi's own).

Each of 1–4 and 6 keeps Taichi's results: :data:`state` ``check`` makes every kept answer
be compared with Taichi's own (tests/test_front_end.py). This module is imported by the
kernel modules that import no other (``real``, ``status``, ``triangle``, ``machine``), so it
is in place before any of this package's functions is decorated. Imported before Taichi is
(by ``vibrobowl/__init__.py``), it imports no Taichi itself: it waits for Taichi's import,
and 4 is in place before Taichi's own 93 decorations at its import too (their class-body
test was about a quarter of Taichi's import).
"""

from __future__ import annotations

import contextlib
import functools
import importlib.abc
import importlib.machinery
import linecache
import sys
import textwrap
import traceback

# Taichi's originals of what is replaced (none where this Taichi is not the one they are
# known for: nothing is replaced then), how often a kept answer was handed out again, and
# whether to compare each with Taichi's own
state: dict = {"originals": {}, "hits": 0, "check": False, "class_tests": 0}
_kept: dict = {"positions": {}, "lines": {}, "files": {}, "fills": {}, "wraps": {}, "frames": {}}


def _reuse(table: str, key, compute):
    """The kept answer of ``table`` for ``key``, or ``compute()`` kept."""
    memo = _kept[table]
    value = memo.get(key)
    if value is None:
        value = memo[key] = compute()
    else:
        state["hits"] += 1
        if state["check"] and value != compute():
            raise AssertionError(f"a kept {table} answer differs from Taichi's: {key!r}")
    return value


def _keep_positions(context_class) -> None:
    original = context_class.get_pos_info
    state["originals"]["get_pos_info"] = original

    def get_pos_info(ctx, node):
        # (the source's place: file, first line, indent and function; the node's span)
        key = (
            ctx.file,
            ctx.lineno_offset,
            ctx.indent,
            ctx.func.func.__qualname__,
            type(node),
            node.lineno,
            node.col_offset,
            node.end_lineno,
            node.end_col_offset,
        )
        return _reuse("positions", key, lambda: original(ctx, node))

    context_class.get_pos_info = get_pos_info


class _KeptText:
    """``textwrap`` as Taichi's kernel module uses it (``fill`` of one source line,
    ``dedent``), each line's fill kept."""

    dedent = staticmethod(textwrap.dedent)

    @staticmethod
    def fill(text, **options):
        key = (text, *sorted(options.items()))
        return _reuse("fills", key, lambda: textwrap.fill(text, **options))


class _Wrapper(textwrap.TextWrapper):
    """Taichi's position wrapper (``TextWrapper(width=80)``, its other options the
    defaults), with what the defaults make of a line that fits given at once."""

    _OTHER_WHITESPACE = frozenset("\t\n\x0b\x0c\r")  # (textwrap's whitespace, less " ")

    def wrap(self, text):
        if len(text) <= self.width and self._OTHER_WHITESPACE.isdisjoint(text):
            line = text.rstrip(" ")
            lines = [line] if line else []
            if state["check"] and lines != super().wrap(text):
                raise AssertionError(f"a quick wrap differs from textwrap's: {text!r}")
            return lines
        # (a longer line, as many times as it has nodes: textwrap's answer kept)
        key = (self.width, text)
        return list(_reuse("wraps", key, lambda: tuple(super(_Wrapper, self).wrap(text))))


def _wrap_positions_quickly(module) -> None:
    state["originals"]["TextWrapper"] = module.TextWrapper
    module.TextWrapper = _Wrapper


def _keep_sources(module) -> None:
    lines, file = module.getsourcelines, module.getsourcefile
    state["originals"].update(getsourcelines=lines, getsourcefile=file, textwrap=module.textwrap)

    def getsourcelines(func):
        code = getattr(func, "__code__", None)  # (a function's: its source is fixed)
        if code is None:
            return lines(func)
        src, first = _reuse("lines", code, lambda: tuple(lines(func)))
        return list(src), first

    def getsourcefile(func):
        code = getattr(func, "__code__", None)
        if code is None:
            return file(func)
        return _reuse("files", code, lambda: file(func))

    module.getsourcelines, module.getsourcefile = getsourcelines, getsourcefile
    module.textwrap = _KeptText


def _inside_class_from_linecache(module) -> None:
    if "_inside_class" in state["originals"]:  # (in place since Taichi's import)
        return
    if not hasattr(module, "_inside_class") or not hasattr(
        module, "_KERNEL_CLASS_STACKFRAME_STMT_RES"
    ):
        return
    original = module._inside_class
    patterns = module._KERNEL_CLASS_STACKFRAME_STMT_RES
    state["originals"]["_inside_class"] = original

    def inside_class(level_of_class_stackframe):
        state["class_tests"] += 1
        # Taichi's test: the first statement at the frame's line starts a class (or is a
        # data_oriented decorator); a frame with no source (the import machinery's) is not
        try:
            frame = sys._getframe(level_of_class_stackframe)
        except ValueError:  # (no such frame: Taichi's answer too)
            return False
        filename = frame.f_code.co_filename
        linecache.checkcache(filename)
        line = linecache.getline(filename, frame.f_lineno, frame.f_globals).strip()
        found = any(p.match(line) for p in patterns) if line else False
        if state["check"]:
            # (one frame more: Taichi's counts from its own caller)
            if found != original(level_of_class_stackframe + 1):
                raise AssertionError(f"class-body check differs from Taichi's: {filename}")
        return found

    module._inside_class = inside_class


def _frame_text(frame, lineno) -> str:
    """``traceback``'s text of one frame stopped at ``lineno``."""
    return "".join(traceback.format_list(traceback.StackSummary.extract([(frame, lineno)])))


def _keep_declaration_stacks(util, owners) -> None:
    original = util.get_traceback
    state["originals"]["get_traceback"] = original
    frames = _kept["frames"]

    def get_traceback(stacklevel=1):
        # (Taichi's: traceback.extract_stack() from its own frame, less that frame and
        # stacklevel more, oldest first)
        stack = []
        frame = sys._getframe()
        while frame is not None:
            stack.append((frame, frame.f_lineno))
            frame = frame.f_back
        stack.reverse()
        stack = stack[: -1 - stacklevel]
        keys = [(f.f_code, line) for f, line in stack]
        run = 1
        for before, key in zip(keys, keys[1:]):
            run = run + 1 if key == before else 1
            if run > 3:  # (traceback folds a recursion's repeats: its own text then)
                return original(stacklevel + 1)
        parts = []
        for (f, line), key in zip(stack, keys):
            text = frames.get(key)
            if text is None:
                text = frames[key] = _frame_text(f, line)
            parts.append(text)
        text = "".join(parts)
        if state["check"] and text != original(stacklevel + 1):
            raise AssertionError("a kept declaration stack differs from Taichi's")
        return text

    for owner in (util, *owners):
        owner.get_traceback = get_traceback


def _shape(value):
    """The shape of a vector or matrix expression, or None (anything else)."""
    shape = getattr(value, "get_shape", None)
    if shape is None:
        return None
    try:
        return tuple(shape())
    except Exception:  # (an expression that is no tensor: Taichi's own helper says what)
        return None


def _helpers_from_elements(matrix_ops) -> None:
    from taichi.lang import impl, ops
    from taichi.lang.matrix import make_matrix

    copy = impl.expr_init_func  # (what an inlined function does to each argument)

    def at(value, *index):
        return impl.subscript(None, value, *index)

    def reduce(mat, fun):
        # Taichi's _reduce: the first element, then fun(result, next) in row-major order
        mat = copy(mat)
        shape = _shape(mat)
        if len(shape) == 1:
            result = at(mat, 0)
            for i in range(1, shape[0]):
                result = fun(result, at(mat, i))
            return result
        result = at(mat, 0, 0)
        for i in range(shape[0]):
            for j in range(shape[1]):
                if i != 0 or j != 0:
                    result = fun(result, at(mat, i, j))
        return result

    def tensor_sum(mat):
        return reduce(mat, ops.add)

    def norm_sqr(mat):
        mat = copy(mat)
        return reduce(mat * mat, ops.add)

    def norm(mat, eps=0.0):
        mat, eps = copy(mat), copy(eps)
        return ops.sqrt(norm_sqr(mat) + eps)

    def dot(x, y):
        x, y = copy(x), copy(y)
        return reduce(x * y, ops.add)

    def cross(x, y):
        x, y = copy(x), copy(y)
        if _shape(x) == (2,):
            return at(x, 0) * at(y, 1) - at(x, 1) * at(y, 0)
        return make_matrix(
            [
                at(x, 1) * at(y, 2) - at(x, 2) * at(y, 1),
                at(x, 2) * at(y, 0) - at(x, 0) * at(y, 2),
                at(x, 0) * at(y, 1) - at(x, 1) * at(y, 0),
            ]
        )

    def transpose(mat):
        mat = copy(mat)
        rows, cols = _shape(mat)
        return make_matrix([[at(mat, i, j) for i in range(rows)] for j in range(cols)])

    def product(x, y):
        # Taichi's _matmul_helper: each entry a zero of the product's type (x[0, 0]·y[0]·0,
        # a local), then + x[i, k]·y[k] for k in order
        x, y = copy(x), copy(y)
        sx, sy = _shape(x), _shape(y)
        if len(sx) == 1 and len(sy) == 1:
            return dot(x, y)
        if len(sy) == 1:
            zero = impl.expr_init(at(x, 0, 0) * at(y, 0) * 0)
            entries = []
            for i in range(sx[0]):
                entry = zero
                for j in range(sx[1]):
                    entry = entry + at(x, i, j) * at(y, j)
                entries.append(entry)
            return make_matrix(entries)
        zero = impl.expr_init(at(x, 0, 0) * at(y, 0, 0) * 0)
        rows = []
        for i in range(sx[0]):
            row = []
            for j in range(sy[1]):
                entry = zero
                for k in range(sx[1]):
                    entry = entry + at(x, i, k) * at(y, k, j)
                row.append(entry)
            rows.append(row)
        return make_matrix(rows)

    def matmul(x, y):
        x, y = copy(x), copy(y)
        if len(_shape(x)) == 1 and len(_shape(y)) == 2:
            return product(transpose(y), x)
        return product(x, y)

    def vectors(*shapes):  # (vectors of 2 or 3 of one shape: dot, cross)
        return len(shapes[0]) == 1 and shapes[0][0] in (2, 3) and shapes.count(shapes[0]) == 2

    def multipliable(sx, sy):
        inner_x = sx[-1] if len(sx) == 2 else sx[0]
        return 1 <= len(sx) <= 2 and 1 <= len(sy) <= 2 and inner_x == sy[0]

    def tensor(s):  # (a vector or a matrix)
        return bool(s) and len(s) <= 2

    def same_vectors(sx, sy):
        return bool(sx) and len(sx) == 1 and sx == sy

    def pair(test):  # (both arguments tensors, and test of their shapes)
        return lambda sx, sy: bool(sx) and bool(sy) and test(sx, sy)

    # name: (the elementwise version, how many of its arguments are tensors, whether it is
    # written for their shapes)
    plain = {
        "_reduce": (reduce, 1, tensor),
        "sum": (tensor_sum, 1, tensor),
        "norm_sqr": (norm_sqr, 1, tensor),
        "norm": (norm, 1, tensor),
        "dot": (dot, 2, same_vectors),
        "cross": (cross, 2, pair(vectors)),
        "transpose": (transpose, 1, lambda s: bool(s) and len(s) == 2),
        "_matmul_helper": (product, 2, pair(multipliable)),
        "matmul": (matmul, 2, pair(multipliable)),
    }
    if not all(callable(getattr(matrix_ops, name, None)) for name in plain):
        return
    originals = {name: getattr(matrix_ops, name) for name in plain}
    state["originals"]["matrix_ops"] = originals

    def elementwise(original, build, tensors, fits):
        @functools.wraps(original)  # (its attributes too: a Taichi function's marks)
        def helper(*args, **kwargs):
            if impl.inside_kernel() and fits(*(_shape(a) for a in args[:tensors])):
                state["built"] += 1
                return build(*args, **kwargs)
            return original(*args, **kwargs)

        return helper

    state["built"] = 0
    state["helpers"] = {name: elementwise(originals[name], *how) for name, how in plain.items()}
    _use_helpers(matrix_ops, state["helpers"])


def _use_helpers(matrix_ops, helpers) -> None:
    for name, helper in helpers.items():
        setattr(matrix_ops, name, helper)


@contextlib.contextmanager
def taichis_helpers():
    """Taichi's own vector and matrix helpers inside (item 5 of the module switched off:
    tests/test_front_end.py compares the two)."""
    from taichi.lang import matrix_ops

    originals = state["originals"].get("matrix_ops")
    if originals is None:
        yield
        return
    _use_helpers(matrix_ops, originals)
    try:
        yield
    finally:
        _use_helpers(matrix_ops, state["helpers"])


def _install() -> None:
    import taichi as ti

    if ti.__version__[:2] != (1, 7):
        return
    try:
        from taichi.lang import kernel_impl
        from taichi.lang.ast import ast_transformer_utils
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:
        return
    needed = ("getsourcelines", "getsourcefile", "textwrap", "_inside_class")
    if (
        not all(hasattr(kernel_impl, n) for n in needed)
        or not hasattr(ASTTransformerContext, "get_pos_info")
        or getattr(ast_transformer_utils, "TextWrapper", None) is not textwrap.TextWrapper
    ):
        return
    # (the counters of the functions and kernels decorated so far: tests/test_front_end.py)
    state["first"] = {
        "func": kernel_impl.Func.function_counter,
        "kernel": kernel_impl.Kernel.counter,
    }
    _keep_positions(ASTTransformerContext)
    _wrap_positions_quickly(ast_transformer_utils)
    _keep_sources(kernel_impl)
    _inside_class_from_linecache(kernel_impl)
    from taichi.lang import _ndarray, impl, matrix, matrix_ops, snode, util

    _helpers_from_elements(matrix_ops)
    users = (impl, snode, matrix, _ndarray)  # (each imported Taichi's function by name)
    if all(getattr(m, "get_traceback", None) is util.get_traceback for m in users):
        _keep_declaration_stacks(util, users)


class _AfterTaichisImport(importlib.abc.MetaPathFinder):
    """Taichi imported after this module: its kernel module's class-body test replaced as
    soon as that module has run (before Taichi's own decorations), the rest once Taichi's
    package has."""

    def find_spec(self, name, path, target=None):
        if name not in ("taichi", "taichi.lang.kernel_impl"):
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            if name == "taichi":
                sys.meta_path.remove(self)
                _install()
            elif _version_is_17(module):
                _inside_class_from_linecache(module)

        spec.loader.exec_module = exec_module
        return spec


def _version_is_17(kernel_impl) -> bool:
    """Whether the Taichi whose kernel module this is is 1.7 (its version in its core)."""
    core = getattr(kernel_impl, "_ti_core", None)
    try:
        return (core.get_version_major(), core.get_version_minor()) == (1, 7)
    except Exception:  # (not known to be 1.7: nothing replaced this early)
        return False


if "taichi" in sys.modules:
    _install()
else:
    sys.meta_path.insert(0, _AfterTaichisImport())
