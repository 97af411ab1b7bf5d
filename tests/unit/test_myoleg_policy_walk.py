"""The trained MyoLeg policy in the walks: ``exo-sim walk`` / ``walk-table --human myoleg``.

The walk's runner must give the policy the observation it was trained on, so a walk with the
committed policy repeats the training environment's episode step for step; by default the
walks use ``models/human_policy_myoleg``, ``--policy none`` walks the controller alone.
"""

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('myo_sim')

from exo_sim import cli_walk  # noqa: E402
from exo_sim.core.mcn.myoleg_policy import resolve_myoleg_policy  # noqa: E402
from exo_sim.core.walk.runner import WalkConfig  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
MCN = ROOT / 'models' / 'mcn_myoleg'
POLICY = ROOT / 'models' / 'human_policy_myoleg'
needs_models = pytest.mark.skipif(
    not ((MCN / 'model_card.json').is_file() and (POLICY / 'policy_card.json').is_file()),
    reason='no MyoLeg MCN or policy')


def _run(argv):
    parser = argparse.ArgumentParser(prog='exo-sim')
    cli_walk.add_parser(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture(scope='module')
def mcn():
    from exo_sim.core.mcn.myoleg_mcn import load_myoleg_mcn
    return load_myoleg_mcn(MCN)


def test_resolve_defaults_to_the_committed_policy_and_none_is_the_controller():
    if not (POLICY / 'policy_card.json').is_file():
        pytest.skip('no MyoLeg policy')
    policy = resolve_myoleg_policy('')
    assert Path(policy.card['path']) == POLICY
    assert resolve_myoleg_policy('none') is None
    assert resolve_myoleg_policy(policy) is policy


def test_a_planar_policy_is_refused_for_the_myoleg_human():
    planar = ROOT / 'models' / 'human_policy'
    if not (planar / 'policy_card.json').is_file():
        pytest.skip('no planar policy')
    from exo_sim.core.errors import PolicyFileError
    with pytest.raises(PolicyFileError):
        resolve_myoleg_policy(planar)


@needs_models
def test_the_walk_repeats_the_training_environment_step_for_step(mcn):
    from exo_sim.core.hcn.myoleg_env import MyoLegWalkEnv, NO_ASSISTANCE
    from exo_sim.core.mcn.myoleg_walk import MyoLegRunner
    policy = resolve_myoleg_policy('')
    env = MyoLegWalkEnv(assistance=NO_ASSISTANCE, mcn=mcn)
    obs, _ = env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': 0.0,
                                        'height_m': 1.745, 'mass_kg': 75.35})
    runner = MyoLegRunner(WalkConfig(speed_mps=1.2, height_m=1.745, mass_kg=75.35), mcn,
                          policy=policy)
    for _ in range(60):
        obs, _, fell, _, _ = env.step(policy(obs))
        rec = runner.step()
        np.testing.assert_array_equal(rec.angle_rad, env.sim.body.joint_angles(env.sim.data))
        assert rec.fell == fell
    assert np.any(runner.controller.residual_nm != 0.0)  # the policy acted


@needs_models
def test_walk_uses_the_trained_policy_by_default_and_none_walks_the_controller(tmp_path):
    # docs/musculoskeletal.md: the controller alone falls at 0.90 s (1.2 m/s, median body),
    # with the committed policy the walk goes on past 1.2 s
    out = {}
    for name, extra in (('policy', []), ('none', ['--policy', 'none'])):
        assert _run(['walk', '--human', 'myoleg', '--speed', '1.2', '--duration', '1.2',
                     *extra, '--out', str(tmp_path / name)]) == 0
        out[name] = json.loads((tmp_path / name / 'summary.json').read_text())
    assert Path(out['policy']['policy']) == POLICY
    assert out['policy']['human_controller'].startswith('PPO residual policy')
    assert not out['policy']['fell'] and out['policy']['time_walked_s'] == pytest.approx(1.2)
    assert out['none']['policy'] is None
    assert out['none']['human_controller'].endswith('(no policy)')
    assert out['none']['fell'] and out['none']['time_walked_s'] < 1.0


@needs_models
def test_walk_table_uses_the_trained_policy_by_default(tmp_path):
    rows = {}
    for name, extra in (('policy', []), ('none', ['--policy', 'none'])):
        assert _run(['walk-table', '--human', 'myoleg', '--duration', '1.2', '--speeds', '1.2',
                     '--slopes', '0', '--workers', '1', *extra,
                     '--out', str(tmp_path / name)]) == 0
        table = json.loads((tmp_path / name / 'table.json').read_text())
        rows[name] = {r['body']: r for r in table['rows']}
        if name == 'policy':
            assert Path(table['policy']) == POLICY
            assert table['human_controller'].startswith('PPO residual policy')
        else:
            assert table['policy'] is None
    # the controller alone falls before 1.2 s for every body; the policy walks longer
    for body in ('small', 'median', 'large'):
        assert rows['none'][body]['fell']
        assert rows['policy'][body]['time_walked_s'] > rows['none'][body]['time_walked_s']


def test_sim_node_walks_the_myoleg_policy_unless_told_none():
    if not ((MCN / 'model_card.json').is_file() and (POLICY / 'policy_card.json').is_file()):
        pytest.skip('no MyoLeg MCN or policy')
    rclpy = pytest.importorskip('rclpy')
    from rclpy.parameter import Parameter
    from exo_sim.ros.sim_node import SimNode
    rclpy.init()
    try:
        for value, expect in (('', POLICY), ('none', None)):
            node = SimNode(parameter_overrides=[Parameter('human', value='myoleg'),
                                                Parameter('policy', value=value)])
            try:
                policy = node.runner.policy
                assert (None if policy is None else Path(policy.card['path'])) == expect
                node.joint_pub.publish = lambda msg: None
                for _ in range(3):
                    node._on_timer()
                assert node.runner.time_s == pytest.approx(0.03)
            finally:
                node.destroy_node()
    finally:
        rclpy.shutdown()
