"""Rigid clumps of spheres (the finger parts): their half of a velocity-Verlet step.

A clump's member spheres are ordinary particles for the broad phase and the contact law
(never in contact with each other); their contact forces and torques (about the member's
centre, ``s.f``, ``s.tau``) are summed per clump — members are stored back to back by
owner, so the sums need no atomics and do not depend on the thread count:
F = Σ f_i, T = Σ (r_i × f_i + τ_i), r_i = x_i − X.

State per clump: centre of mass X (f64), orientation quaternion q (f64, body → lab, the
body axes the principal axes of inertia), velocity V, angular momentum L (lab, f64), and
the angular velocity ω = R I⁻¹ Rᵀ L derived from them.

Step (the spheres' scheme, with angular momentum for velocity):
V½ = V + ½dt·(F/M + g), L½ = L + ½dt·T, X += dt·V½; the orientation advances by the free
rotation with L½ over dt, split into rotations about the principal axes 1, 2, 3, 2, 1 by
dt/2, dt/2, dt, dt/2, dt/2 (Dullweber, Leimkuhler & McLachlan, J. Chem. Phys. 107 (1997)
5840): each is an exact rotation, so the scheme is symplectic and time-reversible, |L| is
kept to round-off and the energy error stays bounded (second order in dt) instead of
drifting. Members are then put at x_i = X + R b_i with v½_i = V½ + ω½ × (R b_i). After the
forces: V = V½ + ½dt·(F/M + g), L = L½ + ½dt·T.

A clump one of whose members escaped over the rim is frozen whole (its kinetic energy
booked as escaped, all members out of every contact).
"""

import taichi as ti

from .ledger import ENERGY_KINETIC, ENERGY_POTENTIAL, EXCHANGE_ESCAPED
from .status import STATUS_ESCAPED, check_finite


@ti.func
def rotation(q):
    """Rotation matrix of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ti.Matrix(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ],
        ti.f64,
    )


@ti.func
def _turn(q, p, axis: ti.template(), angle):
    """Rotate the body by ``angle`` about its principal ``axis``: q ← q ⊗ (cos ½a, sin ½a e),
    the body-frame angular momentum p the other way."""
    c, s = ti.cos(0.5 * angle), ti.sin(0.5 * angle)
    e = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    e[axis] = 1.0
    half = ti.Vector([c, s * e[0], s * e[1], s * e[2]], ti.f64)
    out = ti.Vector(
        [
            q[0] * half[0] - q[1] * half[1] - q[2] * half[2] - q[3] * half[3],
            q[0] * half[1] + q[1] * half[0] + q[2] * half[3] - q[3] * half[2],
            q[0] * half[2] - q[1] * half[3] + q[2] * half[0] + q[3] * half[1],
            q[0] * half[3] + q[1] * half[2] - q[2] * half[1] + q[3] * half[0],
        ],
        ti.f64,
    )
    q_turned = out
    ca, sa = ti.cos(angle), ti.sin(angle)
    turned = ti.Vector([p[0], p[1], p[2]], ti.f64)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    turned[i] = ca * p[i] + sa * p[j]  # Rot_axis(angle)ᵀ p
    turned[j] = -sa * p[i] + ca * p[j]
    return q_turned, turned


@ti.func
def free_rotation(q, big_l, inertia, dt):
    """Orientation after dt of a free rigid body with lab angular momentum ``big_l`` and
    principal moments ``inertia`` (body axes), from orientation q."""
    p = rotation(q).transpose() @ big_l
    turned = q
    for step in ti.static(range(5)):
        axis = (0, 1, 2, 1, 0)[step]
        h = dt if step == 2 else 0.5 * dt
        turned, p = _turn(turned, p, axis, h * p[axis] / inertia[axis])
    return turned / turned.norm()


@ti.func
def angular_velocity(rot, big_l, inertia):
    """ω = R I⁻¹ Rᵀ L (lab)."""
    return rot @ ((rot.transpose() @ big_l) / inertia)


@ti.func
def _place(m: ti.template(), s: ti.template(), ws: ti.template(), c, rot, v, om):
    """Members of clump c where its pose puts them, with mid-step velocities from (v, om);
    returns the largest squared displacement since the last neighbour-list build."""
    moved = ti.cast(0.0, ti.f64)
    for i in range(m.clump_first[c], m.clump_first[c] + m.clump_count[c]):
        arm = rot @ m.member_offset[i]
        s.x[i] = s.clump_x[c] + arm
        ws.v_half[i] = v + om.cross(ti.cast(arm, float))
        ws.w_half[i] = om
        moved = ti.max(moved, (s.x[i] - ws.x_ref[i]).norm_sqr())
    return moved


@ti.func
def kick_drift(m: ti.template(), s: ti.template(), ws: ti.template(), c, dt):
    """The first half of the step of clump c (members moved with it); returns the largest
    squared member displacement since the last neighbour-list build."""
    moved = ti.cast(0.0, ti.f64)
    if s.status[m.clump_first[c]] != STATUS_ESCAPED:
        v = s.clump_v[c] + 0.5 * dt * (s.clump_f[c] * m.clump_inv_mass[c] + m.gravity[None])
        big_l = s.clump_l[c] + 0.5 * dt * ti.cast(s.clump_t[c], ti.f64)
        ws.clump_v_half[c] = v
        ws.clump_l_half[c] = big_l
        s.clump_x[c] += ti.cast(dt * v, ti.f64)
        s.clump_q[c] = free_rotation(s.clump_q[c], big_l, m.clump_inertia[c], dt)
        rot = rotation(s.clump_q[c])
        om = ti.cast(angular_velocity(rot, big_l, m.clump_inertia[c]), float)
        moved = _place(m, s, ws, c, rot, v, om)
    return moved


@ti.func
def finish(m: ti.template(), s: ti.template(), ws: ti.template(), c, dt, drift):
    """After its members' forces: clump c's force and torque, the end of its step, its
    members' end-of-step velocities; with ``drift`` the next step's first half. Returns the
    largest squared member displacement since the last build, 1e30 if the clump froze."""
    worst = ti.cast(0.0, ti.f64)
    first, count = m.clump_first[c], m.clump_count[c]
    if s.status[first] != STATUS_ESCAPED:
        force = ti.Vector([0.0, 0.0, 0.0])
        torque = ti.Vector([0.0, 0.0, 0.0])
        gone = False
        for i in range(first, first + count):
            arm = ti.cast(s.x[i] - s.clump_x[c], float)
            force += s.f[i]
            torque += arm.cross(s.f[i]) + s.tau[i]
            if s.status[i] == STATUS_ESCAPED:
                gone = True
        s.clump_f[c] = force
        s.clump_t[c] = torque
        v = ws.clump_v_half[c] + 0.5 * dt * (force * m.clump_inv_mass[c] + m.gravity[None])
        big_l = ws.clump_l_half[c] + 0.5 * dt * ti.cast(torque, ti.f64)
        rot = rotation(s.clump_q[c])
        om = ti.cast(angular_velocity(rot, big_l, m.clump_inertia[c]), float)
        s.clump_v[c] = v
        s.clump_l[c] = big_l
        s.clump_w[c] = om
        check_finite(ws, force, v)
        if gone:  # over the rim and down outside: the whole part is lost, frozen
            s.exchange[first][EXCHANGE_ESCAPED] += kinetic(m, s, c)
            zero = ti.Vector([0.0, 0.0, 0.0])
            s.clump_v[c], s.clump_w[c] = zero, zero
            s.clump_l[c] = ti.Vector([0.0, 0.0, 0.0], ti.f64)
            for i in range(first, first + count):
                s.status[i] = STATUS_ESCAPED
                s.v[i], s.w[i], ws.v_half[i], ws.w_half[i] = zero, zero, zero, zero
            worst = 1e30
        else:
            for i in range(first, first + count):
                s.v[i] = v + om.cross(ti.cast(rot @ m.member_offset[i], float))
                s.w[i] = om
            if drift != 0:
                worst = kick_drift(m, s, ws, c, dt)
    return worst


@ti.func
def kinetic(m: ti.template(), s: ti.template(), c):
    """Kinetic energy of clump c, J (f64): ½ M V² + ½ L·ω."""
    v = ti.cast(s.clump_v[c], ti.f64)
    return 0.5 * v.dot(v) / ti.cast(m.clump_inv_mass[c], ti.f64) + 0.5 * s.clump_l[c].dot(
        ti.cast(s.clump_w[c], ti.f64)
    )


@ti.kernel
def place(m: ti.template(), s: ti.template()):
    """Members (positions, velocities) and ω from each clump's X, q, V, L (after the host
    set the clumps)."""
    for c in range(m.clumps[None]):
        rot = rotation(s.clump_q[c])
        om = ti.cast(angular_velocity(rot, s.clump_l[c], m.clump_inertia[c]), float)
        s.clump_w[c] = om
        for i in range(m.clump_first[c], m.clump_first[c] + m.clump_count[c]):
            arm = rot @ m.member_offset[i]
            s.x[i] = s.clump_x[c] + arm
            s.v[i] = s.clump_v[c] + om.cross(ti.cast(arm, float))
            s.w[i] = om


@ti.kernel
def energies(m: ti.template(), s: ti.template(), out: ti.template()):
    """Adds the clumps' kinetic and gravitational potential energy to the ledger's totals
    ``out`` (kernels/ledger.py)."""
    for c in range(m.clumps[None]):
        out[ENERGY_KINETIC] += kinetic(m, s, c)
        out[ENERGY_POTENTIAL] += -s.clump_x[c].dot(ti.cast(m.gravity[None], ti.f64)) / ti.cast(
            m.clump_inv_mass[c], ti.f64
        )
