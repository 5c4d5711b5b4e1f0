"""numpy arrays over Taichi fields' own memory, on the CPU: a field read, written or zeroed
from the host without a kernel.

Taichi compiles a kernel for every field that numpy reads or fills (``to_numpy``,
``from_numpy``, ``fill``) and for every set of fields that one of our copy kernels moves:
tens to hundreds of milliseconds each, and a model, its state and its engine have a few
hundred fields — in the test suite these compiles took as long as the step's own
(benchmarks/HISTORY.md). On the CPU backend a field made by ``ti.field``,
``ti.Vector.field``, ``ti.Matrix.field`` or a struct's ``field`` is plain memory: its tree's
root buffer holds one dense array per field (or per struct), cell after cell, each cell its
entries' components side by side. :func:`array` is a numpy array over it, with the strides
that Taichi's own layout numbers give (``offset_bytes_in_parent_cell``,
``cell_size_bytes``); only each tree's base address needs a kernel (one tiny one a tree of
fields, not one a field). That layout is Taichi's (1.7) and not a documented interface:
tests/validation/test_dem_pool.py checks these arrays against ``to_numpy`` for every kind
of field the DEM makes, so that a Taichi that lays fields out otherwise fails there first.

The array is the field's memory, not a copy: a write to it is a write to the field. It is
valid while Taichi runs: :func:`vibrobowl.kernels.runtime.init` forgets the trees when it
restarts Taichi. Kernels on the CPU backend return when they are done, so the host sees what
the last kernel wrote.
"""

import ctypes

import numpy as np
import taichi as ti
from taichi._lib import core as _core
from taichi.lang import impl
from taichi.lang.matrix import MatrixField

from . import runtime

# a tree's id → the address of its root cell, for the Taichi program ``_program[0]``
_bases: dict[int, int] = {}
_program: list = [None]

_NUMPY = {
    ti.f32: np.float32,
    ti.f64: np.float64,
    ti.i8: np.int8,
    ti.i16: np.int16,
    ti.i32: np.int32,
    ti.i64: np.int64,
    ti.u8: np.uint8,
    ti.u16: np.uint16,
    ti.u32: np.uint32,
    ti.u64: np.uint64,
}


def _forget() -> None:
    _bases.clear()
    _program[0] = None


runtime.on_restart(_forget)


def available() -> bool:
    """Whether Taichi runs on the CPU (where :func:`array` works)."""
    return impl.current_cfg().arch == ti.cpu


@ti.kernel
def _address(f: ti.template()) -> ti.u64:
    return ti.get_addr(f, [0] * ti.static(len(f.shape)))


def array(field) -> np.ndarray:
    """A numpy array over ``field``'s memory, shaped as its ``to_numpy`` (the field's shape,
    then its entries'). A ``ValueError`` for a field laid out otherwise than by the field
    constructors (its place under a dense array under the root), a ``RuntimeError`` off the
    CPU."""
    if not available():
        raise RuntimeError("field memory is host memory only on the CPU backend")
    impl.get_runtime().materialize()  # (a field made since the last kernel: its tree)
    places = [v.ptr.snode() for v in field.vars]
    first = places[0]
    dense = first.parent
    if (
        dense is None
        or dense.type != _core.SNodeType.dense
        or dense.parent is None
        or dense.parent.type != _core.SNodeType.root
        or any(p.parent.id != dense.id for p in places)
    ):
        raise ValueError("not a field of a dense array under the root")
    dtype = np.dtype(_NUMPY[field.dtype])
    program = impl.get_runtime().prog
    if _program[0] is not program:  # (Taichi started anew other than by runtime.init)
        _bases.clear()
        _program[0] = program
    tree = first.get_snode_tree_id()
    base = _bases.get(tree)
    if base is None:
        base = int(_address(field)) - dense.offset_bytes_in_parent_cell
        base -= first.offset_bytes_in_parent_cell
        _bases[tree] = base
    shape = tuple(field.shape)
    offsets = [p.offset_bytes_in_parent_cell for p in places]
    inner: tuple = ()
    inner_strides: tuple = ()
    if isinstance(field, MatrixField):
        step = offsets[1] - offsets[0] if len(offsets) > 1 else dtype.itemsize
        if offsets != [offsets[0] + k * step for k in range(len(offsets))]:
            raise ValueError("a field whose components are not evenly spaced")
        if field.ndim == 1:
            inner, inner_strides = (field.n,), (step,)
        else:
            inner, inner_strides = (field.n, field.m), (step * field.m, step)
    cell = dense.cell_size_bytes
    strides = []
    for extent in reversed(shape):  # (cells in C order of the field's indices)
        strides.insert(0, cell)
        cell *= extent
    count = int(np.prod(shape)) if shape else 1  # (Taichi makes no field of size 0)
    span = (count - 1) * dense.cell_size_bytes + offsets[-1] - offsets[0] + dtype.itemsize
    memory = (ctypes.c_char * span).from_address(
        base + dense.offset_bytes_in_parent_cell + offsets[0]
    )
    return np.ndarray(
        shape + inner,
        dtype,
        buffer=memoryview(memory).cast("B"),
        strides=tuple(strides) + inner_strides,
    )


def read(field, rows: int | None = None) -> np.ndarray:
    """A copy of ``field``'s values (what its ``to_numpy`` gives; that, off the CPU), or of
    its first ``rows`` entries only (a model's rows beyond the particles in use: not copied
    at all)."""
    if not available():
        values = field.to_numpy()
        return values if rows is None else values[:rows]
    values = array(field)
    return np.array(values if rows is None else values[:rows])
