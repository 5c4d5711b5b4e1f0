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
   (any other goes to ``textwrap``);
4. **class or not** — each ``@ti.func`` and ``@ti.kernel`` asks whether it is applied in
   a class body by reading the line of the calling frame with ``inspect.getframeinfo``;
   at a module's top level that frame is the import machinery's, whose file does not
   exist, and each such lookup then walks every loaded module. The same line is read here
   straight from ``linecache``.

Each keeps Taichi's results: :data:`state` ``check`` makes every kept answer be compared
with Taichi's own (tests/test_front_end.py). This module is imported by the kernel modules
that import no other (``real``, ``status``, ``triangle``, ``machine``), so it is in place
before any of this package's functions is decorated.
"""

from __future__ import annotations

import linecache
import sys
import textwrap

import taichi as ti

# Taichi's originals of what is replaced (none where this Taichi is not the one they are
# known for: nothing is replaced then), how often a kept answer was handed out again, and
# whether to compare each with Taichi's own
state: dict = {"originals": {}, "hits": 0, "check": False}
_kept: dict = {"positions": {}, "lines": {}, "files": {}, "fills": {}}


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
        return super().wrap(text)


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
    original = module._inside_class
    patterns = module._KERNEL_CLASS_STACKFRAME_STMT_RES
    state["originals"]["_inside_class"] = original

    def inside_class(level_of_class_stackframe):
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


def _install() -> None:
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


_install()
