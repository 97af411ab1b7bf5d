"""Rollout-level PPO collection: each worker collects its environments' whole rollout segment.

The lockstep path (:class:`~exo_sim.core.scale.vec_env.GroupedVecEnv` under stock PPO) sends
one message per worker per environment step and runs policy inference and VecNormalize in the
learner between steps. Here, once per rollout, the learner sends every worker the current
policy (numpy arrays for stable-baselines3's MLP Gaussian policies, else the weights) and the
observation-normalization statistics; the worker runs ``n_steps`` steps of its environments on
its own (:func:`~exo_sim.core.scale.segment.collect_segment`: a copy of the policy, actions
sampled from the worker's own generator) and sends back the segment: the normalized
observations the policy saw, actions, values, log-probabilities, raw rewards and observations,
episode starts, dones, infos, and the values of truncated episodes' terminal observations.
:class:`RolloutPPO` (a stable-baselines3 PPO whose ``collect_rollouts`` is replaced; the update
is stock) merges the segments into the RolloutBuffer with array operations (no per-step Python
work but the callbacks').

What differs from the lockstep path (docs/scaling.md):

- Observations are normalized with the statistics frozen at the start of the rollout; after
  the rollout the learner computes the running statistics after every step from the raw
  observations (:mod:`~exo_sim.core.scale.normalize_replay`), so they end where lockstep would
  have left them for the same data (to float rounding).
- Reward normalization is the lockstep one: each step's reward is normalized with the
  running-return statistics including that step, computed the same way after the rollout.
- Truncated episodes bootstrap with the value of their terminal observation computed in the
  worker (frozen statistics) instead of with the learner's running statistics.
- The action noise comes from one generator per worker (seeded from the PPO seed, the
  worker's first environment index and the step count when the worker got its policy), not
  from the learner's: results depend on the worker count. The same seed and the same worker
  count give the same weights bit for bit.

:class:`OverlapRolloutPPO` (``train-hcn --rollout overlap``) also keeps the workers busy during
the PPO update: as soon as rollout k is merged, the learner sends the workers its current
policy (not yet updated on rollout k) and they collect rollout k + 1 with it while the learner
runs the update on rollout k. Every rollout after the first is so collected by a policy one
update older (the behaviour policy) than the one its own update starts from (the proximal
policy). Stock PPO would clip its ratio against the behaviour policy, so an update would start
with the previous update's change already using up part of its clipping range (two updates
sharing one trust region); instead the update uses the decoupled objective of Hilton et al.
(2021, "Batch size-invariance for policy optimization"): the ratio is taken and clipped
against the proximal policy, and each sample's advantage is weighted by pi_prox / pi_behav
(:meth:`RolloutPPO._proximal_correction`, applied to the buffer before the stock update; with
no lag the objective is stock PPO's). GAE uses the values the workers recorded. The lag is
fixed by the order of the calls, not by timing, so the same seed and worker count still give
the same weights bit for bit. The callbacks' ``on_rollout_start`` of
rollout k + 1 runs before the update on rollout k (``num_timesteps`` is the same before and
after it), since the environments are set up for a rollout (curriculum ranges) before the
workers start it.
"""

from __future__ import annotations

import time
from typing import Any

from gymnasium import spaces
import numpy as np
from stable_baselines3 import PPO
import torch as th

from exo_sim.core.errors import ConfigError
from exo_sim.core.scale.normalize_replay import replay_vecnormalize
from exo_sim.core.scale.segment import numpy_policy


def _merge(segments: list[dict]) -> dict:
    """Concatenate the groups' segments along the environment axis (groups in order)."""
    merged = {k: np.concatenate([s[k] for s in segments], axis=1)
              for k in segments[0] if k not in ('infos', 'last_values', 'cpu_s', 'wall_s')}
    merged['last_values'] = np.concatenate([s['last_values'] for s in segments])
    n_steps = len(segments[0]['infos'])
    merged['infos'] = [[info for s in segments for info in s['infos'][t]]
                       for t in range(n_steps)]
    return merged


def _fill_buffer(buffer, seg: dict, rewards: np.ndarray) -> None:
    """Write a whole merged rollout into a stock RolloutBuffer (what ``n_steps`` adds do).

    :param rewards: (n_steps, n_envs) the rewards to store (normalized, bootstrapped).
    """
    n_steps = seg['obs'].shape[0]
    if n_steps != buffer.buffer_size or seg['obs'].shape[1] != buffer.n_envs:
        raise ValueError(f'a rollout of {seg["obs"].shape[:2]} steps x environments does not '
                         f'fit a buffer of {(buffer.buffer_size, buffer.n_envs)}')
    buffer.observations[:] = seg['obs'].reshape(buffer.observations.shape)
    buffer.actions[:] = seg['actions'].reshape(buffer.actions.shape)
    buffer.rewards[:] = rewards
    buffer.episode_starts[:] = seg['episode_starts']
    buffer.values[:] = seg['values']
    buffer.log_probs[:] = seg['log_probs']
    buffer.pos = n_steps
    buffer.full = True


def _grouped_env(env) -> tuple[Any, Any]:
    """(VecNormalize or None, GroupedVecEnv) of ``env``.

    :raises ConfigError: ``env`` is neither a GroupedVecEnv nor a VecNormalize over one.
    """
    from stable_baselines3.common.vec_env import VecNormalize
    from exo_sim.core.scale.vec_env import GroupedVecEnv
    if isinstance(env, GroupedVecEnv):
        return None, env
    if isinstance(env, VecNormalize) and isinstance(env.venv, GroupedVecEnv):
        return env, env.venv
    raise ConfigError('rollout-level collection needs a GroupedVecEnv, optionally in a '
                      f'VecNormalize; got {type(env).__name__}')


class RolloutPPO(PPO):
    """PPO whose rollouts are collected by the workers (module doc); the update is stock.

    The training env must be a GroupedVecEnv, optionally wrapped in one VecNormalize.
    ``rollout_timings`` gets one dict per rollout: ``worker_cpu_s`` and ``worker_wall_s`` (per
    worker), ``learner_wait_s`` (learner wall time waiting for the segments),
    ``learner_merge_cpu_s`` (its CPU time merging them into the buffer, callbacks included),
    and ``learner_update_cpu_s`` / ``learner_update_wall_s`` (the PPO update on that rollout,
    while the workers wait, or with :attr:`overlap` collect the next rollout), all in s.
    """

    rollout_timings: list[dict]
    #: whether the workers collect the next rollout during the update (OverlapRolloutPPO)
    overlap = False
    #: the GroupedVecEnv whose workers are collecting the next rollout, None when none is
    _collecting = None
    #: whether the rollout in the buffer was collected by the policy before the last update
    _lagged = False

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), 'rollout_timings', '_collecting', '_lagged']

    def learn(self, *args, **kwargs):
        """Stock ``learn``; a rollout still being collected when it ends is waited for, dropped."""
        try:
            return super().learn(*args, **kwargs)
        finally:
            self._drop_collecting()

    def _drop_collecting(self) -> None:
        venv, self._collecting = self._collecting, None
        if venv is not None and venv.in_flight:
            try:
                venv.wait(sorted(venv.in_flight))
            except Exception:  # a lost or failed worker: the error that ended learn() stands
                pass

    def train(self) -> None:
        """Run the stock PPO update, timed into the newest ``rollout_timings`` entry."""
        cpu0, wall0 = time.process_time(), time.monotonic()
        if self._lagged:
            self._proximal_correction()
        super().train()
        timings = getattr(self, 'rollout_timings', None)
        if timings:
            timings[-1]['learner_update_cpu_s'] = round(time.process_time() - cpu0, 3)
            timings[-1]['learner_update_wall_s'] = round(time.monotonic() - wall0, 3)

    def _proximal_correction(self) -> None:
        """Turn the buffer of a lagged rollout into the decoupled PPO objective (module doc).

        The buffer's log-probabilities become the current (proximal) policy's and every
        advantage is multiplied by pi_prox / pi_behav of its sample, so that the stock update's
        ``min(A * r, A * clip(r))`` with ``r = pi / pi_prox`` is the decoupled objective
        (for weights w > 0, ``min(w A r, w A clip(r)) = w min(A r, A clip(r))``). The stock
        update normalizes the weighted advantages per minibatch. Returns (the value targets)
        are not weighted.
        """
        buf = self.rollout_buffer
        obs = th.as_tensor(buf.observations.reshape(-1, *self.observation_space.shape))
        actions = th.as_tensor(buf.actions.reshape(-1, *self.action_space.shape))
        with th.no_grad():
            _, log_prox, _ = self.policy.evaluate_actions(obs, actions)
        log_prox = log_prox.cpu().numpy().reshape(buf.log_probs.shape)
        buf.advantages *= np.exp(log_prox - buf.log_probs).astype(buf.advantages.dtype)
        buf.log_probs[:] = log_prox

    def _rollout_request(self, venv, vecnorm) -> dict:
        arrays = numpy_policy(self.policy)
        # copies: a request may travel while the update changes the policy (overlap)
        policy = ({'numpy_policy': arrays} if arrays is not None else
                  {'weights': {k: v.detach().cpu().numpy().copy()
                               for k, v in self.policy.state_dict().items()}})
        stats = None
        if vecnorm is not None and vecnorm.norm_obs:
            stats = {'mean': vecnorm.obs_rms.mean.copy(), 'var': vecnorm.obs_rms.var.copy(),
                     'epsilon': vecnorm.epsilon, 'clip_obs': vecnorm.clip_obs}
        return {**policy, 'obs_stats': stats, 'n_steps': self.n_steps}

    def _spec(self, group_start: int, *, torch_copy: bool) -> dict:
        seed = int(np.random.SeedSequence(
            [self.seed or 0, group_start, int(self.num_timesteps)]).generate_state(1)[0])
        spec = {'observation_space': self.observation_space, 'action_space': self.action_space,
                'seed': seed}
        if torch_copy:
            # unpickling these imports torch in the worker: only for a policy without a
            # numpy form
            spec.update(policy_class=type(self.policy), policy_kwargs=self.policy_kwargs)
        return spec

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        """Collect ``n_rollout_steps`` per environment in the workers (module doc)."""
        vecnorm, venv = _grouped_env(env)
        if not isinstance(self.action_space, spaces.Box) or self.policy.squash_output:
            raise ConfigError('rollout-level collection supports Box actions without '
                              f'squashing; got {self.action_space}')
        if self.use_sde:
            raise ConfigError('rollout-level collection does not support gSDE')
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        # a rollout collected ahead was started before the last update: one update of lag
        self._lagged = self._collecting is venv
        if not self._lagged:
            # nothing collected ahead (the first rollout, or after a resume): start it now
            self._drop_collecting()
            callback.on_rollout_start()
            self._start_collecting(venv, vecnorm, n_rollout_steps)
        self._collecting = None
        wait0 = time.monotonic()
        results = venv.wait(list(range(len(venv.groups))))
        wait_s = time.monotonic() - wait0
        cpu0 = time.process_time()
        for k in results:
            venv.rollout_ready[k] = True
        seg = _merge([results[k] for k in range(len(venv.groups))])

        n_envs = env.num_envs
        if vecnorm is not None:
            norm = replay_vecnormalize(vecnorm, seg['next_obs'], seg['rewards'], seg['dones'])
            new_obs, rewards = norm['obs'], norm['rewards']
        else:
            norm = None
            new_obs, rewards = seg['next_obs'], seg['rewards']
        all_dones = seg['dones']
        for t, i in zip(*np.nonzero(all_dones)):
            info = seg['infos'][t][i]
            if norm is not None and norm['obs_mean'] is not None and (
                    'terminal_observation' in info):
                info['terminal_observation'] = np.clip(
                    (info['terminal_observation'] - norm['obs_mean'][t]) / norm['obs_std'][t],
                    -vecnorm.clip_obs, vecnorm.clip_obs).astype(np.float32)
        # the callbacks see the per-step locals of a lockstep rollout, in step order
        for t in range(n_rollout_steps):
            dones, infos = all_dones[t], seg['infos'][t]
            if vecnorm is not None:
                vecnorm.old_obs, vecnorm.old_reward = seg['next_obs'][t], seg['rewards'][t]
            self.num_timesteps += n_envs
            callback.update_locals({'new_obs': new_obs[t], 'rewards': rewards[t],
                                    'dones': dones, 'infos': infos,
                                    'actions': seg['actions'][t], 'n_steps': t})
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
        # truncated episodes bootstrap with their terminal value (0 elsewhere)
        _fill_buffer(rollout_buffer, seg, rewards + self.gamma * seg['terminal_values'])
        self._last_obs = new_obs[-1]
        self._last_episode_starts = dones
        values = th.as_tensor(seg['last_values'])
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        if not hasattr(self, 'rollout_timings'):
            self.rollout_timings = []
        self.rollout_timings.append({
            'worker_cpu_s': [round(results[k]['cpu_s'], 3) for k in sorted(results)],
            'worker_wall_s': [round(results[k]['wall_s'], 3) for k in sorted(results)],
            'learner_wait_s': round(wait_s, 3),
            'learner_merge_cpu_s': round(time.process_time() - cpu0, 3)})
        callback.update_locals({'new_obs': new_obs[-1], 'dones': dones, 'values': values})
        callback.on_rollout_end()
        if self.overlap and self.num_timesteps < self._total_timesteps:
            # the next rollout, with the policy before this rollout's update (module doc)
            callback.on_rollout_start()
            self._start_collecting(venv, vecnorm, n_rollout_steps)
        return True

    def _start_collecting(self, venv, vecnorm, n_steps: int) -> None:
        """Send every worker the request of its next segment (the policy as it is now)."""
        request = self._rollout_request(venv, vecnorm)
        request['n_steps'] = n_steps
        calls = {}
        for k, group in enumerate(venv.groups):
            req = dict(request)
            if not venv.rollout_ready[k]:
                req['spec'] = self._spec(group.start, torch_copy='weights' in request)
            calls[k] = ('collect_rollout', req)
        venv.submit(calls)
        self._collecting = venv


class OverlapRolloutPPO(RolloutPPO):
    """RolloutPPO whose workers collect rollout k + 1 during the update on rollout k.

    The policy of the workers lags the learner's by one update (module doc).
    """

    overlap = True


#: The PPO class of each rollout-level ``train-hcn --rollout`` mode.
ALGORITHMS = {'worker': RolloutPPO, 'overlap': OverlapRolloutPPO}
