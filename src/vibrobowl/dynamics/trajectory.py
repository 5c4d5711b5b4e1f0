"""Trajectories of body points, eqs. (21)–(23), with the full rotation matrix.

The amplitude of a coordinate is half its peak-to-peak excursion over one steady period —
which, for the point on the mean radius, keeps the second-order terms of the rotation that
make A_x1 ≈ 0.04 mm at γ = 180° (Table 3).
"""

from __future__ import annotations

import numpy as np

from .motion import BowlMotion, HarmonicMotion

_SAMPLES = 2048  # per period: the half peak-to-peak is then exact to ~1e-6 relative


def mean_radius_point(mean_radius: float, center_height: float = 0.0) -> np.ndarray:
    """The characteristic point of eq. (22), r_Rt = [R_t, 0, z_c] in the body frame, m."""
    return np.array([mean_radius, 0.0, center_height])


def steady_window(motion: BowlMotion, periods: int = 1, end: float | None = None) -> np.ndarray:
    """Sample times (s) over the last ``periods`` shaft revolutions before ``end``.

    For a :class:`HarmonicMotion` the window is [0, periods·T); for a start-up it ends at
    ``end`` (default: the end of the solved run-up).
    """
    period = 2.0 * np.pi / motion.shaft_speed
    n = _SAMPLES * periods
    if isinstance(motion, HarmonicMotion):
        return np.arange(n) * (period / _SAMPLES)
    end = motion.t_end if end is None else end
    return end - periods * period + np.arange(n) * (period / _SAMPLES)


def half_peak_to_peak(samples: np.ndarray) -> np.ndarray:
    """Half the peak-to-peak excursion along the first axis."""
    return 0.5 * (samples.max(axis=0) - samples.min(axis=0))


def point_amplitude(motion: BowlMotion, r_body, times: np.ndarray | None = None) -> np.ndarray:
    """Amplitude [A_x, A_y, A_z] (m) of the body point ``r_body`` over ``times``."""
    times = steady_window(motion) if times is None else times
    return half_peak_to_peak(motion.point(times, r_body))


def coordinate_amplitude(motion: BowlMotion, times: np.ndarray | None = None) -> np.ndarray:
    """Amplitude of each generalized coordinate (6,), m and rad, over ``times``."""
    times = steady_window(motion) if times is None else times
    return half_peak_to_peak(motion.coordinates(times)[0])
