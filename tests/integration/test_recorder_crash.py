"""recorder_node as a process: killed with SIGKILL it loses at most the last second; bad settings.

The crash test publishes stamped JointStates at 100 Hz (stamp = publisher wall time), kills the
recorder's process group with SIGKILL, and reads the bag with rosbags and with the mcap reader.
Loss = kill time - stamp of the newest recorded message.
"""

from __future__ import annotations

import subprocess
import time

from exo_controller.core.stamps import set_stamp_ns, stamp_to_ns
from helpers.ros_env import NodeProcess, ros_env, wait_for_subscribers, wait_until
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
import yaml

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
RATE_HZ = 100.0
PUBLISH_S = 4.0
MAX_LOSS_S = 1.0


def stamp_ns(msg) -> int:
    return stamp_to_ns(msg.header.stamp)


def rosbags_stamps(bag) -> list[int]:
    with Reader(bag) as reader:
        return [stamp_ns(TYPESTORE.deserialize_cdr(raw, c.msgtype))
                for c, _, raw in reader.messages()]


def mcap_stamps(bag) -> list[int]:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    stamps = []
    for name in info['relative_file_paths']:
        with open(bag / name, 'rb') as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            stamps += [stamp_ns(m) for _, _, _, m in reader.iter_decoded_messages()]
    return stamps


def publish_then_kill(domain_id: int, tmp_path, params: dict) -> tuple[list[int], int, str]:
    """Publish PUBLISH_S of 100 Hz JointStates to a recorder, SIGKILL it; (stamps, t_kill, log)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    recorder = NodeProcess('exo_eval', 'recorder_node', env=ros_env(domain_id),
                           log_path=tmp_path / 'recorder.log',
                           params={'out': str(tmp_path / 'rec'), 'topics': ['joint_states'],
                                   **params})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node('publisher', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    published: list[int] = []
    try:
        pub = node.create_publisher(JointState, 'joint_states', 100)
        wait_for_subscribers(node, '/joint_states', 1, timeout_s=60.0)
        wait_until(lambda: pub.get_subscription_count() >= 1, 20.0, what='matched')
        t_next = time.monotonic()
        for _ in range(int(PUBLISH_S * RATE_HZ)):
            msg = JointState(name=['hip_flexion_l'], position=[0.0])
            now_ns = time.time_ns()
            set_stamp_ns(msg.header.stamp, now_ns)
            pub.publish(msg)
            published.append(now_ns)
            t_next += 1.0 / RATE_HZ
            time.sleep(max(0.0, t_next - time.monotonic()))  # pacing, not waiting on a state
        assert recorder.returncode is None, recorder.output()
        t_kill_ns = time.time_ns()
        recorder.kill()
        recorder.wait(10.0)
    finally:
        recorder.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return published, t_kill_ns, recorder.output()


@pytest.mark.slow
def test_sigkill_loses_at_most_the_last_second(ros_domain, tmp_path):
    """Both readers open the killed recorder's bag; the newest message is < 1 s before the kill."""
    published, t_kill_ns, log = publish_then_kill(ros_domain, tmp_path, {})
    bag = tmp_path / 'rec'
    assert (bag / 'metadata.yaml').is_file(), log
    by_rosbags = rosbags_stamps(bag)
    assert mcap_stamps(bag) == by_rosbags
    # what is there is what was published, in order, with no gap: a prefix after the first
    first = published.index(by_rosbags[0])
    assert by_rosbags == published[first:first + len(by_rosbags)]
    loss_s = (t_kill_ns - by_rosbags[-1]) / 1e9
    lost = len(published) - first - len(by_rosbags)
    print(f'SIGKILL after {PUBLISH_S} s at {RATE_HZ:g} Hz: {len(by_rosbags)} messages kept, '
          f'{lost} lost, newest kept {loss_s:.3f} s before the kill')
    assert loss_s <= MAX_LOSS_S


@pytest.mark.parametrize('topics', ['[]', '[bad topic!]', "['a//b']"])
def test_bad_topics_exit_2_and_leave_no_bag(ros_domain, tmp_path, topics):
    """One line naming 'topics', no traceback, no folder: the same command then runs."""
    out = tmp_path / 'rec'
    argv = ['ros2', 'run', 'exo_eval', 'recorder_node', '--ros-args', '-p', f'out:={out}',
            '-p', f'topics:={topics}']
    proc = subprocess.run(argv, env=ros_env(ros_domain), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "recorder_node: cannot start: parameter 'topics'" in proc.stderr
    assert 'Traceback' not in proc.stderr + proc.stdout
    assert not out.exists()


def test_integer_for_a_double_is_accepted_and_a_string_is_refused(ros_domain, tmp_path):
    """`segment_s:=1` starts (stopped by SIGINT: exit 0, bag closed) and a misspelt parameter is
    named; `segment_s:=abc` exits 2."""
    bad = subprocess.run(['ros2', 'run', 'exo_eval', 'recorder_node', '--ros-args', '-p',
                          f'out:={tmp_path / "bad"}', '-p', 'segment_s:=abc'],
                         env=ros_env(ros_domain), capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "parameter 'segment_s': expected a number" in bad.stderr
    assert not (tmp_path / 'bad').exists()
    import rclpy
    from rclpy.node import Node
    rec = NodeProcess('exo_eval', 'recorder_node', env=ros_env(ros_domain),
                      log_path=tmp_path / 'rec.log',
                      params={'out': str(tmp_path / 'ok'), 'segment_s': 1,
                              'discovery_period_s': 1, 'segmnt_s': 2.0})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node('probe', context=context)
    try:
        wait_until(lambda: node.count_publishers('/recorder/status') >= 1, 60.0,
                   what='recorder/status publisher')
        assert rec.stop() == 0, rec.output()
    finally:
        rec.kill()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert (tmp_path / 'ok' / 'metadata.yaml').is_file(), rec.output()
    assert "'segmnt_s' is not a parameter of recorder_node" in rec.output()
    assert "did you mean 'segment_s'?" in rec.output()
