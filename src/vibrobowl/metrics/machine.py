"""The machine's motion under load, from the rows the run kept of it
(:class:`vibrobowl.observers.MachineObserver`): first-harmonic amplitudes, shaft speed,
drive power. SI units unless a name says otherwise.
"""

from __future__ import annotations

import numpy as np

COORDS = ("x", "y", "z", "phi", "theta", "psi")

# columns of a row: t, q (6), q̇ (6), α, α̇, the charge's force (3) and moment (3) on the bowl
T, Q, QD, ALPHA, SPEED, WALL = 0, slice(1, 7), slice(7, 13), 13, 14, slice(15, 21)
ROW = 21


def first_harmonic(alpha: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Amplitude of the component of q (k, n) at the shaft's frequency: the least-squares
    fit q ≈ a·cos α + b·sin α + c (α, the shaft angle, rad, (k,)), √(a² + b²) per column.
    Phase-locked to the shaft, so a run-up's slowly changing speed is followed; NaN when
    fewer than 4 samples."""
    q = np.asarray(q, dtype=float)
    if len(alpha) < 4:
        return np.full(q.shape[1], np.nan)
    basis = np.column_stack([np.cos(alpha), np.sin(alpha), np.ones_like(alpha)])
    coef, *_ = np.linalg.lstsq(basis, q, rcond=None)
    return np.hypot(coef[0], coef[1])


def drive_power(machine_model, speed: np.ndarray) -> np.ndarray:
    """The mechanical power the motor delivers, M_d(α̇)·α̇ (eq. 5), W."""
    speed = np.asarray(speed, dtype=float)
    return machine_model.motor_torque(speed) * speed


def window_metrics(rows: np.ndarray, since: float, machine_model) -> dict:
    """Over the rows with t ≥ ``since`` (s): ``bowl_amplitude_mm`` {x, y, z},
    ``tilt_amplitude_rad`` {phi, theta, psi}, ``shaft_speed_rad_s`` (mean), ``drive_power_W``
    (mean M_d·α̇); each None when the window holds fewer than 4 rows."""
    rows = np.asarray(rows, dtype=float).reshape(-1, ROW)
    win = rows[rows[:, T] >= since - 1e-12]
    if len(win) < 4:
        return {
            "bowl_amplitude_mm": None,
            "tilt_amplitude_rad": None,
            "shaft_speed_rad_s": None,
            "drive_power_W": None,
        }
    amp = first_harmonic(win[:, ALPHA], win[:, Q])
    return {
        "bowl_amplitude_mm": {c: float(1e3 * a) for c, a in zip(COORDS[:3], amp[:3])},
        "tilt_amplitude_rad": {c: float(a) for c, a in zip(COORDS[3:], amp[3:])},
        "shaft_speed_rad_s": float(np.mean(win[:, SPEED])),
        "drive_power_W": float(np.mean(drive_power(machine_model, win[:, SPEED]))),
    }
