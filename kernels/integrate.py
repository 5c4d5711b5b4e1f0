"""Velocity Verlet for free grains: the half kick and drift that begin a step, and the half
kick that ends it.

v½ = v + ½·dt·a, ω½ = ω + ½·dt·α, x += dt·v½; after the forces at x: v = v½ + ½·dt·a,
ω = ω½ + ½·dt·α. Clump members move with their clump (:mod:`.clump`; :mod:`.step` runs
both). Each drift reports the squared displacement since the last neighbour-list build (the
engine rebuilds once one
exceeds (skin/2)²).

Fields used: model ``m`` (inverse masses and inertias, gravity, skin, owners), state ``s``
(x, v, ω, the last step's force and torque, statuses), workspace ``ws`` (mid-step
velocities, reference positions of the last build).
"""

import numpy as np
import taichi as ti

from . import views
from .status import STATUS_ESCAPED, check_finite


@ti.func
def kick_drift_one(m: ti.template(), s: ti.template(), ws: ti.template(), i, dt):
    """Half kick and drift of particle i; its squared displacement since the last build
    (escaped grains stay where they are)."""
    moved = ti.cast(0.0, ti.f64)
    if s.status[i] != STATUS_ESCAPED and is_free(m, i):  # (members move with their clump)
        moved = kick_drift_with(m, s, ws, i, dt, s.f[i], s.tau[i])
    return moved


@ti.func
def kick_drift_with(m: ti.template(), s: ti.template(), ws: ti.template(), i, dt, force, torque):
    """Half kick and drift of free grain i under the last step's contact ``force`` and
    ``torque`` (as :func:`kick_drift_one`, which reads them from the state; the step hands
    over the values it has just computed); its squared displacement since the last build."""
    acc = force * m.inv_mass[i] + m.gravity[None]
    ws.v_half[i] = s.v[i] + 0.5 * dt * acc
    ws.w_half[i] = s.w[i] + 0.5 * dt * torque * m.inv_inertia[i]
    s.x[i] += ti.cast(dt * ws.v_half[i], ti.f64)
    return (s.x[i] - ws.x_ref[i]).norm_sqr()


def start_halves(s, ws) -> None:
    """The mid-step velocities of a state before its first step: its own, which the forces
    of its initial configuration see. On the CPU copied through the fields' memory (no
    kernel to compile, :mod:`.views`); elsewhere by one kernel for the four fields."""
    pairs = ((ws.v_half, s.v), (ws.w_half, s.w), (ws.clump_v_half, s.clump_v))
    pairs += ((ws.clump_l_half, s.clump_l),)
    if views.available():
        for half, own in pairs:
            np.copyto(views.array(half), views.array(own), casting="unsafe")
    else:
        _start_halves(s, ws)


@ti.kernel
def _start_halves(s: ti.template(), ws: ti.template()):
    for i in ws.v_half:
        ws.v_half[i] = s.v[i]
        ws.w_half[i] = s.w[i]
    for c in ws.clump_v_half:
        ws.clump_v_half[c] = s.clump_v[c]
        ws.clump_l_half[c] = s.clump_l[c]


@ti.func
def finish_one(m: ti.template(), s: ti.template(), ws: ti.template(), i, force, torque, dt):
    """The half kick that ends free grain i's step under contact ``force`` and ``torque``
    (flags a value that is not finite)."""
    s.v[i] = ws.v_half[i] + 0.5 * dt * (force * m.inv_mass[i] + m.gravity[None])
    s.w[i] = ws.w_half[i] + 0.5 * dt * torque * m.inv_inertia[i]
    check_finite(ws, force, s.v[i])


@ti.func
def freeze(s: ti.template(), ws: ti.template(), i):
    """Stop particle i (escaped over the rim): no velocity, force or torque from now on."""
    zero = ti.Vector([0.0, 0.0, 0.0])
    s.v[i], s.w[i], s.f[i], s.tau[i] = zero, zero, zero, zero
    ws.v_half[i], ws.w_half[i] = zero, zero


@ti.func
def rebuild_gate(m: ti.template()):
    """A squared displacement below this never makes the engine rebuild (it does beyond
    (skin/2)²), so the step's maximum need not see it: an atomic max on one shared f64 is a
    compare-and-swap loop a grain (Taichi does not make it thread-local), and its cache line
    bounces between the threads."""
    half = 0.5 * ti.cast(m.skin[None], ti.f64)
    return 0.99 * half * half


@ti.func
def is_free(m: ti.template(), i):
    """Whether particle i is a free grain (not a clump's member)."""
    free = True
    if ti.static(m.clump_rows > 0):
        free = m.owner[i] < 0
    return free
