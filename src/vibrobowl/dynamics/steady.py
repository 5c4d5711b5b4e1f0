"""The harmonic steady state of eqs. (2)–(9) at the steady shaft speed.

At a constant shaft speed Ω the excitation (8)–(9) is harmonic and eqs. (2)–(3) are
linear, so each coordinate answers with Q_j = F_j / (k_j − m_j·Ω² + i·c_j·Ω). Ω itself
follows from the mean torque balance of eq. (4):
M_d(Ω) = c_α·Ω + M_b(Ω) + ⟨V⟩(Ω), solved on the stable branch of the motor's slip law
(slip between 0 and the breakdown slip s_m).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from ..errors import ModelError
from .model import MachineModel
from .motion import HarmonicMotion

# Samples per revolution for ⟨V⟩: V is a trigonometric polynomial of degree 2 in α, which
# an equally spaced average with more than 2·2 samples integrates exactly.
_SAMPLES = 16


def response_at(model: MachineModel, speed: float) -> HarmonicMotion:
    """The steady response of eqs. (2)–(3) to the excitation at a constant shaft speed."""
    alpha = np.array([0.0, 0.5 * np.pi])  # cos and −sin parts of e^{iα}
    f = model.excitation(alpha, speed)  # (2, 6)
    forcing = f[0] - 1j * f[1]  # F_j with F_j(t) = Re(F·e^{iΩt})
    q = forcing / (model.stiffness - model.mass * speed**2 + 1j * model.damping * speed)
    return HarmonicMotion(np.abs(q), np.angle(q), speed)


def mean_load_torque(model: MachineModel, speed: float) -> float:
    """c_α·Ω + M_b + ⟨V⟩ over one revolution at the steady response, N·m."""
    motion = response_at(model, speed)
    alpha = np.linspace(0.0, 2.0 * np.pi, _SAMPLES, endpoint=False)
    acc = -(speed**2) * motion.coordinates(alpha / speed)[0]
    vib = model.vibratory_torque(alpha, acc).mean()
    return model.shaft_damping * speed + model.bearing_torque(speed) + vib


def steady_state(model: MachineModel) -> HarmonicMotion:
    """The steady motion of the machine, at the speed where motor and load torques balance.

    Raises :class:`ModelError` when the load exceeds the motor's breakdown torque (the motor
    would stall) — a scenario the user can fix by a stronger drive or lighter unbalances.
    """
    w = model.synchronous_speed

    def residual(speed: float) -> float:
        return model.motor_torque(speed) - mean_load_torque(model, speed)

    low = w * (1.0 - model.breakdown_slip)
    if residual(low) <= 0.0:
        raise ModelError(
            f"the drive cannot reach a steady speed: the load torque at the breakdown slip "
            f"({mean_load_torque(model, low):.3g} N·m) exceeds the motor's maximum torque "
            f"({model.max_torque:.3g} N·m); raise machine.drive.rated_power or lower the "
            f"unbalance"
        )
    speed = brentq(residual, low, w, xtol=1e-12 * w, rtol=1e-14)
    return response_at(model, speed)
