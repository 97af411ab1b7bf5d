"""PPO rollouts in parallel: a stable-baselines3 VecEnv whose environments live in workers.

:class:`GroupedVecEnv` splits ``n_envs`` environments into contiguous groups, one group per
worker (a local process here, a Ray actor on a cluster: :mod:`exo_sim.core.scale.ray_backend`). The
learner (policy inference, VecNormalize, the PPO update) stays in the calling process. Each
step sends one message per worker, not per environment, and every worker steps its
environments in order with DummyVecEnv's rules: a finished episode is reset at once, its last
observation in ``info['terminal_observation']``, ``info['TimeLimit.truncated']`` set, rewards
float32. The environments' seeds and the learner's random streams do not depend on the
grouping, so a run gives the same weights bit for bit with any number of workers, DummyVecEnv
(one worker) included.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from exo_sim.core.scale.env_group import GroupWorker, ProcessWorker
from exo_sim.core.scale.workers import check_ray_address, check_workers, split_groups


class GroupedVecEnv(VecEnv):
    """stable-baselines3 VecEnv over :class:`~exo_sim.core.scale.env_group.EnvGroup` workers.

    See the module doc.

    :param env_fns: one builder per environment; environment ``i`` of the VecEnv is built by
        ``env_fns[i]`` in the worker of the group that holds ``i``.
    :param workers: groups (= worker processes or actors), 1 <= workers <= len(env_fns).
    :param start_worker: builds the worker of one group from its builders (default: a
        :class:`ProcessWorker`); :mod:`exo_sim.core.scale.ray_backend` passes Ray actors.
    :raises ConfigError: bad worker count. :raises WorkerError: an environment failed to build.
    """

    def __init__(self, env_fns: Sequence[Callable[[], Any]], workers: int, *,
                 start_worker: Callable[[list], GroupWorker] | None = None) -> None:
        self.groups = split_groups(len(env_fns), workers)
        start = start_worker or ProcessWorker
        self.workers: list[GroupWorker] = []
        try:
            for g in self.groups:
                self.workers.append(start([env_fns[i] for i in g]))
            self.workers[0].submit('spaces')
            obs_space, action_space = self.workers[0].result()
        except BaseException:
            self._close_workers()
            raise
        #: (group, index inside the group) of every environment
        self.where = [(k, i - g.start) for k, g in enumerate(self.groups) for i in g]
        self.closed = False
        self.waiting = False
        #: whether each worker holds a policy copy (rollout-level collection, rollout.py)
        self.rollout_ready = [False] * len(self.workers)
        #: groups with a call submitted and not yet collected (:meth:`submit`, :meth:`wait`)
        self.in_flight: set[int] = set()
        super().__init__(len(env_fns), obs_space, action_space)

    def _by_group(self, indices) -> dict[int, list[int]]:
        """Group index -> group-local indices of the VecEnv ``indices`` (kept in order)."""
        out: dict[int, list[int]] = {}
        for i in self._get_indices(indices):
            k, local = self.where[i]
            out.setdefault(k, []).append(local)
        return out

    def _gather(self, calls: dict[int, tuple]) -> dict[int, Any]:
        """Send one call per group (group -> (method, *args)), then wait for all of them."""
        self.submit(calls)
        return self.wait(list(calls))

    def submit(self, calls: dict[int, tuple]) -> None:
        """Start one call per group (group -> (method, *args)) without waiting for it.

        A worker answers its calls in order and holds one at a time here, so a group with a
        call in flight takes no other until :meth:`wait` has collected it.

        :raises RuntimeError: a group of ``calls`` still has a call in flight.
        """
        busy = sorted(set(calls) & self.in_flight)
        if busy:
            raise RuntimeError(f'environment group(s) {busy} still have a call in flight; '
                               'wait for it first')
        for k, (method, *args) in calls.items():
            self.workers[k].submit(method, *args)
            self.in_flight.add(k)

    def wait(self, groups: list[int]) -> dict[int, Any]:
        """Wait for the calls in flight of ``groups`` and return their results (group -> result).

        A group whose worker raised or was lost counts as idle afterwards (its call is over).
        :raises RuntimeError: a group has no call in flight.
        """
        idle = sorted(set(groups) - self.in_flight)
        if idle:
            raise RuntimeError(f'environment group(s) {idle} have no call in flight')
        out = {}
        try:
            for k in groups:
                self.in_flight.discard(k)
                out[k] = self.workers[k].result()
        finally:
            # after an error the other answers are still awaited, so that every worker is
            # idle again (or known lost) when the error reaches the caller
            for k in groups:
                if k in self.in_flight:
                    self.in_flight.discard(k)
                    try:
                        self.workers[k].result()
                    except Exception:  # the first error is the one raised
                        pass
        return out

    def _stack(self, obs: list) -> np.ndarray:
        return np.stack(obs).astype(self.observation_space.dtype, copy=False)

    def reset(self):
        calls = {k: ('reset', [self._seeds[i] for i in g], [self._options[i] for i in g])
                 for k, g in enumerate(self.groups)}
        results = self._gather(calls)
        flat = [r for k in range(len(self.groups)) for r in results[k]]
        self.reset_infos = [info for _, info in flat]
        # seeds and options are used for one reset only (as DummyVecEnv)
        self._reset_seeds()
        self._reset_options()
        return self._stack([obs for obs, _ in flat])

    def step_async(self, actions: np.ndarray) -> None:
        self.submit({k: ('step', [actions[i] for i in g]) for k, g in enumerate(self.groups)})
        self.waiting = True

    def step_wait(self):
        results = self.wait(list(range(len(self.groups))))
        self.waiting = False
        flat = [r for k in range(len(self.groups)) for r in results[k]]
        obs, rewards, dones, infos, reset_infos = zip(*flat)
        for i, info in enumerate(reset_infos):
            if dones[i]:
                self.reset_infos[i] = info
        return (self._stack(list(obs)), np.array(rewards, dtype=np.float32),
                np.array(dones, dtype=bool), list(infos))

    def close(self) -> None:
        if self.closed:
            return
        self._close_workers()
        self.closed = True

    def _close_workers(self) -> None:
        for w in self.workers:
            w.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return self._in_order(indices, {k: ('get_attr', local, attr_name)
                                        for k, local in self._by_group(indices).items()})

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._gather({k: ('set_attr', local, attr_name, value)
                      for k, local in self._by_group(indices).items()})

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs
                   ) -> list[Any]:
        return self._in_order(indices, {k: ('call', local, method_name, method_args,
                                            method_kwargs)
                                        for k, local in self._by_group(indices).items()})

    def env_is_wrapped(self, wrapper_class: type, indices=None) -> list[bool]:
        return self._in_order(indices, {k: ('is_wrapped', local, wrapper_class)
                                        for k, local in self._by_group(indices).items()})

    def _in_order(self, indices, calls: dict[int, tuple]) -> list[Any]:
        """Results of per-group calls, back in the order of ``indices``."""
        results = {k: iter(v) for k, v in self._gather(calls).items()}
        return [next(results[self.where[i][0]]) for i in self._get_indices(indices)]


def make_vec_env(env_fns: Sequence[Callable[[], Any]], *, workers: int = 1,
                 ray_address: str | None = None, grouped: bool = False):
    """Build the VecEnv for PPO: DummyVecEnv (1 worker, no Ray, not grouped), else grouped.

    :param workers: worker processes (or Ray actors), capped at ``len(env_fns)``.
    :param ray_address: run the groups as Ray actors on this cluster (``local`` = a Ray
        instance started in this process); see :mod:`exo_sim.core.scale.ray_backend`.
    :param grouped: a GroupedVecEnv even for one worker (rollout-level collection,
        :mod:`exo_sim.core.scale.rollout`, needs worker processes).
    :raises ConfigError: bad workers or address. :raises WorkerError, WorkerLostError:
    """
    workers = min(check_workers(workers), len(env_fns))
    if check_ray_address(ray_address) is not None:
        from exo_sim.core.scale import ray_backend
        groups, start_worker = ray_backend.actor_groups(len(env_fns), workers=workers,
                                                        address=ray_address)
        return GroupedVecEnv(env_fns, groups, start_worker=start_worker)
    if workers == 1 and not grouped:
        from stable_baselines3.common.vec_env import DummyVecEnv
        return DummyVecEnv(list(env_fns))
    return GroupedVecEnv(env_fns, workers)
