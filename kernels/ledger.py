"""The energy ledger: named slots of the energy totals and of each particle's exchange with
the outside, and the kernel that sums them.

Per particle (state): ``s.dissipated`` — work dissipated in its contacts, by mechanism
(``contact.WORK_*``: normal, tangential, rolling); ``s.exchange`` — ``EXCHANGE_WALL_WORK``,
the work the moving wall did on it, and ``EXCHANGE_ESCAPED``, the kinetic energy it carried
off when it escaped over the rim. Totals (:func:`energies`, one f64 slot each, J): the
``ENERGY_*`` slots below, named in ``ENERGY_NAMES`` for the host. Energy is conserved as
kinetic + potential + elastic + dissipated + escaped − wall work.

Fields used: model ``m`` (masses, inertias, gravity, radii, materials, the law's tables),
state ``s`` (positions, velocities, neighbour lists and wall slots with their histories,
the ledgers), workspace ``ws`` (the lists' first upper entries, the frame table).
"""

import taichi as ti

from .assembly import law_of
from .contact import stored_energy
from .integrate import is_free
from .pairs import history
from .walls import wall_history, wall_overlap

EXCHANGE_WALL_WORK = 0
EXCHANGE_ESCAPED = 1

ENERGY_KINETIC = 0
ENERGY_POTENTIAL = 1  # gravitational, 0 at z = 0 (lab)
ENERGY_ELASTIC = 2  # stored in the contacts' springs
ENERGY_NORMAL = 3  # dissipated: normal damping
ENERGY_TANGENTIAL = 4  # dissipated: tangential damping and sliding
ENERGY_ROLLING = 5  # dissipated: rolling resistance
ENERGY_WALL_WORK = 6  # done on the particles by the moving wall
ENERGY_ESCAPED = 7  # kinetic energy carried off by escaped particles
ENERGY_NAMES = (
    "kinetic",
    "potential",
    "elastic",
    "normal",
    "tangential",
    "rolling",
    "wall_work",
    "escaped",
)
N_ENERGY = len(ENERGY_NAMES)


@ti.func
def nonzero(v):
    """Whether a 3-vector has a component other than zero."""
    return v[0] != 0.0 or v[1] != 0.0 or v[2] != 0.0


@ti.func
def kinetic(m: ti.template(), s: ti.template(), i):
    """Kinetic energy of free particle i, J."""
    return 0.5 * m.mass[i] * s.v[i].norm_sqr() + 0.5 * s.w[i].norm_sqr() / m.inv_inertia[i]


@ti.kernel
def energies(m: ti.template(), s: ti.template(), ws: ti.template(), out: ti.template(), k: ti.i32):
    """The totals into ``out`` (``N_ENERGY`` f64 slots, ``ENERGY_*``), J; the mesh in frame k.
    The clumps' own kinetic and potential energy is added by ``clump.energies``."""
    for c in range(N_ENERGY):
        out[c] = 0.0
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):
        if is_free(m, i):  # (a clump's energy is its own: kernels/clump.py)
            out[ENERGY_KINETIC] += ti.cast(kinetic(m, s, i), ti.f64)
            out[ENERGY_POTENTIAL] += -ti.cast(m.mass[i], ti.f64) * s.x[i].dot(
                ti.cast(m.gravity[None], ti.f64)
            )
        stored = 0.0
        start = s.nbr_start[i]
        for e in range(start + ws.first_upper[i], start + s.nbr_count[i]):  # pairs once
            j = s.nbr[e]
            dist = ti.cast((s.x[i] - s.x[j]).norm(), float)
            delta = m.radius[i] + m.radius[j] - dist
            if delta > 0.0:
                r_eff = m.radius[i] * m.radius[j] / (m.radius[i] + m.radius[j])
                stored += stored_energy(
                    delta, r_eff, law_of(m, m.material[i], m.material[j]), history(s, e)
                )
        for q in range(m.wall_slots):
            p = s.wall_id[i, q]
            if p >= 0:
                delta, mb = wall_overlap(m, s, ws, i, p, k)
                if delta > 0.0:
                    stored += stored_energy(
                        delta, m.radius[i], law_of(m, m.material[i], mb), wall_history(s, i, q)
                    )
        out[ENERGY_ELASTIC] += ti.cast(stored, ti.f64)
        for c in ti.static(range(3)):
            out[ENERGY_NORMAL + c] += s.dissipated[i][c]
        out[ENERGY_WALL_WORK] += s.exchange[i][EXCHANGE_WALL_WORK]
        out[ENERGY_ESCAPED] += s.exchange[i][EXCHANGE_ESCAPED]
