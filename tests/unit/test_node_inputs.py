"""Pure helpers of the nodes' inputs: parameter types, joint-name mapping, problem logging."""

import math

import numpy as np
import pytest

from exo_controller.core.errors import ConfigError
from exo_controller.core.features import JOINT_NAMES
from exo_controller.core.joint_map import JointMapper
from exo_controller.core.node_config import ecn_node_config
from exo_controller.core.parameters import coerce_parameter, unknown_parameter_warnings
from exo_controller.core.problem_log import ProblemLog
from exo_controller.core.ecn_params import ECN_NODE_SPEC


@pytest.mark.parametrize('value, default, expected', [
    (100, 100.0, 100.0), (1, 1.2, 1.0), (2.5, 1.0, 2.5), (True, False, True), (3, 0, 3),
    ('x', '', 'x'), (['a', 'b'], ['c'], ['a', 'b']), ((), ['c'], []),
])
def test_coerce_accepts_ints_for_doubles(value, default, expected):
    got = coerce_parameter('p', value, default, ConfigError)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize('value, default, words', [
    (True, 1.0, 'a number'), ('fast', 1.0, 'a number'), (1.5, 0, 'an integer'),
    (1, True, 'true or false'), (3, '', 'a string'), ([1, 2], ['a'], 'list of strings'),
])
def test_coerce_refuses_other_types_naming_the_parameter(value, default, words):
    with pytest.raises(ConfigError, match=f"'p'.*{words}"):
        coerce_parameter('p', value, default, ConfigError)


def test_unknown_parameters_are_named_with_a_hint():
    lines = unknown_parameter_warnings('ecn_node', ['watchdg_s', 'rate_hz', 'zzz'],
                                       ['watchdog_s', 'rate_hz'])
    assert lines == ["parameter 'watchdg_s' is not a parameter of ecn_node, ignored; did you "
                     "mean 'watchdog_s'?",
                     "parameter 'zzz' is not a parameter of ecn_node, ignored"]


def _ecn_params(**changes):
    return {**ECN_NODE_SPEC.defaults(), **changes}


@pytest.mark.parametrize('slew', [-1.0, math.nan, math.inf])
def test_negative_or_non_finite_slew_rate_is_refused(slew):
    with pytest.raises(ConfigError, match="'slew_rate_nm_s'.*>= 0"):
        ecn_node_config(_ecn_params(slew_rate_nm_s=slew))


def test_zero_slew_rate_turns_the_limit_off():
    assert ecn_node_config(_ecn_params(slew_rate_nm_s=0.0)).controller.slew_rate_nm_s is None
    assert ecn_node_config(_ecn_params(slew_rate_nm_s=20.0)).controller.slew_rate_nm_s == 20.0


def test_joint_mapper_rejects_duplicate_names():
    mapper = JointMapper()
    names = list(JOINT_NAMES) + ['knee_flexion_r']
    assert mapper.select(names, [1.0, 2.0, 3.0, 4.0, 5.0]) is None
    key, text = mapper.problem(names, 'joint_states', positions=5, velocities=5)
    assert key == ('duplicate', ('knee_flexion_r',))
    assert "['knee_flexion_r'] more than once" in text
    # an unrelated name twice is malformed too
    assert mapper.select(list(JOINT_NAMES) + ['a', 'a'], [0.0] * 6) is None
    assert mapper.problem(JOINT_NAMES, 'joint_states', positions=4, velocities=4) is None


def test_joint_mapper_problem_kinds_and_short_text():
    mapper = JointMapper()
    key, text = mapper.problem(JOINT_NAMES[:3], 'joint_states', positions=3, velocities=3)
    assert key == ('missing', ('knee_flexion_r',)) and 'lacks' in text
    key, text = mapper.problem(JOINT_NAMES, 'joint_states', positions=4, velocities=2)
    assert key == ('lengths', 4, 4, 2) and '4 positions and 2 velocities' in text
    many = [f'j{k}' for k in range(1000)]
    assert len(mapper.problem(many, 'joint_states', positions=0, velocities=0)[1]) < 300


def test_joint_mapper_cache_is_bounded():
    mapper = JointMapper(max_cached=16)
    for k in range(5000):
        names = [f'extra_{k}'] + list(JOINT_NAMES)
        np.testing.assert_array_equal(mapper.select(names, [9.0, 1.0, 2.0, 3.0, 4.0]),
                                      [1.0, 2.0, 3.0, 4.0])
    assert len(mapper._cache) == 16


def test_problem_log_once_per_problem_and_rate_limited():
    log = ProblemLog(max_problems=4, burst=2, lines_per_s=1.0, relog_after_s=60.0)
    assert log.report('a', 0.0) == 0
    assert log.report('b', 0.1) == 0               # distinct problems together: both logged
    assert log.report('a', 5.0) is None            # the same problem: logged once
    logged = [log.report(('new', k), 5.0 + k * 0.0005) for k in range(1000)]
    assert logged.count(None) == 998               # a flood of new problems: the burst only
    assert log.report('c', 6.6) == 998             # the next line says how many were held back
    assert len(log) == 4                           # memory stays bounded
    assert log.report('c', 30.0) is None
    assert log.report('c', 70.0) == 0              # a reminder after relog_after_s


def test_problem_log_sustained_rate():
    log = ProblemLog(burst=5, lines_per_s=1.0)
    lines = sum(log.report(k, k * 0.001) is not None for k in range(10_000))  # 10 s of floods
    assert 5 <= lines <= 5 + 10 + 1


def test_delay_table_sets_the_output_delay_of_the_condition(tmp_path):
    import json
    table = tmp_path / 'delay_table.json'
    table.write_text(json.dumps({'format_version': 1, 'criterion': 'net_power',
                                 'conditions': {'level_1.2': {'output_delay_s': 0.12},
                                                'incline_5': {'output_delay_s': 7.0}}}))
    cfg = ecn_node_config(_ecn_params(delay_table=str(table), condition='level_1.2',
                                      output_delay_s=0.05))
    assert cfg.controller.output_delay_s == pytest.approx(0.12)
    assert ecn_node_config(_ecn_params(output_delay_s=0.05)).controller.output_delay_s == 0.05
    with pytest.raises(ConfigError, match=r"'condition'.*level_1\.2"):
        ecn_node_config(_ecn_params(delay_table=str(table), condition='decline_5'))
    with pytest.raises(ConfigError, match="'condition'"):
        ecn_node_config(_ecn_params(delay_table=str(table)))
    with pytest.raises(ConfigError, match='0..1 s'):
        ecn_node_config(_ecn_params(delay_table=str(table), condition='incline_5'))
    with pytest.raises(ConfigError, match='readable'):
        ecn_node_config(_ecn_params(delay_table=str(tmp_path / 'none.json'),
                                    condition='level_1.2'))
    (tmp_path / 'other.json').write_text('{"format_version": 7}')
    with pytest.raises(ConfigError, match='tune-delay'):
        ecn_node_config(_ecn_params(delay_table=str(tmp_path / 'other.json'),
                                    condition='level_1.2'))
