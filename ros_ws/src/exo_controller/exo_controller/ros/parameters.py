"""Declare a node's parameters from its spec and read them once, checked.

Used by every node of the project: the node's :class:`~exo_controller.core.param_spec.NodeSpec`
is the one place its parameters are stated.
"""

from __future__ import annotations

import array
from typing import Iterable

from rclpy.exceptions import InvalidParameterValueException, ParameterUninitializedException
from rclpy.node import Node
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from exo_controller.core.param_spec import NodeSpec, ParamSpec
from exo_controller.core.parameters import ErrorFactory, unknown_parameter_warnings

#: Declared by rclpy itself (TimeSource) or by QoS overrides; never a typo.
_BUILTIN_PREFIXES = ('use_sim_time', 'qos_overrides.', 'start_type_description_service')


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Build the ROS descriptor of ``spec``: description, range, read-only, dynamic typing.

    Typing is dynamic so that ``rate_hz:=100`` (an integer) reaches the spec's type check
    (which takes it for a double) instead of failing inside rclpy.
    """
    fields = spec.descriptor_fields()
    desc = ParameterDescriptor(description=fields['description'],
                               additional_constraints=fields['additional_constraints'],
                               read_only=fields['read_only'], dynamic_typing=True)
    if 'floating_point_range' in fields:
        low, high = fields['floating_point_range']
        desc.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                        to_value=float(high), step=0.0)]
    if 'integer_range' in fields:
        low, high = fields['integer_range']
        desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
    return desc


def ros_value(node: Node, name: str) -> object:
    """Value of ``name`` as Python: ``[]`` for an empty list (ROS keeps no element type)."""
    try:
        value = node.get_parameter(name).value
    except ParameterUninitializedException:
        return []
    if value is None:  # `topics:=[]` arrives as "not set"
        return []
    if isinstance(value, (tuple, array.array)):
        return list(value)
    return value


def declare_spec(node: Node, spec: NodeSpec, error: ErrorFactory) -> dict[str, object]:
    """Declare ``spec``'s parameters on ``node`` and return their values, checked by the spec.

    A parameter given to the node but not in ``spec`` is named in a warning.

    :raises: ``error(name, value, requirement)`` for a value of the wrong type or out of range.
    """
    for param in spec.params:
        try:
            node.declare_parameter(param.name, param.default_for_ros(), descriptor(param))
        except InvalidParameterValueException:
            # rclpy refused the override against the descriptor's range: say it our way
            given = getattr(node, '_parameter_overrides', {}).get(param.name)
            param.validate(given.value if given is not None else None, error)
            raise
    values = spec.check({name: ros_value(node, name) for name in spec.names}, error)
    warn_undeclared(node, spec.names)
    return values


def warn_undeclared(node: Node, known: Iterable[str]) -> None:
    """Log one warning per parameter given to ``node`` that it does not declare (a typo)."""
    # rclpy keeps the overrides it was given (command line, params files, constructor) only in
    # this attribute; there is no public listing of parameters that were given but not declared
    given = [name for name in getattr(node, '_parameter_overrides', {})
             if not name.startswith(_BUILTIN_PREFIXES) and not node.has_parameter(name)]
    for line in unknown_parameter_warnings(node.get_name(), given, known):
        node.get_logger().warning(line)
