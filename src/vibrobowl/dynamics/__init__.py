"""The bowl's rigid-body dynamics: the seed paper's 6-DOF + drive model, eqs. (1)–(23).

:func:`solve` gives the :class:`BowlMotion` the DEM consumes, per ``motion.mode``.
"""

from __future__ import annotations

from ..config import Scenario
from .model import MachineModel
from .motion import BowlMotion, HarmonicMotion, HeldMotion, StartupMotion
from .startup import StartupHistory, solve_startup
from .steady import steady_state
from .trajectory import mean_radius_point, point_amplitude

__all__ = [
    "BowlMotion",
    "HarmonicMotion",
    "HeldMotion",
    "StartupMotion",
    "StartupHistory",
    "MachineModel",
    "solve",
    "solve_startup",
    "steady_state",
    "mean_radius_point",
    "point_amplitude",
]


def solve(
    scenario: Scenario, gamma_deg: float | None = None, t_end: float | None = None
) -> BowlMotion:
    """The bowl motion of ``scenario`` (``motion.mode``: steady or startup); for
    ``coupled``, the unloaded motion the coupled run starts from and is compared with (the
    steady state for ``motion.start: steady``, the run-up from rest for ``rest``).

    ``gamma_deg`` overrides the separation angle; ``t_end`` (s) is how far a start-up is
    solved (default ``motion.startup_time``).
    """
    model = MachineModel.from_config(scenario.machine, gamma_deg)
    motion = scenario.motion
    if motion.mode == "steady" or (motion.mode == "coupled" and motion.start == "steady"):
        return steady_state(model)
    horizon = scenario.motion.startup_time if t_end is None else t_end
    return solve_startup(model, horizon, rtol=scenario.motion.rtol).motion
