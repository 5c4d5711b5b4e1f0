"""Struct types whose real members follow the run's precision.

``ti.dataclass`` fixes a scalar member declared ``float`` to the default real type at the
moment the class is made — at import, before ``runtime.init`` has chosen the precision — so
in an f64 run such members (a contact's overlap, effective radius and mass, the law's
moduli, the tangential stiffness, the wall's power) stayed f32, where vector members
declared with ``float`` follow the run. :func:`dataclass` records which members were
declared ``float``; :func:`retype`, called by ``runtime.init`` once Taichi runs in its
precision, makes them that precision.
"""

from __future__ import annotations

import taichi as ti
from taichi.lang.struct import StructType

from . import front_end  # noqa: F401  (Taichi's front end eased before any decoration)

_REAL: list[tuple[StructType, tuple[str, ...]]] = []


def dataclass(cls):
    """``ti.dataclass`` of ``cls``, its ``float`` scalar members retyped by :func:`retype`."""
    reals = tuple(k for k, t in cls.__annotations__.items() if t is float)
    struct = ti.dataclass(cls)
    _REAL.append((struct, reals))
    return struct


def retype(fp) -> None:
    """Every recorded struct's ``float`` members as ``fp`` (``ti.f32`` or ``ti.f64``)."""
    for struct, reals in _REAL:
        members = {k: (fp if k in reals else t) for k, t in struct.members.items()}
        fresh = StructType(**members, __struct_methods=struct.methods)
        struct.members, struct.dtype = fresh.members, fresh.dtype
