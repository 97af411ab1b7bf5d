"""replay_node -> ecn_node -> evaluator_node: the fastest replay rate with zero lost messages.

Runs the validation pipeline of :func:`exo_eval.pipeline.launch_replay` (the one the integration
test and ``exo-eval ros-replay`` run: ecn_node in message mode, evaluator_node, recorder_node,
then replay_node, all with ``ros2 run``, fresh processes per rate) on a synthetic trial bag, at
increasing rates. A rate passes when nothing is lost: every bag sample reached the evaluator as
a ground-truth pair with a matching torque command (``PipelineRun.lost``), and the recorder saw
no sequence gap. Each executor kind of :mod:`exo_controller.ros.node_main` (``events``, the
default, and ``single``, the SingleThreadedExecutor: before and after in one run) is searched
separately, the two interleaved rate by rate; a kind's search stops at its first rate that loses
anything, and its figure is the last rate that passed. ecn_node's ``sensor_qos`` is
``reliable`` (replay_node publishes reliable), as in the test.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from bench.common import DomainLease, progress, ros_env, save_test_model, Skip
from bench.stats import max_passing

RATES = (5.0, 20.0, 40.0, 50.0, 60.0, 80.0, 100.0, 150.0, 200.0)
TRIAL_S = 20.0
TARGET = 50.0
ECN_QOS = 'reliable'
#: Executor kinds compared (the first gives ``replay_max_rate``).
KINDS = ('events', 'single')


def _require():
    try:
        from exo_eval.core.bags import read_trial, write_trial  # noqa: F401
        from exo_eval.pipeline import launch_replay, recorder_counts  # noqa: F401
        import exo_eval.ros.evaluator_node  # noqa: F401
        import exo_eval.ros.recorder_node  # noqa: F401
        import exo_eval.ros.replay_node  # noqa: F401
    except ImportError as exc:
        raise Skip(f'ROS validation pipeline not available: {exc}') from exc


def make_inputs(folder: Path, duration_s: float) -> tuple[Path, Path]:
    """A synthetic trial bag (with a NaN stretch) and an untrained ``models/ecn_level``."""
    from exo_eval.core.bags import write_trial
    from exo_eval.core.synthetic import synthetic_trial
    trial = synthetic_trial(duration_s=duration_s, seed=7, nan_run=(200, 230))
    bag = write_trial(trial, folder / 'bags' / f'{trial.subject}_{trial.condition}')
    save_test_model(folder / 'models' / 'ecn_level', seed=7, name='ecn_level')
    return bag, folder / 'models'


def _one(bag: Path, models: Path, work: Path, rate: float, kind: str, domain_id: int,
         n: int, trial_s: float) -> dict:
    from exo_eval.pipeline import launch_replay, recorder_counts, ReplayLaunch
    t0 = time.monotonic()
    load0 = os.getloadavg()[0]
    run_ = launch_replay(ReplayLaunch(
        bag=bag, model=str(models / 'ecn_level'), model_name='ecn_level',
        out_dir=work / 'ros_out', logs=work, rate=rate, record=work / 'recorded',
        env=ros_env(domain_id, {'EXO_ROS_EXECUTOR': kind}), domain_id=domain_id,
        timeout_s=60.0 + trial_s / rate, ecn_params={'sensor_qos': ECN_QOS}))
    lost = run_.lost(n)
    rec = recorder_counts(run_.recorded_bag) if run_.recorded_bag else {}
    return {'rate': rate, 'executor': kind, 'passed': lost == 0 and rec.get('lost') == 0,
            'lost': lost, 'recorder_lost': rec.get('lost'),
            'stream_counts': run_.stream_counts, 'exit_codes': run_.returncodes,
            'cpu_s': {k: (round(v, 2) if v is not None else None)
                      for k, v in run_.cpu_s.items()},
            'wall_s': round(time.monotonic() - t0, 1),
            'load_average_1m': [round(load0, 2), round(os.getloadavg()[0], 2)]}


def run(rates=RATES, trial_s: float = TRIAL_S, kinds=KINDS) -> dict:
    """Search the fastest loss-free replay rate per executor kind; ``replay_max_rate`` = first."""
    _require()
    from exo_eval.core.bags import read_trial
    work = Path(tempfile.mkdtemp(prefix='bench_replay_'))
    bag, models = make_inputs(work, duration_s=trial_s)
    n = len(read_trial(bag).time_s)
    lease = DomainLease()
    results: list[dict] = []
    searching = list(kinds)
    try:
        for k, rate in enumerate(rates):
            for kind in list(searching):
                r = _one(bag, models, work / f'run{k}_{kind}', rate, kind, lease.domain_id, n,
                         trial_s)
                results.append(r)
                progress(f"replay {rate:g}x, {kind} executor: "
                         f"{'no loss' if r['passed'] else 'LOSS'}: lost {r['lost']} of {n}, "
                         f"recorder lost {r['recorder_lost']}, missing commands "
                         f"{r['stream_counts'].get('missing_commands')} ({r['wall_s']} s, "
                         f"CPU s {r['cpu_s']}, load {r['load_average_1m']})")
                if not r['passed']:
                    searching.remove(kind)
            if not searching:
                break
    finally:
        lease.release()
    best = {kind: max_passing([(r['rate'], r['passed']) for r in results
                               if r['executor'] == kind]) for kind in kinds}
    loads = [v for r in results for v in r['load_average_1m']]
    return {'replay_max_rate': best[kinds[0]],
            'replay_detail': {'target': TARGET, 'trial_s': trial_s, 'samples': n,
                              'pipeline': 'exo_eval.pipeline.launch_replay: ecn_node, '
                                          'evaluator_node, recorder_node, replay_node',
                              'ecn_sensor_qos': ECN_QOS, 'max_rate_by_executor': best,
                              'load_average_1m': {'min': min(loads, default=None),
                                                  'max': max(loads, default=None)},
                              'rates_tried': results,
                              'note': ('lower bound: every rate tried passed'
                                       if results and all(r['passed'] for r in results)
                                       else "a kind's first loss stops its search")}}
