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

import array
import functools
import importlib
import json
import sys

from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import String

from exo_controller.ros.node_main import run_node
from exo_controller.ros.parameters import warn_undeclared
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.node_config import ParameterError, RecorderConfig
from exo_eval.core.recording import BagRecorder, DEFAULT_SEGMENT_S, RecordingError
from exo_eval.ros.qos import adapted_qos, publish_qos

DEFAULT_TOPICS = ['joint_states', 'biomech/joint_moments', 'exo/torque_command']

#: name -> (default, description). One place for every parameter (README table source).
PARAMETERS: dict[str, tuple[object, str]] = {
    'out': ('', 'Bag folder to create (rosbag2 version 9, MCAP). Must not exist: the node '
                'refuses to start rather than overwrite.'),
    'topics': (DEFAULT_TOPICS, 'Topics to record; relative names resolve in the node '
                               'namespace. A topic without a publisher is subscribed when one '
                               'appears.'),
    'discovery_period_s': (0.1, 'Graph poll period for topics not yet subscribed, s. '
                                'Messages published before the subscription exists are missed.'),
    'queue_depth': (10000, 'Subscription queue depth; a full queue drops the oldest messages '
                           '(lost, counted).'),
    'status_period_s': (1.0, 'Period of the JSON counts on recorder/status, s (0 = off).'),
    'segment_s': (DEFAULT_SEGMENT_S, 'The open part of the bag is closed into a complete MCAP '
                                     'file this often, s (0 < segment_s <= 60): the most a '
                                     'killed recorder loses. Larger values lose more.'),
    'merge_on_close': (True, 'On a clean stop merge the segment files into one <bag>.mcap '
                             '(false: keep the split bag).'),
}
#: Accepted Python types of each parameter's value and their name in error messages (an
#: integer is accepted for a double: ROS users type `segment_s:=1`).
_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    'out': ((str,), 'a string'), 'topics': ((list,), 'a list of topic names'),
    'discovery_period_s': ((int, float), 'a number'), 'queue_depth': ((int,), 'an integer'),
    'status_period_s': ((int, float), 'a number'), 'segment_s': ((int, float), 'a number'),
    'merge_on_close': ((bool,), 'true or false')}


def _value(node: Node, name: str) -> object:
    """Parameter value checked against :data:`_TYPES`; ``[]`` (no element type in ROS) -> [].

    :raises ParameterError: a value of another type (e.g. a string for a number).
    """
    try:
        value = node.get_parameter(name).value
    except ParameterUninitializedException:
        value = None
    allowed, what = _TYPES[name]
    if value is None and list in allowed:  # `topics:=[]` arrives as "not set"
        return []
    if isinstance(value, (tuple, array.array)):
        value = list(value)
    if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
        raise ParameterError(name, value, what)
    return value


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
        for name, (default, description) in PARAMETERS.items():
            # dynamic typing: a wrong type is reported by _value as a ParameterError (exit 2)
            # instead of an exception from rclpy, and `segment_s:=1` is accepted
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, dynamic_typing=True))
        p = {name: _value(self, name) for name in PARAMETERS}
        warn_undeclared(self, PARAMETERS)
        self.config = RecorderConfig(
            out=str(p['out']), topics=tuple(p['topics']),
            discovery_period_s=float(p['discovery_period_s']), queue_depth=p['queue_depth'],
            status_period_s=float(p['status_period_s']))
        segment_s = float(p['segment_s'])
        if not 0 < segment_s <= 60:
            raise ParameterError('segment_s', p['segment_s'], '0 < segment_s <= 60 s')
        pending = {self._resolve(t): t for t in self.config.topics}
        self.recorder = BagRecorder(self.config.out, segment_s=segment_s,
                                    merge_on_close=p['merge_on_close'])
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
