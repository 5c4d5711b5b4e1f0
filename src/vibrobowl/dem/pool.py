"""The DEM's Taichi objects kept for the next same-shaped model, so that its kernels compile
once.

Taichi compiles a kernel for every data-oriented object it is handed (it keys a template
argument by the object) and a small one for every field that numpy fills or reads; an
engine's kernels take seconds to compile, often more than a short run takes to step. Inside
a :func:`scope`, a :class:`~vibrobowl.dem.model.Model`, its
:class:`~vibrobowl.dem.state.State`\\ s and an engine's
:class:`~vibrobowl.dem.engine.Workspace` (which holds the engine's machine's numbers and
mode) go back to the pool when the scope ends. The next one made with the same shape — a
model built with the same sizes (its rows for particles, ``Model.rows``, not the particles
it holds; list slots, materials, planes, grid, mesh and its grids, clumps and their
surfaces; or with more rows than it asks for, :meth:`~vibrobowl.dem.model.Model.__new__`),
a state or a workspace over that same model object — is that object again: its fields
zeroed (see :func:`load`), then filled as a new one's would be, so that it holds the same
bits as a new object would and every kernel it meets is compiled already.

Objects made outside a scope are never handed out again. An object of a scope must not be
used once the scope has ended: the next same-shaped one is the same object. Restarting
Taichi (another precision or thread count) forgets the pool: its fields are gone.

:func:`load` fills a set of fields from numpy arrays, where each field's ``from_numpy``
would compile a kernel of its own: a new model's, a state's and the motion's frames are
loaded so; :func:`read` is its mirror (``to_numpy``), for a checkpoint's state and a sort.
On the CPU both go straight through the fields' memory (:mod:`vibrobowl.kernels.views`),
and so does a reused object's zeroing: no kernel at all; elsewhere each is one kernel for
the set of fields.
"""

import contextlib
import math
import warnings

import numpy as np
import taichi as ti
from taichi.lang.matrix import MatrixField

from ..kernels import runtime, views

# shape key → objects free to be handed out again
_free: dict[tuple, list] = {}
# the open scopes, innermost last: the objects made or taken in each
_scopes: list[list] = []


@contextlib.contextmanager
def scope():
    """Objects made or taken inside go back to the pool at the end (see the module)."""
    lent: list = []
    _scopes.append(lent)
    try:
        yield
    finally:
        _scopes.remove(lent)
        for obj in lent:
            _free.setdefault(obj.__dict__["_pool_key"], []).append(obj)


def _served(cls, key: tuple, fits=None) -> tuple:
    """(the key of the free objects :func:`take` would hand one of out, or ``key``;
    those objects, possibly none)."""
    free = _free.get(key)
    if not free and fits is not None:
        fitting = [k for k, objs in _free.items() if objs and k[0] is cls and fits(k[1:])]
        fitting.sort(key=lambda k: k[1])  # (the fitting keys differ in their first part only)
        if fitting:
            key = fitting[0]
            free = _free[key]
    return key, free


def has(cls, key: tuple, fits=None) -> bool:
    """Whether :func:`take` would hand out a free object (not make a new one)."""
    return bool(_served(cls, (cls, *key), fits)[1])


def take(cls, key: tuple, fits=None):
    """A new ``cls`` (not initialised: for ``__new__``) or a free one made with ``key`` —
    or, with ``fits`` (a test of a free object's key, less the class), one made with a key
    that fits, the least such key first, when none was made with ``key`` itself. The
    object's ``_pool_key`` is the key it was made with."""
    key, free = _served(cls, (cls, *key), fits)
    # (first made, first handed out: a run that makes two same-shaped objects gets them in
    # the same roles as the run before, and the kernels bound to the pair are the same)
    obj = free.pop(0) if free else object.__new__(cls)
    obj.__dict__["_pool_key"] = key
    if _scopes:
        _scopes[-1].append(obj)
    return obj


def forget() -> None:
    """Drop every object (Taichi restarted: their fields are freed)."""
    _free.clear()
    for lent in _scopes:
        lent.clear()


runtime.on_restart(forget)


class Fields:
    """The fields of ``owner``'s ``__init__``: new ones the first time; for a reused owner
    the ones it made then, in the same order and shapes, zeroed (:meth:`done`)."""

    def __init__(self, owner):
        self._owner = owner
        self._old = owner.__dict__.get("_pool_fields")
        self._new: list = []

    def _get(self, make, spec):
        if self._old is None:
            field = make()
        else:
            if len(self._new) >= len(self._old) or self._old[len(self._new)][1] != spec:
                raise RuntimeError(
                    f"{type(self._owner).__name__} reused with another layout (field "
                    f"{len(self._new)}: {spec}); its pool key misses a size"
                )
            field = self._old[len(self._new)][0]
        self._new.append((field, spec))
        return field

    def scalar(self, dtype, shape):
        return self._get(lambda: ti.field(dtype, shape), ("scalar", dtype, shape))

    def vector(self, n, dtype, shape):
        return self._get(lambda: ti.Vector.field(n, dtype, shape), ("vector", n, dtype, shape))

    def matrix(self, n, m, dtype, shape):
        return self._get(
            lambda: ti.Matrix.field(n, m, dtype, shape), ("matrix", n, m, dtype, shape)
        )

    def struct(self, kind, shape):
        return self._get(lambda: kind.field(shape=shape), ("struct", kind, shape))

    def done(self) -> None:
        """After the owner's last field: a reused owner's fields back to zero (as new)."""
        owner = self._owner
        if self._old is not None and len(self._new) != len(self._old):
            raise RuntimeError(f"{type(owner).__name__} reused with fewer fields than before")
        owner.__dict__["_pool_fields"] = self._new
        if self._old is None:
            fields = []
            for field, spec in self._new:  # (a struct field: its members' fields)
                if spec[0] == "struct":
                    fields += [field.get_member_field(k) for k in field.keys]
                else:
                    fields.append(field)
            # one loop over each shape, zeroing every field of that shape (a loop a field
            # took twice as long to compile)
            shapes: dict[tuple, list] = {}
            for field in fields:
                shapes.setdefault(tuple(field.shape), []).append(field)
            owner.__dict__["_pool_shapes"] = [(k, v) for k, v in shapes.items() if k]
            owner.__dict__["_pool_0d"] = shapes.get((), [])
            return
        if views.available():  # (constant zeros: NaN and infinities go too)
            for _, group in owner._pool_shapes + [((), owner._pool_0d)]:
                for field in group:
                    views.array(field)[...] = 0
            return
        with warnings.catch_warnings():  # (Taichi's note that the loop over fields unrolls)
            warnings.simplefilter("ignore", SyntaxWarning)
            _zero(owner)


@ti.func
def _zero_at(f: ti.template(), i: ti.template()):
    # (constant zeros: ti.zero(f[i]) is f[i] * 0, which keeps a NaN or an infinity there)
    if ti.static(not isinstance(f, MatrixField)):
        f[i] = ti.cast(0, f.dtype)
    elif ti.static(f.ndim == 1):
        f[i] = ti.Vector.zero(f.dtype, f.n)
    else:
        f[i] = ti.Matrix.zero(f.dtype, f.n, f.m)


@ti.kernel
def _zero(o: ti.template()):
    for g in ti.static(range(len(o._pool_shapes))):
        for i in ti.grouped(ti.ndrange(*o._pool_shapes[g][0])):
            for k in ti.static(range(len(o._pool_shapes[g][1]))):
                _zero_at(o._pool_shapes[g][1][k], i)
    for _ in range(1):
        for k in ti.static(range(len(o._pool_0d))):
            _zero_at(o._pool_0d[k], None)


def seal(obj, run_time=()) -> None:
    """At the end of a build: the first time, keep ``obj``'s plain attributes (numbers,
    strings, tuples: what a kernel may have compiled in), but those named in ``run_time``
    (for the host only: no kernel reads them); on a reuse, check they came out the same,
    since its kernels are the first build's."""
    plain = {
        k: v
        for k, v in vars(obj).items()
        if isinstance(v, (bool, int, float, str, tuple))
        and not k.startswith("_pool")
        and k not in run_time
    }
    known = obj.__dict__.setdefault("_pool_plain", plain)
    if known != plain:
        changed = sorted(k for k in plain.keys() | known.keys() if plain.get(k) != known.get(k))
        raise RuntimeError(
            f"{type(obj).__name__} reused with other compile-time values: {', '.join(changed)}"
        )


# a field's element type → the numpy type (and buffer) its values travel in
_BUFFERS = (ti.f32, ti.f64, ti.i32, ti.i8, ti.u8, ti.i64)
_NUMPY = (np.float32, np.float64, np.int32, np.int8, np.uint8, np.int64)


def load(items) -> None:
    """Fill fields from arrays, ``items`` (field, array) pairs: what each field's
    ``from_numpy`` would store. On the CPU straight into the fields' memory
    (:mod:`vibrobowl.kernels.views`); elsewhere by one kernel for the whole set (compiled
    once for those fields; ``from_numpy`` compiles one a field, tens of milliseconds each)."""
    items = [(field, np.asarray(values)) for field, values in items]
    for field, values in items:
        if values.shape != _shape(field):
            raise ValueError(
                f"an array of shape {values.shape} for a field of shape {_shape(field)}"
            )
    if views.available():
        for field, values in items:
            np.copyto(views.array(field), values, casting="unsafe")
        return
    plan, _ = _plan([field for field, _ in items])
    if not plan:
        return
    parts = [[] for _ in _BUFFERS]
    for (field, b, _), (_, values) in zip(plan, items):
        parts[b].append(values.astype(_NUMPY[b], copy=False).ravel())
    buffers = [np.concatenate(a) if a else np.zeros(1, t) for a, t in zip(parts, _NUMPY)]
    with warnings.catch_warnings():  # (Taichi's note that the loop over fields unrolls)
        warnings.simplefilter("ignore", SyntaxWarning)
        _copy(_grouped(plan), True, *buffers)


def read(fields) -> list[np.ndarray]:
    """What each field's ``to_numpy`` gives (copies; as :func:`load`, on the CPU without a
    kernel)."""
    fields = list(fields)
    if views.available():
        return [views.read(field) for field in fields]
    plan, sizes = _plan(fields)
    buffers = [np.empty(max(n, 1), t) for n, t in zip(sizes, _NUMPY)]
    if plan:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)
            _copy(_grouped(plan), False, *buffers)
    out = []
    for field, b, at in plan:
        shape = _shape(field)
        out.append(buffers[b][at : at + math.prod(shape)].reshape(shape))
    return out


def _shape(field) -> tuple:
    """The shape of ``field``'s numpy array: the field's, then its entries'."""
    shape = tuple(field.shape)
    if isinstance(field, MatrixField):
        shape += (field.n,) if field.ndim == 1 else (field.n, field.m)
    return shape


def _plan(fields) -> tuple[list, list]:
    """Each field's (field, buffer, offset) in one flat buffer a type, and the buffers'
    sizes."""
    plan, sizes = [], [0] * len(_BUFFERS)
    for field in fields:
        b = _BUFFERS.index(field.dtype)
        plan.append((field, b, sizes[b]))
        sizes[b] += math.prod(_shape(field))
    return plan, sizes


def _grouped(plan) -> tuple:
    """``plan``'s entries by their fields' shapes, (shape, entries) in the order first met:
    :func:`_copy` runs one loop a shape, as :func:`_zero` does, since the compile costs
    about as much a loop as a kernel."""
    groups: dict[tuple, list] = {}
    for entry in plan:
        groups.setdefault(tuple(entry[0].shape), []).append(entry)
    return tuple((shape, tuple(entries)) for shape, entries in groups.items())


@ti.func
def _copy_at(f: ti.template(), i: ti.template(), a: ti.types.ndarray(), at, into: ti.template()):
    # into: the field from the array (load), else the array from the field (read)
    if ti.static(not isinstance(f, MatrixField)):
        if ti.static(into):
            f[i] = a[at]
        else:
            a[at] = f[i]
    elif ti.static(f.ndim == 1):
        for c in ti.static(range(f.n)):
            if ti.static(into):
                f[i][c] = a[at + c]
            else:
                a[at + c] = f[i][c]
    else:
        for r, c in ti.static(ti.ndrange(f.n, f.m)):
            if ti.static(into):
                f[i][r, c] = a[at + r * f.m + c]
            else:
                a[at + r * f.m + c] = f[i][r, c]


def _width(field) -> int:
    """Values per entry of ``field``."""
    return math.prod(_shape(field)[len(field.shape) :])


@ti.kernel
def _copy(
    plan: ti.template(),
    into: ti.template(),
    a0: ti.types.ndarray(),
    a1: ti.types.ndarray(),
    a2: ti.types.ndarray(),
    a3: ti.types.ndarray(),
    a4: ti.types.ndarray(),
    a5: ti.types.ndarray(),
):
    buffers = ti.static((a0, a1, a2, a3, a4, a5))
    for g in ti.static(range(len(plan))):
        shape, entries = ti.static(plan[g])
        if ti.static(len(shape) == 0):
            for _ in range(1):
                for k in ti.static(range(len(entries))):
                    f, b, at = ti.static(entries[k])
                    _copy_at(f, None, buffers[b], at, into)
        else:
            for i in ti.grouped(ti.ndrange(*shape)):
                j = 0  # i's place in the C order of the shape
                for d in ti.static(range(len(shape))):
                    j = j * shape[d] + i[d]
                for k in ti.static(range(len(entries))):
                    f, b, at = ti.static(entries[k])
                    _copy_at(f, i, buffers[b], at + j * ti.static(_width(f)), into)
