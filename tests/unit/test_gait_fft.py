"""The evaluation's FFTs without scipy.fft: lengths and bits equal to scipy.fft's.

:func:`exo_eval.core.fft_length.next_fast_len_real` against ``scipy.fft.next_fast_len(real=True)``
and :func:`numpy.fft.rfft` / :func:`numpy.fft.irfft` against scipy.fft's at the lengths gait's
autocorrelation and the metrics' lagged correlations use (trials of 1-25 s at 100 Hz, lags of
up to 0.2 s), bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import fft as sp_fft

from exo_eval.core.fft_length import next_fast_len_real


def test_lengths_equal_scipys() -> None:
    targets = list(range(1, 20001)) + [65536, 65537, 162001, 999999, 2 ** 20 + 1]
    assert [next_fast_len_real(n) for n in targets] == \
        [sp_fft.next_fast_len(n, real=True) for n in targets]


def test_length_below_one_is_refused() -> None:
    with pytest.raises(ValueError):
        next_fast_len_real(0)


@pytest.mark.parametrize('n_samples', [100, 401, 1013, 2000, 2001, 2500])
def test_transforms_equal_scipys_bit_for_bit(n_samples: int) -> None:
    rng = np.random.default_rng(n_samples)
    x = rng.standard_normal((3, 4, n_samples))
    for nfft in (next_fast_len_real(n_samples + 21), next_fast_len_real(2 * n_samples - 1)):
        spectrum = np.fft.rfft(x, nfft, axis=-1)
        np.testing.assert_array_equal(spectrum, sp_fft.rfft(x, nfft, axis=-1))
        power = spectrum * np.conj(spectrum)
        np.testing.assert_array_equal(np.fft.irfft(power, nfft, axis=-1),
                                      sp_fft.irfft(power, nfft, axis=-1))
