"""FFT lengths of the evaluation's real transforms, without importing scipy.fft.

The evaluation's spectra (:mod:`exo_eval.core.gait`'s autocorrelation,
:mod:`exo_eval.core.metrics`' lagged correlations) are :func:`numpy.fft.rfft` /
:func:`numpy.fft.irfft` of length :func:`next_fast_len_real`. numpy's transforms are the same
pocketfft code as scipy.fft's, with equal bits at these lengths (tested), and importing
scipy.fft also imports scipy.special (about 0.3 s CPU of a command's start-up).
"""

from __future__ import annotations


def next_fast_len_real(target: int) -> int:
    """Return the smallest ``2**a * 3**b * 5**c >= target``, as ``next_fast_len(real=True)``.

    The value of ``scipy.fft.next_fast_len(target, real=True)`` (tested), a length whose real
    FFT is fast (radix 2, 3, 5). Lengths up to 6 are returned as they are.

    :raises ValueError: ``target`` < 1.
    """
    target = int(target)
    if target < 1:
        raise ValueError(f'FFT length must be >= 1, found {target}')
    if target <= 6:
        return target
    best = 1 << (target - 1).bit_length()  # the power of two, always a candidate
    f5 = 1
    while f5 < best:
        f35 = f5
        while f35 < best:
            f = f35
            while f < target:
                f *= 2
            best = min(best, f)
            f35 *= 3
        f5 *= 5
    return best
