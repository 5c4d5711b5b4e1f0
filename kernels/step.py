"""One DEM step: velocity Verlet with every contact's force gathered by its own particle.

``kick_drift`` begins a step (:mod:`.integrate`, :mod:`.clump`); the kernel ``forces`` that
:func:`bind` returns computes the contacts at (x, v½, ω½), ends the step, and,
inside a run, begins the next one with the kick and drift — so a step is one launch (and,
coupled, a second of the machine's own kernel, ``advance``: the bowl's part of the step,
which a one-way engine never compiles).

Its passes are the kernel's top-level loops (each runs in parallel):

1. **pairs** — each pair once, by its lower id "a" (:mod:`.pairs`), which keeps its own
   share (``part_f``, ``part_t``, written only while one of its pairs touches, which
   ``up_on`` says) and parks the force and the partner's torque in the pair's own entry
   (pairs in contact only, which a positive ``hist_st`` marks), marking the pair's entry
   in the higher id "b"'s row (``low_on``; ``Workspace.mirror`` says where) and counting
   it (``low_count``) as the contact opens and closes. The pair's dissipated work goes to
   a's ledger; a contact of a clump member is booked on its part's face map at the
   contact point (:mod:`.maps`), for each side that is a member.
2. **gather** — each particle adds what its lower partners parked for it (through the
   mirrors of its marked entries), its wall contacts (:mod:`.walls`, which also follow
   its status), and finishes its step (:mod:`.integrate`); a grain that escaped over the
   rim is frozen. The state's force and torque (``s.f``, ``s.tau``) are written for clump
   members and at a run's last step: inside a run a free grain's next half kick takes
   them as computed.
3. **clumps** — each clump sums its members and ends its step (:mod:`.clump`).
4. **the bowl** — one thread takes the charge's force and moment on the bowl, which
   pass 2 summed in fixed point (``s.bowl_wall``), and writes the step's trace row; in
   coupled mode the ``advance`` launch after the step ends the bowl's step, writes the row
   and begins its next (:mod:`.machine`).

No float atomics on forces: sums run in slot order (rows are sorted by partner id), and the
bowl's sums are integers, so results do not depend on the thread count, and momentum is
exactly conserved.

Fields used: model ``m``, state ``s``, workspace ``ws`` (the engine's ``Workspace``, which
also holds the engine's machine: ``ws.coupled``, read at run time so that both modes share
the kernels, whether the bowl's motion is advanced here — else the frame table holds a
prescribed motion —, and the machine's numbers ``ws.machine_p``, ``ws.machine_dt``;
``vibrobowl.dem.machine``).
"""

from typing import NamedTuple

import taichi as ti

from . import broadphase, clump, machine
from .integrate import finish_one, freeze, is_free, kick_drift_one, kick_drift_with, rebuild_gate
from .launch import Quick
from .ledger import EXCHANGE_ESCAPED, EXCHANGE_WALL_WORK, kinetic, nonzero
from .maps import book_part
from .pairs import contact_point, pair, separation
from .status import STATUS_ESCAPED
from .walls import walls


@ti.func
def kick_drift(m: ti.template(), s: ti.template(), ws: ti.template(), dt):
    """The first half of a step of every particle (clumps with their members; coupled, the
    bowl's is the machine kernel's, launched before); returns the largest squared
    displacement since the last build that could make the engine rebuild."""
    worst = ti.cast(0.0, ti.f64)
    gate = rebuild_gate(m)
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):
        moved = kick_drift_one(m, s, ws, i, dt)
        if moved > gate:
            ti.atomic_max(worst, moved)
    if ti.static(m.clump_rows > 0):
        ti.loop_config(serialize=m.serial_clumps)
        for c in range(m.clumps[None]):  # (members move with their clump)
            ti.atomic_max(worst, clump.kick_drift(m, s, ws, c, dt))
    return worst


class Kernels(NamedTuple):
    """An engine's kernels (:func:`bind`)."""

    forces: Quick  # (dt, drift, k, step) -> worst: :func:`_forces`
    begin: Quick  # (dt) -> worst: :func:`kick_drift`
    flags: Quick  # () -> ws.flags
    count: Quick  # () -> None: the rebuild's binning and counting (broadphase)
    fill: Quick  # (forget) -> None: and its new rows
    advance: Quick  # (dt, k, what) -> None: coupled, the bowl's part (machine.advance)
    fill_long: Quick  # () -> None: before fill, the rows longer than the slots, if any


def bind(m, s, ws) -> Kernels:
    """The step's kernels for model ``m``, state ``s`` and workspace ``ws`` (:class:`Kernels`).
    Bound once per engine: a launch with three template arguments
    costs tens of µs more in Python than one with none, a visible share of a small model's
    step; and they launch quickly (:class:`.launch.Quick`: without Taichi's per-launch
    checks; a field read from Python is such a launch too): a small bed's step and rebuild
    cost little more than Taichi's work around their launches did."""

    @ti.kernel
    def forces(dt: float, drift: ti.i32, k: ti.i32, step: ti.i32) -> ti.f64:
        return _forces(m, s, ws, dt, drift, k, step)

    @ti.kernel
    def begin(dt: float) -> ti.f64:
        return kick_drift(m, s, ws, dt)

    @ti.kernel
    def flags() -> ti.i32:
        return ws.flags[None]

    @ti.kernel
    def count():
        broadphase.count_neighbours(m, s, ws)

    @ti.kernel
    def fill(forget: ti.i32):
        broadphase.fill_neighbours(m, s, ws, forget)

    @ti.kernel
    def fill_long():
        broadphase.fill_long_rows(m, s, ws)

    @ti.kernel
    def advance(dt: float, k: ti.i32, what: ti.i32):
        machine.advance(s, ws, dt, k, what)

    kernels = (forces, begin, flags, count, fill, advance, fill_long)
    return Kernels(*(Quick(k) for k in kernels))


@ti.func
def _forces(m: ti.template(), s: ti.template(), ws: ti.template(), dt, drift, k, step):
    """Contacts (the mesh in frame ``k``; coupled, always frame 0, which the bowl's own
    step writes) and the end of step number ``step``; with ``drift`` also the half kick and
    drift that begin the next step (returning the largest squared displacement since the
    last build, as ``kick_drift`` does, or 1e30 when a grain escaped: the lists must drop
    it)."""
    worst = ti.cast(0.0, ti.f64)
    frame = k
    if ws.coupled[None] != 0:
        frame = 0
    gate = rebuild_gate(m)
    # pass 1: every pair once, by its lower id; results parked in the pair's slot
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):
        force = ti.Vector([0.0, 0.0, 0.0])
        torque = ti.Vector([0.0, 0.0, 0.0])
        works = ti.Vector([0.0, 0.0, 0.0])
        touching = 0  # 1: an upper entry touches now
        start = s.nbr_start[i]
        for e in range(start + ws.first_upper[i], start + s.nbr_count[i]):
            j = s.nbr[e]
            was = s.hist_st[e] > 0.0
            # most entries of a vibrated bed neither touch nor held a contact a step ago:
            # for them the pair would give zeros and change nothing, so the law's code and
            # the bookkeeping below are not run (the pair's own test is this one)
            if not was and not separation(m, s, i, j)[4]:
                continue
            f_a, t_a, t_b, wk, wear = pair(m, s, ws, i, j, e, dt)
            now = s.hist_st[e] > 0.0
            if now:
                touching = 1
            if ti.static(m.clump_rows > 0):
                if now or was:  # (in contact, or just ended: the springs' release)
                    for side in range(2):  # (a loop: one inlined copy of the booking)
                        c = ti.select(side == 0, m.owner[i], m.owner[j])
                        if c >= 0:
                            book_part(m, s, c, contact_point(m, s, i, j), wk, wear)
            # parked in contact only (else f_a = t_b = 0; most entries of a vibrated bed are
            # not touching, and each would cost 48 B of writes and reads), in the pair's own
            # entry: next to the history just written, where j's entry would be a line
            # fetched from memory for the write and written back
            if now:
                ws.pair_f[e] = f_a
                ws.pair_tb[e] = t_b
            if was != now:  # opened or closed: j's mark and count follow
                low = ws.mirror[e]  # the pair's entry in j's row
                if now:
                    ws.low_on[low] = ti.cast(1, ti.i8)
                    ti.atomic_add(ws.low_count[j], 1)
                else:
                    ws.low_on[low] = ti.cast(0, ti.i8)
                    ti.atomic_sub(ws.low_count[j], 1)
            force += f_a
            torque += t_a
            works += wk
        # i's own share for pass 2, written only while an upper pair touches (else it is
        # zero, and most grains of a vibrated bed touch none: 24 B of writes and reads
        # saved for each, against a byte a grain that stays in cache)
        if touching != 0:
            ws.part_f[i] = force
            ws.part_t[i] = torque
        if ws.up_on[i] != touching:
            ws.up_on[i] = ti.cast(touching, ti.i8)
        if nonzero(works):  # (most grains of a vibrated bed are in flight: no read and
            # write of the f64 ledger for them)
            s.dissipated[i] += ti.cast(works, ti.f64)
    # the charge's force and moment on the bowl (machine.booked), summed by pass 2 in six
    # scalars: Taichi keeps such a sum per thread and adds each thread's once at the end of
    # the loop, where the elements of a field or a vector take an atomic addition at every
    # grain on the wall, both threads on one cache line
    w0, w1, w2 = ti.cast(0, ti.i64), ti.cast(0, ti.i64), ti.cast(0, ti.i64)
    w3, w4, w5 = ti.cast(0, ti.i64), ti.cast(0, ti.i64), ti.cast(0, ti.i64)
    # pass 2: gather the pairs computed by lower partners, the walls; finish the step
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):
        if s.status[i] != STATUS_ESCAPED:
            force = ti.Vector([0.0, 0.0, 0.0])
            torque = ti.Vector([0.0, 0.0, 0.0])
            if ws.up_on[i] != 0:
                force = ws.part_f[i]
                torque = ws.part_t[i]
            free = is_free(m, i)
            # (most grains of a vibrated bed touch no lower partner: no loop, no row read)
            if ws.low_count[i] > 0:
                start = s.nbr_start[i]
                for e in range(start, start + ws.first_upper[i]):
                    if ws.low_on[e] != 0:  # (a pair not in contact parks nothing)
                        up = ws.mirror[e]  # the pair's entry in the lower partner's row
                        force -= ws.pair_f[up]
                        torque += ws.pair_tb[up]
            tot, gone = walls(m, s, ws, i, dt, frame, step)
            force += tot.force
            torque += tot.torque
            ww = tot.works
            if ti.static(m.has_mesh):
                if tot.touched != 0:  # (the charge's force and moment on the bowl)
                    lever = s.x[i] - ws.frame_c[frame]
                    on = machine.booked(tot.force - tot.lab_f, tot.torque - tot.lab_t, lever)
                    ti.atomic_add(w0, on[0])
                    ti.atomic_add(w1, on[1])
                    ti.atomic_add(w2, on[2])
                    ti.atomic_add(w3, on[3])
                    ti.atomic_add(w4, on[4])
                    ti.atomic_add(w5, on[5])
            if nonzero(ww) or tot.power != 0.0:  # (in flight: no ledger traffic)
                s.dissipated[i] += ti.cast(ww, ti.f64)
                s.exchange[i][EXCHANGE_WALL_WORK] += ti.cast(dt * tot.power, ti.f64)
            # the state's force and torque: a member's for its clump (pass 3), and every
            # particle's at a run's last step (the state is whole between runs); inside a
            # run a free grain's next half kick takes them from here, and no one else reads
            # them (24 B of writes a grain saved)
            if not free or drift == 0:
                s.f[i] = force
                s.tau[i] = torque
            if not free:  # a member: its clump ends the step (pass 3)
                continue
            finish_one(m, s, ws, i, force, torque, dt)
            if gone:  # over the rim and down outside: frozen, its kinetic energy booked
                s.exchange[i][EXCHANGE_ESCAPED] += ti.cast(kinetic(m, s, i), ti.f64)
                freeze(s, ws, i)
                ti.atomic_max(worst, 1e30)
            elif drift != 0:  # no other particle reads i's x or v½ in this pass
                moved = kick_drift_with(m, s, ws, i, dt, force, torque)
                if moved > gate:
                    ti.atomic_max(worst, moved)
    if ti.static(m.clump_rows > 0):  # pass 3: the clumps end their step from their members'
        ti.loop_config(serialize=m.serial_clumps)
        for c in range(m.clumps[None]):
            ti.atomic_max(worst, clump.finish(m, s, ws, c, dt, drift))
    # pass 4: the charge's force and moment on the bowl (summed in pass 2); one-way, the
    # trace row (coupled, the machine kernel launched next ends the bowl's step and writes it)
    ti.loop_config(serialize=True)
    for _ in range(1):
        s.bowl_wall[None] = machine.taken(ti.Vector([w0, w1, w2, w3, w4, w5]))
        if ws.coupled[None] == 0:
            machine.trace(s, ws, k)  # (the step's end)
    return worst
