"""Pure statistics helpers of the benchmarks (no ROS, no torch; unit-tested).

Times are passed in the unit named by the argument (``_ns``, ``_s``); results are floats in the
unit named by the key (``_us``, ``_ms``). Percentiles use numpy's default linear interpolation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def percentile(values: Sequence[float], q: float) -> float:
    """Return the ``q``-th percentile of ``values``, ``q`` in 0..100.

    :raises ValueError: empty ``values`` or ``q`` outside 0..100.
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        raise ValueError('percentile of an empty sequence')
    if not 0.0 <= q <= 100.0:
        raise ValueError(f'percentile q must be in 0..100, found {q}')
    return float(np.percentile(arr, q))


def median(values: Sequence[float]) -> float:
    """Median of ``values``. :raises ValueError: empty ``values``."""
    return percentile(values, 50.0)


def latency_summary_us(latency_ns: Sequence[int]) -> dict[str, float]:
    """p50, p99, mean and count of latencies given in ns, as microseconds.

    :raises ValueError: empty input.
    """
    us = np.asarray(latency_ns, dtype=np.float64) / 1e3
    return {'p50_us': percentile(us, 50.0), 'p99_us': percentile(us, 99.0),
            'mean_us': float(us.mean()), 'n': int(us.size)}


def period_summary_ms(arrival_ns: Sequence[int]) -> dict[str, float]:
    """Statistics of the periods between consecutive arrival times (ns, increasing).

    :returns: mean, standard deviation (population) and p99 of the periods, ms; ``n`` periods.
    :raises ValueError: fewer than 3 arrivals, or arrivals that go backwards.
    """
    t = np.asarray(arrival_ns, dtype=np.float64)
    if t.size < 3:
        raise ValueError(f'need at least 3 arrivals for period statistics, found {t.size}')
    periods_ms = np.diff(t) / 1e6
    if np.any(periods_ms < 0):
        raise ValueError('arrival times must be non-decreasing')
    return {'mean_period_ms': float(periods_ms.mean()),
            'std_period_ms': float(periods_ms.std()),
            'p99_period_ms': percentile(periods_ms, 99.0), 'n': int(periods_ms.size)}


def cpu_percent(cpu_ticks_start: int, cpu_ticks_end: int, wall_s: float,
                ticks_per_s: float) -> float:
    """CPU use over a window: (utime+stime ticks spent) / ticks_per_s / wall_s x 100.

    100 % = one core busy for the whole window.
    :raises ValueError: non-positive ``wall_s`` or ``ticks_per_s``, or ticks going backwards.
    """
    if wall_s <= 0 or ticks_per_s <= 0:
        raise ValueError(f'wall_s and ticks_per_s must be > 0, found {wall_s}, {ticks_per_s}')
    if cpu_ticks_end < cpu_ticks_start:
        raise ValueError(f'cpu ticks went backwards: {cpu_ticks_start} -> {cpu_ticks_end}')
    return 100.0 * (cpu_ticks_end - cpu_ticks_start) / ticks_per_s / wall_s


def parse_proc_stat(text: str) -> dict[str, int]:
    """Fields of a ``/proc/<pid>/stat`` line: pid, ppid, pgrp, session, utime, stime (ticks).

    The command name (field 2) is in parentheses and may hold spaces or parentheses: fields are
    counted after the last ``)``. :raises ValueError: not a stat line.
    """
    close = text.rfind(')')
    if close < 0 or '(' not in text[:close]:
        raise ValueError(f'not a /proc/<pid>/stat line: {text[:60]!r}')
    pid = int(text[:text.index('(')].strip())
    rest = text[close + 1:].split()
    # rest[0] is field 3 (state); field n is rest[n - 3]
    if len(rest) < 13:
        raise ValueError(f'/proc stat line has {len(rest) + 2} fields, expected >= 15')
    return {'pid': pid, 'ppid': int(rest[1]), 'pgrp': int(rest[2]), 'session': int(rest[3]),
            'utime': int(rest[11]), 'stime': int(rest[12])}


def median_of_runs(runs: Sequence[Mapping[str, float]], keys: Sequence[str]
                   ) -> dict[str, float]:
    """Per key, the median over runs (each run a mapping that holds every key).

    :raises ValueError: no runs. :raises KeyError: a run lacks a key.
    """
    if not runs:
        raise ValueError('median_of_runs needs at least one run')
    return {key: median([float(run[key]) for run in runs]) for key in keys}


def max_passing(results: Sequence[tuple[float, bool]]) -> float | None:
    """Largest value that passed, counting only values below the first failure.

    ``results`` are (value, passed) in increasing value order, e.g. replay rates with "no
    message lost"; a pass above a failure does not count (the search stops at the first loss).
    :returns: None when the first value already failed (or no results).
    """
    best = None
    for value, passed in results:
        if not passed:
            break
        best = value
    return best


def ratio(numerator: float, denominator: float) -> float | None:
    """Return numerator / denominator, None when the denominator is not positive."""
    return float(numerator) / float(denominator) if denominator > 0 else None


def min_median_max(values: Sequence[float], digits: int = 3) -> dict[str, float] | None:
    """``{'min', 'median', 'max', 'n'}`` of ``values`` rounded to ``digits``; None if empty."""
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return None
    return {'min': round(min(vals), digits), 'median': round(median(vals), digits),
            'max': round(max(vals), digits), 'n': len(vals)}


def spread(runs: Sequence[Mapping[str, float]], keys: Sequence[str], digits: int = 3
           ) -> dict[str, dict[str, float] | None]:
    """Per key, :func:`min_median_max` over the runs (a run lacking the key is skipped)."""
    return {key: min_median_max([run[key] for run in runs if key in run], digits)
            for key in keys}


def load_range(runs: Sequence[Mapping[str, object]], key: str = 'load_average_1m'
               ) -> dict[str, float] | None:
    """Lowest and highest 1-minute load average recorded under ``key`` (a number or a list)."""
    loads: list[float] = []
    for run in runs:
        value = run.get(key)
        if isinstance(value, (int, float)):
            loads.append(float(value))
        elif isinstance(value, (list, tuple)):
            loads += [float(v) for v in value]
    return {'min': min(loads), 'max': max(loads)} if loads else None
