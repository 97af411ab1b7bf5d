"""replay_node in-process: timing by rate, the bag's own stamps, loop, /clock, status, bad bags."""

from __future__ import annotations

import json
import time

from helpers.ros_env import wait_until
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from exo_controller.core.stamps import stamp_to_ns
from exo_eval.core.bags import stamps_ns, write_trial
from exo_eval.core.errors import InputFileError
from exo_eval.core.synthetic import synthetic_trial
from exo_eval.ros.qos import sensor_subscription_qos, STATUS_QOS
from exo_eval.ros.replay_node import ReplayNode


def stamp_of(msg) -> int:
    return stamp_to_ns(msg.header.stamp)


class Listener(Node):
    """Collects everything the replay publishes."""

    def __init__(self) -> None:
        super().__init__('listener')
        self.js: list[JointState] = []
        self.moments: list[JointState] = []
        self.clock: list[int] = []
        self.status: list[dict] = []
        self.create_subscription(JointState, 'joint_states', self.js.append,
                                 sensor_subscription_qos())
        self.create_subscription(JointState, 'biomech/joint_moments', self.moments.append,
                                 sensor_subscription_qos())
        self.create_subscription(Clock, '/clock', lambda m: self.clock.append(
            stamp_to_ns(m.clock)), 10)
        self.create_subscription(String, 'replay/status',
                                 lambda m: self.status.append(json.loads(m.data)), STATUS_QOS)


@pytest.fixture
def trial_bag(tmp_path):
    trial = synthetic_trial(duration_s=1.0, seed=3, nan_run=(20, 30))
    return trial, write_trial(trial, tmp_path / 'trial')


def run_replay(bag, timeout_s=20.0, until=None, **params):
    overrides = [Parameter('bag', value=str(bag)), Parameter('wait_for_subscribers', value=1),
                 Parameter('wait_for_moment_subscribers', value=1),
                 Parameter('start_delay_s', value=0.2)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    listener = Listener()
    replay = ReplayNode(parameter_overrides=overrides)
    executor = SingleThreadedExecutor()
    executor.add_node(listener)
    executor.add_node(replay)
    t0 = time.monotonic()
    done = until or (lambda: replay.done)
    wait_until(done, timeout_s, spin=lambda: executor.spin_once(timeout_sec=0.01),
               what='replay')
    playing = [s for s in listener.status if s['state'] == 'playing']
    # drain what is still in flight
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    executor.shutdown()
    replay.destroy_node()
    listener.destroy_node()
    return listener, time.monotonic() - t0, playing


def test_replays_every_sample_with_bag_stamps_and_values(rclpy_init, trial_bag):
    """rate 5: all samples, bag stamps, identical values (NaN kept), /clock and status."""
    trial, bag = trial_bag
    listener, _, _ = run_replay(bag, rate=5.0, publish_clock=True)
    n = len(trial.time_s)
    assert len(listener.js) == n and len(listener.moments) == n
    assert [stamp_of(m) for m in listener.js] == stamps_ns(trial.time_s).tolist()
    assert [stamp_of(m) for m in listener.moments] == stamps_ns(trial.time_s).tolist()
    np.testing.assert_array_equal(np.array([m.position for m in listener.js]), trial.angle_rad)
    np.testing.assert_array_equal(np.array([m.velocity for m in listener.js]),
                                  trial.velocity_rad_s)
    np.testing.assert_array_equal(np.array([m.effort for m in listener.moments]),
                                  trial.moment_nm_kg)  # equal_nan by default
    assert np.isnan(listener.moments[25].effort[1])
    assert listener.clock and listener.clock[-1] == stamps_ns(trial.time_s)[-1]
    assert np.all(np.diff(listener.clock) > 0)
    final = listener.status[-1]
    assert final['state'] == 'finished' and final['published'] == n
    assert final['subject'] == trial.subject and final['mass_kg'] == trial.mass_kg


def spin_replay(bag, listener, until, timeout_s=20.0, **params):
    """Run a ReplayNode with ``params`` next to ``listener`` until ``until()``."""
    overrides = [Parameter('bag', value=str(bag)), Parameter('wait_for_subscribers', value=1),
                 Parameter('start_delay_s', value=0.2)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    replay = ReplayNode(parameter_overrides=overrides)
    executor = SingleThreadedExecutor()
    executor.add_node(listener)
    executor.add_node(replay)
    try:
        wait_until(until, timeout_s, spin=lambda: executor.spin_once(timeout_sec=0.002),
                   what='replay')
    finally:
        executor.shutdown()
        replay.destroy_node()
        listener.destroy_node()
    return replay


def test_rate_sets_wall_duration(tmp_path, rclpy_init):
    """At 4x the arrivals span the bag duration / 4 (statistically: whole and inner spans)."""
    trial = synthetic_trial(duration_s=3.0, seed=3)
    bag = write_trial(trial, tmp_path / 'trial_3s')
    n = len(trial.time_s)
    listener = Node('timing')
    arrivals: list[float] = []
    listener.create_subscription(JointState, 'joint_states',
                                 lambda m: arrivals.append(time.monotonic()),
                                 sensor_subscription_qos())
    spin_replay(bag, listener, lambda: len(arrivals) == n, rate=4.0)
    t = np.array(arrivals)
    schedule_s = (n - 1) / 100.0 / 4.0
    # never faster than the schedule; slower only by scheduling stalls (which become lag)
    assert 0.9 * schedule_s < t[-1] - t[0] < 2.0 * schedule_s
    # paced, not bunched: each quarter of the samples arrives over about a quarter of the
    # schedule. Spans of many samples, not the median period: on a loaded machine the test
    # process takes messages in bursts (median period 0.36 ms measured under 4 busy loops)
    quarters = np.diff(t[np.linspace(0, n - 1, 5).astype(int)])
    assert np.all(quarters > 0.5 * schedule_s / 4) and np.all(quarters < 2.0 * schedule_s / 4), (
        quarters, schedule_s)


def test_start_offset_and_loop(rclpy_init, trial_bag):
    """Offset skips the start; a loop continues stamps monotonically with the sample period."""
    trial, bag = trial_bag
    n = len(trial.time_s)
    listener = Listener()
    target = 2 * (n - 50) + 5
    replay = spin_replay(bag, listener, lambda: len(listener.js) >= target, rate=10.0,
                         start_offset_s=0.5, loop=True)
    received = [stamp_of(m) for m in listener.js]
    assert received[0] == stamps_ns(trial.time_s)[50]
    assert np.all(np.diff(received) == 10_000_000)
    assert listener.js[n - 50].position == listener.js[0].position
    assert not replay.done


def test_bad_bag_names_the_file(rclpy_init, tmp_path):
    """A missing or foreign bag raises InputFileError naming it (main prints it, exit 2)."""
    with pytest.raises(InputFileError, match='no_such_bag'):
        ReplayNode(parameter_overrides=[Parameter('bag', value=str(tmp_path / 'no_such_bag'))])
    foreign = tmp_path / 'foreign'
    foreign.mkdir()
    (foreign / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    with pytest.raises(InputFileError, match='foreign'):
        ReplayNode(parameter_overrides=[Parameter('bag', value=str(foreign))])


def test_use_sim_time_node_follows_the_bag_clock(rclpy_init, trial_bag):
    """publish_clock: a use_sim_time node's clock runs on bag time while the replay plays."""
    trial, bag = trial_bag
    bag_stamps = stamps_ns(trial.time_s)
    follower = Node('follower', parameter_overrides=[Parameter('use_sim_time', value=True)])
    follower.create_subscription(JointState, 'joint_states', lambda m: None,
                                 sensor_subscription_qos())  # lets the replay start
    seen: list[int] = []

    def advanced() -> bool:
        seen.append(follower.get_clock().now().nanoseconds)
        return seen[-1] >= bag_stamps[len(bag_stamps) // 2]

    spin_replay(bag, follower, advanced, rate=5.0, publish_clock=True)
    assert bag_stamps[len(bag_stamps) // 2] <= seen[-1] <= bag_stamps[-1]  # bag time, not wall
    assert np.all(np.diff(seen) >= 0)


def test_integer_rate_is_accepted(rclpy_init, trial_bag):
    """rate:=5 arrives as an integer parameter: it is a real-time factor like 5.0."""
    trial, bag = trial_bag
    listener, _, _ = run_replay(bag, rate=5, start_delay_s=0)
    assert len(listener.js) == len(trial.time_s)


@pytest.mark.parametrize('name, value, words', [
    ('rate', 1e-9, '0.01 <= rate <= 1000'), ('rate', float('nan'), '0.01 <= rate'),
    ('rate', 'fast', 'a number, not str'), ('start_delay_s', -1.0, '0 <= start_delay_s'),
    ('wait_for_subscribers', -2, '0 <= wait_for_subscribers <= 1000'),
    ('loop', 1, 'true or false'),
])
def test_bad_parameters_are_refused_naming_them(rclpy_init, trial_bag, name, value, words):
    from exo_eval.core.node_config import ParameterError
    _, bag = trial_bag
    with pytest.raises(ParameterError, match=f"'{name}'.*{words}"):
        ReplayNode(parameter_overrides=[Parameter('bag', value=str(bag)),
                                        Parameter(name, value=value)])


def test_one_sample_bag_is_refused_naming_it(rclpy_init, tmp_path, monkeypatch):
    import exo_eval.core.bags as bags
    # the project's writer refuses such a bag; another writer (or a hand edit) may not
    monkeypatch.setattr(bags, '_validate_for_writing', lambda trial: None)
    bag = write_trial(synthetic_trial(duration_s=0.01, seed=1), tmp_path / 'one_sample')
    with pytest.raises(InputFileError, match='one_sample.*too few samples.*>= 2 samples.*1'):
        ReplayNode(parameter_overrides=[Parameter('bag', value=str(bag))])
