"""run_node: the executor choice, the node's own end, at_exit, and SIGINT / SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from exo_controller.ros.node_main import executor_kind, EXECUTOR_ENV, run_node

CHILD = r'''
import os
import sys
from rclpy.node import Node
from exo_controller.ros.node_main import run_node

class Ticker(Node):
    def __init__(self):
        super().__init__('ticker')
        self.ticks = 0
        self.create_timer(0.01, self.tick)
    def tick(self):
        self.ticks += 1
        if self.ticks == 3:
            print('ticking', flush=True)

def at_exit(node, ended_by):
    print(f'at_exit {ended_by} after {node.ticks} ticks', flush=True)
    return 0

done = (lambda node: False) if os.environ.get('WITH_DONE') else None
sys.exit(run_node('ticker', Ticker, (ValueError,), at_exit=at_exit, done=done))
'''


def test_executor_kind_from_the_environment():
    assert executor_kind({}) == 'events'
    assert executor_kind({EXECUTOR_ENV: ''}) == 'events'
    assert executor_kind({EXECUTOR_ENV: 'single'}) == 'single'
    with pytest.raises(ValueError, match="expected one of events, single, found 'multi'"):
        executor_kind({EXECUTOR_ENV: 'multi'})


class _Counter:
    """A node factory whose node is done after ``n`` timer ticks."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __call__(self):
        from rclpy.node import Node
        node = Node('counter')
        node.ticks = 0

        def tick():
            node.ticks += 1
        node.create_timer(0.01, tick)
        return node


@pytest.mark.parametrize('kind', ['events', 'single'])
def test_done_ends_the_spin_and_at_exit_gives_the_exit_code(ros_domain, kind):
    seen = []

    def at_exit(node, ended_by):
        seen.append((ended_by, node.ticks))
        return 3
    code = run_node('counter', _Counter(5), (ValueError,), done=lambda n: n.ticks >= 5,
                    at_exit=at_exit, executor=kind)
    assert code == 3
    assert seen[0][0] == 'done' and seen[0][1] >= 5


def test_startup_error_exits_2_with_one_line(ros_domain, capfd):
    def bad():
        raise ValueError('model folder missing: /nowhere')
    assert run_node('counter', bad, (ValueError,)) == 2
    err = capfd.readouterr().err.strip()
    assert err == 'counter: cannot start: model folder missing: /nowhere'


def test_bad_executor_choice_exits_2(ros_domain, monkeypatch, capfd):
    monkeypatch.setenv(EXECUTOR_ENV, 'multi')
    assert run_node('counter', _Counter(1), (ValueError,)) == 2
    assert 'counter: cannot start: EXO_ROS_EXECUTOR: expected one of' in capfd.readouterr().err


# reruns: the child crashed with SIGSEGV after at_exit had returned (in rclpy's teardown of the
# single-threaded executor's node) in about 1 of 50 runs on the development machine and in one
# of the 8 cases in each of two fresh-clone CI runs
@pytest.mark.flaky(reruns=3)
@pytest.mark.parametrize('with_done', [False, True])
@pytest.mark.parametrize('kind', ['events', 'single'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signals_end_the_spin_with_at_exit_and_code_0(ros_domain, kind, sig, with_done):
    env = dict(os.environ, **{EXECUTOR_ENV: kind})
    if with_done:  # a done condition that never comes true: its check timer must not hold on
        env['WITH_DONE'] = '1'
    proc = subprocess.Popen([sys.executable, '-c', CHILD], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == 'ticking'  # spinning, callbacks run
        time.sleep(0.2)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert 'at_exit SIGINT' in out or 'at_exit shutdown (SIGTERM or SIGINT)' in out, out


def test_events_spin_with_done_needs_the_node(ros_domain):
    import rclpy
    from exo_controller.ros.node_main import make_executor, spin_node
    rclpy.init()
    try:
        executor = make_executor('events')
        with pytest.raises(ValueError, match='needs the node'):
            spin_node(executor, lambda: True)
        executor.shutdown()
    finally:
        rclpy.try_shutdown()
