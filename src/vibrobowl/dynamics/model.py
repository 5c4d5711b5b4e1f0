"""The seed paper's model of the machine: eqs. (2)–(9), as numbers and functions.

Generalized coordinates q = [x, y, z, φ, θ, ψ] of the oscillating part's centre of mass
(m, rad), eq. (1); the shaft angle α (rad) and speed α̇ (rad/s). SI units.

The unbalance at angle α sits on the upper plane, the one at α + γ on the lower plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import design
from ..config import Machine


@dataclass(frozen=True)
class MachineModel:
    """Numbers of eqs. (2)–(9) in SI units; build it with :meth:`from_config`."""

    mass: np.ndarray  # (6,) m, m, m, J_φ, J_θ, J_ψ — kg, kg·m²
    stiffness: np.ndarray  # (6,) N/m, N·m/rad
    damping: np.ndarray  # (6,) N·s/m, N·m·s/rad
    static_moment: float  # m_d·r_d, kg·m, of one unbalance
    moment_arm: float  # m: h_d as eq. (9) prints it, or h_d/2 ("physical")
    gamma: float  # rad, separation angle γ
    synchronous_speed: float  # rad/s, ω
    max_torque: float  # N·m, M_max of eq. (5)
    breakdown_slip: float  # s_m
    bearing_diameter: float  # m, d
    bearing_friction: float  # f
    shaft_damping: float  # N·m·s/rad, c_α
    shaft_inertia: float  # kg·m², J
    tilt_reaction: float  # 1.0: the rocking acts back on the shaft (see vibratory_torque); 0.0

    @classmethod
    def from_config(cls, machine: Machine, gamma_deg: float | None = None) -> "MachineModel":
        """The model of ``machine``; ``gamma_deg`` overrides its separation angle."""
        ub, dr = machine.unbalance, machine.drive
        k, c, m = design.stiffness(machine), design.damping(machine), design.modal_masses(machine)
        arm = ub.spacing if ub.moment_convention == "paper" else 0.5 * ub.spacing
        gamma = ub.separation_deg if gamma_deg is None else gamma_deg
        return cls(
            mass=np.array([m[q] for q in design.COORDS]),
            stiffness=np.array([k[q] for q in design.COORDS]),
            damping=np.array([c[q] for q in design.COORDS]),
            static_moment=ub.mass * ub.eccentricity,
            moment_arm=arm,
            gamma=math.radians(gamma),
            synchronous_speed=dr.synchronous_speed,
            # eq. (5): M_max = 2.2·P/ω (the factor is the motor's breakdown-torque ratio)
            max_torque=dr.breakdown_torque_factor * dr.rated_power / dr.synchronous_speed,
            breakdown_slip=dr.breakdown_slip,
            bearing_diameter=dr.bearing_diameter,
            bearing_friction=dr.bearing_friction,
            shaft_damping=dr.damping,
            shaft_inertia=dr.shaft_inertia,
            tilt_reaction=1.0 if dr.tilt_reaction else 0.0,
        )

    # ---- the drive, eqs. (5)–(7) -------------------------------------------------------
    def motor_torque(self, speed):
        """Eq. (5): the slip law of the asynchronous motor, N·m, at shaft speed α̇ (rad/s)."""
        s = (self.synchronous_speed - speed) / self.synchronous_speed
        sm = self.breakdown_slip
        return 2.0 * self.max_torque * sm * s / (sm**2 + s**2)

    def bearing_torque(self, speed):
        """Eq. (7): M_b = f·m_d·r_d·α̇²·d/2, N·m, opposing the rotation."""
        return (
            self.bearing_friction
            * self.static_moment
            * speed
            * np.abs(speed)
            * self.bearing_diameter
            / 2.0
        )

    def vibratory_torque(self, alpha, acc):
        """Eq. (6): the torque on the shaft from the bowl's acceleration ``acc`` = q̈, N·m.

        V = m_d·r_d·Σ_i (a_y,i·cos α_i − a_x,i·sin α_i) over the unbalances at α_1 = α
        (height +arm) and α_2 = α + γ (height −arm), the arm being that of eq. (9). The
        extracted text of the paper shows ẋ, ẏ (a momentum, not a torque); the torque of
        the inertial force −m_d·a_i on an unbalance at radius r_d has the accelerations.

        With ``tilt_reaction`` the unbalance's acceleration includes the rocking of the
        bowl, a_i = (ẍ + z_i·θ̈, ÿ − z_i·φ̈): then ⟨V⟩·α̇ equals the power the excitation
        puts into the bowl, tilts included, as energy conservation demands. Without it
        a_i = (ẍ, ÿ) as eq. (6) prints, and the drive never pays for the rocking.
        """
        acc = np.asarray(acc, dtype=float)
        ax, ay = acc[..., 0], acc[..., 1]
        rx, ry = self.tilt_reaction * acc[..., 4], -self.tilt_reaction * acc[..., 3]
        a1, a2 = alpha, alpha + self.gamma
        z = self.moment_arm
        return self.static_moment * (
            (ay + z * ry) * np.cos(a1)
            - (ax + z * rx) * np.sin(a1)
            + (ay - z * ry) * np.cos(a2)
            - (ax - z * rx) * np.sin(a2)
        )

    # ---- excitation, eqs. (8)–(9) ------------------------------------------------------
    def excitation(self, alpha, speed) -> np.ndarray:
        """Generalized forces [F_x, F_y, F_z, M_x, M_y, M_z] (N, N·m), shape (..., 6)."""
        alpha = np.asarray(alpha, dtype=float)
        half = 0.5 * self.gamma
        centrifugal = 2.0 * self.static_moment * np.asarray(speed, dtype=float) ** 2
        c, s = np.cos(alpha + half), np.sin(alpha + half)
        f = centrifugal * math.cos(half)
        m = centrifugal * self.moment_arm * math.sin(half)
        zero = np.zeros_like(c)
        return np.stack([f * c, f * s, zero, m * c, m * s, zero], axis=-1)

    def accelerations(self, q, qd, alpha, speed) -> np.ndarray:
        """q̈ from eqs. (2)–(3), shape (..., 6)."""
        return (self.excitation(alpha, speed) - self.damping * qd - self.stiffness * q) / self.mass

    def shaft_acceleration(self, speed, vibratory):
        """α̈ from eq. (4): J·α̈ + c_α·α̇ + M_b + V = M_d."""
        return (
            self.motor_torque(speed)
            - self.shaft_damping * speed
            - self.bearing_torque(speed)
            - vibratory
        ) / self.shaft_inertia

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """The first-order system of eqs. (2)–(4): y = [q (6), q̇ (6), α, α̇]."""
        q, qd, alpha, speed = y[:6], y[6:12], y[12], y[13]
        qdd = self.accelerations(q, qd, alpha, speed)
        vib = self.vibratory_torque(alpha, qdd)
        out = np.empty(14)
        out[:6] = qd
        out[6:12] = qdd
        out[12] = speed
        out[13] = self.shaft_acceleration(speed, vib)
        return out
