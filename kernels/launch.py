"""A kernel launched at every step, without Taichi's per-launch work in Python.

Taichi's ``Kernel.__call__`` does, at every launch, what only a first launch needs: it
maps the arguments to a compiled instance, materialises the program's fields — which
re-checks every field the process has made (placed, gradients, the matrices' strides: a
loop over all of them, hundreds in an engine with its pooled models) — asks the program for
the compiled kernel, and then sets the arguments through a general recursive setter. For
the step's kernel, launched once a step, that was as much as a small bed's whole step
(benchmarks/HISTORY.md, the eleventh part of issue 23).

:class:`Quick` launches a kernel of scalar arguments and at most one scalar result: its
first launch goes through Taichi (compiling it and materialising what is new); later ones
set the arguments on a fresh launch context and launch the compiled kernel directly, as
``Kernel.launch_kernel`` does, skipping only the checks whose answer cannot have changed:
while no field was made since (Taichi's root has nothing new to place) and the program is
the one it was compiled in. Otherwise it goes through Taichi again.

Written against Taichi 1.7 (``Kernel.compiled_kernels``, ``Program.compile_kernel`` and
``launch_kernel``, the launch context's setters): tests/test_launch.py compares its
results with Taichi's own launch.
"""

from __future__ import annotations

from taichi.lang import impl
from taichi.lang.util import cook_dtype
from taichi.types import primitive_types
from taichi.types.utils import is_signed


def _setter(annotation):
    """The launch context's method that sets an argument of ``annotation``, or None if it
    is not a scalar."""
    if id(annotation) in primitive_types.real_type_ids:
        return "set_arg_float", float
    if id(annotation) in primitive_types.integer_type_ids:
        return ("set_arg_int" if is_signed(cook_dtype(annotation)) else "set_arg_uint"), int
    return None


def _getter(result):
    """The launch context's method that reads a scalar result of type ``result``."""
    if id(result) in primitive_types.real_type_ids:
        return "get_struct_ret_float"
    if id(result) in primitive_types.integer_type_ids:
        return "get_struct_ret_int" if is_signed(cook_dtype(result)) else "get_struct_ret_uint"
    return None


class Quick:
    """``kernel`` (a ``ti.kernel`` of scalar arguments, returning nothing or one scalar)
    with a quick launch once it has launched once; any other kernel is launched by Taichi
    every time."""

    def __init__(self, kernel):
        self._kernel = kernel
        self._bound = None  # (program, Taichi's kernel, its compiled data)
        primal = kernel._primal
        setters = [_setter(a.annotation) for a in primal.arguments]
        getters = [_getter(r) for r in primal.return_type or ()]
        self._quick = all(setters) and len(getters) <= 1 and all(getters)
        self._setters = [(i, *s) for i, s in enumerate(setters)] if self._quick else []
        self._getter = getters[0] if getters else None

    def __call__(self, *args):
        bound = self._bound
        runtime = impl.get_runtime()
        if bound is not None and bound[0] is runtime.prog and impl.root.empty:
            prog, kernel, compiled = bound
            ctx = kernel.make_launch_context()
            for (i, method, cast), value in zip(self._setters, args, strict=True):
                getattr(ctx, method)((i,), cast(value))
            prog.launch_kernel(compiled, ctx)
            if self._getter is None:
                return None
            prog.synchronize()
            return getattr(ctx, self._getter)((0,))
        result = self._kernel(*args)
        if self._quick:
            # (the instance Taichi just launched: one, with no template arguments)
            instances = list(self._kernel._primal.compiled_kernels.values())
            if len(instances) == 1:
                prog = runtime.prog
                caps = prog.get_device_caps()
                compiled = prog.compile_kernel(prog.config(), caps, instances[0])
                self._bound = (prog, instances[0], compiled)
        return result
