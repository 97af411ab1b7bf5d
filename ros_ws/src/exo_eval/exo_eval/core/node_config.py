"""Parameter specs and frozen, validated settings of replay_node, evaluator_node, recorder_node.

Each parameter is stated once, in :data:`REPLAY_NODE_SPEC`, :data:`EVALUATOR_NODE_SPEC` or
:data:`RECORDER_NODE_SPEC` (:mod:`exo_controller.core.param_spec`); the config classes take their
defaults and ranges from them. Each node reads its ROS parameters once into one of these; a bad
value raises :class:`ParameterError` naming the parameter, the value and the requirement, and
the node refuses to start (exit code 2).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from exo_controller.core.features import JOINT_NAMES
from exo_controller.core.param_spec import NodeSpec, ParamSpec
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.recording import DEFAULT_SEGMENT_S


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


#: Accepted replay real-time factors (below MIN_RATE a trial of seconds takes hours: a typo).
MIN_RATE = 0.01
MAX_RATE = 1000.0
#: Longest wait before the first sample, s.
MAX_START_DELAY_S = 60.0
#: Topics recorder_node records by default.
DEFAULT_TOPICS = ('joint_states', 'biomech/joint_moments', 'exo/torque_command')


def _joint_names_ok(value: object) -> bool:
    names = tuple(value)
    return len(names) == len(JOINT_NAMES) and len(set(names)) == len(names) and all(names)


def _topics_ok(value: object) -> bool:
    return bool(value) and all(value)


REPLAY_NODE_SPEC = NodeSpec('replay_node', 'exo_eval', (
    ParamSpec('bag', '', 'Trial bag folder (exo_eval layout). Missing or unreadable: the node '
                         'exits 2 naming the file.',
              check=bool, requirement='a bag folder'),
    ParamSpec('rate', 1.0, "Real-time factor (1.0 = recorded timing, 20.0 = 20x faster). "
                           "Stamps are the bag's own at any rate; too fast for the controller "
                           'queues the samples up (reliable) or drops them (best effort).',
              low=MIN_RATE, high=MAX_RATE),
    ParamSpec('loop', False, 'Start again at the end; stamps of later passes continue after the '
                             'last one (never backwards).'),
    ParamSpec('start_offset_s', 0.0, 'Bag time skipped at the start.', unit='s', low=0.0),
    ParamSpec('publish_clock', False, 'Publish /clock with the stamp of the last sample sent, so '
                                      'use_sim_time nodes follow the bag.'),
    ParamSpec('wait_for_subscribers', 0, 'Start only when joint_states has at least this many '
                                         'subscriptions (0 = at once). Samples sent before a '
                                         'subscriber matched are lost to it.',
              low=0, high=1000),
    ParamSpec('wait_for_moment_subscribers', 0, 'Same for biomech/joint_moments.',
              low=0, high=1000),
    ParamSpec('start_delay_s', 0.5, 'Wall time between the subscriptions being there and the '
                                    'first sample (lets subscribers finish their side of '
                                    'discovery; too short loses the first samples).',
              unit='s', low=0.0, high=MAX_START_DELAY_S),
    ParamSpec('exit_at_end', True, 'Exit 0 at the end of the bag (not looping) once reliable '
                                   'subscribers acknowledged everything; false keeps the node '
                                   'alive.'),
))

EVALUATOR_NODE_SPEC = NodeSpec('evaluator_node', 'exo_eval', (
    ParamSpec('out_dir', '', 'Output folder for metrics.json, table1.md/.csv, report.md, '
                             'figures/ (created; files of the same names are replaced). '
                             'Required.',
              check=bool, requirement='an output folder'),
    ParamSpec('model_name', 'ecn_level', 'Model name written into the record (the one ecn_node '
                                         'runs); decides model_role matched/mismatch/forced.',
              check=bool, requirement='a model name'),
    ParamSpec('delay_s', 0.0, "Torque delay the commands carry: ecn_node's output_delay_s. A "
                              'wrong value shifts the expected warm-up gap and the recorded '
                              'delay.',
              unit='s', low=0.0, high=1.0),
    ParamSpec('bag', '', "Bag to read subject/condition/mass from ('' = from replay/status)."),
    ParamSpec('idle_timeout_s', 5.0, 'End the trial after this long without ground truth.',
              unit='s', low=0.0, low_open=True),
    ParamSpec('drain_s', 5.0, 'After replay/status says finished: end once every sample sent '
                              'has its command, or after this long without any message.',
              unit='s', low=0.0),
    ParamSpec('figures', True, 'Also draw figures/*.png (matplotlib; adds a few seconds).'),
    ParamSpec('joint_names', JOINT_NAMES, 'Names the streams use for hip_flexion_l, '
                                          'hip_flexion_r, knee_flexion_l, knee_flexion_r '
                                          "(ecn_node's joint_names).",
              check=_joint_names_ok,
              requirement=f'{len(JOINT_NAMES)} distinct names for {list(JOINT_NAMES)}'),
))

RECORDER_NODE_SPEC = NodeSpec('recorder_node', 'exo_eval', (
    ParamSpec('out', '', 'Bag folder to create (rosbag2 version 9, MCAP). Must not exist: the '
                         'node refuses to start rather than overwrite.',
              check=bool, requirement='a bag folder that does not exist'),
    ParamSpec('topics', DEFAULT_TOPICS, 'Topics to record; relative names resolve in the node '
                                        'namespace. A topic without a publisher is subscribed '
                                        'when one appears.',
              check=_topics_ok, requirement='a non-empty list of topic names'),
    ParamSpec('discovery_period_s', 0.1, 'Graph poll period for topics not yet subscribed. '
                                         'Messages published before the subscription exists '
                                         'are missed.',
              unit='s', low=0.0, high=10.0, low_open=True),
    ParamSpec('queue_depth', 10000, 'Subscription queue depth; a full queue drops the oldest '
                                    'messages (lost, counted).',
              low=1, high=100_000),
    ParamSpec('status_period_s', 1.0, 'Period of the JSON counts on recorder/status (0 = off).',
              unit='s', low=0.0),
    ParamSpec('segment_s', DEFAULT_SEGMENT_S, 'The open part of the bag is closed into a '
                                              'complete MCAP file this often: the most a killed '
                                              'recorder loses. Larger values lose more.',
              unit='s', low=0.0, high=60.0, low_open=True),
    ParamSpec('merge_on_close', True, 'On a clean stop merge the segment files into one '
                                      '<bag>.mcap (false: keep the split bag).'),
))


def _validate(config: object, spec: NodeSpec) -> None:
    """Check every field of a config dataclass against the spec of the same name."""
    for field in fields(config):
        spec[field.name].validate(getattr(config, field.name), ParameterError)


_R, _E, _C = (REPLAY_NODE_SPEC.defaults(), EVALUATOR_NODE_SPEC.defaults(),
              RECORDER_NODE_SPEC.defaults())


@dataclass(frozen=True)
class ReplayConfig:
    """replay_node settings (defaults and ranges: :data:`REPLAY_NODE_SPEC`).

    :param bag: bag folder to replay.
    :param rate: real-time factor (2.0 = twice as fast as recorded).
    :param loop: start again at the end (stamps keep increasing, see core.replay).
    :param start_offset_s: bag time skipped at the start, s.
    :param publish_clock: publish ``/clock`` with the bag time of the last sample sent.
    :param wait_for_subscribers: start when ``joint_states`` has this many subscriptions.
    :param wait_for_moment_subscribers: the same for ``biomech/joint_moments``.
    :param start_delay_s: wall time between the subscriptions being there and the first
        sample, s.
    :param exit_at_end: exit at the end of the bag once reliable subscribers acknowledged.
    """

    bag: str
    rate: float = _R['rate']
    loop: bool = _R['loop']
    start_offset_s: float = _R['start_offset_s']
    publish_clock: bool = _R['publish_clock']
    wait_for_subscribers: int = _R['wait_for_subscribers']
    wait_for_moment_subscribers: int = _R['wait_for_moment_subscribers']
    start_delay_s: float = _R['start_delay_s']
    exit_at_end: bool = _R['exit_at_end']

    def __post_init__(self) -> None:
        _validate(self, REPLAY_NODE_SPEC)


@dataclass(frozen=True)
class EvaluatorConfig:
    """evaluator_node settings (defaults and ranges: :data:`EVALUATOR_NODE_SPEC`).

    :param out_dir: folder for metrics.json, the tables and figures (created; files replaced).
    :param model_name: model name written into the trial record (decides ``model_role``).
    :param delay_s: torque delay the commands carry, s (the controller's ``output_delay_s``;
        written to the record and sets the expected gap at the start).
    :param bag: optional bag to take subject/condition/mass from ('' = from ``replay/status``).
    :param idle_timeout_s: end of trial after this long without ground truth, s.
    :param drain_s: after the replay finished, end once nothing arrived for this long, s (or at
        once when every sample sent has its command).
    :param figures: also draw the PNG figures (matplotlib, slower).
    :param joint_names: the names the streams use for hip_flexion_l, hip_flexion_r,
        knee_flexion_l, knee_flexion_r (ecn_node's ``joint_names``; default the contract names).
    """

    out_dir: str
    model_name: str = _E['model_name']
    delay_s: float = _E['delay_s']
    bag: str = _E['bag']
    idle_timeout_s: float = _E['idle_timeout_s']
    drain_s: float = _E['drain_s']
    figures: bool = _E['figures']
    joint_names: tuple[str, ...] = _E['joint_names']

    def __post_init__(self) -> None:
        _validate(self, EVALUATOR_NODE_SPEC)


@dataclass(frozen=True)
class RecorderConfig:
    """recorder_node settings (defaults and ranges: :data:`RECORDER_NODE_SPEC`).

    :param out: bag folder to create; must not exist.
    :param topics: topic names to record (relative names resolve in the node's namespace).
    :param discovery_period_s: graph poll period for topics without a subscription yet, s.
    :param queue_depth: subscription queue depth (a full queue drops the oldest).
    :param status_period_s: period of the JSON counts on ``recorder/status``, s (0 = off).
    :param segment_s: the open segment is closed into a complete file this often, s.
    :param merge_on_close: merge the segments into one file on a clean stop.
    """

    out: str
    topics: tuple[str, ...] = _C['topics']
    discovery_period_s: float = _C['discovery_period_s']
    queue_depth: int = _C['queue_depth']
    status_period_s: float = _C['status_period_s']
    segment_s: float = _C['segment_s']
    merge_on_close: bool = _C['merge_on_close']

    def __post_init__(self) -> None:
        _validate(self, RECORDER_NODE_SPEC)
