"""recorder_node: record chosen topics to a rosbag2 MCAP bag (thin shell of core.recording).

Types are discovered from the graph: a topic is subscribed (``raw=True``, CDR bytes written as
received, QoS adapted to its publishers, see :mod:`exo_eval.ros.qos`) as soon as a publisher
appears. Log time of each message = the node clock at receipt (follows ``/clock`` with
``use_sim_time``). Lost messages are counted from publisher sequence-number gaps (see
:mod:`exo_eval.core.recording`). Counts are published as JSON (std_msgs/String) on
``recorder/status`` every ``status_period_s`` and stored in the bag's custom_data. The bag is
written in segments of ``segment_s`` closed into complete files as it goes (see
:mod:`exo_eval.core.recording`), so a recorder killed with SIGKILL loses only the open segment.
It is closed in ``finally`` on SIGINT (KeyboardInterrupt) and SIGTERM
(ExternalShutdownException), merged into one file, and one summary line is printed at exit.
Settings are checked before the bag folder is created: a bad one (exit 2) leaves nothing behind.
"""

from __future__ import annotations

import functools
import importlib
import json
import sys

from rclpy.node import Node
from std_msgs.msg import String

from exo_controller.ros.node_main import run_node
from exo_controller.ros.parameters import declare_spec
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.node_config import ParameterError, RECORDER_NODE_SPEC, RecorderConfig
from exo_eval.core.recording import BagRecorder, RecordingError
from exo_eval.ros.qos import adapted_qos, publish_qos


def message_class(msgtype: str) -> type:
    """Python class of ``pkg/msg/Type``. :raises RecordingError: package not installed."""
    package, _, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as exc:
        raise RecordingError(f'type {msgtype} is not installed: {exc}') from exc


class RecorderNode(Node):
    """Subscribe raw, write to :class:`BagRecorder`. Raises ExoEvalError on bad settings."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder_node', **kwargs)
        self.config = RecorderConfig(**declare_spec(self, RECORDER_NODE_SPEC, ParameterError))
        segment_s = self.config.segment_s
        pending = {self._resolve(t): t for t in self.config.topics}
        self.recorder = BagRecorder(self.config.out, segment_s=segment_s,
                                    merge_on_close=self.config.merge_on_close)
        try:  # from here on the bag exists: whatever interrupts the start closes it
            self._pending = pending
            self._skipped: set[str] = set()
            self.create_timer(segment_s / 5, self.recorder.tick)
            self._discovery_timer = self.create_timer(self.config.discovery_period_s,
                                                      self._discover)
            self.status_pub = self.create_publisher(String, 'recorder/status', publish_qos(10))
            if self.config.status_period_s > 0:
                self.create_timer(self.config.status_period_s, self._publish_status)
            self.get_logger().info(f'recording {sorted(self._pending)} to {self.config.out}')
        except BaseException:
            self.recorder.close()
            raise

    def _resolve(self, topic: str) -> str:
        """Fully qualified name of ``topic``. :raises ParameterError: not a valid topic name."""
        try:
            return self.resolve_topic_name(topic)
        except RuntimeError as exc:  # rclpy's RCLError (a RuntimeError) names the rule broken
            reason = str(exc).removeprefix('failed to resolve name: ').split(', at ')[0]
            raise ParameterError('topics', topic, f'valid ROS topic names ({reason})') from None

    def _discover(self) -> None:
        for topic in list(self._pending):
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = infos[0].topic_type
            try:
                cls = message_class(msgtype)
                self.recorder.add_topic(topic, msgtype)
            except RecordingError as exc:
                if topic not in self._skipped:
                    self._skipped.add(topic)
                    self.get_logger().error(f'not recording {topic}: {exc}')
                continue
            qos = adapted_qos([i.qos_profile for i in infos], self.config.queue_depth)
            self.create_subscription(cls, topic, functools.partial(self._on_message, topic),
                                     qos, raw=True)
            del self._pending[topic]
            self.get_logger().info(f'subscribed {topic} [{msgtype}] '
                                   f'({qos.reliability.name.lower()})')
        if not self._pending:
            self._discovery_timer.cancel()

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        self.recorder.write(topic, data, self.get_clock().now().nanoseconds,
                            info.get('publication_sequence_number'))

    def _publish_status(self) -> None:
        self.status_pub.publish(String(data=json.dumps(self.recorder.summary())))

    def close(self) -> str:
        """Close the bag (idempotent); return the summary line."""
        self.recorder.close()
        return self.recorder.summary_line()


def _close_at_exit(node: RecorderNode, ended_by: str) -> int:
    print(f'recorder_node: {node.close()}', flush=True)
    return 0


def main(args: list[str] | None = None) -> int:
    """Run recorder_node until SIGINT/SIGTERM; exit 2 when the settings are bad."""
    # single-threaded: rclpy's EventsExecutor fails on raw subscriptions (bytes + message
    # info: "SystemError: null argument to internal routine"), and a recorder gains nothing
    # from its shorter latency
    return run_node('recorder_node', RecorderNode, (ExoEvalError,), args,
                    at_exit=_close_at_exit, executor='single')


if __name__ == '__main__':
    sys.exit(main())
