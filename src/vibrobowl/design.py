"""Design calculator of the seed paper: eqs. (10)–(20) and the natural frequencies.

All inputs and outputs SI unless a name says otherwise. Coordinates are keyed
``x y z phi theta psi`` as in the config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import shaft
from .config import Machine, Scenario, Springs
from .errors import ModelError

COORDS = ("x", "y", "z", "phi", "theta", "psi")

# The reading of eqs. (16)–(18) that matches Table 2 (docs/design.md, "Seed paper"): the bending
# terms — those with 12·E·J_s — multiplied by 8/π. With it, Table 1 gives Table 2's
# 47 261 / 680 / 1 384 to 0.1 %; as printed they give 18 555 / 267 / 900.
BENDING_FACTOR_TABLE2 = 8.0 / math.pi


@dataclass(frozen=True)
class UnbalanceDesign:
    """Eqs. (10)–(13): what the unbalance drive must deliver for the target amplitudes."""

    required_force_N: float  # F_0 = m·X·ω², eq. (10)
    required_moment_Nm: float  # M_0 = J_φ·Φ·ω², eq. (10)
    force_per_unbalance_N: float  # F_in, eq. (11)
    separation_deg: float  # γ, eq. (12)
    static_moment_kg_m: float  # m_d·r_d = F_in / ω², eq. (13)

    def to_dict(self) -> dict:
        """The figures as ``vibrobowl design --json`` gives them."""
        return {
            "force_per_unbalance_N": self.force_per_unbalance_N,
            "separation_deg": self.separation_deg,
            "static_moment_kg_m": self.static_moment_kg_m,
            "required_force_N": self.required_force_N,
            "required_moment_Nm": self.required_moment_Nm,
        }


def unbalance_design(
    machine: Machine, linear_amplitude: float, angular_amplitude: float, speed: float | None = None
) -> UnbalanceDesign:
    """Eqs. (10)–(13) for the target amplitudes X (m) and Φ (rad) at ``speed`` (rad/s).

    ``speed`` defaults to the synchronous speed ω of the drive.
    """
    w = machine.drive.synchronous_speed if speed is None else speed
    h = machine.unbalance.spacing
    f0 = machine.mass * linear_amplitude * w**2  # eq. (10)
    m0 = machine.inertia.phi * angular_amplitude * w**2  # eq. (10)
    a, b = f0**2 * h**2, 4.0 * m0**2
    f_in = math.sqrt(a + b) / (2.0 * h)  # eq. (11)
    gamma = math.degrees(math.acos((a - b) / (a + b)))  # eq. (12)
    return UnbalanceDesign(f0, m0, f_in, gamma, f_in / w**2)  # eq. (13)


def required_power(
    machine: Machine,
    linear_amplitude: float,
    angular_amplitude: float,
    efficiency: float,
    speed: float | None = None,
) -> float:
    """Eq. (14): P = √6·ω³/(2η)·(m·X² + J_ψ·Φ²), W."""
    w = machine.drive.synchronous_speed if speed is None else speed
    return (
        math.sqrt(6.0)
        * w**3
        / (2.0 * efficiency)
        * (machine.mass * linear_amplitude**2 + machine.inertia.psi * angular_amplitude**2)
    )


def spring_stiffness(
    springs: Springs, weight: float, bending_factor: float = BENDING_FACTOR_TABLE2
) -> dict[str, float]:
    """Suspension stiffness from the spring data, eqs. (15)–(18).

    ``weight`` is Q = m·g in N. ``bending_factor`` multiplies the bending terms (12·E·J_s):
    1.0 gives the formulas as printed, the default the reading that matches Table 2.
    Returns N/m for x, y, z and N·m/rad for φ, θ, ψ.
    """
    s = springs
    d4 = s.wire_diameter**4
    axial = s.shear_modulus * d4 / (8.0 * s.coil_diameter**3 * s.active_coils)  # one spring
    k_z = axial * s.count  # eq. (15)
    # Loaded pitch: the free pitch less the static compression per coil under the weight Q.
    loaded_pitch = s.pitch - 8.0 * weight * s.coil_diameter**3 / (s.count * s.shear_modulus * d4)
    tau = math.radians(s.helix_deg)
    shape = (2.0 + s.poisson_ratio * math.cos(tau)) / (2.0 * math.sin(tau))
    lateral = (
        bending_factor
        * 12.0
        * s.youngs_modulus
        * s.second_moment_area
        * s.count
        / ((s.active_coils * loaded_pitch) ** 3 * shape)
    )
    k_x = lateral  # eq. (16)
    k_psi = lateral * s.mount_radius**2  # eq. (17)
    k_theta = lateral * s.mount_height**2 + axial * s.mount_radius  # eq. (18), last term as printed
    return {"x": k_x, "y": k_x, "z": k_z, "phi": k_theta, "theta": k_theta, "psi": k_psi}


def stiffness(machine: Machine) -> dict[str, float]:
    """The stiffness the model uses: the config's table, or eqs. (15)–(18) (Table-2 reading)."""
    if machine.stiffness is not None:
        return machine.stiffness.model_dump()
    return spring_stiffness(machine.springs, machine.mass * machine.gravity)


def modal_masses(machine: Machine) -> dict[str, float]:
    """Mass (kg) or moment of inertia (kg·m²) per coordinate."""
    i = machine.inertia
    return {
        "x": machine.mass,
        "y": machine.mass,
        "z": machine.mass,
        "phi": i.phi,
        "theta": i.theta,
        "psi": i.psi,
    }


def damping_from_ratio(machine: Machine, ratio: float) -> dict[str, float]:
    """Eqs. (19)–(20): c_i = 2·ξ·√(m_i·k_i) per coordinate."""
    k, m = stiffness(machine), modal_masses(machine)
    return {c: 2.0 * ratio * math.sqrt(m[c] * k[c]) for c in COORDS}


def damping(machine: Machine) -> dict[str, float]:
    """The damping the model uses: the config's table or eqs. (19)–(20) from its ratio."""
    if machine.damping is not None:
        return machine.damping.model_dump()
    return damping_from_ratio(machine, machine.damping_ratio)


def natural_frequencies(machine: Machine) -> dict[str, float]:
    """Undamped natural frequencies f_0 = √(k/m)/2π per coordinate, Hz (uncoupled model)."""
    k, m = stiffness(machine), modal_masses(machine)
    return {c: math.sqrt(k[c] / m[c]) / (2.0 * math.pi) for c in COORDS}


def charge_inertia(mass: float, radius: float, height: float) -> dict[str, float]:
    """Moments of inertia the charge adds, kg·m²: a thin ring of ``mass`` (kg) and ``radius``
    (m, the channel's mean radius R_t) at ``height`` (m) above the centre of mass, about the
    body axes through the centre of mass — J_ψ += M_c·R_t², J_φ = J_θ += M_c·(R_t²/2 + h²).

    A ring is the least inertia a charge of mean radius R_t can add about the bowl axis; the
    channel's cross-section filled evenly would add 3a²/4 to R_t² (a the tube radius: +10 %
    for the seed bowl), docs/dynamics.md, "Under load"."""
    tilt = mass * (radius**2 / 2.0 + height**2)
    return {"phi": tilt, "theta": tilt, "psi": mass * radius**2}


def loaded_machine(machine: Machine, charge_mass: float, radius: float, height: float) -> Machine:
    """``machine`` with a charge of ``charge_mass`` (kg) riding rigidly with the bowl: the
    mass added to ``machine.mass`` and :func:`charge_inertia` to the moments of inertia. The
    x–θ and y–φ coupling M_c·h of a charge off the centre of mass is left out, as the
    uncoupled model leaves out every coupling (zero at the default h = 0)."""
    add, i = charge_inertia(charge_mass, radius, height), machine.inertia
    inertia = type(i)(phi=i.phi + add["phi"], theta=i.theta + add["theta"], psi=i.psi + add["psi"])
    return machine.model_copy(update={"mass": machine.mass + charge_mass, "inertia": inertia})


def coil_bind_weight(springs: Springs) -> float:
    """The weight Q (N) under which the loaded pitch of eqs. (16)–(18),
    t_0 − 8·Q·D_c³/(n_s·G·d_s⁴), is down to the wire diameter d_s: the coils touch, and the
    lateral-stiffness formulas no longer hold."""
    s = springs
    return (
        (s.pitch - s.wire_diameter)
        * s.count
        * s.shear_modulus
        * s.wire_diameter**4
        / (8.0 * s.coil_diameter**3)
    )


def loaded_report(scenario: Scenario) -> dict:
    """The design figures with the charge ``design.charge_mass`` on board (a ring at the
    channel's mean radius and centre height, :func:`loaded_machine`): stiffness (the model's,
    and eqs. 15–18 at the loaded weight), natural frequencies, the damping ratio of the
    dampers as built, the unbalance design (eqs. 10–13) and the motor power (eq. 14).

    Raises :class:`ModelError` if the loaded weight would compress the springs solid."""
    mach, des, bowl = scenario.machine, scenario.design, scenario.bowl
    mc = des.charge_mass
    weight = (mach.mass + mc) * mach.gravity
    max_weight = coil_bind_weight(mach.springs)
    if weight >= max_weight:
        most = max_weight / mach.gravity - mach.mass
        solid = (
            f"the springs would be compressed solid (coils touching: the loaded pitch of "
            f"eqs. 16–18 down to the wire diameter), which {max_weight / mach.gravity:.3g} kg "
            "does"
        )
        if most <= 0:  # (the empty machine: the charge is not the cause)
            raise ModelError(
                f"machine.mass = {mach.mass:g} kg alone is too heavy for machine.springs "
                f"(count {mach.springs.count}): under its weight {solid}; raise "
                "machine.springs.count or machine.springs.wire_diameter, or lower machine.mass"
            )
        raise ModelError(
            f"design.charge_mass (--charge-mass) = {mc:g} kg: under the weight of "
            f"{mach.mass + mc:g} kg {solid}; at most {most:.3g} kg with machine.springs as "
            "they are"
        )
    x, phi = des.linear_amplitude_mm * 1e-3, des.angular_amplitude_rad
    loaded = loaded_machine(mach, mc, bowl.mean_radius, bowl.center_height)
    k, m = stiffness(loaded), modal_masses(loaded)
    c = damping(mach)  # the dampers as built: the table, or the ratio sized for the empty bowl
    ub = unbalance_design(loaded, x, phi)
    return {
        "charge": {
            "mass_kg": mc,
            "model": "rigid ring at the channel's mean radius and centre height",
            "radius_m": bowl.mean_radius,
            "height_m": bowl.center_height,
            "added_inertia_kg_m2": charge_inertia(mc, bowl.mean_radius, bowl.center_height),
        },
        "mass_kg": loaded.mass,
        "inertia_kg_m2": loaded.inertia.model_dump(),
        "stiffness": k,
        "spring_stiffness": spring_stiffness(mach.springs, weight),
        "natural_frequencies_hz": natural_frequencies(loaded),
        "damping_ratio": {q: c[q] / (2.0 * math.sqrt(m[q] * k[q])) for q in COORDS},
        "unbalance": ub.to_dict(),
        "required_power_W": required_power(loaded, x, phi, des.efficiency),
        "max_charge_mass_kg": max_weight / mach.gravity - mach.mass,
    }


def shaft_report(scenario: Scenario) -> dict:
    """The drive shaft's beam check (:func:`vibrobowl.shaft.shaft_check`) at the synchronous
    speed and the rated torque, at γ = 0, 90, 180° (Table 4's) and the config's γ, each
    beside the paper's Table 4 value where it has one."""
    mach = scenario.machine
    gammas = [0.0, 90.0, 180.0]
    if mach.unbalance.separation_deg not in gammas:
        gammas.append(mach.unbalance.separation_deg)
    checks = []
    for g in gammas:
        paper = shaft.TABLE4.get(g, (None, None))
        row = shaft.shaft_check(mach, g).to_dict()
        checks.append({**row, "paper_von_mises_MPa": paper[0], "paper_safety_factor": paper[1]})
    sh = mach.shaft
    return {
        "model": "beam on two simple supports (the bearings), vibrobowl.shaft",
        "diameter_mm": sh.diameter * 1e3,
        "yield_strength_MPa": sh.yield_strength * 1e-6,
        "planes_mm": [p * 1e3 for p in shaft.unbalance_planes(mach)],
        "bearings_mm": [sh.lower_bearing * 1e3, sh.upper_bearing * 1e3],
        "coupling_mm": sh.coupling * 1e3,
        "checks": checks,
    }


def design_report(scenario: Scenario) -> dict:
    """Everything ``vibrobowl design`` prints; the keys are the JSON contract of the CLI."""
    mach, des = scenario.machine, scenario.design
    x, phi = des.linear_amplitude_mm * 1e-3, des.angular_amplitude_rad
    ub = unbalance_design(mach, x, phi)
    weight = mach.mass * mach.gravity
    return {
        "unbalance": ub.to_dict(),
        "required_power_W": required_power(mach, x, phi, des.efficiency),
        "efficiency": des.efficiency,
        "spring_stiffness": spring_stiffness(mach.springs, weight),
        "spring_stiffness_printed": spring_stiffness(mach.springs, weight, bending_factor=1.0),
        "damping": damping_from_ratio(mach, mach.damping_ratio or des.damping_ratio),
        "natural_frequencies_hz": natural_frequencies(mach),
        "targets": {
            "linear_amplitude_mm": des.linear_amplitude_mm,
            "angular_amplitude_rad": des.angular_amplitude_rad,
            "damping_ratio": des.damping_ratio,
            "speed_rad_s": mach.drive.synchronous_speed,
        },
        "loaded": loaded_report(scenario),
        "shaft": shaft_report(scenario),
    }
