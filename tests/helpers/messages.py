"""Message helpers shared by the ROS tests and the benchmarks."""

from __future__ import annotations

from sensor_msgs.msg import JointState

from exo_controller.core.stamps import set_stamp_ns, stamp_to_ns


def joint_state(stamp_ns: int, names, position, velocity) -> JointState:
    """Build a sensor_msgs/JointState with the given stamp (ns), names and values."""
    msg = JointState()
    set_stamp_ns(msg.header.stamp, stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    return msg


def stamp_ns_of(msg) -> int:
    """Return header.stamp of a message in integer ns."""
    return stamp_to_ns(msg.header.stamp)
