"""Host orchestration of the DEM: time step, neighbour-list rebuilds, steps, energy ledger,
and the bowl motion that moves the wall mesh.

Physics lives in ``vibrobowl.kernels``; here only the order of launches and the checks
between them.
"""

from __future__ import annotations

import numpy as np
import taichi as ti

from ..dynamics.motion import BowlMotion, HeldMotion
from ..dynamics.rotation import rotation_matrix
from ..errors import ModelError
from ..kernels import awake, clump, integrate, ledger, status, step, views, walls
from ..kernels.machine import MACHINE_BEGIN, MACHINE_END, MACHINE_FRAME, Params
from ..kernels.status import STATUS_ESCAPED
from ..metrics.machine import ROW
from . import order, pool
from .machine import Machine
from .model import Model
from .state import State

# Steps whose bowl poses are computed and uploaded at once (one numpy evaluation and one
# copy per block instead of a field write per step).
FRAMES = 256
# A row of the machine's trace: q (6), q̇ (6), α, α̇, the charge's force and moment (6);
# with its time in front, a row of the machine's history (metrics.machine's columns).
TRACE = ROW - 1


@ti.data_oriented
class Workspace:
    """Scratch fields of the broad phase and the step; rebuilt from the state at will."""

    def __new__(cls, model: Model):
        return pool.take(cls, (model,))

    def __init__(self, model: Model):
        F = pool.Fields(self)  # (a reused one, vibrobowl.dem.pool: its own fields, zeroed)
        n, c, fp = model.rows, model.capacity, model.fp
        self.cell_count = F.scalar(ti.i32, model.cell_rows)  # (model.cells in use)
        self.cell_start = F.scalar(ti.i32, model.cell_rows)
        self.cell_cursor = F.scalar(ti.i32, model.cell_rows)
        self.particle_cell = F.scalar(ti.i32, n)
        self.sorted_ids = F.scalar(ti.i32, n)
        self.sorted_x = F.vector(3, ti.f64, n)  # positions in cell order
        self.sorted_r = F.scalar(fp, n)  # radii in cell order
        self.cand = F.scalar(ti.i32, n * model.slots)  # the count pass's rows, fixed width
        self.new_start = F.scalar(ti.i32, n)
        self.new_count = F.scalar(ti.i32, n)
        self.nbr_new = F.scalar(ti.i32, c)
        self.xi_new = F.vector(3, fp, c)
        self.mr_new = F.vector(3, fp, c)
        self.st_new = F.scalar(fp, c)
        self.first_upper = F.scalar(ti.i32, n)  # first entry of i's row with partner > i
        # a pair is computed in its lower id's row (an upper entry there) and keeps its
        # results there; the higher id's row has an entry for it too (a lower entry): each
        # entry's mirror is the other
        self.mirror = F.scalar(ti.i32, c)
        # for a lower entry: 1 while the pair touches (its force and torque parked)
        self.low_on = F.scalar(ti.i8, c)
        self.low_count = F.scalar(ti.i32, n)  # a particle's lower entries that touch
        # at an upper entry while its pair touches: the force on the lower id of the pair,
        # the torque on the higher
        self.pair_f = F.vector(3, fp, c)
        self.pair_tb = F.vector(3, fp, c)
        self.part_f = F.vector(3, fp, n)  # a particle's share of its upper pairs (pass 1)
        self.part_t = F.vector(3, fp, n)
        self.up_on = F.scalar(ti.i8, n)  # 1 while an upper pair touches (part_f, part_t set)
        # the engine's machine (vibrobowl.dem.machine.Machine.put): 1 if coupled (the bowl
        # advanced with the step, read at run time: both modes share the kernels), the time
        # step in f64, and the machine's numbers (read only when coupled)
        self.coupled = F.scalar(ti.i32, ())
        self.machine_dt = F.scalar(ti.f64, ())
        self.machine_p = F.struct(Params, ())
        self.x_ref = F.vector(3, ti.f64, n)
        # each particle's last full scan of its wall cell's faces: the cell (−1: none yet),
        # its body-frame position then, the faces it found near (kernels.walls.WALL_LIST at
        # most, in the cell's order) and how much farther than its radius the others were
        self.wall_cell = F.scalar(ti.i32, n)
        self.wall_ref = F.vector(3, ti.f64, n)
        self.wall_gap = F.scalar(ti.f64, n)
        self.wall_listed = F.scalar(ti.i8, n)
        self.wall_faces = F.scalar(ti.i32, (n, walls.WALL_LIST))
        self.wall_open = F.scalar(ti.i32, n)  # bit q: wall slot q holds a contact
        self.v_half = F.vector(3, fp, n)
        self.w_half = F.vector(3, fp, n)
        self.flags = F.scalar(ti.i32, ())
        self.worst_count = F.scalar(ti.i32, ())
        self.culprit = F.scalar(ti.i32, ())  # lowest id of a grain that went through the wall
        self.overlap = F.scalar(fp, ())  # the largest overlap beyond the limit, in radii
        self.overlap_culprit = F.scalar(ti.i32, ())  # lowest id with such a contact
        self.energy = F.scalar(ti.f64, ledger.N_ENERGY)  # the totals, ledger.ENERGY_*
        # clumps: mid-step velocity and angular momentum
        clumps = max(model.clump_rows, 1)
        self.clump_v_half = F.vector(3, fp, clumps)
        self.clump_l_half = F.vector(3, ti.f64, clumps)
        # the bowl's pose per step of a block: centre of mass (m), rotation body → lab,
        # velocity (m/s), angular velocity (rad/s), lab frame
        self.frame_c = F.vector(3, ti.f64, FRAMES)
        self.frame_R = F.matrix(3, 3, ti.f64, FRAMES)
        self.frame_v = F.vector(3, fp, FRAMES)  # at mid-step (the force's)
        self.frame_w = F.vector(3, fp, FRAMES)
        self.frame_v_end = F.vector(3, fp, FRAMES)  # at the end (the work's)
        self.frame_w_end = F.vector(3, fp, FRAMES)
        # per step of a block the machine's q, q̇, α, α̇ and the charge's force (N) and
        # moment (N·m, about the bowl's centre of mass, lab) on the bowl
        self.trace = F.vector(TRACE, ti.f64, FRAMES)
        F.done()
        # (none yet: past every slot)
        pool.load([(self.culprit, np.asarray(n)), (self.overlap_culprit, np.asarray(n))])
        # the step's kernels bound to it (:meth:`kernels`), which a reused one keeps
        self._bound: dict = self.__dict__.get("_bound", {})

    def kernels(self, model: Model, state: State) -> step.Kernels:
        """The engine's kernels over this workspace (:func:`vibrobowl.kernels.step.bind`),
        bound once per state: a reused workspace has them compiled already."""
        key = id(state)
        if key not in self._bound:  # (the entry keeps the state alive: ids unique)
            self._bound[key] = (state, step.bind(model, state, self))
        return self._bound[key][1]


class Engine:
    """Steps a :class:`Model` and :class:`State` with time step ``dt`` (s).

    ``motion`` (a :class:`~vibrobowl.dynamics.motion.BowlMotion`; default: held at rest)
    moves the model's wall mesh — unless ``machine`` is a coupled
    :class:`~vibrobowl.dem.machine.Machine`: then the bowl moves as the machine's equations,
    advanced with the DEM, and its state (``State.bowl_q`` …) take it, the charge's contacts
    acting on it. The clock is the state's (``State.steps``, ``State.time_origin``): a state
    that has taken steps (a checkpoint) goes on from where it is — its forces, statuses and
    histories are used as they are, so the run goes on bit for bit. ``t0`` (s), if given,
    sets the motion's time of the present state. ``sort_every`` (steps; 0: never) sorts the
    free grains in space at every step count that is a multiple of it
    (:mod:`vibrobowl.dem.order`); what the engine hands out is in stable grain-id order
    either way.
    """

    def __init__(
        self,
        model: Model,
        state: State,
        dt: float,
        motion: BowlMotion | None = None,
        t0: float | None = None,
        machine: Machine | None = None,
        sort_every: int = 0,
    ):
        self.model, self.state, self.dt = model, state, float(dt)
        if sort_every < 0:
            raise ValueError(f"sort_every must be 0 (never) or a number of steps, not {sort_every}")
        self.sort_every = int(sort_every)
        self.sorts = 0
        order.align(model, state)  # (a state from a checkpoint: the model takes its order)
        self._ids = views.read(state.grain_id, model.n_grains)
        self.machine = Machine.prescribed() if machine is None else machine
        self.coupled = self.machine.coupled
        self.work = Workspace(model)
        self.machine.put(self.work, self.dt)
        self._k = self.work.kernels(model, state)
        self.rebuilds = 0
        self._half_skin2 = (0.5 * float(views.read(model.skin))) ** 2
        self._frame = 0  # the frame-table slot of the state's time
        self._frame_arrays: list[np.ndarray] | None = None  # (_load_frames)
        self._record: int | None = None  # keep the machine's state every so many steps
        self._history: list[np.ndarray] = []
        if self.coupled:
            self._k.advance(0.0, 0, MACHINE_FRAME)  # (slot 0 at the state's pose)
            self.motion = None
            if t0 is not None:
                self.set_time(t0)
        else:
            self.set_motion(HeldMotion() if motion is None else motion, t0)
        if self.steps == 0:
            status.classify(model, state, self.work, 0)
        self.rebuild()
        if self.steps == 0:
            # forces of the initial configuration, for the first half kick (dt = 0: no
            # history change, no velocity change)
            integrate.start_halves(state, self.work)
            self._k.forces(0.0, 0, 0, 0)
            if self.coupled:  # (the bowl's step end at dt = 0: its trace row)
                self._k.advance(0.0, 0, MACHINE_END)
        self._check()

    @property
    def steps(self) -> int:
        """Steps the state has taken."""
        return self.state.steps

    @property
    def time(self) -> float:
        """The motion's time of the state, s."""
        return self.state.time(self.dt)

    @property
    def time_origin(self) -> float:
        """The motion's time at step 0, s."""
        return self.state.time_origin

    def set_time(self, t: float) -> None:
        """The present state is at the motion's time ``t`` (s)."""
        self.state.time_origin = float(t) - self.steps * self.dt

    def set_motion(self, motion: BowlMotion, t: float | None = None) -> None:
        """Move the wall with ``motion`` from now on; ``t`` (s, default: the current time)
        is the motion's time of the present state."""
        if self.coupled:
            raise ValueError("a coupled engine's bowl moves by its machine, not a motion")
        self.motion = motion
        if t is not None:
            self.set_time(t)
        # a bowl held still has one pose at every time: its table is filled once, every
        # slot, and not again at each block (an engine stepped one step a run — a test
        # following an impact step by step — spent most of its time refilling the table)
        self._still = motion.still
        self._load_frames(np.full(FRAMES if self._still else 1, self.time))
        self._frame = 0

    def set_machine(self, q=None, qd=None, shaft=None, mode: int | None = None) -> None:
        """Set the coupled machine's state (:meth:`Machine.set_state`) and take its numbers
        again (a machine given new ones, :meth:`Machine.load`); a new pose makes every grain
        scan its wall faces afresh."""
        self.machine.put(self.work, self.dt)
        self.machine.set_state(self.state, q, qd, shaft, mode)
        if self.coupled:
            self._k.advance(0.0, 0, MACHINE_FRAME)
        if q is not None:
            self.rebuild()

    def bowl_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(the bowl's centre of mass (3,) m, rotation body → lab (3, 3)) now."""
        if self.coupled:
            q = views.read(self.state.bowl_q)
            return q[:3].copy(), rotation_matrix(q[3:])
        c, rot, _, _ = self.motion.frames(self.time)
        return c, rot

    def wall_force(self) -> np.ndarray:
        """The charge's force (N) and moment (N·m, about the bowl's centre of mass) on the
        bowl at the last step, lab frame, (6,)."""
        return views.read(self.state.bowl_wall)

    def record(self, every: int | None) -> None:
        """Keep the machine's state every ``every`` steps (None: stop); :meth:`history`
        hands over what was kept."""
        self._record = None if every is None else max(int(every), 1)

    def history(self) -> np.ndarray:
        """The machine's state kept since the last call, rows of t (s), q (6), q̇ (6),
        α, α̇, the charge's force and moment on the bowl (6): (k, 21)."""
        rows = np.concatenate(self._history) if self._history else np.zeros((0, ROW))
        self._history = []
        return rows

    def _collect(self, first: int, block: int) -> None:
        """Keep the trace rows of steps first+1 … first+block that fall on the record."""
        steps = first + 1 + np.arange(block)
        keep = steps % self._record == 0
        if not keep.any():
            return
        rows = views.read(self.work.trace, block)[keep]
        t = self.state.time_origin + steps[keep] * self.dt
        if not self.coupled:
            q, qd = self.motion.coordinates(t)
            rows[:, :6], rows[:, 6:12] = q, qd
            rows[:, 12:14] = np.stack(self.motion.shaft(t), axis=-1)
        self._history.append(np.column_stack([t, rows]))

    def _load_frames(self, times: np.ndarray, lag: float = 0.0) -> None:
        """Poses and end velocities at ``times``; the forces' velocities ``lag`` s earlier
        (the half step: a contact sees the grain's mid-step velocity)."""
        n = len(times)
        c, rot, v, om = self.motion.frames(np.concatenate([times, times - lag]))
        c, rot, v_end, om_end, v, om = c[:n], rot[:n], v[:n], om[:n], v[n:], om[n:]
        w = self.work
        frames = [
            (w.frame_c, c),
            (w.frame_R, rot),
            (w.frame_v, v),
            (w.frame_w, om),
            (w.frame_v_end, v_end),
            (w.frame_w_end, om_end),
        ]
        # the table's first n slots (the step reads no other), through arrays of the
        # table's shape kept between blocks: padding new ones was a third of the load
        if self._frame_arrays is None:
            self._frame_arrays = [np.zeros((FRAMES,) + a.shape[1:]) for _, a in frames]
        for buf, (_, a) in zip(self._frame_arrays, frames, strict=True):
            buf[:n] = a
        pool.load([(f, buf) for (f, _), buf in zip(frames, self._frame_arrays, strict=True)])

    def rebuild(self) -> None:
        """New neighbour lists, and every grain scans its wall faces afresh at its next
        step (call after setting the state from outside)."""
        self._rebuild(forget=True)

    def _rebuild(self, forget: bool = False) -> None:
        """New neighbour lists from the steps' own positions: the wall scans' memory
        (``Workspace.wall_cell``) stays valid — a grain's body-frame position moved less
        than its gap to the faces still cannot touch them — so the grains near a wall do
        not all scan again after every rebuild (otherwise the rescans after a rebuild would
        be most of a step's face scans)."""
        self._k.count()
        flags = self._k.flags()
        if flags & status.FLAG_NEIGHBOUR_OVERFLOW:
            m = self.model
            raise ModelError(
                f"the neighbour lists need {self.work.worst_count[None]} entries, more than "
                f"the {m.n * m.slots} of simulation.neighbor_slots = {m.slots} a grain × {m.n} "
                f"grains: raise simulation.neighbor_slots (or lower simulation.skin)"
            )
        if flags & status.FLAG_LONG_ROW:  # (compiled and loaded only by models that need it)
            self._k.fill_long()
        self._k.fill(int(forget))
        self.rebuilds += 1

    def sort(self, perm: np.ndarray | None = None) -> None:
        """Sort the free grains in space now (:mod:`vibrobowl.dem.order`), or give slot i
        what slot ``perm[i]`` holds; the lists are rebuilt in the new slots. The engine
        does it itself every ``sort_every`` steps."""
        if perm is None:
            perm = order.spatial_order(self.model, self.state)
        if np.array_equal(perm, np.arange(len(perm))):
            return  # (in order already: nothing moves, and the lists hold)
        order.permute(self.model, self.state, self.work, perm)
        self._ids = views.read(self.state.grain_id, self.model.n_grains)
        self._rebuild()
        self.sorts += 1

    def grain_of(self, slot: int) -> int:
        """The stable id of the particle in ``slot`` (clump members keep their slots)."""
        return int(self._ids[slot]) if slot < self.model.n_grains else int(slot)

    def run(self, n_steps: int) -> None:
        """Advance ``n_steps`` steps."""
        if n_steps <= 0:
            return
        with awake.held():  # (the cores of Taichi's threads: kernels/awake.py)
            self._steps(n_steps)
        self._check()

    def _steps(self, n_steps: int) -> None:
        s, dt = self.state, self.dt
        if self.coupled:  # (the bowl begins its step: the frame the contacts see)
            self._k.advance(dt, 0, MACHINE_BEGIN)
        worst = self._k.begin(dt)
        done = 0
        while done < n_steps:
            block = min(FRAMES, n_steps - done)
            first = s.steps
            if not self.coupled and not self._still:
                # the forces of step j act at the end of the step, t = (steps + j + 1)·dt
                times = s.time_origin + (s.steps + 1 + np.arange(block)) * dt
                self._load_frames(times, lag=0.5 * dt)
            for k in range(block):
                if self.sort_every and s.steps % self.sort_every == 0:
                    self.sort()  # (at the step count only: a resumed run sorts as the
                    # uninterrupted one does)
                elif worst > self._half_skin2:
                    self._rebuild()
                # all but the last step also begin the next one: the state is whole between
                # runs
                drift = int(done + k < n_steps - 1)
                worst = self._k.forces(dt, drift, k, s.steps)
                if self.coupled:  # (the bowl ends its step, and inside a run begins the next)
                    self._k.advance(dt, k, MACHINE_END | (MACHINE_BEGIN if drift else 0))
                s.steps += 1
                self._frame = 0 if self.coupled else k
                if k % 200 == 199:
                    self._check()
            if self._record is not None:
                self._collect(first, block)
            done += block

    def _check(self) -> None:
        flags = self._k.flags()
        if flags & status.FLAG_WALL_OVERFLOW:
            raise ModelError(
                f"a particle touches more than {self.model.wall_slots} wall "
                "elements at once: raise simulation.wall_slots"
            )
        if flags & status.FLAG_NOT_FINITE:
            raise ModelError(
                f"the simulation blew up at step {self.steps} (a force or velocity "
                "is not finite): lower simulation.time_step"
            )
        if flags & status.FLAG_OVERLAP:
            i = self.work.overlap_culprit[None]
            kind = "grain" if i < self.model.n_grains else "part sphere"
            raise ModelError(
                f"{kind} {self.grain_of(i)} overlaps a neighbour or the wall by "
                f"{self.work.overlap[None]:.0%} of the smaller radius by step {self.steps} "
                f"(t = {self.time:.6g} s), more than simulation.max_overlap = "
                f"{self.model.max_overlap[None]:g}; the contact law holds for small overlaps "
                "only: lower simulation.time_step (or raise the Young's moduli)"
            )
        if flags & status.FLAG_PENETRATION:
            i = self.work.culprit[None]
            x = self.state.x[i].to_numpy()
            raise ModelError(
                f"grain {self.grain_of(i)} went through the bowl wall by step {self.steps} (t = "
                f"{self.time:.6g} s; lab position {np.array2string(x, precision=4)} m): lower "
                "simulation.time_step, or check that the wall mesh has no holes and its "
                "normals face the media"
            )

    @property
    def lost(self) -> int:
        """Free grains that escaped over the rim so far."""
        status = views.read(self.state.status, self.model.n_grains)
        return int(np.count_nonzero(status == STATUS_ESCAPED))

    @property
    def lost_clumps(self) -> int:
        """Clumps (parts) that escaped over the rim so far."""
        if not self.model.n_clumps:
            return 0
        first = self.model.clump_members_np[:, 0]
        return int(np.count_nonzero(views.read(self.state.status)[first] == STATUS_ESCAPED))

    def _grains(self, field) -> np.ndarray:
        """The free grains' values of per-particle ``field``, in stable-id order."""
        return order.stable(self._ids, views.read(field, self.model.n_grains))

    def grain_positions(self) -> np.ndarray:
        """(grains, 3) m: the free grains' positions, lab frame (stable-id order, as every
        per-grain output)."""
        return self._grains(self.state.x)

    def grain_velocities(self) -> np.ndarray:
        """(grains, 3) m/s: the free grains' velocities."""
        return self._grains(self.state.v)

    def grain_radii(self) -> np.ndarray:
        """(grains,) m: the free grains' radii."""
        return self._grains(self.model.radius)

    def escaped(self) -> np.ndarray:
        """(particles,) bool: escaped over the rim (frozen, out of every contact); the free
        grains in stable-id order, then the clump members."""
        out = views.read(self.state.status, self.model.n) == STATUS_ESCAPED
        g = self.model.n_grains
        out[:g] = order.stable(self._ids, out[:g])
        return out

    def clump_positions(self) -> np.ndarray:
        """(clumps, 3) m: the clumps' centres of mass, lab frame."""
        return views.read(self.state.clump_x, self.model.n_clumps)

    def clump_orientations(self) -> np.ndarray:
        """(clumps, 4): the clumps' orientation quaternions (w, x, y, z; body → lab)."""
        return views.read(self.state.clump_q, self.model.n_clumps)

    def translational_kinetic(self) -> float:
        """Σ ½·m·v² of the free grains and the clumps, J (what settling waits on)."""
        m = self.model
        v = views.read(self.state.v, m.n_grains)
        kinetic = 0.5 * np.sum(m.mass_np[: m.n_grains] * np.sum(v * v, axis=1))
        if m.n_clumps:
            vp = views.read(self.state.clump_v, m.n_clumps)
            kinetic += 0.5 * np.sum(m.clump_mass_np * np.sum(vp * vp, axis=1))
        return kinetic

    def part_maps(self) -> np.ndarray:
        """The parts' face maps since the start, (faces of all clumps, ``maps.N_MAP``), J (and
        counts; ``vibrobowl.kernels.maps.MAP_*``), clump by clump (``model.clump_faces_np``:
        each clump's first row and count)."""
        return views.read(self.state.part_face, self.model.n_part_faces)

    def part_spectra(self) -> np.ndarray:
        """(clumps, ``maps.SPECTRUM_BINS``) impacts counted on each clump by energy bin."""
        return views.read(self.state.part_spectrum, self.model.n_clumps)

    def wall_energy(self):
        """The map of each wall element since the start, J (and counts), shape (elements,
        ``maps.N_MAP``; ``vibrobowl.kernels.maps.MAP_*``), open contacts included."""
        walls.flush_wall_energy(self.model, self.state)
        m = self.model  # (the mesh's faces in use: its field may be longer)
        return views.read(self.state.wall_energy, m.wall_elements if m.has_mesh else None)

    def energies(self) -> dict[str, float]:
        """Energy ledger, J: kinetic, potential (gravity, 0 at z = 0), elastic (stored in
        contacts), dissipated by normal damping, tangential work, rolling; the work the
        moving wall did on the grains (``wall_work``), the kinetic energy escaped grains
        took away (``escaped``); and the ``total`` that stays constant:
        kinetic + potential + elastic + dissipated + escaped − wall_work."""
        ledger.energies(self.model, self.state, self.work, self.work.energy, self._frame)
        if self.model.n_clumps:
            clump.energies(self.model, self.state, self.work.energy)
        e = views.read(self.work.energy)
        out = {name: float(e[k]) for k, name in enumerate(ledger.ENERGY_NAMES)}
        # (summed in slot order, kinetic … rolling, as the totals were always summed)
        out["total"] = float(
            e[: ledger.ENERGY_WALL_WORK].sum()
            + e[ledger.ENERGY_ESCAPED]
            - e[ledger.ENERGY_WALL_WORK]
        )
        return out
