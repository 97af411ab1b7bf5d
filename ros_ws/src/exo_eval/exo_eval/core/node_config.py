"""Frozen, validated settings of replay_node, evaluator_node and recorder_node.

Each node reads its ROS parameters once into one of these; a bad value raises
:class:`ParameterError` naming the parameter, the value and the requirement, and the node
refuses to start (exit code 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from exo_controller.core.features import JOINT_NAMES
from exo_eval.core.errors import ExoEvalError


class ParameterError(ExoEvalError):
    """A node parameter has a value the node cannot run with.

    :param name: parameter name.
    :param value: the value found.
    :param requirement: what would be accepted.
    """

    def __init__(self, name: str, value: object, requirement: str) -> None:
        self.name = name
        self.value = value
        self.requirement = requirement
        super().__init__(f"parameter '{name}': expected {requirement}, found {value!r}")


#: Accepted replay real-time factors.
MIN_RATE = 0.01
MAX_RATE = 1000.0
#: Longest wait before the first sample, s.
MAX_START_DELAY_S = 60.0


def _check(name: str, value: object, ok: bool, requirement: str) -> None:
    if not ok:
        raise ParameterError(name, value, requirement)


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


@dataclass(frozen=True)
class ReplayConfig:
    """replay_node settings.

    :param bag: bag folder to replay.
    :param rate: real-time factor (2.0 = twice as fast as recorded), > 0.
    :param loop: start again at the end (stamps keep increasing, see core.replay).
    :param start_offset_s: bag time skipped at the start, s, >= 0.
    :param publish_clock: publish ``/clock`` with the bag time of the last sample sent.
    :param wait_for_subscribers: start when ``joint_states`` has this many subscriptions, >= 0.
    :param wait_for_moment_subscribers: the same for ``biomech/joint_moments``, >= 0.
    :param start_delay_s: wall time between the subscriptions being there and the first
        sample, s, in [0, MAX_START_DELAY_S].
    """

    bag: str
    rate: float = 1.0
    loop: bool = False
    start_offset_s: float = 0.0
    publish_clock: bool = False
    wait_for_subscribers: int = 0
    wait_for_moment_subscribers: int = 0
    start_delay_s: float = 0.5

    def __post_init__(self) -> None:
        _check('bag', self.bag, bool(self.bag), 'a bag folder')
        # below MIN_RATE a trial of seconds would take hours: a typo, not a replay
        _check('rate', self.rate, _finite(self.rate) and MIN_RATE <= self.rate <= MAX_RATE,
               f'{MIN_RATE:g} <= rate <= {MAX_RATE:g} (real-time factor)')
        _check('start_offset_s', self.start_offset_s,
               _finite(self.start_offset_s) and self.start_offset_s >= 0, '>= 0 s')
        for name in ('wait_for_subscribers', 'wait_for_moment_subscribers'):
            value = getattr(self, name)
            _check(name, value, isinstance(value, int) and 0 <= value <= 1000,
                   'an integer 0 <= n <= 1000')
        _check('start_delay_s', self.start_delay_s,
               _finite(self.start_delay_s) and 0 <= self.start_delay_s <= MAX_START_DELAY_S,
               f'0 <= start_delay_s <= {MAX_START_DELAY_S:g} s')


@dataclass(frozen=True)
class EvaluatorConfig:
    """evaluator_node settings.

    :param out_dir: folder for metrics.json, the tables and figures (created; files replaced).
    :param model_name: model name written into the trial record (decides ``model_role``).
    :param delay_s: torque delay the commands carry, s (the controller's ``output_delay_s``;
        written to the record and sets the expected gap at the start).
    :param bag: optional bag to take subject/condition/mass from ('' = from ``replay/status``).
    :param idle_timeout_s: end of trial after this long without ground truth, s, > 0.
    :param drain_s: after the replay finished, end once nothing arrived for this long, s (or at
        once when every sample sent has its command).
    :param figures: also draw the PNG figures (matplotlib, slower).
    :param joint_names: the names the streams use for hip_flexion_l, hip_flexion_r,
        knee_flexion_l, knee_flexion_r (ecn_node's ``joint_names``; default the contract names).
    """

    out_dir: str
    model_name: str = 'ecn_level'
    delay_s: float = 0.0
    bag: str = ''
    idle_timeout_s: float = 5.0
    drain_s: float = 5.0
    figures: bool = True
    joint_names: tuple[str, ...] = JOINT_NAMES

    def __post_init__(self) -> None:
        _check('out_dir', self.out_dir, bool(self.out_dir), 'an output folder')
        _check('model_name', self.model_name, bool(self.model_name), 'a model name')
        _check('delay_s', self.delay_s, _finite(self.delay_s) and 0 <= self.delay_s <= 1,
               '0 <= delay_s <= 1 s')
        _check('idle_timeout_s', self.idle_timeout_s,
               _finite(self.idle_timeout_s) and self.idle_timeout_s > 0, '> 0 s')
        _check('drain_s', self.drain_s, _finite(self.drain_s) and self.drain_s >= 0, '>= 0 s')
        names = tuple(self.joint_names)
        _check('joint_names', list(names),
               len(names) == len(JOINT_NAMES) and len(set(names)) == len(names)
               and all(isinstance(n, str) and n for n in names),
               f'{len(JOINT_NAMES)} distinct names for {list(JOINT_NAMES)}')


@dataclass(frozen=True)
class RecorderConfig:
    """recorder_node settings.

    :param out: bag folder to create; must not exist.
    :param topics: topic names to record (relative names resolve in the node's namespace).
    :param discovery_period_s: graph poll period for topics without a subscription yet, s.
    :param queue_depth: subscription queue depth (a full queue drops the oldest).
    :param status_period_s: period of the JSON counts on ``recorder/status``, s (0 = off).
    """

    out: str
    topics: tuple[str, ...]
    discovery_period_s: float = 0.1
    queue_depth: int = 10000
    status_period_s: float = 1.0

    def __post_init__(self) -> None:
        _check('out', self.out, bool(self.out), 'a bag folder that does not exist')
        _check('topics', list(self.topics),
               bool(self.topics) and all(isinstance(t, str) and t for t in self.topics),
               'a non-empty list of topic names')
        _check('discovery_period_s', self.discovery_period_s,
               _finite(self.discovery_period_s) and 0 < self.discovery_period_s <= 10,
               '0 < discovery_period_s <= 10 s')
        _check('queue_depth', self.queue_depth,
               isinstance(self.queue_depth, int) and 1 <= self.queue_depth <= 100_000,
               '1 <= queue_depth <= 100000')
        _check('status_period_s', self.status_period_s,
               _finite(self.status_period_s) and self.status_period_s >= 0, '>= 0 s')
