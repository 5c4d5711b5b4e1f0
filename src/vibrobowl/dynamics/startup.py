"""The run-up from rest: eqs. (2)–(9) as the paper's Cauchy problem, solved with SciPy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ModelError
from .model import MachineModel
from .motion import StartupMotion

# Largest solver step as a fraction of one revolution at the synchronous speed: keeps the
# dense output a faithful picture of the oscillation for plots and the DEM.
_STEPS_PER_REVOLUTION = 24


@dataclass(frozen=True)
class StartupHistory:
    """The solution sampled on ``time``: every array has the time axis first."""

    time: np.ndarray  # s, (n,)
    q: np.ndarray  # (n, 6), m and rad
    qd: np.ndarray  # (n, 6), m/s and rad/s
    shaft_angle: np.ndarray  # rad, (n,)
    shaft_speed: np.ndarray  # rad/s, (n,)
    motor_torque: np.ndarray  # N·m, (n,)
    motion: StartupMotion


def solve_startup(
    model: MachineModel, t_end: float, rtol: float = 1e-8, samples_per_revolution: int = 32
) -> StartupHistory:
    """Integrate from rest (all coordinates, velocities and the shaft at zero) to ``t_end``.

    Uses an explicit 8th-order Runge–Kutta (DOP853): the system is not stiff (its fastest
    time scale, the motor's slip response J / (dM_d/dα̇), is milliseconds).
    """
    # (SciPy's integrators imported here: a run of the DEM in the steady motion needs none,
    # and their import is a good part of a command's start)
    from scipy.integrate import solve_ivp

    revolution = 2.0 * np.pi / model.synchronous_speed
    atol = np.concatenate([np.full(6, 1e-10), np.full(6, 1e-8), [1e-8, 1e-8]])
    sol = solve_ivp(
        model.rhs,
        (0.0, t_end),
        np.zeros(14),
        method="DOP853",
        rtol=rtol,
        atol=atol,
        dense_output=True,
        max_step=revolution / _STEPS_PER_REVOLUTION,
    )
    if not sol.success:
        raise ModelError(f"the start-up integration failed: {sol.message}")
    n = int(np.ceil(t_end / revolution * samples_per_revolution)) + 1
    time = np.linspace(0.0, t_end, n)
    y = sol.sol(time).T
    steady_speed = float(y[-1, 13])
    return StartupHistory(
        time=time,
        q=y[:, :6],
        qd=y[:, 6:12],
        shaft_angle=y[:, 12],
        shaft_speed=y[:, 13],
        motor_torque=model.motor_torque(y[:, 13]),
        motion=StartupMotion(sol.sol, t_end, steady_speed),
    )
