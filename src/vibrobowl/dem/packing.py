"""Initial placement of the media in the bowl's channel, before settling.

Grains go on a jittered cubic lattice inside the channel (lower half tube plus the part
between the rims), the lowest lattice sites first, so the bed grows from the bottom of the
channel with no overlaps; gravity and :func:`vibrobowl.dem.engine.Engine.run` settle it.
Body frame at rest (= lab frame), m.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Bowl, Media
from ..errors import ConfigError

# Lattice pitch in grain diameters: a small gap, so that the jitter never makes an overlap.
_PITCH = 1.08
# Jitter of the lattice sites, in grain radii (each axis, uniform ±): breaks the lattice's
# symmetry so the bed settles into a random packing.
_JITTER = 0.03


def media_radii(media: Media, count: int, rng: np.random.Generator) -> np.ndarray:
    """Radii (m) of ``count`` grains: ``media.radius``, or uniform in [min, max]."""
    if isinstance(media.radius, float):
        return np.full(count, media.radius)
    return rng.uniform(media.radius.min, media.radius.max, count)


def fill_channel(bowl: Bowl, radius: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Centres (len(radius), 3) of grains with the given radii, inside the channel of the
    parametric bowl ``bowl`` (for a mesh bowl, the channel its parameters describe)."""
    n = len(radius)
    r_max = float(np.max(radius))
    pitch = 2.0 * _PITCH * r_max
    rt, a, zc, h = bowl.mean_radius, bowl.tube_radius, bowl.center_height, bowl.rim_height
    clear = a - _PITCH * r_max  # room for a centre from the channel's axis circle
    grid = np.arange(-(rt + a), rt + a + pitch, pitch)
    zs = np.arange(zc - clear, zc + h - r_max, pitch)
    x, y, z = np.meshgrid(grid, grid, zs, indexing="ij")
    sites = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    rho = np.hypot(sites[:, 0], sites[:, 1])
    below = sites[:, 2] <= zc
    in_tube = np.hypot(rho - rt, sites[:, 2] - zc) <= clear
    between_rims = np.abs(rho - rt) <= clear
    sites = sites[np.where(below, in_tube, between_rims)]
    if len(sites) < n:
        raise ConfigError(f"media: {n} grains of radius up to {r_max:g} m do not fit the "
                          f"channel's {len(sites)} lattice sites below the rim; lower "
                          f"media.count or raise bowl.rim_height")
    # lowest first; ties broken at random so the top layer is not a sector of the bowl
    order = np.lexsort((rng.random(len(sites)), np.round(sites[:, 2] / pitch)))
    chosen = sites[order[:n]]
    return chosen + rng.uniform(-_JITTER * r_max, _JITTER * r_max, chosen.shape)


def fill_count(bowl: Bowl, media: Media) -> int:
    """``media.count``, or the grains that make up ``media.fill_level`` of the channel
    volume at loose packing (0.6)."""
    from ..geometry.bowl import _PACKING_FRACTION, channel_volume

    if media.count is not None:
        return int(media.count)
    r = media.radius if isinstance(media.radius, float) else 0.5 * (media.radius.min
                                                                     + media.radius.max)
    grain = 4.0 / 3.0 * math.pi * r**3
    return int(media.fill_level * channel_volume(bowl) * _PACKING_FRACTION / grain)
