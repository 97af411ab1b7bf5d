"""The ``human`` choice (planar | myoleg): walk-table, sim_node's parameter, train-ecn refusal."""

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from exo_sim.core.errors import ConfigError
from exo_sim.core.walk.node_io import HUMAN_MODELS, SIM_NODE_SPEC, sim_node_config

MCN = Path(__file__).resolve().parents[2] / 'models' / 'mcn_myoleg'
needs_myoleg = pytest.mark.skipif(
    not (MCN / 'model_card.json').is_file(), reason='no MyoLeg MCN')


def _params(**changes):
    return {**{p.name: p.default for p in SIM_NODE_SPEC.params}, **changes}


def test_sim_node_human_parameter_is_checked():
    assert HUMAN_MODELS == ('planar', 'myoleg')
    assert sim_node_config(_params()).human == 'planar'
    cfg = sim_node_config(_params(human='myoleg', mcn='/some/mcn'))
    assert cfg.human == 'myoleg' and cfg.mcn == '/some/mcn'
    with pytest.raises(ConfigError, match="parameter 'human'.*found 'opensim'"):
        sim_node_config(_params(human='opensim'))


def _run_cli(module, argv):
    parser = argparse.ArgumentParser(prog='exo-sim')
    module.add_parser(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_train_ecn_refuses_the_myoleg_human(tmp_path, capsys):
    from exo_sim import cli_train_ecn
    code = _run_cli(cli_train_ecn, ['train-ecn', '--terrain', 'level', '--human', 'myoleg',
                                    '--out', str(tmp_path / 'ecn'), '--workers', '1'])
    assert code == 2
    assert '--human myoleg cannot train an ECN yet' in capsys.readouterr().err
    assert not (tmp_path / 'ecn').exists()


def test_walk_table_refuses_a_missing_mcn(tmp_path, capsys):
    pytest.importorskip('myo_sim')
    from exo_sim import cli_walk
    code = _run_cli(cli_walk, ['walk-table', '--human', 'myoleg', '--mcn',
                               str(tmp_path / 'none'), '--duration', '0.1', '--speeds', '1.2',
                               '--slopes', '0', '--workers', '1', '--out', str(tmp_path / 't')])
    assert code == 2
    assert 'cannot load the MyoLeg MCN' in capsys.readouterr().err


@needs_myoleg
def test_walk_table_walks_the_myoleg_human(tmp_path):
    pytest.importorskip('myo_sim')
    from exo_sim import cli_walk
    out = tmp_path / 'table'
    assert _run_cli(cli_walk, ['walk-table', '--human', 'myoleg', '--duration', '0.2',
                               '--speeds', '1.2', '--slopes', '0', '--workers', '1',
                               '--out', str(out)]) == 0
    table = json.loads((out / 'table.json').read_text())
    assert table['human_model'] == 'myoleg' and table['policy'].endswith('human_policy_myoleg')
    rows = table['rows']
    assert [r['body'] for r in rows] == ['small', 'median', 'large']
    for r in rows:
        assert r['human_model'] == 'myoleg'
        assert r['time_walked_s'] == pytest.approx(0.2) and not r['fell']
        assert 0.0 < r['effort_activation_sq_mean'] < 80.0
    # the bodies differ, so their walks do
    assert len({r['effort_activation_sq_mean'] for r in rows}) == 3


@needs_myoleg
def test_sim_node_steps_the_myoleg_human():
    pytest.importorskip('myo_sim')
    rclpy = pytest.importorskip('rclpy')
    from rclpy.parameter import Parameter
    from exo_sim.core.mcn.myoleg_walk import MyoLegRunner
    from exo_sim.ros.sim_node import SimNode
    rclpy.init()
    try:
        node = SimNode(parameter_overrides=[Parameter('human', value='myoleg')])
        try:
            assert isinstance(node.runner, MyoLegRunner)
            assert node.runner.muscle_count == 80
            got = []
            node.joint_pub.publish = got.append
            for _ in range(5):
                node._on_timer()
            assert len(got) == 5 and list(got[-1].name)[0] == 'hip_flexion_l'
            assert np.isfinite(got[-1].position).all()
            assert node.runner.time_s == pytest.approx(0.05)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()
