"""Pure helpers of sim_node: validated settings and the exo torque command input (no ROS).

``ExoCommandInput`` maps a JointState-like (names, efforts) command to the simulator's
EXO_JOINTS order. Names not listed are ignored; a command missing one of the four joints,
naming a joint more than once, with a non-finite value, or with mismatched lengths is rejected
(zero torque, counted in ``rejected``; ``last_problem`` says which kind, for de-duplicated
logging). A command older than ``watchdog_s`` of simulated time gives zero torque.

:func:`sim_node_config` turns sim_node's type-checked parameter values into validated settings.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.model_builder import EXO_JOINTS, EXO_MAX_TORQUE_NM
from exo_sim.core.walk.runner import WalkConfig


@dataclass(frozen=True)
class SimNodeConfig:
    """sim_node settings.

    :param walk: task, body, delay, seed. :param real_time_factor: sim seconds per wall second
        (> 0). :param publish_clock: publish /clock with the simulated time.
    :param policy: human policy folder ('' = models/human_policy, 'none' = reference PD only).
    :param reset_on_fall: start again at the reference pose when the human falls.
    :param command_watchdog_s: age (sim time) after which a torque command is dropped.
    """

    walk: WalkConfig
    real_time_factor: float = 1.0
    publish_clock: bool = False
    policy: str = ''
    reset_on_fall: bool = True
    command_watchdog_s: float = 0.1

    def __post_init__(self) -> None:
        if not 0.01 <= self.real_time_factor <= 100.0 or not math.isfinite(
                self.real_time_factor):
            raise ConfigError(f'real_time_factor must be in [0.01, 100], got '
                              f'{self.real_time_factor}')
        if not self.command_watchdog_s > 0:
            raise ConfigError(f'command_watchdog_s must be > 0, got {self.command_watchdog_s}')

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


#: Seeds the environment accepts (it adds the reset count to the seed).
MAX_SEED = 2 ** 31 - 1
#: Longest actuation delay sim_node accepts, s (the paper's delays are tens of ms).
MAX_ACTUATION_DELAY_S = 1.0


def _require(name: str, value: object, ok: bool, requirement: str) -> None:
    if not ok:
        raise ConfigError(f"parameter '{name}': expected {requirement}, found {value!r}")


def sim_node_config(p: dict) -> SimNodeConfig:
    """Validate sim_node settings from type-checked parameter values (name -> value).

    Every number must be finite (a NaN slope would pass the range checks and make the human
    fall every step); ``seed`` in [0, MAX_SEED]; ``actuation_delay_s`` in
    [0, MAX_ACTUATION_DELAY_S] s; ``command_watchdog_s`` in (0, 10] s.

    :raises ConfigError: naming the parameter, what was expected and what was found.
    """
    for name in ('speed_mps', 'slope_deg', 'body_mass_kg', 'body_height_m',
                 'actuation_delay_s', 'real_time_factor', 'command_watchdog_s'):
        _require(name, p[name], math.isfinite(p[name]), 'a finite number')
    _require('seed', p['seed'], 0 <= p['seed'] <= MAX_SEED, f'0 <= seed <= {MAX_SEED}')
    _require('actuation_delay_s', p['actuation_delay_s'],
             0.0 <= p['actuation_delay_s'] <= MAX_ACTUATION_DELAY_S,
             f'0 <= actuation_delay_s <= {MAX_ACTUATION_DELAY_S} s')
    _require('command_watchdog_s', p['command_watchdog_s'],
             0.0 < p['command_watchdog_s'] <= 10.0, '0 < command_watchdog_s <= 10 s')
    clock = str(p['publish_clock']).lower()
    _require('publish_clock', p['publish_clock'], clock in ('auto', 'true', 'false'),
             "'auto', 'true' or 'false'")
    walk = WalkConfig(speed_mps=p['speed_mps'], slope_deg=p['slope_deg'],
                      height_m=p['body_height_m'], mass_kg=p['body_mass_kg'],
                      actuation_delay_s=p['actuation_delay_s'], seed=p['seed'],
                      speed_regulation=p['speed_regulation'])
    rtf = p['real_time_factor']
    return SimNodeConfig(walk=walk, real_time_factor=rtf,
                         publish_clock=(rtf != 1.0) if clock == 'auto' else clock == 'true',
                         policy=p['policy'], reset_on_fall=p['reset_on_fall'],
                         command_watchdog_s=p['command_watchdog_s'])
