"""One DEM step: velocity Verlet.

``kick_drift``: v½ = v + ½·dt·a, ω½ = ω + ½·dt·α, x += dt·v½ (returns the largest squared
displacement since the last neighbour-list build, for the rebuild test — or less, when
that is too small to make the engine rebuild: see ``_rebuild_gate``).
``forces``: each particle gathers the forces and torques of its own contacts at
(x, v½, ω½) — no atomics, so the result does not depend on the thread count — then
finishes its step, v = v½ + ½·dt·a, ω = ω½ + ½·dt·α, and, inside a run, begins the next
one with the kick and drift (so a step is one launch of two parallel loops).

Each pair is evaluated once, by its lower id "a", in a first pass that parks the force
and the partner's torque in the pair's entry of the higher id "b"'s row (pairs in
contact only, which a positive ``hist_st`` marks; ``Workspace.mirror`` says where), and
marks that entry (``low_on``) and counts it (``low_count``) as the contact opens and
closes; a second pass lets b gather them from its own row — a particle with no such
contact skips its lower entries. Sums run in slot order (sorted by partner id), so results
do not depend on the thread count, and momentum is exactly conserved. The pair's
dissipated work is booked to a's ledger.

The wall mesh moves with the bowl: slot ``k`` of the workspace's frame table holds the
bowl's pose at the step's time (centre of mass ``frame_c``, rotation ``frame_R`` body →
lab, velocity ``frame_v``, angular velocity ``frame_w``). A grain's position is mapped into
the body frame, where the mesh and its grid never move; the contact normal back to the lab,
and the wall's velocity at the contact point is v_cm + ω × r (at mid-step, with the grain's
mid-step velocity, for the force; at the end of the step for the work). The work the
moving wall does on the grains, Σ dt·(F·v_wall + M_roll·ω), goes to the ledger beside the
dissipation.
Each step also follows every grain's place relative to the mesh's footprint
(``vibrobowl.geometry.footprint``): over a rim and down outside is an escape (the grain is
frozen and leaves every contact), out through a wall is a penetration (flagged; for a grain
in the bowl below the mesh's top, which can leave it only through a wall, the check runs
every ``FOLLOW_EVERY``-th step).
"""


import taichi as ti

from .broadphase import (FLAG_NOT_FINITE, FLAG_OVERLAP, FLAG_PENETRATION, FLAG_WALL_OVERFLOW,
                         STATUS_ABOVE, STATUS_ESCAPED, STATUS_IN, STATUS_OUTSIDE, clamped_cell)
from . import clump
from .contact import hertz_mindlin, released_energy, stored_energy
from .triangle import REGION_FACE, closest_point


# How often the footprint check of a grain in the bowl, below the top, runs (steps): a
# grain that went through the wall is flagged within this many steps of the check that
# would have caught it.
FOLLOW_EVERY = 8


@ti.kernel
def kick_drift(m: ti.template(), s: ti.template(), w: ti.template(), dt: float) -> ti.f64:
    worst = ti.cast(0.0, ti.f64)
    gate = _rebuild_gate(m)
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        moved = _kick_drift(m, s, w, i, dt)
        if moved > gate:
            ti.atomic_max(worst, moved)
    if ti.static(m.n_clumps > 0):
        ti.loop_config(serialize=m.serial_clumps)
        for c in range(m.n_clumps):  # (members move with their clump)
            ti.atomic_max(worst, clump.kick_drift(m, s, w, c, dt))
    return worst


@ti.func
def _kick_drift(m: ti.template(), s: ti.template(), w: ti.template(), i, dt):
    """Half kick and drift of particle i; its squared displacement since the last build
    (escaped grains stay where they are)."""
    moved = ti.cast(0.0, ti.f64)
    if s.status[i] != STATUS_ESCAPED and _free(m, i):  # (members move with their clump)
        acc = s.f[i] * m.inv_mass[i] + m.gravity[None]
        w.v_half[i] = s.v[i] + 0.5 * dt * acc
        w.w_half[i] = s.w[i] + 0.5 * dt * s.tau[i] * m.inv_inertia[i]
        s.x[i] += ti.cast(dt * w.v_half[i], ti.f64)
        moved = (s.x[i] - w.x_ref[i]).norm_sqr()
    return moved


@ti.func
def _rebuild_gate(m: ti.template()):
    """A squared displacement below this never makes the engine rebuild (it does beyond
    (skin/2)²), so the step's maximum need not see it: an atomic max on one shared f64 a
    grain was a compare-and-swap loop each (not made thread-local by Taichi), ~4 ns a grain
    on one thread and a cache line bouncing between two."""
    half = 0.5 * ti.cast(m.skin[None], ti.f64)
    return 0.99 * half * half


@ti.func
def _free(m: ti.template(), i):
    """Whether particle i is a free grain (not a clump's member)."""
    free = True
    if ti.static(m.n_clumps > 0):
        free = m.owner[i] < 0
    return free


@ti.func
def _pair(m: ti.template(), s: ti.template(), w: ti.template(), a, b, k, dt):
    """Contact of particles a < b whose history is entry k of the lists (in a's row).

    Returns (force on a, torque on a, torque on b, dissipated works (3,)); writes the
    slot's history.
    """
    d = ti.cast(s.x[a] - s.x[b], float)
    ra, rb = m.radius[a], m.radius[b]
    reach = ra + rb
    dist = 0.0
    delta = -1.0  # most entries are not touching: no square root for them (the margin
    # leaves the decision to the exact test below)
    d_sqr = d.norm_sqr()
    if d_sqr < reach * reach * 1.0001:
        dist = ti.sqrt(d_sqr)
        delta = reach - dist
    f_a = ti.Vector([0.0, 0.0, 0.0])
    t_a = ti.Vector([0.0, 0.0, 0.0])
    t_b = ti.Vector([0.0, 0.0, 0.0])
    works = ti.Vector([0.0, 0.0, 0.0])
    if delta > 0.0 and dist > 0.0:
        _check_overlap(m, w, a, delta, ti.min(ra, rb))
        n = d * (1.0 / dist)
        arm_a, arm_b = ra - 0.5 * delta, rb - 0.5 * delta
        v_rel = (w.v_half[a] + w.w_half[a].cross(-arm_a * n)) - (w.v_half[b] + w.w_half[b].cross(arm_b * n))
        # end of step, predicted: v_k+1 ≈ v_k+½ + (v_k+½ − v_k)
        va, vb = 2.0 * w.v_half[a] - s.v[a], 2.0 * w.v_half[b] - s.v[b]
        wa, wb = 2.0 * w.w_half[a] - s.w[a], 2.0 * w.w_half[b] - s.w[b]
        v_end = (va + wa.cross(-arm_a * n)) - (vb + wb.cross(arm_b * n))
        w_rel = w.w_half[a] - w.w_half[b]
        ma, mb = m.material[a], m.material[b]
        r_eff = ra * rb / reach
        m_eff = m.mass[a] * m.mass[b] / (m.mass[a] + m.mass[b])
        f, ft, tr, xi, mr, st, works = hertz_mindlin(
            n, delta, v_rel, v_end, w_rel, r_eff, m_eff, m.e_star[ma, mb], m.g_star[ma, mb],
            m.damp_n[ma, mb], m.damp_t[ma, mb], m.friction[ma, mb],
            m.rolling_friction[ma, mb], m.rolling_model[ma, mb], s.hist_xi[k], s.hist_mr[k],
            s.hist_st[k], dt)
        s.hist_xi[k] = xi
        s.hist_mr[k] = mr
        s.hist_st[k] = st
        f_a = f
        t_a = (-arm_a * n).cross(ft) + tr
        t_b = (arm_b * n).cross(-ft) - tr
    elif s.hist_st[k] > 0.0:  # the contact just ended
        r_eff = ra * rb / reach
        works = released_energy(r_eff, s.hist_xi[k], s.hist_mr[k],
                                s.hist_st[k])
        s.hist_xi[k] = ti.Vector([0.0, 0.0, 0.0])
        s.hist_mr[k] = ti.Vector([0.0, 0.0, 0.0])
        s.hist_st[k] = 0.0
    return f_a, t_a, t_b, works


@ti.func
def _wall_contact(m: ti.template(), s: ti.template(), w: ti.template(), i, element, n, delta,
                  material, v_wall, w_wall, v_wall_end, w_wall_end, dt, force, torque, works,
                  touched, power):
    """One contact of particle i with wall element ``element`` (unit normal ``n`` towards
    the grain, overlap ``delta``, wall velocity ``v_wall`` at the contact and angular
    velocity ``w_wall`` at mid-step, ``…_end`` at the end of the step, lab frame): the slot
    keyed by the element holds its history.

    Adds the contact to the running (force, torque, works, touched-slot bits, power the
    wall puts in) and returns them; full slots are flagged and the contact skipped.
    """
    slot = -1
    free = -1
    for q in range(m.wall_slots):
        if s.wall_id[i, q] == element:
            slot = q
        elif s.wall_id[i, q] < 0 and free < 0:
            free = q
    if slot < 0 and free >= 0:
        slot = free
        s.wall_id[i, slot] = element
        s.wall_xi[i, slot] = ti.Vector([0.0, 0.0, 0.0])
        s.wall_mr[i, slot] = ti.Vector([0.0, 0.0, 0.0])
        s.wall_st[i, slot] = 0.0
        s.wall_work[i, slot] = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    if slot < 0:
        ti.atomic_or(w.flags[None], FLAG_WALL_OVERFLOW)
    else:
        _check_overlap(m, w, i, delta, m.radius[i])
        arm = m.radius[i] - delta
        v_rel = w.v_half[i] + w.w_half[i].cross(-arm * n) - v_wall
        v_end = (2.0 * w.v_half[i] - s.v[i] + (2.0 * w.w_half[i] - s.w[i]).cross(-arm * n)
                 - v_wall_end)
        ma, mb = m.material[i], material
        f, ft, tr, xi, mr, st, work = hertz_mindlin(
            n, delta, v_rel, v_end, w.w_half[i] - w_wall, m.radius[i], m.mass[i], m.e_star[ma, mb],
            m.g_star[ma, mb], m.damp_n[ma, mb], m.damp_t[ma, mb], m.friction[ma, mb],
            m.rolling_friction[ma, mb], m.rolling_model[ma, mb], s.wall_xi[i, slot],
            s.wall_mr[i, slot], s.wall_st[i, slot], dt)
        s.wall_xi[i, slot] = xi
        s.wall_mr[i, slot] = mr
        s.wall_st[i, slot] = st
        force += f
        torque += (-arm * n).cross(ft) + tr
        works += work
        touched |= 1 << slot
        # the wall's reaction −f, −tr moves with it (end of step, as the damping's work)
        power += f.dot(v_wall_end) + tr.dot(w_wall_end)
        s.wall_work[i, slot] += ti.cast(work, ti.f64)
    return force, torque, works, touched, power


@ti.func
def _walls(m: ti.template(), s: ti.template(), w: ti.template(), i, dt, k, step):
    """Contacts of particle i with the analytic planes and the wall mesh's triangles (the
    elements 0 … n_planes − 1, then n_planes + face); history in its wall slots. The mesh
    is where frame ``k`` puts it; ``step`` (the step's number) staggers the footprint check
    (``FOLLOW_EVERY``).

    On a tessellated wall the grain feels the faces it is over, not also the neighbours'
    shared edges and vertices: faces touched in their face region are contacts; a grain
    whose nearest points lie on edges or vertices (over a shared edge, say, where both faces
    report the same point) gets one contact, the deepest such point — of an active feature
    (a real ridge or a free edge) always, of an inactive one only if no face touches it
    (``vibrobowl.geometry.features``).

    One loop visits the planes, the faces of the grain's cell, then that edge/vertex
    contact, and evaluates each contact at one place: the contact law is inlined once
    (each inlined copy costs seconds of compile time).

    Returns (force, torque, dissipated works, power the moving wall puts in, escaped now);
    updates the grain's status and flags a penetration.
    """
    force = ti.Vector([0.0, 0.0, 0.0])
    torque = ti.Vector([0.0, 0.0, 0.0])
    works = ti.Vector([0.0, 0.0, 0.0])
    still = ti.Vector([0.0, 0.0, 0.0])
    power = 0.0
    escaped = False
    touched = 0  # bit q set: wall slot q in contact this step
    rot = ti.Matrix.identity(ti.f64, 3)
    x = s.x[i]
    status = STATUS_IN
    first, faces = 0, 0  # the grain's cell's entries in the face grid
    feature = 0  # 1: the edge/vertex contact's turn (after the faces)
    c = -1
    if ti.static(m.n_faces > 0):
        rot = w.frame_R[k]
        x = _to_body(w, s.x[i], k)
        status = s.status[i]
        c = _mesh_cell(m, x)
        if ti.static(m.n_clumps > 0):
            if m.owner[i] >= 0:  # a member: the grid of the members' reach
                cb = clamped_cell(x, m.member_mesh_lo[None], m.member_mesh_cell[None],
                                  m.member_mesh_dims)
                c = m.member_mesh_base + (cb[2] * m.member_mesh_dims[1] + cb[1]) * (
                    m.member_mesh_dims[0]) + cb[0]
        # a grain in the bowl below the mesh's top stays in it unless it goes through a
        # wall: that check (the footprint raster) runs on every FOLLOW_EVERY-th step of
        # it, staggered, and not at all in a cell inside the bowl away from the faces
        # (m.mesh_inside); grains above the top or out of the bowl are followed every step
        if status != STATUS_IN or x[2] > m.mesh_top[None] or (
                (step + i) % FOLLOW_EVERY == 0 and m.mesh_inside[c] == 0):
            status = _follow(m, s, w, i, x)
        escaped = status == STATUS_ESCAPED
        first = m.face_cell_start[c]
        if not escaped:
            faces = m.face_cell_start[c + 1] - first
        if faces > 0:  # (most cells list none: nothing to scan, skip or remember)
            feature = 1
            # the last scan of this cell's faces found them all at least r + gap away:
            # within gap of where it was, none can touch (no face, edge or vertex contact)
            gap = w.wall_gap[i]
            if w.wall_cell[i] == c and gap > 0.0 and (x - w.wall_ref[i]).norm_sqr() < gap * gap:
                faces, feature = 0, 0
    nearest = ti.cast(1e30, ti.f64)  # a lower bound on the distance to the scanned faces
    faces_touched = 0
    best_active, best_inactive = -1, -1
    depth_active, depth_inactive = 0.0, 0.0
    n_active = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    n_inactive = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    q_active = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    q_inactive = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    for j in range(m.n_planes + faces + feature):
        element = -1
        delta = 0.0
        normal = ti.Vector([0.0, 0.0, 0.0])  # lab, for a plane
        n_body = ti.Vector([0.0, 0.0, 0.0], ti.f64)  # body frame, for a face
        q_body = ti.Vector([0.0, 0.0, 0.0], ti.f64)
        material = m.mesh_material
        if j < m.n_planes:
            delta, material = _plane_overlap(m, s, i, j)
            if delta > 0.0:
                element, normal = j, m.plane_normal[j]
        elif ti.static(m.n_faces > 0):  # (not compiled for a model without a mesh)
            if j < m.n_planes + faces:
                face = m.face_cell_ids[first + j - m.n_planes]
                # cheap rejections first: the face's bounding sphere, then its plane (each
                # a lower bound on the distance, for the skip above)
                reach = m.radius[i] + m.face_bound[face]
                rel = x - m.face_centre[face]
                height = ti.abs(rel.dot(m.face_normal[face]))
                q = x
                region = REGION_FACE
                d = ti.Vector([0.0, 0.0, 0.0], ti.f64)
                dist = ti.cast(0.0, ti.f64)
                depth = 0.0
                if rel.norm_sqr() >= reach * reach:
                    nearest = ti.min(nearest, rel.norm() - m.face_bound[face])
                elif height >= m.radius[i]:
                    nearest = ti.min(nearest, height)
                else:  # (only here a distance: no square root for the rejected faces)
                    q, region = closest_point(x, m.face_vertex[face, 0], m.face_vertex[face, 1],
                                              m.face_vertex[face, 2])
                    d = x - q
                    dist = d.norm()
                    nearest = ti.min(nearest, dist)
                    depth = m.radius[i] - ti.cast(dist, float)
                if depth > 0.0 and dist > 0.0:
                    n = d * (1.0 / dist)
                    if region == REGION_FACE:
                        if status == STATUS_IN and d.dot(m.face_normal[face]) < 0.0:
                            _flag_penetration(w, i)  # the centre is behind the wall
                        faces_touched += 1
                        element, delta, n_body, q_body = m.n_planes + face, depth, n, q
                    elif (m.face_flags[face] >> (region - 1)) & 1 == 1:
                        if depth > depth_active:
                            best_active, depth_active, n_active, q_active = face, depth, n, q
                    elif depth > depth_inactive:
                        best_inactive, depth_inactive, n_inactive, q_inactive = face, depth, n, q
            else:
                if best_active < 0 and faces_touched == 0 and best_inactive >= 0:
                    best_active, depth_active = best_inactive, depth_inactive
                    n_active, q_active = n_inactive, q_inactive
                if best_active >= 0:
                    element, delta = m.n_planes + best_active, depth_active
                    n_body, q_body = n_active, q_active
        if element >= 0:
            v_wall, w_wall, v_end, w_end = still, still, still, still
            if element >= m.n_planes:
                normal, v_wall, v_end = _wall_point(w, rot, n_body, q_body, k)
                w_wall, w_end = w.frame_w[k], w.frame_w_end[k]
            force, torque, works, touched, power = _wall_contact(
                m, s, w, i, element, normal, delta, material, v_wall, w_wall, v_end, w_end,
                dt, force, torque, works, touched, power)
    if ti.static(m.n_faces > 0):
        if feature == 1:  # scanned: remember where, and how far the faces were
            w.wall_cell[i] = c
            w.wall_ref[i] = x
            w.wall_gap[i] = nearest - m.radius[i]
    # contacts that ended release their springs' energy (the slots in use are the bits
    # of w.wall_open, set from the ids by the rebuild that follows a state set from outside:
    # a grain in flight reads one word, not its wall_slots ids)
    opened = w.wall_open[i]
    ended = opened & ~touched
    if ended != 0:
        for q in range(m.wall_slots):
            if (ended >> q) & 1 == 1:
                work = released_energy(m.radius[i], s.wall_xi[i, q], s.wall_mr[i, q],
                                       s.wall_st[i, q])
                works += work
                s.wall_work[i, q] += ti.cast(work, ti.f64)
                _book_wall(s, i, q)
                s.wall_id[i, q] = -1
    if touched != opened:  # (every open slot not touched was just closed)
        w.wall_open[i] = touched
    return force, torque, works, power, escaped


@ti.func
def _to_body(w: ti.template(), x, k):
    """Lab position x (f64) in the bowl's body frame of frame k."""
    return w.frame_R[k].transpose() @ (x - w.frame_c[k])


@ti.func
def _wall_point(w: ti.template(), rot, n, q, k):
    """(lab normal, lab wall velocity v_cm + ω × r at mid-step and at the end of the step)
    of a contact at body-frame wall point ``q`` with body-frame normal ``n``."""
    arm = ti.cast(rot @ q, float)
    return (ti.cast(rot @ n, float), w.frame_v[k] + w.frame_w[k].cross(arm),
            w.frame_v_end[k] + w.frame_w_end[k].cross(arm))


@ti.func
def _over_floor(m: ti.template(), x):
    """(whether body-frame position x lies over the mesh's footprint, the lowest z of the
    floor there)."""
    rel = (ti.Vector([x[0], x[1]]) - m.foot_lo[None]) / m.foot_cell[None]
    ix, iy = ti.cast(ti.floor(rel[0]), ti.i32), ti.cast(ti.floor(rel[1]), ti.i32)
    over = False
    floor = ti.cast(0.0, ti.f64)
    if 0 <= ix < m.foot_dims[0] and 0 <= iy < m.foot_dims[1]:
        low = m.foot_floor[ix, iy]
        over = low < 1.0e38  # (src/vibrobowl/dem/model.py FOOT_NONE where no floor)
        floor = ti.cast(low, ti.f64)
    return over, floor


@ti.func
def _follow(m: ti.template(), s: ti.template(), w: ti.template(), i, x):
    """Update the status of grain i at body-frame position x; returns it."""
    status = s.status[i]
    over, floor = _over_floor(m, x)
    if over:
        if status == STATUS_IN and x[2] < floor - m.radius[i]:
            _flag_penetration(w, i)  # fell through the floor
        status = STATUS_IN
    elif x[2] > m.mesh_top[None]:
        if status == STATUS_IN:
            status = STATUS_ABOVE
    elif status == STATUS_ABOVE:
        status = STATUS_ESCAPED
    elif status == STATUS_IN:
        _flag_penetration(w, i)  # out of the footprint below the top: through a wall
    s.status[i] = status
    return status


@ti.func
def _check_overlap(m: ti.template(), w: ti.template(), i, delta, r_min):
    """Flag a contact of particle i whose overlap ``delta`` is beyond the model's limit
    fraction of the smaller radius ``r_min`` (Hertz holds for small overlaps only)."""
    if delta > m.max_overlap[None] * r_min:  # (a division only for a flagged one)
        fraction = delta / r_min
        ti.atomic_or(w.flags[None], FLAG_OVERLAP)
        ti.atomic_max(w.overlap[None], fraction)
        ti.atomic_min(w.overlap_culprit[None], i)


@ti.func
def _flag_penetration(w: ti.template(), i):
    ti.atomic_or(w.flags[None], FLAG_PENETRATION)
    ti.atomic_min(w.culprit[None], i)


@ti.kernel
def classify(m: ti.template(), s: ti.template(), w: ti.template(), k: ti.i32):
    """Initial statuses in frame k: over the footprint, in the bowl; elsewhere, outside."""
    for i in range(m.n):
        if ti.static(m.n_faces > 0):
            if s.status[i] != STATUS_ESCAPED:
                s.status[i] = STATUS_OUTSIDE
                over, _ = _over_floor(m, _to_body(w, s.x[i], k))
                if over:
                    s.status[i] = STATUS_IN


@ti.func
def _wall_overlap(m: ti.template(), s: ti.template(), w: ti.template(), i, element, k):
    """(overlap of particle i with wall element ``element`` in frame k, its material)."""
    delta = 0.0
    material = m.mesh_material
    if element < m.n_planes:
        delta, material = _plane_overlap(m, s, i, element)
    elif ti.static(m.n_faces > 0):
        face = element - m.n_planes
        x = _to_body(w, s.x[i], k)
        q, _ = closest_point(x, m.face_vertex[face, 0], m.face_vertex[face, 1],
                             m.face_vertex[face, 2])
        delta = m.radius[i] - ti.cast((x - q).norm(), float)
    return delta, material


@ti.func
def _plane_overlap(m: ti.template(), s: ti.template(), i, p):
    """(overlap of particle i with plane p, the plane's material)."""
    n = m.plane_normal[p]
    gap = ti.cast((s.x[i] - m.plane_point[p]).dot(ti.cast(n, ti.f64)), float)
    return m.radius[i] - gap, m.plane_material[p]


@ti.func
def _mesh_cell(m: ti.template(), x):
    """Index of the wall mesh's grid cell holding position x (clamped into the grid)."""
    c = clamped_cell(x, m.mesh_lo[None], m.mesh_cell[None], m.mesh_dims)
    return (c[2] * m.mesh_dims[1] + c[1]) * m.mesh_dims[0] + c[0]


@ti.func
def _book_wall(s: ti.template(), i, q):
    """Move the work gathered in i's wall slot q to the wall element's total. Done once a
    contact, not once a step: a few elements shared by many grains would make per-step
    atomics a hot spot (a third of the step time of a 10k-grain bed in a box)."""
    element = s.wall_id[i, q]
    for c in ti.static(range(3)):
        ti.atomic_add(s.wall_energy[element][c], s.wall_work[i, q][c])
    s.wall_work[i, q] = ti.Vector([0.0, 0.0, 0.0], ti.f64)


@ti.kernel
def flush_wall_energy(m: ti.template(), s: ti.template()):
    """Book the work of the contacts still open to their wall elements (before reading
    ``s.wall_energy``)."""
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        for q in range(m.wall_slots):
            if s.wall_id[i, q] >= 0:
                _book_wall(s, i, q)


def bind_forces(m, s, w):
    """The step's kernel for model ``m``, state ``s`` and workspace ``w``:
    ``forces(dt, drift, k, step) -> worst``, see :func:`_forces`. Bound once per engine: a
    launch with three template arguments costs ~25 µs more in Python (measured: 57 against
    ~30 µs an empty launch), 2 % of a 10k-grain step and more of a small one."""

    @ti.kernel
    def forces(dt: float, drift: ti.i32, k: ti.i32, step: ti.i32) -> ti.f64:
        return _forces(m, s, w, dt, drift, k, step)

    return forces


@ti.func
def _forces(m: ti.template(), s: ti.template(), w: ti.template(), dt, drift, k, step):
    """Contacts (the mesh in frame ``k``) and the end of step number ``step``; with
    ``drift`` also the half kick and drift that begin the next step (returning the largest
    squared displacement since the last build, as ``kick_drift`` does, or 1e30 when a grain
    escaped: the lists must drop it) — one parallel loop less a step. Its loops are the
    kernel's top-level loops (parallel)."""
    worst = ti.cast(0.0, ti.f64)
    gate = _rebuild_gate(m)
    # pass 1: every pair once, by its lower id; results parked in the pair's slot
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        force = ti.Vector([0.0, 0.0, 0.0])
        torque = ti.Vector([0.0, 0.0, 0.0])
        works = ti.Vector([0.0, 0.0, 0.0])
        start = s.nbr_start[i]
        for e in range(start + w.first_upper[i], start + s.nbr_count[i]):
            j = s.nbr[e]
            was = s.hist_st[e] > 0.0
            f_a, t_a, t_b, wk = _pair(m, s, w, i, j, e, dt)
            now = s.hist_st[e] > 0.0
            # parked in j's row in contact only (else f_a = t_b = 0; most entries of a
            # vibrated bed are not touching, and each cost 48 B of writes and reads)
            if ti.static(m.n_clumps > 0) or now or was != now:
                low = w.mirror[e]  # the pair's entry in j's row
                if now:
                    w.pair_f[low] = f_a
                    w.pair_tb[low] = t_b
                if was != now:  # opened or closed: j's mark and count follow
                    if now:
                        w.low_on[low] = ti.cast(1, ti.i8)
                        ti.atomic_add(w.low_count[j], 1)
                    else:
                        w.low_on[low] = ti.cast(0, ti.i8)
                        ti.atomic_sub(w.low_count[j], 1)
                if ti.static(m.n_clumps > 0):
                    w.pair_work[low] = wk  # for the partner's surface ledger
            force += f_a
            torque += t_a
            works += wk
        w.part_f[i] = force
        w.part_t[i] = torque
        if _nonzero(works):  # (most grains of a vibrated bed are in flight: the
            # f64 ledger's read and write were a fifth of the step at 50k grains)
            s.dissipated[i] += ti.cast(works, ti.f64)
            if not _free(m, i):
                s.surface[i] += ti.cast(works, ti.f64)
    # pass 2: gather the pairs computed by lower partners, the walls; finish the step
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        if s.status[i] != STATUS_ESCAPED:
            force = w.part_f[i]
            torque = w.part_t[i]
            start = s.nbr_start[i]
            free = _free(m, i)
            gathered = ti.Vector([0.0, 0.0, 0.0])
            lower = 0  # (most grains of a vibrated bed touch no lower partner: no loop)
            if ti.static(m.n_clumps > 0) or w.low_count[i] > 0:
                lower = w.first_upper[i]
            for e in range(start, start + lower):
                if w.low_on[e] != 0:  # (a pair not in contact parks nothing)
                    force -= w.pair_f[e]
                    torque += w.pair_tb[e]
                if ti.static(m.n_clumps > 0):
                    gathered += w.pair_work[e]
            fw, tw, ww, pw, gone = _walls(m, s, w, i, dt, k, step)
            force += fw
            torque += tw
            if _nonzero(ww) or pw != 0.0:  # (in flight: no ledger traffic)
                s.dissipated[i] += ti.cast(ww, ti.f64)
                s.exchange[i][0] += ti.cast(dt * pw, ti.f64)
            s.f[i] = force
            s.tau[i] = torque
            if not free:  # a member: its clump ends the step (kernels/clump.py)
                s.surface[i] += ti.cast(gathered + ww, ti.f64)
                continue
            s.v[i] = w.v_half[i] + 0.5 * dt * (force * m.inv_mass[i] + m.gravity[None])
            s.w[i] = w.w_half[i] + 0.5 * dt * torque * m.inv_inertia[i]
            if not (ti.abs(force.norm_sqr()) < 1e30 and ti.abs(s.v[i].norm_sqr()) < 1e30):
                ti.atomic_or(w.flags[None], FLAG_NOT_FINITE)
            if gone:  # over the rim and down outside: frozen, its kinetic energy booked
                s.exchange[i][1] += ti.cast(_kinetic(m, s, i), ti.f64)
                zero = ti.Vector([0.0, 0.0, 0.0])
                s.v[i], s.w[i], s.f[i], s.tau[i] = zero, zero, zero, zero
                w.v_half[i], w.w_half[i] = zero, zero
                ti.atomic_max(worst, 1e30)
            elif drift != 0:  # no other particle reads i's x or v½ in this pass
                moved = _kick_drift(m, s, w, i, dt)
                if moved > gate:
                    ti.atomic_max(worst, moved)
    if ti.static(m.n_clumps > 0):  # pass 3: the clumps end their step from their members'
        ti.loop_config(serialize=m.serial_clumps)
        for c in range(m.n_clumps):
            ti.atomic_max(worst, clump.finish(m, s, w, c, dt, drift))
    return worst


@ti.func
def _nonzero(v):
    return v[0] != 0.0 or v[1] != 0.0 or v[2] != 0.0


@ti.func
def _kinetic(m: ti.template(), s: ti.template(), i):
    return 0.5 * m.mass[i] * s.v[i].norm_sqr() + 0.5 * s.w[i].norm_sqr() / m.inv_inertia[i]


@ti.kernel
def energies(m: ti.template(), s: ti.template(), w: ti.template(), out: ti.template(),
             k: ti.i32):
    """out[0] kinetic, [1] gravitational potential (0 at z = 0), [2] stored elastic, [3:6]
    dissipated (normal, tangential, rolling), [6] work done by the moving wall, [7] kinetic
    energy carried off by escaped grains; J, all in f64; the mesh in frame k."""
    for c in range(8):
        out[c] = 0.0
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        if _free(m, i):  # (a clump's energy is its own: kernels/clump.py)
            out[0] += ti.cast(_kinetic(m, s, i), ti.f64)
            out[1] += -ti.cast(m.mass[i], ti.f64) * s.x[i].dot(ti.cast(m.gravity[None], ti.f64))
        stored = 0.0
        start = s.nbr_start[i]
        for e in range(start + w.first_upper[i], start + s.nbr_count[i]):  # pairs once
            j = s.nbr[e]
            dist = ti.cast((s.x[i] - s.x[j]).norm(), float)
            delta = m.radius[i] + m.radius[j] - dist
            if delta > 0.0:
                ma, mb = m.material[i], m.material[j]
                r_eff = m.radius[i] * m.radius[j] / (m.radius[i] + m.radius[j])
                stored += stored_energy(delta, r_eff, m.e_star[ma, mb], m.g_star[ma, mb],
                                        s.hist_xi[e], s.hist_mr[e])
        for q in range(m.wall_slots):
            p = s.wall_id[i, q]
            if p >= 0:
                delta, mb = _wall_overlap(m, s, w, i, p, k)
                if delta > 0.0:
                    ma = m.material[i]
                    stored += stored_energy(delta, m.radius[i], m.e_star[ma, mb],
                                            m.g_star[ma, mb], s.wall_xi[i, q], s.wall_mr[i, q])
        out[2] += ti.cast(stored, ti.f64)
        for c in ti.static(range(3)):
            out[3 + c] += s.dissipated[i][c]
        out[6] += s.exchange[i][0]
        out[7] += s.exchange[i][1]
