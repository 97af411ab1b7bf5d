"""Batch ECN inference equals the per-sample controller; torque delays are shifts."""

import numpy as np
import pytest
import torch

from exo_controller.core.controller import ControllerConfig, EcnController, JointSample
from exo_controller.core.features import (DEFAULT_DELAY_S, SAMPLE_PERIOD_NS,
                                          build_feature_windows)
from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import load_model, save_model

from exo_eval.core import inference
from exo_eval.core.synthetic import synthetic_trial


@pytest.fixture(scope='module')
def model(tmp_path_factory):
    folder = tmp_path_factory.mktemp('models') / 'ecn_level'
    save_model(folder, make_network(11), name='ecn_level', terrain='level',
               training={'command': 'test'})
    return load_model(folder)


def controller_torques(model, angle, velocity):
    ctrl = EcnController(model.numpy_net, ControllerConfig(max_torque_nm=model.max_torque_nm))
    out = []
    for i in range(angle.shape[0]):
        cmd = ctrl.step(JointSample(i * SAMPLE_PERIOD_NS, angle[i], velocity[i]))
        out.append(cmd.torque_nm)
    return np.array(out)


def test_batch_equals_controller_step(model):
    trial = synthetic_trial(speed_mps=1.8, duration_s=4.0, seed=2)
    batch = inference.predict_torque_nm(model, trial)
    ref = controller_torques(model, trial.angle_rad, trial.velocity_rad_s)
    assert batch.shape == (400, 4)
    np.testing.assert_allclose(batch[3:], ref[3:], rtol=0, atol=1e-9)
    assert np.all(np.isnan(batch[:3]))            # no full history: no command
    assert np.all(np.abs(batch[3:]) > 0)          # a real network output, not zeros
    exact = inference.predict_torque_nm(model, trial, warmup_fill=0.0)
    np.testing.assert_allclose(exact, ref, rtol=0, atol=1e-9)  # controller warms up with 0


def test_bad_samples_zero_like_the_controller(model):
    trial = synthetic_trial(speed_mps=1.2, duration_s=2.0, seed=4)
    angle = trial.angle_rad.copy()
    velocity = trial.velocity_rad_s.copy()
    angle[50, 2] = np.nan          # non-finite
    angle[120, 0] = 3.0            # hip beyond its plausible range
    velocity[150, 3] = 60.0        # too fast
    batch = inference.predict_torque_nm_arrays(model, angle, velocity, warmup_fill=0.0)
    ref = controller_torques(model, angle, velocity)
    np.testing.assert_allclose(batch, ref, rtol=0, atol=1e-9)
    for bad in (50, 120, 150):
        assert np.all(batch[bad:bad + 4] == 0) and np.any(batch[bad + 4] != 0)
    assert np.all(np.isfinite(batch))


def test_network_delay_input_and_clamp(model):
    trial = synthetic_trial(duration_s=1.0, seed=5)
    default = inference.predict_torque_nm(model, trial)
    feats = build_feature_windows(trial.angle_rad, trial.velocity_rad_s, DEFAULT_DELAY_S)
    with torch.no_grad():
        direct = model.network(torch.from_numpy(feats)).numpy() * model.max_torque_nm
    np.testing.assert_allclose(default[3:], direct[3:], atol=1e-12)
    other = inference.predict_torque_nm(model, trial, delay_s=0.2)
    assert not np.allclose(other[3:], default[3:])  # the 33rd input reaches the network
    assert np.all(np.abs(default[3:]) <= model.max_torque_nm)


def test_torque_delay_is_a_shift():
    torque = np.arange(40, dtype=float).reshape(10, 4)
    out = inference.delay_torque(torque, 0.03)
    assert np.all(np.isnan(out[:3]))
    np.testing.assert_array_equal(out[3:], torque[:7])
    np.testing.assert_array_equal(inference.delay_torque(torque, 0.0), torque)
    assert np.all(np.isnan(inference.delay_torque(torque, 0.5)))
    assert inference.delay_samples(0.05) == 5 and inference.delay_samples(0.15) == 15
    with pytest.raises(ValueError):
        inference.delay_samples(-0.01)


def test_forward_is_numpy_ecn_bit_for_bit_and_torch_to_rounding(model):
    trial = synthetic_trial('S02', 1.8, duration_s=3.0, seed=5)
    features = build_feature_windows(trial.angle_rad, trial.velocity_rad_s, DEFAULT_DELAY_S)
    fast = inference.forward_normalized(model.numpy_net, features)
    np.testing.assert_array_equal(fast, model.numpy_net(features))
    with torch.no_grad():
        module = model.network(torch.from_numpy(features)).numpy()
    np.testing.assert_allclose(fast, module, rtol=0, atol=1e-13)
    assert np.any(fast != 0) and np.all(np.abs(fast) < 1)


def test_predict_equals_the_plain_numpy_pipeline(model):
    """NumpyEcn call, clamp, zeroed bad windows, warm-up fill: the same bits."""
    from exo_controller.core.features import HISTORY_LEN, sample_in_range
    from exo_controller.core.safety import clamp_torque
    trial = synthetic_trial('S03', 1.2, duration_s=2.0, seed=6)
    angle, velocity = trial.angle_rad.copy(), trial.velocity_rad_s.copy()
    angle[40, 1] = np.inf
    velocity[90, 2] = -45.0
    ok = np.array([sample_in_range(a, v) for a, v in zip(angle, velocity)])
    features = build_feature_windows(np.where(ok[:, None], angle, 0.0),
                                     np.where(ok[:, None], velocity, 0.0), DEFAULT_DELAY_S)
    expected = clamp_torque(model.numpy_net(features) * model.max_torque_nm,
                            model.max_torque_nm)
    for bad in np.flatnonzero(~ok):
        expected[bad:bad + HISTORY_LEN] = 0.0
    expected[:HISTORY_LEN - 1] = np.nan
    np.testing.assert_array_equal(inference.samples_in_range(angle, velocity), ok)
    np.testing.assert_array_equal(inference.predict_torque_nm_arrays(model, angle, velocity),
                                  expected)


def test_blas_threads_are_limited_and_restored():
    from exo_eval.core import blas_threads
    with blas_threads.limited(1):
        inside = [get() for get, _ in blas_threads._controls]
    after = [get() for get, _ in blas_threads._controls]
    assert inside and all(n == 1 for n in inside)  # numpy's OpenBLAS was found
    with blas_threads.limited(2):
        assert [get() for get, _ in blas_threads._controls] == [2] * len(after)
    assert [get() for get, _ in blas_threads._controls] == after
