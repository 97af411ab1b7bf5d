"""Validated settings of ecn_node (pure; the node reads ROS parameters into this once)."""

from __future__ import annotations

from dataclasses import dataclass
import math

from exo_controller.core.controller import ControllerConfig
from exo_controller.core.delay_table import output_delay_from_table
from exo_controller.core.errors import ConfigError
from exo_controller.core.features import JOINT_NAMES

TRIGGERS = ('timer', 'message')
SENSOR_QOS = ('best_effort', 'reliable')


@dataclass(frozen=True)
class EcnNodeConfig:
    """Everything ecn_node needs besides the model weights.

    :param model: model folder, or a name under ``models_dir``.
    :param models_dir: folder for model names ('' = repository ``models/``).
    :param rate_hz: timer-mode publish rate, Hz.
    :param trigger: ``timer`` (publish at rate_hz) or ``message`` (once per input sample).
    :param joint_names: device names of JOINT_NAMES, used on input and output.
    :param commands_topic: Float64MultiArray topic for ros2_control ('' = off).
    :param sensor_qos: ``best_effort`` (matches any publisher) or ``reliable``.
    :param controller: the core controller settings.
    """

    model: str = 'ecn_level'
    models_dir: str = ''
    rate_hz: float = 100.0
    trigger: str = 'timer'
    joint_names: tuple[str, ...] = JOINT_NAMES
    commands_topic: str = ''
    sensor_qos: str = 'best_effort'
    controller: ControllerConfig = ControllerConfig()

    def __post_init__(self) -> None:
        if not self.model:
            raise ConfigError('model', self.model, 'a model folder or a name under models/')
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 1000.0):
            raise ConfigError('rate_hz', self.rate_hz, '1 <= rate_hz <= 1000 Hz')
        if self.trigger not in TRIGGERS:
            raise ConfigError('trigger', self.trigger, f'one of {list(TRIGGERS)}')
        if self.sensor_qos not in SENSOR_QOS:
            raise ConfigError('sensor_qos', self.sensor_qos, f'one of {list(SENSOR_QOS)}')
        names = tuple(self.joint_names)
        if len(names) != len(JOINT_NAMES) or len(set(names)) != len(names) or not all(names):
            raise ConfigError('joint_names', list(names),
                              f'{len(JOINT_NAMES)} distinct names, the device names of '
                              f'{list(JOINT_NAMES)} in that order')


def ecn_node_config(p: dict) -> EcnNodeConfig:
    """Build the validated config from type-checked parameter values (name -> value).

    ``slew_rate_nm_s`` 0 turns the limit off; a negative or non-finite value is refused (it
    would otherwise turn the limit off without a word). With ``delay_table`` set, the output
    delay is that table's value for ``condition``
    (:func:`exo_controller.core.delay_table.output_delay_from_table`).

    :raises ConfigError: a value out of its range, naming the parameter.
    """
    slew = float(p['slew_rate_nm_s'])
    if not (math.isfinite(slew) and slew >= 0):
        raise ConfigError('slew_rate_nm_s', slew, '>= 0 N*m/s (0 = no slew limit)')
    output_delay_s = float(p['output_delay_s'])
    table, condition = str(p.get('delay_table', '')), str(p.get('condition', ''))
    if table:
        if not condition:
            raise ConfigError('condition', condition, 'a condition label of the delay_table '
                                                      '(e.g. level_1.2)')
        output_delay_s = output_delay_from_table(table, condition)
    controller = ControllerConfig(
        delay_s=float(p['delay_s']), output_delay_s=output_delay_s,
        max_torque_nm=float(p['max_torque_nm']), watchdog_s=float(p['watchdog_s']),
        slew_rate_nm_s=slew if slew > 0 else None, max_gap_s=float(p['max_gap_s']))
    return EcnNodeConfig(
        model=str(p['model']), models_dir=str(p['models_dir']), rate_hz=float(p['rate_hz']),
        trigger=str(p['trigger']), joint_names=tuple(p['joint_names']),
        commands_topic=str(p['commands_topic']), sensor_qos=str(p['sensor_qos']),
        controller=controller)
