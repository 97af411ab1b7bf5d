"""EcnController: composition of history, ECN and safety, both trigger modes."""

import numpy as np
import pytest

from exo_controller.core.controller import (ControllerConfig, EcnController, JointSample,
                                            Status)
from exo_controller.core.ecn_torch import make_network
from exo_controller.core.errors import ConfigError
from exo_controller.core.features import build_feature_windows
from exo_controller.core.joint_map import JointMapper
from exo_controller.core.network import NumpyEcn
from exo_controller.core.safety import DelayLine, clamp_torque, slew_limit

MS = 1_000_000


def gait(n, seed=0):
    """A smooth, in-range (angle, velocity) sequence at 100 Hz."""
    t = np.arange(n) * 0.01
    phase = 2 * np.pi * t[:, None] + np.array([0.0, np.pi, 0.3, np.pi + 0.3])[None, :]
    angle = np.column_stack([0.4 * np.sin(phase[:, 0]), 0.4 * np.sin(phase[:, 1]),
                             0.6 + 0.5 * np.sin(phase[:, 2]), 0.6 + 0.5 * np.sin(phase[:, 3])])
    return angle, np.gradient(angle, 0.01, axis=0)


@pytest.fixture
def policy():
    return NumpyEcn(make_network(7).state_dict())


def test_message_mode_equals_offline_windows(policy):
    angle, velocity = gait(200)
    ctrl = EcnController(policy)
    out = np.array([ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k])).torque_nm
                    for k in range(200)])
    offline = clamp_torque(policy(build_feature_windows(angle, velocity, 0.025)) * 50.0, 50.0)
    np.testing.assert_allclose(out[3:], offline[3:], atol=1e-12)
    np.testing.assert_array_equal(out[:3], 0.0)  # warming up


def test_statuses_and_zero_torque_on_bad_input(policy):
    angle, velocity = gait(10)
    ctrl = EcnController(policy)
    statuses = [ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k])).status
                for k in range(4)]
    assert statuses == [Status.WARMING_UP] * 3 + [Status.OK]
    bad = angle[4].copy()
    bad[2] = np.nan
    cmd = ctrl.step(JointSample(40 * MS, bad, velocity[4]))
    assert cmd.status is Status.BAD_INPUT and not cmd.torque_nm.any()
    cmd = ctrl.step(JointSample(50 * MS, angle[5], np.array([0, 0, 0, 1e3])))
    assert cmd.status is Status.BAD_INPUT and ctrl.bad_samples == 2
    # recovery needs a fresh 4-sample history
    statuses = [ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k])).status
                for k in range(6, 10)]
    assert statuses == [Status.WARMING_UP] * 3 + [Status.OK]


def test_a_rejected_message_counts_as_a_bad_sample_in_both_modes(policy):
    angle, velocity = gait(12)
    ctrl = EcnController(policy)
    for k in range(5):
        ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k]))
    cmd = ctrl.reject(50 * MS, received_ns=50 * MS)
    assert cmd.status is Status.BAD_INPUT and not cmd.torque_nm.any() and cmd.stamp_ns == 50 * MS
    assert ctrl.bad_samples == 1 and ctrl.last_fresh_received_ns == 50 * MS
    statuses = [ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k])).status
                for k in range(6, 10)]
    assert statuses == [Status.WARMING_UP] * 3 + [Status.OK]  # a fresh history
    timer = EcnController(policy, ControllerConfig(watchdog_s=0.05))
    for k in range(5):
        timer.push(JointSample(k * 10 * MS, angle[k], velocity[k]), received_ns=k * 10 * MS)
    timer.reject(50 * MS, received_ns=50 * MS)
    assert timer.command_at(55 * MS).status is Status.BAD_INPUT  # until a good sample


def test_timer_mode_watchdog(policy):
    angle, velocity = gait(10)
    ctrl = EcnController(policy, ControllerConfig(watchdog_s=0.05))
    assert ctrl.command_at(0).status is Status.STALE
    for k in range(5):
        ctrl.push(JointSample(k * 10 * MS, angle[k], velocity[k]), received_ns=k * 10 * MS)
    live = ctrl.command_at(45 * MS)
    assert live.status is Status.OK and live.torque_nm.any()
    assert live.stamp_ns == 40 * MS
    stale = ctrl.command_at(40 * MS + 51 * MS)
    assert stale.status is Status.STALE and not stale.torque_nm.any()


def test_clamp_to_max_torque():
    ctrl = EcnController(lambda x: np.array([5.0, -5.0, 0.5, np.nan]),
                         ControllerConfig(max_torque_nm=20.0))
    angle, velocity = gait(4)
    for k in range(4):
        cmd = ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k]))
    np.testing.assert_array_equal(cmd.torque_nm, [20.0, -20.0, 10.0, 0.0])


def test_slew_limit_bounds_change_per_step():
    outputs = iter([np.full(4, 1.0), np.full(4, -1.0), np.full(4, 1.0)])
    ctrl = EcnController(lambda x: next(outputs), ControllerConfig(slew_rate_nm_s=100.0))
    angle, velocity = gait(6)
    cmds = [ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k])) for k in range(6)]
    torques = np.array([c.torque_nm[0] for c in cmds[3:]])
    # the first torque ramps up from the zero of the warm-up 10 ms before: 100 N*m/s x 10 ms
    np.testing.assert_allclose(torques, [1.0, 0.0, 1.0])


def unlimited_torque_after_restart(policy, angle, velocity) -> np.ndarray:
    """The first torque after the restart of the stream below, without a slew limit."""
    ctrl = EcnController(policy)
    for k in range(25):
        a = angle[k].copy()
        if k == 20:
            a[0] = np.nan
        cmd = ctrl.step(JointSample(k * 10 * MS, a, velocity[k]))
    return cmd.torque_nm


def test_slew_limit_ramps_up_after_every_zero(policy):
    rate = 200.0
    angle, velocity = gait(40)
    ctrl = EcnController(policy, ControllerConfig(slew_rate_nm_s=rate))
    cmds = []
    for k in range(40):
        a = angle[k].copy()
        if k == 20:
            a[0] = np.nan  # a bad sample: zero, then a new warm-up
        cmds.append(ctrl.step(JointSample(k * 10 * MS, a, velocity[k])))
    torques = np.array([c.torque_nm for c in cmds])
    assert not torques[20:24].any()  # bad input, then warming up
    # a zero is immediate (a safety stop); every rise is slew-limited, the first after the
    # start and after the restart too
    for part in (torques[:20], torques[20:]):
        assert np.abs(np.diff(part, axis=0)).max() <= rate * 0.01 + 1e-9
    assert np.abs(torques[24]).max() > 0.0
    # without the limit the first torque after the restart jumps
    assert np.abs(unlimited_torque_after_restart(policy, angle, velocity)).max() > rate * 0.01


def test_slew_limit_ramps_up_after_the_delay_line_fills(policy):
    rate = 200.0
    angle, velocity = gait(30)
    ctrl = EcnController(policy, ControllerConfig(slew_rate_nm_s=rate, output_delay_s=0.03))
    cmds = [ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k])) for k in range(30)]
    assert [c.status for c in cmds[3:6]] == [Status.DELAYING] * 3
    torques = np.array([c.torque_nm for c in cmds])
    assert np.abs(np.diff(torques, axis=0)).max() <= rate * 0.01 + 1e-9
    assert np.abs(torques[6]).max() > 0.0


def test_output_delay_shifts_commands(policy):
    angle, velocity = gait(60)
    plain = EcnController(policy)
    delayed = EcnController(policy, ControllerConfig(output_delay_s=0.05))
    a = [plain.step(JointSample(k * 10 * MS, angle[k], velocity[k])) for k in range(60)]
    b = [delayed.step(JointSample(k * 10 * MS, angle[k], velocity[k])) for k in range(60)]
    assert b[5].status is Status.DELAYING
    for k in range(10, 60):
        np.testing.assert_array_equal(b[k].torque_nm, a[k - 5].torque_nm)
        assert b[k].stamp_ns == k * 10 * MS


def test_fast_input_gives_100hz_commands(policy):
    angle, velocity = gait(400)
    ctrl = EcnController(policy)
    # 1 kHz stream of the same trajectory, linear between the 100 Hz points
    t_fine = np.arange(0, 3.0, 0.001)
    t_coarse = np.arange(400) * 0.01
    fine_a = np.column_stack([np.interp(t_fine, t_coarse, angle[:, j]) for j in range(4)])
    fine_v = np.column_stack([np.interp(t_fine, t_coarse, velocity[:, j]) for j in range(4)])
    for k, t in enumerate(t_fine):
        ctrl.push(JointSample(k * MS, fine_a[k], fine_v[k]))
    hist_a, _ = ctrl.history.arrays()
    np.testing.assert_allclose(hist_a, angle[296:300], atol=1e-9)


def test_config_validation_names_parameter():
    with pytest.raises(ConfigError, match="'watchdog_s'"):
        ControllerConfig(watchdog_s=0)
    with pytest.raises(ConfigError, match="'max_torque_nm'"):
        ControllerConfig(max_torque_nm=float('nan'))
    with pytest.raises(ConfigError, match="'slew_rate_nm_s'"):
        ControllerConfig(slew_rate_nm_s=-1.0)


def test_safety_helpers():
    np.testing.assert_array_equal(clamp_torque(np.array([np.inf, -60, 3, np.nan]), 50),
                                  [0, -50, 3, 0])
    np.testing.assert_allclose(slew_limit(np.zeros(4), np.full(4, 10.0), 0.01, 100.0), 1.0)
    line = DelayLine(0.02)
    for k in range(5):
        line.push(k * 10 * MS, k)
    assert line.pop_due(25 * MS) == (0, 0)
    assert line.pop_due(45 * MS) == (20 * MS, 2)
    assert line.pop_due(45 * MS) is None


def test_joint_mapper_reorders_and_reports_missing():
    mapper = JointMapper(('L_hip', 'R_hip', 'L_knee', 'R_knee'))
    names = ['R_knee', 'ankle', 'L_hip', 'L_knee', 'R_hip']
    values = [4.0, 9.0, 1.0, 3.0, 2.0]
    np.testing.assert_array_equal(mapper.select(names, values), [1, 2, 3, 4])
    assert mapper.select(['L_hip', 'R_hip'], [1.0, 2.0]) is None
    assert mapper.missing(['L_hip', 'R_hip']) == ['L_knee', 'R_knee']
    assert mapper.select(names, []) is None  # no velocities in the message
    with pytest.raises(ValueError):
        JointMapper(('a', 'a', 'b', 'c'))


def test_joint_mapper_select_pair_equals_two_selects():
    import array
    mapper = JointMapper(('L_hip', 'R_hip', 'L_knee', 'R_knee'))
    names = ['R_knee', 'ankle', 'L_hip', 'L_knee', 'R_hip']
    positions = array.array('d', [4.0, 9.0, 1.0, 3.0, 2.0])  # what rclpy gives
    velocities = array.array('d', [40.0, 90.0, 10.0, 30.0, 20.0])
    angle, velocity = mapper.select_pair(names, positions, velocities)
    np.testing.assert_array_equal(angle, mapper.select(names, positions))
    np.testing.assert_array_equal(velocity, mapper.select(names, velocities))
    assert angle.dtype == np.float64 and angle.flags.owndata  # not a view of the message
    assert mapper.select_pair(names, positions, array.array('d')) is None  # no velocities
    assert mapper.select_pair(names, positions[:4], velocities) is None  # too few positions
    assert mapper.select_pair(['L_hip', 'R_hip'], [1.0, 2.0], [1.0, 2.0]) is None
    longer = array.array('d', [5.0])
    assert mapper.select_pair(names + ['L_hip'], positions + longer,
                              velocities + longer) is None  # a repeated name


def test_localhost_discovery_default_respects_user_choice():
    from exo_controller.core.discovery import apply_localhost_discovery_default
    env = {}
    assert apply_localhost_discovery_default(env) == 'LOCALHOST'
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    assert apply_localhost_discovery_default(env) == 'SUBNET'
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env


def test_localhost_default_also_restricts_the_transports_unless_the_user_chose(tmp_path):
    from exo_controller.core.discovery import apply_localhost_discovery_default
    env = {}
    apply_localhost_discovery_default(env)
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        assert env[name].endswith('config/fastdds_localhost.xml')
        assert '127.0.0.1' in open(env[name]).read()
    own = {'FASTDDS_DEFAULT_PROFILES_FILE': str(tmp_path / 'mine.xml')}
    apply_localhost_discovery_default(own)
    assert own == {'FASTDDS_DEFAULT_PROFILES_FILE': str(tmp_path / 'mine.xml'),
                   'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def test_dropped_samples_do_not_feed_the_watchdog(policy):
    angle, velocity = gait(10)
    ctrl = EcnController(policy, ControllerConfig(watchdog_s=0.05, max_gap_s=0.05))
    for k in range(5):
        ctrl.push(JointSample(1000 * MS + k * 10 * MS, angle[k], velocity[k]),
                  received_ns=k * 10 * MS)
    assert ctrl.command_at(45 * MS).status is Status.OK
    # the same stamp over and over (a frozen sensor clock): every sample is dropped
    for k in range(5, 20):
        ctrl.push(JointSample(1040 * MS, angle[5], velocity[5]), received_ns=k * 10 * MS)
    cmd = ctrl.command_at(200 * MS)
    assert cmd.status is Status.STALE and not cmd.torque_nm.any()


def _warm_up(ctrl, angle, velocity, n=5):
    """n fresh 100 Hz samples, received at their stamps; returns the last command."""
    for k in range(n):
        cmd = ctrl.step(JointSample(k * 10 * MS, angle[k], velocity[k]), received_ns=k * 10 * MS)
    assert cmd.status is Status.OK and cmd.torque_nm.any()
    return cmd


@pytest.mark.parametrize('stamp_of', [
    lambda k: 40 * MS,                 # the same stamp over and over
    lambda k: 30 * MS,                 # an old stamp
    lambda k: 40 * MS - k * MS,        # stamps going backwards
    lambda k: 40 * MS + k,             # creeping by 1 ns: never reaches the next grid point
])
def test_message_mode_zero_within_watchdog_of_newest_new_sample(policy, stamp_of):
    angle, velocity = gait(10)
    ctrl = EcnController(policy, ControllerConfig(watchdog_s=0.1))
    _warm_up(ctrl, angle, velocity)
    last_fresh_ns = 40 * MS
    # 3 s of a stuck sensor at 100 Hz: nothing after watchdog_s may carry torque, and the torque
    # is never recomputed from the stale history (it would be non-zero)
    late = []
    for k in range(1, 301):
        received_ns = last_fresh_ns + k * 10 * MS
        cmd = ctrl.step(JointSample(stamp_of(k), angle[5], velocity[5]), received_ns=received_ns)
        if received_ns - last_fresh_ns >= 100 * MS:
            late.append(cmd)
    assert len(late) == 291
    # a backward jump beyond max_gap_s restarts the history (a clock reset): warming up, zero
    assert all(c.status in (Status.STALE, Status.WARMING_UP) for c in late)
    assert not np.array([c.torque_nm for c in late]).any()


def test_message_mode_resumes_with_a_new_sample_after_stale(policy):
    angle, velocity = gait(10)
    ctrl = EcnController(policy, ControllerConfig(watchdog_s=0.03, max_gap_s=0.05))
    _warm_up(ctrl, angle, velocity)
    for k in range(1, 5):
        stale = ctrl.step(JointSample(40 * MS, angle[4], velocity[4]),
                          received_ns=40 * MS + k * 10 * MS)
    assert stale.status is Status.STALE
    # the sensor recovers within max_gap_s of stamp time: the history is continuous
    cmd = ctrl.step(JointSample(50 * MS, angle[5], velocity[5]), received_ns=90 * MS)
    assert cmd.status is Status.OK and cmd.torque_nm.any()
    fresh = EcnController(policy)
    for k in range(6):
        expected = fresh.step(JointSample(k * 10 * MS, angle[k], velocity[k]))
    np.testing.assert_array_equal(cmd.torque_nm, expected.torque_nm)


def test_timer_mode_stale_at_exactly_watchdog_s(policy):
    angle, velocity = gait(10)
    ctrl = EcnController(policy, ControllerConfig(watchdog_s=0.05))
    for k in range(5):
        ctrl.push(JointSample(k * 10 * MS, angle[k], velocity[k]), received_ns=k * 10 * MS)
    assert ctrl.command_at(40 * MS + 49 * MS).status is Status.OK
    # a watchdog timer of period watchdog_s (sim time: exact) must see the input as stale
    assert ctrl.command_at(40 * MS + 50 * MS).status is Status.STALE
    # repeated stamps after the zero: still stale, no torque from the old history
    for k in range(5):
        assert ctrl.push(JointSample(40 * MS, angle[4], velocity[4]),
                         received_ns=100 * MS + k * MS) is not Status.BAD_INPUT
        cmd = ctrl.command_at(100 * MS + k * MS)
        assert cmd.status is Status.STALE and not cmd.torque_nm.any()


def test_timer_mode_creeping_stamp_goes_stale(policy):
    angle, velocity = gait(10)
    ctrl = EcnController(policy, ControllerConfig(watchdog_s=0.05))
    for k in range(5):
        ctrl.push(JointSample(k * 10 * MS, angle[k], velocity[k]), received_ns=k * 10 * MS)
    for k in range(1, 20):  # new stamps, but 1 ns apart: the history never advances
        ctrl.push(JointSample(40 * MS + k, angle[4], velocity[4]),
                  received_ns=40 * MS + k * 10 * MS)
    assert ctrl.command_at(40 * MS + 200 * MS).status is Status.STALE


def test_fresh_samples_report_their_receipt(policy):
    angle, velocity = gait(10)
    ctrl = EcnController(policy)
    assert ctrl.last_fresh_received_ns is None
    ctrl.push(JointSample(0, angle[0], velocity[0]), received_ns=7)
    ctrl.push(JointSample(0, angle[0], velocity[0]), received_ns=9)    # repeated: not fresh
    ctrl.push(JointSample(5 * MS, angle[0], velocity[0]), received_ns=11)  # between grid points
    assert ctrl.last_fresh_received_ns == 7
    ctrl.push(JointSample(10 * MS, angle[1], velocity[1]), received_ns=13)
    assert ctrl.last_fresh_received_ns == 13
