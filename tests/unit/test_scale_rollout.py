"""Rollout-level PPO collection: worker segments, their merge, reproducibility per worker count."""

from __future__ import annotations

from functools import partial
import json

import numpy as np
import pytest

from exo_sim.core.errors import ConfigError
from exo_sim.core.hcn.env import ExoWalkEnv, TaskRanges
from exo_sim.core.scale.env_group import EnvGroup
from exo_sim.core.scale.workers import check_rollout_mode

# episodes of 15 steps (0.15 s) and falls: truncations and resets inside a short segment
_ENV = partial(ExoWalkEnv, TaskRanges(speed_mps=(0.8, 1.8), slopes_deg=(-5.0, 0.0, 5.0)),
               max_episode_steps=15)
_NET = {'net_arch': {'pi': [32, 32], 'vf': [32, 32]}, 'log_std_init': -1.0}


def _policy(obs_space, action_space):
    from stable_baselines3.common.policies import ActorCriticPolicy
    return ActorCriticPolicy(obs_space, action_space, lambda _: 0.0, **_NET)


def test_bad_rollout_modes_are_named():
    assert check_rollout_mode('worker') == 'worker'
    with pytest.raises(ConfigError, match="rollout must be one of lockstep, worker, overlap, "
                       "got 'x'"):
        check_rollout_mode('x')
    from exo_sim.core.hcn.train import TrainConfig
    with pytest.raises(ConfigError, match='rollout must be one of'):
        TrainConfig(out_dir='unused', rollout='async')


@pytest.mark.parametrize('form', ['numpy', 'torch'])
def test_a_segment_is_what_stepping_its_actions_gives(form):
    """Observations, rewards, dones, values and log-probs of a worker segment are consistent."""
    import torch as th
    from stable_baselines3.common.vec_env import DummyVecEnv
    from exo_sim.core.scale.segment import collect_segment, numpy_policy
    group = EnvGroup([_ENV, _ENV])
    group.reset([11, 12], [{}, {}])
    obs_space, action_space = group.spaces()
    policy = _policy(obs_space, action_space)
    rng = np.random.default_rng(0)
    stats = {'mean': rng.normal(size=obs_space.shape), 'var': rng.uniform(0.5, 2.0,
                                                                          obs_space.shape),
             'epsilon': 1e-8, 'clip_obs': 10.0}
    n_steps = 40
    spec = {'observation_space': obs_space, 'action_space': action_space, 'seed': 5}
    if form == 'numpy':
        arrays = numpy_policy(policy)
        assert arrays is not None
        form_request = {'numpy_policy': arrays}
    else:
        spec.update(policy_class=type(policy), policy_kwargs=_NET)
        form_request = {'weights': {k: v.numpy() for k, v in policy.state_dict().items()}}
    seg = collect_segment(group, {**form_request, 'obs_stats': stats, 'n_steps': n_steps,
                                  'spec': spec})
    assert seg['obs'].shape == (n_steps, 2, *obs_space.shape)
    assert seg['dones'].any(), 'the 15-step episodes must end inside the segment'

    def norm(o):
        return np.clip((o - stats['mean']) / np.sqrt(stats['var'] + 1e-8), -10.0, 10.0)

    reference = DummyVecEnv([_ENV, _ENV])
    reference.seed(11)  # environments 11 and 12, as the group's reset
    np.testing.assert_allclose(seg['obs'][0], norm(reference.reset()).astype(np.float32))
    truncated = 0
    for t in range(n_steps):
        obs, rewards, dones, infos = reference.step(np.clip(seg['actions'][t], action_space.low,
                                                            action_space.high))
        np.testing.assert_allclose(seg['next_obs'][t], obs, rtol=0, atol=0)
        np.testing.assert_array_equal(seg['rewards'][t], rewards)
        np.testing.assert_array_equal(seg['dones'][t], dones)
        if t + 1 < n_steps:
            np.testing.assert_allclose(seg['obs'][t + 1], norm(obs).astype(np.float32))
            np.testing.assert_array_equal(seg['episode_starts'][t + 1], dones)
        for i, info in enumerate(infos):
            if dones[i] and info.get('TimeLimit.truncated'):
                truncated += 1
                with th.no_grad():
                    value = policy.predict_values(
                        policy.obs_to_tensor(norm(info['terminal_observation']))[0])[0]
                assert seg['terminal_values'][t, i] == pytest.approx(float(value), abs=1e-6)
            else:
                assert seg['terminal_values'][t, i] == 0.0
    assert seg['episode_starts'][0].all()
    assert truncated > 0
    # the values and log-probabilities are the policy's for the observations it saw
    with th.no_grad():
        values, log_probs, _ = policy.evaluate_actions(
            th.as_tensor(seg['obs'].reshape(-1, *obs_space.shape)),
            th.as_tensor(seg['actions'].reshape(-1, *action_space.shape)))
    np.testing.assert_allclose(values.numpy().reshape(-1), seg['values'].reshape(-1),
                               atol=1e-5)
    np.testing.assert_allclose(log_probs.numpy(), seg['log_probs'].reshape(-1), atol=1e-4)
    group.close()


def test_a_numpy_form_worker_never_imports_torch():
    """The worker side of an MLP policy runs without torch (seconds of start-up per worker)."""
    import subprocess
    import sys
    from exo_sim.core.scale.segment import numpy_policy
    group = EnvGroup([_ENV])
    obs_space, action_space = group.spaces()
    group.close()
    import pickle
    request = pickle.dumps({'numpy_policy': numpy_policy(_policy(obs_space, action_space)),
                            'obs_stats': None, 'n_steps': 5,
                            'spec': {'observation_space': obs_space,
                                     'action_space': action_space, 'seed': 1}})
    code = (
        'import pickle, sys\n'
        'from functools import partial\n'
        'from exo_sim.core.hcn.env import ExoWalkEnv, TaskRanges\n'
        'from exo_sim.core.scale.env_group import EnvGroup\n'
        'group = EnvGroup([partial(ExoWalkEnv, TaskRanges(speed_mps=(1.0, 1.2)))])\n'
        'group.reset([0], [{}])\n'
        'seg = group.collect_rollout(pickle.loads(sys.stdin.buffer.read()))\n'
        'assert seg["obs"].shape[0] == 5\n'
        'print("torch" in sys.modules)\n')
    done = subprocess.run([sys.executable, '-c', code], input=request, capture_output=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr.decode()
    assert done.stdout.decode().strip() == 'False'


def test_rollout_ppo_needs_grouped_environments():
    from stable_baselines3.common.vec_env import DummyVecEnv
    from exo_sim.core.scale.rollout import RolloutPPO
    model = RolloutPPO('MlpPolicy', DummyVecEnv([_ENV]), n_steps=16, batch_size=16,
                       device='cpu')
    with pytest.raises(ConfigError, match='needs a GroupedVecEnv.*got DummyVecEnv'):
        model.learn(16)


_SIZE = dict(total_steps=256, n_envs=2, n_steps=64, batch_size=64, n_epochs=1,
             checkpoint_s=1e9)


def _trained_bytes(out) -> bytes:
    return (out / 'policy_latest' / 'policy.safetensors').read_bytes()


@pytest.mark.parametrize('mode', ['worker', 'overlap'])
def test_rollout_training_is_reproducible_for_a_worker_count(tmp_path, mode):
    from exo_sim.core.hcn.train import train, TrainConfig
    weights = []
    for name, workers in (('a', 2), ('b', 2)):
        summary = train(TrainConfig(out_dir=str(tmp_path / name), seed=3, workers=workers,
                                    rollout=mode, **_SIZE), progress=False)
        weights.append(_trained_bytes(tmp_path / name))
    assert weights[0] == weights[1]  # same seed, same worker count
    card = json.loads((tmp_path / 'a' / 'policy_latest' / 'policy_card.json').read_text())
    assert card['training']['config']['rollout'] == mode
    rows = (tmp_path / 'a' / 'progress.csv').read_text().splitlines()
    assert [r.split(',')[0] for r in rows[1:]] == ['128', '256']
    assert len(summary['rollout_timings']) == 2
    assert all('learner_update_cpu_s' in t for t in summary['rollout_timings'])


def test_overlap_and_worker_modes_train_different_weights(tmp_path):
    """The lag changes the data of every rollout after the first, so the weights differ."""
    from exo_sim.core.hcn.train import train, TrainConfig
    for mode in ('worker', 'overlap'):
        train(TrainConfig(out_dir=str(tmp_path / mode), seed=3, workers=2, rollout=mode,
                          **_SIZE), progress=False)
    assert _trained_bytes(tmp_path / 'worker') != _trained_bytes(tmp_path / 'overlap')


def _grouped(workers: int):
    from stable_baselines3.common.vec_env import VecNormalize
    from exo_sim.core.scale.vec_env import make_vec_env
    return VecNormalize(make_vec_env([_ENV, _ENV], workers=workers, grouped=True))


@pytest.mark.parametrize('overlap', [False, True])
def test_overlap_collects_each_rollout_with_the_policy_one_update_behind(overlap):
    """Rollout j's log-probs are those of the policy before update j - 1 (overlap) or j."""
    import copy
    import torch as th
    from exo_sim.core.scale.rollout import OverlapRolloutPPO, RolloutPPO

    class Probe(OverlapRolloutPPO if overlap else RolloutPPO):
        def train(self):
            # called with rollout j in the buffer and the policy after j updates
            buf = self.rollout_buffer
            obs = th.as_tensor(buf.observations.reshape(-1, *self.observation_space.shape))
            actions = th.as_tensor(buf.actions.reshape(-1, *self.action_space.shape))
            snapshot = copy.deepcopy(self.policy.state_dict())
            self.snapshots.append(snapshot)
            errors = []
            for state in self.snapshots:
                self.policy.load_state_dict(state)
                with th.no_grad():
                    _, log_probs, _ = self.policy.evaluate_actions(obs, actions)
                errors.append(float(np.abs(log_probs.numpy()
                                           - buf.log_probs.reshape(-1)).max()))
            self.policy.load_state_dict(snapshot)
            self.errors.append(errors)
            super().train()

    venv = _grouped(2)
    try:
        model = Probe('MlpPolicy', venv, n_steps=32, batch_size=32, n_epochs=2, seed=1,
                      device='cpu', learning_rate=3e-3, policy_kwargs=_NET)
        model.snapshots, model.errors = [], []
        model.learn(4 * 32 * 2)
        assert model._collecting is None and not venv.venv.in_flight
    finally:
        venv.close()
    assert len(model.errors) == 4
    for j, errors in enumerate(model.errors):
        behaviour = max(j - 1, 0) if overlap else j
        assert errors[behaviour] < 1e-4, (j, errors)
        others = [e for i, e in enumerate(errors) if i != behaviour]
        # the other policies of the run give other log-probabilities
        assert all(e > 1e-3 for e in others), (j, errors)


def test_a_lagged_rollout_is_updated_against_the_policy_it_starts_from():
    """Decoupled PPO: ratio against the proximal policy, advantages x pi_prox / pi_behav."""
    import torch as th
    from exo_sim.core.scale.rollout import OverlapRolloutPPO

    class Probe(OverlapRolloutPPO):
        def _proximal_correction(self):
            buf = self.rollout_buffer
            before = (buf.log_probs.copy(), buf.advantages.copy(), buf.returns.copy())
            super()._proximal_correction()
            obs = th.as_tensor(buf.observations.reshape(-1, *self.observation_space.shape))
            actions = th.as_tensor(buf.actions.reshape(-1, *self.action_space.shape))
            with th.no_grad():
                _, current, _ = self.policy.evaluate_actions(obs, actions)
            self.seen.append((before, (buf.log_probs.copy(), buf.advantages.copy(),
                                       buf.returns.copy()), current.numpy()))

    venv = _grouped(2)
    try:
        model = Probe('MlpPolicy', venv, n_steps=32, batch_size=32, n_epochs=2, seed=1,
                      device='cpu', learning_rate=3e-3, policy_kwargs=_NET)
        model.seen = []
        model.learn(3 * 32 * 2)
    finally:
        venv.close()
    # the first rollout has no lag: no correction, the stock update
    assert len(model.seen) == 2
    for (log_b, adv_b, ret_b), (log_a, adv_a, ret_a), current in model.seen:
        np.testing.assert_allclose(log_a.reshape(-1), current, atol=1e-6)
        assert np.abs(log_a - log_b).max() > 1e-3  # the lag is there
        np.testing.assert_allclose(adv_a, adv_b * np.exp(log_a - log_b), rtol=1e-5)
        np.testing.assert_array_equal(ret_a, ret_b)


def test_a_group_takes_no_second_call_while_one_is_in_flight():
    from exo_sim.core.scale.vec_env import make_vec_env
    venv = make_vec_env([_ENV, _ENV], workers=2, grouped=True)
    try:
        venv.reset()
        venv.submit({0: ('get_attr', [0], 'max_episode_steps')})
        with pytest.raises(RuntimeError, match=r'group\(s\) \[0\] still have a call'):
            venv.env_method('set_assist_scale', 0.5)
        with pytest.raises(RuntimeError, match=r'group\(s\) \[1\] have no call in flight'):
            venv.wait([0, 1])
        assert venv.wait([0]) == {0: [15]}
        assert venv.in_flight == set()
        venv.env_method('set_assist_scale', 0.5)  # idle again
    finally:
        venv.close()


def test_an_overlap_run_resumes_from_its_checkpoint(tmp_path):
    from exo_sim.core.hcn.train import train, TrainConfig
    out = tmp_path / 'run'
    train(TrainConfig(out_dir=str(out), seed=3, workers=2, rollout='overlap', **_SIZE),
          progress=False)
    more = {**_SIZE, 'total_steps': 512}
    summary = train(TrainConfig(out_dir=str(out), seed=3, workers=2, rollout='overlap',
                                resume=True, **more), progress=False)
    assert summary['steps'] == 512
    rows = (out / 'progress.csv').read_text().splitlines()
    assert [r.split(',')[0] for r in rows[1:]] == ['128', '256', '384', '512']
    state = json.loads((out / 'train_state.json').read_text())
    assert state['steps'] == 512 and state['last_checkpoint'].endswith('ppo_512.zip')
