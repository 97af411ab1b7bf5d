"""The parameter spec: checks, descriptor fields, and the rendered YAML / markdown."""

import pytest
import yaml

from exo_controller.core.ecn_params import ECN_NODE_SPEC
from exo_controller.core.errors import ConfigError
from exo_controller.core.param_spec import NodeSpec, ParamSpec, yaml_value


def test_numbers_are_range_checked_with_the_package_error():
    spec = ECN_NODE_SPEC['max_torque_nm']
    assert spec.validate(20, ConfigError) == 20.0          # an integer for a double
    with pytest.raises(ConfigError, match=r"'max_torque_nm'.*0 < max_torque_nm <= 200 N\*m"):
        spec.validate(0.0, ConfigError)
    with pytest.raises(ConfigError, match='finite'):
        spec.validate(float('nan'), ConfigError)
    with pytest.raises(ConfigError, match='a number, not str'):
        spec.validate('50', ConfigError)


def test_choices_and_checks():
    with pytest.raises(ConfigError, match="one of 'timer', 'message'"):
        ECN_NODE_SPEC['trigger'].validate('sometimes', ConfigError)
    with pytest.raises(ConfigError, match='4 distinct names'):
        ECN_NODE_SPEC['joint_names'].validate(['a', 'a', 'b', 'c'], ConfigError)
    assert ECN_NODE_SPEC['joint_names'].validate(['a', 'b', 'c', 'd'], ConfigError) == \
        ('a', 'b', 'c', 'd')


def test_node_check_needs_every_value_and_refuses_duplicates():
    with pytest.raises(KeyError, match='no value'):
        ECN_NODE_SPEC.check({'model': 'x'}, ConfigError)
    with pytest.raises(ValueError, match='declared twice'):
        NodeSpec('n', 'p', (ParamSpec('a', 1, 'd'), ParamSpec('a', 2, 'd')))


def test_descriptor_fields_carry_range_and_read_only():
    fields = ECN_NODE_SPEC['delay_s'].descriptor_fields()
    assert fields['floating_point_range'] == (0.0, 1.0) and fields['read_only'] is False
    assert ECN_NODE_SPEC['rate_hz'].descriptor_fields()['read_only'] is True
    assert 'floating_point_range' not in ECN_NODE_SPEC['slew_rate_nm_s'].descriptor_fields()


@pytest.mark.parametrize('value', ['', 'true', 'no', '1.5', 'a b', 'ecn_level', 'a:b', 0.1,
                                   100.0, 3, True, ('x', 'yes')])
def test_yaml_values_read_back_as_written(value):
    back = yaml.safe_load(f'v: {yaml_value(value)}')['v']
    assert back == (list(value) if isinstance(value, tuple) else value)
    assert type(back) is (list if isinstance(value, tuple) else type(value))


def test_yaml_and_markdown_hold_every_parameter():
    text = ECN_NODE_SPEC.yaml_text()
    assert yaml.safe_load(text)['ecn_node']['ros__parameters']['switch_blend_s'] == 0.1
    table = ECN_NODE_SPEC.markdown_table()
    assert all(f'| `{name}` |' in table for name in ECN_NODE_SPEC.names)
