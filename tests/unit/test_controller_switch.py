"""EcnController.reconfigure: a model switch through the controller, history kept."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exo_controller.core.controller import ControllerConfig, EcnController, JointSample
from exo_controller.core.errors import ConfigError
from exo_controller.core.features import build_feature_windows
from exo_controller.core.model_io import load_model
from exo_controller.core.model_switch import blend_sequences, TorqueSource
from helpers.kinematics import schwartz_kinematics

PERIOD_S = 0.01


@pytest.fixture(scope='module')
def gait():
    """(32-feature kinematic windows (N, 32), sources by name) on 5 s of normative gait."""
    _, angle, velocity = schwartz_kinematics(5.0)
    kin = build_feature_windows(angle, velocity, 0.025)[:, :-1]
    sources = {name: TorqueSource(name, load_model(name).numpy_net, 0.025, 50.0)
               for name in ('ecn_level', 'ecn_incline_5')}
    return kin, sources


def _per_period_excess(out, old, new):
    """Largest amount (N*m) by which |d out| exceeds max(|d old|, |d new|), any joint."""
    bound = np.maximum(np.abs(np.diff(old, axis=0)), np.abs(np.diff(new, axis=0)))
    return float((np.abs(np.diff(out, axis=0)) - bound).max())


def test_controller_switch_keeps_history_and_ends_on_the_new_model(gait):
    _, angle, velocity = schwartz_kinematics(5.0)
    kin, sources = gait
    level, incline = (load_model(n).numpy_net for n in ('ecn_level', 'ecn_incline_5'))
    config = ControllerConfig()
    ctrl = EcnController(level, config, model_name='ecn_level')
    out = []
    for k in range(len(angle)):
        if k == 150:
            ctrl.reconfigure(replace(config), incline, 'ecn_incline_5')
            assert ctrl.model_name == 'ecn_incline_5'
        out.append(ctrl.step(JointSample(k * 10_000_000, angle[k], velocity[k])).torque_nm)
    out = np.array(out)
    old = sources['ecn_level'].torque_nm(kin)
    new = sources['ecn_incline_5'].torque_nm(kin)
    np.testing.assert_allclose(out[3:150], old[3:150], rtol=0, atol=1e-9)
    np.testing.assert_allclose(out[150:], blend_sequences(old[150:], new[150:], PERIOD_S, 0.1),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(out[200:], new[200:], rtol=0, atol=1e-6)
    assert _per_period_excess(out[150:], old[150:], new[150:]) <= 1e-9
    assert ctrl.switch.switches == 1 and not ctrl.switch.blending


def test_controller_delay_change_is_a_blended_switch_and_max_gap_is_fixed(gait):
    ctrl = EcnController(load_model('ecn_level').numpy_net, ControllerConfig())
    ctrl.reconfigure(replace(ctrl.config, slew_rate_nm_s=100.0))
    assert not ctrl.switch.pending                  # the torque source is unchanged
    ctrl.reconfigure(replace(ctrl.config, delay_s=0.05))
    assert ctrl.switch.pending and ctrl.switch.target.delay_s == 0.05
    with pytest.raises(ConfigError, match='max_gap_s'):
        ctrl.reconfigure(replace(ctrl.config, max_gap_s=0.2))
