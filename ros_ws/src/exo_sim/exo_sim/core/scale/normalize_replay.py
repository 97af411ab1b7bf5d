"""VecNormalize's per-step updates of a whole rollout, computed at once (rollout-level PPO).

In lockstep collection stable-baselines3's VecNormalize updates its running statistics every
step: the observation statistics with the step's raw observations, the return statistics with
the discounted running return, and normalizes that step's observations and rewards with the
statistics including it. Rollout-level collection (:mod:`exo_sim.core.scale.rollout`) gets the
raw observations and rewards of every step of the rollout at once; :func:`replay_vecnormalize`
gives what those per-step updates would give, as array operations over the steps instead of
``n_steps`` Python iterations of VecNormalize's own calls (those cost about 0.1 s per 2,048-step
rollout in the learner, serial while the workers wait).

The running mean and variance after each step come from cumulative sums of the deviations from
the statistics at the start of the rollout (exact in real arithmetic: the union of the old
pseudo-samples and the new batches, which is what RunningMeanStd's update computes batch by
batch); they agree with the step-by-step updates to float64 rounding, not bit for bit.
"""

from __future__ import annotations

import numpy as np


def running_moments(mean0: np.ndarray, var0: np.ndarray, count0: float,
                    batches: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the running (mean, var, count) after each of ``batches``, one batch per step.

    What RunningMeanStd.update would hold after each batch.

    :param mean0: mean at the start, shape S (the statistics' shape).
    :param var0: variance at the start (population variance), shape S.
    :param count0: sample count at the start (RunningMeanStd starts at 1e-4).
    :param batches: shape (T, n, *S): step t contributes the n samples ``batches[t]``.
    :returns: ``means`` and ``vars`` of shape (T, *S), float64, and ``counts`` (T,): the
        statistics after steps 0..t included.
    """
    x = np.asarray(batches, dtype=np.float64)
    n_steps, n = x.shape[:2]
    counts = count0 + n * np.arange(1, n_steps + 1, dtype=np.float64)
    c = counts.reshape(-1, *([1] * (x.ndim - 2)))
    dev = x - mean0
    shift = np.cumsum(dev.sum(axis=1), axis=0) / c
    sq = np.cumsum((dev * dev).sum(axis=1), axis=0)
    # sum of squared deviations from the new mean = around mean0, less N * shift**2
    var = np.maximum((count0 * var0 + sq) / c - shift * shift, 0.0)
    return mean0 + shift, var, counts


def _set_rms(rms, mean: np.ndarray, var: np.ndarray, count: float) -> None:
    rms.mean = np.array(mean, dtype=np.float64)
    rms.var = np.array(var, dtype=np.float64)
    rms.count = float(count)


def replay_vecnormalize(vecnorm, raw_obs: np.ndarray, raw_rewards: np.ndarray,
                        dones: np.ndarray) -> dict:
    """Apply ``vecnorm``'s step_wait updates for T steps at once (module doc).

    Updates ``vecnorm.obs_rms``, ``ret_rms``, ``returns``, ``old_obs`` and ``old_reward`` to
    where T calls of its ``step_wait`` would leave them (``training``, ``norm_obs`` and
    ``norm_reward`` respected).

    :param raw_obs: (T, n_envs, obs_dim) raw next observations of every step.
    :param raw_rewards: (T, n_envs) raw rewards.
    :param dones: (T, n_envs) bool.
    :returns: ``obs`` (T, n_envs, obs_dim) float32, every step normalized with the statistics
        including it (raw where ``norm_obs`` is off); ``rewards`` (T, n_envs) float32
        normalized; ``obs_mean`` and ``obs_std`` (T, obs_dim): the statistics each step
        normalized with (None where ``norm_obs`` is off), for terminal observations.
    """
    n_steps = raw_obs.shape[0]
    out: dict = {'obs_mean': None, 'obs_std': None}
    if vecnorm.norm_obs:
        rms = vecnorm.obs_rms
        if vecnorm.training:
            means, var, counts = running_moments(rms.mean, rms.var, rms.count, raw_obs)
            _set_rms(rms, means[-1], var[-1], counts[-1])
        else:
            means = np.broadcast_to(rms.mean, (n_steps, *rms.mean.shape))
            var = np.broadcast_to(rms.var, (n_steps, *rms.var.shape))
        std = np.sqrt(var + vecnorm.epsilon)
        out['obs'] = np.clip((raw_obs - means[:, None]) / std[:, None], -vecnorm.clip_obs,
                             vecnorm.clip_obs).astype(np.float32)
        out['obs_mean'], out['obs_std'] = means, std
    else:
        out['obs'] = np.asarray(raw_obs)

    rewards64 = np.asarray(raw_rewards, dtype=np.float64)
    if vecnorm.training:
        # the discounted running return of every step, reset after an episode's end
        returns = np.empty_like(rewards64)
        ret = vecnorm.returns
        gamma = vecnorm.gamma
        for t in range(n_steps):
            ret = ret * gamma + rewards64[t]
            returns[t] = ret
            ret = np.where(dones[t], 0.0, ret)
        rms = vecnorm.ret_rms
        ret_means, ret_var, ret_counts = running_moments(rms.mean, rms.var, rms.count, returns)
        _set_rms(rms, ret_means[-1], ret_var[-1], ret_counts[-1])
        vecnorm.returns = ret
    else:
        ret_var = np.broadcast_to(vecnorm.ret_rms.var, (n_steps,))
        # step_wait zeroes the return of a finished episode also when not training
        vecnorm.returns = np.where(np.any(dones, axis=0), 0.0, vecnorm.returns)
    if vecnorm.norm_reward:
        rewards64 = np.clip(rewards64 / np.sqrt(ret_var[:, None] + vecnorm.epsilon),
                            -vecnorm.clip_reward, vecnorm.clip_reward)
    # float32, as VecNormalize.normalize_reward returns them
    out['rewards'] = rewards64.astype(np.float32)
    vecnorm.old_obs = raw_obs[-1]
    vecnorm.old_reward = raw_rewards[-1]
    return out
