"""Build the JointState messages the nodes exchange (for probes, benchmarks and tests)."""

from __future__ import annotations

from typing import Iterable

from sensor_msgs.msg import JointState

from exo_controller.core.stamps import set_stamp_ns


def joint_state(stamp_ns: int, names: Iterable[str], position: Iterable[float] = (),
                velocity: Iterable[float] = (), effort: Iterable[float] = ()) -> JointState:
    """Return a sensor_msgs/JointState stamped ``stamp_ns`` (integer ns) with these values.

    Angles rad, velocities rad/s, efforts N*m (or N*m/kg on ``biomech/joint_moments``), in the
    order of ``names``.
    """
    msg = JointState()
    set_stamp_ns(msg.header.stamp, stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg
