"""ModelSwitch.begin_steady_period: the source alone when nothing is pending or blending."""

import numpy as np

from exo_controller.core.model_switch import ModelSwitch, TorqueSource


def _source(name, value):
    return TorqueSource(name, lambda x: np.full(np.shape(x)[:-1] + (4,), value), 0.025, 10.0)


def test_steady_period_only_without_pending_or_blending_switch():
    first, second = _source('a', 0.1), _source('b', 0.5)
    switch = ModelSwitch(first, 0.01, 0.05)
    assert switch.begin_steady_period() is first        # also marks a torque period
    switch.request(second)
    assert switch.begin_steady_period() is None and switch.pending  # left for torque_nm
    kin = np.zeros(32)
    switch.torque_nm(kin)
    assert switch.blending                               # blended: the period had a torque
    assert switch.begin_steady_period() is None
    for _ in range(10):
        switch.torque_nm(kin + np.arange(32) * 0.01)
    switch.finish()
    assert switch.begin_steady_period() is second and switch.source is second


def test_request_after_a_zero_period_switches_at_once():
    first, second = _source('a', 0.1), _source('b', 0.5)
    switch = ModelSwitch(first, 0.01, 0.05)
    switch.begin_steady_period()
    switch.finish()                                      # a zero output
    switch.request(second)
    switch.torque_nm(np.zeros(32))
    assert not switch.blending and switch.source is second
