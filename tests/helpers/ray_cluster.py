"""A local multi-node Ray cluster for tests: ``ray start --block`` processes on this host.

Every node is one ``ray start --block`` process in its own session (its raylet and services in
its process group), so a node is stopped, or killed as if its machine died, by signalling that
group. The cluster has its own temp dir (short: Ray's unix socket paths must stay under 108
characters) and free ports, and token authentication off (a ``~/.ray/auth_token`` left by any
earlier local Ray run would otherwise switch it on for the nodes but not for every client).
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import tempfile

from helpers.ros_env import wait_until

#: Environment of the nodes and of every driver that joins them.
RAY_ENV = {'RAY_AUTH_MODE': 'disabled', 'RAY_USAGE_STATS_ENABLED': '0',
           'PYTHONUNBUFFERED': '1'}


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _proc_stat(pid: int) -> tuple[str, int, int] | None:
    """(comm, ppid, pgid) of a process, None if it is gone."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    comm = text[text.index('(') + 1:text.rindex(')')]
    fields = text[text.rindex(')') + 2:].split()
    return comm, int(fields[1]), int(fields[2])


def _cmdline(pid: int) -> str:
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode(
            errors='replace')
    except OSError:
        return ''


class RayNode:
    """One ``ray start --block`` process (its process group is the node)."""

    def __init__(self, argv: list[str], env: dict[str, str], log_path: Path) -> None:
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.proc = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def raylet_pids(self) -> list[int]:
        """Pids of this node's raylet (its workers are the raylet's children)."""
        out = []
        for entry in os.listdir('/proc'):
            if entry.isdigit():
                stat = _proc_stat(int(entry))
                if stat and stat[0] == 'raylet' and stat[2] == self.proc.pid:
                    out.append(int(entry))
        return out

    def running(self, title: str) -> bool:
        """True while a worker of this node runs a task or actor named ``title`` (ray::title)."""
        raylets = set(self.raylet_pids())
        for entry in os.listdir('/proc'):
            if entry.isdigit():
                stat = _proc_stat(int(entry))
                if stat and stat[1] in raylets and _cmdline(int(entry)).startswith(
                        f'ray::{title}'):
                    return True
        return False

    def kill(self) -> None:
        """SIGKILL the node's process group (as if its machine died), then its workers.

        Workers run in process groups of their own; they are the raylet's children.
        """
        raylets = set(self.raylet_pids())
        workers = [int(e) for e in os.listdir('/proc') if e.isdigit()
                   and (_proc_stat(int(e)) or ('', 0, 0))[1] in raylets]
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        for pid in workers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        try:
            self.proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            pass
        self._log.close()

    def output(self) -> str:
        """What the node printed so far."""
        return self.log_path.read_text(errors='replace')


class LocalRayCluster:
    """A head node and ``nodes - 1`` worker nodes with ``cpus_per_node`` CPUs each.

    :param log_dir: where each node's output goes (``node_<i>.log``).
    :raises TimeoutError: the nodes did not all join within ``timeout_s`` (node logs are in
        the message's folder); the nodes started so far are stopped.
    """

    def __init__(self, log_dir: Path, *, nodes: int = 2, cpus_per_node: int = 1,
                 timeout_s: float = 90.0) -> None:
        self.temp_dir = tempfile.mkdtemp(prefix='ray', dir='/tmp')
        self.port = free_port()
        self.address = f'127.0.0.1:{self.port}'
        self.env = {**os.environ, **RAY_ENV}
        self.nodes: list[RayNode] = []
        common = ['--num-cpus', str(cpus_per_node), '--disable-usage-stats', '--block']
        try:
            self.nodes.append(RayNode(
                ['ray', 'start', '--head', '--port', str(self.port), '--temp-dir',
                 self.temp_dir, '--include-dashboard', 'false', '--dashboard-port',
                 str(free_port()), *common],
                self.env, Path(log_dir) / 'node_0.log'))
            # a node started before the head's GCS answers gives up after a timeout
            self._wait_started(self.nodes[0], timeout_s, log_dir)
            for i in range(1, nodes):
                self.nodes.append(RayNode(['ray', 'start', '--address', self.address, *common],
                                          self.env, Path(log_dir) / f'node_{i}.log'))
                self._wait_started(self.nodes[i], timeout_s, log_dir)
            wait_until(lambda: self.alive_nodes() == nodes, timeout_s,
                       what=f'{nodes} alive nodes in the cluster (logs in {log_dir})')
        except BaseException:
            self.stop()
            raise

    def _wait_started(self, node: RayNode, timeout_s: float, log_dir) -> None:
        wait_until(lambda: self._nodes_running() and 'Ray runtime started' in node.output(),
                   timeout_s, what=f"'Ray runtime started' from a node (logs in {log_dir})")

    def _nodes_running(self) -> bool:
        """True; :raises RuntimeError: a node process exited (with the end of its log)."""
        for i, node in enumerate(self.nodes):
            if node.proc.poll() is not None:
                raise RuntimeError(f'ray node {i} exited with {node.proc.returncode}:\n'
                                   + node.output()[-2000:])
        return True

    def alive_nodes(self) -> int:
        """Alive nodes as the cluster reports them (a short-lived driver)."""
        code = ('import ray; ray.init(address=%r, logging_level="ERROR"); '
                'print(sum(bool(n["Alive"]) for n in ray.nodes()))' % self.address)
        try:
            out = subprocess.run(['python', '-c', code], env=self.env, capture_output=True,
                                 text=True, timeout=60)
        except subprocess.TimeoutExpired:
            return -1
        lines = out.stdout.strip().splitlines()
        return int(lines[-1]) if out.returncode == 0 and lines else -1

    def stop(self) -> None:
        """Kill every node (workers first, the head last) and remove the temp dir."""
        for node in reversed(self.nodes):
            node.kill()
        shutil.rmtree(self.temp_dir, ignore_errors=True)
