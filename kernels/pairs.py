"""Sphere–sphere contacts: one pair evaluated from its entry in the lower id's row.

The pair's history lives in that entry of the neighbour lists (``s.hist_*``; see
:mod:`.broadphase`). The step (:mod:`.step`) evaluates each pair once, in its lower id's
row, and parks the partner's share there for the higher id to gather.

Fields used: model ``m`` (radii, masses, materials, the law's tables), state ``s``
(positions, velocities, the lists' histories), workspace ``ws`` (mid-step velocities,
flags).
"""

import taichi as ti

from .assembly import at_point, particle_side, touch
from .contact import History, released_energy
from .status import check_overlap


@ti.func
def history(s: ti.template(), k):
    """The history of neighbour-list entry k."""
    return History(xi=s.hist_xi[k], m_roll=s.hist_mr[k], s_t=s.hist_st[k])


@ti.func
def set_history(s: ti.template(), k, hist):
    s.hist_xi[k] = hist.xi
    s.hist_mr[k] = hist.m_roll
    s.hist_st[k] = hist.s_t


@ti.func
def separation(m: ti.template(), s: ti.template(), a, b):
    """(d, d_sqr, ra, rb, near) of particles a and b: their centres' difference x_a − x_b
    (in the working precision), its square, their radii, and whether they may touch — the
    squared distance against the squared reach with a margin, which leaves the decision to
    the exact test in :func:`pair` (most entries are not touching: no square root for
    them)."""
    d = ti.cast(s.x[a] - s.x[b], float)
    ra, rb = m.radius[a], m.radius[b]
    reach = ra + rb
    d_sqr = d.norm_sqr()
    return d, d_sqr, ra, rb, d_sqr < reach * reach * 1.0001


@ti.func
def pair(m: ti.template(), s: ti.template(), ws: ti.template(), a, b, k, dt):
    """Contact of particles a < b whose history is entry k of the lists (in a's row).

    Returns (force on a, torque on a, torque on b, dissipated works (3,), wear (4,)); writes
    the entry's history (a contact that just ended releases its springs' energy into the
    works and forgets it). An entry neither :func:`separation`'s ``near`` nor holding a
    history gets zeros and keeps its (empty) history: the step skips it.
    """
    d, d_sqr, ra, rb, near = separation(m, s, a, b)
    reach = ra + rb
    dist = 0.0
    delta = -1.0
    if near:
        dist = ti.sqrt(d_sqr)
        delta = reach - dist
    f_a = ti.Vector([0.0, 0.0, 0.0])
    t_a = ti.Vector([0.0, 0.0, 0.0])
    t_b = ti.Vector([0.0, 0.0, 0.0])
    works = ti.Vector([0.0, 0.0, 0.0])
    wear = ti.Vector([0.0, 0.0, 0.0, 0.0])
    if delta > 0.0 and dist > 0.0:
        check_overlap(m, ws, a, delta, ti.min(ra, rb))
        n = d * (1.0 / dist)
        arm_a, arm_b = ra - 0.5 * delta, rb - 0.5 * delta
        r_eff = ra * rb / reach
        m_eff = m.mass[a] * m.mass[b] / (m.mass[a] + m.mass[b])
        f, ft, tr, t, new, wk, wr = touch(
            m,
            n,
            delta,
            particle_side(s, ws, a),
            arm_a,
            at_point(particle_side(s, ws, b), arm_b * n),
            r_eff,
            m_eff,
            m.material[a],
            m.material[b],
            history(s, k),
            dt,
            True,
        )
        set_history(s, k, new)
        f_a, t_a, works, wear = f, t, wk, wr
        t_b = (arm_b * n).cross(-ft) - tr
    elif s.hist_st[k] > 0.0:  # the contact just ended
        works = released_energy(ra * rb / reach, history(s, k))
        set_history(
            s, k, History(xi=ti.Vector([0.0, 0.0, 0.0]), m_roll=ti.Vector([0.0, 0.0, 0.0]), s_t=0.0)
        )
    return f_a, t_a, t_b, works, wear


@ti.func
def contact_point(m: ti.template(), s: ti.template(), a, b):
    """Where a pair's contact is booked (lab, m, f64): on the line of centres, dividing it
    in the ratio of the radii (between the surfaces while they overlap)."""
    ra, rb = m.radius[a], m.radius[b]
    return s.x[b] + (s.x[a] - s.x[b]) * ti.cast(rb / (ra + rb), ti.f64)
