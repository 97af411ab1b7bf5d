"""The allocation-free single-sample paths equal the array functions bit for bit."""

import numpy as np
import pytest

from exo_controller.core import features as F
from exo_controller.core.ecn_torch import make_network
from exo_controller.core.history import KinematicsHistory
from exo_controller.core.network import NumpyEcn
from exo_controller.core.safety import clamp_torque, clamp_torque_values

MS = 1_000_000


def bits(x):
    return np.asarray(x, dtype=np.float64).view(np.uint64)


def test_forward_one_is_bitwise_call_and_reuses_its_buffer():
    net = NumpyEcn(make_network(5).state_dict())
    rng = np.random.default_rng(3)
    inputs = rng.uniform(-3.0, 3.0, size=(2000, 33))
    inputs[:, -1] = rng.uniform(0.0, 0.2, size=2000)
    first = net.forward_one(inputs[0])
    kept = first.copy()
    for x in inputs:
        np.testing.assert_array_equal(bits(net.forward_one(x)), bits(net(x)))
    assert net.forward_one(inputs[1]) is first            # one buffer, overwritten
    np.testing.assert_array_equal(bits(kept), bits(net(inputs[0])))
    np.testing.assert_array_equal(bits(net.forward_one(inputs[0])), bits(kept))


@pytest.mark.parametrize('name', ['ecn_level', 'ecn_incline_5', 'ecn_incline_10',
                                  'ecn_decline_5', 'ecn_decline_10'])
def test_forward_one_is_bitwise_call_for_the_shipped_models(name):
    from exo_controller.core.errors import ModelError
    from exo_controller.core.model_io import load_model
    try:
        net = load_model(name).numpy_net
    except ModelError as exc:  # not shipped in this checkout
        pytest.skip(f'{name}: {exc}')
    rng = np.random.default_rng(6)
    inputs = rng.normal(0.0, 1.0, size=(500, 33))
    inputs[:, -1] = 0.025
    for x in inputs:
        np.testing.assert_array_equal(bits(net.forward_one(x)), bits(net(x)))


def test_write_window_is_bitwise_build_features():
    hist = KinematicsHistory()
    rng = np.random.default_rng(4)
    out = F.feature_buffer(0.031)
    assert out[-1] == 0.031 and not out[:-1].any()
    t = 0
    for _ in range(300):
        t += int(rng.integers(2 * MS, 14 * MS))  # interpolated grid points, often several
        hist.push(t, rng.normal(size=4), rng.normal(size=4))
        if hist.ready:
            hist.write_window(out)
            angle, velocity = hist.arrays()
            np.testing.assert_array_equal(bits(out), bits(F.build_features(angle, velocity,
                                                                           0.031)))


def test_joint_values_converts_and_checks_shape():
    assert F.joint_values(np.arange(4, dtype=np.float32)) == [0.0, 1.0, 2.0, 3.0]
    assert F.joint_values(np.arange(4, dtype='>f8')) == [0.0, 1.0, 2.0, 3.0]  # byte order
    assert F.joint_values(np.arange(8.0)[::2]) == [0.0, 2.0, 4.0, 6.0]  # a strided view
    assert all(type(v) is float for v in F.joint_values([1, 2, 3, 4]))
    with pytest.raises(ValueError, match='expected 4 joint values, found shape'):
        F.joint_values(np.zeros(3))


def test_values_in_range_agrees_with_sample_in_range():
    rng = np.random.default_rng(5)
    specials = [np.nan, np.inf, -np.inf, -0.0, 2.6, -1.2, 2.9, -0.5, 40.0, -40.0,
                np.nextafter(2.6, 3.0), np.nextafter(40.0, 41.0)]
    for _ in range(3000):
        angle = rng.uniform(-1.5, 3.2, size=4)
        velocity = rng.uniform(-45.0, 45.0, size=4)
        for arr in (angle, velocity):
            if rng.random() < 0.3:
                arr[rng.integers(4)] = specials[rng.integers(len(specials))]
        assert F.values_in_range(angle.tolist(), velocity.tolist()) == \
            F.sample_in_range(angle, velocity)


def test_clamp_torque_values_is_bitwise_clamp_torque():
    normalized = [0.5, -0.0, 1.2, -1.7, np.nan, np.inf, -np.inf, 1.0, -1.0, 1e-300, 0.0]
    for max_torque in (50.0, 20.0, 1.0, 50):
        expected = clamp_torque(np.array(normalized) * max_torque, max_torque)
        np.testing.assert_array_equal(bits(clamp_torque_values(normalized, max_torque)),
                                      bits(expected))
