"""Circulation of the media about the bowl axis (toroidal) and in the channel's cross-section
(poloidal), from sampled positions in the bowl's body frame.

Angles (docs/design.md, physics conventions):

- toroidal ϑ = atan2(y, x) about the bowl axis; positive rates are counter-clockwise seen
  from above (+z);
- poloidal β = atan2(z − z_c, ρ − R_t) about the channel's centre circle (ρ = √(x² + y²)),
  from the outward radial direction towards +z: a positive rate carries grains up the outer
  wall and inward across the top of the bed.

Each grain's angles are unwrapped from sample to sample (a grain must not move half a turn
between two samples: 0.2 s at 1 laps/s is far below that), so a lap adds 2π. The rate is
the least-squares slope of the grains' mean unwrapped angle over the sample times; the
circulation speed is the toroidal rate times R_t.
"""

from __future__ import annotations

import math

import numpy as np


class Circulation:
    """Unwrapped toroidal and poloidal angles of grains, sample by sample.

    ``mean_radius`` R_t and ``center_height`` z_c (m) of the channel's centre circle.
    """

    def __init__(self, mean_radius: float, center_height: float = 0.0):
        self.mean_radius, self.center_height = float(mean_radius), float(center_height)
        self.times: list[float] = []
        self.toroidal: list[float] = []  # mean unwrapped ϑ per sample, rad
        self.poloidal: list[float] = []  # mean unwrapped β per sample, rad
        self._last = None  # wrapped angles of the last sample
        self._turns = None  # accumulated unwrapped angles

    def to_dict(self) -> dict:
        """Everything the sampler holds, as JSON-able lists (for checkpoints)."""
        return {
            "times": self.times,
            "toroidal": self.toroidal,
            "poloidal": self.poloidal,
            "last": None if self._last is None else self._last.tolist(),
            "turns": None if self._turns is None else self._turns.tolist(),
        }

    def from_dict(self, data: dict) -> None:
        """Restore what :meth:`to_dict` gave (floats survive JSON exactly)."""
        self.times, self.toroidal, self.poloidal = (
            list(data[k]) for k in ("times", "toroidal", "poloidal")
        )
        self._last = None if data["last"] is None else np.array(data["last"])
        self._turns = None if data["turns"] is None else np.array(data["turns"])

    def angles(self, x: np.ndarray) -> np.ndarray:
        """(n, 2) wrapped (ϑ, β) of body-frame positions x (n, 3)."""
        x = np.asarray(x, dtype=float)
        rho = np.hypot(x[:, 0], x[:, 1])
        return np.stack(
            [
                np.arctan2(x[:, 1], x[:, 0]),
                np.arctan2(x[:, 2] - self.center_height, rho - self.mean_radius),
            ],
            axis=1,
        )

    def sample(self, t: float, x: np.ndarray, keep=None) -> None:
        """Record positions x (n, 3, body frame, m) at time t (s); ``keep`` (n,) bool:
        the grains that count in the means (e.g. not the lost ones)."""
        now = self.angles(x)
        if self._last is None:
            self._turns = now.copy()
        else:
            step = now - self._last
            self._turns += (step + math.pi) % (2.0 * math.pi) - math.pi  # into [−π, π)
        self._last = now
        chosen = self._turns if keep is None else self._turns[np.asarray(keep, bool)]
        self.times.append(float(t))
        self.toroidal.append(float(chosen[:, 0].mean()) if len(chosen) else math.nan)
        self.poloidal.append(float(chosen[:, 1].mean()) if len(chosen) else math.nan)

    def rates(self, since: float = -math.inf) -> tuple[float, float]:
        """(toroidal, poloidal) mean rates (rad/s) over the samples at t ≥ ``since``."""
        t = np.asarray(self.times)
        pick = t >= since
        if pick.sum() < 2:
            raise ValueError("fewer than two samples in the window")
        return (
            float(np.polyfit(t[pick], np.asarray(self.toroidal)[pick], 1)[0]),
            float(np.polyfit(t[pick], np.asarray(self.poloidal)[pick], 1)[0]),
        )

    def speed(self, since: float = -math.inf) -> float:
        """Circulation speed at R_t, m/s (signed as the toroidal rate)."""
        return self.rates(since)[0] * self.mean_radius


def spiral_pitch(toroidal_rate: float, poloidal_rate: float, mean_radius: float) -> float:
    """Distance along the bowl at R_t a grain advances per poloidal turn, m (∞ when it does
    not roll over in the cross-section)."""
    if poloidal_rate == 0.0:
        return math.inf
    return 2.0 * math.pi * mean_radius * abs(toroidal_rate / poloidal_rate)


def laps_per_minute(toroidal_rate: float) -> float:
    """Toroidal rate (rad/s) as laps around the bowl per minute, signed."""
    return toroidal_rate * 60.0 / (2.0 * math.pi)
