"""Run replay_node -> ecn_node -> evaluator_node + recorder_node as ``ros2 run`` processes.

The ROS half of the validation pipeline in one call, used by `make demo` (scripts/demo.py), the
integration test, the replay-rate benchmark (:func:`run_pipeline`) and ``exo-eval ros-replay``
(:func:`launch_replay`), so all of them run exactly the same thing.
"Lost" = samples of the bag that did not reach the evaluator as a ground-truth pair, plus
samples without a matching torque command (counted by the evaluator from stamps), plus sequence
gaps the recorder saw.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from exo_eval.launch import NodeProcess, ros_env, wait_until

TOPICS = ['joint_states', 'biomech/joint_moments', 'exo/torque_command']
#: The nodes' JSON status topics (std_msgs/String), recorded by ``exo-eval ros-replay``.
STATUS_TOPICS = ['replay/status', 'recorder/status']


@dataclass
class PipelineRun:
    """Outcome of :func:`launch_replay` (and :func:`run_pipeline`)."""

    rate: float
    returncodes: dict[str, int | None]
    metrics: dict | None
    recorded_bag: Path | None
    wall_s: float
    logs: dict[str, str] = field(default_factory=dict)
    cpu_s: dict[str, float | None] = field(default_factory=dict)

    @property
    def stream_counts(self) -> dict:
        """The evaluator's alignment counts (empty without metrics)."""
        return (self.metrics or {}).get('inputs', {}).get('stream_counts', {})

    def lost(self, n_samples: int) -> int:
        """Count the samples lost anywhere between replay and evaluator (see module doc)."""
        c = self.stream_counts
        if not c:
            return n_samples
        return (n_samples - c['samples']) + c['missing_commands']


@dataclass(frozen=True)
class ReplayLaunch:
    """What :func:`launch_replay` starts.

    :param bag: trial bag replayed by replay_node.
    :param model: ecn_node's ``model`` (a model folder, or a name under models/).
    :param model_name: the name the evaluator writes into its records.
    :param out_dir: evaluator output folder (metrics.json, table1.md, ...).
    :param logs: folder for one ``<node>.log`` per node (created).
    :param rate: replay real-time factor, > 0.
    :param record: recorder_node's bag folder (must not exist); None: no recorder.
    :param env: environment of the node processes (e.g. :func:`exo_eval.launch.ros_env`).
    :param domain_id: ROS domain of this process's probe node; None: ``ROS_DOMAIN_ID`` of the
        environment, like the nodes.
    :param figures: the evaluator also draws figures.
    :param timeout_s: longest wait for each of replay_node and evaluator_node to exit, s.
    :param ecn_params: extra ecn_node parameters.
    :param record_topics: what the recorder records.
    """

    bag: Path
    model: str
    model_name: str
    out_dir: Path
    logs: Path
    rate: float
    record: Path | None
    env: dict[str, str]
    domain_id: int | None = None
    figures: bool = False
    timeout_s: float = 120.0
    ecn_params: dict = field(default_factory=dict)
    record_topics: tuple[str, ...] = tuple(TOPICS)


def run_pipeline(bag: Path, models: Path, work: Path, *, rate: float, domain_id: int,
                 figures: bool = False, timeout_s: float = 120.0,
                 ecn_params: dict | None = None) -> PipelineRun:
    """:func:`launch_replay` of ``models/ecn_level`` in domain ``domain_id``, all under ``work``.

    Evaluator output in ``work/ros_out``, the recording in ``work/recorded``, logs in ``work``.
    """
    return launch_replay(ReplayLaunch(
        bag=bag, model=str(models / 'ecn_level'), model_name='ecn_level',
        out_dir=work / 'ros_out', logs=work, rate=rate, record=work / 'recorded',
        env=ros_env(domain_id), domain_id=domain_id, figures=figures, timeout_s=timeout_s,
        ecn_params=dict(ecn_params or {})))


def launch_replay(launch: ReplayLaunch,
                  progress: Callable[[str], None] = lambda line: None) -> PipelineRun:
    """Start ecn_node, evaluator_node and recorder_node, then replay_node; wait for the end.

    The replay starts when its topics have all their subscriptions (joint_states: ecn_node,
    evaluator and recorder; biomech/joint_moments: evaluator and recorder). The run ends when
    replay_node and then evaluator_node exited, or as soon as any node exits non-zero; the
    recorder is stopped with SIGINT once its counts stood still for 1 s (its queues drained),
    the others with SIGINT too. Every node still running when this returns or raises (also on
    KeyboardInterrupt) is stopped with SIGINT, SIGKILL after 10 s.

    :param progress: called with one line per step (the CLI prints them).
    :returns: exit codes (None: the node was never started), the evaluator's metrics (None if
        it wrote none), logs and CPU times.
    :raises TimeoutError: a node did not get its subscriptions or did not exit in time.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    launch.logs.mkdir(parents=True, exist_ok=True)
    recording = launch.record is not None
    procs: dict[str, NodeProcess] = {}
    t0 = time.monotonic()
    context = rclpy.Context()
    if launch.domain_id is None:
        rclpy.init(context=context)
    else:
        rclpy.init(context=context, domain_id=launch.domain_id)
    probe = Node('pipeline_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    recorder_status: list[tuple[float, int]] = []

    def on_recorder_status(msg: String) -> None:
        # the status topics go on while the data streams have ended: count the data only
        topics = json.loads(msg.data)['topics']
        recorder_status.append((time.monotonic(), sum(
            counts['received'] for topic, counts in topics.items()
            if topic.lstrip('/') not in STATUS_TOPICS)))
    probe.create_subscription(String, 'recorder/status', on_recorder_status, 10)

    def start(package: str, name: str, params: dict) -> None:
        progress(f'starting {name}')
        procs[name] = NodeProcess(package, name, env=launch.env,
                                  log_path=launch.logs / f'{name}.log', params=params)

    def failed() -> bool:
        return any(p.returncode not in (None, 0) for p in procs.values())

    def wait_graph(topic: str, count: int) -> None:
        wait_until(lambda: probe.count_subscribers(topic) >= count or failed(), 60.0,
                   what=f'{count} subscription(s) on {topic}')

    try:
        start('exo_controller', 'ecn_node', {'model': launch.model, 'trigger': 'message',
                                             **launch.ecn_params})
        start('exo_eval', 'evaluator_node', {'out_dir': str(launch.out_dir),
                                             'model_name': launch.model_name,
                                             'figures': launch.figures})
        if recording:
            start('exo_eval', 'recorder_node', {'out': str(launch.record),
                                                'topics': list(launch.record_topics),
                                                'status_period_s': 0.2})
        # evaluator and recorder subscribe when a publisher appears (QoS adapted to it): the
        # command topic has one once ecn_node is up; the replay waits for the rest itself.
        progress('waiting for discovery')
        wait_graph('/joint_states', 1)
        wait_graph('/exo/torque_command', 2 if recording else 1)
        if not failed():
            start('exo_eval', 'replay_node', {
                'bag': str(launch.bag), 'rate': float(launch.rate),
                'wait_for_subscribers': 3 if recording else 2,
                'wait_for_moment_subscribers': 2 if recording else 1, 'start_delay_s': 0.5})
            progress(f'replaying {launch.bag} at {launch.rate:g}x')
        cpu: dict[str, float | None] = {}
        for name in ('replay_node', 'evaluator_node'):
            def ended(name=name) -> bool:
                for other, proc in procs.items():  # CPU time while still running
                    cpu[other] = proc.cpu_s() or cpu.get(other)
                return failed() or procs[name].returncode is not None
            wait_until(ended, launch.timeout_s, what=f'{name} to exit')

        def recorder_idle() -> bool:  # its queues may still hold a backlog: 1 s unchanged
            if not recording or failed():
                return True
            if not recorder_status or procs['recorder_node'].returncode is not None:
                return procs['recorder_node'].returncode is not None
            t_last, n_last = recorder_status[-1]
            older = [n for t, n in recorder_status if t <= t_last - 1.0]
            return bool(older) and older[-1] == n_last
        wait_until(recorder_idle, 60.0, spin=lambda: executor.spin_once(timeout_sec=0.05),
                   what='the recorder to drain its queues')
        progress('stopping the nodes')
        # the recorder merges its segment files on exit (2.5 s for 30,000 messages on a busy
        # 2-core machine): give it time before SIGKILL (which would still leave a valid bag)
        codes: dict[str, int | None] = {
            name: p.stop(timeout_s=120.0 if name == 'recorder_node' else 10.0)
            for name, p in procs.items()}
        for name in ['ecn_node', 'evaluator_node', 'replay_node'] + (
                ['recorder_node'] if recording else []):
            codes.setdefault(name, None)  # never started (an earlier node failed)
        metrics_file = launch.out_dir / 'metrics.json'
        metrics = json.loads(metrics_file.read_text()) if metrics_file.is_file() else None
        return PipelineRun(launch.rate, codes, metrics, launch.record, time.monotonic() - t0,
                           {name: p.output() for name, p in procs.items()}, cpu)
    finally:
        for p in procs.values():
            if p.returncode is None:
                p.stop()  # SIGINT first: the recorder closes its bag
            p.kill()
        executor.shutdown()
        probe.destroy_node()
        rclpy.shutdown(context=context)


def recorder_counts(bag: Path) -> dict:
    """Return the recorder's counts from the bag's custom_data ({} if the bag is not closed)."""
    import yaml

    from exo_eval.core.recording import CUSTOM_DATA_KEY

    meta = bag / 'metadata.yaml'
    if not meta.is_file():
        return {}
    info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
    return json.loads((info.get('custom_data') or {}).get(CUSTOM_DATA_KEY, '{}'))
