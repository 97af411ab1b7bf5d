"""EcnController across jumps of the input clock, with and without an output delay.

A backward jump beyond ``max_gap_s`` (a replay restarted, a looped bag, a sim reset) and a
forward jump beyond ``max_gap_s`` restart the history; the commands after the restart are those
of a fresh controller fed only the new samples (warm-up, then the delay line filling again),
whatever the output delay, trigger mode, slew limit or model chooser. A step back within
``max_gap_s`` is no restart: those samples are dropped, in every mode alike.
"""

from dataclasses import replace

import numpy as np
import pytest

from exo_controller.core.controller import (ControllerConfig, EcnController, JointSample,
                                            Status)

MS = 1_000_000
T0_NS = 1_700_000_000_000_000_000
DELAY_S = 0.05  # 5 periods
N_BEFORE, N_AFTER = 250, 250


def gait(n):
    """A smooth, in-range (angle, velocity) sequence at 100 Hz (1 Hz stride)."""
    t = np.arange(n) * 0.01
    phase = 2 * np.pi * t[:, None] + np.array([0.0, np.pi, 0.3, np.pi + 0.3])[None, :]
    angle = np.column_stack([0.4 * np.sin(phase[:, 0]), 0.4 * np.sin(phase[:, 1]),
                             0.6 + 0.5 * np.sin(phase[:, 2]), 0.6 + 0.5 * np.sin(phase[:, 3])])
    return angle, np.gradient(angle, 0.01, axis=0)


def linear_policy(seed):
    """A stateless (33,) -> (4,) policy in [-1, 1] (a plain callable, no network needed)."""
    weights = np.random.default_rng(seed).normal(0.0, 0.5, (4, 33))
    return lambda features: np.tanh(weights @ features)


def jump_stream(jump_ns, gap_received_ns=0):
    """N_BEFORE + N_AFTER samples at 100 Hz whose stamps jump by ``jump_ns`` once.

    The first sample after the jump is stamped ``jump_ns`` after the last one before it (a
    backward jump is negative). The local receipt clock advances 10 ms per sample, plus
    ``gap_received_ns`` at the jump (a real pause of the input rather than a clock jump).
    """
    n = N_BEFORE + N_AFTER
    stamps = T0_NS + np.arange(n, dtype=np.int64) * 10 * MS
    stamps[N_BEFORE:] += jump_ns - 10 * MS
    received = T0_NS + np.arange(n, dtype=np.int64) * 10 * MS + 400_000
    received[N_BEFORE:] += gap_received_ns
    angle, velocity = gait(n)
    return [JointSample(int(s), a, v) for s, a, v in zip(stamps, angle, velocity)], \
        [int(r) for r in received]


def drive(ctrl, samples, received, timer, ticks_per_sample=1, between=None):
    """Feed the samples; message mode: step each, timer mode: push, then tick.

    Timer ticks are 3 ms after receipt (and every 10 / ``ticks_per_sample`` ms after that).
    ``between`` = (index, callable(ctrl)) runs before that sample (e.g. a watchdog tick).
    """
    out = []
    for k, (sample, now_ns) in enumerate(zip(samples, received)):
        if between is not None and k == between[0]:
            between[1](ctrl)
        if timer:
            ctrl.push(sample, now_ns)
            for i in range(ticks_per_sample):
                out.append(ctrl.command_at(now_ns + 3 * MS + i * (10 * MS // ticks_per_sample)))
        else:
            out.append(ctrl.step(sample, now_ns))
    return out


def assert_same_commands(got, expected):
    assert len(got) == len(expected)
    for k, (g, e) in enumerate(zip(got, expected)):
        assert (g.status, g.stamp_ns) == (e.status, e.stamp_ns), f'command {k}: {g} != {e}'
        np.testing.assert_array_equal(g.torque_nm.view(np.uint64), e.torque_nm.view(np.uint64),
                                      err_msg=f'command {k}')


def statuses(commands):
    return [c.status for c in commands]


CONFIGS = {
    'plain': ControllerConfig(),
    'delay': ControllerConfig(output_delay_s=DELAY_S),
    'slew': ControllerConfig(slew_rate_nm_s=400.0),
    'delay_slew': ControllerConfig(output_delay_s=DELAY_S, slew_rate_nm_s=400.0),
}


@pytest.mark.parametrize('jump_ns', [-2_000 * MS, -60 * MS, 500 * MS],
                         ids=['back_2s', 'back_60ms', 'forward_500ms'])
@pytest.mark.parametrize('timer', [False, True], ids=['message', 'timer'])
@pytest.mark.parametrize('config', sorted(CONFIGS))
def test_jump_beyond_max_gap_restarts_like_a_fresh_controller(config, timer, jump_ns):
    # a clock jump, not a pause: the local clock goes on, so no watchdog fires
    samples, received = jump_stream(jump_ns)
    policy = linear_policy(1)
    ctrl = EcnController(policy, CONFIGS[config])
    out = drive(ctrl, samples, received, timer)
    assert ctrl.history.resets == 1
    fresh = drive(EcnController(policy, CONFIGS[config]), samples[N_BEFORE:],
                  received[N_BEFORE:], timer)
    after = out[N_BEFORE:]
    assert_same_commands(after, fresh)
    n_delay = round(CONFIGS[config].output_delay_s / 0.01)
    assert statuses(after[:3 + n_delay + 1]) == \
        [Status.WARMING_UP] * 3 + [Status.DELAYING] * n_delay + [Status.OK]
    if n_delay:
        # the first command after the restart is the first one computed from new samples
        assert after[3 + n_delay].stamp_ns == samples[N_BEFORE + 3].stamp_ns + int(DELAY_S * 1e9)


@pytest.mark.parametrize('watchdog_tick', [False, True], ids=['offline', 'watchdog_tick'])
@pytest.mark.parametrize('config', sorted(CONFIGS))
def test_pause_beyond_max_gap_and_watchdog_restarts_like_a_fresh_controller(config,
                                                                            watchdog_tick):
    # the input stops for 0.5 s (> max_gap_s 0.05, > watchdog_s 0.1) and resumes on its clock
    samples, received = jump_stream(500 * MS, gap_received_ns=490 * MS)
    policy = linear_policy(2)
    ctrl = EcnController(policy, CONFIGS[config])
    # a node's watchdog timer fires during the pause; offline nothing does
    tick = (N_BEFORE, lambda c: c.command_at(received[N_BEFORE - 1] + 200 * MS)) \
        if watchdog_tick else None
    out = drive(ctrl, samples, received, timer=False, between=tick)
    fresh = drive(EcnController(policy, CONFIGS[config]), samples[N_BEFORE:],
                  received[N_BEFORE:], timer=False)
    assert_same_commands(out[N_BEFORE:], fresh)


@pytest.mark.parametrize('timer', [False, True], ids=['message', 'timer'])
@pytest.mark.parametrize('slew', [None, 400.0], ids=['no_slew', 'slew'])
def test_step_back_within_max_gap_is_dropped_alike_with_an_output_delay(timer, slew):
    # 30 ms back: the history's rule drops the 4 samples stamped at or before the last one
    samples, received = jump_stream(-30 * MS)
    policy = linear_policy(3)
    plain = drive(EcnController(policy, ControllerConfig(slew_rate_nm_s=slew)),
                  samples, received, timer)
    delayed_ctrl = EcnController(policy, ControllerConfig(output_delay_s=DELAY_S,
                                                          slew_rate_nm_s=slew))
    delayed = drive(delayed_ctrl, samples, received, timer)
    assert delayed_ctrl.history.resets == 0 and delayed_ctrl.history.dropped_out_of_order == 4
    # no zero after the start in either stream
    assert statuses(plain[3:]) == [Status.OK] * (len(plain) - 3)
    assert statuses(delayed[8:]) == [Status.OK] * (len(delayed) - 8)
    # the delayed stream is the plain one in input-stamp time, D later
    by_stamp = {c.stamp_ns: c.torque_nm for c in plain}
    for command in delayed[8:]:
        np.testing.assert_array_equal(command.torque_nm,
                                      by_stamp[command.stamp_ns - int(DELAY_S * 1e9)])


class SignChooser:
    """Names model 'b' while the oldest left hip angle in the window is positive, else 'a'."""

    def __init__(self):
        self.updates = 0
        self.interrupts = 0

    def update(self, features_32):
        self.updates += 1
        return 'b' if features_32[0] > 0 else 'a'

    def interrupt(self):
        self.interrupts += 1


def chooser_controller(config, policies):
    ctrl = EcnController(policies['a'], config, model_name='a')
    chooser = SignChooser()
    ctrl.choose_models_with(chooser, policies)
    return ctrl, chooser


@pytest.mark.parametrize('timer', [False, True], ids=['message', 'timer'])
def test_model_chooser_after_a_backward_jump_alike_with_an_output_delay(timer):
    # the jump lands in the other half stride, so a blended switch starts right at the restart
    samples, received = jump_stream(-2_000 * MS + 500 * MS)
    policies = {'a': linear_policy(4), 'b': linear_policy(5)}
    config = ControllerConfig(switch_blend_s=0.1)
    plain_ctrl, plain_chooser = chooser_controller(config, policies)
    plain = drive(plain_ctrl, samples, received, timer)
    delayed_ctrl, delayed_chooser = chooser_controller(replace(config, output_delay_s=DELAY_S),
                                                       policies)
    delayed = drive(delayed_ctrl, samples, received, timer)
    assert plain_ctrl.model_name == delayed_ctrl.model_name
    assert (delayed_chooser.updates, delayed_chooser.interrupts) == \
        (plain_chooser.updates, plain_chooser.interrupts)
    assert plain_chooser.interrupts >= 1  # the restart interrupted the stride
    n = round(DELAY_S / 0.01)
    after_plain, after_delayed = plain[N_BEFORE:], delayed[N_BEFORE:]
    assert statuses(after_delayed[:3 + n]) == [Status.WARMING_UP] * 3 + [Status.DELAYING] * n
    # after the restart the delayed stream is the plain one, n periods (D) later
    for k in range(3 + n, N_AFTER):
        command, source = after_delayed[k], after_plain[k - n]
        assert (command.status, source.status) == (Status.OK, Status.OK), k
        assert command.stamp_ns == source.stamp_ns + int(DELAY_S * 1e9)
        np.testing.assert_array_equal(command.torque_nm, source.torque_nm, err_msg=f'{k}')


@pytest.mark.parametrize('jump_ns', [0, -2_000 * MS], ids=['start', 'back_2s'])
def test_timer_faster_than_the_input_computes_each_period_once_with_an_output_delay(jump_ns):
    # 200 Hz ticks, 100 Hz input: while the delay line fills, a period is not computed twice
    samples, received = jump_stream(jump_ns if jump_ns else 10 * MS)
    policies = {'a': linear_policy(6), 'b': linear_policy(7)}
    counts = []
    for output_delay_s in (0.0, DELAY_S):
        ctrl, chooser = chooser_controller(ControllerConfig(output_delay_s=output_delay_s),
                                           policies)
        out = drive(ctrl, samples, received, timer=True, ticks_per_sample=2)
        counts.append((chooser.updates, chooser.interrupts))
        if output_delay_s:
            queued = [stamp for stamp, _ in ctrl._delay.items]
            assert len(queued) == len(set(queued)) == 5
            assert Status.DELAYING in statuses(out)
    assert counts[0] == counts[1]


@pytest.mark.parametrize('timer', [False, True], ids=['message', 'timer'])
def test_history_reset_from_outside_also_drops_the_queue(timer):
    # ecn_node resets the history itself on a message it cannot map to the joints
    samples, received = jump_stream(10 * MS)
    policy = linear_policy(8)
    ctrl = EcnController(policy, ControllerConfig(output_delay_s=DELAY_S))
    out = drive(ctrl, samples, received, timer,
                between=(N_BEFORE, lambda c: c.history.reset()))
    fresh = drive(EcnController(policy, ControllerConfig(output_delay_s=DELAY_S)),
                  samples[N_BEFORE:], received[N_BEFORE:], timer)
    assert_same_commands(out[N_BEFORE:], fresh)
