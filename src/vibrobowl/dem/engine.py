"""Host orchestration of the DEM: time step, neighbour-list rebuilds, steps, energy ledger.

Physics lives in ``vibrobowl.kernels``; here only the order of launches and the checks
between them.
"""

from __future__ import annotations

import taichi as ti

from ..errors import ModelError
from ..kernels import broadphase, step
from .model import Model
from .state import State


@ti.data_oriented
class Workspace:
    """Scratch fields of the broad phase and the step; rebuilt from the state at will."""

    def __init__(self, model: Model):
        n, c, fp = model.n, model.capacity, model.fp
        self.cell_count = ti.field(ti.i32, model.n_cells)
        self.cell_start = ti.field(ti.i32, model.n_cells)
        self.cell_cursor = ti.field(ti.i32, model.n_cells)
        self.particle_cell = ti.field(ti.i32, n)
        self.sorted_ids = ti.field(ti.i32, n)
        self.new_start = ti.field(ti.i32, n)
        self.new_count = ti.field(ti.i32, n)
        self.nbr_new = ti.field(ti.i32, c)
        self.xi_new = ti.Vector.field(3, fp, c)
        self.mr_new = ti.Vector.field(3, fp, c)
        self.st_new = ti.field(fp, c)
        self.reverse = ti.field(ti.i32, c)  # entry of the same pair in the partner's row
        self.first_upper = ti.field(ti.i32, n)  # first entry of i's row with partner > i
        self.pair_f = ti.Vector.field(3, fp, c)  # force on the lower id of the pair
        self.pair_tb = ti.Vector.field(3, fp, c)  # torque on the higher id
        self.part_f = ti.Vector.field(3, fp, n)
        self.part_t = ti.Vector.field(3, fp, n)
        self.x_ref = ti.Vector.field(3, ti.f64, n)
        self.v_half = ti.Vector.field(3, fp, n)
        self.w_half = ti.Vector.field(3, fp, n)
        self.flags = ti.field(ti.i32, ())
        self.worst_count = ti.field(ti.i32, ())
        self.energy = ti.field(ti.f64, 6)


class Engine:
    """Steps a :class:`Model` and :class:`State` with time step ``dt`` (s)."""

    def __init__(self, model: Model, state: State, dt: float):
        self.model, self.state, self.dt = model, state, float(dt)
        self.work = Workspace(model)
        self.steps = 0
        self.rebuilds = 0
        self._half_skin2 = (0.5 * float(model.skin[None])) ** 2
        self.rebuild()
        # forces of the initial configuration, for the first half kick (dt = 0: no history
        # change, no velocity change)
        self.work.v_half.copy_from(state.v)
        self.work.w_half.copy_from(state.w)
        step.forces(model, state, self.work, 0.0, False)
        self._check()

    def rebuild(self) -> None:
        broadphase.count_neighbours(self.model, self.state, self.work)
        if self.work.flags[None] & broadphase.FLAG_NEIGHBOUR_OVERFLOW:
            m = self.model
            raise ModelError(
                f"the neighbour lists need {self.work.worst_count[None]} entries, more than "
                f"the {m.capacity} of simulation.neighbor_slots = {m.slots} a grain × {m.n} "
                f"grains: raise simulation.neighbor_slots (or lower simulation.skin)")
        broadphase.fill_neighbours(self.model, self.state, self.work)
        self.rebuilds += 1

    def run(self, n_steps: int) -> None:
        """Advance ``n_steps`` steps."""
        m, s, w, dt = self.model, self.state, self.work, self.dt
        if n_steps <= 0:
            return
        worst = step.kick_drift(m, s, w, dt)
        for k in range(n_steps):
            if worst > self._half_skin2:
                self.rebuild()
            # all but the last step also begin the next one: the state is whole between runs
            worst = step.forces(m, s, w, dt, k < n_steps - 1)
            self.steps += 1
            if k % 200 == 199:
                self._check()
        self._check()

    def _check(self) -> None:
        flags = self.work.flags[None]
        if flags & broadphase.FLAG_WALL_OVERFLOW:
            raise ModelError(f"a particle touches more than {self.model.wall_slots} wall "
                             "elements at once: raise simulation.wall_slots")
        if flags & broadphase.FLAG_NOT_FINITE:
            raise ModelError(f"the simulation blew up at step {self.steps} (a force or velocity "
                             "is not finite): lower simulation.time_step")

    def wall_energy(self):
        """Dissipated work per wall element, J, shape (elements, 3): normal, tangential,
        rolling (open contacts included)."""
        step.flush_wall_energy(self.model, self.state)
        return self.state.wall_energy.to_numpy()

    def energies(self) -> dict[str, float]:
        """Energy ledger, J: kinetic, potential (gravity, 0 at z = 0), elastic (stored in
        contacts), dissipated by normal damping, tangential work, rolling; and the total."""
        step.energies(self.model, self.state, self.work, self.work.energy)
        e = self.work.energy.to_numpy()
        out = dict(kinetic=e[0], potential=e[1], elastic=e[2], normal=e[3], tangential=e[4],
                   rolling=e[5])
        out["total"] = float(e.sum())
        return {k: float(v) for k, v in out.items()}

