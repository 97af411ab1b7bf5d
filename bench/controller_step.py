"""``EcnController.step`` time: hot loop, paced 100 Hz loop, inside ecn_node at 100 Hz; A/B.

Three places, each timed with ``perf_counter_ns`` around ``controller.step`` only:

- ``hot``: a tight in-process loop over normative gait samples (caches warm, the floor);
- ``paced_100hz``: the same loop sleeping until the next 10 ms tick between steps, so code and
  data caches go cold as in a real 100 Hz controller, without ROS;
- ``in_node_100hz``: :mod:`bench.ecn_node_timed` run as a process (the node's own executor) and
  fed 100 Hz joint_states by a probe: the figure of ``ecn_callback_100hz.controller_step``.
  Its p50/p99 is the headline ``controller_step_us``.

A/B in one run: the same three measurements with a *baseline* controller: the exo_controller
package of :data:`BASELINE_COMMIT` except the executor (:data:`CURRENT_MODULES`, kept from this
tree so A and B spin the same way; files the baseline lacks are also kept), in alternating order
over :data:`ROUNDS` rounds.
Each variant runs in its own process (``python -m bench.controller_step --worker ...``), with
the baseline package first on ``PYTHONPATH``. Durations of all rounds are pooled per variant
(after :data:`WARMUP_STEPS` per run); per-round p50s and the 1-minute load average before each
run are recorded so a busy machine can be told from a slow change.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.common import gait, progress, REPO_ROOT, save_test_model
from bench.stats import percentile

BASELINE_COMMIT = '0c0160c'
PACKAGE_DIR = REPO_ROOT / 'ros_ws' / 'src' / 'exo_controller' / 'exo_controller'
#: Package files (relative to the package folder) that the baseline keeps from this tree.
CURRENT_MODULES = ('ros/node_main.py',)
ROUNDS = 2
HOT_STEPS = 20_000
PACED_STEPS = 800
NODE_STEPS = 800
WARMUP_STEPS = 100
TARGETS_US = {'in_node_p50': 50.0, 'in_node_p99': 150.0, 'hot_p50': 15.0}


def baseline_package(dest: Path, commit: str = BASELINE_COMMIT) -> Path:
    """Write the exo_controller package of ``commit`` with this tree's executor.

    :returns: the folder to put first on ``PYTHONPATH`` (holds ``exo_controller/``).
    :raises subprocess.CalledProcessError: ``commit`` unknown to git.
    """
    target = dest / 'exo_controller'
    shutil.copytree(PACKAGE_DIR, target, ignore=shutil.ignore_patterns('__pycache__'))
    rel_package = PACKAGE_DIR.relative_to(REPO_ROOT)
    listed = subprocess.run(['git', 'ls-tree', '-r', '--name-only', commit, str(rel_package)],
                            cwd=REPO_ROOT, check=True, capture_output=True, text=True).stdout
    for rel in listed.split():
        inner = Path(rel).relative_to(rel_package)
        if str(inner) in CURRENT_MODULES or inner.suffix != '.py':
            continue
        text = subprocess.run(['git', 'show', f'{commit}:{rel}'], cwd=REPO_ROOT, check=True,
                              capture_output=True, text=True).stdout
        (target / inner).parent.mkdir(parents=True, exist_ok=True)
        (target / inner).write_text(text)
    return dest


def _env(pythonpath_first: Path | None, base: dict | None = None) -> dict:
    env = dict(os.environ if base is None else base)
    if pythonpath_first is not None:
        env['PYTHONPATH'] = os.pathsep.join(
            [str(pythonpath_first)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep)
                                       if p])
    return env


def loop_durations_ns(mode: str, steps: int) -> dict[str, list[int]]:
    """Time ``steps`` controller steps in this process (``mode``: hot or paced_100hz).

    :returns: ``wall`` (perf_counter) and ``cpu`` (this thread's CPU time, which leaves out
        time the thread was preempted; its clock read itself adds about 1 us) per step, ns.
    """
    import numpy as np
    from exo_controller.core.controller import ControllerConfig, EcnController, JointSample
    from exo_controller.core.network import NumpyEcn
    try:
        from exo_controller.core.ecn_torch import make_network
    except ImportError:  # the baseline commit's tree, where network.py held the torch module
        from exo_controller.core.network import make_network
    controller = EcnController(NumpyEcn(make_network(11).state_dict()), ControllerConfig())
    angle, velocity = gait(steps)
    samples = [JointSample(10_000_000_000 + k * 10_000_000, np.array(angle[k]),
                           np.array(velocity[k])) for k in range(steps)]
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    durations, cpu = [], []
    next_tick = clock()
    for sample in samples:
        if mode == 'paced_100hz':
            next_tick += 10_000_000
            pause_ns = next_tick - clock()
            if pause_ns > 0:
                time.sleep(pause_ns / 1e9)
        c0 = cpu_clock()
        t0 = clock()
        controller.step(sample, sample.stamp_ns)
        t1 = clock()
        cpu.append(cpu_clock() - c0)
        durations.append(t1 - t0)
    return {'wall': durations, 'cpu': cpu}


def step_parts_us(steps: int = 3000) -> dict:
    """Median time of each part of one step in a hot loop, us (this tree's modules).

    The parts of the common case (a valid 100 Hz sample on the grid, no output delay) are timed
    one after another on the same inputs (not inside ``step``), so their sum differs from a
    step by the controller's own bookkeeping (watchdog, switch, command).
    """
    import numpy as np
    from exo_controller.core.features import checked_sample, feature_buffer
    from exo_controller.core.ecn_torch import make_network
    from exo_controller.core.history import KinematicsHistory
    from exo_controller.core.network import NumpyEcn
    net = NumpyEcn(make_network(11).state_dict())
    features = feature_buffer(0.025)
    history = KinematicsHistory(window=features)
    angle, velocity = gait(steps)
    clock = time.perf_counter_ns
    parts: dict[str, list[int]] = {'checked_sample': [], 'history_push': [],
                                   'network_forward_one': [], 'scale_and_values': []}
    for k in range(steps):
        a_row, v_row = np.array(angle[k]), np.array(velocity[k])
        t0 = clock()
        a, v = checked_sample(a_row, v_row)
        t1 = clock()
        history.push_values(10_000_000_000 + k * 10_000_000, a, v)
        t2 = clock()
        normalized = net.forward_one(features)
        t3 = clock()
        np.multiply(normalized, 50.0).tolist()
        t4 = clock()
        if k >= WARMUP_STEPS:
            for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                parts[key].append(dt)
    return {key: round(percentile(v, 50) / 1e3, 2) for key, v in parts.items()}


def _loop_in_process(mode: str, steps: int, pythonpath_first: Path | None
                     ) -> dict[str, list[int]]:
    argv = [sys.executable, '-m', 'bench.controller_step', '--worker', mode, '--steps',
            str(steps)]
    done = subprocess.run(argv, cwd=REPO_ROOT, env=_env(pythonpath_first),
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[1:])} exited {done.returncode}: "
                           f'{done.stderr.strip()[-600:]}')
    return json.loads(done.stdout.strip().splitlines()[-1])


def node_durations_ns(steps: int, pythonpath_first: Path | None, tmp: Path) -> list[int]:
    """``controller.step`` durations inside :mod:`bench.ecn_node_timed`, fed at 100 Hz."""
    from bench.node_latency import feed_timed_node
    model = tmp / 'ecn_bench'
    if not model.exists():
        save_test_model(model)
    out = tmp / f'timings_{time.monotonic_ns()}.json'
    timings = feed_timed_node(steps, model=model, tmp=tmp, out=out,
                              wrap_env=lambda env: _env(pythonpath_first, env))
    return timings['controller_step'][-steps:]


def _summary(durations_ns: list[int]) -> dict:
    us = [d / 1e3 for d in durations_ns]
    return {'p50': round(percentile(us, 50), 1), 'p99': round(percentile(us, 99), 1),
            'n': len(us)}


def run(rounds: int = ROUNDS, hot_steps: int = HOT_STEPS, paced_steps: int = PACED_STEPS,
        node_steps: int = NODE_STEPS, baseline_commit: str = BASELINE_COMMIT) -> dict:
    """A/B the step in three places; returns ``controller_step_us`` and its detail."""
    tmp = Path(tempfile.mkdtemp(prefix='bench_controller_step_'))
    variants = {'baseline': baseline_package(tmp / 'baseline', baseline_commit),
                'current': None}
    places = ('hot', 'paced_100hz', 'in_node_100hz')
    pooled = {v: {p: [] for p in places} for v in variants}
    pooled_cpu = {v: {p: [] for p in places[:2]} for v in variants}
    per_round = {v: {p: [] for p in places} for v in variants}
    loads = []
    for r in range(rounds):
        order = list(variants) if r % 2 == 0 else list(reversed(variants))
        for variant in order:
            path = variants[variant]
            for place in places:
                loads.append(round(os.getloadavg()[0], 2))
                if place == 'in_node_100hz':
                    values = node_durations_ns(node_steps, path, tmp)
                else:
                    steps = hot_steps if place == 'hot' else paced_steps
                    both = _loop_in_process(place, steps, path)
                    values = both['wall']
                    pooled_cpu[variant][place] += both['cpu'][WARMUP_STEPS:]
                values = values[WARMUP_STEPS:]
                pooled[variant][place] += values
                per_round[variant][place].append(_summary(values)['p50'])
                progress(f'controller_step round {r + 1}/{rounds} {variant} {place}: '
                         f"p50 {_summary(values)['p50']} us, p99 {_summary(values)['p99']} us")
    detail = {v: {p: {**_summary(pooled[v][p]), 'p50_per_round': per_round[v][p]}
                  for p in places} for v in variants}
    for v in variants:
        for p in places[:2]:
            cpu = _summary(pooled_cpu[v][p])
            detail[v][p].update(cpu_p50=cpu['p50'], cpu_p99=cpu['p99'])
    detail['current']['hot_parts_p50_us'] = step_parts_us()
    current = detail['current']
    shutil.rmtree(tmp, ignore_errors=True)
    return {
        'controller_step_us': {'p50': current['in_node_100hz']['p50'],
                               'p99': current['in_node_100hz']['p99']},
        'controller_step_detail': {
            **detail,
            'baseline_commit': baseline_commit,
            'baseline_keeps_current': list(CURRENT_MODULES),
            'rounds': rounds,
            'load_average_1m_per_run': loads,
            'targets_us': TARGETS_US,
            'note': 'us per EcnController.step (wall; cpu_* = thread CPU time, without '
                    'preemption); pooled over rounds after '
                    f'{WARMUP_STEPS} warm-up steps per run; A/B alternating, one process each',
        },
    }


def main(argv: list[str] | None = None) -> int:
    """``--worker MODE``: print one JSON list of durations (ns); else run the A/B."""
    parser = argparse.ArgumentParser(prog='python -m bench.controller_step')
    parser.add_argument('--worker', choices=('hot', 'paced_100hz'))
    parser.add_argument('--steps', type=int, default=HOT_STEPS)
    parser.add_argument('--rounds', type=int, default=ROUNDS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(loop_durations_ns(args.worker, args.steps)))  # one line, parsed
        return 0
    print(json.dumps(run(rounds=args.rounds), indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
