"""Contact-energy maps: per-face energy binned on the torus, or over toroidal angle × distance
along the channel's cross-section (the profile map, for any bowl), and uniformity indices.

A map value is energy per area (J/m²): the energy booked to the faces of a bin divided by
their area, so that a finer mesh does not change it. Uniformity (docs/design.md) is the
area-weighted coefficient of variation of the per-face energy density, with the
area-weighted 5th and 95th percentiles beside it.
"""

from __future__ import annotations

import math

import numpy as np


def torus_bins(
    points: np.ndarray,
    mean_radius: float,
    center_height: float,
    toroidal_bins: int,
    poloidal_bins: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(toroidal, poloidal) bin indices of body-frame points (n, 3): ϑ = atan2(y, x) over
    [−π, π) in ``toroidal_bins``, β = atan2(z − z_c, ρ − R_t) over [−π, π) in
    ``poloidal_bins`` (β = −π/2 is the channel's bottom, 0 the outer wall at mid-height)."""
    p = np.asarray(points, dtype=float)
    theta = np.arctan2(p[:, 1], p[:, 0])
    beta = np.arctan2(p[:, 2] - center_height, np.hypot(p[:, 0], p[:, 1]) - mean_radius)

    def index(angle, bins):
        return np.minimum(((angle + math.pi) / (2.0 * math.pi) * bins).astype(int), bins - 1)

    return index(theta, toroidal_bins), index(beta, poloidal_bins)


def torus_map(
    centroids: np.ndarray,
    areas: np.ndarray,
    energy: np.ndarray,
    mean_radius: float,
    center_height: float,
    toroidal_bins: int,
    poloidal_bins: int,
):
    """(energy density per bin (toroidal_bins, poloidal_bins) in J/m², NaN where no face
    falls; the bins' face area in m²) from per-face ``energy`` (J) at face ``centroids``."""
    it, ip = torus_bins(centroids, mean_radius, center_height, toroidal_bins, poloidal_bins)
    shape = (toroidal_bins, poloidal_bins)
    e = np.zeros(shape)
    a = np.zeros(shape)
    np.add.at(e, (it, ip), np.asarray(energy, dtype=float))
    np.add.at(a, (it, ip), np.asarray(areas, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(a > 0, e / a, np.nan)
    return density, a


def profile_map(
    centroids: np.ndarray,
    areas: np.ndarray,
    energy: np.ndarray,
    profile: np.ndarray,
    toroidal_bins: int,
    profile_bins: int,
) -> dict:
    """The wall map of any bowl: per-face ``energy`` (J) at face ``centroids`` (F, 3, body
    frame) binned over the toroidal angle ϑ = atan2(y, x) in [−π, π) × the distance s along
    the channel's cross-section ``profile`` ((K, 2) (ρ, z), m: from the inner rim's top — or
    the axis — over the floor to the outer rim's top) in [0, its length], each face at the
    profile point nearest its centroid's (ρ, z). A dome, a flat floor and the half torus map
    alike: the floor's middle in the middle rows, every row on the wall.

    Returns ``density`` (toroidal_bins, profile_bins) J/m² (NaN where no face falls),
    ``area`` (same shape) m², ``toroidal_edges`` (toroidal_bins + 1,) rad,
    ``profile_edges`` (profile_bins + 1,) m of s, ``profile`` (K, 2) m."""
    from ..geometry.channel import project

    c = np.asarray(centroids, dtype=float)
    s, _ = project(profile, np.stack([np.hypot(c[:, 0], c[:, 1]), c[:, 2]], axis=1))
    length = float(np.sum(np.linalg.norm(np.diff(profile, axis=0), axis=1)))
    theta = np.arctan2(c[:, 1], c[:, 0])
    it = np.minimum(
        ((theta + math.pi) / (2.0 * math.pi) * toroidal_bins).astype(int), toroidal_bins - 1
    )
    js = np.minimum((s / length * profile_bins).astype(int), profile_bins - 1)
    shape = (toroidal_bins, profile_bins)
    e, a = np.zeros(shape), np.zeros(shape)
    np.add.at(e, (it, js), np.asarray(energy, dtype=float))
    np.add.at(a, (it, js), np.asarray(areas, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(a > 0, e / a, np.nan)
    return {
        "density": density,
        "area": a,
        "toroidal_edges": np.linspace(-math.pi, math.pi, toroidal_bins + 1),
        "profile_edges": np.linspace(0.0, length, profile_bins + 1),
        "profile": np.asarray(profile, dtype=float),
    }


def weighted_percentile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The ``q``-th (0–100) percentile of ``values`` with ``weights`` (the value below which
    that share of the total weight lies; midpoints of each value's weight interpolated)."""
    order = np.argsort(values)
    v, w = np.asarray(values, float)[order], np.asarray(weights, float)[order]
    cum = np.cumsum(w) - 0.5 * w
    return float(np.interp(q / 100.0 * w.sum(), cum, v))


def uniformity(energy: np.ndarray, areas: np.ndarray) -> dict[str, float]:
    """Area-weighted statistics of the energy density energy/area (J/m²) over faces:
    ``mean``, ``cov`` (coefficient of variation; 0 = perfectly even), ``p5``, ``p95``."""
    a = np.asarray(areas, dtype=float)
    density = np.asarray(energy, dtype=float) / a
    mean = float(np.sum(a * density) / a.sum())
    var = float(np.sum(a * (density - mean) ** 2) / a.sum())
    cov = math.sqrt(var) / mean if mean > 0 else math.nan
    return {
        "mean": mean,
        "cov": cov,
        "p5": weighted_percentile(density, a, 5.0),
        "p95": weighted_percentile(density, a, 95.0),
    }


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each triangle (m²)."""
    tri = np.asarray(vertices)[np.asarray(faces)]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
