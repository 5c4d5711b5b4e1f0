"""Where every grain is with respect to the wall mesh, and the flags that stop a run.

Flags (``ws.flags``, bits, read by the engine between launches): a neighbour row or a
grain's wall slots overflowed, a force or velocity is not finite, a grain went through the
wall, a contact overlaps beyond the model's limit; and one that stops nothing, a row too
long for the rebuild's scratch (``FLAG_LONG_ROW``).

Status (``s.status``) follows each grain's place relative to the mesh's footprint
(``vibrobowl.geometry.footprint``): over the floor it is in the bowl; beyond the footprint
but above the mesh's top it is going over a rim; coming down outside is an escape (the
grain is frozen and leaves every contact); out of the footprint below the top, or below
the floor, is a penetration (flagged). A grain in the bowl below the mesh's top can leave
it only through a wall, so for it the check runs every ``FOLLOW_EVERY``-th step only.
"""

import taichi as ti

from . import front_end  # noqa: F401  (Taichi's front end eased before any decoration)

FLAG_NEIGHBOUR_OVERFLOW = 1
FLAG_WALL_OVERFLOW = 2
FLAG_NOT_FINITE = 4
FLAG_PENETRATION = 8
FLAG_OVERLAP = 16  # a contact's overlap beyond the model's max_overlap
# not a stop: the last rebuild's count found a row longer than the model's slots, which the
# rebuild's own kernel for long rows then writes (cleared at every count)
FLAG_LONG_ROW = 32

STATUS_IN = 0  # over the mesh's floor (in the bowl, or flying above it)
STATUS_ABOVE = 1  # beyond the footprint but above the mesh's top: going over a rim
STATUS_ESCAPED = 2  # came down outside: lost, frozen, out of every contact
STATUS_OUTSIDE = 3  # placed outside the footprint (free grains beside a wall)

# How often the footprint check of a grain in the bowl, below the top, runs (steps): a
# grain that went through the wall is flagged within this many steps of the check that
# would have caught it.
FOLLOW_EVERY = 8


@ti.func
def to_body(ws: ti.template(), x, k):
    """Lab position x (f64) in the bowl's body frame of frame k of the workspace's table."""
    return ws.frame_R[k].transpose() @ (x - ws.frame_c[k])


@ti.func
def over_floor(m: ti.template(), x):
    """(whether body-frame position x lies over the mesh's footprint, the lowest z of the
    floor there)."""
    rel = (ti.Vector([x[0], x[1]]) - m.foot_lo[None]) / m.foot_cell[None]
    ix, iy = ti.cast(ti.floor(rel[0]), ti.i32), ti.cast(ti.floor(rel[1]), ti.i32)
    over = False
    floor = ti.cast(0.0, ti.f64)
    dims = m.foot_n[None]
    if 0 <= ix < dims[0] and 0 <= iy < dims[1]:
        low = m.foot_floor[ix, iy]
        over = low < 1.0e38  # (src/vibrobowl/dem/model.py FOOT_NONE where no floor)
        floor = ti.cast(low, ti.f64)
    return over, floor


@ti.func
def follow(m: ti.template(), s: ti.template(), ws: ti.template(), i, x):
    """Update the status of grain i at body-frame position x; returns it."""
    status = s.status[i]
    over, floor = over_floor(m, x)
    if over:
        if status == STATUS_IN and x[2] < floor - m.radius[i]:
            flag_penetration(ws, i)  # fell through the floor
        status = STATUS_IN
    elif x[2] > m.mesh_top[None]:
        if status == STATUS_IN:
            status = STATUS_ABOVE
    elif status == STATUS_ABOVE:
        status = STATUS_ESCAPED
    elif status == STATUS_IN:
        flag_penetration(ws, i)  # out of the footprint below the top: through a wall
    s.status[i] = status
    return status


@ti.kernel
def classify(m: ti.template(), s: ti.template(), ws: ti.template(), k: ti.i32):
    """Initial statuses in frame k: over the footprint, in the bowl; elsewhere, outside."""
    for i in range(m.count[None]):
        if ti.static(m.has_mesh):
            if s.status[i] != STATUS_ESCAPED:
                s.status[i] = STATUS_OUTSIDE
                over, _ = over_floor(m, to_body(ws, s.x[i], k))
                if over:
                    s.status[i] = STATUS_IN


@ti.func
def check_overlap(m: ti.template(), ws: ti.template(), i, delta, r_min):
    """Flag a contact of particle i whose overlap ``delta`` is beyond the model's limit
    fraction of the smaller radius ``r_min`` (Hertz holds for small overlaps only)."""
    if delta > m.max_overlap[None] * r_min:  # (a division only for a flagged one)
        fraction = delta / r_min
        ti.atomic_or(ws.flags[None], FLAG_OVERLAP)
        ti.atomic_max(ws.overlap[None], fraction)
        ti.atomic_min(ws.overlap_culprit[None], i)


@ti.func
def flag_penetration(ws: ti.template(), i):
    """Flag grain i as through the wall (the engine reports the lowest such id)."""
    ti.atomic_or(ws.flags[None], FLAG_PENETRATION)
    ti.atomic_min(ws.culprit[None], i)


@ti.func
def check_finite(ws: ti.template(), force, v):
    """Flag a force or velocity that is not finite (the run blew up)."""
    if not (ti.abs(force.norm_sqr()) < 1e30 and ti.abs(v.norm_sqr()) < 1e30):
        ti.atomic_or(ws.flags[None], FLAG_NOT_FINITE)
