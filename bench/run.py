"""``python -m bench.run`` (``make bench``): run the benchmarks, write results.json and results.md.

::

    python -m bench.run                      # everything (about 6-8 min on 2 busy cores)
    python -m bench.run --only node_latency  # one benchmark (or a result key), merged into the
                                             # existing results.json
    python -m bench.run --list

A benchmark whose piece is missing (module not importable, no trained policy) records its
figures as ``null`` and the reason under ``skipped``; one that fails records ``null`` and the
error under ``failed`` (exit code 1). Progress goes to stderr; the last line is a summary.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

from bench.common import progress, REPO_ROOT, Skip

RESULTS_JSON = REPO_ROOT / 'bench' / 'results.json'
RESULTS_MD = REPO_ROOT / 'bench' / 'results.md'
FORMAT_VERSION = 1


def _inference():
    from bench import inference
    return inference.run()


def _node_latency():
    from bench import node_latency
    result = node_latency.run()
    result.update(node_latency.timed_callback())
    result.update(node_latency.profile_callback())
    return result


def _timer():
    from bench import timer_mode
    return timer_mode.run()


def _controller_step():
    from bench import controller_step
    return controller_step.run()


def _replay():
    from bench import node_latency, replay_rate
    result = replay_rate.run()
    best = result['replay_max_rate']
    if best is None or best < replay_rate.TARGET:
        # where the loss comes from: the same message rate into ecn_node and into the relay
        result['replay_detail']['flood_500hz'] = node_latency.flood(500.0)
    return result


def _offline():
    from bench import offline
    return offline.run()


def _sim():
    from bench import sim
    return sim.run()


def _sim_myoleg():
    from bench import sim_myoleg
    return sim_myoleg.run()


def _training():
    from bench import training
    return training.run()


#: name -> (function, the headline result keys it fills), in run order.
BENCHMARKS = {
    'inference': (_inference, ('inference_us', 'inference_max_abs_diff')),
    'node_latency': (_node_latency, ('node_latency',)),
    'timer': (_timer, ('timer',)),
    'controller_step': (_controller_step, ('controller_step_us',)),
    'replay_max_rate': (_replay, ('replay_max_rate',)),
    'offline': (_offline, ('offline_samples_per_s', 'paper_study_s')),
    'sim': (_sim, ('sim_real_time_factor',)),
    'sim_myoleg': (_sim_myoleg, ('sim_myoleg_real_time_factor',)),
    'training': (_training, ('training_steps_per_s', 'training_steps_per_s_myoleg')),
}


def resolve(names: list[str]) -> list[str]:
    """Benchmark names for ``--only`` values (benchmark names or headline result keys).

    :raises SystemExit: an unknown name.
    """
    chosen = []
    for name in names:
        match = [b for b, (_, keys) in BENCHMARKS.items() if name == b or name in keys]
        if not match:
            known = sorted(set(BENCHMARKS) | {k for _, ks in BENCHMARKS.values() for k in ks})
            raise SystemExit(f'bench.run: unknown benchmark {name!r}; known: {known}')
        chosen += [m for m in match if m not in chosen]
    return [b for b in BENCHMARKS if b in chosen]


def environment() -> dict:
    """Where the figures were measured."""
    import numpy
    try:
        import torch
        torch_version = torch.__version__
    except ImportError:
        torch_version = None
    try:
        commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=REPO_ROOT,
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = None
    cpu = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {'cpu_count': os.cpu_count(), 'cpu_model': cpu,
            'load_average_1m_at_start': round(os.getloadavg()[0], 2),
            'python': platform.python_version(), 'numpy': numpy.__version__,
            'torch': torch_version, 'rmw': os.environ.get('RMW_IMPLEMENTATION',
                                                          'rmw_fastrtps_cpp (default)'),
            'git_commit': commit, 'date_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ',
                                                            time.gmtime())}


def run_benchmarks(names: list[str], results: dict) -> dict:
    """Run ``names`` in order, updating ``results`` in place; returns it."""
    for section in ('skipped', 'failed', 'measured'):
        results.setdefault(section, {})
    for name in names:
        func, keys = BENCHMARKS[name]
        progress(f'== {name}')
        t0 = time.monotonic()
        for key in keys:
            results['skipped'].pop(key, None)
            results['failed'].pop(key, None)
        try:
            figures = func()
        except Skip as skip:
            figures = {**{k: None for k in keys}, **skip.partial}
            for key in keys:
                results['skipped'][key] = skip.reason
            progress(f'{name}: skipped: {skip.reason}')
        except Exception as exc:  # a broken benchmark must not hide the others' figures
            figures = {k: None for k in keys}
            reason = f'{type(exc).__name__}: {exc}'
            for key in keys:
                results['failed'][key] = reason
            progress(f'{name}: FAILED: {reason}')
            traceback.print_exc()
        results.update(figures)
        results['measured'][name] = {'date_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ',
                                                               time.gmtime()),
                                     'wall_s': round(time.monotonic() - t0, 1),
                                     'git_commit': results['environment'].get('git_commit'),
                                     'load_average_1m': round(os.getloadavg()[0], 2)}
        progress(f'{name}: done in {time.monotonic() - t0:.0f} s')
    return results


def _fmt(value, unit: str = '', digits: int = 1) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, float) and abs(value) >= 1e5:
        return f'{value:,.0f}{unit}'
    if isinstance(value, (int,)) and not isinstance(value, bool) and abs(value) >= 1e4:
        return f'{value:,}{unit}'
    return f'{value:.{digits}f}{unit}' if isinstance(value, float) else f'{value}{unit}'


def markdown(results: dict) -> str:
    """Render the README table of ``results``."""
    env = results.get('environment', {})
    inf = results.get('inference_us') or {}
    lat = results.get('node_latency') or {}
    tim = results.get('timer') or {}
    train = results.get('training_steps_per_s') or {}
    train_myo = results.get('training_steps_per_s_myoleg') or {}
    myo_sim = results.get('sim_myoleg_detail') or {}
    step = results.get('controller_step_us') or {}
    skipped = {**results.get('skipped', {}), **results.get('failed', {})}

    def note(key: str, text: str = '') -> str:
        return f'not measured: {skipped[key]}' if key in skipped else text

    diff = results.get('inference_max_abs_diff')
    inf_spread = results.get('inference_spread_us') or {}
    inf_load = _load_cell(results.get('inference_load_average_1m'))
    lat_spread = lat.get('spread') or {}
    lat_load = _load_cell(lat.get('load_average_1m'))
    tim_spread = tim.get('spread') or {}
    tim_load = _load_cell(tim.get('load_average_1m'))
    off = results.get('offline_detail') or {}
    sim = results.get('sim_detail') or {}
    rows = [
        ('ECN inference, torch eager', _fmt(inf.get('torch_eager'), ' us'), '',
         note('inference_us', 'single sample, 1 thread, float64'),
         _mmm(inf_spread.get('torch_eager'), ' us', 1), inf_load),
        ('ECN inference, TorchScript', _fmt(inf.get('torchscript'), ' us'), '',
         note('inference_us', 'trace + freeze + optimize_for_inference'),
         _mmm(inf_spread.get('torchscript'), ' us', 1), inf_load),
        ('ECN inference, numpy (used by ecn_node)', _fmt(inf.get('numpy'), ' us'),
         'fastest', note('inference_us', f'max abs diff {diff:.1e}' if diff is not None
                         else ''), _mmm(inf_spread.get('numpy'), ' us', 1), inf_load),
        ('ecn_node round trip p50 / p99',
         f"{_fmt(lat.get('ecn_p50_us'), ' us', 0)} / {_fmt(lat.get('ecn_p99_us'), ' us', 0)}",
         'p99 <= 2000 us', note('node_latency', 'message mode, probe -> node -> probe, 100 Hz, '
                                'EventsExecutor'),
         _mmm2(lat_spread, 'ecn_p50_us', 'ecn_p99_us', ' us'), lat_load),
        ('ecn_node single-threaded executor p50 / p99',
         f"{_fmt(lat.get('ecn_single_p50_us'), ' us', 0)} / "
         f"{_fmt(lat.get('ecn_single_p99_us'), ' us', 0)}", '',
         note('node_latency', 'EXO_ROS_EXECUTOR=single, same run: the executor before'),
         _mmm2(lat_spread, 'ecn_single_p50_us', 'ecn_single_p99_us', ' us'), lat_load),
        ('bare relay round trip p50 / p99',
         f"{_fmt(lat.get('relay_p50_us'), ' us', 0)} / "
         f"{_fmt(lat.get('relay_p99_us'), ' us', 0)}",
         '', note('node_latency', 'same run, interleaved; single-threaded rclpy.spin'),
         _mmm2(lat_spread, 'relay_p50_us', 'relay_p99_us', ' us'), lat_load),
        ('ecn_node / relay, p50', _fmt(lat.get('ratio_p50'), '', 2), '<= 1.0',
         note('node_latency', f"single-threaded ecn_node / relay: "
                              f"{_fmt(lat.get('ratio_single_p50'), '', 2)}"),
         _mmm(lat_spread.get('ratio_p50'), '', 2), lat_load),
        ('timer mode period mean / std / p99',
         f"{_fmt(tim.get('mean_period_ms'), '', 2)} / {_fmt(tim.get('std_period_ms'), '', 2)}"
         f" / {_fmt(tim.get('p99_period_ms'), ' ms', 2)}",
         'p99 <= 10.5 ms', note('timer', _timer_note(tim)),
         _mmm(tim_spread.get('p99_period_ms'), ' ms', 2, 'p99 '), tim_load),
        ('timer mode CPU (ecn_node process)', _fmt(tim.get('cpu_percent'), ' %'), '',
         note('timer', '% of one core'), _mmm(tim_spread.get('cpu_percent'), ' %', 1),
         tim_load),
        ('EcnController.step in ecn_node at 100 Hz, p50 / p99',
         f"{_fmt(step.get('p50'), ' us')} / {_fmt(step.get('p99'), ' us')}", '<= 50 / 150 us',
         note('controller_step_us', _step_note(results)), _step_runs(results),
         _load_cell((results.get('controller_step_detail') or {}).get(
             'load_average_1m_per_run'))),
        ('replay -> ecn_node -> evaluator, max loss-free rate',
         _fmt(results.get('replay_max_rate'), 'x'), '>= 50x',
         note('replay_max_rate', _replay_note(results)), 'one run per rate',
         _load_cell((results.get('replay_detail') or {}).get('load_average_1m'))),
        ('offline evaluate throughput', _fmt(results.get('offline_samples_per_s'),
                                             ' samples/s'), '>= 5,000,000',
         note('offline_samples_per_s', 'inference + metrics, 4 torque delays'),
         _mmm(_runs(off.get('samples_per_s_runs')), '', 0),
         _load_cell(off.get('load_average_1m_timed_runs'))),
        ('paper-sized study (9 x 9 x 20 s), exo-eval evaluate', _fmt(
            results.get('paper_study_s'), ' s'), '<= 3 s', note('paper_study_s', _study_note(off)),
         _mmm(_runs(off.get('paper_study_s_runs')), ' s', 2),
         _load_cell(off.get('load_average_1m_cli_runs'))),
        ('simulation with human policy, real-time factor',
         _fmt(results.get('sim_real_time_factor'), 'x'), '>= 10x',
         note('sim_real_time_factor', 'ECN in the loop'), _mmm(_runs(sim.get('runs')), 'x', 1),
         _load_cell(_measured_load(results, 'sim'))),
        ('MyoLeg simulation (80 muscles, policy + MCN), real-time factor',
         _fmt(results.get('sim_myoleg_real_time_factor'), 'x'), '>= 5x',
         note('sim_myoleg_real_time_factor', _sim_myoleg_note(results)),
         _mmm(_runs(myo_sim.get('runs')), 'x', 1),
         _load_cell(_measured_load(results, 'sim_myoleg'))),
        ('PPO training, 1 / 2 worker processes',
         f"{_fmt(train.get('workers_1'), '', 0)} / {_fmt(train.get('workers_2'), '', 0)} "
         'env steps/s', 'ratio >= 1.7', note('training_steps_per_s', _training_note(results)),
         _training_runs(results), _load_cell(_training_loads(results))),
        ('PPO training, MyoLeg human, 1 / 2 worker processes',
         f"{_fmt(train_myo.get('workers_1'), '', 0)} / "
         f"{_fmt(train_myo.get('workers_2'), '', 0)} env steps/s", '',
         note('training_steps_per_s_myoleg', _training_myoleg_note(results)),
         _training_runs(results, 'myoleg'), _load_cell(_training_loads(results, 'myoleg'))),
    ]
    lines = ['| figure | value | target | notes | runs: min / median / max | load avg (1 min) |',
             '|---|---|---|---|---|---|']
    lines += ['| ' + ' | '.join(tuple(row) + ('',) * (6 - len(row))) + ' |' for row in rows]
    measured = results.get('measured', {})
    commits = sorted({m.get('git_commit') for m in measured.values() if m.get('git_commit')})
    dates = sorted(m['date_utc'] for m in measured.values() if m.get('date_utc'))
    when = (f"commit {', '.join(commits)}, {dates[0]} to {dates[-1]} (per benchmark: "
            "`measured` in results.json)" if len(commits) > 1 or (
                dates and dates[0][:16] != dates[-1][:16]) else
            f"commit {env.get('git_commit')}, {env.get('date_utc')}")
    header = (f"Measured with `make bench` on {env.get('cpu_count')} cores "
              f"({env.get('cpu_model', '')}, shared with other work: load average "
              f"{env.get('load_average_1m_at_start')} at the start of the last run), {when}. "
              'Medians over repeated runs (their min / median / max and the 1-minute load '
              'average during the runs beside each figure: a busy machine shows as a high load '
              'and a wide spread); ratios and before/after pairs from the same run.')
    return header + '\n\n' + '\n'.join(lines) + '\n' + _notes(results)


def _notes(results: dict) -> str:
    """Diagnostic lines under the table (where the time goes), from the detail sections."""
    notes = []
    cb = results.get('ecn_callback_100hz')
    if cb:
        notes.append(f"ecn_node joint_states callback at 100 Hz (timed copy, process): p50 "
                     f"{cb['callback']['p50_us']} us = controller.step "
                     f"{cb['controller_step']['p50_us']} us + message build and publish "
                     f"{cb['publish']['p50_us']} us + name mapping; p99 "
                     f"{cb['callback']['p99_us']} us.")
    flood = (results.get('replay_detail') or {}).get('flood_500hz')
    if flood:
        notes.append(f"{flood['rate_hz']:g} Hz joint_states ({flood['sensor_qos']}, queue "
                     f"{flood['queue_depth']}): ecn_node answered {flood['ecn_replies']} of "
                     f"{flood['sent']}, the relay {flood['relay_replies']} "
                     f"(CPU {(flood.get('cpu_percent') or {}).get('ecn')} % vs "
                     f"{(flood.get('cpu_percent') or {}).get('relay')} % of a core).")
    off = results.get('offline_detail') or {}
    if off.get('profile_top_cumulative'):
        top = ', '.join(f"{row['function']} {row['share_of_evaluate']:.0%}"
                        for row in off['profile_top_cumulative'][2:7])
        notes.append(f"offline: reading the {off.get('trials')} bags takes "
                     f"{off.get('read_all_bags_s')} s of the study's wall time; inside "
                     f'evaluate_trials: {top}.')
    if off.get('samples_per_s_runs'):
        runs = off['samples_per_s_runs']
        load = off.get('load_average_1m_timed_runs') or []
        notes.append(f"offline throughput runs: {min(runs):,.0f} to {max(runs):,.0f} samples/s "
                     f"({len(runs)} timed runs after {off.get('warmup_runs', 0)} warm-up); "
                     f"{off.get('samples_per_cpu_s_median', 0):,.0f} samples per CPU second; "
                     f"load average (1 min) before/after the timed runs: "
                     f"{', '.join(str(v) for v in load) or 'not recorded'}.")
    if not notes:
        return ''
    return '\nNotes:\n\n' + '\n'.join(f'- {n}' for n in notes) + '\n'


def _step_note(results: dict) -> str:
    detail = results.get('controller_step_detail') or {}
    if not detail:
        return ''
    cur, base = detail['current'], detail['baseline']
    loads = detail.get('load_average_1m_per_run') or [0]
    return (f"hot loop {cur['hot']['p50']} us p50 (target <= 15); baseline "
            f"{detail['baseline_commit']} in the same run: {base['in_node_100hz']['p50']} / "
            f"{base['in_node_100hz']['p99']} us in the node, {base['hot']['p50']} us hot; "
            f'load average {min(loads)}-{max(loads)}')


def _study_note(off: dict) -> str:
    """Notes of the paper-sized study row: what is timed, its CPU time, the bag reading."""
    from bench.stats import median
    text = 'wall time, --no-figures'
    cpu = off.get('paper_study_cpu_s_runs')
    if cpu:
        text += f'; CPU (user + system) {median(cpu):.2f} s median'
    if off.get('read_all_bags_s') is not None:
        text += f"; reading the {off.get('trials')} bags {off['read_all_bags_s']} s in-process"
    return text


def _runs(values) -> dict | None:
    """min / median / max of a list of run values (None if there are none)."""
    from bench.stats import min_median_max
    return min_median_max(values or [])


def _mmm(spread: dict | None, unit: str = '', digits: int = 1, prefix: str = '') -> str:
    """``min / median / max unit (n runs)`` of one :func:`bench.stats.min_median_max` dict."""
    if not spread:
        return ''
    return (f"{prefix}{_fmt(float(spread['min']), '', digits)} / "
            f"{_fmt(float(spread['median']), '', digits)} / "
            f"{_fmt(float(spread['max']), unit, digits)} ({spread['n']} runs)")


def _mmm2(spread: dict, key_a: str, key_b: str, unit: str) -> str:
    """Two spreads of one row (e.g. p50 and p99), each as :func:`_mmm`."""
    parts = [_mmm(spread.get(key_a), unit, 0, 'p50 '), _mmm(spread.get(key_b), unit, 0, 'p99 ')]
    return '; '.join(p for p in parts if p)


def _load_cell(load) -> str:
    """``min-max`` of a load range dict or a list of load values ('' if unknown)."""
    if isinstance(load, dict) and load.get('min') is not None:
        low, high = load['min'], load['max']
    elif isinstance(load, (list, tuple)) and load:
        low, high = min(load), max(load)
    elif isinstance(load, (int, float)):
        low = high = load
    else:
        return ''
    return f'{low:.2f}' if low == high else f'{low:.2f}-{high:.2f}'


def _measured_load(results: dict, name: str):
    """Load average recorded when benchmark ``name`` ended (results['measured'])."""
    return ((results.get('measured') or {}).get(name) or {}).get('load_average_1m')


def _timer_note(tim: dict) -> str:
    """How the headline timer node ran, and the other settings' p99 from the same run."""
    normal = tim.get('normal_scheduling') or {}
    single = tim.get('single') or {}
    how = (f"realtime_priority {tim.get('realtime_priority')} (SCHED_FIFO"
           f"{'' if tim.get('realtime_applied') else ': not permitted, ran normally'})"
           if tim.get('realtime_priority') else 'default scheduling')
    text = (f"100 Hz, live input, {how}; p99 as sent "
            f"{_fmt(tim.get('p99_send_period_ms'), ' ms', 2)}")
    if normal:
        text += (f"; default scheduling (realtime_priority 0): p99 "
                 f"{_fmt(normal.get('p99_period_ms'), ' ms', 2)}")
    if single:
        text += f"; single-threaded executor: p99 {_fmt(single.get('p99_period_ms'), ' ms', 2)}"
    return text


def _training_section(results: dict, human: str) -> dict:
    """``training_detail`` (planar) or its ``myoleg`` part."""
    detail = results.get('training_detail') or {}
    return detail if human == 'planar' else (detail.get(human) or {})


def _training_runs(results: dict, human: str = 'planar') -> str:
    runs = _training_section(results, human).get('runs') or {}
    parts = []
    for key in sorted(runs):
        spread = _runs([r.get('steps_per_s') for r in runs[key]])
        if spread:
            parts.append(f"{key}: {_mmm(spread, '', 0)}")
    return '; '.join(parts)


def _training_loads(results: dict, human: str = 'planar') -> list:
    runs = _training_section(results, human).get('runs') or {}
    return [v for rs in runs.values() for r in rs for v in r.get('load_average_1m', [])]


def _step_runs(results: dict) -> str:
    """Per-round in-node p50s of the current step as ``min / median / max``."""
    from bench.stats import min_median_max
    detail = results.get('controller_step_detail') or {}
    rounds = ((detail.get('current') or {}).get('in_node_100hz') or {}).get('p50_per_round')
    return _mmm(min_median_max(rounds or []), ' us', 1, 'p50 ')


def _training_note(results: dict) -> str:
    detail = results.get('training_detail') or {}
    if not detail:
        return ''
    loads = [v for runs in (detail.get('runs') or {}).values() for r in runs
             for v in r.get('load_average_1m', [])]
    return (f"ratio {detail.get('ratio_workers_2_to_1')} ({detail.get('workers_2_rollout')} "
            f"collection with 2 workers / the serial lockstep learner; same mode with 1 worker: "
            f"{detail.get('ratio_same_mode')}); collection + update, planar human, "
            f"{detail.get('n_envs')} envs; load average {min(loads, default=0)}-"
            f"{max(loads, default=0)} during the runs")


def _training_myoleg_note(results: dict) -> str:
    detail = _training_section(results, 'myoleg')
    if not detail:
        return ''
    return (f"ratio {detail.get('ratio_workers_2_to_1')}; rollout-level collection in both, "
            f"{detail.get('timed_rollouts')} timed rollouts per run")


def _sim_myoleg_note(results: dict) -> str:
    detail = results.get('sim_myoleg_detail') or {}
    if not detail:
        return ''
    falls = detail.get('falls_per_run') or []
    return (f"{detail.get('muscles')} muscles, {detail.get('walk_s')} s walks, "
            f"{detail.get('cpu_real_time_factor')}x per CPU second; "
            f"{detail.get('human_controller')}; falls per run {falls}")


def _replay_note(results: dict) -> str:
    detail = results.get('replay_detail') or {}
    tried = detail.get('rates_tried') or []
    default = tried[0].get('executor') if tried else None
    failed = [r for r in tried if not r.get('passed') and r.get('executor') == default]
    text = detail.get('note', '')
    if failed:
        first = failed[0]
        text = (f"first loss at {first['rate']:g}x: {first['lost']} of {detail.get('samples')} "
                f"samples lost ({first['stream_counts'].get('missing_commands')} without a "
                f"command), recorder lost {first['recorder_lost']}")
    by_kind = detail.get('max_rate_by_executor') or {}
    if by_kind:
        text += '; by executor: ' + ', '.join(f"{k} {_fmt(v, 'x')}" for k, v in by_kind.items())
    return text


def summary_line(results: dict, names: list[str], wall_s: float) -> str:
    """One line: what ran, the headline figures, skips and failures."""
    lat = results.get('node_latency') or {}
    inf = results.get('inference_us') or {}
    train = results.get('training_steps_per_s') or {}
    parts = [f"numpy {_fmt(inf.get('numpy'), ' us')}",
             f"ratio_p50 {_fmt(lat.get('ratio_p50'), '', 2)}",
             f"timer {_fmt((results.get('timer') or {}).get('mean_period_ms'), ' ms', 2)}",
             f"replay {_fmt(results.get('replay_max_rate'), 'x')}",
             f"offline {_fmt(results.get('offline_samples_per_s'), '/s')}",
             f"sim {_fmt(results.get('sim_real_time_factor'), 'x')}",
             f"training w1/w2 {_fmt(train.get('workers_1'), '', 0)}/"
             f"{_fmt(train.get('workers_2'), '', 0)}",
             f"myoleg sim {_fmt(results.get('sim_myoleg_real_time_factor'), 'x')}"]
    return (f"bench: {len(names)} benchmark(s) in {wall_s:.0f} s: {', '.join(parts)}; "
            f"{len(results.get('skipped', {}))} skipped, {len(results.get('failed', {}))} failed"
            f' -> {RESULTS_JSON.relative_to(REPO_ROOT)}, {RESULTS_MD.relative_to(REPO_ROOT)}')


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit 1 when a benchmark failed (skips are not failures)."""
    parser = argparse.ArgumentParser(prog='python -m bench.run', description=__doc__.split(
        '\n\n')[0])
    parser.add_argument('--only', action='append', default=[],
                        help='run only this benchmark or result key (repeatable); the other '
                             'figures of results.json are kept')
    parser.add_argument('--list', action='store_true', help='list the benchmarks and exit')
    args = parser.parse_args(argv)
    if args.list:
        for name, (_, keys) in BENCHMARKS.items():
            print(f"{name}: {', '.join(keys)}")
        return 0
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    names = resolve(args.only) if args.only else list(BENCHMARKS)
    results: dict = {}
    if args.only and RESULTS_JSON.is_file():
        results = json.loads(RESULTS_JSON.read_text())
    results['format_version'] = FORMAT_VERSION
    results['environment'] = environment()
    t0 = time.monotonic()
    run_benchmarks(names, results)
    RESULTS_JSON.write_text(json.dumps(results, indent=2, sort_keys=False) + '\n')
    RESULTS_MD.write_text(markdown(results))
    print(summary_line(results, names, time.monotonic() - t0), flush=True)
    return 1 if any(k for k in results.get('failed', {})) else 0


if __name__ == '__main__':
    sys.exit(main())
