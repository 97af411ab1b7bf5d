"""Validated settings of ecn_node (pure; the node reads ROS parameters into this once).

Defaults and ranges come from :data:`exo_controller.core.ecn_params.ECN_NODE_SPEC`.
"""

from __future__ import annotations

from dataclasses import dataclass

from exo_controller.core.controller import ControllerConfig
from exo_controller.core.delay_table import output_delay_from_table
from exo_controller.core.ecn_params import ECN_NODE_SPEC
from exo_controller.core.errors import ConfigError

_D = ECN_NODE_SPEC.defaults()
TRIGGERS = ECN_NODE_SPEC['trigger'].choices
SENSOR_QOS = ECN_NODE_SPEC['sensor_qos'].choices
#: The settings EcnNodeConfig holds itself (the rest go into ControllerConfig).
_NODE_FIELDS = ('model', 'models_dir', 'selector', 'rate_hz', 'trigger', 'joint_names',
                'commands_topic', 'sensor_qos', 'realtime_priority')


@dataclass(frozen=True)
class EcnNodeConfig:
    """Everything ecn_node needs besides the model weights (see ECN_NODE_SPEC for each field).

    :param model: model folder, a name under ``models_dir``, or ``auto``.
    :param models_dir: folder for model names ('' = ``$EXO_MODELS_DIR`` or ``models/``).
    :param selector: terrain selector folder for ``auto`` ('' = under models_dir).
    :param rate_hz: timer-mode publish rate, Hz.
    :param trigger: ``timer`` (publish at rate_hz) or ``message`` (once per input sample).
    :param joint_names: device names of JOINT_NAMES, used on input and output.
    :param commands_topic: Float64MultiArray topic for ros2_control ('' = off).
    :param sensor_qos: ``best_effort`` (matches any publisher) or ``reliable``.
    :param realtime_priority: SCHED_FIFO priority of the node's threads, 1-99 (0 = normal).
    :param controller: the core controller settings.
    """

    model: str = _D['model']
    models_dir: str = _D['models_dir']
    selector: str = _D['selector']
    rate_hz: float = _D['rate_hz']
    trigger: str = _D['trigger']
    joint_names: tuple[str, ...] = _D['joint_names']
    commands_topic: str = _D['commands_topic']
    sensor_qos: str = _D['sensor_qos']
    realtime_priority: int = _D['realtime_priority']
    controller: ControllerConfig = ControllerConfig()

    def __post_init__(self) -> None:
        for name in _NODE_FIELDS:
            ECN_NODE_SPEC[name].validate(getattr(self, name), ConfigError)


def ecn_node_config(p: dict) -> EcnNodeConfig:
    """Build the validated config from parameter values (name -> value, every parameter).

    Each value is checked against its spec (type, range, choices). ``slew_rate_nm_s`` 0 turns
    the limit off. With ``delay_table`` set, the output delay is that table's value for
    ``condition`` (:func:`exo_controller.core.delay_table.output_delay_from_table`).

    :raises ConfigError: a value of the wrong type or out of its range, naming the parameter.
    """
    p = ECN_NODE_SPEC.check(p, ConfigError)
    output_delay_s = p['output_delay_s']
    if p['delay_table']:
        if not p['condition']:
            raise ConfigError('condition', p['condition'], 'a condition label of the '
                                                           'delay_table (e.g. level_1.2)')
        output_delay_s = output_delay_from_table(p['delay_table'], p['condition'])
    slew = p['slew_rate_nm_s']
    controller = ControllerConfig(
        delay_s=p['delay_s'], output_delay_s=output_delay_s,
        max_torque_nm=p['max_torque_nm'], watchdog_s=p['watchdog_s'],
        slew_rate_nm_s=slew if slew > 0 else None, max_gap_s=p['max_gap_s'],
        switch_blend_s=p['switch_blend_s'])
    return EcnNodeConfig(**{name: p[name] for name in _NODE_FIELDS}, controller=controller)
