"""The DEM state: everything that changes during a run (Taichi fields).

Positions are f64 whatever the run's precision: at 0.1 m from the origin f32 resolves
7.5e-9 m, so a grain creeping at 1 mm/s with dt = 2e-5 s (2e-8 m a step) would move in
steps of whole ulps. Velocities, forces and histories use the run's precision.

The state also holds the step counter and the motion's time at step 0, so a checkpoint is
the state and nothing else (:meth:`State.to_numpy`).
"""

from __future__ import annotations

import numpy as np
import taichi as ti

from ..kernels import machine, maps, views
from . import pool
from .model import Model

# The fields of one value per particle, first axis the particle's slot (what the engine's
# spatial sort permutes, vibrobowl.dem.order); ``grain_id``: the stable id of each slot's grain.
PARTICLE_FIELDS = (
    "x",
    "v",
    "w",
    "f",
    "tau",
    "wall_id",
    "wall_xi",
    "wall_mr",
    "wall_st",
    "wall_work",
    "dissipated",
    "status",
    "exchange",
    "grain_id",
)
# the neighbour lists' fields (model.capacity entries, of which n × slots can be in use)
_LIST_FIELDS = ("nbr", "hist_xi", "hist_mr", "hist_st")
# the clumps' fields (model.clump_rows entries, of which model.n_clumps in use)
_CLUMP_FIELDS = (
    "part_spectrum",
    "clump_x",
    "clump_q",
    "clump_v",
    "clump_l",
    "clump_w",
    "clump_f",
    "clump_t",
)
_FIELDS = PARTICLE_FIELDS + (
    "nbr_start",
    "nbr_count",
    *_LIST_FIELDS,
    "wall_energy",
    "part_face",
    *_CLUMP_FIELDS,
    "bowl_q",
    "bowl_qd",
    "shaft",
    "bowl_wall",
    "bowl_mode",
    "bowl_ledger",
)


@ti.data_oriented
class State:
    """The dynamic fields of a run over ``model`` (see the module docstring), and where it is
    in time: ``steps`` taken, ``time_origin`` (s, the bowl motion's time at step 0)."""

    def __new__(cls, model: Model):
        return pool.take(cls, (model,))

    def __init__(self, model: Model):
        F = pool.Fields(self)  # (a reused state, vibrobowl.dem.pool: its own fields, zeroed)
        self.steps = 0
        self.time_origin = 0.0
        n, q, fp = model.rows, model.wall_slots, model.fp  # (rows: vibrobowl.dem.model)
        self.x = F.vector(3, ti.f64, n)  # m, lab frame
        self.v = F.vector(3, fp, n)  # m/s
        self.w = F.vector(3, fp, n)  # rad/s
        # contact force (N) and torque (N·m) of the last step: as of a run's end (a free
        # grain's are not written inside a run, kernels/step.py)
        self.f = F.vector(3, fp, n)
        self.tau = F.vector(3, fp, n)
        c = model.capacity  # list entries, all rows back to back (kernels/broadphase.py)
        self.nbr_start = F.scalar(ti.i32, n)  # row i: entries nbr_start[i] … + nbr_count[i]
        self.nbr_count = F.scalar(ti.i32, n)
        self.nbr = F.scalar(ti.i32, c)  # partner ids, sorted within a row
        self.hist_xi = F.vector(3, fp, c)  # m, tangential spring
        self.hist_mr = F.vector(3, fp, c)  # N·m, rolling spring torque
        self.hist_st = F.scalar(fp, c)  # N/m, tangential stiffness of the last step
        self.wall_id = F.scalar(ti.i32, (n, q))  # wall element in contact, −1 = free slot
        self.wall_xi = F.vector(3, fp, (n, q))
        self.wall_mr = F.vector(3, fp, (n, q))
        self.wall_st = F.scalar(fp, (n, q))
        # per wall slot the contact's map entry not yet in wall_energy (kernels/maps.py MAP_*)
        self.wall_work = F.vector(maps.N_MAP, ti.f64, (n, q))
        self.dissipated = F.vector(3, ti.f64, n)  # J: normal, tangential, rolling
        # per wall element (planes, then the mesh's faces) its map (kernels/maps.py MAP_*)
        elements = max(model.n_planes + (model.mesh_face_rows if model.has_mesh else 0), 1)
        self.wall_energy = F.vector(maps.N_MAP, ti.f64, elements)
        # where the grain is with respect to the wall mesh (kernels/broadphase.py STATUS_*)
        self.status = F.scalar(ti.i32, n)
        # J: [0] work done on the grain by the moving wall, [1] kinetic energy it carried off
        # when it escaped over the rim
        self.exchange = F.vector(2, ti.f64, n)
        # the stable id of the grain in each slot (its index in the fill): the engine's
        # spatial sort (vibrobowl.dem.order) moves free grains between slots
        self.grain_id = F.scalar(ti.i32, n)
        # the parts' maps: per face of each clump's mesh (model.clump_faces_np) its entry
        # (kernels/maps.py MAP_*), and per clump its impacts' energy spectrum (counts)
        self.part_face = F.vector(maps.N_MAP, ti.f64, max(model.face_rows, 1))
        self.part_spectrum = F.scalar(ti.i32, (max(model.clump_rows, 1), maps.SPECTRUM_BINS))
        # clumps (kernels/clump.py): centre of mass (m), orientation quaternion (w, x, y, z;
        # body → lab), velocity, angular momentum (lab, kg·m²/s), angular velocity, force
        # and torque of the last step
        c = max(model.clump_rows, 1)
        self.clump_x = F.vector(3, ti.f64, c)
        self.clump_q = F.vector(4, ti.f64, c)
        self.clump_v = F.vector(3, fp, c)
        self.clump_l = F.vector(3, ti.f64, c)
        self.clump_w = F.vector(3, fp, c)
        self.clump_f = F.vector(3, fp, c)
        self.clump_t = F.vector(3, fp, c)
        # the machine (kernels/machine.py): the bowl's coordinates q = [x, y, z, φ, θ, ψ]
        # (m, rad) and rates, the shaft's angle and speed (rad, rad/s), the charge's force
        # (N) and moment (N·m, about the bowl's centre of mass) on the bowl at the last
        # step, lab frame; the mode bits; the works and impulses summed
        self.bowl_q = F.vector(6, ti.f64, ())
        self.bowl_qd = F.vector(6, ti.f64, ())
        self.shaft = F.vector(2, ti.f64, ())
        self.bowl_wall = F.vector(6, ti.f64, ())
        self.bowl_mode = F.scalar(ti.i32, ())
        self.bowl_ledger = F.vector(machine.N_LEDGER, ti.f64, ())
        self._model = model
        F.done()
        free = np.full(self.wall_id.shape, -1, dtype=np.int32)  # (one kernel, not fill's too)
        pool.load([(self.wall_id, free), (self.grain_id, np.arange(n, dtype=np.int32))])

    def set(self, x, v=None, w=None) -> None:
        """Positions (m) and optionally velocities (m/s) and angular velocities (rad/s), of
        the particles' slots (in a sorted state, the order of ``grain_id``)."""
        given = [(self.x, x), (self.v, v), (self.w, w)]
        m = self._model
        pool.load([(field, m.padded(a)) for field, a in given if a is not None])

    def set_clumps(self, x, q, v=None, w=None) -> None:
        """Clump centres of mass (m), orientations (unit quaternions w, x, y, z, body →
        lab), velocities (m/s) and angular velocities (rad/s, lab); the members follow.
        Call after :meth:`set` (which places the free grains)."""
        from ..kernels import clump

        m = self._model
        k = m.n_clumps
        x = np.asarray(x, dtype=np.float64).reshape(k, 3)
        q = np.asarray(q, dtype=np.float64).reshape(k, 4)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        v = np.zeros((k, 3)) if v is None else np.asarray(v, dtype=np.float64).reshape(k, 3)
        w = np.zeros((k, 3)) if w is None else np.asarray(w, dtype=np.float64).reshape(k, 3)
        inertia = views.read(m.clump_inertia, k)
        rot = quaternion_matrix(q)
        big_l = np.einsum("kij,kj,klj,kl->ki", rot, inertia, rot, w)  # R I Rᵀ ω
        given = [(self.clump_x, x), (self.clump_q, q), (self.clump_v, v), (self.clump_l, big_l)]
        pool.load([(f, m.padded(a, max(m.clump_rows, 1))) for f, a in given])
        clump.place(m, self)

    def time(self, dt: float) -> float:
        """The motion's time of the state with time step ``dt``, s."""
        return self.time_origin + self.steps * dt

    def to_numpy(self) -> dict[str, np.ndarray]:
        """Every field and the clock, as arrays (a checkpoint): of the per-particle fields
        and the neighbour lists the particles in use's (n and n × slots), whatever the
        model's rows."""
        out = dict(zip(_FIELDS, pool.read(getattr(self, name) for name in _FIELDS)))
        for name, (used, _) in _rows_of(self._model).items():
            out[name] = out[name][:used]
        out["steps"] = np.array(self.steps, dtype=np.int64)
        out["time_origin"] = np.array(self.time_origin, dtype=np.float64)
        return out

    def from_numpy(self, data: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`to_numpy` gave (from arrays without the clock, the clock
        stays as it is)."""
        ids = np.asarray(data["grain_id"])
        g = self._model.n_grains
        if ids.shape != (self._model.n,) or not (
            np.array_equal(np.sort(ids[:g]), np.arange(g))
            and np.array_equal(ids[g:], np.arange(g, self._model.n))
        ):
            raise ValueError("grain_id is not a permutation of the free grains' slots")
        rows = _rows_of(self._model)
        pool.load([(getattr(self, k), _rows(data[k], *rows.get(k, (0, 0)))) for k in _FIELDS])
        if "steps" in data:
            self.steps = int(data["steps"])
            self.time_origin = float(data["time_origin"])


def _rows_of(m: Model) -> dict:
    """Per field whose first axis the model's spare rows lengthen: (its entries in use, its
    length)."""
    out = {name: (m.n, m.rows) for name in _FIELDS[: _FIELDS.index("nbr_count") + 1]}
    out.update((name, (m.n * m.slots, m.capacity)) for name in _LIST_FIELDS)
    if m.clump_rows:
        out.update((name, (m.n_clumps, m.clump_rows)) for name in _CLUMP_FIELDS)
    if m.face_rows:
        out["part_face"] = (m.n_part_faces, m.face_rows)
    if m.has_mesh:
        out["wall_energy"] = (m.wall_elements, m.n_planes + m.mesh_face_rows)
    return out


def _rows(a, used: int, rows: int) -> np.ndarray:
    """Array ``a`` of the ``used`` rows of a field with zero rows added to make its
    ``rows``; of any other length as it is (for pool.load to refuse what does not fit)."""
    a = np.asarray(a)
    if a.ndim == 0 or len(a) != used or used == rows:
        return a
    return np.pad(a, ((0, rows - used),) + ((0, 0),) * (a.ndim - 1))


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (…, 3, 3) of unit quaternions (…, 4) = (w, x, y, z)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_quaternion(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (…, 4) = (w, x, y, z) of rotation matrices (…, 3, 3)."""
    from scipy.spatial.transform import Rotation

    rot = np.asarray(rot, dtype=float)
    if rot.size == 0:
        return np.zeros(rot.shape[:-2] + (4,))
    xyzw = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat()
    return xyzw[:, [3, 0, 1, 2]].reshape(rot.shape[:-2] + (4,))
