"""Test-side names of the message helpers (exo_eval.ros.messages, exo_controller.core.stamps)."""

from __future__ import annotations

from exo_controller.core.stamps import stamp_to_ns
from exo_eval.ros.messages import joint_state  # noqa: F401


def stamp_ns_of(msg) -> int:
    """Return header.stamp of a message in integer ns."""
    return stamp_to_ns(msg.header.stamp)
