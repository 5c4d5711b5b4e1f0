"""The machine on the DEM's side: its parameters for the kernels (copied into an engine's
workspace), and what the host sets and reads of its state (``vibrobowl.kernels.machine``
advances it).

:class:`Machine` is what an :class:`~vibrobowl.dem.engine.Engine` is given: coupled (the
seed paper's equations advanced with the DEM, the charge's contacts acting on the bowl) or
not (the bowl follows a prescribed :class:`~vibrobowl.dynamics.motion.BowlMotion`; the
charge's force on the bowl is still summed, for the record). SI units.
"""

from __future__ import annotations

import numpy as np

from ..dynamics.model import MachineModel
from ..kernels.machine import LEDGER_NAMES, MODE_DRIVE, MODE_FREE
from . import pool

__all__ = ["Machine", "MODE_DRIVE", "MODE_FREE", "LEDGER_NAMES", "sagged_pose"]


def sagged_pose(motion, charge_mass: float, k_z: float, gravity: float) -> np.ndarray:
    """Where the coupled run starts: ``motion``'s pose at t = 0 (a BowlMotion; None: at
    rest), lowered by the static deflection M_c·g/k_z of a suspension carrying the charge
    (``charge_mass`` kg, ``k_z`` N/m, ``gravity`` m/s²); q (6), m and rad."""
    q = np.zeros(6) if motion is None else np.array(motion.coordinates(0.0)[0], dtype=float)
    q[2] -= charge_mass * gravity / k_z
    return q


class Machine:
    """The machine's numbers for the kernels; ``coupled``: advanced with the DEM.

    A host object: an engine copies its numbers, its time step and its mode into fields of
    its own workspace (:meth:`put`), which the step's kernels read. So the kernels take no
    machine (they are bound to the workspace and the state), and a one-way run and a coupled
    one share them: the mode is a number they read (``Workspace.coupled``)."""

    def __init__(self, model: MachineModel | None = None, coupled: bool = True):
        if coupled and model is None:
            raise ValueError("a coupled machine needs its MachineModel")
        self.coupled = bool(coupled)
        self.model = None
        self._numbers: dict[str, np.ndarray] = {}
        if model is not None:
            self.load(model)

    def load(self, model: MachineModel) -> None:
        """Take the numbers of ``model``; an engine takes them when it is made and when its
        machine's state is set (``Engine.set_machine``): an engine goes on with new ones,
        no new compile."""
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
        self._numbers = {k: np.asarray(v) for k, v in numbers.items()}

    def put(self, work, dt: float) -> None:
        """Into an engine's workspace ``work``: the mode, the engine's time step ``dt`` (s)
        and, coupled, the machine's numbers (a one-way engine's kernels read none of them)."""
        fields = [(work.coupled, np.asarray(int(self.coupled))), (work.machine_dt, np.asarray(dt))]
        if self.coupled:  # (through the fields' memory: a host write of the struct would
            # compile a kernel a member)
            fields += [(work.machine_p.get_member_field(k), v) for k, v in self._numbers.items()]
        pool.load(fields)

    @classmethod
    def prescribed(cls) -> "Machine":
        """Not coupled: the wall follows the engine's motion."""
        return cls(None, coupled=False)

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
