"""The ``main`` of every node process: start, spin until done or SIGINT / SIGTERM, exit code.

:func:`run_node` is the whole ``main`` of the five nodes (ecn_node, sim_node, replay_node,
evaluator_node, recorder_node). exo_sim and exo_eval depend on exo_controller.

Executor: rclpy's ``EventsExecutor`` by default. It waits on middleware events instead of
rebuilding a wait set for every callback, which about halves a subscription -> publish round
trip on this kind of machine. Its ``spin()`` and a ``spin_until_future_complete`` without a
timeout run no callbacks in this build (they busy-wait holding the GIL), so :func:`spin_node`
calls ``spin_until_future_complete`` with a long finite timeout (:data:`EVENTS_SPIN_S`): one
call spins for the node's whole life. rclpy's own signal handling ends that call at once
(SIGINT raises KeyboardInterrupt, SIGTERM ExternalShutdownException); a node's own end
(``done``) is checked by a timer every :data:`DONE_CHECK_S`, which completes the future the
spin waits on. The spin is not cut into short slices: re-entering the executor every 0.1 s
cost a dropped or late timer tick now and then. Set ``EXO_ROS_EXECUTOR=single`` in the
environment to run a node on the ``SingleThreadedExecutor`` instead (for comparisons, or where
the events executor misbehaves).
"""

from __future__ import annotations

from contextlib import contextmanager
import os
import sys
from typing import Callable, Iterator, TypeVar

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

from exo_controller.core.discovery import apply_localhost_discovery_default

#: Environment variable choosing the executor of :func:`run_node`: one of :data:`EXECUTORS`.
EXECUTOR_ENV = 'EXO_ROS_EXECUTOR'
#: Executor kinds: ``events`` (default) or ``single`` (rclpy's SingleThreadedExecutor).
EXECUTORS = ('events', 'single')
#: Longest wait of the single-threaded executor before it checks the node's end, s (it also
#: checks after every callback).
SPIN_SLICE_S = 0.1
#: Period of the timer that checks a node's end on the events executor, s: how late a "done"
#: condition can be noticed.
DONE_CHECK_S = 0.1
#: Timeout of one events-executor spin, s: long, since only a finite timeout makes it run
#: callbacks here; signals and the node's end stop it earlier.
EVENTS_SPIN_S = 3600.0

N = TypeVar('N', bound=Node)


def set_process_scheduling(priority: int) -> int:
    """Put every thread of this process on SCHED_FIFO at ``priority`` (0: back to SCHED_OTHER).

    Threads started later inherit the policy of the thread that starts them. Linux only.

    :returns: the number of threads changed.
    :raises OSError: not permitted (no root, CAP_SYS_NICE or rtprio limit) or not supported.
    """
    policy = os.SCHED_FIFO if priority > 0 else os.SCHED_OTHER
    param = os.sched_param(priority if priority > 0 else 0)
    changed = 0
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setscheduler(int(tid), policy, param)
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        changed += 1
    return changed


def executor_kind(environ: dict[str, str] | None = None) -> str:
    """Return the executor kind chosen by :data:`EXECUTOR_ENV` (``events`` when unset or empty).

    :raises ValueError: a value that is not one of :data:`EXECUTORS`.
    """
    value = (os.environ if environ is None else environ).get(EXECUTOR_ENV, '') or 'events'
    if value not in EXECUTORS:
        raise ValueError(f'{EXECUTOR_ENV}: expected one of {", ".join(EXECUTORS)}, '
                         f'found {value!r}')
    return value


def make_executor(kind: str | None = None) -> Executor:
    """Return a new executor of ``kind`` (default: :func:`executor_kind`) on the default context.

    :raises ValueError: an unknown kind.
    """
    kind = executor_kind() if kind is None else kind
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    raise ValueError(f'executor kind: expected one of {", ".join(EXECUTORS)}, found {kind!r}')


def spin_node(executor: Executor, done: Callable[[], bool] | None = None,
              node: Node | None = None) -> None:
    """Run the executor's callbacks until ``done()`` is true or the context shuts down.

    ``done`` is checked after every callback on the single-threaded executor, and every
    :data:`DONE_CHECK_S` by a timer of ``node`` on the events executor. Raises what the
    executor raises: KeyboardInterrupt on SIGINT (or ExternalShutdownException, whichever comes
    first), ExternalShutdownException on SIGTERM.

    :raises ValueError: ``done`` without ``node`` on the events executor.
    """
    if isinstance(executor, SingleThreadedExecutor):
        while rclpy.ok() and not (done is not None and done()):
            executor.spin_once(timeout_sec=SPIN_SLICE_S)
        return
    finished = Future()
    check = None
    if done is not None:
        if node is None:
            raise ValueError('spin_node: a done condition on the events executor needs the node')

        def check_done() -> None:
            if not finished.done() and done():
                finished.set_result(True)
        check = node.create_timer(DONE_CHECK_S, check_done)
    try:
        while rclpy.ok() and not finished.done() and not (done is not None and done()):
            executor.spin_until_future_complete(finished, timeout_sec=EVENTS_SPIN_S)
    finally:
        if check is not None:
            node.destroy_timer(check)


@contextmanager
def ends_at_shutdown() -> Iterator[None]:
    """Let SIGINT / SIGTERM end the enclosed spin loop; other errors propagate.

    A callback that was running when the signal shut the context down can fail on its
    invalidated handles (or the wait set is invalid); that is the shutdown, not an error.
    While the context is up, errors propagate.
    """
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


def run_node(name: str, make_node: Callable[[], N],
             startup_errors: tuple[type[BaseException], ...],
             args: list[str] | None = None, *,
             done: Callable[[N], bool] | None = None,
             at_exit: Callable[[N, str], int | None] | None = None,
             executor: str | None = None) -> int:
    """Run ``make_node()`` until ``done(node)``, SIGINT or SIGTERM; return the exit code.

    :param name: the node's name in messages (``<name>: cannot start: <message>``).
    :param startup_errors: errors of ``make_node`` that mean bad settings: the message goes to
        stderr without a traceback and the exit code is 2.
    :param done: the node's own end (e.g. the end of a replay); ``None`` = run until a signal.
    :param at_exit: called once after spinning, before the node is destroyed, with how the
        spin ended: ``'done'``, ``'SIGINT'``, ``'shutdown (SIGTERM or SIGINT)'`` or
        ``'shutdown'``; it flushes what the node holds and returns the exit code (``None`` = 0).
    :param executor: one of :data:`EXECUTORS` for this node regardless of
        :data:`EXECUTOR_ENV` (``None``: the environment's choice).

    A signal while ``make_node`` runs ends the process with 0 and one line on stdout.
    Discovery defaults to this machine (:mod:`exo_controller.core.discovery`).
    """
    apply_localhost_discovery_default()
    rclpy.init(args=args)
    try:
        kind = executor_kind() if executor is None else executor
        if kind not in EXECUTORS:
            raise ValueError(f'executor: expected one of {", ".join(EXECUTORS)}, found {kind!r}')
    except ValueError as exc:
        print(f'{name}: cannot start: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    spinner = make_executor(kind)
    try:
        node = make_node()
    except startup_errors as exc:
        print(f'{name}: cannot start: {exc}', file=sys.stderr)
        spinner.shutdown()
        rclpy.try_shutdown()
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        print(f'{name}: stopped while starting', flush=True)
        spinner.shutdown()
        rclpy.try_shutdown()
        return 0
    spinner.add_node(node)
    ended_by = 'shutdown'
    code: int | None = 0
    try:
        try:
            spin_node(spinner, None if done is None else (lambda: done(node)), node)
            if rclpy.ok():
                ended_by = 'done'
        except KeyboardInterrupt:
            ended_by = 'SIGINT'
        except ExternalShutdownException:
            ended_by = 'shutdown (SIGTERM or SIGINT)'
        except Exception:
            # the signal shut the context down while a callback ran or the spinner waited:
            # its handles are then invalid; that is the shutdown, not an error
            # a SIGINT that did so raises its KeyboardInterrupt at the first function call
            # after the error: rclpy.ok() here
            try:
                up = rclpy.ok()
            except KeyboardInterrupt:
                up, ended_by = False, 'SIGINT'
            else:
                ended_by = 'shutdown (SIGTERM or SIGINT)'
            if up:
                raise
    finally:
        try:
            if at_exit is not None:
                code = at_exit(node, ended_by)
        finally:
            spinner.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    return 0 if code is None else code
