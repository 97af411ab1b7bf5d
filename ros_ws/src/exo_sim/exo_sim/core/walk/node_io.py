"""Pure helpers of sim_node: validated settings and the exo torque command input (no ROS).

``ExoCommandInput`` maps a JointState-like (names, efforts) command to the simulator's
EXO_JOINTS order. Names not listed are ignored; a command missing one of the four joints,
naming a joint more than once, with a non-finite value, or with mismatched lengths is rejected
(zero torque, counted in ``rejected``; ``last_problem`` says which kind, for de-duplicated
logging). A command older than ``watchdog_s`` of simulated time gives zero torque.

sim_node's parameters are stated once, in :data:`SIM_NODE_SPEC`
(:mod:`exo_controller.core.param_spec`); :func:`sim_node_config` turns their checked values into
validated settings.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from exo_controller.core.param_spec import NodeSpec, ParamSpec
from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.anthropometry import (MAX_HEIGHT_M, MAX_MASS_KG, MEDIAN_HEIGHT_M,
                                            MEDIAN_MASS_KG, MIN_HEIGHT_M, MIN_MASS_KG)
from exo_sim.core.sim.simulator import MAX_SLOPE_DEG
from exo_sim.core.sim.model_builder import EXO_JOINTS, EXO_MAX_TORQUE_NM
from exo_sim.core.walk.runner import WalkConfig


#: Seeds the environment accepts (it adds the reset count to the seed).
MAX_SEED = 2 ** 31 - 1
#: Human models sim_node can simulate (as ``exo-sim walk --human``).
HUMAN_MODELS = ('planar', 'myoleg')
#: Longest actuation delay sim_node accepts, s (the paper's delays are tens of ms).
MAX_ACTUATION_DELAY_S = 1.0

SIM_NODE_SPEC = NodeSpec('sim_node', 'exo_sim', (
    ParamSpec('speed_mps', 1.2, 'Commanded walking speed; the policy is trained on 0.65-2.0 '
                                'm/s, outside it the human may fall.',
              unit='m/s', low=0.3, high=3.0),
    ParamSpec('slope_deg', 0.0, 'Ground slope, incline positive.', unit='deg', low=-MAX_SLOPE_DEG,
              high=MAX_SLOPE_DEG),
    ParamSpec('body_mass_kg', MEDIAN_MASS_KG, 'Body mass (default: the median adult of the '
                                              'anthropometric table); scales segment masses.',
              unit='kg', low=MIN_MASS_KG, high=MAX_MASS_KG),
    ParamSpec('body_height_m', MEDIAN_HEIGHT_M, 'Body height (default: the median adult); '
                                                'scales segment lengths.',
              unit='m', low=MIN_HEIGHT_M, high=MAX_HEIGHT_M),
    ParamSpec('actuation_delay_s', 0.025, 'Delay from torque command to applied exo torque, '
                                          'rounded up to 2 ms physics steps.',
              unit='s', low=0.0, high=MAX_ACTUATION_DELAY_S),
    ParamSpec('seed', 0, 'Simulation seed.', low=0, high=MAX_SEED),
    ParamSpec('real_time_factor', 1.0, 'Simulated seconds per wall second. != 1 should be used '
                                       'with publish_clock and use_sim_time in the other nodes, '
                                       'else their clocks disagree with the stamps.',
              low=0.01, high=100.0),
    ParamSpec('publish_clock', 'auto', "'auto' (publish /clock when real_time_factor != 1), "
                                       "'true' or 'false'.",
              choices=('auto', 'true', 'false')),
    ParamSpec('policy', '', "Human policy folder ('' = models/human_policy, for human "
                            "'myoleg' models/human_policy_myoleg; 'none' = reference PD only, "
                            'or the MyoLeg controller alone; falls in about 1 s).'),
    ParamSpec('reset_on_fall', True, 'Start again at the reference pose after a fall (else '
                                     'stop stepping).'),
    ParamSpec('command_watchdog_s', 0.1, 'A torque command older than this (sim time) is '
                                         'dropped; too long keeps applying a dead '
                                         "controller's torque.",
              unit='s', low=0.0, high=10.0, low_open=True),
    ParamSpec('speed_regulation', True, "Outer PI speed loop: the policy's speed input is "
                                        'adjusted so that the mean speed follows speed_mps '
                                        '(false = unchanged).'),
    ParamSpec('human', 'planar', "Human model: 'planar' (torque-driven, the trained policy) or "
                                 "'myoleg' (myo-sim 80-muscle legs: the trained MyoLeg "
                                 'policy on a reference-tracking controller, MCN; falls '
                                 'within about 2 s).',
              choices=HUMAN_MODELS),
    ParamSpec('mcn', '', "MyoLeg MCN folder for human 'myoleg' ('' = models/mcn_myoleg)."),
))


def parameter_error(name: str, value: object, requirement: str) -> ConfigError:
    """Build the package's error for a bad sim_node parameter (param_spec's ErrorFactory)."""
    return ConfigError(f"parameter '{name}': expected {requirement}, found {value!r}")


@dataclass(frozen=True)
class SimNodeConfig:
    """sim_node settings.

    :param walk: task, body, delay, seed. :param real_time_factor: sim seconds per wall second
        (> 0). :param publish_clock: publish /clock with the simulated time.
    :param policy: human policy folder ('' = models/human_policy, for human 'myoleg'
        models/human_policy_myoleg; 'none' = reference PD only or the MyoLeg controller).
    :param reset_on_fall: start again at the reference pose when the human falls.
    :param command_watchdog_s: age (sim time) after which a torque command is dropped.
    :param human: human model, one of :data:`HUMAN_MODELS`.
    :param mcn: MyoLeg MCN folder ('' = models/mcn_myoleg); used with human 'myoleg'.
    """

    walk: WalkConfig
    real_time_factor: float = SIM_NODE_SPEC['real_time_factor'].default
    publish_clock: bool = False
    policy: str = SIM_NODE_SPEC['policy'].default
    reset_on_fall: bool = SIM_NODE_SPEC['reset_on_fall'].default
    command_watchdog_s: float = SIM_NODE_SPEC['command_watchdog_s'].default
    human: str = SIM_NODE_SPEC['human'].default
    mcn: str = SIM_NODE_SPEC['mcn'].default

    def __post_init__(self) -> None:
        for name in ('real_time_factor', 'command_watchdog_s', 'human'):
            SIM_NODE_SPEC[name].validate(getattr(self, name), parameter_error)

    @property
    def timer_period_s(self) -> float:
        """Wall-clock period of the stepping timer, s."""
        return self.walk.control_dt_s / self.real_time_factor


class ExoCommandInput:
    """Latest exo torque command (N*m, flexion-positive) by joint name, with a watchdog."""

    def __init__(self, watchdog_s: float = 0.1) -> None:
        self.watchdog_s = watchdog_s
        self._torque = np.zeros(len(EXO_JOINTS))
        self._time_s: float | None = None
        self.accepted = 0
        self.rejected = 0
        self.last_problem = ''
        self.last_error = ''

    def update(self, names: Sequence[str], efforts: Sequence[float], now_s: float) -> bool:
        """Take a command received at sim time ``now_s``; False (and zero torque) if invalid."""
        if len(names) != len(efforts):
            return self._reject('lengths', f'{len(names)} names but {len(efforts)} efforts')
        repeated = sorted(n for n, count in Counter(names).items() if count > 1)
        if repeated:
            # which of the values would be meant is unknowable: never take one silently
            return self._reject('duplicate', f'joints {repeated} named more than once')
        lookup = dict(zip(names, efforts))
        missing = [j for j in EXO_JOINTS if j not in lookup]
        if missing:
            return self._reject('missing', f'missing joints {missing} (got {list(names)[:8]})')
        torque = np.array([float(lookup[j]) for j in EXO_JOINTS])
        if not np.isfinite(torque).all():
            return self._reject('non_finite', f'non-finite effort {torque.tolist()}')
        self._torque = np.clip(torque, -EXO_MAX_TORQUE_NM, EXO_MAX_TORQUE_NM)
        self._time_s = now_s
        self.accepted += 1
        return True

    def current(self, now_s: float) -> np.ndarray:
        """(4,) torque to command at sim time ``now_s`` (zeros if none or stale)."""
        if self._time_s is None or now_s - self._time_s > self.watchdog_s:
            return np.zeros(len(EXO_JOINTS))
        return self._torque.copy()

    def _reject(self, kind: str, why: str) -> bool:
        self.rejected += 1
        self.last_problem = kind
        self.last_error = why
        self._torque = np.zeros(len(EXO_JOINTS))
        self._time_s = None
        return False


def sim_node_config(p: dict) -> SimNodeConfig:
    """Validate sim_node settings from parameter values (name -> value, every parameter).

    Each value is checked against :data:`SIM_NODE_SPEC` (type, a finite number in range, one
    of the choices): a NaN slope would pass a plain range check and make the human fall every
    step.

    :raises ConfigError: naming the parameter, what was expected and what was found.
    """
    clock = p['publish_clock']
    # `publish_clock:=true` reaches the node as a bool (ROS reads the value as YAML)
    clock = str(clock).lower() if isinstance(clock, (bool, str)) else clock
    p = SIM_NODE_SPEC.check({**p, 'publish_clock': clock}, parameter_error)
    clock = p['publish_clock']
    walk = WalkConfig(speed_mps=p['speed_mps'], slope_deg=p['slope_deg'],
                      height_m=p['body_height_m'], mass_kg=p['body_mass_kg'],
                      actuation_delay_s=p['actuation_delay_s'], seed=p['seed'],
                      speed_regulation=p['speed_regulation'])
    rtf = p['real_time_factor']
    return SimNodeConfig(walk=walk, real_time_factor=rtf,
                         publish_clock=(rtf != 1.0) if clock == 'auto' else clock == 'true',
                         policy=p['policy'], reset_on_fall=p['reset_on_fall'],
                         command_watchdog_s=p['command_watchdog_s'], human=p['human'],
                         mcn=p['mcn'])
