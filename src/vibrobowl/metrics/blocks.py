"""Block statistics: error bars and steadiness of a statistic measured over a window.

A DEM run's samples are correlated in time (a grain's angle now and a tenth of a second
later are not two independent measurements), so the spread of the samples says nothing
about the error of their mean. The method of batch means does: the window is cut into
``nblocks`` consecutive blocks of equal length, the statistic (a mean, a circulation rate,
a coefficient of variation …) is computed in each block, and the standard error of the
window's value is the standard deviation of the block values over √nblocks (ddof = 1).
That is right when the blocks are much longer than the series' integrated autocorrelation
time, so that the block values are nearly independent; the tests check it on an AR(1)
series whose autocorrelation time is known. Four blocks are the fewest worth using: with
fewer the standard deviation rests on under three degrees of freedom.

The same block values say whether the run was steady: :func:`steady` compares the last
two.

Pure numpy functions of arrays; times in s, values in any unit (the result in that unit).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class BlockEstimate(NamedTuple):
    """A statistic estimated from its block values."""

    mean: float  # the mean of the block values
    stderr: float  # standard error of that mean: std(block values, ddof=1) / √nblocks
    nblocks: int


def _values(values, what: str) -> np.ndarray:
    """``values`` as a 1-D float array of at least two finite values, else a ValueError
    naming ``what``."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or len(v) < 2:
        raise ValueError(f"need a 1-D array of at least 2 {what}, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be finite")
    return v


def block_estimate(block_values) -> BlockEstimate:
    """Mean and standard error of per-block values (nblocks,) of one statistic, each
    computed over one of ``nblocks`` consecutive equal blocks of the window.

    The standard error is std(values, ddof=1)/√nblocks. Raises ValueError for fewer than
    two values (no spread to estimate) or a value that is not finite.
    """
    v = _values(block_values, "block values")
    n = len(v)
    return BlockEstimate(float(v.mean()), float(v.std(ddof=1) / math.sqrt(n)), n)


def block_index(times, nblocks: int) -> np.ndarray:
    """The block (0 … nblocks−1) of each sample time (k,): the span from the first to the
    last time cut into ``nblocks`` equal lengths. A sample on an inner edge belongs to the
    later block; the last sample to the last block.

    Raises ValueError for fewer than one block, times that are not finite and
    non-decreasing, a span of zero length, or a block without a sample.
    """
    t = np.asarray(times, dtype=float)
    if not isinstance(nblocks, (int, np.integer)) or nblocks < 1:
        raise ValueError(f"nblocks must be a whole number ≥ 1, got {nblocks!r}")
    if t.ndim != 1 or len(t) < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("times must be a 1-D, finite, non-decreasing array")
    span = t[-1] - t[0]
    if not span > 0:
        raise ValueError("times must span a non-zero length of time")
    index = np.minimum(np.floor((t - t[0]) / span * nblocks).astype(int), nblocks - 1)
    counts = np.bincount(index, minlength=nblocks)
    if np.any(counts == 0):
        empty = int(np.argmin(counts))
        raise ValueError(
            f"block {empty} of {nblocks} holds no sample: too many blocks for {len(t)} samples"
        )
    return index


def block_means(times, values, nblocks: int) -> np.ndarray:
    """Each block's mean of ``values`` (k,) or (k, m) sampled at ``times`` (k,), s: an
    array (nblocks,) or (nblocks, m). The plain mean of the block's samples, which is the
    block's time average for evenly spaced samples. Blocks as :func:`block_index`."""
    v = np.asarray(values, dtype=float)
    index = block_index(times, nblocks)
    if len(v) != len(index):
        raise ValueError(f"{len(v)} values for {len(index)} times")
    return np.stack([v[index == b].mean(axis=0) for b in range(nblocks)])


def block_slopes(times, values, nblocks: int) -> np.ndarray:
    """Each block's least-squares slope of ``values`` (k,) against ``times`` (k,), s: an
    array (nblocks,) in value units per second — for an unwrapped angle (rad), the block's
    rate (rad/s), as :mod:`vibrobowl.metrics.circulation` fits the window's. The angle
    must be unwrapped already (a 2π jump is a lap, not a slope). Blocks as
    :func:`block_index`; each needs two distinct times.

    slope = Σ(t − t̄)(y − ȳ) / Σ(t − t̄)² over the block's samples.
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(values, dtype=float)
    index = block_index(t, nblocks)
    if y.shape != t.shape:
        raise ValueError(f"values of shape {y.shape} for times of shape {t.shape}")
    slopes = np.empty(nblocks)
    for b in range(nblocks):
        tb, yb = t[index == b], y[index == b]
        dt = tb - tb.mean()
        sxx = float(np.dot(dt, dt))
        if not sxx > 0:
            raise ValueError(f"block {b} of {nblocks} has fewer than two distinct times")
        slopes[b] = float(np.dot(dt, yb - yb.mean())) / sxx
    return slopes


def steady(block_values, tolerance: float, floor: float = 0.0) -> bool:
    """Whether the last two consecutive block values a, b agree:
    |a − b| ≤ max(tolerance·max(|a|, |b|), floor).

    ``tolerance`` is relative (0.05: within 5 % of the larger). ``floor`` (≥ 0, in the
    values' unit) is the absolute difference below which two blocks agree whatever their
    size: for a statistic whose steady value may be zero (the circulation at a separation
    angle that drives none), two noisy values either side of zero never agree relatively,
    so the caller gives the smallest difference that matters for that quantity (its
    resolution, or the run's required accuracy). There is no default drawn from the values
    themselves: any scale taken from the series (its largest value, its spread) is large
    exactly when the series still drifts — [4, 2, 1, 0.5] would pass with a floor of
    tolerance × its mean — so the default 0 is the purely relative test, in which exact
    agreement (0 and 0 included) passes.

    Raises ValueError for fewer than two values, a value that is not finite, or a negative
    tolerance or floor.
    """
    v = _values(block_values, "block values")
    if not (tolerance >= 0 and floor >= 0):
        raise ValueError(f"tolerance ({tolerance}) and floor ({floor}) must be ≥ 0")
    a, b = float(v[-2]), float(v[-1])
    return abs(a - b) <= max(tolerance * max(abs(a), abs(b)), floor)


def jackknife(leave_out) -> float:
    """The block jackknife's standard error of a statistic from its values ``leave_out``
    (nblocks,), each computed from the window less one block:
    √((n − 1)/n · Σ(θ₍ᵢ₎ − θ̄)²). For a statistic linear in the blocks (a mean) it equals
    :func:`block_estimate`'s standard error exactly; for a nonlinear one (a CoV, a
    percentile) each value keeps (n − 1)/n of the window's exposure, where a block's own
    value would show 1/n of it and be biased by that.

    Raises ValueError for fewer than two values or a value that is not finite.
    """
    v = _values(leave_out, "leave-one-out values")
    n = len(v)
    return float(math.sqrt((n - 1) / n * np.sum((v - v.mean()) ** 2)))
