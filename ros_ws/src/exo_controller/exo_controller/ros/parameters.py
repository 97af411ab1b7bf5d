"""Declare a node's parameters from its table and read them once, type-checked.

Used by every node of the project: ``PARAMETERS`` (name -> (default, description)) is the one
place a node's parameters are listed.
"""

from __future__ import annotations

from typing import Iterable, Mapping

from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor

from exo_controller.core.parameters import (coerce_parameters, ErrorFactory,
                                            unknown_parameter_warnings)

#: Declared by rclpy itself (TimeSource) or by QoS overrides; never a typo.
_BUILTIN_PREFIXES = ('use_sim_time', 'qos_overrides.', 'start_type_description_service')


def declare_and_read(node: Node, table: Mapping[str, tuple[object, str]],
                     error: ErrorFactory) -> dict[str, object]:
    """Declare ``table``'s parameters on ``node`` and return their values, type-checked.

    Dynamic typing lets ``rate_hz:=100`` (an integer) reach the check instead of failing
    inside rclpy; :func:`~exo_controller.core.parameters.coerce_parameter` then converts it.
    A parameter given to the node but not in ``table`` is named in a warning.

    :raises: ``error(name, value, requirement)`` for a value of the wrong type.
    """
    for name, (default, description) in table.items():
        node.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                  dynamic_typing=True))
    raw = {name: node.get_parameter(name).value for name in table}
    values = coerce_parameters(raw, table, error)
    warn_undeclared(node, table)
    return values


def warn_undeclared(node: Node, known: Iterable[str]) -> None:
    """Log one warning per parameter given to ``node`` that it does not declare (a typo)."""
    # rclpy keeps the overrides it was given (command line, params files, constructor) only in
    # this attribute; there is no public listing of parameters that were given but not declared
    given = [name for name in getattr(node, '_parameter_overrides', {})
             if not name.startswith(_BUILTIN_PREFIXES) and not node.has_parameter(name)]
    for line in unknown_parameter_warnings(node.get_name(), given, known):
        node.get_logger().warning(line)
