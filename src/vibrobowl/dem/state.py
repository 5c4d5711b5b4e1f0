"""The DEM state: everything that changes during a run (Taichi fields).

Positions are f64 whatever the run's precision: at 0.1 m from the origin f32 resolves
7.5e-9 m, so a grain creeping at 1 mm/s with dt = 2e-5 s (2e-8 m a step) would move in
steps of whole ulps. Velocities, forces and histories use the run's precision.

A checkpoint is this state plus the step counter (:meth:`State.to_numpy`).
"""

from __future__ import annotations

import numpy as np
import taichi as ti

from .model import Model

_FIELDS = ("x", "v", "w", "f", "tau", "nbr_start", "nbr_count", "nbr", "hist_xi", "hist_mr",
           "hist_st",
           "wall_id", "wall_xi", "wall_mr", "wall_st", "wall_work", "dissipated", "wall_energy",
           "status", "exchange")


@ti.data_oriented
class State:
    def __init__(self, model: Model):
        n, q, fp = model.n, model.wall_slots, model.fp
        self.x = ti.Vector.field(3, ti.f64, n)  # m, lab frame
        self.v = ti.Vector.field(3, fp, n)  # m/s
        self.w = ti.Vector.field(3, fp, n)  # rad/s
        self.f = ti.Vector.field(3, fp, n)  # N, contact force of the last step
        self.tau = ti.Vector.field(3, fp, n)  # N·m, contact torque of the last step
        c = model.capacity  # list entries, all rows back to back (kernels/broadphase.py)
        self.nbr_start = ti.field(ti.i32, n)  # row i: entries nbr_start[i] … + nbr_count[i]
        self.nbr_count = ti.field(ti.i32, n)
        self.nbr = ti.field(ti.i32, c)  # partner ids, sorted within a row
        self.hist_xi = ti.Vector.field(3, fp, c)  # m, tangential spring
        self.hist_mr = ti.Vector.field(3, fp, c)  # N·m, rolling spring torque
        self.hist_st = ti.field(fp, c)  # N/m, tangential stiffness of the last step
        self.wall_id = ti.field(ti.i32, (n, q))  # wall element in contact, −1 = free slot
        self.wall_xi = ti.Vector.field(3, fp, (n, q))
        self.wall_mr = ti.Vector.field(3, fp, (n, q))
        self.wall_st = ti.field(fp, (n, q))
        self.wall_work = ti.Vector.field(3, ti.f64, (n, q))  # J, not yet in wall_energy
        self.dissipated = ti.Vector.field(3, ti.f64, n)  # J: normal, tangential, rolling
        self.wall_energy = ti.Vector.field(3, ti.f64, (max(model.n_planes + model.n_faces, 1),))
        # where the grain is with respect to the wall mesh (kernels/broadphase.py STATUS_*)
        self.status = ti.field(ti.i32, n)
        # J: [0] work done on the grain by the moving wall, [1] kinetic energy it carried off
        # when it escaped over the rim
        self.exchange = ti.Vector.field(2, ti.f64, n)
        self.wall_id.fill(-1)

    def set(self, x, v=None, w=None) -> None:
        """Positions (m) and optionally velocities (m/s) and angular velocities (rad/s)."""
        self.x.from_numpy(np.asarray(x, dtype=np.float64))
        dt = self.v.dtype
        cast = np.float64 if dt == ti.f64 else np.float32
        if v is not None:
            self.v.from_numpy(np.asarray(v, dtype=cast))
        if w is not None:
            self.w.from_numpy(np.asarray(w, dtype=cast))

    def to_numpy(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name).to_numpy() for name in _FIELDS}

    def from_numpy(self, data: dict[str, np.ndarray]) -> None:
        for name in _FIELDS:
            getattr(self, name).from_numpy(data[name])
