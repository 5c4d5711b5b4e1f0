"""Wall contacts: analytic planes fixed in the lab and the bowl's moving triangle mesh.

Wall elements are numbered planes first (0 … n_planes − 1), then n_planes + face. A
particle keeps up to ``m.wall_slots`` wall contacts, each slot keyed by its element
(``s.wall_id``) with the contact's history beside it.

The wall mesh moves with the bowl: slot ``k`` of the workspace's frame table holds the
bowl's pose at the step's time (centre of mass ``frame_c``, rotation ``frame_R`` body →
lab, velocity ``frame_v``, angular velocity ``frame_w``). A grain's position is mapped into
the body frame, where the mesh and its grid never move; the contact normal back to the lab,
and the wall's velocity at the contact point is v_cm + ω × r (at mid-step, with the grain's
mid-step velocity, for the force; at the end of the step for the work). The work the
moving wall does on the grains, Σ dt·(F·v_wall + M_roll·ω), goes to the ledger beside the
dissipation. The same pass follows every grain's status (:mod:`.status`).

Fields used: model ``m`` (radii, masses, materials, planes, the mesh and its grids, the
footprint), state ``s`` (positions, velocities, wall slots, statuses, the wall elements'
energy), workspace ``ws`` (mid-step velocities, the frame table, each grain's last face
scan and the faces it listed, flags).
"""

import taichi as ti

from . import (
    maps,  # (the module: maps imports clump, which imports the ledger and so this)
    real,
)
from .assembly import Side, particle_side, touch
from .broadphase import clamped_cell
from .contact import History, released_energy, vec3
from .status import (
    FLAG_WALL_OVERFLOW,
    FOLLOW_EVERY,
    STATUS_ESCAPED,
    STATUS_IN,
    check_overlap,
    flag_penetration,
    follow,
    to_body,
)
from .triangle import REGION_FACE, closest_point

# A full scan of a grain's cell lists (up to WALL_LIST of them, in the cell's order) the
# faces nearer than its radius and WALL_MARGIN radii: while the grain stays in the cell and
# within the unlisted faces' gap of where it was scanned, only those can touch it, and only
# those are tested. A grain resting on the wall so tests the one or two faces it sits on,
# not its cell's dozen; the margin is what it may slide before the next full scan.
WALL_LIST = 6
WALL_MARGIN = 0.25


@real.dataclass
class Totals:
    """A particle's wall contacts of one step, summed: force (N) and torque (N·m) on it,
    dissipated works (J, ``contact.WORK_*``), the power the moving wall puts in (W),
    ``touched``, bit q set for each wall slot q in contact, and of force and torque the
    share of the lab's planes (summed only in a model with planes): the rest is the
    bowl's mesh's, whose reaction on the bowl :func:`.machine.booked` gives."""

    force: vec3
    torque: vec3
    works: vec3
    power: float
    touched: ti.i32
    lab_f: vec3  # the share of force and torque of the planes fixed in the lab (not the bowl)
    lab_t: vec3


@ti.func
def wall_contact(
    m: ti.template(),
    s: ti.template(),
    ws: ti.template(),
    i,
    element,
    n,
    delta,
    material,
    wall: Side,
    dt,
    tot: Totals,
    fresh,
):
    """One contact of particle i with wall element ``element`` (unit normal ``n`` towards
    the grain, overlap ``delta``, the wall's motion at the contact point ``wall``, lab
    frame): the slot keyed by the element holds its history. A new slot is an impact when
    ``fresh`` (the grain touched no wall in the last step: one that slides onto the next
    face of the mesh is not hitting it). A clump member books the contact on its part
    (:func:`.maps.book_part`); the element's slot keeps it for the element.

    Returns the running totals ``tot`` with the contact added; full slots are flagged and
    the contact skipped.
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
        s.wall_work[i, slot] = ti.Vector([0.0] * maps.N_MAP, ti.f64)
    if slot < 0:
        ti.atomic_or(ws.flags[None], FLAG_WALL_OVERFLOW)
    else:
        check_overlap(m, ws, i, delta, m.radius[i])
        arm = m.radius[i] - delta
        f, _, tr, t, new, work, wear = touch(
            m,
            n,
            delta,
            particle_side(s, ws, i),
            arm,
            wall,
            m.radius[i],
            m.mass[i],
            m.material[i],
            material,
            wall_history(s, i, slot),
            dt,
            fresh,
        )
        s.wall_xi[i, slot] = new.xi
        s.wall_mr[i, slot] = new.m_roll
        s.wall_st[i, slot] = new.s_t
        tot.force += f
        tot.torque += t
        tot.works += work
        tot.touched |= 1 << slot
        # the wall's reaction −f, −tr moves with it (end of step, as the damping's work);
        # cast to the total's type, as the implicit conversion did (with a warning at
        # every compile)
        tot.power += ti.cast(f.dot(wall.v_end) + tr.dot(wall.w_end), float)
        if ti.static(m.n_planes > 0):
            if element < m.n_planes:  # (a plane fixed in the lab, not the bowl)
                tot.lab_f += f
                tot.lab_t += t
        # (i's own slot, written by i's thread alone: a plain add. Taichi makes `+=` on a
        # field atomic unless every index is the loop's, and an atomic f64 add is a
        # compare-and-swap loop, seven of them a wall contact)
        s.wall_work[i, slot] = s.wall_work[i, slot] + maps.entry(work, wear)
        if ti.static(m.clump_rows > 0):
            if m.owner[i] >= 0:  # at the contact point, on the wall's surface
                maps.book_part(m, s, m.owner[i], s.x[i] - ti.cast(arm * n, ti.f64), work, wear)
    return tot


@ti.func
def wall_history(s: ti.template(), i, q):
    """The history of particle i's wall slot q."""
    return History(xi=s.wall_xi[i, q], m_roll=s.wall_mr[i, q], s_t=s.wall_st[i, q])


@ti.func
def walls(m: ti.template(), s: ti.template(), ws: ti.template(), i, dt, k, step):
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

    One loop visits the planes, the faces of the grain's cell (or, while none of the others
    can reach it, those its last full scan listed: ``WALL_LIST``), then that edge/vertex
    contact, and evaluates each contact at one place: the contact law is inlined once
    (each inlined copy costs seconds of compile time).

    Returns the :class:`Totals` and whether it escaped now; updates the grain's status and
    flags a penetration.
    """
    still = ti.Vector([0.0, 0.0, 0.0])
    from_list = 0  # 1: the faces to test are the last full scan's list (ws.wall_faces)
    tot = Totals(
        force=still, torque=still, works=still, power=0.0, touched=0, lab_f=still, lab_t=still
    )
    escaped = False
    rot = ti.Matrix.identity(ti.f64, 3)
    x = s.x[i]
    status = STATUS_IN
    first, faces = 0, 0  # the grain's cell's entries in the face grid
    feature = 0  # 1: the edge/vertex contact's turn (after the faces)
    c = -1
    if ti.static(m.has_mesh):
        rot = ws.frame_R[k]
        x = to_body(ws, s.x[i], k)
        status = s.status[i]
        c = _mesh_cell(m, x)
        if ti.static(m.clump_rows > 0):
            if m.owner[i] >= 0:  # a member: the grid of the members' reach
                nb = m.member_n[None]
                cb = clamped_cell(x, m.member_mesh_lo[None], m.member_mesh_cell[None], nb)
                c = m.member_base[None] + (cb[2] * nb[1] + cb[1]) * nb[0] + cb[0]
        # a grain in the bowl below the mesh's top stays in it unless it goes through a
        # wall: that check (the footprint raster) runs on every FOLLOW_EVERY-th step of
        # it, staggered, and not at all in a cell inside the bowl away from the faces
        # (m.mesh_inside); grains above the top or out of the bowl are followed every step
        check = status != STATUS_IN or x[2] > m.mesh_top[None]
        if not check and (step + i) % FOLLOW_EVERY == 0 and m.mesh_inside[c] == 0:
            # over its cell's highest floor, less its radius, in a cell wholly over the
            # floor (m.cell_floor), the check would leave the grain as it is and flag
            # nothing: the raster (megabytes, read at random) is not read
            check = x[2] < ti.cast(m.cell_floor[c], ti.f64) - m.radius[i]
        if check:  # (one inlined copy of the check)
            status = follow(m, s, ws, i, x)
        escaped = status == STATUS_ESCAPED
        first = m.face_cell_start[c]
        if not escaped:
            faces = m.face_cell_start[c + 1] - first
        if faces > 0:  # (most cells list none: nothing to scan, skip or remember)
            feature = 1
            # the last scan of this cell's faces found those it did not list at least
            # r + gap away: within gap of where it was, none of them can touch (no face,
            # edge or vertex contact), and the listed ones are all there is to test
            gap = ws.wall_gap[i]
            if ws.wall_cell[i] == c and gap > 0.0 and (x - ws.wall_ref[i]).norm_sqr() < gap * gap:
                listed = ti.cast(ws.wall_listed[i], ti.i32)
                faces, feature, from_list = listed, ti.select(listed > 0, 1, 0), 1
    nearest = ti.cast(1e30, ti.f64)  # a lower bound on the distance to the unlisted faces
    listing = 0  # a full scan: the faces it lists so far
    radius = ti.cast(m.radius[i], ti.f64)
    near = radius * (1.0 + WALL_MARGIN)  # (a face nearer is listed)
    # a full scan rejects only the faces farther than the list's reach, so that it lists by
    # their distance; a listed face is tested for contact alone
    test = ti.select(from_list == 0, near, radius)
    faces_touched = 0
    best_active, best_inactive = -1, -1
    depth_active, depth_inactive = 0.0, 0.0
    n_active = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    n_inactive = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    q_active = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    q_inactive = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    fresh = ws.wall_open[i] == 0  # (no wall contact in the last step: a new one hits)
    mesh_material = _mesh_material(m)  # (read once, not at every element)
    for j in range(m.n_planes + faces + feature):
        element = -1
        delta = 0.0
        normal = ti.Vector([0.0, 0.0, 0.0])  # lab, for a plane
        n_body = ti.Vector([0.0, 0.0, 0.0], ti.f64)  # body frame, for a face
        q_body = ti.Vector([0.0, 0.0, 0.0], ti.f64)
        material = mesh_material
        if j < m.n_planes:
            delta, material = plane_overlap(m, s, i, j)
            if delta > 0.0:
                element, normal = j, m.plane_normal[j]
        elif ti.static(m.has_mesh):  # (not compiled for a model without a mesh)
            if j < m.n_planes + faces:
                at = j - m.n_planes
                face = 0
                if from_list != 0:
                    face = ws.wall_faces[i, at]
                else:
                    face = m.face_cell_ids[first + at]
                # cheap rejections first: the face's bounding sphere, then its plane (each
                # a lower bound on the distance, for the skip above), both at ``test``
                reach = test + m.face_bound[face]
                rel = x - m.face_centre[face]
                height = ti.abs(rel.dot(m.face_normal[face]))
                q = x
                region = REGION_FACE
                d = ti.Vector([0.0, 0.0, 0.0], ti.f64)
                dist = ti.cast(0.0, ti.f64)
                depth = 0.0
                lower = height  # a lower bound on the distance to the face
                if rel.norm_sqr() >= reach * reach:
                    lower = rel.norm() - m.face_bound[face]
                elif height < test:  # (only here a distance: no square root for the
                    # rejected faces)
                    q, region = closest_point(
                        x, m.face_vertex[face, 0], m.face_vertex[face, 1], m.face_vertex[face, 2]
                    )
                    d = x - q
                    dist = d.norm()
                    lower = dist
                    depth = m.radius[i] - ti.cast(dist, float)
                if from_list == 0:  # a full scan: listed if near, else it bounds the gap
                    if lower < near and listing < WALL_LIST:
                        ws.wall_faces[i, listing] = face
                        listing += 1
                    else:
                        nearest = ti.min(nearest, lower)
                if depth > 0.0 and dist > 0.0:
                    n = d * (1.0 / dist)
                    if region == REGION_FACE:
                        if status == STATUS_IN and d.dot(m.face_normal[face]) < 0.0:
                            flag_penetration(ws, i)  # the centre is behind the wall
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
            wall = Side(v=still, w=still, v_end=still, w_end=still)  # a plane stands still
            if element >= m.n_planes:
                normal, wall = wall_point(ws, rot, n_body, q_body, k)
            tot = wall_contact(m, s, ws, i, element, normal, delta, material, wall, dt, tot, fresh)
    if ti.static(m.has_mesh):
        if feature == 1 and from_list == 0:  # scanned: remember where, which faces were
            # near, and how far the others were
            ws.wall_cell[i] = c
            ws.wall_ref[i] = x
            ws.wall_gap[i] = nearest - m.radius[i]
            ws.wall_listed[i] = ti.cast(listing, ti.i8)
    # contacts that ended release their springs' energy (the slots in use are the bits
    # of ws.wall_open, set from the ids by the rebuild that follows a state set from outside:
    # a grain in flight reads one word, not its wall_slots ids)
    opened = ws.wall_open[i]
    touched = tot.touched
    ended = opened & ~touched
    if ended != 0:
        for q in range(m.wall_slots):
            if (ended >> q) & 1 == 1:
                work = released_energy(m.radius[i], wall_history(s, i, q))
                tot.works += work
                none = ti.Vector([0.0, 0.0, 0.0, 0.0])
                s.wall_work[i, q] = s.wall_work[i, q] + maps.entry(work, none)  # (as above)
                if ti.static(m.clump_rows > 0):
                    if m.owner[i] >= 0:  # (where the contact was is gone: nearest the member)
                        maps.book_part(m, s, m.owner[i], s.x[i], work, none)
                book_wall(s, i, q)
                s.wall_id[i, q] = -1
    if touched != opened:  # (every open slot not touched was just closed)
        ws.wall_open[i] = touched
    return tot, escaped


@ti.func
def wall_point(ws: ti.template(), rot, n, q, k):
    """(lab normal, the wall's motion at the contact) of a contact at body-frame wall point
    ``q`` with body-frame normal ``n``: v_cm + ω × r at mid-step and at the end of the
    step."""
    arm = ti.cast(rot @ q, float)
    return ti.cast(rot @ n, float), Side(
        v=ws.frame_v[k] + ws.frame_w[k].cross(arm),
        w=ws.frame_w[k],
        v_end=ws.frame_v_end[k] + ws.frame_w_end[k].cross(arm),
        w_end=ws.frame_w_end[k],
    )


@ti.func
def _mesh_material(m: ti.template()):
    """The wall mesh's material (0 in a model without a mesh, which reads none)."""
    material = 0
    if ti.static(m.has_mesh):
        material = m.mesh_material[None]
    return material


@ti.func
def wall_overlap(m: ti.template(), s: ti.template(), ws: ti.template(), i, element, k):
    """(overlap of particle i with wall element ``element`` in frame k, its material)."""
    delta = 0.0
    material = _mesh_material(m)
    if element < m.n_planes:
        delta, material = plane_overlap(m, s, i, element)
    elif ti.static(m.has_mesh):
        face = element - m.n_planes
        x = to_body(ws, s.x[i], k)
        q, _ = closest_point(
            x, m.face_vertex[face, 0], m.face_vertex[face, 1], m.face_vertex[face, 2]
        )
        delta = m.radius[i] - ti.cast((x - q).norm(), float)
    return delta, material


@ti.func
def plane_overlap(m: ti.template(), s: ti.template(), i, p):
    """(overlap of particle i with plane p, the plane's material)."""
    n = m.plane_normal[p]
    gap = ti.cast((s.x[i] - m.plane_point[p]).dot(ti.cast(n, ti.f64)), float)
    return m.radius[i] - gap, m.plane_material[p]


@ti.func
def _mesh_cell(m: ti.template(), x):
    """Index of the wall mesh's grid cell holding position x (clamped into the grid)."""
    dims = m.mesh_n[None]
    c = clamped_cell(x, m.mesh_lo[None], m.mesh_cell[None], dims)
    return (c[2] * dims[1] + c[1]) * dims[0] + c[0]


@ti.func
def book_wall(s: ti.template(), i, q):
    """Move the work gathered in i's wall slot q to the wall element's total. Done once a
    contact, not once a step: a few elements shared by many grains would make per-step
    atomics on them a hot spot."""
    ti.atomic_add(s.wall_energy[s.wall_id[i, q]], s.wall_work[i, q])
    s.wall_work[i, q] = ti.Vector([0.0] * maps.N_MAP, ti.f64)


@ti.kernel
def flush_wall_energy(m: ti.template(), s: ti.template()):
    """Book the work of the contacts still open to their wall elements (before reading
    ``s.wall_energy``)."""
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):
        for q in range(m.wall_slots):
            if s.wall_id[i, q] >= 0:
                book_wall(s, i, q)
