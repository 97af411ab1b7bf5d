"""replay_node: stream a trial bag's ``joint_states`` and ``biomech/joint_moments`` in time.

Thin shell: :func:`exo_eval.core.bags.read_trial` loads and validates the bag,
:class:`exo_eval.core.replay.ReplaySchedule` says what is due; a wall (steady) clock timer
publishes it, so ``rate`` works faster than real time and ``use_sim_time`` never stalls the
replay itself. Messages carry the bag's own stamps (later loop passes continue after the last
stamp). If the process stalls, overdue samples are not sent as one burst (which would overflow
slower subscribers' queues): at most twice the on-schedule count goes out per tick and the
schedule restarts from the next sample, so the replay lags (``lag_s`` in the status) and nothing
is dropped downstream. Progress and the end are published as JSON (std_msgs/String,
TRANSIENT_LOCAL) on ``replay/status``: ``state`` is ``waiting``, ``playing`` or ``finished``,
with the trial's subject, condition, speed, slope, mass and counts. At the end of the bag (no
loop) the node logs a summary, waits until every reliable subscriber acknowledged the last
messages and exits 0 (``exit_at_end``). A missing or bad bag: exit 2 with one line naming the file.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from exo_controller.ros.parameters import declare_spec
from exo_controller.ros.node_main import run_node
from exo_controller.core.features import JOINT_NAMES
from exo_controller.core.stamps import set_stamp_ns
from exo_eval.core.bags import JOINT_STATES_TOPIC, MOMENTS_TOPIC, read_trial, stamps_ns
from exo_eval.core.errors import ExoEvalError, InputFileError
from exo_eval.core.node_config import ParameterError, REPLAY_NODE_SPEC, ReplayConfig
from exo_eval.core.replay import ReplaySchedule, resync_start_ns
from exo_eval.ros.qos import publish_qos, STATUS_QOS

STATUS_TOPIC = 'replay/status'


class ReplayNode(Node):
    """Publish a trial bag on its schedule. Raises ExoEvalError on a bad bag or parameter."""

    def __init__(self, **kwargs) -> None:
        super().__init__('replay_node', **kwargs)
        self.config = ReplayConfig(**declare_spec(self, REPLAY_NODE_SPEC, ParameterError))
        self.wait_for = (self.config.wait_for_subscribers,
                         self.config.wait_for_moment_subscribers)
        self.start_delay_s = self.config.start_delay_s
        self.exit_at_end = self.config.exit_at_end
        self.trial = read_trial(self.config.bag)
        stamps = stamps_ns(self.trial.time_s)
        if len(stamps) < 2:
            # the sample period (and so the timer) comes from the stamps' spacing
            raise InputFileError(self.config.bag, 'too few samples to replay',
                                 column=JOINT_STATES_TOPIC, expected='>= 2 samples',
                                 found=len(stamps))
        self.schedule = ReplaySchedule(stamps, rate=self.config.rate,
                                       start_offset_s=self.config.start_offset_s,
                                       loop=self.config.loop)
        self._js_msgs, self._moment_msgs = self._build_messages()
        # writer history = one pass (capped): reliable subscribers never miss a sample because
        # the replay ran ahead of them
        qos = publish_qos(min(self.schedule.samples_per_loop, 100_000))
        self.js_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, qos)
        self.moment_pub = self.create_publisher(JointState, MOMENTS_TOPIC, qos)
        self.status_pub = self.create_publisher(String, STATUS_TOPIC, STATUS_QOS)
        self.clock_pub = (self.create_publisher(ClockMsg, '/clock', 10)
                          if self.config.publish_clock else None)
        self.published = 0
        self.done = False
        self._start_ns: int | None = None
        self._ready_since: float | None = None
        self._wall_start = 0.0
        self._last_status_s = 0.0
        sample_period_s = float(np.median(np.diff(stamps))) / 1e9
        tick_s = min(0.01, max(0.001, sample_period_s / self.config.rate))
        #: Samples per tick at most: twice the on-schedule count, so a stall becomes lag.
        self.max_burst = max(4, 2 * int(np.ceil(tick_s * self.config.rate / sample_period_s)))
        self.lag_s = 0.0
        self._timer = self.create_timer(tick_s, self._on_tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_status('waiting')
        self.get_logger().info(
            f'{self.config.bag}: {self.trial.subject} {self.trial.condition}, '
            f'{self.schedule.samples_per_loop} samples, {self.schedule.duration_wall_s:.2f} s '
            f'at rate {self.config.rate:g}' + (' (loop)' if self.config.loop else ''))

    def _build_messages(self) -> tuple[list[JointState], list[JointState]]:
        names = list(JOINT_NAMES)
        js, moments = [], []
        for i in range(len(self.trial.time_s)):
            js.append(JointState(name=names, position=self.trial.angle_rad[i].tolist(),
                                 velocity=self.trial.velocity_rad_s[i].tolist()))
            moments.append(JointState(name=names, effort=self.trial.moment_nm_kg[i].tolist()))
        return js, moments

    def _subscribers_ready(self) -> bool:
        return (self.js_pub.get_subscription_count() >= self.wait_for[0]
                and self.moment_pub.get_subscription_count() >= self.wait_for[1])

    def _on_tick(self) -> None:
        now = time.monotonic()
        if self._start_ns is None:
            if not self._subscribers_ready():
                self._ready_since = None
                return
            if self._ready_since is None:
                self._ready_since = now
            if now - self._ready_since < self.start_delay_s:
                return
            self._start_ns = time.monotonic_ns()
            self._wall_start = now
            self._publish_status('playing')
        now_ns = time.monotonic_ns()
        batch = self.schedule.due(now_ns - self._start_ns, self.max_burst)
        if len(batch) == self.max_burst:
            start_ns = resync_start_ns(self.schedule, self._start_ns, now_ns)
            self.lag_s += (start_ns - self._start_ns) / 1e9
            self._start_ns = start_ns
        for sample in batch:
            js, moment = self._js_msgs[sample.index], self._moment_msgs[sample.index]
            set_stamp_ns(js.header.stamp, sample.stamp_ns)
            set_stamp_ns(moment.header.stamp, sample.stamp_ns)
            self.js_pub.publish(js)
            self.moment_pub.publish(moment)
        self.published += len(batch)
        if batch and self.clock_pub is not None:
            clock = ClockMsg()
            set_stamp_ns(clock.clock, batch[-1].stamp_ns)
            self.clock_pub.publish(clock)
        if self.schedule.finished:
            self._finish()
        elif now - self._last_status_s >= 1.0:
            self._publish_status('playing')

    def _finish(self) -> None:
        self._timer.cancel()
        wall_s = time.monotonic() - self._wall_start
        self._publish_status('finished')
        bag_s = self.schedule.duration_wall_s * self.config.rate
        self.get_logger().info(
            f'finished: {self.published} samples x 2 topics of {self.config.bag} in '
            f'{wall_s:.2f} s wall ({bag_s / max(wall_s, 1e-9):.1f}x real time, '
            f'{self.lag_s:.3f} s behind schedule from stalls)')
        self.done = True

    def _publish_status(self, state: str) -> None:
        self._last_status_s = time.monotonic()
        t = self.trial
        doc = {'state': state, 'bag': self.config.bag, 'subject': t.subject,
               'condition': t.condition, 'speed_mps': t.speed_mps, 'slope_deg': t.slope_deg,
               'mass_kg': t.mass_kg, 'samples_per_loop': self.schedule.samples_per_loop,
               'published': self.published, 'loops_completed': self.schedule.loops_completed,
               'rate': self.config.rate, 'loop': self.config.loop,
               'start_offset_s': self.config.start_offset_s, 'lag_s': round(self.lag_s, 6)}
        self.status_pub.publish(String(data=json.dumps(doc)))

    def wait_for_acks(self, timeout_s: float = 5.0) -> bool:
        """Block until reliable subscribers acknowledged everything published (or timeout)."""
        timeout = Duration(nanoseconds=int(timeout_s * 1e9))
        return all(pub.wait_for_all_acked(timeout)
                   for pub in (self.js_pub, self.moment_pub, self.status_pub))


def _wait_for_acks_at_exit(node: ReplayNode, ended_by: str) -> int:
    if ended_by == 'done':
        node.wait_for_acks()
    return 0


def main(args: list[str] | None = None) -> int:
    """Run replay_node; exit 0 at the end of the bag, 2 on a bad bag or parameter."""
    return run_node('replay_node', ReplayNode, (ExoEvalError,), args,
                    done=lambda node: node.done and node.exit_at_end,
                    at_exit=_wait_for_acks_at_exit)


if __name__ == '__main__':
    sys.exit(main())
