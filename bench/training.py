"""PPO training throughput: environment steps per second, collection plus update.

:func:`exo_sim.core.hcn.train.train` (what ``exo-sim train-hcn`` runs) with its default run size
(4 environments x 512 steps per rollout, minibatch 512, 5 epochs, 128x128 networks, torch on one
thread), seed 0, from scratch (curriculum from stage 0, pelvis support on at the start).

Planar human, :data:`ROLLOUTS` rollouts per run, the runs of :data:`RUNS` alternating,
:data:`REPEATS` times:

- ``lockstep``, 1 worker: the serial learner (DummyVecEnv in the learner's process);
- ``worker``, 1 and 2 worker processes: rollout-level collection
  (:mod:`exo_sim.core.scale.rollout`: every worker collects its whole rollout segment with a
  policy copy, the learner merges the segments and runs the PPO update);
- ``overlap``, 1 and 2 worker processes: as ``worker``, and the workers collect the next
  rollout while the learner runs the PPO update (their policy one update behind);
- ``lockstep``, 2 workers (:class:`exo_sim.core.scale.vec_env.GroupedVecEnv`, the learner steps
  both every step) only with ``--all-modes``: on 2 cores it is the slowest mode.

``training_steps_per_s`` = {``workers_1``: lockstep with 1 worker (the serial learner),
``workers_2``: the fastest 2-worker mode timed}; ``training_detail`` holds both ratios (to the
serial learner, ``ratio_workers_2_to_1``, and the same mode with 1 worker,
``ratio_same_mode``), the 2 / 1 worker ratio of every mode timed with both
(``ratio_same_mode_by_mode``), every mode's median, every run, and ``rollout_timings``: the
median CPU and wall times per rollout of the workers and the learner
(RolloutPPO.rollout_timings).

MyoLeg human (``hcn.myoleg_env``, 80 muscles, its training settings as ``train-hcn --human
myoleg``): ``training_steps_per_s_myoleg`` = {``workers_1``, ``workers_2``}, rollout-level
collection with 1 and 2 worker processes (the same mode, so the ratio is the speed-up alone),
:data:`MYOLEG_ROLLOUTS` rollouts, :data:`MYOLEG_REPEATS` run(s) each; details in
``training_detail['myoleg']``.

A rate is environment steps / wall seconds from the end of the first rollout to the end of the
last (``progress.csv``): each interval is the PPO update of one rollout plus the collection of
the next, and process start-up and the first rollout are left out. The load average is
recorded around every run because the machine may be shared.

``python -m bench.training --ray-address ADDR`` times one run with its environments in Ray
actors on that cluster instead (not part of ``make bench``).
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
from exo_sim.core.scale.workers import ROLLOUT_MODES

#: rollouts per planar run (the first is not timed)
ROLLOUTS = 9
REPEATS = 3
#: rollouts per MyoLeg run (the first is not timed) and runs per worker count
MYOLEG_ROLLOUTS = 3
MYOLEG_REPEATS = 1
TARGET_RATIO = 1.7
N_ENVS = 4
N_STEPS = 512

#: (collection mode, workers) of the timed planar runs, in their order within one repeat
RUNS = (('lockstep', 1), ('worker', 1), ('worker', 2), ('overlap', 1), ('overlap', 2))
#: added by ``--all-modes``
EXTRA_RUNS = (('lockstep', 2),)
#: the MyoLeg runs
MYOLEG_RUNS = (('worker', 1), ('worker', 2))

#: RolloutPPO.rollout_timings fields summarized per run (medians over the timed rollouts)
_TIMING_FIELDS = ('learner_wait_s', 'learner_merge_cpu_s', 'learner_update_cpu_s',
                  'learner_update_wall_s')


def _timing_summary(timings: list[dict]) -> dict | None:
    """Median CPU / wall times (s) per rollout over ``timings`` (RolloutPPO's entries)."""
    if not timings:
        return None
    workers = len(timings[0]['worker_cpu_s'])
    out = {'rollouts': len(timings),
           'worker_cpu_s': [round(median([t['worker_cpu_s'][k] for t in timings]), 3)
                            for k in range(workers)],
           'worker_wall_s': [round(median([t['worker_wall_s'][k] for t in timings]), 3)
                             for k in range(workers)]}
    for field in _TIMING_FIELDS:
        values = [t[field] for t in timings if field in t]
        out[field] = round(median(values), 3) if values else None
    return out


def timed_run(workers: int, *, ray_address: str | None = None, rollouts: int = ROLLOUTS,
              rollout: str = 'lockstep', human: str = 'planar') -> dict:
    """One training run; its rate (env steps/s after the first rollout) and the load average.

    With ``rollout='worker'`` or ``'overlap'`` also ``rollout_timings``: :func:`_timing_summary`
    of the timed rollouts (the first, with the workers' start-up, left out).
    """
    from exo_sim.core.hcn.train import TrainConfig, train
    extra = {}
    if human == 'myoleg':
        from exo_sim.cli import MYOLEG_LOG_STD_INIT
        extra['log_std_init'] = MYOLEG_LOG_STD_INIT
    out = Path(tempfile.mkdtemp(prefix='bench_train_'))
    cfg = TrainConfig(out_dir=str(out), n_envs=N_ENVS, n_steps=N_STEPS,
                      total_steps=rollouts * N_ENVS * N_STEPS, checkpoint_s=1e9,
                      workers=workers, ray_address=ray_address, rollout=rollout, human=human,
                      **extra)
    load_before = os.getloadavg()[0]
    t0 = time.monotonic()
    cpu0 = time.process_time()
    summary = train(cfg, progress=False)
    total_s = time.monotonic() - t0
    rows = list(csv.DictReader(open(out / 'progress.csv')))
    steps = [int(r['steps']) for r in rows]
    wall = [float(r['wall_s']) for r in rows]
    rate = (steps[-1] - steps[0]) / max(wall[-1] - wall[0], 1e-9)
    result = {'workers': workers, 'rollout': rollout, 'human': human,
              'steps_per_s': round(rate, 1), 'total_wall_s': round(total_s, 1),
              'learner_process_cpu_s': round(time.process_time() - cpu0, 1),
              'timed_steps': steps[-1] - steps[0],
              'load_average_1m': [round(load_before, 2), round(os.getloadavg()[0], 2)]}
    timings = _timing_summary((summary.get('rollout_timings') or [])[1:])
    if timings is not None:
        result['rollout_timings'] = timings
    return result


def _alternate(runs_spec, repeats: int, rollouts: int, human: str) -> dict[str, list[dict]]:
    """Run every (mode, workers) of ``runs_spec`` once per repeat, alternating."""
    runs: dict[str, list[dict]] = {f'{mode}_workers_{w}': [] for mode, w in runs_spec}
    for _ in range(repeats):
        for mode, workers in runs_spec:
            result = timed_run(workers, rollout=mode, rollouts=rollouts, human=human)
            runs[f'{mode}_workers_{workers}'].append(result)
            progress(f"training, {human}, {mode}, {workers} worker(s): "
                     f"{result['steps_per_s']:.0f} env steps/s "
                     f"(load {result['load_average_1m']})")
    return runs


def _mode_timings(runs: dict[str, list[dict]]) -> dict:
    """Per mode: the median over its runs of each rollout_timings figure."""
    out = {}
    for key, rs in runs.items():
        per_run = [r['rollout_timings'] for r in rs if r.get('rollout_timings')]
        if not per_run:
            continue
        merged: dict = {'runs': len(per_run)}
        for field in ('worker_cpu_s', 'worker_wall_s'):
            merged[field] = [round(median([p[field][k] for p in per_run]), 3)
                             for k in range(len(per_run[0][field]))]
        for field in _TIMING_FIELDS:
            values = [p[field] for p in per_run if p.get(field) is not None]
            merged[field] = round(median(values), 3) if values else None
        out[key] = merged
    return out


def _ratio(a: float | None, b: float | None) -> float | None:
    return round(a / b, 3) if a and b else None


def run_myoleg(repeats: int = MYOLEG_REPEATS, rollouts: int = MYOLEG_ROLLOUTS) -> dict:
    """The MyoLeg runs (:data:`MYOLEG_RUNS`); ``training_steps_per_s_myoleg`` and details."""
    runs = _alternate(MYOLEG_RUNS, repeats, rollouts, 'myoleg')
    rates = {k: median([r['steps_per_s'] for r in rs]) for k, rs in runs.items()}
    w1, w2 = rates['worker_workers_1'], rates['worker_workers_2']
    ratio = _ratio(w2, w1)
    progress(f'training, myoleg: workers_2 / workers_1 (both rollout-level) = {ratio}')
    return {'training_steps_per_s_myoleg': {'workers_1': round(w1, 1),
                                            'workers_2': round(w2, 1)},
            'myoleg': {'rollout': 'worker', 'steps_per_s': {k: round(v, 1)
                                                            for k, v in rates.items()},
                       'ratio_workers_2_to_1': ratio, 'rollouts': rollouts,
                       'timed_rollouts': rollouts - 1, 'repeats': repeats,
                       'rollout_timings': _mode_timings(runs), 'runs': runs}}


def run(repeats: int = REPEATS, *, rollouts: int = ROLLOUTS, all_modes: bool = False,
        myoleg: bool = True) -> dict:
    """Time every planar entry of :data:`RUNS` alternately, then MyoLeg (module doc)."""
    t0 = time.monotonic()
    runs_spec = RUNS + (EXTRA_RUNS if all_modes else ())
    runs = _alternate(runs_spec, repeats, rollouts, 'planar')
    rates = {k: median([r['steps_per_s'] for r in rs]) for k, rs in runs.items()}
    serial = rates['lockstep_workers_1']
    two = [m for m in ROLLOUT_MODES if f'{m}_workers_2' in rates]
    best_mode = max(two, key=lambda m: rates[f'{m}_workers_2'])
    parallel = rates[f'{best_mode}_workers_2']
    ratio = parallel / serial
    # the speed-up of a mode alone: its 2 workers against itself with 1
    by_mode = {m: _ratio(rates[f'{m}_workers_2'], rates[f'{m}_workers_1']) for m in two
               if f'{m}_workers_1' in rates}
    same_mode = by_mode.get(best_mode)
    progress(f'training: workers_2 ({best_mode}) / workers_1 (lockstep) = {ratio:.2f}; '
             f'{best_mode} 2 / 1 workers = {same_mode}')
    detail = {
        'workers_2_rollout': best_mode,
        'steps_per_s': {k: round(v, 1) for k, v in rates.items()},
        'ratio_workers_2_to_1': round(ratio, 3), 'ratio_same_mode': same_mode,
        'ratio_same_mode_by_mode': by_mode,
        'target_ratio': TARGET_RATIO, 'meets_target': ratio >= TARGET_RATIO,
        'meets_target_same_mode': bool(same_mode and same_mode >= TARGET_RATIO),
        'rollouts': rollouts, 'timed_rollouts': rollouts - 1, 'repeats': repeats,
        'n_envs': N_ENVS, 'steps_per_rollout': N_ENVS * N_STEPS, 'human_model': 'planar',
        'cpu_count': os.cpu_count(), 'rollout_timings': _mode_timings(runs), 'runs': runs}
    out = {'training_steps_per_s': {'workers_1': round(serial, 1),
                                    'workers_2': round(parallel, 1)},
           'training_detail': detail}
    if myoleg:
        mo = run_myoleg()
        out['training_steps_per_s_myoleg'] = mo['training_steps_per_s_myoleg']
        detail['myoleg'] = mo['myoleg']
    detail['wall_s'] = round(time.monotonic() - t0, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    """``--ray-address ADDR``: one run through Ray; else :func:`run`."""
    parser = argparse.ArgumentParser(prog='python -m bench.training', description=__doc__
                                     .split('\n\n')[0])
    parser.add_argument('--ray-address', default=None)
    parser.add_argument('--workers', type=int, default=2,
                        help='workers of the --ray-address run')
    parser.add_argument('--rollout', choices=ROLLOUT_MODES, default='lockstep',
                        help='collection mode of the --ray-address run')
    parser.add_argument('--human', choices=('planar', 'myoleg'), default='planar',
                        help='human model of the --ray-address run')
    parser.add_argument('--repeats', type=int, default=REPEATS)
    parser.add_argument('--rollouts', type=int, default=None,
                        help=f'rollouts per run, the first not timed (default {ROLLOUTS}; '
                             f'MyoLeg in a --ray-address run {MYOLEG_ROLLOUTS})')
    parser.add_argument('--all-modes', action='store_true',
                        help='also time lockstep collection with 2 workers')
    parser.add_argument('--no-myoleg', action='store_true', help='skip the MyoLeg runs')
    args = parser.parse_args(argv)
    if args.ray_address:
        default = MYOLEG_ROLLOUTS if args.human == 'myoleg' else ROLLOUTS
        print(timed_run(args.workers, ray_address=args.ray_address, rollout=args.rollout,
                        human=args.human, rollouts=args.rollouts or default))
    else:
        print(run(args.repeats, rollouts=args.rollouts or ROLLOUTS, all_modes=args.all_modes,
                  myoleg=not args.no_myoleg))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
