"""PPO training throughput: environment steps per second, collection plus update, planar human.

:func:`exo_sim.core.hcn.train.train` (what ``exo-sim train-hcn`` runs) with its default run size
(4 environments x 512 steps per rollout, minibatch 512, 5 epochs, 128x128 networks, torch on one
thread), seed 0, from scratch (curriculum stage 0, pelvis support on), for :data:`ROLLOUTS`
rollouts, with 1 worker (DummyVecEnv in the learner's process) and with 2 worker processes
(:class:`exo_sim.core.scale.vec_env.GroupedVecEnv`, two environments each). Both runs compute the
same thing (the same weights bit for bit), so the ratio is the speed-up alone.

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


def timed_run(workers: int, *, ray_address: str | None = None,
              rollouts: int = ROLLOUTS) -> dict:
    """One training run; its rate (env steps/s after the first rollout) and the load average."""
    from exo_sim.core.hcn.train import TrainConfig, train
    out = Path(tempfile.mkdtemp(prefix='bench_train_'))
    cfg = TrainConfig(out_dir=str(out), n_envs=N_ENVS, total_steps=rollouts * N_ENVS * 512,
                      checkpoint_s=1e9, workers=workers, ray_address=ray_address)
    load_before = os.getloadavg()[0]
    t0 = time.monotonic()
    train(cfg, progress=False)
    total_s = time.monotonic() - t0
    rows = list(csv.DictReader(open(out / 'progress.csv')))
    steps = [int(r['steps']) for r in rows]
    wall = [float(r['wall_s']) for r in rows]
    rate = (steps[-1] - steps[0]) / max(wall[-1] - wall[0], 1e-9)
    return {'workers': workers, 'steps_per_s': round(rate, 1), 'total_wall_s': round(total_s, 1),
            'timed_steps': steps[-1] - steps[0],
            'load_average_1m': [round(load_before, 2), round(os.getloadavg()[0], 2)]}


def run(repeats: int = REPEATS) -> dict:
    """Time 1 and 2 workers alternately; returns ``training_steps_per_s`` and details."""
    runs: dict[int, list[dict]] = {1: [], 2: []}
    for _ in range(repeats):
        for workers in (1, 2):
            result = timed_run(workers)
            runs[workers].append(result)
            progress(f"training, {workers} worker(s): {result['steps_per_s']:.0f} env steps/s "
                     f"(load {result['load_average_1m']})")
    rates = {w: median([r['steps_per_s'] for r in rs]) for w, rs in runs.items()}
    ratio = rates[2] / rates[1]
    progress(f'training: workers_2 / workers_1 = {ratio:.2f}')
    return {'training_steps_per_s': {'workers_1': round(rates[1], 1),
                                     'workers_2': round(rates[2], 1)},
            'training_detail': {
                'ratio_workers_2_to_1': round(ratio, 3), 'target_ratio': TARGET_RATIO,
                'meets_target': ratio >= TARGET_RATIO, 'rollouts': ROLLOUTS,
                'n_envs': N_ENVS, 'steps_per_rollout': N_ENVS * 512, 'human_model': 'planar',
                'cpu_count': os.cpu_count(),
                'runs': {f'workers_{w}': rs for w, rs in runs.items()}}}


def main(argv: list[str] | None = None) -> int:
    """``--ray-address ADDR``: one 2-worker run through Ray; else :func:`run`."""
    parser = argparse.ArgumentParser(prog='python -m bench.training', description=__doc__
                                     .split('\n\n')[0])
    parser.add_argument('--ray-address', default=None)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args(argv)
    if args.ray_address:
        print(timed_run(args.workers, ray_address=args.ray_address))
    else:
        print(run())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
