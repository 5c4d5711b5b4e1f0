"""The finishing maps: each contact's works booked where it happens, by mechanism.

A map entry holds, per face (of the bowl's mesh, or of a part's own mesh), the seven
``MAP_*`` slots below, J (the count is a count): the contact law's dissipated works
(normal damping, tangential, rolling; their sum is the dissipated total), the Coulomb slip
work (the shear work, the finishing proxy), Archard's normal force × sliding distance, and
the impacts' ½·m*·v_n² at each contact's onset with their number.

Where: a bowl face books the contacts on it (:mod:`.walls`, per element, once a contact).
A part books each contact of its member spheres at the contact point, onto the nearest face
of the part's mesh (:func:`book_part`): the point is taken to the part's body frame, where a
lookup grid lists per cell the faces that can be nearest to any point of the cell
(``vibrobowl.geometry.parts.face_lookup``), and the nearest of those is found exactly. A
part's map so converges with its mesh, not with its sphere count. Each onset on a part also
counts in its impact-energy spectrum (``SPECTRUM_*``, log bins).

Fields used: model ``m`` (the lookup: ``surf_*``, ``clump_template``, ``clump_face_base``),
state ``s`` (the clumps' poses, ``part_face``, ``part_spectrum``).
"""

import taichi as ti

from . import clump  # (the module: clump imports the ledger, which imports the walls)
from .triangle import closest_point

MAP_NORMAL, MAP_TANGENTIAL, MAP_ROLLING = 0, 1, 2  # dissipated works (contact.WORK_*)
MAP_SHEAR, MAP_ARCHARD = 3, 4  # contact.WEAR_* of the law
MAP_IMPACT_ENERGY, MAP_IMPACT_COUNT = 5, 6
N_MAP = 7
# the wear vector touch() returns: [slip work, Archard, impact energy, impact count]
WEAR_IMPACT_ENERGY, WEAR_IMPACT_COUNT = 2, 3

# The impact-energy spectrum: SPECTRUM_PER_DECADE log bins a decade from SPECTRUM_LOW J;
# the first bin also holds the smaller impacts, the last the larger. 1e-12 J is a 1 mm
# ceramic grain at 0.2 mm/s; 1 J a 3 mm grain at 240 m/s: every impact of a finisher falls
# inside.
SPECTRUM_LOW = 1e-12
SPECTRUM_PER_DECADE = 4
SPECTRUM_BINS = 48


@ti.func
def entry(works, wear):
    """The seven map slots of one contact's step (f64) from its works (3) and wear (4)."""
    return ti.Vector([works[0], works[1], works[2], wear[0], wear[1], wear[2], wear[3]], ti.f64)


@ti.func
def spectrum_bin(energy):
    """The spectrum bin of an impact of ``energy`` J."""
    k = 0
    if energy > SPECTRUM_LOW:
        k = ti.cast(
            ti.floor(ti.log(energy / SPECTRUM_LOW) / ti.log(10.0) * SPECTRUM_PER_DECADE), ti.i32
        )
    return ti.min(ti.max(k, 0), SPECTRUM_BINS - 1)


@ti.func
def nearest_face(m: ti.template(), t, b):
    """The face of template t's mesh nearest to body-frame point ``b`` (its index in the
    template's faces): exact among the candidates the lookup lists for b's cell."""
    lo, h, dims = m.surf_lo[t], m.surf_h[t], m.surf_dims[t]
    c = ti.Vector([0, 0, 0])
    for a in ti.static(range(3)):
        c[a] = ti.min(ti.max(ti.cast(ti.floor((b[a] - lo[a]) / h), ti.i32), 0), dims[a] - 1)
    g = m.surf_cell_base[t] + (c[2] * dims[1] + c[1]) * dims[0] + c[0]
    best = m.surf_ids[m.surf_start[g]]
    if m.surf_start[g + 1] - m.surf_start[g] > 1:
        best_d = ti.cast(1e30, ti.f64)
        for e in range(m.surf_start[g], m.surf_start[g + 1]):
            f = m.surf_ids[e]
            q, _ = closest_point(b, m.surf_vertex[f, 0], m.surf_vertex[f, 1], m.surf_vertex[f, 2])
            d = (b - q).norm_sqr()
            if d < best_d:
                best, best_d = f, d
    return best - m.surf_face_base[t]


@ti.func
def book_part(m: ti.template(), s: ti.template(), c, p, works, wear):
    """Book one contact's step (its ``works`` and ``wear``, :func:`entry`) on clump c at
    the lab point ``p`` (m, f64): onto the nearest face of its part's mesh, and an onset
    into its impact spectrum. A clump without a mesh (``clump_template`` −1) books
    nothing."""
    t = m.clump_template[c]
    if t >= 0:
        b = clump.rotation(s.clump_q[c]).transpose() @ (p - s.clump_x[c])
        face = nearest_face(m, t, b)
        ti.atomic_add(s.part_face[m.clump_face_base[c] + face], entry(works, wear))
        if wear[WEAR_IMPACT_COUNT] > 0.0:
            ti.atomic_add(s.part_spectrum[c, spectrum_bin(wear[WEAR_IMPACT_ENERGY])], 1)
