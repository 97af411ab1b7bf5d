"""sim_node's pure parts: exo command mapping by name, rejection, watchdog, settings."""

from __future__ import annotations

import numpy as np
import pytest

from exo_sim.core.errors import ConfigError
from exo_sim.core.walk.node_io import ExoCommandInput, SimNodeConfig
from exo_sim.core.walk.runner import WalkConfig


def test_command_maps_names_to_exo_order_and_clips():
    cmd = ExoCommandInput(watchdog_s=0.1)
    names = ['knee_flexion_r', 'hip_flexion_l', 'extra', 'knee_flexion_l', 'hip_flexion_r']
    assert cmd.update(names, [4.0, 1.0, 99.0, 3.0, 80.0], now_s=1.0)
    np.testing.assert_array_equal(cmd.current(1.05), [1.0, 50.0, 3.0, 4.0])
    np.testing.assert_array_equal(cmd.current(1.2), np.zeros(4))  # stale


@pytest.mark.parametrize('names, efforts', [
    (['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l'], [1.0, 2.0, 3.0]),
    (['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r'], [1.0, 2.0, 3.0]),
    (['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r'],
     [1.0, float('nan'), 3.0, 4.0]),
])
def test_bad_commands_give_zero(names, efforts):
    cmd = ExoCommandInput()
    cmd.update(['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r'],
               [5.0] * 4, 0.0)
    assert not cmd.update(names, efforts, 0.01)
    assert cmd.rejected == 1 and cmd.last_error
    np.testing.assert_array_equal(cmd.current(0.02), np.zeros(4))


def test_node_config_validation():
    cfg = SimNodeConfig(walk=WalkConfig(), real_time_factor=2.0)
    assert cfg.timer_period_s == pytest.approx(0.005)
    with pytest.raises(ConfigError):
        SimNodeConfig(walk=WalkConfig(), real_time_factor=0.0)
    with pytest.raises(ConfigError):
        WalkConfig(speed_mps=5.0)
    with pytest.raises(ConfigError):
        WalkConfig(slope_deg=30.0)


def test_duplicate_joint_name_is_a_bad_command():
    cmd = ExoCommandInput()
    names = ['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r',
             'hip_flexion_l']
    assert not cmd.update(names, [1.0, 2.0, 3.0, 4.0, 30.0], 0.0)
    assert cmd.last_problem == 'duplicate' and 'hip_flexion_l' in cmd.last_error
    np.testing.assert_array_equal(cmd.current(0.01), np.zeros(4))


def _sim_params(**changes):
    from exo_sim.core.walk.node_io import SIM_NODE_SPEC
    return {**SIM_NODE_SPEC.defaults(), **changes}


@pytest.mark.parametrize('changes, words', [
    ({'seed': -1}, "'seed'.*0 <= seed"), ({'seed': 2 ** 40}, "'seed'"),
    ({'slope_deg': float('nan')}, "'slope_deg'.*finite"),
    ({'actuation_delay_s': 1e6}, "'actuation_delay_s'.*<= 1 s"),
    ({'actuation_delay_s': -0.01}, "'actuation_delay_s'"),
    ({'command_watchdog_s': float('inf')}, "'command_watchdog_s'"),
    ({'publish_clock': 'maybe'}, "'publish_clock'"),
])
def test_sim_node_settings_refused_naming_the_parameter(changes, words):
    from exo_sim.core.walk.node_io import sim_node_config
    with pytest.raises(ConfigError, match=words):
        sim_node_config(_sim_params(**changes))


def test_sim_node_settings_defaults():
    from exo_sim.core.sim.anthropometry import MEDIAN_MASS_KG
    from exo_sim.core.walk.node_io import sim_node_config
    cfg = sim_node_config(_sim_params(real_time_factor=2.0))
    assert cfg.publish_clock and cfg.walk.seed == 0 and cfg.walk.actuation_delay_s == 0.025
    assert cfg.walk.mass_kg == MEDIAN_MASS_KG
    assert not sim_node_config(_sim_params(publish_clock=False)).publish_clock  # `:=false`
    assert sim_node_config(_sim_params(publish_clock='True', real_time_factor=1.0)).publish_clock
