"""peaks.find_peaks returns scipy.signal.find_peaks's indices (distance + prominence).

scipy stays the reference: trial-like hip angles (with the arguments gait segmentation passes),
random walks rounded so that plateaus are common, -inf and NaN samples, and inputs of 0-4
samples.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import find_peaks as scipy_find_peaks

from exo_eval.core import gait
from exo_eval.core.peaks import find_peaks


def _scipy(x: np.ndarray, distance: float, prominence: float) -> np.ndarray:
    return scipy_find_peaks(x, distance=distance, prominence=prominence)[0]


def _trial_like(rng: np.random.Generator, n: int) -> np.ndarray:
    t = np.arange(n) / 100.0
    stride_s = rng.uniform(0.9, 1.4)
    x = 0.45 * np.sin(2 * np.pi * t / stride_s) + 0.08 * np.sin(4 * np.pi * t / stride_s + 1.0)
    x += rng.normal(0.0, 0.01, n)
    return np.round(x, 3)  # quantized like a recorded angle: plateaus at the maxima


def _gait_arguments(x: np.ndarray) -> tuple[np.ndarray, int, float]:
    finite = np.isfinite(x)
    period_s = gait.estimate_stride_period_s(x)
    low, high = np.percentile(x[finite], [5, 95])
    distance = max(1, int(gait.MIN_DISTANCE_FRACTION * period_s * 100))
    return (np.where(finite, x, -np.inf), distance,
            gait.MIN_PROMINENCE_FRACTION * max(high - low, 1e-9))


def test_trial_like_signals_with_gait_arguments() -> None:
    rng = np.random.default_rng(0)
    for k in range(60):
        x = _trial_like(rng, int(rng.integers(300, 2500)))
        if k % 3 == 0:
            x[rng.integers(0, x.size, size=x.size // 20)] = np.nan  # dropouts -> -inf
        filled, distance, prominence = _gait_arguments(x)
        expected = _scipy(filled, distance, prominence)
        assert expected.size > 2
        np.testing.assert_array_equal(find_peaks(filled, distance=distance,
                                                 prominence=prominence), expected)


def test_random_signals_with_plateaus_and_infinities() -> None:
    rng = np.random.default_rng(1)
    n_plateau_peaks = 0
    for _ in range(400):
        n = int(rng.integers(3, 400))
        x = np.round(rng.standard_normal(n).cumsum() * rng.choice([1, 2, 5]),
                     int(rng.integers(0, 2)))
        if rng.random() < 0.3:
            x[rng.integers(0, n, size=max(1, n // 10))] = -np.inf
        if rng.random() < 0.1:
            x[rng.integers(0, n, size=max(1, n // 20))] = np.nan
        distance = float(rng.integers(1, 30)) + float(rng.choice([0.0, 0.5]))
        prominence = float(rng.random() * 3)
        expected = _scipy(x, distance, prominence)
        found = find_peaks(x, distance=distance, prominence=prominence)
        assert found.dtype == expected.dtype
        np.testing.assert_array_equal(found, expected)
        n_plateau_peaks += int(np.sum(x[np.minimum(expected + 1, n - 1)] == x[expected]))
    assert n_plateau_peaks > 20  # the plateau midpoint rule was exercised


@pytest.mark.parametrize('x', [[], [1.0], [1.0, 2.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0],
                               [1.0, 1.0, 1.0], [0.0, 2.0, 2.0, 0.0], [-np.inf, 0.0, -np.inf],
                               [np.nan, 1.0, 0.0], [0.0, 1.0, np.nan, 1.0, 0.0]])
@pytest.mark.parametrize('prominence', [0.0, 0.5, 2.0])
def test_short_inputs(x: list[float], prominence: float) -> None:
    x = np.array(x, dtype=np.float64)
    np.testing.assert_array_equal(find_peaks(x, distance=1, prominence=prominence),
                                  _scipy(x, 1, prominence))


def test_distance_below_one_is_refused_like_scipy() -> None:
    x = np.array([0.0, 1.0, 0.0])
    with pytest.raises(ValueError):
        scipy_find_peaks(x, distance=0.5)
    with pytest.raises(ValueError):
        find_peaks(x, distance=0.5, prominence=0.0)
