"""The machine on the DEM's side: its parameters as Taichi fields, and what the host sets and
reads of its state (``vibrobowl.kernels.machine`` advances it).

:class:`Machine` is what an :class:`~vibrobowl.dem.engine.Engine` is given: coupled (the
seed paper's equations advanced with the DEM, the charge's contacts acting on the bowl) or
not (the bowl follows a prescribed :class:`~vibrobowl.dynamics.motion.BowlMotion`; the
charge's force on the bowl is still summed, for the record). SI units.
"""

from __future__ import annotations

import numpy as np
import taichi as ti

from ..dynamics.model import MachineModel
from ..kernels import runtime
from ..kernels.machine import LEDGER_NAMES, MODE_DRIVE, MODE_FREE, Params
from . import pool

__all__ = ["Machine", "MODE_DRIVE", "MODE_FREE", "LEDGER_NAMES", "sagged_pose"]


def sagged_pose(motion, charge_mass: float, k_z: float, gravity: float) -> np.ndarray:
    """Where the coupled run starts: ``motion``'s pose at t = 0 (a BowlMotion; None: at
    rest), lowered by the static deflection M_c·g/k_z of a suspension carrying the charge
    (``charge_mass`` kg, ``k_z`` N/m, ``gravity`` m/s²); q (6), m and rad."""
    q = np.zeros(6) if motion is None else np.array(motion.coordinates(0.0)[0], dtype=float)
    q[2] -= charge_mass * gravity / k_z
    return q


# the prescribed machine of the running Taichi program (Machine.prescribed)
_prescribed: list = []
runtime.on_restart(_prescribed.clear)


@ti.data_oriented
class Machine:
    """The machine's numbers for the kernels; ``coupled``: advanced with the DEM."""

    def __new__(cls, model: MachineModel | None = None, coupled: bool = True):
        # (one key for both modes: whether the bowl is advanced is a field the kernels read,
        # so a one-way run and a coupled one share their kernels)
        return pool.take(cls, ())

    def __init__(self, model: MachineModel | None = None, coupled: bool = True):
        if coupled and model is None:
            raise ValueError("a coupled machine needs its MachineModel")
        self.coupled = bool(coupled)
        F = pool.Fields(self)  # (a reused one, vibrobowl.dem.pool: its own fields, zeroed)
        self.p = F.struct(Params, ())
        self.dt = F.scalar(ti.f64, ())  # s, the engine's time step (the engine sets it)
        self.advanced = F.scalar(ti.i32, ())  # 1: coupled (the kernels' test of the mode)
        F.done()
        pool.load([(self.advanced, np.asarray(int(self.coupled)))])
        self.model = None
        if model is not None:
            self.load(model)

    def load(self, model: MachineModel) -> None:
        """Take the numbers of ``model`` (the kernels read them at every step: an engine
        goes on with the new ones, no new compile)."""
        self.model = model
        numbers = {
            "mass": model.mass,
            "stiffness": model.stiffness,
            "damping": model.damping,
            "static_moment": model.static_moment,
            "arm": model.moment_arm,
            "gamma": model.gamma,
            "synchronous_speed": model.synchronous_speed,
            "max_torque": model.max_torque,
            "breakdown_slip": model.breakdown_slip,
            "bearing_diameter": model.bearing_diameter,
            "bearing_friction": model.bearing_friction,
            "shaft_damping": model.shaft_damping,
            "shaft_inertia": model.shaft_inertia,
            "tilt_reaction": model.tilt_reaction,
        }
        # (through the fields' memory: a host write of the struct compiles a kernel a member)
        pool.load((self.p.get_member_field(k), np.asarray(v)) for k, v in numbers.items())

    @classmethod
    def prescribed(cls) -> "Machine":
        """Not coupled: the wall follows the engine's motion. Inside a pool scope a pooled
        machine, which a coupled run's machine of another scope may be (the mode is a field
        the kernels read, ``advanced``, so the kernels compiled for it serve both modes);
        outside one, one machine for every engine of the running Taichi program, so that the
        kernels compiled for it (they take the machine as a template argument) serve every
        engine. No kernel reads a prescribed machine's parameters."""
        if pool.scoped():
            return cls(None, coupled=False)
        if not _prescribed:
            _prescribed.append(pool.lasting(cls, None, coupled=False))
        return _prescribed[0]

    # ---- the state's machine part ------------------------------------------------------
    @staticmethod
    def set_state(state, q=None, qd=None, shaft=None, mode: int | None = None) -> None:
        """Set the bowl's coordinates q (6: m, rad), their rates qd (6), the shaft's
        (angle rad, speed rad/s) and the mode bits (``MODE_FREE``, ``MODE_DRIVE``) of
        ``state``; what is None stays."""
        given = [
            (state.bowl_q, None if q is None else np.asarray(q, dtype=float).reshape(6)),
            (state.bowl_qd, None if qd is None else np.asarray(qd, dtype=float).reshape(6)),
            (state.shaft, None if shaft is None else np.asarray(shaft, dtype=float).reshape(2)),
            (state.bowl_mode, None if mode is None else np.asarray(int(mode))),
        ]
        pool.load((field, values) for field, values in given if values is not None)

    @staticmethod
    def read(state) -> dict[str, np.ndarray]:
        """The state's machine part: ``q``, ``qd`` (6), ``shaft`` (α, α̇), ``wall`` (the
        charge's force N and moment N·m on the bowl, lab, 6), ``mode``, ``ledger`` (J and
        N·s, by ``LEDGER_NAMES``)."""
        names = ("q", "qd", "shaft", "wall", "mode", "ledger")
        fields = (state.bowl_q, state.bowl_qd, state.shaft, state.bowl_wall, state.bowl_mode)
        out = dict(zip(names, pool.read(fields + (state.bowl_ledger,))))  # (one kernel)
        out["mode"] = int(out["mode"])
        return out

    def energy(self, state) -> dict[str, float]:
        """The bowl's energies, J: kinetic ½·Σ m_j·q̇_j² and spring ½·Σ k_j·q_j² of the
        model's linear equations, and the ledger's works (``LEDGER_NAMES``)."""
        m = self.read(state)
        out = {
            "bowl_kinetic": float(0.5 * np.sum(self.model.mass * m["qd"] ** 2)),
            "bowl_spring": float(0.5 * np.sum(self.model.stiffness * m["q"] ** 2)),
        }
        out.update({name: float(v) for name, v in zip(LEDGER_NAMES, m["ledger"])})
        return out
