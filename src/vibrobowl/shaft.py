"""Strength check of the drive shaft: a beam on two bearings under the unbalances' centrifugal
loads and the drive torque.

The seed paper checks the shaft by a finite-element run (Table 4: von Mises 59.8 / 61.4 /
62 MPa, safety factor 3 / 2.9 / 2.9 at γ = 0 / 90 / 180°). Here the shaft is a beam
(Euler–Bernoulli, the bearings as simple supports) with the geometry and material of
``machine.shaft`` (docs/dynamics.md, "Drive shaft"). In the frame turning with the shaft the
loads are fixed: each unbalance pulls with m_d·r_d·Ω², the first (nearer s = 0) along u, the
second at γ from it. Bending moments in the u and v planes are superposed into the resultant
|M(s)|; the torque T runs from the coupling (flexible: it carries no transverse force) to
the farther unbalance plane. At the surface,
σ_b = 32·|M|/(π·d³), τ = 16·T/(π·d³), σ_vm = √(σ_b² + 3·τ²) (the transverse shear stress,
largest on the neutral axis where σ_b = 0, is left out). Positions s in m along the shaft
from its lower end; SI units throughout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config.schema import Machine, Shaft
from .errors import ConfigError

# Table 4 of the seed paper: γ (deg) → (peak von Mises stress, MPa; safety factor to yield)
TABLE4 = {0.0: (59.8, 3.0), 90.0: (61.4, 2.9), 180.0: (62.0, 2.9)}

Load = tuple[float, tuple[float, float]]  # (position s, (F_u, F_v)), m and N


@dataclass(frozen=True)
class ShaftCheck:
    """The shaft's strength at one separation angle and speed (SI units)."""

    gamma_deg: float
    speed_rad_s: float  # Ω
    load_N: float  # m_d·r_d·Ω², each unbalance
    torque_Nm: float  # T, from the coupling to the farther unbalance plane
    von_mises_Pa: float  # peak along the shaft
    safety_factor: float  # yield strength / peak von Mises
    position_m: float  # s of the peak
    bending_moment_Nm: float  # |M| at the peak
    bending_stress_Pa: float  # σ_b at the peak
    shear_stress_Pa: float  # τ of the torsion at the peak
    bearing_reactions_N: tuple[float, float]  # |R| at the lower and the upper bearing
    deflection_m: tuple[float, float]  # |y| at the first and the second unbalance plane

    def to_dict(self) -> dict:
        """The check in the units of ``vibrobowl design --json`` (MPa, mm)."""
        return {
            "gamma_deg": self.gamma_deg,
            "speed_rad_s": self.speed_rad_s,
            "load_per_unbalance_N": self.load_N,
            "torque_Nm": self.torque_Nm,
            "von_mises_MPa": self.von_mises_Pa * 1e-6,
            "safety_factor": self.safety_factor,
            "peak_at_mm": self.position_m * 1e3,
            "bending_moment_Nm": self.bending_moment_Nm,
            "bending_stress_MPa": self.bending_stress_Pa * 1e-6,
            "shear_stress_MPa": self.shear_stress_Pa * 1e-6,
            "bearing_reactions_N": list(self.bearing_reactions_N),
            "deflection_mm": [y * 1e3 for y in self.deflection_m],
        }


# ---------------------------------------------------------------------------------------
# beam statics: any point loads on two simple supports
# ---------------------------------------------------------------------------------------
def reactions(supports: tuple[float, float], loads: Sequence[Load]) -> tuple[np.ndarray, ...]:
    """The (u, v) forces the two supports exert on the beam, N, so that forces and moments
    balance: Σ F = 0 and Σ (s − s_a)·F = 0."""
    a, b = supports
    f = np.array([p for _, p in loads], dtype=float).reshape(-1, 2)
    s = np.array([x for x, _ in loads], dtype=float)
    r_b = -((s - a)[:, None] * f).sum(axis=0) / (b - a)
    r_a = -f.sum(axis=0) - r_b
    return r_a, r_b


def _all_forces(supports, loads) -> tuple[np.ndarray, np.ndarray]:
    r_a, r_b = reactions(supports, loads)
    s = np.array([x for x, _ in loads] + list(supports), dtype=float)
    f = np.vstack([np.array([p for _, p in loads], dtype=float).reshape(-1, 2), r_a, r_b])
    return s, f


def bending_moment(s, supports: tuple[float, float], loads: Sequence[Load]) -> np.ndarray:
    """Bending moment (M_u, M_v) at positions ``s``, N·m, shape (len(s), 2): the moment of
    the forces below s (loads and reactions), M(s) = Σ_{s_j < s} F_j·(s − s_j). M_u is the
    moment of the u forces (it bends the shaft in the plane of u), M_v likewise."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    pos, f = _all_forces(supports, loads)
    arm = np.clip(s[:, None] - pos[None, :], 0.0, None)  # zero for the forces above s
    return arm @ f


def deflection(s, supports, loads: Sequence[Load], flexural_rigidity: float) -> np.ndarray:
    """Deflection (y_u, y_v) at positions ``s``, m, shape (len(s), 2): E·I·y'' = M with
    y = 0 at both supports, E·I uniform (N·m²). Exact for the piecewise linear M."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    pos, _ = _all_forces(supports, loads)
    grid = np.unique(np.concatenate([s, pos, list(supports)]))
    kappa = bending_moment(grid, supports, loads) / flexural_rigidity  # y'', linear per step
    h = np.diff(grid)[:, None]
    slope = np.vstack([np.zeros((1, 2)), np.cumsum((kappa[:-1] + kappa[1:]) / 2 * h, axis=0)])
    # y(s₁) − y(s₀) − y'(s₀)·h = (2κ₀ + κ₁)·h²/6 for a linear κ on the step
    rise = slope[:-1] * h + (2 * kappa[:-1] + kappa[1:]) * h**2 / 6
    y = np.vstack([np.zeros((1, 2)), np.cumsum(rise, axis=0)])
    a, b = (np.searchsorted(grid, x) for x in supports)
    tilt = (y[b] - y[a]) / (grid[b] - grid[a])  # the rigid-body part that zeroes y at both
    y = y - y[a] - tilt * (grid[:, None] - grid[a])
    return y[np.searchsorted(grid, s)]


def von_mises(moment, torque, diameter: float):
    """σ_vm = √(σ_b² + 3·τ²), Pa, at the surface of a round shaft of ``diameter`` (m) under
    a bending moment and a torque (N·m): σ_b = 32·M/(π·d³), τ = 16·T/(π·d³)."""
    sigma = 32.0 * np.asarray(moment) / (math.pi * diameter**3)
    tau = 16.0 * np.asarray(torque) / (math.pi * diameter**3)
    return np.sqrt(sigma**2 + 3.0 * tau**2)


# ---------------------------------------------------------------------------------------
# the drive shaft of the machine
# ---------------------------------------------------------------------------------------
def unbalance_planes(machine: Machine) -> tuple[float, float]:
    """Positions s of the two unbalance planes, m: unbalance_center ± spacing / 2.

    Raises :class:`ConfigError` naming ``machine.shaft.unbalance_center`` if a plane falls
    off the shaft."""
    sh, h = machine.shaft, machine.unbalance.spacing
    planes = (sh.unbalance_center - h / 2.0, sh.unbalance_center + h / 2.0)
    if planes[0] < 0.0 or planes[1] > sh.length:
        raise ConfigError(
            f"machine.shaft.unbalance_center = {sh.unbalance_center:g}: the unbalance planes "
            f"{h / 2:g} m either side (machine.unbalance.spacing = {h:g}) must lie on the "
            f"shaft, 0 to machine.shaft.length = {sh.length:g}"
        )
    return planes


def _setup(machine: Machine, gamma_deg: float, speed: float | None, torque: float | None):
    drive, ub = machine.drive, machine.unbalance
    w = drive.synchronous_speed if speed is None else speed
    t = drive.rated_power / drive.synchronous_speed if torque is None else torque  # P/ω
    force = ub.mass * ub.eccentricity * w**2  # centrifugal load of one unbalance
    g = math.radians(gamma_deg)
    planes = unbalance_planes(machine)
    loads = [(planes[0], (force, 0.0)), (planes[1], (force * math.cos(g), force * math.sin(g)))]
    supports = (machine.shaft.lower_bearing, machine.shaft.upper_bearing)
    return w, t, force, planes, loads, supports


def _torque_span(shaft: Shaft, planes) -> tuple[float, float]:
    """The part of the shaft that carries the drive torque: from the coupling to the farther
    unbalance plane (conservative: the bearings' friction and the unbalances' share are drawn
    off along the way)."""
    far = max(planes, key=lambda p: abs(p - shaft.coupling))
    return min(shaft.coupling, far), max(shaft.coupling, far)


def profile(
    machine: Machine,
    gamma_deg: float,
    speed: float | None = None,
    torque: float | None = None,
    s=None,
) -> dict[str, np.ndarray]:
    """Along the shaft: s (m), the resultant bending moment |M| and the torque T (N·m), the
    von Mises stress (Pa). ``s`` defaults to 241 points over the length; at a point where the
    torque steps (the coupling, the farther plane) it takes the value inside the span."""
    sh = machine.shaft
    _, t, _, planes, loads, supports = _setup(machine, gamma_deg, speed, torque)
    s = np.linspace(0.0, sh.length, 241) if s is None else np.atleast_1d(np.asarray(s, float))
    m = np.hypot(*bending_moment(s, supports, loads).T)
    lo, hi = _torque_span(sh, planes)
    tq = np.where((s >= lo) & (s <= hi), t, 0.0)
    return {"s": s, "moment": m, "torque": tq, "von_mises": von_mises(m, tq, sh.diameter)}


def shaft_check(
    machine: Machine, gamma_deg: float, speed: float | None = None, torque: float | None = None
) -> ShaftCheck:
    """Peak von Mises stress and safety factor of the drive shaft at separation angle
    ``gamma_deg`` (deg) and shaft speed ``speed`` (rad/s; default the synchronous speed ω, as
    the paper's Table 4). ``torque`` (N·m) defaults to the motor's rated torque P/ω; pass a
    run's mean motor torque for the shaft under load.

    The peak is found exactly: on each stretch between loads, bearings and torque steps,
    σ_vm is a convex function of s (the norm of an affine vector), so it peaks at an end.
    """
    sh = machine.shaft
    w, t, force, planes, loads, supports = _setup(machine, gamma_deg, speed, torque)
    lo, hi = _torque_span(sh, planes)
    points = np.unique([0.0, sh.length, *planes, *supports, lo, hi])
    m = np.hypot(*bending_moment(points, supports, loads).T)
    # at the ends of the torque span, the side inside it (the larger stress)
    torques = np.where((points >= lo) & (points <= hi), t, 0.0)
    vm = von_mises(m, torques, sh.diameter)
    peaks = np.flatnonzero(vm >= vm.max() * (1.0 - 1e-12))  # of equal peaks, the lowest
    # (none where a stress is not finite — a diameter far too small —: then that one, which
    # the design's report refuses)
    k = int(peaks[0]) if len(peaks) else int(np.argmax(~np.isfinite(vm)))
    peak, tq = float(vm[k]), float(torques[k])
    r_a, r_b = reactions(supports, loads)
    rigidity = sh.youngs_modulus * math.pi * sh.diameter**4 / 64.0  # E·I of a round section
    y = np.hypot(*deflection(list(planes), supports, loads, rigidity).T)
    return ShaftCheck(
        gamma_deg=float(gamma_deg),
        speed_rad_s=float(w),
        load_N=float(force),
        torque_Nm=float(t),
        von_mises_Pa=peak,
        safety_factor=sh.yield_strength / peak,
        position_m=float(points[k]),
        bending_moment_Nm=float(m[k]),
        bending_stress_Pa=32.0 * float(m[k]) / (math.pi * sh.diameter**3),
        shear_stress_Pa=16.0 * tq / (math.pi * sh.diameter**3),
        bearing_reactions_N=(float(np.hypot(*r_a)), float(np.hypot(*r_b))),
        deflection_m=(float(y[0]), float(y[1])),
    )
