"""One contact assembled for the law, the same for a pair of particles and for a wall.

A contact has two sides, a (the body the force acts on) and b (a particle, or a wall).
Each side brings its :class:`Side` — velocity and angular velocity at mid-step (what the
springs and the tangential dashpot see) and predicted for the end of the step (what the
normal dashpot and the damping's work take) — and its arm: the distance from its centre
to the contact point along the normal. The relative motion at the contact point, the
material pair's :class:`~.contact.Law` and the law itself are then one code path for
sphere–sphere, sphere–plane and sphere–triangle contacts (a wall's side is given at the
contact point already).

Fields used: model ``m`` (the material-pair tables).
"""

import taichi as ti

from . import real
from .contact import Contact, Law, hertz_mindlin, vec3


@real.dataclass
class Side:
    """One side's motion: ``v``, ``w`` at mid-step, ``v_end``, ``w_end`` predicted for the
    end of the step (m/s, rad/s, lab frame)."""

    v: vec3
    w: vec3
    v_end: vec3
    w_end: vec3


@ti.func
def particle_side(s: ti.template(), ws: ti.template(), i):
    """Particle i's side: mid-step velocities from the workspace; the end of the step
    predicted as v_k+1 ≈ v_k+½ + (v_k+½ − v_k)."""
    return Side(
        v=ws.v_half[i],
        w=ws.w_half[i],
        v_end=2.0 * ws.v_half[i] - s.v[i],
        w_end=2.0 * ws.w_half[i] - s.w[i],
    )


@ti.func
def law_of(m: ti.template(), ma, mb):
    """The contact law's parameters of materials ``ma`` and ``mb``."""
    return Law(
        e_star=m.e_star[ma, mb],
        g_star=m.g_star[ma, mb],
        damp_n=m.damp_n[ma, mb],
        damp_t=m.damp_t[ma, mb],
        friction=m.friction[ma, mb],
        rolling_friction=m.rolling_friction[ma, mb],
        rolling_model=m.rolling_model[ma, mb],
    )


@ti.func
def at_point(side: Side, arm):
    """``side``'s motion at the point ``arm`` (a vector, m) from its centre: v + ω × arm at
    mid-step and at the end of the step."""
    return Side(
        v=side.v + side.w.cross(arm),
        w=side.w,
        v_end=side.v_end + side.w_end.cross(arm),
        w_end=side.w_end,
    )


@ti.func
def touch(
    m: ti.template(), n, delta, a: Side, arm_a, b: Side, r_eff, m_eff, ma, mb, hist, dt, fresh
):
    """The law for a contact of normal ``n`` (towards a) and overlap ``delta`` between side
    ``a`` (its centre, arm ``arm_a`` from the contact point, material ``ma``) and side ``b``
    at the contact point (a particle's through :func:`at_point`; a wall's as it is;
    material ``mb``), effective radius ``r_eff`` and mass ``m_eff``, history ``hist``.
    A contact with no history is an impact when ``fresh`` (the caller's say: a wall contact
    that takes over from a neighbouring face's is not).

    Returns (force on a, its tangential part, rolling torque on a, torque on a about its
    centre, new history, dissipated works (3,), wear (4,): slip work, Archard's F_n·|v_t|·dt
    (J), the impact's ½·m*·v_n² (J) and 1 at an impact (``maps.WEAR_*``))."""
    p = at_point(a, -arm_a * n)
    c = Contact(
        n=n,
        delta=delta,
        v_rel=p.v - b.v,
        v_end=p.v_end - b.v_end,
        w_rel=a.w - b.w,
        r_eff=r_eff,
        m_eff=m_eff,
    )
    f, ft, tr, new, works, slid = hertz_mindlin(c, law_of(m, ma, mb), hist, dt)
    t_a = (-arm_a * n).cross(ft) + tr
    impact = 0.0
    count = 0.0
    if fresh and hist.s_t == 0.0:  # the contact's first step: its approach speed
        vn = c.v_rel.dot(n)
        impact = 0.5 * m_eff * vn * vn
        count = 1.0
    return f, ft, tr, t_a, new, works, ti.Vector([slid[0], slid[1], impact, count])
