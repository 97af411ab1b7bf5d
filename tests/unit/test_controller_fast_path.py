"""The step's common-case path commands exactly what the general path commands."""

from dataclasses import replace

import numpy as np
import pytest

from fixtures.controller_reference import make_inputs, make_policy
from exo_controller.core.controller import (ControllerConfig, EcnController, JointSample,
                                            Status, TorqueCommand)
from exo_controller.core.ecn_torch import make_network
from exo_controller.core.network import NumpyEcn

MS = 1_000_000


class GeneralOnly(EcnController):
    """An EcnController that never takes the common-case path (the reference here)."""

    def _derive_settings(self) -> None:
        super()._derive_settings()
        self._direct = False


def _drive(ctrl, inputs, events=(), timer=False):
    """Feed ``inputs``; ``events`` = {sample index: callable(ctrl)} run before that sample."""
    events = dict(events)
    out = []
    for k, (s, a, v, r) in enumerate(zip(inputs['stamp_ns'], inputs['angle_rad'],
                                         inputs['velocity_rad_s'], inputs['received_ns'])):
        if k in events:
            events[k](ctrl)
        sample = JointSample(int(s), a, v)
        if timer:
            ctrl.push(sample, int(r))
            out.append(ctrl.command_at(int(r) + 3 * MS))
        else:
            out.append(ctrl.step(sample, int(r)))
    return out


def _assert_same(fast, general):
    assert len(fast) == len(general)
    for k, (f, g) in enumerate(zip(fast, general)):
        assert f.status is g.status, k
        assert f.stamp_ns == g.stamp_ns and type(f.stamp_ns) is int, k
        assert f.torque_nm.dtype == np.float64 and f.torque_nm.shape == (4,)
        np.testing.assert_array_equal(f.torque_nm.view(np.uint64), g.torque_nm.view(np.uint64),
                                      err_msg=f'command {k}')


@pytest.mark.parametrize('name', ['grid_100hz', 'jitter_250hz', 'faults'])
@pytest.mark.parametrize('timer', [False, True])
def test_common_path_equals_general_path_bitwise(name, timer):
    inputs = make_inputs(name)
    fast = _drive(EcnController(make_policy('numpy_ecn')), inputs, timer=timer)
    general = _drive(GeneralOnly(make_policy('numpy_ecn')), inputs, timer=timer)
    _assert_same(fast, general)
    assert sum(c.status is Status.OK for c in fast) > len(fast) // 2


def test_common_path_equals_general_path_across_reconfiguration():
    inputs = make_inputs('faults')
    other = NumpyEcn(make_network(3).state_dict())
    base = ControllerConfig(switch_blend_s=0.2)

    def change(**kwargs):
        return lambda ctrl: ctrl.reconfigure(replace(base, **kwargs))

    events = {
        30: change(delay_s=0.05),                         # a blend: the general path runs
        60: lambda ctrl: ctrl.reconfigure(base, other, 'other'),
        90: change(output_delay_s=0.03),                  # queued commands
        120: change(),                                    # no delay, items still queued
        150: change(slew_rate_nm_s=200.0),
        180: change(max_torque_nm=5.0),                   # the clamp acts
        420: change(),
    }
    fast = _drive(EcnController(make_policy('numpy_ecn'), base), inputs, events)
    general = _drive(GeneralOnly(make_policy('numpy_ecn'), base), inputs, events)
    _assert_same(fast, general)


def test_plain_callable_policy_and_clamp_on_the_common_path():
    inputs = make_inputs('grid_100hz')
    policy = make_policy('sum_of_two')  # leaves [-1, 1]
    fast = _drive(EcnController(policy), inputs)
    _assert_same(fast, _drive(GeneralOnly(policy), inputs))
    torques = np.array([c.torque_nm for c in fast])
    assert np.count_nonzero(np.abs(torques) == 50.0) > 10


def test_each_command_owns_its_torque_array():
    net = NumpyEcn(make_network(7).state_dict())
    ctrl = EcnController(net)
    inputs = make_inputs('grid_100hz')
    commands = _drive(ctrl, {k: v[:8] for k, v in inputs.items()})
    kept = [c.torque_nm.copy() for c in commands]
    commands[-1].torque_nm[:] = 99.0                      # a caller scribbles on one
    repeat = ctrl.step(JointSample(int(inputs['stamp_ns'][7]), inputs['angle_rad'][7],
                                   inputs['velocity_rad_s'][7]), int(inputs['received_ns'][7]))
    np.testing.assert_array_equal(repeat.torque_nm, kept[-1])  # the repeat is unaffected
    assert repeat.torque_nm is not commands[-1].torque_nm
    for c, k in zip(commands[:-1], kept[:-1]):
        np.testing.assert_array_equal(c.torque_nm, k)
    assert len({id(c.torque_nm) for c in commands}) == len(commands)


def test_commands_and_samples_are_named_tuples():
    cmd = TorqueCommand(5, np.zeros(4), Status.OK)
    assert (cmd.stamp_ns, cmd.status) == (5, Status.OK)
    with pytest.raises(AttributeError):
        cmd.stamp_ns = 6
    sample = JointSample(stamp_ns=1, angle_rad=np.zeros(4), velocity_rad_s=np.ones(4))
    assert sample.velocity_rad_s[0] == 1.0
