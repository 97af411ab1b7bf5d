"""Ray forms of :func:`~exo_sim.core.scale.parallel.map_jobs` and the PPO VecEnv (vec_env.py).

Imported only when a command is given ``--ray-address``; nothing else in exo_sim imports Ray.

- Jobs are Ray tasks (1 CPU each), retried up to :data:`TASK_RETRIES` times on another node
  when the node running one dies; a job is a pure function of its item (seeded), so a retried
  job returns what the first try would have returned.
- PPO environment groups are Ray actors (1 CPU each) stepped by the learner in the driver
  (the same :class:`~exo_sim.core.scale.env_group.EnvGroup` as a local worker process). An actor
  whose node dies is not restarted (its environments' state is gone): the step raises
  :class:`~exo_sim.core.scale.workers.WorkerLostError` and ``train-hcn`` resumes from its last
  checkpoint with new actors on the nodes that are left.

Address: ``local`` starts a Ray instance inside this process (this machine's cores), ``auto``
joins the cluster this machine is part of (``ray start`` ran here), ``HOST:PORT`` joins the
cluster whose head listens there. Every node must have this repository and its environment
(``. ./env.sh`` before ``ray start``): tasks import exo_sim on the node that runs them.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence, TypeVar

from exo_sim.core.errors import ConfigError
from exo_sim.core.scale.workers import WorkerError, WorkerLostError

T = TypeVar('T')
R = TypeVar('R')

#: Retries of a job whose node died (Ray's own default is 3 too; stated here on purpose).
TASK_RETRIES = 3
#: Seconds to wait for an environment actor to start (a cluster without a free CPU never does).
ACTOR_START_TIMEOUT_S = 120.0


def connect(address: str, *, num_cpus: int | None = None) -> None:
    """Join (or, for ``local``, start) Ray once per process; quiet logging.

    :param num_cpus: CPUs of a ``local`` instance (None = all cores); ignored otherwise.
    :raises ConfigError: Ray is not installed, or no cluster answers at ``address``.
    """
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(f'--ray-address needs the ray package (pip install ray, pinned in '
                          f'requirements.txt), but it cannot be imported: {exc}') from exc
    if ray.is_initialized():
        return
    kwargs: dict[str, Any] = {'logging_level': 'ERROR', 'log_to_driver': True,
                              'include_dashboard': False}
    if address == 'local':
        kwargs['num_cpus'] = num_cpus
    else:
        kwargs['address'] = address
        kwargs.pop('include_dashboard')
    try:
        ray.init(**kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise ConfigError(f'cannot join a Ray cluster at {address!r} (expected a running '
                          f"cluster's HOST:PORT, 'auto' or 'local'): {exc}") from exc


def cluster_cpus() -> int:
    """Return the CPUs of the alive nodes of the joined cluster (at least 1)."""
    import ray
    return max(1, int(ray.cluster_resources().get('CPU', 1)))


def map_jobs(fn: Callable[[T], R], items: Sequence[T], *, workers: int, address: str,
             on_result: Callable[[int, R], None] | None = None) -> list[R]:
    """Ray form of :func:`exo_sim.core.scale.parallel.map_jobs` (same contract).

    :param workers: the most tasks in flight at once (the cluster's CPUs bound it too).
    """
    connect(address, num_cpus=workers)
    import ray
    task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)(fn)
    results: list = [None] * len(items)
    pending: dict = {}
    queue = list(enumerate(items))
    while queue or pending:
        while queue and len(pending) < workers:
            i, item = queue.pop(0)
            pending[task.remote(item)] = i
        done, _ = ray.wait(list(pending), num_returns=1)
        i = pending.pop(done[0])
        # the next job goes out before this one is reported: no CPU idles on a slow callback
        if queue:
            j, item = queue.pop(0)
            pending[task.remote(item)] = j
        try:
            results[i] = ray.get(done[0])
        except ray.exceptions.RayTaskError as exc:
            raise WorkerError(f'job {i} failed on the cluster:\n{exc}') from exc
        except ray.exceptions.RayError as exc:
            raise WorkerLostError(f'job {i} was lost {TASK_RETRIES + 1} times: {exc}') from exc
        if on_result is not None:
            on_result(i, results[i])
    return results


class RayWorker:
    """An :class:`~exo_sim.core.scale.env_group.EnvGroup` in a Ray actor (GroupWorker protocol).

    :raises WorkerLostError: the actor did not start within :data:`ACTOR_START_TIMEOUT_S`.
    """

    def __init__(self, env_fns: list, actor_class) -> None:
        import ray
        self._ray = ray
        self.actor = actor_class.remote(env_fns)
        self._ref = None
        ready, _ = ray.wait([self.actor.spaces.remote()], timeout=ACTOR_START_TIMEOUT_S)
        if not ready:
            ray.kill(self.actor)
            raise WorkerLostError(f'an environment actor did not start within '
                                  f'{ACTOR_START_TIMEOUT_S:.0f} s (no free CPU in the '
                                  'cluster?)')
        self._get(ready[0])

    def submit(self, method: str, *args: Any) -> None:
        self._ref = getattr(self.actor, method).remote(*args)

    def result(self) -> Any:
        ref, self._ref = self._ref, None
        return self._get(ref)

    def _get(self, ref) -> Any:
        ray = self._ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            raise WorkerError(f'an environment actor failed:\n{exc}') from exc
        except ray.exceptions.RayError as exc:
            raise WorkerLostError(f'an environment actor was lost: {exc}') from exc

    def close(self) -> None:
        try:
            self._ray.kill(self.actor)
        except (self._ray.exceptions.RayError, ValueError, ConnectionError):
            pass  # a dead actor or a cluster already gone: nothing left to stop


def actor_groups(n_envs: int, *, workers: int, address: str
                 ) -> tuple[int, Callable[[Sequence[Callable[[], Any]]], RayWorker]]:
    """Connect and return ``(groups, start_worker)`` for a GroupedVecEnv of Ray actors.

    ``groups = min(workers, cluster CPUs, n_envs)``; ``start_worker(env_fns)`` starts one
    actor holding those environments. The environments' results do not depend on the number
    of groups (vec_env module doc).
    """
    connect(address, num_cpus=workers)
    import ray
    from exo_sim.core.scale.env_group import EnvGroup
    actor_class = ray.remote(num_cpus=1, max_restarts=0)(EnvGroup)
    groups = max(1, min(workers, cluster_cpus(), n_envs))
    return groups, lambda fns: RayWorker(fns, actor_class)
