"""Environment groups for parallel PPO rollouts: the worker side of the VecEnv.

:mod:`exo_sim.core.scale.vec_env` holds the VecEnv itself.

An :class:`EnvGroup` holds the environments of one worker and steps them in order with
DummyVecEnv's rules; :class:`ProcessWorker` runs one in a local worker process (the Ray form is
:class:`exo_sim.core.scale.ray_backend.RayWorker`). This module imports neither
stable-baselines3 nor torch, so a worker process that imports it to step MuJoCo starts in a
fraction of a second.
"""

from __future__ import annotations

import signal
import traceback
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from exo_sim.core.scale.workers import forkserver_context, WorkerError, WorkerLostError


class EnvGroup:
    """Environments of one worker, stepped in order (DummyVecEnv's rules, see module doc).

    :param env_fns: callables that build one gymnasium environment each.
    """

    def __init__(self, env_fns: Sequence[Callable[[], Any]]) -> None:
        self.envs = [fn() for fn in env_fns]
        #: the newest observation of every environment (after the last reset or step), and
        #: whether it starts an episode: where a rollout segment continues
        self.last_obs: list | None = None
        self.episode_starts: list[bool] = [True] * len(self.envs)
        #: worker-side state of :func:`exo_sim.core.scale.segment.collect_segment`
        self.rollout_state: Any = None

    def spaces(self) -> tuple[Any, Any]:
        """(observation space, action space) of the first environment."""
        return self.envs[0].observation_space, self.envs[0].action_space

    def step(self, actions: Sequence[np.ndarray]) -> list[tuple]:
        """Step every environment with its action.

        :returns: one (obs, reward, done, info, reset_info) per environment; a finished
            episode is reset at once and its last observation goes to
            ``info['terminal_observation']``.
        """
        out = []
        for env, action in zip(self.envs, actions):
            obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            info['TimeLimit.truncated'] = truncated and not terminated
            reset_info: dict = {}
            if done:
                info['terminal_observation'] = obs
                obs, reset_info = env.reset()
            out.append((obs, reward, done, info, reset_info))
        self.last_obs = [o[0] for o in out]
        self.episode_starts = [o[2] for o in out]
        return out

    def reset(self, seeds: Sequence[int | None], options: Sequence[dict]) -> list[tuple]:
        """Reset every environment (seed and options per environment); (obs, info) each."""
        out = []
        for env, seed, opts in zip(self.envs, seeds, options):
            maybe_options = {'options': opts} if opts else {}
            out.append(env.reset(seed=seed, **maybe_options))
        self.last_obs = [obs for obs, _ in out]
        self.episode_starts = [True] * len(self.envs)
        return out

    def collect_rollout(self, request: dict) -> dict:
        """Collect a whole rollout segment with a copy of the policy (scale/rollout.py)."""
        from exo_sim.core.scale.segment import collect_segment
        return collect_segment(self, request)

    def call(self, local: Sequence[int], name: str, args: tuple, kwargs: dict) -> list:
        """Call method ``name`` of the environments at the group-local indices ``local``."""
        return [self.envs[i].get_wrapper_attr(name)(*args, **kwargs) for i in local]

    def get_attr(self, local: Sequence[int], name: str) -> list:
        """Attribute ``name`` of the environments at ``local``."""
        return [self.envs[i].get_wrapper_attr(name) for i in local]

    def set_attr(self, local: Sequence[int], name: str, value: Any) -> None:
        """Set attribute ``name`` of the environments at ``local``."""
        for i in local:
            setattr(self.envs[i], name, value)

    def is_wrapped(self, local: Sequence[int], wrapper_class: type) -> list[bool]:
        """Whether the environments at ``local`` are wrapped in ``wrapper_class``."""
        from stable_baselines3.common.env_util import is_wrapped
        return [is_wrapped(self.envs[i], wrapper_class) for i in local]

    def close(self) -> None:
        """Close every environment."""
        for env in self.envs:
            env.close()


class GroupWorker(Protocol):
    """One worker holding an :class:`EnvGroup`: a request is sent, then its result awaited."""

    def submit(self, method: str, *args: Any) -> None:
        """Start ``EnvGroup.<method>(*args)`` in the worker."""

    def result(self) -> Any:
        """Wait for the submitted call and return its result.

        :raises WorkerLostError: the worker died. :raises WorkerError: the call raised.
        """

    def close(self) -> None:
        """Stop the worker (never raises)."""


class _Cloudpickled:
    """Carries a value (closures included) to a worker process with cloudpickle.

    stable-baselines3 has such a wrapper too, but unpickling it imports stable_baselines3 and
    torch in the worker, seconds of start-up for a process that only steps MuJoCo.
    """

    def __init__(self, value: Any) -> None:
        self.value = value

    def __getstate__(self) -> bytes:
        import cloudpickle
        return cloudpickle.dumps(self.value)

    def __setstate__(self, state: bytes) -> None:
        import pickle
        self.value = pickle.loads(state)


def _process_main(conn, parent_conn, env_fns: _Cloudpickled) -> None:
    """Loop of a worker process: (method, args) requests in, ('ok'|'error', value) out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_conn.close()
    try:
        group = EnvGroup(env_fns.value)
    except Exception:  # reported to the parent, which raises WorkerError
        conn.send(('error', traceback.format_exc()))
        return
    conn.send(('ok', None))
    while True:
        try:
            method, args = conn.recv()
        except (EOFError, OSError):
            break
        if method == 'close':
            group.close()
            conn.send(('ok', None))
            break
        try:
            conn.send(('ok', getattr(group, method)(*args)))
        except Exception:  # reported to the parent, which raises WorkerError
            conn.send(('error', traceback.format_exc()))


class ProcessWorker:
    """An :class:`EnvGroup` in a local worker process (see :data:`GroupWorker`).

    :param env_fns: environment builders (cloudpickled, so closures are fine).
    :param ctx: multiprocessing context (default :func:`forkserver_context`).
    :raises WorkerError: building the environments failed in the worker.
    """

    def __init__(self, env_fns: Sequence[Callable[[], Any]], ctx=None) -> None:
        ctx = ctx or forkserver_context()
        self.conn, child = ctx.Pipe()
        # daemon: the worker never outlives the learner that feeds it
        self.process = ctx.Process(target=_process_main,
                                   args=(child, self.conn, _Cloudpickled(list(env_fns))),
                                   daemon=True)
        self.process.start()
        child.close()
        self.result()

    def submit(self, method: str, *args: Any) -> None:
        try:
            self.conn.send((method, args))
        except (BrokenPipeError, OSError) as exc:
            raise WorkerLostError(f'environment worker process {self.process.pid} is gone '
                                  f'(exit code {self.process.exitcode})') from exc

    def result(self) -> Any:
        try:
            status, value = self.conn.recv()
        except (EOFError, OSError) as exc:
            self.process.join(1.0)
            raise WorkerLostError(f'environment worker process {self.process.pid} died '
                                  f'(exit code {self.process.exitcode})') from exc
        if status == 'error':
            raise WorkerError(f'environment worker process {self.process.pid} failed:\n'
                              f'{value}')
        return value

    def close(self) -> None:
        if self.process.is_alive():
            try:
                self.conn.send(('close', ()))
                if self.conn.poll(10.0):
                    self.conn.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
            self.process.join(5.0)
            if self.process.is_alive():
                self.process.kill()
                self.process.join(5.0)
        self.conn.close()
