"""The motion study behind ``vibrobowl motion``: steady state (and run-up) per separation angle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import design
from ..config import Scenario
from .model import MachineModel
from .motion import HarmonicMotion
from .startup import StartupHistory, solve_startup
from .steady import steady_state
from .trajectory import coordinate_amplitude, mean_radius_point, point_amplitude

# Table 3 of the seed paper: γ (deg) → [A_x1, A_y1, A_z1] (mm) of the point on the mean
# radius. A_y1 at 120° (1.75) breaks the x/y symmetry of every other row; see README.
PAPER_TABLE3_MM = {
    0.0: (1.5, 1.5, 0.0),
    20.0: (1.47, 1.47, 0.81),
    90.0: (1.06, 1.06, 3.41),
    120.0: (0.75, 1.75, 4.18),
    180.0: (0.04, 0.0, 4.82),
    270.0: (1.06, 1.06, 3.41),
}
PAPER_GAMMAS_DEG = tuple(PAPER_TABLE3_MM)


@dataclass(frozen=True)
class GammaResult:
    """The machine's motion at one separation angle."""

    gamma_deg: float
    steady: HarmonicMotion
    point_amplitude: np.ndarray  # (3,) m, [A_x1, A_y1, A_z1] of the point on the mean radius
    cm_amplitude: np.ndarray  # (3,) m
    tilt_amplitude: np.ndarray  # (3,) rad, [φ, θ, ψ]
    startup: StartupHistory | None


def run_study(scenario: Scenario, gammas_deg, with_startup: bool = False) -> list[GammaResult]:
    """Steady state at every γ in ``gammas_deg``; the run-up from rest too if asked."""
    point = mean_radius_point(scenario.bowl.mean_radius, scenario.bowl.center_height)
    out = []
    for gamma in gammas_deg:
        model = MachineModel.from_config(scenario.machine, gamma)
        steady = steady_state(model)
        amp = coordinate_amplitude(steady)
        startup = (
            solve_startup(model, scenario.motion.startup_time, rtol=scenario.motion.rtol)
            if with_startup
            else None
        )
        out.append(
            GammaResult(
                float(gamma), steady, point_amplitude(steady, point), amp[:3], amp[3:], startup
            )
        )
    return out


def summary(scenario: Scenario, results: list[GammaResult]) -> dict:
    """The JSON object of ``vibrobowl motion --json`` (the CLI contract's keys)."""
    return {
        "gamma_deg": [r.gamma_deg for r in results],
        "amplitude_mm": [(r.point_amplitude * 1e3).tolist() for r in results],
        "cm_amplitude_mm": [(r.cm_amplitude * 1e3).tolist() for r in results],
        "tilt_amplitude_rad": [r.tilt_amplitude.tolist() for r in results],
        "shaft_speed_rad_s": [r.steady.shaft_speed for r in results],
        "natural_frequencies_hz": design.natural_frequencies(scenario.machine),
    }


def table3_rows(results: list[GammaResult]) -> list[dict]:
    """Model amplitudes beside Table 3 of the paper (None where the paper has no row)."""
    rows = []
    for r in results:
        model = r.point_amplitude * 1e3
        paper = PAPER_TABLE3_MM.get(r.gamma_deg)
        row = {"gamma_deg": r.gamma_deg}
        for i, axis in enumerate(("x", "y", "z")):
            row[f"A_{axis}1_model_mm"] = float(model[i])
            row[f"A_{axis}1_paper_mm"] = None if paper is None else paper[i]
            row[f"A_{axis}1_diff_mm"] = None if paper is None else float(model[i] - paper[i])
        rows.append(row)
    return rows
