"""ecn_node: joint_states -> EcnController -> exo/torque_command (thin shell).

Subscribes ``joint_states`` (sensor_msgs/JointState, rad, rad/s, flexion-positive), publishes
``exo/torque_command`` (sensor_msgs/JointState, effort in N*m, header.stamp = stamp of the newest
input used, plus ``output_delay_s``) at ``rate_hz`` (trigger=timer) or once per input sample
(trigger=message), and optionally std_msgs/Float64MultiArray on ``commands_topic`` for
ros2_control's forward_command_controller. All control logic is in
:class:`exo_controller.core.controller.EcnController`.

Watchdog: the command is zero at the latest ``watchdog_s`` after the newest fresh sample (see
the controller), in timer mode on the next tick, in message mode from a timer restarted by every
fresh sample (one zero, stamped with the node clock). A message whose joint names cannot be
mapped (a joint missing, a name repeated, too few values) is bad input: zero torque; each kind
of problem is logged once, at most one line per second.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import torch

from exo_controller.core.controller import EcnController, JointSample, Status, TorqueCommand
from exo_controller.core.errors import ConfigError, ExoControllerError
from exo_controller.core.features import JOINT_NAMES, N_JOINTS
from exo_controller.core.joint_map import JointMapper
from exo_controller.core.model_io import load_model
from exo_controller.core.node_config import ecn_node_config, EcnNodeConfig
from exo_controller.core.problem_log import held_back_note, ProblemLog
from exo_controller.ros.node_main import run_node
from exo_controller.ros.parameters import declare_and_read

#: name -> (default, description). One place for every parameter (README table source).
PARAMETERS: dict[str, tuple[object, str]] = {
    'model': ('ecn_level', 'Model folder, or a name under models_dir. A missing or bad model '
                           'stops the node at start.'),
    'models_dir': ('', "Folder for model names ('' = the repository's models/)."),
    'delay_s': (0.025, 'Delay parameter fed to the network, s (paper default 25 ms).'),
    'output_delay_s': (0.0, 'Extra delay of the published command, s (delay experiments); '
                            'the command stamp is shifted by it.'),
    'delay_table': ('', "delay_table.json of exo-eval tune-delay ('' = off): the output delay "
                        'is taken from it for `condition` instead of output_delay_s.'),
    'condition': ('', 'Walking condition to look up in delay_table, e.g. level_1.2 or '
                      'incline_5; a condition the table lacks stops the node at start.'),
    'rate_hz': (100.0, 'Publish rate in timer mode, Hz. The network itself always sees a '
                       '100 Hz history.'),
    'trigger': ('timer', "'timer': publish at rate_hz; 'message': once per joint_states "
                         'message.'),
    'joint_names': (list(JOINT_NAMES), 'Device names of hip_flexion_l, hip_flexion_r, '
                                       'knee_flexion_l, knee_flexion_r, in that order. '
                                       'Wrong names give zero torque and a warning.'),
    'max_torque_nm': (50.0, 'Clamp and scale of the output, N*m.'),
    'watchdog_s': (0.1, 'The command is zero at the latest this long after the newest fresh '
                        'sample (one that advances the 100 Hz history), s, in both trigger '
                        'modes; repeated or old stamps do not count.'),
    'slew_rate_nm_s': (0.0, 'Max torque change rate, N*m/s (0 = off; negative refused).'),
    'max_gap_s': (0.05, 'Longest input gap bridged by the history; longer gaps restart it.'),
    'commands_topic': ('', "Float64MultiArray topic for forward_command_controller "
                           "('' = off), e.g. exo_controller/commands."),
    'sensor_qos': ('best_effort', "'best_effort' (matches any publisher) or 'reliable'."),
}


class EcnNode(Node):
    """ROS shell of :class:`EcnController`. Raises ExoControllerError on bad settings.

    :param node_kwargs: passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides`` in tests).
    """

    def __init__(self, **node_kwargs) -> None:
        super().__init__('ecn_node', **node_kwargs)
        self.config = self._read_config()
        model = load_model(self.config.model, self.config.models_dir or None)
        self.controller = EcnController(model.numpy_net, self.config.controller)
        self.mapper = JointMapper(self.config.joint_names)
        # reliable: a deep queue so bursts (fast replays, busy CPUs) are delayed, not dropped;
        # best effort: a short one, a controller should not work through a stale backlog
        reliable = self.config.sensor_qos == 'reliable'
        qos = QoSProfile(depth=1000 if reliable else 100,
                         reliability=(ReliabilityPolicy.RELIABLE if reliable
                                      else ReliabilityPolicy.BEST_EFFORT))
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, qos)
        self.torque_pub = self.create_publisher(JointState, 'exo/torque_command', 1000)
        self.commands_pub = (self.create_publisher(Float64MultiArray,
                                                   self.config.commands_topic, 1000)
                             if self.config.commands_topic else None)
        self._last_status: Status | None = None
        self._problems = ProblemLog()
        self._stale_published = False
        self._fresh_ns: int | None = None
        if self.config.trigger == 'timer':
            self.create_timer(1.0 / self.config.rate_hz, self._on_timer)
        else:
            # restarted by every fresh sample, so it fires watchdog_s after the newest one
            self._watchdog = self.create_timer(self.config.controller.watchdog_s,
                                               self._on_watchdog)
        self.get_logger().info(
            f"model '{model.name}' from {model.path}, trigger={self.config.trigger}, "
            f'rate={self.config.rate_hz} Hz, delay_s={self.config.controller.delay_s}, '
            f'max_torque={self.config.controller.max_torque_nm} N*m')

    def _read_config(self) -> EcnNodeConfig:
        return ecn_node_config(declare_and_read(self, PARAMETERS, ConfigError))

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_joint_state(self, msg: JointState) -> None:
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        angle = self.mapper.select(msg.name, msg.position)
        velocity = self.mapper.select(msg.name, msg.velocity)
        if angle is None or velocity is None:
            self._warn_unmappable(msg)
            self.controller.history.reset()
            if self.config.trigger == 'message':
                self._publish(TorqueCommand(stamp_ns, np.zeros(N_JOINTS), Status.BAD_INPUT))
            return
        sample = JointSample(stamp_ns, angle, velocity)
        if self.config.trigger == 'message':
            command = self.controller.step(sample, self._now_ns())
            self._restart_watchdog_if_fresh()
            self._stale_published = command.status is Status.STALE
            self._publish(command)
        else:
            # the timer reports every published status; a repeated stamp (dropped sample) is
            # no news and must not be logged as 'input ok' between two stale commands
            if self.controller.push(sample, self._now_ns()) is Status.BAD_INPUT:
                self._report(Status.BAD_INPUT)

    def _restart_watchdog_if_fresh(self) -> None:
        fresh_ns = self.controller.last_fresh_received_ns
        if fresh_ns != self._fresh_ns:
            self._fresh_ns = fresh_ns
            self._stale_published = False
            self._watchdog.reset()

    def _on_timer(self) -> None:
        self._publish(self.controller.command_at(self._now_ns()))

    def _on_watchdog(self) -> None:
        command = self.controller.command_at(self._now_ns())
        if command.status is Status.STALE and not self._stale_published:
            self._publish(command)
            self._stale_published = True

    def _publish(self, command: TorqueCommand) -> None:
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(command.stamp_ns),
                                                                1_000_000_000)
        msg.name = list(self.config.joint_names)
        msg.effort = command.torque_nm.tolist()
        self.torque_pub.publish(msg)
        if self.commands_pub is not None:
            self.commands_pub.publish(Float64MultiArray(data=msg.effort))
        self._report(command.status)

    def _report(self, status: Status) -> None:
        if status is self._last_status:
            return
        if status in (Status.BAD_INPUT, Status.STALE):
            self.get_logger().warning(f'{status.value}: commanding zero torque')
        elif status is Status.OK and self._last_status is not None:
            self.get_logger().info('input ok: ECN torque active')
        self._last_status = status

    def _warn_unmappable(self, msg: JointState) -> None:
        found = self.mapper.problem(msg.name, 'joint_states', positions=len(msg.position),
                                    velocities=len(msg.velocity))
        if found is None:
            return
        key, problem = found
        held_back = self._problems.report(key, time.monotonic())
        if held_back is not None:
            self.get_logger().warning(f'{problem}: zero torque until complete samples arrive'
                                      + held_back_note(held_back))


def main(args: list[str] | None = None) -> int:
    """Run ecn_node; exit code 2 when the model or a parameter is bad."""
    torch.set_num_threads(1)
    return run_node('ecn_node', EcnNode, (ExoControllerError, ValueError), args)


if __name__ == '__main__':
    sys.exit(main())
