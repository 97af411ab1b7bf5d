"""ecn_node under bad input, started with `ros2 run`: each test asserts the behaviour.

Two node processes serve every input case (one per trigger mode, namespaces ``/msg`` and
``/timer`` in one ROS domain); each case starts its stamps far after the previous case's, so the
node's history restarts (a gap longer than ``max_gap_s``) and the case begins from a fresh
controller, like the offline :class:`EcnController` it is compared with. The bad-model cases
each start a process that must refuse to start; they are launched first, all at once, and
checked at the end.

Timing assertions are statistical (mean rate) or bounded with slack for a loaded 2-core
machine; see DESIGN.md section 4.
"""

from __future__ import annotations

import json
import os
import signal
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from safetensors.torch import load_file, save_file
from sensor_msgs.msg import JointState

from exo_controller.core.controller import ControllerConfig, EcnController, JointSample
from exo_controller.core.ecn_torch import make_network
from exo_controller.core.features import JOINT_NAMES
from exo_controller.core.model_io import load_model, save_model
from helpers.kinematics import schwartz_kinematics
from helpers.messages import joint_state, stamp_ns_of
from helpers.ros_env import DomainLease, NodeProcess, ros_env, wait_until

PERIOD_NS = 10_000_000
WATCHDOG_S = 0.1
MAX_TORQUE_NM = 50.0
#: Stamps above this are the node's own clock (watchdog zeros), not an input stamp.
WALL_STAMP_NS = 10 ** 15


@dataclass
class Reply:
    received_s: float
    stamp_ns: int
    effort: np.ndarray


@dataclass
class Probe:
    """Publishes joint_states to ``/<ns>`` nodes and records their torque commands."""

    namespaces: tuple[str, ...]
    replies: dict[str, list[Reply]] = field(default_factory=dict)

    def __post_init__(self):
        self.node = rclpy.create_node('fault_probe')
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {}
        for ns in self.namespaces:
            self.replies[ns] = []
            self.pubs[ns] = self.node.create_publisher(JointState, f'/{ns}/joint_states', qos)
            self.node.create_subscription(JointState, f'/{ns}/exo/torque_command',
                                          self._recorder(self.replies[ns]), qos)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    @staticmethod
    def _recorder(store):
        def on_command(msg):
            store.append(Reply(time.monotonic(), stamp_ns_of(msg), np.array(msg.effort)))
        return on_command

    def spin_until(self, deadline_s: float) -> None:
        while True:
            left = deadline_s - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.01))

    def spin(self, duration_s: float) -> None:
        self.spin_until(time.monotonic() + duration_s)

    def send(self, ns, stamps, names, position, velocity, period_s=0.01) -> float:
        """Publish one message per row, ``period_s`` apart, draining replies; last send time."""
        next_s = time.monotonic()
        for k, stamp in enumerate(stamps):
            self.spin_until(next_s)
            self.pubs[ns].publish(joint_state(stamp, names, position[k], velocity[k]))
            next_s += period_s
        return time.monotonic()

    def input_replies(self, ns, mark, count, timeout_s=20.0) -> list[Reply]:
        """Wait for ``count`` replies stamped with input stamps after index ``mark``."""
        def got():
            return [r for r in self.replies[ns][mark:] if r.stamp_ns < WALL_STAMP_NS]
        wait_until(lambda: len(got()) >= count, timeout_s, spin=lambda: self.spin(0.01),
                   what=f'{count} commands on /{ns}')
        return got()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


class Stamps:
    """Hands out case start stamps 1000 s apart, so each case restarts the node's history."""

    def __init__(self):
        self._next = 100 * 1_000_000_000

    def base(self) -> int:
        self._next += 1000 * 1_000_000_000
        return self._next


def save_test_model(folder):
    return save_model(folder, make_network(11), name='ecn_test', terrain='level',
                      training={'note': 'test network, untrained'})


# --- bad model files ---------------------------------------------------------------------


def _edit_card(folder, **changes):
    path = folder / 'model_card.json'
    card = json.loads(path.read_text())
    card.update(changes)
    path.write_text(json.dumps(card))
    return path


def _make_bad_model(folder, case):
    """Create the broken model of ``case``; returns (file named in the error, words expected)."""
    save_test_model(folder)
    card = json.loads((folder / 'model_card.json').read_text())
    weights = folder / 'weights.safetensors'
    if case == 'card_sample_rate':
        return _edit_card(folder, sample_rate_hz=200.0), ["'sample_rate_hz'", '100.0', '200.0']
    if case == 'card_feature_layout':
        layout = list(reversed(card['feature_layout']))
        return _edit_card(folder, feature_layout=layout), ["'feature_layout'"]
    if case == 'card_architecture':
        arch = dict(card['architecture'], hidden_sizes=[32, 32, 32])
        return _edit_card(folder, architecture=arch), ["'architecture'", '[32, 32, 32]']
    if case == 'card_not_json':
        path = folder / 'model_card.json'
        path.write_text(path.read_text()[:40])
        return path, ['not valid JSON']
    if case == 'weights_truncated':
        data = weights.read_bytes()
        weights.write_bytes(data[:len(data) // 2])
        return weights, ['not valid safetensors']
    if case == 'weights_wrong_shape':
        tensors = load_file(str(weights))
        tensors['net.0.weight'] = tensors['net.0.weight'][:, :30].contiguous()
        save_file(tensors, str(weights))
        return weights, ["'net.0.weight'", '(64, 33)', '(64, 30)']
    raise ValueError(case)


BAD_MODEL_CASES = ('card_sample_rate', 'card_feature_layout', 'card_architecture',
                   'card_not_json', 'weights_truncated', 'weights_wrong_shape')


@pytest.fixture(scope='module')
def lease():
    held = DomainLease()
    yield held
    held.release()


@pytest.fixture(scope='module')
def bad_model_runs(tmp_path_factory, lease):
    """Start ecn_node on every broken model at once; case -> (process, file, expected words)."""
    tmp = tmp_path_factory.mktemp('bad_models')
    runs = {}
    for case in BAD_MODEL_CASES:
        folder = tmp / case
        path, words = _make_bad_model(folder, case)
        proc = NodeProcess('exo_controller', 'ecn_node', env=ros_env(lease.domain_id),
                           log_path=tmp / f'{case}.log', params={'model': str(folder)},
                           extra_args=['-r', f'__ns:=/bad_{case}'])
        runs[case] = (proc, path, words)
    yield runs
    for proc, _, _ in runs.values():
        proc.stop(signal.SIGKILL, timeout_s=5.0)


@dataclass
class Nodes:
    probe: Probe
    msg: NodeProcess
    timer: NodeProcess
    model_dir: object
    stamps: Stamps

    def offline(self) -> EcnController:
        return EcnController(load_model(self.model_dir).numpy_net, ControllerConfig())


def _start_node(tmp, env, ns, model_dir, attempt=0):
    """Start the ``/<ns>`` ecn_node of the fault cases (``attempt`` > 0: a restart)."""
    params = {'model': str(model_dir), 'watchdog_s': WATCHDOG_S}
    if ns == 'msg':
        params.update(trigger='message', sensor_qos='reliable')
    else:
        params.update(trigger='timer', rate_hz=100.0)
    suffix = f'.{attempt}' if attempt else ''
    return NodeProcess('exo_controller', 'ecn_node', env=env, log_path=tmp / f'{ns}{suffix}.log',
                       params=params, extra_args=['-r', f'__ns:=/{ns}'])


def _handshake(probe, ns, node, stamps, timeout_s=30.0) -> None:
    """Wait until ``/<ns>`` answers a Schwartz stream with a non-zero command.

    :raises TimeoutError: naming what the probe received and the node's state and last output,
        so a failure in CI can be told apart (no link, zeros only, node gone).
    """
    _, angle, velocity = schwartz_kinematics(0.5)
    first = len(probe.replies[ns])

    def answered():
        mark = len(probe.replies[ns])
        base = stamps.base()  # each try restarts the node's history
        probe.send(ns, [base + k * PERIOD_NS for k in range(len(angle))], JOINT_NAMES,
                   angle, velocity)
        probe.spin(0.1)
        return any(np.any(r.effort) for r in probe.replies[ns][mark:])
    try:
        wait_until(answered, timeout_s, what=f'a non-zero command from /{ns}')
    except TimeoutError as exc:
        got = probe.replies[ns][first:]
        nonzero = sum(bool(np.any(r.effort)) for r in got)
        raise TimeoutError(
            f'{exc}: {len(got)} commands received ({nonzero} non-zero), subscribers of '
            f'/{ns}/joint_states {probe.node.count_subscribers(f"/{ns}/joint_states")}, '
            f'node exit code {node.returncode}; its last output:\n'
            f'{node.output()[-2000:]}') from None


@pytest.fixture(scope='module')
def nodes(tmp_path_factory, lease, bad_model_runs):
    tmp = tmp_path_factory.mktemp('faults')
    model_dir = save_test_model(tmp / 'models' / 'ecn_test')
    env = ros_env(lease.domain_id)
    started = {ns: _start_node(tmp, env, ns, model_dir) for ns in ('msg', 'timer')}
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(domain_id=lease.domain_id)
    probe = Probe(('msg', 'timer'))
    try:
        for ns in ('msg', 'timer'):
            wait_until(lambda ns=ns: (probe.node.count_subscribers(f'/{ns}/joint_states') >= 1
                                      and probe.node.count_publishers(
                                          f'/{ns}/exo/torque_command') >= 1),
                       60, spin=lambda: probe.spin(0.02), what=f'/{ns}/ecn_node')
        stamps = Stamps()
        for ns in ('msg', 'timer'):  # handshake: a non-zero command proves both links
            try:
                _handshake(probe, ns, started[ns], stamps)
            except TimeoutError as exc:
                # seen once in CI (cause not found): these tests check the node's fault
                # behaviour, not its start-up, so it is restarted once; the warning shows in
                # pytest's summary of a passing run too
                warnings.warn(f'test_faults: restarting /{ns}/ecn_node after {exc}',
                              RuntimeWarning)
                started[ns].stop(signal.SIGINT)
                started[ns] = _start_node(tmp, env, ns, model_dir, attempt=1)
                _handshake(probe, ns, started[ns], stamps, timeout_s=60.0)
        probe.spin(0.3)
        yield Nodes(probe, started['msg'], started['timer'], model_dir, stamps)
    finally:
        probe.close()
        rclpy.try_shutdown()
        for node in started.values():
            node.stop(signal.SIGINT)


def offline_commands(nodes: Nodes, samples) -> list[np.ndarray]:
    """What a fresh offline controller commands for (stamp, angle, velocity) samples."""
    ctrl = nodes.offline()
    return [ctrl.step(JointSample(s, a, v)).torque_nm for s, a, v in samples]


def log_count(node: NodeProcess, start: int, text: str, at_least: int) -> int:
    """Occurrences of ``text`` in the node's output after character ``start``, once settled."""
    try:
        wait_until(lambda: node.output()[start:].count(text) >= at_least, 5.0,
                   what=f'{at_least} x {text!r} in the node log')
    except TimeoutError:
        pass
    time.sleep(0.2)
    return node.output()[start:].count(text)


# --- message mode ------------------------------------------------------------------------


def test_nan_inf_and_out_of_range_give_zero_torque_and_one_warning(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    _, angle, velocity = schwartz_kinematics(1.0)
    faults = {'nan_angle': (0, np.nan, None), 'inf_velocity': (1, None, np.inf),
              'angle_out_of_range': (2, 3.5, None), 'velocity_out_of_range': (3, None, 60.0)}
    samples, bad_rows = [], []
    k = 0
    for _ in range(10):
        samples.append((base + k * PERIOD_NS, angle[k], velocity[k]))
        k += 1
    for joint, bad_angle, bad_velocity in faults.values():
        for _ in range(3):
            a, v = angle[k].copy(), velocity[k].copy()
            if bad_angle is not None:
                a[joint] = bad_angle
            if bad_velocity is not None:
                v[joint] = bad_velocity
            bad_rows.append(len(samples))
            samples.append((base + k * PERIOD_NS, a, v))
            k += 1
        for _ in range(8):
            samples.append((base + k * PERIOD_NS, angle[k], velocity[k]))
            k += 1
    log_start = len(nodes.msg.output())
    mark = len(probe.replies['msg'])
    probe.send('msg', [s for s, _, _ in samples], JOINT_NAMES, [a for _, a, _ in samples],
               [v for _, _, v in samples])
    replies = probe.input_replies('msg', mark, len(samples))
    assert [r.stamp_ns for r in replies[:len(samples)]] == [s for s, _, _ in samples]
    got = np.array([r.effort for r in replies[:len(samples)]])
    assert np.all(np.isfinite(got)) and np.all(np.abs(got) <= MAX_TORQUE_NM)
    for row in bad_rows:
        assert not np.any(got[row]), f'sample {row} is bad input but commanded {got[row]}'
        # the history restarts: 3 more zero commands while it refills
    for first_bad in bad_rows[::3]:
        after = first_bad + 3
        assert not np.any(got[after:after + 3])
        assert np.any(got[after + 3]), 'torque must resume 4 good samples after a fault'
    np.testing.assert_allclose(got, offline_commands(nodes, samples), atol=1e-6)
    assert nodes.msg.returncode is None, nodes.msg.output()
    assert log_count(nodes.msg, log_start, 'bad_input: commanding zero torque', 4) == 4


def test_reordered_and_extra_joint_names_give_the_same_torques(nodes):
    probe = nodes.probe
    _, angle, velocity = schwartz_kinematics(0.4)
    n = len(angle)
    runs = {}
    order = [3, 0, 2, 1]
    shuffled = ['ankle_l'] + [JOINT_NAMES[j] for j in order] + ['ankle_r']
    for label, names, pos, vel in (
            ('ordered', JOINT_NAMES, angle, velocity),
            ('reordered', shuffled,
             np.column_stack([np.full(n, 0.3), angle[:, order], np.full(n, -0.2)]),
             np.column_stack([np.full(n, 1.0), velocity[:, order], np.full(n, -1.0)]))):
        base = nodes.stamps.base()
        mark = len(probe.replies['msg'])
        probe.send('msg', [base + k * PERIOD_NS for k in range(n)], names, pos, vel)
        runs[label] = np.array([r.effort for r in probe.input_replies('msg', mark, n)[:n]])
    assert np.any(runs['ordered'][3:]), 'expected non-zero torque after warm-up'
    np.testing.assert_allclose(runs['reordered'], runs['ordered'], rtol=0, atol=1e-12)


def test_missing_joint_names_or_values_give_zero_torque(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    _, angle, velocity = schwartz_kinematics(0.5)
    log_start = len(nodes.msg.output())
    mark = len(probe.replies['msg'])
    stamps = [base + k * PERIOD_NS for k in range(50)]
    probe.send('msg', stamps[:10], JOINT_NAMES, angle[:10], velocity[:10])
    probe.send('msg', stamps[10:20], JOINT_NAMES[:3], angle[10:20, :3], velocity[10:20, :3])
    probe.send('msg', stamps[20:30], JOINT_NAMES, angle[20:30], velocity[20:30, :2])
    probe.send('msg', stamps[30:], JOINT_NAMES, angle[30:], velocity[30:])
    got = np.array([r.effort for r in probe.input_replies('msg', mark, 50)[:50]])
    assert np.any(got[3:10])
    assert not np.any(got[10:33]), 'missing joints or values must command zero torque'
    assert np.any(got[33:])
    assert nodes.msg.returncode is None
    # one warning per kind of incomplete message, each saying what is missing
    assert log_count(nodes.msg, log_start, 'lacks', 1) == 1
    assert log_count(nodes.msg, log_start, '4 positions and 2 velocities', 1) == 1


def test_clock_jumps_and_out_of_order_stamps_are_dropped(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    _, angle, velocity = schwartz_kinematics(1.0)
    stamps = [base + k * PERIOD_NS for k in range(20)]                       # normal
    stamps += [base + 10 * 10 ** 9 + k * PERIOD_NS for k in range(20)]       # jump +10 s
    last = stamps[-1]
    back = [last - 5 * 10 ** 9 + k * PERIOD_NS for k in range(10)]   # clock reset: 5 s back
    stamps += back
    swapped = [back[-1] + PERIOD_NS * k for k in (2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 11, 12, 13)]
    stamps += swapped                                                          # out of order
    n = len(stamps)
    mark = len(probe.replies['msg'])
    probe.send('msg', stamps, JOINT_NAMES, angle[:n], velocity[:n])
    replies = probe.input_replies('msg', mark, n)[:n]
    got = np.array([r.effort for r in replies])
    out_stamps = [r.stamp_ns for r in replies]
    assert np.all(np.isfinite(got)) and np.all(np.abs(got) <= MAX_TORQUE_NM)
    assert not np.any(got[20:23]) and np.any(got[23:40])   # forward jump: history restarts
    # a backward jump beyond max_gap_s is a clock reset: the history restarts on the new clock
    assert not np.any(got[40:43]) and np.any(got[43:50])
    assert out_stamps[40:50] == back
    # small steps back are dropped: the command keeps the newest accepted input's stamp
    assert set(out_stamps[50:]) <= set(back + swapped)
    assert out_stamps[50:] == sorted(out_stamps[50:]), 'stamps never go back within a clock'
    np.testing.assert_allclose(got, offline_commands(
        nodes, [(s, angle[k], velocity[k]) for k, s in enumerate(stamps)]), atol=1e-6)
    assert nodes.msg.returncode is None, nodes.msg.output()


# --- timer mode --------------------------------------------------------------------------


def test_stale_input_gives_zero_torque_within_watchdog(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    _, angle, velocity = schwartz_kinematics(1.0)
    mark = len(probe.replies['timer'])
    last_send = probe.send('timer', [base + k * PERIOD_NS for k in range(100)], JOINT_NAMES,
                           angle, velocity)
    probe.spin(0.5)
    replies = probe.replies['timer'][mark:]
    live = [r for r in replies if r.received_s <= last_send]
    after = [r for r in replies if r.received_s > last_send]
    assert sum(1 for r in live if np.any(r.effort)) > 0.5 * len(live)
    first_zero = next(r for r in after if not np.any(r.effort))
    # watchdog_s after the last input, + up to 3 timer periods and transport slack (2 cores)
    bound_s = WATCHDOG_S + 0.03 + 0.05
    assert first_zero.received_s - last_send <= bound_s
    assert all(not np.any(r.effort) for r in after if r.received_s - last_send > bound_s)
    assert len(after) >= 30, 'the timer keeps publishing (zeros) without input'


def test_1khz_flood_keeps_100hz_output(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    _, angle, velocity = schwartz_kinematics(2.0)
    t100 = np.arange(len(angle)) * 0.01
    t1k = np.arange(int(1.9 * 1000)) * 0.001
    a1k = np.column_stack([np.interp(t1k, t100, angle[:, j]) for j in range(4)])
    v1k = np.column_stack([np.interp(t1k, t100, velocity[:, j]) for j in range(4)])
    mark = len(probe.replies['timer'])
    t0 = time.monotonic()
    last_send = probe.send('timer', [base + k * 1_000_000 for k in range(len(t1k))],
                           JOINT_NAMES, a1k, v1k, period_s=0.001)
    span_s = last_send - t0
    replies = [r for r in probe.replies['timer'][mark:] if r.received_s <= last_send]
    probe.spin(0.2)
    assert len(t1k) / span_s >= 500.0, f'flood too slow to test: {len(t1k) / span_s:.0f} Hz'
    rate_hz = len(replies) / span_s
    assert 80.0 <= rate_hz <= 120.0, rate_hz            # statistical: mean over ~2 s
    efforts = np.array([r.effort for r in replies])
    assert np.all(np.isfinite(efforts)) and np.all(np.abs(efforts) <= MAX_TORQUE_NM)
    assert np.mean(np.any(efforts != 0, axis=1)) > 0.5, 'torque must stay active in a flood'
    assert nodes.timer.returncode is None, nodes.timer.output()


def test_backward_clock_jump_does_not_freeze_the_torque(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    _, angle, velocity = schwartz_kinematics(1.5)
    stamps = [base + k * PERIOD_NS for k in range(50)]
    stamps += [base - 5 * 10 ** 9 + k * PERIOD_NS for k in range(100)]   # device clock reset
    probe.send('timer', stamps[:50], JOINT_NAMES, angle[:50], velocity[:50])
    mark = len(probe.replies['timer'])
    t_jump = probe.send('timer', stamps[50:], JOINT_NAMES, angle[50:], velocity[50:])
    late = [r for r in probe.replies['timer'][mark:] if r.received_s > t_jump - 0.5]
    frozen = [r for r in late if np.any(r.effort) and r.stamp_ns == stamps[49]]
    assert not frozen, (f'{len(frozen)} commands 0.5 s+ after the jump still carry the torque '
                        'of the last sample before it')


# --- stuck sensors (both modes) ------------------------------------------------------------


def _send_then_stick(probe, ns, base, stuck_stamp_of, n_fresh=50, n_stuck=150):
    """n_fresh fresh samples, then n_stuck at 100 Hz whose stamps never advance the history.

    :returns: (arrival of the first command computed from the last fresh sample, the replies
        after it). That arrival, not the send time, is the reference: on a loaded machine the
        node may get the fresh samples late, and its watchdog rightly counts from its receipt.
    """
    _, angle, velocity = schwartz_kinematics((n_fresh + n_stuck) / 100 + 0.1)
    mark = len(probe.replies[ns])
    probe.send(ns, [base + k * PERIOD_NS for k in range(n_fresh)], JOINT_NAMES,
               angle[:n_fresh], velocity[:n_fresh])
    last = base + (n_fresh - 1) * PERIOD_NS
    probe.send(ns, [stuck_stamp_of(last, k) for k in range(n_stuck)], JOINT_NAMES,
               angle[n_fresh:], velocity[n_fresh:])
    probe.spin(0.3)
    replies = probe.replies[ns][mark:]
    # (timer mode stamps a command with the newest accepted input: a creeping one is > last)
    ref_s = next(r.received_s for r in replies if last <= r.stamp_ns < WALL_STAMP_NS)
    return ref_s, [r for r in replies if r.received_s > ref_s]


STUCK_STAMPS = {'repeated': lambda last, k: last, 'old': lambda last, k: last - 3 * PERIOD_NS,
                'creeping_1ns': lambda last, k: last + k + 1}


@pytest.mark.parametrize('ns', ['msg', 'timer'])
@pytest.mark.parametrize('kind', list(STUCK_STAMPS))
def test_stuck_stamps_give_zero_within_watchdog(nodes, ns, kind):
    node = nodes.msg if ns == 'msg' else nodes.timer
    log_start = len(node.output())
    ref_s, after = _send_then_stick(nodes.probe, ns, nodes.stamps.base(), STUCK_STAMPS[kind])
    assert len(after) >= 100, 'the node answers (message mode) or ticks (timer mode)'
    # watchdog_s after the last fresh sample, + a timer period and transport slack (2 cores)
    bound_s = WATCHDOG_S + 0.05
    late = [r for r in after if r.received_s - ref_s > bound_s]
    live = [r for r in late if np.any(r.effort)]
    assert len(late) >= 80
    assert not live, f'{len(live)} of {len(late)} commands after {bound_s} s carry torque'
    assert node.returncode is None, node.output()
    # one 'stale' line, no 'input ok' between stale commands (the stuck samples are no news)
    assert log_count(node, log_start, 'stale: commanding zero torque', 1) == 1
    assert node.output()[log_start:].count('input ok') <= 1


def test_message_mode_zero_comes_within_watchdog_s(nodes):
    probe = nodes.probe
    _, angle, velocity = schwartz_kinematics(0.3)
    delays_s = []
    for _ in range(8):
        base = nodes.stamps.base()
        mark = len(probe.replies['msg'])
        stamps = [base + k * PERIOD_NS for k in range(len(angle))]
        probe.send('msg', stamps, JOINT_NAMES, angle, velocity)
        probe.spin(0.4)
        replies = probe.replies['msg'][mark:]
        # both the last sample's command and the zero travel node -> probe: their arrival
        # difference is the node's watchdog delay
        last_s = next(r.received_s for r in replies if r.stamp_ns == stamps[-1])
        zeros = [r for r in replies if r.received_s > last_s and r.stamp_ns >= WALL_STAMP_NS]
        assert zeros and not np.any(zeros[0].effort), 'the watchdog publishes a zero'
        delays_s.append(zeros[0].received_s - last_s)
    # statistical: a timer at watchdog_s / 2 gives delays spread over [1, 1.5] x watchdog_s
    assert np.median(delays_s) <= WATCHDOG_S + 0.012, delays_s
    assert max(delays_s) <= WATCHDOG_S + 0.05, delays_s


# --- malformed joint names ------------------------------------------------------------------


def test_duplicate_joint_name_gives_zero_torque_and_one_line(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    _, angle, velocity = schwartz_kinematics(0.6)
    log_start = len(nodes.msg.output())
    mark = len(probe.replies['msg'])
    stamps = [base + k * PERIOD_NS for k in range(60)]
    dup = list(JOINT_NAMES) + ['knee_flexion_l']
    probe.send('msg', stamps[:20], JOINT_NAMES, angle[:20], velocity[:20])
    probe.send('msg', stamps[20:40], dup, np.column_stack([angle[20:40], -angle[20:40, 2]]),
               np.column_stack([velocity[20:40], velocity[20:40, 2]]))
    probe.send('msg', stamps[40:], JOINT_NAMES, angle[40:], velocity[40:])
    got = np.array([r.effort for r in probe.input_replies('msg', mark, 60)[:60]])
    assert np.any(got[3:20])
    assert not np.any(got[20:43]), 'a repeated joint name is bad input: zero torque'
    assert np.any(got[43:])
    assert log_count(nodes.msg, log_start, 'more than once', 1) == 1


def test_new_joint_name_sets_do_not_flood_the_log(nodes):
    probe = nodes.probe
    base = nodes.stamps.base()
    n = 600
    log_start = len(nodes.msg.output())
    mark = len(probe.replies['msg'])
    zeros = np.zeros((n, 5))
    # every message a new name set lacking hip_flexion_l, at 500 Hz
    next_s = time.monotonic()
    for k in range(n):
        probe.spin_until(next_s)
        names = [f'sensor_{k}'] + list(JOINT_NAMES[1:])
        probe.pubs['msg'].publish(joint_state(base + k * PERIOD_NS, names, zeros[k, :4],
                                              zeros[k, :4]))
        next_s += 0.002
    probe.input_replies('msg', mark, int(0.8 * n), timeout_s=60)
    lines = log_count(nodes.msg, log_start, "joint_states lacks ['hip_flexion_l']", 1)
    assert lines == 1, f'{lines} warnings for {n} messages with the same problem'
    assert nodes.msg.returncode is None, nodes.msg.output()


# --- bad model files ---------------------------------------------------------------------


@pytest.mark.parametrize('case', BAD_MODEL_CASES)
def test_bad_model_refuses_to_start_and_says_why(bad_model_runs, case):
    proc, path, words = bad_model_runs[case]
    code = proc.wait(90)
    out = proc.output()
    assert code == 2, out
    assert 'cannot start' in out and str(path) in out, out
    for word in words:
        assert word in out, f'{word!r} missing from: {out}'
    assert 'Traceback' not in out
