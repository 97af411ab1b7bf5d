"""sim_node: the MuJoCo human walking in (scaled) real time, exo torque from ROS (thin shell).

Publishes (100 Hz of simulated time, RELIABLE):

- ``joint_states`` (sensor_msgs/JointState): hip_flexion_l/r, knee_flexion_l/r, ankle_dorsi_l/r;
  position rad, velocity rad/s, flexion (dorsiflexion) positive; stamp = start time + sim time.
- ``biomech/joint_moments`` (JointState, effort = simulated biological moment, N*m/kg,
  flexion-positive, same names).
- ``sim/exo_torque_applied`` (JointState, effort = exo torque applied after the delay, N*m).
- ``/clock`` (rosgraph_msgs/Clock) with the simulated time when ``publish_clock`` (default: on
  whenever real_time_factor != 1).

Subscribes ``exo/torque_command`` (JointState, effort N*m by joint name; best-effort QoS, so
reliable publishers match too); the command is applied through the simulator's actuation delay.
All physics and bookkeeping are in :class:`exo_sim.core.walk.runner.SimRunner`, or with
parameter ``human`` 'myoleg' in :class:`exo_sim.core.mcn.myoleg_walk.MyoLegRunner` (same
topics).
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from exo_controller.core.problem_log import held_back_note, ProblemLog
from exo_controller.core.stamps import set_stamp_ns
from exo_controller.ros.parameters import declare_spec
from exo_sim.core.errors import ExoSimError
from exo_sim.core.mcn.myoleg_policy import controller_description
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.walk.node_io import (ExoCommandInput, parameter_error, SIM_NODE_SPEC,
                                       sim_node_config)
from exo_sim.core.walk.runner import resolve_policy, SimRunner


def _stamp(msg, t_ns: int) -> None:
    set_stamp_ns(msg.header.stamp, t_ns)


def _myoleg_runner(config):
    """Return the MyoLeg human's runner (its policy and controller, the MCN of ``config.mcn``).

    ``config.policy``: '' = the trained MyoLeg policy, 'none' = the controller alone.
    """
    from exo_sim.core.mcn.myoleg_mcn import default_myoleg_mcn_dir, load_myoleg_mcn
    from exo_sim.core.mcn.myoleg_policy import resolve_myoleg_policy
    from exo_sim.core.mcn.myoleg_walk import MyoLegRunner
    mcn = load_myoleg_mcn(config.mcn or default_myoleg_mcn_dir())
    return MyoLegRunner(config.walk, mcn, policy=resolve_myoleg_policy(config.policy))


class SimNode(Node):
    """ROS shell of :class:`SimRunner`. Raises ExoSimError / ValueError on bad settings."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('sim_node', **node_kwargs)
        self.config = sim_node_config(declare_spec(self, SIM_NODE_SPEC, parameter_error))
        policy = None
        if self.config.human == 'myoleg':
            self.runner = _myoleg_runner(self.config)
        else:
            policy = resolve_policy(self.config.policy)
            self.runner = SimRunner(self.config.walk, policy)
        self.commands = ExoCommandInput(self.config.command_watchdog_s)
        self._start_ns = self.get_clock().now().nanoseconds
        self._sim_elapsed_s = 0.0  # sim time over resets (stamps keep increasing)
        self._stopped = False
        self._falls = 0
        self._problems = ProblemLog()
        self.joint_pub = self.create_publisher(JointState, 'joint_states', 100)
        self.moment_pub = self.create_publisher(JointState, 'biomech/joint_moments', 100)
        self.exo_pub = self.create_publisher(JointState, 'sim/exo_torque_applied', 100)
        self.clock_pub = (self.create_publisher(Clock, '/clock', 10)
                          if self.config.publish_clock else None)
        self.create_subscription(JointState, 'exo/torque_command', self._on_command,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.create_timer(self.config.timer_period_s, self._on_timer)
        self.get_logger().info(
            f'speed {self.config.walk.speed_mps} m/s, slope {self.config.walk.slope_deg} deg, '
            f'body {self.config.walk.mass_kg} kg / {self.config.walk.height_m} m, delay '
            f'{self.config.walk.actuation_delay_s} s, rtf {self.config.real_time_factor}, '
            + (f'human myoleg ({self.runner.muscle_count} muscles, '
               f'{controller_description(self.runner.policy)}, MCN '
               f"{self.runner.sim.mcn.card.get('path')})"
               if self.config.human == 'myoleg' else
               f"policy {policy.card.get('path') if policy else 'none (reference PD only)'}"))

    def _sim_now_s(self) -> float:
        return self._sim_elapsed_s + self.runner.time_s

    def _on_command(self, msg: JointState) -> None:
        if self.commands.update(msg.name, msg.effort, self._sim_now_s()):
            return
        held_back = self._problems.report(self.commands.last_problem, time.monotonic())
        if held_back is not None:
            self.get_logger().warning(f'bad exo/torque_command ({self.commands.last_error}): '
                                      'zero exo torque until a valid one arrives'
                                      + held_back_note(held_back))

    def _on_timer(self) -> None:
        if self._stopped:
            return
        self.runner.set_exo_command(self.commands.current(self._sim_now_s()))
        rec = self.runner.step()
        t_ns = self._start_ns + int(round(self._sim_now_s() * 1e9))
        self._publish(rec, t_ns)
        if rec.fell:
            self._falls += 1
            self.get_logger().warning(f'fall #{self._falls} after {rec.time_s:.2f} s'
                                      + (': restarting' if self.config.reset_on_fall else ''))
            if self.config.reset_on_fall:
                self._sim_elapsed_s += self.runner.time_s
                self.runner.reset()
            else:
                self._stopped = True

    def _publish(self, rec, t_ns: int) -> None:
        js = JointState()
        _stamp(js, t_ns)
        js.name = list(LEG_JOINTS)
        js.position = rec.angle_rad.tolist()
        js.velocity = rec.velocity_rad_s.tolist()
        self.joint_pub.publish(js)
        mom = JointState()
        mom.header.stamp = js.header.stamp
        mom.name = list(LEG_JOINTS)
        mom.effort = (rec.bio_nm / self.runner.body_mass_kg).tolist()
        self.moment_pub.publish(mom)
        exo = JointState()
        exo.header.stamp = js.header.stamp
        exo.name = list(EXO_JOINTS)
        exo.effort = rec.exo_nm.tolist()
        self.exo_pub.publish(exo)
        if self.clock_pub is not None:
            clock = Clock()
            clock.clock = js.header.stamp
            self.clock_pub.publish(clock)


def main(args: list[str] | None = None) -> int:
    """Run sim_node; exit code 2 when a parameter or the policy is bad."""
    from exo_controller.ros.node_main import run_node
    return run_node('sim_node', SimNode, (ExoSimError, ValueError), args)


if __name__ == '__main__':
    sys.exit(main())
