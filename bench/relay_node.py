"""A bare relay: subscribe ``joint_states``, republish each message on ``exo/torque_command``.

The latency baseline of :mod:`bench.node_latency`: best-effort subscription of depth 50, reliable
publisher of depth 100, ``rclpy.spin`` on the single-threaded executor (the plain way a ROS 2
Python node runs; ecn_node runs on the EventsExecutor of :mod:`exo_controller.ros.node_main`),
so the ratio of round trips says whether the controller, its own cost included, answers as fast
as a bare Python relay. Run it with ``python -m bench.relay_node [--ros-args ...]`` from the
repository root.
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import JointState


class RelayNode(Node):
    """Republish every joint state unchanged (stamp and names included).

    Parameter ``sensor_qos`` (``best_effort`` default, or ``reliable``) as ecn_node's.
    """

    def __init__(self, **node_kwargs) -> None:
        super().__init__('relay_node', **node_kwargs)
        qos = self.declare_parameter(
            'sensor_qos', 'best_effort',
            ParameterDescriptor(description="'best_effort' or 'reliable', as ecn_node")).value
        reliability = (ReliabilityPolicy.RELIABLE if qos == 'reliable'
                       else ReliabilityPolicy.BEST_EFFORT)
        self.pub = self.create_publisher(JointState, 'exo/torque_command', 100)
        self.create_subscription(JointState, 'joint_states', self.pub.publish,
                                 QoSProfile(depth=50, reliability=reliability))


def main(args: list[str] | None = None) -> int:
    """Spin the relay until SIGINT/SIGTERM."""
    rclpy.init(args=args)
    node = RelayNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
