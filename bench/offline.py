"""Offline evaluation speed: ``exo-eval evaluate`` on a paper-sized synthetic study.

Study: 9 subjects x the paper's 9 conditions x 20 s at 100 Hz (81 trials, 162 000 samples),
synthetic gait-like data (:func:`exo_eval.core.synthetic.synthetic_trial`) written as trial bags
with :func:`exo_eval.core.bags.write_trial`; models: untrained networks saved under the five
contract names (speed does not depend on the weights).

- ``offline_samples_per_s``: sample evaluations (trial x delay x sample) per second of inference
  plus metrics, from :func:`exo_eval.core.evaluate.evaluate_trials` on the in-memory trials with
  the CLI's default torque delays and no profiles; one untimed warm-up run (first-call costs:
  FFT plans, BLAS buffers), then the median over repeats (wall time; the detail also gives
  samples per process CPU second, less sensitive to a shared machine, and the 1-minute load
  average before and after the timed runs).
  ``python -m bench.evaluate_throughput`` measures the same path (best of repeats).
- ``paper_study_s``: wall time of the command ``exo-eval evaluate --bags DIR --models DIR
  --no-figures --quiet --out DIR`` on the 81 bags (process start, bag reading, inference, metrics
  and the written tables); median over repeats. The same command with figures is timed once.
  The detail also gives the CPU time of a process that only imports what the command imports
  before it reads a bag (``paper_study_import_cpu_s_runs``: interpreter, parser, numpy,
  safetensors; neither torch nor scipy), the part of ``paper_study_s`` that no change inside the
  evaluation can shorten.
"""

from __future__ import annotations

import cProfile
import os
import pstats
import resource
import subprocess
import tempfile
import time
from pathlib import Path

from bench.common import progress, save_test_model, Skip
from bench.stats import median

SUBJECTS = 9
TRIAL_S = 20.0
REPEATS = 3
#: Timed in-process runs (each about 0.3-0.6 s; a median of more runs is steadier when shared).
INPROCESS_REPEATS = 7
TARGET_SAMPLES_PER_S = 5e6
TARGET_PAPER_STUDY_S = 3.0
#: What ``exo-eval evaluate`` imports before reading a bag: its parser and its run's modules.
IMPORT_PROBE = ('import exo_eval.cli as cli; cli.build_parser(); import exo_eval.core.bags, '
                'exo_eval.core.document, exo_eval.core.evaluate, exo_eval.core.report')
DEFAULT_DELAYS_S = (0.0, 0.05, 0.1, 0.15)


def _require() -> None:
    try:
        from exo_eval.core.bags import write_trial  # noqa: F401
        from exo_eval.core.evaluate import evaluate_trials  # noqa: F401
        from exo_eval.core.synthetic import paper_conditions, synthetic_trial  # noqa: F401
        import exo_eval.cli_evaluate  # noqa: F401
    except ImportError as exc:
        raise Skip(f'offline evaluation not available: {exc}') from exc


def make_study(work: Path):
    """Write models and bags of the study under ``work``; returns (trials, bags_dir, models)."""
    from exo_controller.core.model_io import MODEL_NAMES
    from exo_eval.core.bags import write_trial
    from exo_eval.core.synthetic import paper_conditions, synthetic_trial
    models = work / 'models'
    for k, (terrain, name) in enumerate(MODEL_NAMES.items()):
        save_test_model(models / name, seed=100 + k, name=name, terrain=terrain)
    trials = []
    bags = work / 'bags'
    for s in range(SUBJECTS):
        for c, (speed, slope) in enumerate(paper_conditions()):
            trial = synthetic_trial(f'SYN{s + 1:02d}', speed, slope, duration_s=TRIAL_S,
                                    mass_kg=60.0 + 2.0 * s, seed=100 * s + c)
            write_trial(trial, bags / trial.subject / trial.condition)
            trials.append(trial)
    return trials, bags, models


def run(repeats: int = REPEATS) -> dict:
    """Time offline evaluation; returns ``offline_samples_per_s`` and ``paper_study_s``."""
    _require()
    from exo_eval.core.evaluate import evaluate_trials
    work = Path(tempfile.mkdtemp(prefix='bench_offline_'))
    t0 = time.monotonic()
    trials, bags, models = make_study(work)
    progress(f'offline: wrote {len(trials)} bags of {TRIAL_S:g} s in '
             f'{time.monotonic() - t0:.1f} s')
    rates, cpu_rates, n_evals = [], [], 0
    evaluate_trials(trials, models_dir=models, delays_s=DEFAULT_DELAYS_S, with_profiles=False)
    load_before = os.getloadavg()[0]
    inprocess_repeats = max(repeats, INPROCESS_REPEATS)
    for r in range(inprocess_repeats):
        cpu0 = time.process_time()
        result = evaluate_trials(trials, models_dir=models, delays_s=DEFAULT_DELAYS_S,
                                 with_profiles=False)
        cpu_rates.append(result.n_sample_evaluations / (time.process_time() - cpu0))
        rates.append(result.samples_per_s)
        n_evals = result.n_sample_evaluations
        progress(f'offline in-process {r + 1}/{inprocess_repeats}: '
                 f'{result.samples_per_s:,.0f} samples/s '
                 f'({n_evals} sample evaluations in {result.compute_s:.2f} s)')
    load_after = os.getloadavg()[0]
    read_s, profile = _read_and_profile(trials, bags, models)
    progress(f'offline: reading the {len(trials)} bags took {read_s:.1f} s')
    walls: list[float] = []
    cli_cpu: list[float] = []
    load_cli_before = os.getloadavg()[0]
    command = ['exo-eval', 'evaluate', '--bags', str(bags), '--models', str(models),
               '--no-figures', '--quiet']
    for r in range(repeats):
        walls.append(_timed(command + ['--out', str(work / f'out_{r}')], cli_cpu))
        progress(f'offline CLI {r + 1}/{repeats}: {walls[-1]:.1f} s wall, {cli_cpu[-1]:.1f} s '
                 f'CPU')
    load_cli_after = os.getloadavg()[0]
    import_walls: list[float] = []
    import_cpu: list[float] = []
    for _ in range(repeats):
        import_walls.append(_timed(['python3', '-c', IMPORT_PROBE], import_cpu))
    progress(f'offline: the command\'s imports alone: {median(import_cpu):.2f} s CPU median')
    with_figures = _timed(command[:-2] + ['--quiet', '--out', str(work / 'out_figures')])
    progress(f'offline CLI with figures: {with_figures:.1f} s')
    sps = median(rates)
    return {'offline_samples_per_s': round(sps),
            'paper_study_s': round(median(walls), 2),
            'offline_detail': {
                'target_samples_per_s': TARGET_SAMPLES_PER_S,
                'meets_target': sps >= TARGET_SAMPLES_PER_S,
                'trials': len(trials), 'trial_s': TRIAL_S, 'delays_s': list(DEFAULT_DELAYS_S),
                'sample_evaluations_per_run': n_evals,
                'samples_per_s_runs': [round(x) for x in rates],
                'samples_per_cpu_s_median': round(median(cpu_rates)),
                'warmup_runs': 1,
                'load_average_1m_timed_runs': [round(load_before, 2), round(load_after, 2)],
                'paper_study_command': ' '.join(command[:2]) + ' --bags BAGS --models MODELS '
                                                               '--no-figures --quiet --out OUT',
                'target_paper_study_s': TARGET_PAPER_STUDY_S,
                'meets_paper_study_target': median(walls) <= TARGET_PAPER_STUDY_S,
                'paper_study_s_runs': [round(w, 2) for w in walls],
                'paper_study_cpu_s_runs': [round(c, 2) for c in cli_cpu],
                'load_average_1m_cli_runs': [round(load_cli_before, 2),
                                             round(load_cli_after, 2)],
                'paper_study_import_s_runs': [round(w, 2) for w in import_walls],
                'paper_study_import_cpu_s_runs': [round(c, 2) for c in import_cpu],
                'paper_study_with_figures_s': round(with_figures, 2),
                'read_all_bags_s': round(read_s, 2),
                'profile_top_cumulative': profile}}


def _read_and_profile(trials, bags: Path, models: Path) -> tuple[float, list[dict]]:
    """Wall time of read_trial over every bag; cProfile of one evaluate_trials run."""
    from exo_eval.core.bags import find_bags, read_trial
    from exo_eval.core.evaluate import evaluate_trials
    t0 = time.perf_counter()
    for bag in find_bags(bags):
        read_trial(bag)
    read_s = time.perf_counter() - t0
    profiler = cProfile.Profile()
    profiler.enable()
    evaluate_trials(trials, models_dir=models, delays_s=DEFAULT_DELAYS_S, with_profiles=False)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total = max(v[3] for v in stats.values())
    rows = sorted(stats.items(), key=lambda kv: kv[1][3], reverse=True)[:16]
    return read_s, [{'function': f'{Path(file).name}:{line}({func})',
                     'share_of_evaluate': round(v[3] / total, 3)}
                    for (file, line, func), v in rows]


def _timed(command: list[str], cpu_s: list[float] | None = None) -> float:
    """Wall time of ``command``, s; appends its CPU time (user + system, s) to ``cpu_s``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.run(command, capture_output=True, text=True)
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if cpu_s is not None:
        cpu_s.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    if proc.returncode != 0:
        raise RuntimeError(f'{" ".join(command)} exited {proc.returncode}: '
                           f'{proc.stderr.strip()[-400:]}')
    return wall
