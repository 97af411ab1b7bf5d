"""A small launcher (launch_ros is not on PyPI): a free ROS_DOMAIN_ID, node processes, waits.

Used by `make demo` and ``exo-eval ros-replay`` (exo_eval.pipeline), the tests and the
benchmarks.

Every test that talks ROS takes a :class:`DomainLease` (an flock'ed file per domain id, so
parallel pytest runs of several developers on one machine never share a domain; the lock goes
away with the process that holds it). Nodes run as ``ros2 run pkg exe`` in their own session and
are stopped by signalling the whole process group. Discovery is waited for with publisher and
subscription counts, never with sleeps.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterable

#: Domain ids handed out (0 is the user's default; Linux port ranges allow up to 101).
DOMAIN_IDS = range(1, 102)
LOCK_DIR = Path(tempfile.gettempdir()) / 'exo_ros_domains'
_SIGINT = signal.SIGINT  # NodeProcess.signal shadows the module inside the class body


class DomainLease:
    """Hold one ROS_DOMAIN_ID until :meth:`release` (or process exit).

    The search starts at an offset from the pid so that concurrent sessions rarely probe the same
    ids. :raises RuntimeError: when every id is taken.
    """

    _leases = 0

    def __init__(self) -> None:
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        # pid spreads sessions; the counter keeps one process from reusing the id it just
        # released (DDS participants of a finished test may linger until garbage collection)
        DomainLease._leases += 1
        start = (os.getpid() + 17 * DomainLease._leases) % len(DOMAIN_IDS)
        for k in range(len(DOMAIN_IDS)):
            domain_id = DOMAIN_IDS[(start + k) % len(DOMAIN_IDS)]
            handle = open(LOCK_DIR / f'{domain_id}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id = domain_id
            self._handle = handle
            return
        raise RuntimeError(f'no free ROS_DOMAIN_ID in {DOMAIN_IDS}')

    def release(self) -> None:
        """Give the id back."""
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None


def ros_env(domain_id: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    """Return this process's environment (the ROS wheels need it) with an isolated domain."""
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'PYTHONUNBUFFERED': '1', 'RCUTILS_COLORIZED_OUTPUT': '0'})
    env.update(extra or {})
    return env


def user_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """Return this process's environment for node processes, keeping the user's ROS domain.

    Unlike :func:`ros_env` (tests: an isolated domain) the ``ROS_DOMAIN_ID`` and discovery
    range stay as the user set them (nodes default the range to LOCALHOST themselves); only the
    output is made unbuffered and uncoloured so that the logs are complete and readable.
    """
    env = dict(os.environ)
    env.update({'PYTHONUNBUFFERED': '1', 'RCUTILS_COLORIZED_OUTPUT': '0'})
    env.update(extra or {})
    return env


def ros_args(params: dict[str, object]) -> list[str]:
    """``--ros-args -p name:=value ...`` for a parameter dict (lists as YAML flow lists)."""
    args = ['--ros-args']
    for name, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            text = '[' + ','.join(f"'{v}'" if isinstance(v, str) else str(v) for v in value) + ']'
        else:
            text = str(value)
        args += ['-p', f'{name}:={text}']
    return args


class NodeProcess:
    """``ros2 run <package> <executable>`` in its own session, output to ``log_path``.

    :param params: node parameters passed as ``-p name:=value``.
    """

    def __init__(self, package: str, executable: str, *, env: dict[str, str],
                 log_path: Path, params: dict[str, object] | None = None,
                 extra_args: Iterable[str] = ()) -> None:
        self.name = executable
        self.log_path = Path(log_path)
        self._log = open(self.log_path, 'wb')
        argv = ['ros2', 'run', package, executable, *ros_args(params or {}), *extra_args]
        self.proc = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def returncode(self) -> int | None:
        """Exit code, None while running."""
        return self.proc.poll()

    def output(self) -> str:
        """Everything the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def cpu_s(self) -> float | None:
        """CPU time (user + system) the node process used so far, s (None once it exited)."""
        try:
            fields = Path(f'/proc/{self.proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def signal(self, signum: int) -> None:
        """Send ``signum`` to the process group (the node and any re-exec'd child)."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signum)
            except ProcessLookupError:
                pass

    def wait(self, timeout_s: float) -> int:
        """Wait for exit. :raises subprocess.TimeoutExpired: still running after timeout_s."""
        return self.proc.wait(timeout=timeout_s)

    def stop(self, signum: int = _SIGINT, timeout_s: float = 10.0) -> int:
        """Signal the group, wait, SIGKILL the group if it does not exit; returns the exit code."""
        self.signal(signum)
        try:
            code = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            code = self.proc.wait(timeout=5.0)
        self._kill_group()
        self._log.close()
        return code

    def kill(self) -> None:
        """SIGKILL the whole group (cleanup; never leaves orphans)."""
        self._kill_group()

    def _kill_group(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def wait_until(predicate: Callable[[], bool], timeout_s: float, *, spin: Callable[[], None]
               | None = None, what: str = 'condition') -> None:
    """Poll ``predicate`` (calling ``spin`` between polls) until true.

    :raises TimeoutError: naming ``what`` after ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout_s} s waiting for {what}')
        if spin is not None:
            spin()
        else:
            time.sleep(0.02)


def wait_for_publishers(node, topic: str, count: int = 1, timeout_s: float = 20.0) -> None:
    """Wait until ``topic`` has at least ``count`` publishers in ``node``'s graph."""
    wait_until(lambda: node.count_publishers(topic) >= count, timeout_s,
               what=f'{count} publisher(s) on {topic}')


def wait_for_subscribers(node, topic: str, count: int = 1, timeout_s: float = 20.0) -> None:
    """Wait until ``topic`` has at least ``count`` subscriptions in ``node``'s graph."""
    wait_until(lambda: node.count_subscribers(topic) >= count, timeout_s,
               what=f'{count} subscription(s) on {topic}')
