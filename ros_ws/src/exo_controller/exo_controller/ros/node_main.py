"""The ``main`` of a node process: start, spin until SIGINT / SIGTERM, exit code.

:func:`run_node` is the whole ``main`` of ``ecn_node`` and ``sim_node``; the exo_eval nodes
spin their own executors (they flush bags and results on shutdown) inside
:func:`ends_at_shutdown`. exo_sim and exo_eval depend on exo_controller.
"""

from __future__ import annotations

from contextlib import contextmanager
import sys
from typing import Callable, Iterator

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from exo_controller.core.discovery import apply_localhost_discovery_default


@contextmanager
def ends_at_shutdown() -> Iterator[None]:
    """Let SIGINT / SIGTERM end the enclosed spin loop; other errors propagate.

    A callback that was running when the signal shut the context down can fail on its
    invalidated handles (or the wait set is invalid); that is the shutdown, not an error (a rare
    race, between the signal and a callback in flight). While the context is up, errors
    propagate.
    """
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


def run_node(name: str, make_node: Callable[[], Node],
             startup_errors: tuple[type[BaseException], ...],
             args: list[str] | None = None) -> int:
    """Run ``make_node()`` until shutdown; 0 then, 2 when it raises one of ``startup_errors``.

    The startup error goes to stderr as ``<name>: cannot start: <message>`` (no traceback).
    Discovery defaults to this machine (:mod:`exo_controller.core.discovery`).
    """
    apply_localhost_discovery_default()
    rclpy.init(args=args)
    try:
        node = make_node()
    except startup_errors as exc:
        print(f'{name}: cannot start: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        with ends_at_shutdown():
            rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
