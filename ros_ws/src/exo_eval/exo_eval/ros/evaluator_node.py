"""evaluator_node: ground truth + torque commands -> the offline path's metrics.json and tables.

Subscribes ``joint_states`` and ``biomech/joint_moments`` (ground truth) and
``exo/torque_command`` as soon as each has a publisher, with a QoS adapted to it (RELIABLE when
the publishers are, else BEST_EFFORT; queues of 10000), feeds them to
:class:`exo_eval.core.alignment.StreamAligner` (join by stamp) and, at the end of the trial,
writes ``metrics.json``, ``table1.md``/``.csv``, ``report.md`` (and figures) into ``out_dir``
through :func:`exo_eval.core.stream_eval.evaluate_streams` -> the same
``evaluate_trial``/``build_metrics_document``/``write_outputs`` as ``exo-eval evaluate``.

Trial metadata (subject, condition, speed, slope, mass) comes from ``bag`` when given, else from
replay_node's ``replay/status``. The trial ends when the replay reports ``finished`` and every
sample it sent arrived with its command (or nothing arrived for ``drain_s``), when no ground
truth arrived for ``idle_timeout_s``, or on SIGINT/SIGTERM; the node writes its outputs and
exits (0 = written, 1 = nothing to evaluate, 2 = bad parameter). A controller that died mid-run
gives NaN commands from then on: the record is written with what arrived and
``incomplete: true``, the reasons under ``inputs.incomplete_reasons``.
"""

from __future__ import annotations

import json
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from exo_controller.core.joint_map import JointMapper
from exo_controller.core.stamps import stamp_to_ns
from exo_controller.ros.node_main import run_node
from exo_controller.ros.parameters import declare_spec
from exo_eval.core.alignment import StreamAligner
from exo_eval.core.bags import JOINT_STATES_TOPIC, MOMENTS_TOPIC, read_trial_metadata
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.report import write_outputs
from exo_eval.core.node_config import EVALUATOR_NODE_SPEC, EvaluatorConfig, ParameterError
from exo_eval.core.stream_eval import evaluate_streams, METADATA_FIELDS
from exo_eval.ros.qos import adapted_qos, STATUS_QOS

COMMAND_TOPIC = 'exo/torque_command'
REPLAY_STATUS_TOPIC = 'replay/status'


class EvaluatorNode(Node):
    """Collect streams, evaluate once at the end. Raises ExoEvalError on bad settings."""

    def __init__(self, **kwargs) -> None:
        super().__init__('evaluator_node', **kwargs)
        self.config = EvaluatorConfig(**declare_spec(self, EVALUATOR_NODE_SPEC, ParameterError))
        self.metadata: dict = {}
        if self.config.bag:
            doc = read_trial_metadata(self.config.bag)
            self.metadata = {k: doc[k] for k in METADATA_FIELDS if k in doc}
        self.aligner = StreamAligner()
        self.mapper = JointMapper(self.config.joint_names)
        self.replay_status: dict = {}
        self.finished = False
        self.exit_code = 0
        self._last_gt: float | None = None
        self._last_message: float | None = None
        self._replay_finished_at: float | None = None
        self._pending = {self.resolve_topic_name(JOINT_STATES_TOPIC): self._on_joint_state,
                         self.resolve_topic_name(MOMENTS_TOPIC): self._on_moment,
                         self.resolve_topic_name(COMMAND_TOPIC): self._on_command}
        self.create_subscription(String, REPLAY_STATUS_TOPIC, self._on_replay_status,
                                 STATUS_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(0.05, self._discover, clock=steady)
        self.create_timer(0.05, self._check_end, clock=steady)
        self._discover()
        self.get_logger().info(f'evaluating into {self.config.out_dir} as model '
                               f"'{self.config.model_name}', delay_s={self.config.delay_s}")

    def _discover(self) -> None:
        # Subscribe when a publisher appears, with its QoS (RELIABLE if it offers it: no
        # transport loss), like the recorder; see exo_eval.ros.qos.adapted_qos.
        for topic in list(self._pending):
            infos = self.get_publishers_info_by_topic(topic)
            if infos:
                qos = adapted_qos([i.qos_profile for i in infos])
                self.create_subscription(JointState, topic, self._pending.pop(topic), qos)
        if not self._pending:
            self._discovery_timer.cancel()

    def _on_joint_state(self, msg: JointState) -> None:
        selected = self.mapper.select_pair(msg.name, msg.position, msg.velocity)
        if selected is not None:
            self.aligner.add_joint_state(stamp_to_ns(msg.header.stamp), *selected)
            self._last_gt = self._last_message = time.monotonic()

    def _on_moment(self, msg: JointState) -> None:
        moment = self.mapper.select(msg.name, msg.effort)
        if moment is not None:
            self.aligner.add_moment(stamp_to_ns(msg.header.stamp), moment)
            self._last_gt = self._last_message = time.monotonic()

    def _on_command(self, msg: JointState) -> None:
        torque = self.mapper.select(msg.name, msg.effort)
        self._last_message = time.monotonic()
        if torque is not None:
            self.aligner.add_command(stamp_to_ns(msg.header.stamp), torque)

    def _on_replay_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
        except json.JSONDecodeError:
            self.get_logger().warning(f'{REPLAY_STATUS_TOPIC}: not JSON, ignored')
            return
        self.replay_status = status
        if not self.config.bag:
            self.metadata = {k: status[k] for k in METADATA_FIELDS if k in status}
        # A 'finished' before any sample is a stale TRANSIENT_LOCAL status of an earlier replay
        # that is still alive: wait for data (or the next replay's 'playing') instead.
        if status.get('state') == 'finished' and self._replay_finished_at is None and \
                self._last_gt is not None:
            self._replay_finished_at = time.monotonic()

    def _check_end(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        if self._replay_finished_at is not None:
            # The status can overtake a backlog still queued in the other subscriptions: done
            # when every sample the replay sent is here with its command, or when nothing
            # arrived for drain_s.
            sent = self.replay_status.get('published')
            all_here = (isinstance(sent, int) and not self.replay_status.get('loop')
                        and self.aligner.n_samples >= sent
                        and self.aligner.pending_commands() == 0)
            quiet_s = now - max(self._replay_finished_at, self._last_message or 0.0)
            if all_here or quiet_s > self.config.drain_s:
                self.finish('replay finished')
        elif self._last_gt is not None and now - self._last_gt > self.config.idle_timeout_s:
            self.finish(f'no ground truth for {self.config.idle_timeout_s:g} s')

    def finish(self, ended_by: str) -> None:
        """Evaluate what arrived and write the outputs (once); sets ``exit_code``."""
        if self.finished:
            return
        self.finished = True
        status = self.replay_status
        expected = (int(status['samples_per_loop'])
                    if 'samples_per_loop' in status and not status.get('loop') else None)
        inputs = {'source': 'ros', 'ended_by': ended_by,
                  'topics': [JOINT_STATES_TOPIC, MOMENTS_TOPIC, COMMAND_TOPIC],
                  'bag': status.get('bag') or self.config.bag or None}
        try:
            result = evaluate_streams(
                self.aligner.aligned(), self.metadata, model_name=self.config.model_name,
                delay_s=self.config.delay_s, expected_samples=expected,
                replay_finished=self._replay_finished_at is not None,
                with_profiles=self.config.figures, inputs=inputs)
            write_outputs(result.document, self.config.out_dir, figures=self.config.figures,
                          profiles=result.profiles)
        except (ExoEvalError, OSError) as exc:
            print(f'evaluator_node: no metrics written ({ended_by}): {exc}', file=sys.stderr,
                  flush=True)
            self.exit_code = 1
            return
        print(f'evaluator_node: {result.summary_line()} -> {self.config.out_dir}/metrics.json '
              f'(ended: {ended_by})', flush=True)


def _finish_at_exit(node: EvaluatorNode, ended_by: str) -> int:
    node.finish(ended_by)
    return node.exit_code


def main(args: list[str] | None = None) -> int:
    """Run evaluator_node until the trial ends or SIGINT/SIGTERM; see module doc for codes."""
    return run_node('evaluator_node', EvaluatorNode, (ExoEvalError,), args,
                    done=lambda node: node.finished, at_exit=_finish_at_exit)


if __name__ == '__main__':
    sys.exit(main())
