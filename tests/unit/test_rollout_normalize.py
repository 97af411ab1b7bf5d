"""The VecNormalize replay of rollout-level PPO equals T calls of VecNormalize.step_wait."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from exo_sim.core.scale.normalize_replay import replay_vecnormalize, running_moments

N_ENVS, OBS_DIM, T = 3, 5, 60


class _Replay:
    """A VecEnv stub whose step_wait returns prepared raw steps (what the workers sent)."""

    def __init__(self, obs, rewards, dones, terminal):
        from stable_baselines3.common.vec_env import VecEnv

        class Env(VecEnv):
            def __init__(self):
                super().__init__(N_ENVS, spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32),
                                 spaces.Box(-1.0, 1.0, (1,), np.float32))
                self.t = 0

            def reset(self):
                return np.zeros((N_ENVS, OBS_DIM), np.float32)

            def step_async(self, actions):
                pass

            def step_wait(self):
                t, self.t = self.t, self.t + 1
                infos = [{'terminal_observation': terminal[t, i]} if dones[t, i] else {}
                         for i in range(N_ENVS)]
                return obs[t], rewards[t], dones[t], infos

            def close(self):
                pass

            def get_attr(self, *a, **k):
                return [None] * N_ENVS

            def set_attr(self, *a, **k):
                pass

            def env_method(self, *a, **k):
                return [None] * N_ENVS

            def env_is_wrapped(self, *a, **k):
                return [False] * N_ENVS

        self.env = Env()


def _data(seed: int):
    rng = np.random.default_rng(seed)
    # offset means and unequal scales per dimension: the shifted sums must stay accurate
    obs = (rng.normal(size=(T, N_ENVS, OBS_DIM)) * [0.01, 1, 5, 0.2, 3]
           + [1.0, -4.0, 20.0, 0.0, 0.5]).astype(np.float32)
    rewards = rng.uniform(-1.0, 3.0, size=(T, N_ENVS)).astype(np.float32)
    dones = rng.random((T, N_ENVS)) < 0.08
    terminal = rng.normal(size=(T, N_ENVS, OBS_DIM)).astype(np.float32)
    return obs, rewards, dones, terminal


def _vecnorm(data, **kwargs):
    from stable_baselines3.common.vec_env import VecNormalize
    vn = VecNormalize(_Replay(*data).env, gamma=0.97, clip_obs=10.0, **kwargs)
    # statistics from an earlier rollout
    if vn.norm_obs:
        vn.obs_rms.mean = np.linspace(0.5, -1.0, OBS_DIM)
        vn.obs_rms.var = np.linspace(0.2, 4.0, OBS_DIM)
        vn.obs_rms.count = 400.0
    vn.ret_rms.mean, vn.ret_rms.var, vn.ret_rms.count = np.float64(2.0), np.float64(9.0), 300.0
    vn.returns = np.array([1.0, -0.5, 4.0])
    return vn


@pytest.mark.parametrize('kwargs', [{}, {'training': False}, {'norm_obs': False},
                                    {'norm_reward': False}])
def test_the_replay_equals_step_by_step_vecnormalize(kwargs):
    data = _data(1)
    obs, rewards, dones, terminal = data
    stock, mine = _vecnorm(data, **kwargs), _vecnorm(data, **kwargs)
    assert dones.any()
    steps = [stock.step_wait() for _ in range(T)]
    out = replay_vecnormalize(mine, obs, rewards, dones)
    np.testing.assert_allclose(out['obs'], np.stack([s[0] for s in steps]), rtol=1e-6,
                               atol=1e-6)
    assert out['obs'].dtype == np.float32
    np.testing.assert_allclose(out['rewards'], np.stack([s[1] for s in steps]), rtol=1e-9)
    # stock RunningMeanStd takes float32 batch moments of float32 observations: 1e-7
    pairs = [(mine.ret_rms, stock.ret_rms, 1e-10)]
    if mine.norm_obs:
        pairs.append((mine.obs_rms, stock.obs_rms, 1e-7))
    for a, b, rtol in pairs:
        np.testing.assert_allclose(a.mean, b.mean, rtol=rtol, atol=1e-9)
        np.testing.assert_allclose(a.var, b.var, rtol=rtol)
        assert a.count == pytest.approx(b.count)
    np.testing.assert_allclose(mine.returns, stock.returns, rtol=1e-12)
    np.testing.assert_array_equal(mine.old_reward, stock.old_reward)
    # the terminal observations are normalized with the statistics of their step
    for t, i in zip(*np.nonzero(dones)):
        expected = steps[t][3][i]['terminal_observation']
        if out['obs_mean'] is None:
            np.testing.assert_array_equal(expected, terminal[t, i])
        else:
            got = np.clip((terminal[t, i] - out['obs_mean'][t]) / out['obs_std'][t], -10, 10)
            np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6)


def test_running_moments_of_one_batch_are_its_mean_and_variance():
    x = np.random.default_rng(2).normal(3.0, 2.0, size=(1, 500, 4))
    means, var, counts = running_moments(np.zeros(4), np.ones(4), 0.0, x)
    np.testing.assert_allclose(means[0], x[0].mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(var[0], x[0].var(axis=0), rtol=1e-10)
    assert counts.tolist() == [500.0]
