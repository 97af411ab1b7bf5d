"""Throughput of the offline evaluation's hot path (batch ECN inference + metrics).

``python -m bench.evaluate_throughput [--subjects 9] [--duration-s 20] [--repeats 3]`` builds
synthetic trials (subjects x the paper's 9 conditions x duration at 100 Hz), five untrained
networks made from seeds (throughput does not depend on the weights), and times
:func:`exo_eval.core.evaluate.evaluate_trials` without profiles, once with torque delay 0 only
and once with the default sweep 0, 0.05, 0.1, 0.15 s. Reported: sample evaluations per second
of wall time spent in inference + metrics (best of the repeats), the same per trial sample, and
the process CPU time (the machine may be shared). Ends with a one-line summary.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import MODEL_NAMES, save_model

from exo_eval.core.evaluate import DEFAULT_DELAYS_S, evaluate_trials
from exo_eval.core.synthetic import paper_conditions, synthetic_trial


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0."""
    parser = argparse.ArgumentParser(prog='python -m bench.evaluate_throughput',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--subjects', type=int, default=9)
    parser.add_argument('--duration-s', type=float, default=20.0)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args(argv)
    trials = [synthetic_trial(f'S{s:02d}', speed, slope, duration_s=args.duration_s,
                              seed=10 * s + j)
              for s in range(args.subjects) for j, (speed, slope) in enumerate(paper_conditions())]
    n_trial_samples = sum(len(t.time_s) for t in trials)
    best = {}
    with tempfile.TemporaryDirectory() as tmp:
        models = Path(tmp) / 'models'
        for seed, name in enumerate(MODEL_NAMES.values()):
            save_model(models / name, make_network(seed), name=name,
                       terrain=name.removeprefix('ecn_'), training={'command': 'benchmark'})
        for label, delays in (('delay 0', (0.0,)), ('delays 0..0.15', DEFAULT_DELAYS_S)):
            for _ in range(args.repeats):
                cpu0 = time.process_time()
                result = evaluate_trials(trials, models_dir=models, delays_s=delays,
                                         with_profiles=False)
                cpu_s = time.process_time() - cpu0
                rate = result.samples_per_s
                if label not in best or rate > best[label][0]:
                    best[label] = (rate, n_trial_samples / result.compute_s, cpu_s,
                                   result.n_sample_evaluations)
            rate, per_trial, cpu_s, n_eval = best[label]
            print(f'{label}: {len(trials)} trials, {n_eval} sample evaluations: '
                  f'{rate:,.0f} samples/s ({per_trial:,.0f} trial samples/s), process CPU '
                  f'{cpu_s:.2f} s = {n_eval / cpu_s:,.0f} samples per CPU-s', file=sys.stderr)
    summary = ', '.join(f'{label} {vals[0]:,.0f} samples/s' for label, vals in best.items())
    print(f'evaluate_throughput: {len(trials)} trials x {args.duration_s:g} s at 100 Hz '
          f'(best of {args.repeats}): {summary}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
