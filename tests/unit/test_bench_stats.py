"""bench.stats: the pure statistics behind bench/results.json."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from bench import stats  # noqa: E402


def test_percentile_and_median_interpolate_linearly():
    assert stats.median([3.0, 1.0, 2.0]) == 2.0
    assert stats.median([1.0, 2.0, 3.0, 10.0]) == 2.5
    assert stats.percentile(range(101), 99.0) == pytest.approx(99.0)
    assert stats.percentile([5.0], 99.0) == 5.0


@pytest.mark.parametrize('values, q', [([], 50.0), ([1.0], -1.0), ([1.0], 101.0)])
def test_percentile_rejects_bad_input(values, q):
    with pytest.raises(ValueError):
        stats.percentile(values, q)


def test_latency_summary_converts_ns_to_us():
    lat_ns = [1000 * k for k in range(1, 101)]  # 1..100 us
    s = stats.latency_summary_us(lat_ns)
    assert s['p50_us'] == pytest.approx(50.5)
    assert s['p99_us'] == pytest.approx(99.01)
    assert s['mean_us'] == pytest.approx(50.5)
    assert s['n'] == 100


def test_period_summary_of_a_jittered_100hz_stream():
    rng = np.random.default_rng(0)
    t_ns = np.cumsum(10_000_000 + rng.normal(0, 200_000, 1001)).astype(np.int64)
    s = stats.period_summary_ms(t_ns)
    assert s['n'] == 1000
    assert s['mean_period_ms'] == pytest.approx(10.0, abs=0.02)
    assert s['std_period_ms'] == pytest.approx(0.2, abs=0.02)
    assert 10.3 < s['p99_period_ms'] < 10.7


def test_period_summary_p99_sees_rare_outliers_that_the_mean_hides():
    periods_ms = np.full(200, 10.0)
    periods_ms[[20, 70, 120, 170]] = 40.0  # 2 % of the periods: 30 ms late
    t_ns = np.concatenate([[0], np.cumsum(periods_ms * 1e6)]).astype(np.int64)
    s = stats.period_summary_ms(t_ns)
    assert s['mean_period_ms'] == pytest.approx(10.6, abs=1e-6)
    assert s['p99_period_ms'] == pytest.approx(40.0)


@pytest.mark.parametrize('arrivals', [[0, 1], [0, 10, 5]])
def test_period_summary_rejects_short_or_backward_input(arrivals):
    with pytest.raises(ValueError):
        stats.period_summary_ms(arrivals)


def test_cpu_percent():
    assert stats.cpu_percent(100, 150, 5.0, 100.0) == pytest.approx(10.0)
    assert stats.cpu_percent(0, 0, 1.0, 100.0) == 0.0
    with pytest.raises(ValueError):
        stats.cpu_percent(10, 5, 1.0, 100.0)
    with pytest.raises(ValueError):
        stats.cpu_percent(0, 5, 0.0, 100.0)


def test_parse_proc_stat_handles_spaces_and_parentheses_in_the_name():
    line = ('4242 (python (x) y) S 1 4240 4240 0 -1 4194560 2000 0 0 0 '
            '731 52 0 0 20 0 3 0 1000 100000 2000 18446744073709551615')
    f = stats.parse_proc_stat(line)
    assert f == {'pid': 4242, 'ppid': 1, 'pgrp': 4240, 'session': 4240, 'utime': 731,
                 'stime': 52}


def test_parse_proc_stat_reads_this_process():
    f = stats.parse_proc_stat(Path(f'/proc/{os.getpid()}/stat').read_text())
    assert f['pid'] == os.getpid()
    assert f['pgrp'] == os.getpgrp()
    assert f['utime'] >= 0


def test_parse_proc_stat_rejects_garbage():
    with pytest.raises(ValueError):
        stats.parse_proc_stat('not a stat line')


def test_median_of_runs_and_ratio():
    runs = [{'a': 1.0, 'b': 10.0}, {'a': 3.0, 'b': 30.0}, {'a': 2.0, 'b': 5.0}]
    assert stats.median_of_runs(runs, ('a', 'b')) == {'a': 2.0, 'b': 10.0}
    with pytest.raises(ValueError):
        stats.median_of_runs([], ('a',))
    assert stats.ratio(3.0, 2.0) == 1.5
    assert stats.ratio(3.0, 0.0) is None


def test_max_passing_stops_at_the_first_failure():
    assert stats.max_passing([(5, True), (10, True), (20, False), (40, True)]) == 10
    assert stats.max_passing([(5, False), (10, True)]) is None
    assert stats.max_passing([(5, True), (10, True)]) == 10
    assert stats.max_passing([]) is None


def test_results_table_marks_skipped_figures_and_keeps_measured_ones():
    from bench import run
    results = {'environment': {'cpu_count': 2}, 'inference_us': {
        'torch_eager': 80.0, 'torchscript': 34.0, 'numpy': 10.0},
        'inference_max_abs_diff': 1e-17, 'replay_max_rate': None,
        'skipped': {'replay_max_rate': 'exo_eval.ros.replay_node not available'}}
    table = run.markdown(results)
    replay_row = next(line for line in table.splitlines() if 'max loss-free rate' in line)
    assert '| n/a |' in replay_row
    assert 'not measured: exo_eval.ros.replay_node not available' in replay_row
    numpy_row = next(line for line in table.splitlines() if 'numpy' in line)
    assert '10.0 us' in numpy_row


def test_only_accepts_benchmark_names_and_result_keys_in_run_order():
    from bench import run
    assert run.resolve(['paper_study_s', 'inference_us']) == ['inference', 'offline']
    assert run.resolve(['timer']) == ['timer']
    with pytest.raises(SystemExit):
        run.resolve(['no_such_figure'])


def test_min_median_max_spread_and_load_range():
    expected = {'min': 1.0, 'median': 2.5, 'max': 10.0, 'n': 4}
    assert stats.min_median_max([3.0, 1.0, 2.0, 10.0]) == expected
    assert stats.min_median_max([]) is None
    runs = [{'a': 1.0, 'load_average_1m': [0.5, 0.7]}, {'a': 3.0, 'load_average_1m': 2.25},
            {'b': 9.0}]
    assert stats.spread(runs, ['a', 'b']) == {
        'a': {'min': 1.0, 'median': 2.0, 'max': 3.0, 'n': 2},
        'b': {'min': 9.0, 'median': 9.0, 'max': 9.0, 'n': 1}}
    assert stats.load_range(runs) == {'min': 0.5, 'max': 2.25}
    assert stats.load_range([{}]) is None
