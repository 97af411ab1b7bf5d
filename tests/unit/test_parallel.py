"""Scale-out on one machine: environment groups in processes, job pools, same results."""

from __future__ import annotations

from functools import partial
import json
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from exo_sim.core.hcn.env import ExoWalkEnv, TaskRanges
from exo_sim.core.scale.env_group import ProcessWorker
from exo_sim.core.errors import ConfigError
from exo_sim.core.scale.parallel import map_jobs
from exo_sim.core.scale.workers import (check_ray_address, check_workers, split_groups,
                                        WorkerLostError)
from exo_sim.core.walk.runner import default_policy_dir, resolve_policy

# episodes of 15 steps (0.15 s) and falls: resets inside the compared window
_ENV = partial(ExoWalkEnv, TaskRanges(speed_mps=(0.8, 1.8), slopes_deg=(-5.0, 0.0, 5.0)),
               max_episode_steps=15)


def test_split_groups_is_contiguous_and_balanced():
    assert split_groups(4, 2) == [range(0, 2), range(2, 4)]
    assert split_groups(5, 3) == [range(0, 2), range(2, 4), range(4, 5)]
    assert split_groups(3, 1) == [range(0, 3)]
    with pytest.raises(ConfigError, match='groups'):
        split_groups(2, 3)


def test_bad_worker_counts_and_addresses_are_named():
    assert check_workers(3) == 3 and check_workers(None) >= 1
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match='workers must be an integer >= 1'):
            check_workers(bad)
    assert check_ray_address('local') == 'local'
    assert check_ray_address('10.0.0.5:6379') == '10.0.0.5:6379'
    assert check_ray_address('ray://head:10001') == 'ray://head:10001'
    for bad in ('', 'head', 'head:port'):
        with pytest.raises(ConfigError, match="ray address must be 'local'"):
            check_ray_address(bad)


def test_grouped_vec_env_steps_exactly_like_dummy_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv
    from exo_sim.core.scale.vec_env import GroupedVecEnv
    fns = [_ENV] * 3
    dummy = DummyVecEnv(fns)
    grouped = GroupedVecEnv(fns, 2)
    try:
        assert [len(g) for g in grouped.groups] == [2, 1]
        dummy.seed(7)
        grouped.seed(7)
        np.testing.assert_array_equal(dummy.reset(), grouped.reset())
        rng = np.random.default_rng(0)
        dones = 0
        for _ in range(40):
            actions = rng.uniform(-1, 1, (3, 6)).astype(np.float32)
            a, b = dummy.step(actions), grouped.step(actions)
            np.testing.assert_array_equal(a[0], b[0])
            assert a[1].dtype == b[1].dtype == np.float32
            np.testing.assert_array_equal(a[1], b[1])
            np.testing.assert_array_equal(a[2], b[2])
            for ia, ib in zip(a[3], b[3]):
                assert ia['TimeLimit.truncated'] == ib['TimeLimit.truncated']
                if 'terminal_observation' in ia:
                    np.testing.assert_array_equal(ia['terminal_observation'],
                                                  ib['terminal_observation'])
            dones += int(a[2].sum())
        assert dones >= 3  # episodes ended and were reset inside the window
        # calls reach the right environment and come back in the order asked
        grouped.env_method('set_assist_scale', 0.25, indices=[2])
        assert grouped.get_attr('assist_scale', indices=[2, 0, 1]) == [0.25, 0.0, 0.0]
        grouped.set_attr('max_episode_steps', 9, indices=[1])
        assert grouped.get_attr('max_episode_steps') == [15, 9, 15]
    finally:
        grouped.close()
        dummy.close()
    assert all(not w.process.is_alive() for w in grouped.workers)


def test_a_killed_worker_process_is_reported_as_lost():
    worker = ProcessWorker([_ENV])
    try:
        os.kill(worker.process.pid, signal.SIGKILL)
        worker.process.join(10.0)
        with pytest.raises(WorkerLostError, match='died|gone'):
            worker.submit('spaces')
            worker.result()
    finally:
        worker.close()


def test_map_jobs_returns_results_in_item_order():
    seen = []
    items = [5, 0, 3, 7, 1]
    out = map_jobs(math.factorial, items, workers=2, on_result=lambda i, r: seen.append(i))
    assert out == [math.factorial(n) for n in items]
    assert sorted(seen) == list(range(len(items)))
    assert map_jobs(math.factorial, items, workers=1) == out
    with pytest.raises(ValueError):  # a job's own error reaches the caller
        map_jobs(math.sqrt, [4.0, -1.0], workers=2)


def test_nothing_imports_ray_unless_asked():
    code = ('import sys; from exo_sim.cli import build_parser; build_parser(); '
            'import exo_sim.core.hcn.train, exo_sim.core.scale.vec_env, exo_sim.core.walk.walk, '
            'exo_sim.core.ecn.training, exo_sim.core.ecn.grid; '
            'from exo_sim.core.scale.parallel import map_jobs; map_jobs(abs, [-1, 2], workers=2); '
            "print('ray' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'False'


def test_training_gives_the_same_weights_with_one_and_two_workers(tmp_path):
    from exo_sim.core.hcn.train import train, TrainConfig
    size = dict(total_steps=256, n_envs=2, n_steps=64, batch_size=64, n_epochs=1,
                checkpoint_s=1e9)
    weights = []
    for name, workers in (('a', 2), ('b', 2), ('c', 1)):
        train(TrainConfig(out_dir=str(tmp_path / name), seed=3, workers=workers, **size),
              progress=False)
        weights.append((tmp_path / name / 'policy_latest' / 'policy.safetensors').read_bytes())
    assert weights[0] == weights[1]  # same seed, same worker count
    assert weights[0] == weights[2]  # and the worker count does not matter either
    card = json.loads((tmp_path / 'a' / 'policy_latest' / 'policy_card.json').read_text())
    assert card['training']['config']['workers'] == 2


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_walk_table_rows_do_not_depend_on_the_workers():
    from exo_sim.core.walk.table import run_walk_table
    policy = resolve_policy('')
    kwargs = dict(policy=policy, speeds=(1.2,), slopes=(0.0, 5.0),
                  bodies={'small': (1.55, 53.6)})
    lines = []
    serial = run_walk_table(1.0, **kwargs)
    parallel = run_walk_table(1.0, workers=2, progress=lines.append, **kwargs)
    assert len(lines) == 2 and all('walked' in line for line in lines)

    def strip(rows):  # real_time_factor is wall time
        return [{k: v for k, v in r.items() if k != 'real_time_factor'} for r in rows]
    assert strip(parallel) == strip(serial)
    assert [r['slope_deg'] for r in parallel] == [0.0, 5.0]


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_ecn_episodes_do_not_depend_on_the_workers():
    from exo_controller.core.ecn_torch import make_network
    from exo_controller.core.network import NumpyEcn
    from exo_sim.core.ecn.dataset import collect_episodes, draw_episode_specs
    policy = resolve_policy('')
    ecn = NumpyEcn(make_network(4).double().state_dict())
    specs = draw_episode_specs(3, slope_deg=5.0, duration_s=1.0, seed=11)
    done = []
    serial = collect_episodes(specs, [policy], ecn)
    parallel = collect_episodes(specs, [policy], ecn, workers=2,
                                progress=lambda e, ep: done.append(e))
    assert sorted(done) == [0, 1, 2]
    for a, b in zip(serial, parallel):
        assert a.spec == b.spec
        np.testing.assert_array_equal(a.features, b.features)
        np.testing.assert_array_equal(a.tau_d_nm, b.tau_d_nm)
        np.testing.assert_array_equal(a.exo_nm, b.exo_nm)
