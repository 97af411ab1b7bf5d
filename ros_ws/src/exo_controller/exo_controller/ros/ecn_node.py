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
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from exo_controller.core.controller import EcnController, JointSample, Status, TorqueCommand
from exo_controller.core.ecn_params import AUTO_MODEL, ECN_NODE_SPEC
from exo_controller.core.errors import ConfigError, ExoControllerError
from exo_controller.core.features import N_JOINTS
from exo_controller.core.joint_map import JointMapper
from exo_controller.core.stamps import set_stamp_ns, stamp_to_ns
from exo_controller.core.model_cache import ModelCache
from exo_controller.core.terrain_selector import TerrainSelector
from exo_controller.core.node_config import ecn_node_config, EcnNodeConfig
from exo_controller.core.problem_log import held_back_note, ProblemLog
from exo_controller.ros.node_main import run_node, set_process_scheduling
from exo_controller.ros.parameters import declare_spec


#: Folder of the terrain selector under models_dir (``model:=auto`` without ``selector``).
SELECTOR_FOLDER = 'terrain_selector'
#: Queue depth of a reliable joint_states subscription and of the command publishers: 100 s
#: of a 100 Hz stream, so a replay far faster than the controller queues up instead of
#: overwriting the oldest samples (a depth of 1000 lost samples from a 60x replay).
RELIABLE_DEPTH = 10000
#: Queue depth of a best-effort joint_states subscription: a controller should not work
#: through a stale backlog.
BEST_EFFORT_DEPTH = 100


class CommandOutbox:
    """The outgoing messages of ecn_node, built once and rewritten in place for each command.

    ``torque_msg``: sensor_msgs/JointState, ``name`` the device joint names (set once),
    ``header.stamp`` and ``effort`` ((4,) N*m) written by :meth:`write`; ``commands_msg``:
    std_msgs/Float64MultiArray with ``data`` = the same (4,) N*m, or None without a commands
    topic. Reuse is safe: ``Publisher.publish`` converts the Python message into a C message of
    its own, hands that to ``rcl_publish`` and frees it before it returns (rclpy
    ``src/rclpy/publisher.cpp``), so no reference to the Python message outlives the call; the
    node's callbacks share its default mutually exclusive callback group, so writes never
    overlap.

    The float arrays are written through numpy views of the messages' ``array('d')`` buffers:
    one copy with no per-element conversion (assigning ``effort`` builds a new array from the
    value), and rclpy converts a buffer-backed field with one memcpy. The views keep the
    buffers exported, so resizing ``effort`` or ``data`` would raise instead of detaching them.

    :param joint_names: device names in JOINT_NAMES order (``N_JOINTS`` of them).
    :param commands: also fill ``commands_msg``.
    """

    def __init__(self, joint_names, commands: bool) -> None:
        self.torque_msg = JointState(name=list(joint_names), effort=[0.0] * N_JOINTS)
        self._stamp = self.torque_msg.header.stamp
        self._effort_nm = np.frombuffer(self.torque_msg.effort, dtype=np.float64)
        self.commands_msg = Float64MultiArray(data=[0.0] * N_JOINTS) if commands else None
        self._data_nm = (np.frombuffer(self.commands_msg.data, dtype=np.float64)
                         if commands else None)

    def write(self, command: TorqueCommand) -> None:
        """Put ``command`` (stamp ns, (4,) torque N*m) into the messages."""
        set_stamp_ns(self._stamp, command.stamp_ns)
        np.copyto(self._effort_nm, command.torque_nm)
        if self._data_nm is not None:
            np.copyto(self._data_nm, self._effort_nm)


class EcnNode(Node):
    """ROS shell of :class:`EcnController`. Raises ExoControllerError on bad settings.

    :param node_kwargs: passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides`` in tests).
    """

    def __init__(self, **node_kwargs) -> None:
        super().__init__('ecn_node', **node_kwargs)
        values = declare_spec(self, ECN_NODE_SPEC, ConfigError)
        self.config = ecn_node_config(values)
        # the table's output delay is applied once; a later set of output_delay_s replaces it
        self._values = {**values, 'delay_table': '',
                        'output_delay_s': self.config.controller.output_delay_s}
        self.models = ModelCache(self.config.models_dir or None)
        chooser = None
        if self.config.model == AUTO_MODEL:
            chooser, policies = self._load_selector(self.config.selector)
            model = self.models.get(chooser.current)
        else:
            model = self.models.get(self.config.model)
        self.controller = EcnController(model.numpy_net, self.config.controller,
                                        model_name=model.name)
        if chooser is not None:
            self.controller.choose_models_with(chooser, policies)
        # loading takes most of a control period: every model a switch may name is loaded now
        preloaded = self.models.preload()
        self._prepared: tuple[dict, EcnNodeConfig, object] | None = None
        #: Seconds the last parameter change held the executor (and so the control timer).
        self.last_set_parameters_s = 0.0
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.mapper = JointMapper(self.config.joint_names)
        # reliable: a deep queue so bursts (fast replays, busy CPUs) are delayed, not dropped;
        # best effort: a short one, a controller should not work through a stale backlog
        reliable = self.config.sensor_qos == 'reliable'
        qos = QoSProfile(depth=RELIABLE_DEPTH if reliable else BEST_EFFORT_DEPTH,
                         reliability=(ReliabilityPolicy.RELIABLE if reliable
                                      else ReliabilityPolicy.BEST_EFFORT))
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, qos)
        # a reliable writer drops unacknowledged commands once its history is full
        self.torque_pub = self.create_publisher(JointState, 'exo/torque_command',
                                                RELIABLE_DEPTH)
        self.commands_pub = (self.create_publisher(Float64MultiArray,
                                                   self.config.commands_topic, RELIABLE_DEPTH)
                             if self.config.commands_topic else None)
        self._outbox = CommandOutbox(self.config.joint_names,
                                     commands=self.commands_pub is not None)
        # the node's ROS clock (ROS time under use_sim_time); read through its handle, the
        # call Clock.now() makes, without building an rclpy Time per sample
        self._clock_handle = self.get_clock().handle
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
        self._set_scheduling(self.config.realtime_priority)
        self.get_logger().info(
            f"model '{model.name}' from {model.path}, trigger={self.config.trigger}, "
            f'rate={self.config.rate_hz} Hz, delay_s={self.config.controller.delay_s}, '
            f'max_torque={self.config.controller.max_torque_nm} N*m; ready to switch to '
            f'{preloaded}')

    def _set_scheduling(self, priority: int) -> None:
        """Run the node's threads on SCHED_FIFO at ``priority`` (> 0); warn if not permitted."""
        if priority <= 0:
            return
        try:
            threads = set_process_scheduling(priority)
        except OSError as exc:
            self.get_logger().warning(f'realtime_priority={priority}: cannot use SCHED_FIFO '
                                      f'({exc}); running on the normal scheduler')
            return
        self.get_logger().info(f'realtime_priority={priority}: {threads} threads on SCHED_FIFO')

    def _load_selector(self, selector: str) -> tuple[TerrainSelector, dict]:
        """Load the terrain selector and every model it names (model name -> policy).

        :raises ExoControllerError: the selector folder or one of its models is bad.
        """
        folder = selector or str(self.models.base / SELECTOR_FOLDER)
        chooser = TerrainSelector.from_folder(folder)
        policies = {name: self.models.get(name).numpy_net for name in chooser.model_names}
        chooser.reset()
        self.get_logger().info(f'model auto: terrain selector {folder} chooses among '
                               f'{list(chooser.model_names)}, starting with {chooser.current}')
        return chooser, policies

    def _check_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a parameter change and load what it needs; refuse it with the reason.

        Runs in the executor (between control periods): a model is taken from the cache
        filled at start, so only a folder not loaded before costs a load here.
        """
        start = time.perf_counter()
        try:
            changed = {p.name: p.value for p in params if p.name in ECN_NODE_SPEC}
            values = {**self._values, **changed}
            config = ecn_node_config(values)
            model = None
            if 'model' in changed and config.model == AUTO_MODEL:
                model = self._load_selector(config.selector)
            elif 'model' in changed:
                model = self.models.get(config.model)
            self._prepared = (values, config, model)
            return SetParametersResult(successful=True)
        except ExoControllerError as exc:
            self._prepared = None
            return SetParametersResult(successful=False, reason=str(exc))
        finally:
            self.last_set_parameters_s = time.perf_counter() - start

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Hand an accepted change to the controller; a model switch starts next period."""
        if self._prepared is None:
            return
        values, config, model = self._prepared
        self._prepared = None
        self._values = values
        self.config = config
        if isinstance(model, tuple):  # auto: the selector switches from the next period on
            self.controller.reconfigure(config.controller)
            self.controller.choose_models_with(*model)
            return
        if model is not None:
            self.controller.choose_models_with(None)
            self.get_logger().info(f"switching to model '{model.name}' from {model.path} "
                                   f'(blend {config.controller.switch_blend_s} s)')
        self.controller.reconfigure(config.controller,
                                    model.numpy_net if model is not None else None,
                                    model.name if model is not None else None)

    def _now_ns(self) -> int:
        """Now on the node clock, ns: ROS time (``/clock``) under use_sim_time, else system."""
        with self._clock_handle:  # held against destruction while in use, as Clock.now() does
            return self._clock_handle.get_now().nanoseconds

    def _on_joint_state(self, msg: JointState) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        selected = self.mapper.select_pair(msg.name, msg.position, msg.velocity)
        if selected is None:
            self._warn_unmappable(msg)
            command = self.controller.reject(stamp_ns, self._now_ns())
            if self.config.trigger == 'message':
                self._restart_watchdog_if_fresh()
                self._stale_published = False
                self._publish(command)
            else:
                self._report(Status.BAD_INPUT)
            return
        sample = JointSample(stamp_ns, *selected)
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
        outbox = self._outbox
        outbox.write(command)
        self.torque_pub.publish(outbox.torque_msg)
        if self.commands_pub is not None:
            self.commands_pub.publish(outbox.commands_msg)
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
    return run_node('ecn_node', EcnNode, (ExoControllerError, ValueError), args)


if __name__ == '__main__':
    sys.exit(main())
