"""The controller step commands bit-identical torques to the recorded reference streams."""

import numpy as np
import pytest

from fixtures.controller_reference import load_reference, run_scenario, SCENARIOS, STATUS_CODES

REFERENCE = load_reference()


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_step_reproduces_recorded_commands_bitwise(name):
    recorded = REFERENCE[name]
    inputs = {k: recorded[k] for k in ('stamp_ns', 'angle_rad', 'velocity_rad_s',
                                       'received_ns', 'tick_ns')}
    now = run_scenario(name, inputs)
    np.testing.assert_array_equal(now['out_status'], recorded['out_status'],
                                  err_msg=f'{name}: statuses differ ({STATUS_CODES})')
    np.testing.assert_array_equal(now['out_stamp_ns'], recorded['out_stamp_ns'])
    # bitwise: the same float64 bit patterns (also tells -0.0 from 0.0)
    same = now['out_torque_nm'].view(np.uint64) == recorded['out_torque_nm'].view(np.uint64)
    worst = np.max(np.abs(now['out_torque_nm'] - recorded['out_torque_nm']))
    assert same.all(), f'{name}: {np.count_nonzero(~same)} torques differ, worst {worst} N*m'


def test_reference_streams_exercise_every_path():
    codes = {s.value: i for i, s in enumerate(STATUS_CODES)}
    seen = set()
    for recorded in REFERENCE.values():
        seen |= {STATUS_CODES[c].value for c in np.unique(recorded['out_status'])}
    assert seen == set(codes)
    clamp = REFERENCE['callable_policy']['out_torque_nm']
    assert np.count_nonzero(np.abs(clamp) == 50.0) > 10  # the clamp acted
    stamps = REFERENCE['jitter_250hz']['stamp_ns']
    assert np.count_nonzero(np.diff(stamps) % 10_000_000) > 100  # interpolated grid points
