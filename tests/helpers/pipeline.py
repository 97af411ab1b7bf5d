"""Inputs for the validation pipeline (exo_eval.pipeline) and the replay-rate measurement.

Used by tests/integration/test_validation_pipeline.py and by the replay-rate measurement
(``python tests/helpers/pipeline.py --rates 1,5,10,20,40``), so the benchmark measures exactly
what the test checks. "Lost" here = samples of the bag that did not reach the evaluator as a
ground-truth pair, plus samples without a matching torque command (counted by the evaluator
from stamps), plus sequence gaps the recorder saw.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from exo_eval.launch import DomainLease  # noqa: E402
from exo_eval.pipeline import (PipelineRun, recorder_counts, run_pipeline,  # noqa: E402,F401
                               TOPICS)


def make_inputs(folder: Path, *, duration_s: float = 8.0, seed: int = 7) -> tuple[Path, Path]:
    """A synthetic trial bag and a test network saved as ``models/ecn_level``."""
    from exo_controller.core.model_io import save_model
    from exo_controller.core.ecn_torch import make_network
    from exo_eval.core.bags import write_trial
    from exo_eval.core.synthetic import synthetic_trial

    trial = synthetic_trial(duration_s=duration_s, seed=seed, nan_run=(200, 230))
    bag = write_trial(trial, folder / 'bags' / f'{trial.subject}_{trial.condition}')
    save_model(folder / 'models' / 'ecn_level', make_network(seed), name='ecn_level',
               terrain='level', training={'note': 'untrained test network (seeded)'})
    return bag, folder / 'models'


def main(argv: list[str] | None = None) -> int:
    """Measure the fastest replay rate with nothing lost; one line per rate and a summary."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('--rates', default='1,5,10,20,40', help='comma-separated rates')
    parser.add_argument('--duration-s', type=float, default=20.0, help='trial length, s')
    parser.add_argument('--bag', help='use this trial bag instead of a synthetic one')
    parser.add_argument('--repeat', type=int, default=1,
                        help='runs per rate; a rate counts only if every run lost nothing')
    parser.add_argument('--ecn-qos', default='reliable', choices=['reliable', 'best_effort'],
                        help="ecn_node's sensor_qos (default reliable: replay publishes reliable)")
    args = parser.parse_args(argv)
    from exo_eval.core.bags import read_trial

    lease = DomainLease()
    best = None
    with tempfile.TemporaryDirectory(prefix='replay_rate_') as tmp:
        bag, models = make_inputs(Path(tmp), duration_s=args.duration_s)
        if args.bag:
            bag = Path(args.bag)
        n = len(read_trial(bag).time_s)
        runs = [float(r) for r in args.rates.split(',') for _ in range(args.repeat)]
        clean: dict[float, bool] = {}
        for k, rate in enumerate(runs):
            run = run_pipeline(bag, models, Path(tmp) / f'run{k}', rate=rate,
                               domain_id=lease.domain_id,
                               ecn_params={'sensor_qos': args.ecn_qos})
            lost = run.lost(n)
            rec = recorder_counts(run.recorded_bag)
            c = run.stream_counts
            cpu = ', '.join(f'{k} {v:.1f}' for k, v in run.cpu_s.items() if v is not None)
            print(f'rate {rate:g}x: {n} samples, lost {lost}: ground truth at the evaluator '
                  f"{c.get('samples')}/{n}, commands missing {c.get('missing_commands')}; "
                  f'recorder received {rec.get("received")} lost {rec.get("lost")}; '
                  f'CPU s [{cpu}]; exit codes {sorted(set(run.returncodes.values()))}',
                  flush=True)
            clean[rate] = clean.get(rate, True) and lost == 0 and rec.get('lost') == 0
    for rate, ok in clean.items():
        if ok:
            best = rate
    lease.release()
    print(f'fastest replay rate with no message lost in {args.repeat} run(s): {best}x '
          f'({n} samples per run)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
