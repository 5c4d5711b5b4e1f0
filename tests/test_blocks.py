"""Block statistics (vibrobowl.metrics.blocks) against series of known variance: iid normal
samples, an AR(1) series of known autocorrelation time, linear drifts."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from vibrobowl.metrics.blocks import (
    block_estimate,
    block_index,
    block_means,
    block_slopes,
    jackknife,
    steady,
)

REPEATS = 200  # seeded repeats of each synthetic series


def test_block_estimate_is_the_mean_and_its_standard_error():
    est = block_estimate([1.0, 2.0, 3.0, 4.0])
    # std of 1..4 with ddof = 1 is √(5/3); over √4
    assert est.mean == 2.5 and est.nblocks == 4
    assert est.stderr == pytest.approx(math.sqrt(5.0 / 3.0) / 2.0, rel=1e-15)


def test_jackknife_of_a_mean_is_the_batch_means_error():
    """For the window's mean of equal blocks, leaving block i out gives (n·x̄ − x_i)/(n − 1):
    the jackknife's error is then std(x, ddof=1)/√n exactly (the identity to round-off)."""
    x = np.random.default_rng(3).normal(2.0, 0.7, 12)
    n = len(x)
    leave_out = (x.sum() - x) / (n - 1)
    assert jackknife(leave_out) == pytest.approx(block_estimate(x).stderr, rel=1e-12)


def test_jackknife_of_a_ratio_on_iid_blocks():
    """A nonlinear statistic: the ratio of two block sums, blocks iid with known moments.
    The delta method gives Var(Σa/Σb) ≈ (μa/μb)²/n·(σa²/μa² + σb²/μb²) for independent a, b;
    the mean squared jackknife error over 200 repeats is within 10 % of it."""
    rng = np.random.default_rng(4)
    n, mu_a, mu_b, s_a, s_b = 16, 3.0, 5.0, 0.6, 0.5
    errors = []
    for _ in range(REPEATS):
        a, b = rng.normal(mu_a, s_a, n), rng.normal(mu_b, s_b, n)
        errors.append(jackknife((a.sum() - a) / (b.sum() - b)) ** 2)
    expected = (mu_a / mu_b) ** 2 / n * ((s_a / mu_a) ** 2 + (s_b / mu_b) ** 2)
    assert np.mean(errors) == pytest.approx(expected, rel=0.10)


def _stderr2(series: np.ndarray, nblocks: int) -> np.ndarray:
    """Squared standard error of each row's mean from ``nblocks`` block means."""
    t = np.arange(series.shape[1], dtype=float)
    return np.array([block_estimate(block_means(t, row, nblocks)).stderr ** 2 for row in series])


def test_iid_normal_stderr_matches_sigma_over_root_n():
    """σ = 2.5, n = 4096 samples in 16 blocks: the squared standard error is unbiased for
    σ²/n; its relative spread per repeat is √(2/15) ≈ 0.37, so the mean over 200 repeats has
    a spread of 2.6 % and 10 % is ~4 of those."""
    sigma, n, nblocks = 2.5, 4096, 16
    x = np.random.default_rng(1).normal(0.0, sigma, (REPEATS, n))
    ratio = _stderr2(x, nblocks).mean() / (sigma**2 / n)
    assert ratio == pytest.approx(1.0, rel=0.10)


def _ar1(phi: float, n: int, seed: int) -> np.ndarray:
    """REPEATS stationary AR(1) series x_t = φ·x_{t−1} + ε_t, ε ~ N(0, 1): var 1/(1 − φ²)."""
    rng = np.random.default_rng(seed)
    eps = rng.normal(0.0, 1.0, (REPEATS, n))
    start = rng.normal(0.0, 1.0 / math.sqrt(1.0 - phi**2), (REPEATS, 1))  # stationary x_{-1}
    return lfilter([1.0], [1.0, -phi], eps, axis=1, zi=phi * start)[0]


def _ar1_var_of_mean(phi: float, n: int) -> float:
    """Var(x̄) of n samples of the AR(1) exactly: σ_x²/n·[1 + 2·Σ_{k<n} (1 − k/n)·φ^k]."""
    k = np.arange(1, n)
    return (1.0 / (1.0 - phi**2)) / n * (1.0 + 2.0 * np.sum((1.0 - k / n) * phi**k))


def test_ar1_blocks_longer_than_the_correlation_time_recover_the_variance_of_the_mean():
    """φ = 0.9: integrated autocorrelation time τ = (1 + φ)/(1 − φ) = 19 samples, so the
    naive σ²/n is 19 times too small. 16 blocks of 2048 samples (≈ 108 τ) recover the exact
    Var(x̄) within 10 % (the batch-means bias is of order τ/2048 ≈ 1 %, the spread of the
    mean over 200 repeats 2.6 %); blocks of 8 samples (< τ) fall short by more than half."""
    phi, n = 0.9, 2**15
    x = _ar1(phi, n, seed=2)
    exact = _ar1_var_of_mean(phi, n)
    tau = (1.0 + phi) / (1.0 - phi)
    assert exact * n * (1.0 - phi**2) == pytest.approx(tau, rel=1e-2)  # the formula's limit
    long_blocks = _stderr2(x, 16).mean() / exact
    assert long_blocks == pytest.approx(1.0, rel=0.10)
    short_blocks = _stderr2(x[:20], n // 8).mean() / exact
    assert short_blocks < 0.5


def test_block_means_of_a_linear_series():
    """1000 samples 0.01 s apart in 4 blocks: 250 samples each (edges at 0, 2.4975, …), so
    block j's mean of a·t + b is a·0.01·(250·j + 124.5) + b."""
    t = 0.01 * np.arange(1000)
    a, b = 3.7, -1.2
    assert np.bincount(block_index(t, 4)).tolist() == [250] * 4
    expected = a * 0.01 * (250 * np.arange(4) + 124.5) + b
    np.testing.assert_allclose(block_means(t, a * t + b, 4), expected, rtol=1e-12)
    # (k, m) values: one mean per column
    two = block_means(t, np.column_stack([t, 2 * t]), 4)
    np.testing.assert_allclose(two[:, 1], 2 * two[:, 0], rtol=1e-15)


def test_block_slopes_of_a_linear_drift_are_exact():
    t = np.linspace(2.0, 7.0, 1201)
    omega = -1.73  # rad/s, an unwrapped angle advancing steadily
    slopes = block_slopes(t, 0.4 + omega * t, 6)
    np.testing.assert_allclose(slopes, omega, rtol=1e-12)
    assert block_estimate(slopes).stderr < 1e-12


def test_block_slopes_of_a_piecewise_drift_see_each_block():
    """A continuous drift whose rate changes at the block edges: each block's own rate (the
    sample on an edge lies on both lines, so its block does not matter)."""
    t = np.linspace(0.0, 4.0, 401)
    rates = np.array([1.0, -2.0, 0.5, 3.0])
    y = np.concatenate([[0.0], np.cumsum(rates[np.minimum((t[1:] - 1e-9).astype(int), 3)])])
    y *= t[1] - t[0]
    np.testing.assert_allclose(block_slopes(t, y, 4), rates, rtol=1e-12)


@pytest.mark.parametrize(
    "values,tolerance,floor,expected",
    [
        ([5.0, 1.00, 1.04], 0.05, 0.0, True),  # 0.04 ≤ 0.05·1.04
        ([5.0, 1.00, 1.06], 0.05, 0.0, False),  # 0.06 > 0.053: only the last two count
        ([1.0, -1.0, 1.0], 0.05, 0.0, False),
        ([0.0, 0.0], 0.05, 0.0, True),  # exact agreement at zero
        ([0.3, 1e-4, -1e-4], 0.05, 0.0, False),  # noise about zero: relative never passes
        ([0.3, 1e-4, -1e-4], 0.05, 1e-3, True),  # … the floor lets it
        ([4.0, 2.0, 1.0, 0.5], 0.05, 0.0, False),  # a decay still halving
    ],
)
def test_steady_compares_the_last_two_blocks(values, tolerance, floor, expected):
    assert steady(values, tolerance, floor) is expected


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: block_estimate([1.0]), "at least 2"),
        (lambda: block_estimate([1.0, math.nan]), "finite"),
        (lambda: block_index([0.0, 1.0, 2.0], 0), "nblocks"),
        (lambda: block_index([0.0, 2.0, 1.0], 2), "non-decreasing"),
        (lambda: block_index([1.0, 1.0], 2), "non-zero length"),
        (lambda: block_index([0.0, 0.1, 1.0], 3), "block 1 of 3 holds no sample"),
        (lambda: block_means([0.0, 1.0], [1.0, 2.0, 3.0], 1), "3 values for 2 times"),
        (lambda: block_slopes([0.0, 1.0, 1.5, 2.0], [0.0] * 4, 2), "block 0 of 2 has fewer"),
        (lambda: steady([1.0, 1.0], -0.1), "must be ≥ 0"),
    ],
)
def test_bad_input_is_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call()
