"""The worker side of rollout-level PPO collection: one worker's whole rollout segment.

:func:`collect_segment` runs in a worker (:class:`~exo_sim.core.scale.env_group.EnvGroup`): with
a copy of the learner's policy (stable-baselines3's MLP Gaussian policies as numpy arrays, run
without importing torch, actions sampled from the worker's own generator; other policies as a
torch copy) and the observation statistics frozen at the start of the rollout, it steps the
group's environments ``n_steps`` times and returns the segment. The learner side is
:mod:`exo_sim.core.scale.rollout`.
"""

from __future__ import annotations

import time

import numpy as np


def _zero_schedule(_progress: float) -> float:
    """Learning-rate schedule of a worker's policy copy, which is never trained."""
    return 0.0


def _normalizer(stats: dict | None):
    """Return VecNormalize's observation normalization with frozen statistics (None: identity)."""
    if stats is None:
        return lambda obs: obs
    mean, var = stats['mean'], stats['var']
    scale = np.sqrt(var + stats['epsilon'])
    clip = stats['clip_obs']
    return lambda obs: np.clip((obs - mean) / scale, -clip, clip)


class _TorchActor:
    """The policy's own forward pass (torch's global generator draws the action noise)."""

    def __init__(self, policy) -> None:
        self.policy = policy

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import torch as th
        from stable_baselines3.common.utils import obs_as_tensor
        with th.no_grad():
            actions, values, log_probs = self.policy(obs_as_tensor(obs, self.policy.device))
        return (actions.cpu().numpy(), values.cpu().numpy().reshape(-1),
                log_probs.cpu().numpy().reshape(-1))

    def values(self, obs: np.ndarray) -> np.ndarray:
        import torch as th
        with th.no_grad():
            return self.policy.predict_values(
                self.policy.obs_to_tensor(obs)[0]).cpu().numpy().reshape(-1)


class _NumpyActor:
    """The same MLP policy in numpy float32, its Gaussian noise from a numpy generator.

    A forward pass of the 128x128 policy on a few observations costs about 1 ms in torch
    (per-call overhead), paid once per step in every worker; numpy's costs a fraction of it.
    The learner converts its policy (:func:`numpy_policy`), so a worker that runs this form
    never imports torch.

    :param arrays: :func:`numpy_policy` of the learner's policy.
    :param rng: the generator of the action noise (kept across rollouts).
    """

    def __init__(self, arrays: dict, rng: np.random.Generator) -> None:
        self.rng = rng
        self.obs_dim = int(arrays['obs_dim'])
        self.pi, self.vf = arrays['pi'], arrays['vf']
        self.action, self.value = arrays['action'], arrays['value']
        self.std = np.exp(np.asarray(arrays['log_std'], dtype=np.float32))
        self.log_norm = (np.log(self.std) + np.float32(0.5 * np.log(2 * np.pi))).sum()

    @staticmethod
    def _linear(m) -> tuple[np.ndarray, np.ndarray]:
        return (m.weight.detach().cpu().numpy().T.copy(), m.bias.detach().cpu().numpy().copy())

    @classmethod
    def _layers(cls, seq) -> list:
        import torch as th
        out = []
        for m in seq:
            if isinstance(m, th.nn.Linear):
                out.append(('linear', *cls._linear(m)))
            elif isinstance(m, th.nn.Tanh):
                out.append(('tanh',))
            elif isinstance(m, th.nn.ReLU):
                out.append(('relu',))
            else:
                raise TypeError(f'no numpy form for {type(m).__name__}')
        return out

    @staticmethod
    def supports(policy) -> bool:
        """Whether ``policy`` is an MLP actor-critic with a diagonal Gaussian this class runs."""
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.torch_layers import FlattenExtractor
        if not (isinstance(policy.action_dist, DiagGaussianDistribution)
                and type(policy.features_extractor) is FlattenExtractor
                and policy.share_features_extractor and len(policy.observation_space.shape) == 1):
            return False
        try:
            _NumpyActor._layers(policy.mlp_extractor.policy_net)
            _NumpyActor._layers(policy.mlp_extractor.value_net)
        except TypeError:
            return False
        return True

    @staticmethod
    def _run(layers: list, x: np.ndarray) -> np.ndarray:
        for layer in layers:
            if layer[0] == 'linear':
                x = x @ layer[1] + layer[2]
            elif layer[0] == 'tanh':
                x = np.tanh(x)
            else:
                x = np.maximum(x, 0.0)
        return x

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(obs, dtype=np.float32)
        mean = self._run(self.pi, x) @ self.action[0] + self.action[1]
        noise = self.rng.standard_normal(mean.shape, dtype=np.float32)
        actions = mean + self.std * noise
        log_probs = -0.5 * (noise * noise).sum(axis=1) - self.log_norm
        return actions, self.values(x), log_probs

    def values(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        return (self._run(self.vf, x) @ self.value[0] + self.value[1]).reshape(-1)


def numpy_policy(policy) -> dict | None:
    """Return the arrays of ``policy`` that :class:`_NumpyActor` runs (learner side), or None.

    :returns: ``pi`` and ``vf`` (the MLP layers: ('linear', W (in, out), b) / ('tanh',) /
        ('relu',)), ``action`` and ``value`` (W, b of the heads), ``log_std``, ``obs_dim``;
        None for a policy without a numpy form (:meth:`_NumpyActor.supports`).
    """
    if not _NumpyActor.supports(policy):
        return None
    ext = policy.mlp_extractor
    return {'pi': _NumpyActor._layers(ext.policy_net), 'vf': _NumpyActor._layers(ext.value_net),
            'action': _NumpyActor._linear(policy.action_net),
            'value': _NumpyActor._linear(policy.value_net),
            'log_std': policy.log_std.detach().cpu().numpy().astype(np.float32),
            'obs_dim': policy.observation_space.shape[0]}


def _torch_policy(group, spec: dict, weights: dict):
    """Return the worker's torch copy of the learner's policy (built on the first request)."""
    import torch as th
    state = group.rollout_state
    if state.get('policy') is None:
        th.set_num_threads(1)
        policy = spec['policy_class'](spec['observation_space'], spec['action_space'],
                                      _zero_schedule, **spec['policy_kwargs'])
        policy.set_training_mode(False)
        th.manual_seed(state['seed'])
        state['policy'] = policy
    # a copy: arrays from Ray's object store are read-only
    state['policy'].load_state_dict({k: th.tensor(v) for k, v in weights.items()})
    return state['policy']


def collect_segment(group, request: dict) -> dict:
    """Run ``request['n_steps']`` steps of every environment of ``group`` (worker side).

    :param group: the worker's :class:`~exo_sim.core.scale.env_group.EnvGroup`, reset at least
        once (the segment continues from its newest observations).
    :param request: the policy, as ``numpy_policy`` (:func:`numpy_policy`: the worker runs it
        without torch) or else ``weights`` (policy state dict, name -> numpy array, for a
        torch copy); ``obs_stats`` (None, or ``mean``, ``var``, ``epsilon``, ``clip_obs``),
        ``n_steps``, and in the first request a worker gets, ``spec`` (``seed``,
        ``observation_space``, ``action_space``; for a torch copy also ``policy_class`` and
        ``policy_kwargs``).
    :returns: arrays with leading shape (n_steps, environments of the group): ``obs``
        (normalized, what the policy saw), ``actions`` (unclipped), ``values``, ``log_probs``,
        ``rewards`` (raw), ``episode_starts``, ``dones``, ``next_obs`` (raw), ``terminal_values``
        (the value of a truncated episode's last observation, else 0); ``infos`` (n_steps lists
        of dicts); ``last_values`` (of the final observations); ``cpu_s`` and ``wall_s`` (the
        worker's process CPU time and wall time for the segment, s).
    :raises RuntimeError: no policy yet, or the environments were never reset.
    """
    cpu0, wall0 = time.process_time(), time.monotonic()
    spec = request.get('spec')
    if spec is not None:
        generator_seed = int(spec['seed'])
        group.rollout_state = {'spec': spec, 'seed': generator_seed, 'policy': None,
                               'rng': np.random.default_rng(generator_seed)}
    if group.rollout_state is None:
        raise RuntimeError('collect_rollout: the first request to a worker must carry the '
                           'policy spec, got none')
    if group.last_obs is None:
        raise RuntimeError('collect_rollout: the environments were never reset')
    state = group.rollout_state
    if request.get('numpy_policy') is not None:
        actor = _NumpyActor(request['numpy_policy'], state['rng'])
    else:
        actor = _TorchActor(_torch_policy(group, state['spec'], request['weights']))
    space = state['spec']['action_space']
    obs_space = state['spec']['observation_space']
    normalize = _normalizer(request['obs_stats'])
    n_steps, n_envs = int(request['n_steps']), len(group.envs)
    obs_shape, act_shape = obs_space.shape, space.shape

    out = {'obs': np.zeros((n_steps, n_envs, *obs_shape), np.float32),
           'actions': np.zeros((n_steps, n_envs, *act_shape), np.float32),
           'values': np.zeros((n_steps, n_envs), np.float32),
           'log_probs': np.zeros((n_steps, n_envs), np.float32),
           'rewards': np.zeros((n_steps, n_envs), np.float32),
           'episode_starts': np.zeros((n_steps, n_envs), bool),
           'dones': np.zeros((n_steps, n_envs), bool),
           'next_obs': np.zeros((n_steps, n_envs, *obs_shape), obs_space.dtype),
           'terminal_values': np.zeros((n_steps, n_envs), np.float64),
           'infos': []}
    raw = np.stack(group.last_obs).astype(obs_space.dtype, copy=False)
    starts = np.array(group.episode_starts, dtype=bool)
    for t in range(n_steps):
        seen = normalize(raw)
        actions, values, log_probs = actor.act(seen)
        clipped = np.clip(actions, space.low, space.high)
        steps = group.step(list(clipped))
        next_raw = np.stack([s[0] for s in steps]).astype(obs_space.dtype, copy=False)
        infos = []
        for i, (_, reward, done, info, _) in enumerate(steps):
            out['rewards'][t, i] = reward
            out['dones'][t, i] = done
            if (done and info.get('terminal_observation') is not None
                    and info.get('TimeLimit.truncated', False)):
                out['terminal_values'][t, i] = float(
                    actor.values(normalize(info['terminal_observation']))[0])
            infos.append(info)
        out['obs'][t] = seen
        out['actions'][t] = actions
        out['values'][t] = values
        out['log_probs'][t] = log_probs
        out['episode_starts'][t] = starts
        out['next_obs'][t] = next_raw
        out['infos'].append(infos)
        raw, starts = next_raw, out['dones'][t].copy()
    out['last_values'] = actor.values(normalize(raw)).astype(np.float32)
    out['cpu_s'] = time.process_time() - cpu0
    out['wall_s'] = time.monotonic() - wall0
    return out
