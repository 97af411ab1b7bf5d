"""The ROS validation pipeline as processes (``ros2 run``): replay -> ecn_node -> evaluator.

Checks that the ROS path gives the offline numbers (``exo-eval evaluate`` on the same bag,
zero-lag xcorr within 0.02), that recorder_node's bag reads back with rosbags and with the mcap
reader with the published message counts, that the recorder closes a complete bag on SIGINT and
SIGTERM, and that replay_node refuses a bad bag with a message naming it.
"""

from __future__ import annotations

import json
import signal
import subprocess

from helpers.pipeline import make_inputs, recorder_counts, run_pipeline
from helpers.ros_env import NodeProcess, ros_env, wait_for_subscribers, wait_until
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from exo_controller.core.stamps import stamp_to_ns
from exo_eval.core.bags import read_trial, stamps_ns

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def stamp_of(msg) -> int:
    return stamp_to_ns(msg.header.stamp)


def read_rosbags(path) -> dict[str, list]:
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(TYPESTORE.deserialize_cdr(raw, conn.msgtype))
    return out


def read_mcap(path) -> dict[str, list]:
    out: dict[str, list] = {}
    files = sorted(path.glob('*.mcap'))
    assert len(files) == 1
    with open(files[0], 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(msg)
    return out


@pytest.mark.slow
def test_ros_pipeline_matches_offline_and_records_everything(ros_domain, tmp_path):
    """Metrics equal the offline CLI's; the recorded bag holds every published message."""
    bag, models = make_inputs(tmp_path, duration_s=6.0)
    trial = read_trial(bag)
    n = len(trial.time_s)
    # Real time: on the shared 2-core dev machine ecn_node drops inputs from about 5x up (see
    # the replay-rate measurement in tests/helpers/pipeline.py); this test checks equality.
    run = run_pipeline(bag, models, tmp_path / 'run', rate=1.0, domain_id=ros_domain,
                       ecn_params={'sensor_qos': 'reliable'})
    assert run.returncodes == {'ecn_node': 0, 'evaluator_node': 0, 'recorder_node': 0,
                               'replay_node': 0}, run.logs
    assert run.metrics is not None, run.logs['evaluator_node']
    assert run.lost(n) == 0, run.stream_counts
    ros_rec = run.metrics['trials'][0]
    assert ros_rec['incomplete'] is False, run.metrics['inputs']

    offline_out = tmp_path / 'offline'
    subprocess.run(['exo-eval', 'evaluate', '--bags', str(bag), '--models', str(models),
                    '--delays', '0', '--no-figures', '--quiet', '--out', str(offline_out)],
                   check=True, env=ros_env(ros_domain), timeout=300)
    offline = json.loads((offline_out / 'metrics.json').read_text())['trials']
    assert len(offline) == 1
    for key, value in offline[0]['xcorr'].items():
        assert ros_rec['xcorr'][key] == pytest.approx(value, abs=0.02), key
    assert ros_rec['n_samples'] == offline[0]['n_samples'] == n
    assert (tmp_path / 'run' / 'ros_out' / 'table1.md').is_file()

    # recorded bag: rosbags and mcap agree, counts equal what was published
    counts = recorder_counts(run.recorded_bag)
    assert counts['lost'] == 0
    by_rosbags = read_rosbags(run.recorded_bag)
    by_mcap = read_mcap(run.recorded_bag)
    for topic in ('/joint_states', '/biomech/joint_moments'):
        assert len(by_rosbags[topic]) == len(by_mcap[topic]) == n, topic
        assert [stamp_of(m) for m in by_mcap[topic]] == stamps_ns(trial.time_s).tolist()
    np.testing.assert_array_equal([m.position for m in by_rosbags['/joint_states']],
                                  trial.angle_rad)
    commands = by_rosbags['/exo/torque_command']
    cmd_stats = counts['topics']['/exo/torque_command']
    assert len(commands) == len(by_mcap['/exo/torque_command']) == cmd_stats['received']
    assert cmd_stats['lost'] == 0
    # message mode: one command per input sample (+ the watchdog's zero commands)
    assert set(stamps_ns(trial.time_s).tolist()) <= {stamp_of(m) for m in commands}


@pytest.mark.slow
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_stopped_mid_run_leaves_a_complete_bag(ros_domain, tmp_path, signum):
    """Signal while the publisher is live: exit 0, readable bag, count equal to published."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from std_msgs.msg import String

    out = tmp_path / 'rec'
    recorder = NodeProcess('exo_eval', 'recorder_node', env=ros_env(ros_domain),
                           log_path=tmp_path / 'recorder.log',
                           params={'out': str(out), 'topics': ['joint_states'],
                                   'status_period_s': 0.1})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node('publisher', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    status: list[dict] = []
    try:
        node.create_subscription(String, 'recorder/status',
                                 lambda m: status.append(json.loads(m.data)), 10)
        pub = node.create_publisher(JointState, 'joint_states', 100)
        wait_for_subscribers(node, '/joint_states', 1, timeout_s=60.0)
        wait_until(lambda: pub.get_subscription_count() >= 1, 20.0, what='matched')
        published = 0
        for i in range(300):
            msg = JointState(name=['a'], position=[float(i)])
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1, i * 1_000_000
            pub.publish(msg)
            published += 1
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
        # mid-run: the recorder reports it holds every message; the publisher stays live
        wait_until(lambda: bool(status) and status[-1]['received'] == published, 30.0,
                   spin=lambda: executor.spin_once(timeout_sec=0.05),
                   what='recorder/status to count every message')
        code = recorder.stop(signum, timeout_s=20.0)
    finally:
        recorder.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    log = recorder.output()
    assert code == 0, log
    assert 'Traceback' not in log
    assert f'{published} messages, 0 lost' in log
    assert len(read_rosbags(out)['/joint_states']) == published
    msgs = read_mcap(out)['/joint_states']
    assert [m.position[0] for m in msgs] == [float(i) for i in range(published)]


def test_replay_refuses_a_bad_bag(ros_domain, tmp_path):
    """Exit code 2 and one message naming the file, no traceback."""
    bad = tmp_path / 'truncated_bag'
    bad.mkdir()
    (bad / 'metadata.yaml').write_text('not: [a, bag')
    proc = subprocess.run(['ros2', 'run', 'exo_eval', 'replay_node', '--ros-args', '-p',
                           f'bag:={bad}'], env=ros_env(ros_domain), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and 'Traceback' not in proc.stderr + proc.stdout


def test_replay_refuses_a_truncated_bag(ros_domain, tmp_path):
    """A bag whose MCAP file was cut short: exit 2 naming the bag."""
    from exo_eval.core.bags import write_trial
    from exo_eval.core.synthetic import synthetic_trial

    bag = write_trial(synthetic_trial(duration_s=2.0), tmp_path / 'cut')
    mcap_file = next(bag.glob('*.mcap'))
    mcap_file.write_bytes(mcap_file.read_bytes()[: mcap_file.stat().st_size // 2])
    proc = subprocess.run(['ros2', 'run', 'exo_eval', 'replay_node', '--ros-args', '-p',
                           f'bag:={bag}'], env=ros_env(ros_domain), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert str(bag) in proc.stderr and 'Traceback' not in proc.stderr + proc.stdout


@pytest.mark.slow
def test_evaluator_stopped_mid_run_writes_an_incomplete_trial(ros_domain, tmp_path):
    """SIGTERM to the evaluator while the replay runs (no controller): metrics of what arrived."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from exo_eval.ros.qos import STATUS_QOS

    bag, _ = make_inputs(tmp_path, duration_s=20.0)
    env = ros_env(ros_domain)
    out_dir = tmp_path / 'out'
    evaluator = NodeProcess('exo_eval', 'evaluator_node', env=env,
                            log_path=tmp_path / 'evaluator.log',
                            params={'out_dir': str(out_dir), 'figures': False})
    replay = NodeProcess('exo_eval', 'replay_node', env=env, log_path=tmp_path / 'replay.log',
                         params={'bag': str(bag), 'rate': 2.0, 'wait_for_subscribers': 1,
                                 'wait_for_moment_subscribers': 1})
    try:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=ros_domain)
        node = Node('probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        status: list[dict] = []
        node.create_subscription(String, 'replay/status',
                                 lambda m: status.append(json.loads(m.data)), STATUS_QOS)
        wait_until(lambda: bool(status) and status[-1]['published'] >= 300, 90.0,
                   spin=lambda: executor.spin_once(timeout_sec=0.05), what='300 samples sent')
        code = evaluator.stop(signal.SIGTERM, timeout_s=60.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    finally:
        evaluator.kill()
        replay.kill()
    assert code == 0, evaluator.output()
    doc = json.loads((out_dir / 'metrics.json').read_text())
    rec = doc['trials'][0]
    reasons = doc['inputs']['incomplete_reasons']
    assert rec['incomplete'] is True
    assert any('before the replay reported its end' in r for r in reasons)
    assert any('no torque command' in r for r in reasons)
    assert 300 <= doc['inputs']['stream_counts']['samples'] < 2000
