"""PPO training throughput: environment steps per second, collection plus update, planar human.

:func:`exo_sim.core.hcn.train.train` (what ``exo-sim train-hcn`` runs) with its default run size
(4 environments x 512 steps per rollout, minibatch 512, 5 epochs, 128x128 networks, torch on one
thread), seed 0, from scratch (curriculum stage 0, pelvis support on), for :data:`ROLLOUTS`
rollouts, with 1 worker (DummyVecEnv in the learner's process) and with 2 worker processes
(:class:`exo_sim.core.scale.vec_env.GroupedVecEnv`, two environments each), both with lockstep
collection (the same weights bit for bit, so the ratio is the speed-up alone); and, in the same
alternation, rollout-level collection (:mod:`exo_sim.core.scale.rollout`: every worker collects
its whole rollout segment with a policy copy) with 1 and 2 worker processes.
``training_steps_per_s`` = {``workers_1``: lockstep with 1 worker (the serial learner),
``workers_2``: the faster of the two collection modes with 2 workers}; every mode's rate is in
``training_detail``.

A rate is environment steps / wall seconds from the end of the first rollout to the end of the
last (``progress.csv``): each interval is the PPO update of one rollout plus the collection of
the next, and process start-up and the first reset are left out. ``training_steps_per_s``
holds the median over :data:`REPEATS` alternating runs per worker count; the load average is
recorded around every run because the machine may be shared.

``python -m bench.training --ray-address ADDR`` times the 2-worker run with its environments
in Ray actors on that cluster instead (not part of ``make bench``).
"""

from __future__ import annotations

import argparse
import csv
import os
from pathlib import Path
import tempfile
import time

from bench.common import progress
from bench.stats import median

ROLLOUTS = 4
REPEATS = 2
TARGET_RATIO = 1.7
N_ENVS = 4


#: (collection mode, workers) of the timed runs, in their order within one repeat
RUNS = (('lockstep', 1), ('lockstep', 2), ('worker', 1), ('worker', 2))


def timed_run(workers: int, *, ray_address: str | None = None,
              rollouts: int = ROLLOUTS, rollout: str = 'lockstep') -> dict:
    """One training run; its rate (env steps/s after the first rollout) and the load average."""
    from exo_sim.core.hcn.train import TrainConfig, train
    out = Path(tempfile.mkdtemp(prefix='bench_train_'))
    cfg = TrainConfig(out_dir=str(out), n_envs=N_ENVS, total_steps=rollouts * N_ENVS * 512,
                      checkpoint_s=1e9, workers=workers, ray_address=ray_address,
                      rollout=rollout)
    load_before = os.getloadavg()[0]
    t0 = time.monotonic()
    train(cfg, progress=False)
    total_s = time.monotonic() - t0
    rows = list(csv.DictReader(open(out / 'progress.csv')))
    steps = [int(r['steps']) for r in rows]
    wall = [float(r['wall_s']) for r in rows]
    rate = (steps[-1] - steps[0]) / max(wall[-1] - wall[0], 1e-9)
    return {'workers': workers, 'rollout': rollout, 'steps_per_s': round(rate, 1),
            'total_wall_s': round(total_s, 1),
            'timed_steps': steps[-1] - steps[0],
            'load_average_1m': [round(load_before, 2), round(os.getloadavg()[0], 2)]}


def run(repeats: int = REPEATS) -> dict:
    """Time every entry of :data:`RUNS` alternately; ``training_steps_per_s`` and details."""
    runs: dict[str, list[dict]] = {f'{mode}_workers_{w}': [] for mode, w in RUNS}
    for _ in range(repeats):
        for mode, workers in RUNS:
            result = timed_run(workers, rollout=mode)
            runs[f'{mode}_workers_{workers}'].append(result)
            progress(f"training, {mode}, {workers} worker(s): {result['steps_per_s']:.0f} env "
                     f"steps/s (load {result['load_average_1m']})")
    rates = {k: median([r['steps_per_s'] for r in rs]) for k, rs in runs.items()}
    serial = rates['lockstep_workers_1']
    best_mode = max(('lockstep', 'worker'), key=lambda m: rates[f'{m}_workers_2'])
    parallel = rates[f'{best_mode}_workers_2']
    ratio = parallel / serial
    progress(f'training: workers_2 ({best_mode}) / workers_1 (lockstep) = {ratio:.2f}')
    return {'training_steps_per_s': {'workers_1': round(serial, 1),
                                     'workers_2': round(parallel, 1)},
            'training_detail': {
                'workers_2_rollout': best_mode,
                'steps_per_s': {k: round(v, 1) for k, v in rates.items()},
                'ratio_workers_2_to_1': round(ratio, 3), 'target_ratio': TARGET_RATIO,
                'meets_target': ratio >= TARGET_RATIO, 'rollouts': ROLLOUTS,
                'n_envs': N_ENVS, 'steps_per_rollout': N_ENVS * 512, 'human_model': 'planar',
                'cpu_count': os.cpu_count(),
                'runs': runs}}


def main(argv: list[str] | None = None) -> int:
    """``--ray-address ADDR``: one 2-worker run through Ray; else :func:`run`."""
    parser = argparse.ArgumentParser(prog='python -m bench.training', description=__doc__
                                     .split('\n\n')[0])
    parser.add_argument('--ray-address', default=None)
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--rollout', choices=('lockstep', 'worker'), default='lockstep',
                        help='collection mode of the --ray-address run')
    parser.add_argument('--repeats', type=int, default=REPEATS)
    args = parser.parse_args(argv)
    if args.ray_address:
        print(timed_run(args.workers, ray_address=args.ray_address, rollout=args.rollout))
    else:
        print(run(args.repeats))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
