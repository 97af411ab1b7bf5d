"""The planar human's foot models: the rigid capsule (default) and the sole with a toe joint."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from exo_sim.core.errors import ConfigError
from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.sim.anthropometry import make_anthropometry
from exo_sim.core.sim.model_builder import build_mjcf, build_model, MTP_FRACTION, ModelOptions
from exo_sim.core.sim.simulator import HumanSim, SimConfig, standing_pose
from exo_sim.core.walk.runner import policy_foot, SimRunner, WalkConfig

BODY = make_anthropometry(1.745, 75.35)


def test_unknown_foot_models_are_refused():
    with pytest.raises(ValueError, match='foot'):
        ModelOptions(foot='flat')
    with pytest.raises(ConfigError, match='foot'):
        SimConfig(foot='flat')


def test_the_toes_split_the_sole_at_the_mtp_joint_and_keep_the_body_mass():
    capsule, toes = build_model(BODY), build_model(BODY, ModelOptions(foot='toes'))
    assert float(np.sum(toes.body_mass)) == pytest.approx(float(np.sum(capsule.body_mass)),
                                                          rel=1e-9)
    assert toes.nq == capsule.nq + 2 and toes.nu == capsule.nu  # two passive joints
    for side in ('l', 'r'):
        joint = toes.joint(f'mtp_{side}')
        assert joint.stiffness[0] > 0 and joint.damping[0] > 0
        assert toes.geom(f'toes_{side}').contype[0] == 2
        # heel and toe tip where the capsule has them; the joint at MTP_FRACTION of the length
        data_c, data_t = mujoco.MjData(capsule), mujoco.MjData(toes)
        mujoco.mj_kinematics(capsule, data_c)
        mujoco.mj_kinematics(toes, data_t)
        for site in (f'heel_{side}', f'toe_{side}'):
            np.testing.assert_allclose(data_t.site(site).xpos, data_c.site(site).xpos,
                                       atol=1e-4)
        heel, tip = data_t.site(f'heel_{side}').xpos[0], data_t.site(f'toe_{side}').xpos[0]
        assert data_t.body(f'toes_{side}').xpos[0] == pytest.approx(
            heel + MTP_FRACTION * (tip - heel), abs=1e-4)


def test_the_capsule_model_is_the_default_and_has_no_toes():
    assert build_mjcf(BODY) == build_mjcf(BODY, ModelOptions(foot='capsule'))
    assert 'mtp_' not in build_mjcf(BODY)


@pytest.mark.parametrize('foot', ['capsule', 'toes'])
def test_standing_on_either_foot_model_carries_the_body_weight(foot):
    sim = HumanSim(SimConfig(foot=foot))
    q, qd = standing_pose()
    sim.reset_to(q, qd)
    grf = np.array([sim.step(q).grf_n for _ in range(100)])[50:]  # after 0.5 s of settling
    weight_n = float(np.sum(sim.model.body_mass)) * 9.81
    assert grf.sum(axis=1).mean() == pytest.approx(weight_n, rel=0.05)
    assert (grf > 0.2 * weight_n).all()  # both feet loaded


def test_toe_contacts_count_in_the_ground_reaction():
    sim = HumanSim(SimConfig(foot='toes'))
    q, qd = standing_pose()
    q[4:] = -0.6  # both ankles plantarflexed: the body stands on its toes
    sim.reset_to(q, qd)
    sim.step(q)
    toe_ids = {sim.model.geom('toes_l').id, sim.model.geom('toes_r').id}
    contacts = [c for c in sim.data.contact[:sim.data.ncon]]
    assert any(c.geom1 in toe_ids or c.geom2 in toe_ids for c in contacts)
    assert sim.step(q).grf_n.sum() > 0.0


def test_walks_take_the_foot_from_the_policy_card():
    policy = WalkPolicy([(np.zeros((6, 23)), np.zeros(6))], activation='tanh',
                        obs_mean=np.zeros(23), obs_var=np.ones(23), clip_obs=10.0)
    assert policy_foot(policy) == 'capsule' and policy_foot(None) == 'capsule'
    policy.card = {'foot_model': 'toes'}
    assert policy_foot(policy) == 'toes'
    runner = SimRunner(WalkConfig(speed_mps=1.2), policy)
    assert runner.env.sim.config.foot == 'toes'
    assert mujoco.mj_name2id(runner.env.sim.model, mujoco.mjtObj.mjOBJ_JOINT, 'mtp_r') >= 0


def test_training_records_the_foot_model():
    from exo_sim.core.hcn.train import TrainConfig
    with pytest.raises(ConfigError, match='foot'):
        TrainConfig(out_dir='x', foot='flat')
    with pytest.raises(ConfigError, match='planar'):
        TrainConfig(out_dir='x', foot='toes', human='myoleg')
    assert TrainConfig(out_dir='x', foot='toes').foot == 'toes'


def test_an_exported_policy_card_names_a_non_default_foot(tmp_path):
    from types import SimpleNamespace
    from stable_baselines3 import PPO
    from exo_sim.core.hcn.env import ExoWalkEnv, TaskRanges
    from exo_sim.core.hcn.policy import load_policy
    from exo_sim.core.hcn.train import export_policy
    env = ExoWalkEnv(TaskRanges(), sim_config=SimConfig(foot='toes'))
    model = PPO('MlpPolicy', env, n_steps=64, batch_size=64, device='cpu',
                policy_kwargs={'net_arch': {'pi': [8], 'vf': [8]}})
    vecnorm = SimpleNamespace(obs_rms=SimpleNamespace(mean=np.zeros(23), var=np.ones(23)),
                              clip_obs=10.0)
    export_policy(model, vecnorm, tmp_path / 'toes', {'training': {'steps': 0}}, foot='toes')
    export_policy(model, vecnorm, tmp_path / 'capsule', {'training': {'steps': 0}})
    assert policy_foot(load_policy(tmp_path / 'toes')) == 'toes'
    assert 'foot_model' not in load_policy(tmp_path / 'capsule').card


def test_a_walk_config_foot_overrides_the_policys():
    runner = SimRunner(WalkConfig(speed_mps=1.2, foot='toes'), None)
    assert runner.env.sim.config.foot == 'toes'
    assert SimRunner(WalkConfig(speed_mps=1.2), None).env.sim.config.foot == 'capsule'
    with pytest.raises(ConfigError, match='foot'):
        WalkConfig(foot='flat')


def test_ecn_training_episodes_carry_the_foot():
    from exo_sim.core.ecn.dataset import draw_episode_specs
    from exo_sim.core.ecn.training import TrainEcnConfig
    specs = draw_episode_specs(3, slope_deg=0.0, duration_s=1.0, seed=0, foot='toes')
    assert {s.foot for s in specs} == {'toes'}
    plain = draw_episode_specs(3, slope_deg=0.0, duration_s=1.0, seed=0)
    assert [s.speed_mps for s in plain] == [s.speed_mps for s in specs]  # nothing else moves
    assert TrainEcnConfig(terrain='level', out_dir='x', foot='toes').distill_config().foot \
        == 'toes'
    with pytest.raises(ConfigError, match='foot'):
        TrainEcnConfig(terrain='level', out_dir='x', foot='flat')


def test_the_sim_table_walks_with_the_foot_the_ecn_was_trained_with(tmp_path):
    from exo_controller.core.ecn_torch import make_network
    from exo_controller.core.model_io import save_model
    from exo_sim.core.ecn.sim_table import walk_pair_files
    models = tmp_path / 'models'
    save_model(models / 'ecn_level', make_network(3), name='ecn_level', terrain='level',
               training={'command': 'pytest', 'foot': 'toes'})
    none, _, with_ecn, _ = walk_pair_files(tmp_path / 'out', models, 'level', 1.2, 1.0, None)
    assert none['foot'] == with_ecn['foot'] == 'toes'


def test_the_student_input_noise_is_its_own_setting():
    from exo_sim.core.ecn.training import TrainEcnConfig
    assert TrainEcnConfig(terrain='level', out_dir='x').distill_config().input_noise == 2.0
    cfg = TrainEcnConfig(terrain='level', out_dir='x', distill_input_noise=0.0)
    assert cfg.distill_config().input_noise == 0.0 and cfg.input_noise == 2.0
    with pytest.raises(ConfigError, match='distill_input_noise'):
        TrainEcnConfig(terrain='level', out_dir='x', distill_input_noise=3.0)
