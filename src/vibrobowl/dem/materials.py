"""Material-pair tables of the contact law and the Rayleigh time step.

Effective moduli of a pair (Hertz and Mindlin):
1/E* = (1 − ν_a²)/E_a + (1 − ν_b²)/E_b,   1/G* = 2(2 − ν_a)(1 + ν_a)/E_a + 2(2 − ν_b)(1 + ν_b)/E_b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import ContactProps, Material, Scenario

ROLLING_CODES = {"none": 0, "epsd2": 1, "cdt": 2}  # as kernels/contact.py


@dataclass(frozen=True)
class PairTables:
    """Per material pair (a, b) arrays of shape (M, M); ``names[k]`` is material k."""

    names: tuple[str, ...]
    e_star: np.ndarray  # Pa
    g_star: np.ndarray  # Pa
    beta: np.ndarray  # ln e / √(ln²e + π²), ≤ 0
    friction: np.ndarray
    rolling_friction: np.ndarray
    rolling_model: np.ndarray  # int codes, ROLLING_CODES

    def index(self, name: str) -> int:
        return self.names.index(name)


def damping_beta(restitution: float) -> float:
    """β = ln e / √(ln²e + π²) (0 for e = 1, no damping)."""
    if restitution >= 1.0:
        return 0.0
    ln_e = math.log(restitution)
    return ln_e / math.sqrt(ln_e**2 + math.pi**2)


def effective_moduli(a: Material, b: Material) -> tuple[float, float]:
    """(E*, G*) of a contact between materials a and b, Pa."""
    e = 1.0 / (
        (1 - a.poisson_ratio**2) / a.youngs_modulus + (1 - b.poisson_ratio**2) / b.youngs_modulus
    )
    g = 1.0 / (
        2 * (2 - a.poisson_ratio) * (1 + a.poisson_ratio) / a.youngs_modulus
        + 2 * (2 - b.poisson_ratio) * (1 + b.poisson_ratio) / b.youngs_modulus
    )
    return e, g


def pair_tables(materials: dict[str, Material], contact) -> PairTables:
    """The tables for ``materials``; ``contact(a, b)`` gives the :class:`ContactProps`."""
    names = tuple(materials)
    m = len(names)
    shape = (m, m)
    out = {k: np.zeros(shape) for k in ("e_star", "g_star", "beta", "friction", "rolling_friction")}
    rolling = np.zeros(shape, dtype=np.int32)
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            props: ContactProps = contact(a, b)
            out["e_star"][i, j], out["g_star"][i, j] = effective_moduli(materials[a], materials[b])
            out["beta"][i, j] = damping_beta(props.restitution)
            out["friction"][i, j] = props.friction
            out["rolling_friction"][i, j] = props.rolling_friction
            rolling[i, j] = ROLLING_CODES[props.rolling_model]
    return PairTables(names=names, rolling_model=rolling, **out)


def scenario_tables(scenario: Scenario) -> PairTables:
    return pair_tables(scenario.materials, scenario.contact)


def rayleigh_time(radius: float, material: Material) -> float:
    """Rayleigh-wave time of a sphere, s: π·R·√(ρ/G) / (0.1631·ν + 0.8766).

    The coefficients are the usual fit of the Rayleigh-wave speed (Li et al. 2005).
    """
    g = material.youngs_modulus / (2.0 * (1.0 + material.poisson_ratio))
    return (
        math.pi
        * radius
        * math.sqrt(material.density / g)
        / (0.1631 * material.poisson_ratio + 0.8766)
    )


def auto_time_step(
    radius: np.ndarray, material: list[str], materials: dict[str, Material], fraction: float
) -> float:
    """``fraction`` × the smallest Rayleigh time over the particles, s.

    ``simulation.rayleigh_fraction`` = 0.2 by default: a 1 m/s head-on impact of the
    default 3 mm ceramic grains then takes about 14 steps.
    """
    times = [rayleigh_time(float(r), materials[name]) for r, name in set(zip(radius, material))]
    return fraction * min(times)
