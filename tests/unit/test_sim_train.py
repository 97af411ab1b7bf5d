"""HCN training: CLI smoke run (checkpoint, log, export) and export == SB3 deterministic actor."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from exo_sim.cli import main
from exo_sim.core.hcn.env import ExoWalkEnv
from exo_sim.core.errors import ConfigError, PolicyFileError
from exo_sim.core.hcn.policy import CARD_FILE, load_policy
from exo_sim.core.hcn.train import assist_for, export_policy, ranges_for, stage_for, TrainConfig


def test_smoke_training_writes_log_checkpoint_and_policy(tmp_path):
    out = tmp_path / 'hcn'
    assert main(['train-hcn', '--smoke', '--out', str(out)]) == 0
    rows = list(csv.DictReader(open(out / 'progress.csv')))
    assert len(rows) >= 2 and int(rows[-1]['steps']) >= 512
    assert {'mean_reward', 'mean_episode_s', 'fall_rate'} <= set(rows[0])
    state = json.loads((out / 'train_state.json').read_text())
    assert (out / 'checkpoints').is_dir() and state['steps'] >= 512
    policy = load_policy(out / 'policy_latest')
    action = policy(np.zeros(23))
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
    # resume continues from the checkpoint instead of starting over, at the given step size
    assert main(['train-hcn', '--smoke', '--resume', '--learning-rate', '0.0001',
                 '--out', str(out)]) == 0
    state2 = json.loads((out / 'train_state.json').read_text())
    assert state2['steps'] >= state['steps']
    from stable_baselines3 import PPO
    resumed = PPO.load(state2['last_checkpoint'], device='cpu')
    assert resumed.learning_rate == pytest.approx(1e-4)
    assert resumed.lr_schedule(1.0) == pytest.approx(1e-4)
    assert resumed.seed == 0
    # publishing completes the card with the training record and keeps it loadable
    assert main(['publish-policy', '--run', str(out), '--out', str(tmp_path / 'model'),
                 '--command', 'exo-sim train-hcn --smoke']) == 0
    card = load_policy(tmp_path / 'model').card
    assert card['training']['total_env_steps'] == state2['steps']
    assert card['training']['command'] == 'exo-sim train-hcn --smoke'
    assert {'mujoco', 'stable_baselines3', 'torch'} <= set(card['versions'])

    # a resumed job with another seed reseeds (PPO.load restores the checkpoint's seed)
    assert main(['train-hcn', '--smoke', '--resume', '--seed', '3', '--out', str(out)]) == 0
    reseeded = PPO.load(json.loads((out / 'train_state.json').read_text())['last_checkpoint'],
                        device='cpu')
    assert reseeded.seed == 3


def test_smoke_training_with_the_speed_loop_records_the_input_range(tmp_path):
    out = tmp_path / 'hcn'
    assert main(['train-hcn', '--smoke', '--speed-regulation', '--speed-input-range', '0.5',
                 '2.3', '--out', str(out)]) == 0
    state = json.loads((out / 'train_state.json').read_text())
    assert state['speed_regulation'] is True and state['speed_input_range_mps'] == [0.5, 2.3]
    card = load_policy(out / 'policy_latest').card
    assert card['speed_input_range_mps'] == [0.5, 2.3]
    assert card['training']['config']['speed_regulation'] is True
    plain = tmp_path / 'plain'
    assert main(['train-hcn', '--smoke', '--out', str(plain)]) == 0
    assert 'speed_input_range_mps' not in load_policy(plain / 'policy_latest').card


def test_export_matches_sb3_deterministic_action(tmp_path):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    torch.set_num_threads(1)
    venv = VecNormalize(DummyVecEnv([lambda: ExoWalkEnv()]), norm_reward=False)
    venv.reset()
    for _ in range(50):  # move the running obs statistics away from (0, 1)
        venv.step(np.zeros((1, 6)))
    model = PPO('MlpPolicy', venv, n_steps=64, batch_size=64, seed=0, device='cpu',
                policy_kwargs={'net_arch': {'pi': [32, 32], 'vf': [32, 32]}})
    export_policy(model, venv, tmp_path / 'pol', {'training': {'note': 'test'}})
    policy = load_policy(tmp_path / 'pol')
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs = rng.normal(size=23).astype(np.float32) * 0.5 + venv.obs_rms.mean.astype(np.float32)
        expected, _ = model.predict(venv.normalize_obs(obs[None]), deterministic=True)
        np.testing.assert_allclose(policy(obs), np.clip(expected[0], -1, 1), atol=1e-5)


def test_policy_card_mismatch_is_rejected(tmp_path):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    torch.set_num_threads(1)
    venv = VecNormalize(DummyVecEnv([lambda: ExoWalkEnv()]))
    model = PPO('MlpPolicy', venv, n_steps=64, batch_size=64, device='cpu')
    folder = export_policy(model, venv, tmp_path / 'pol', {})
    card = json.loads((folder / CARD_FILE).read_text())
    card['observation_names'][0] = 'something_else'
    (folder / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(PolicyFileError, match='observation_names'):
        load_policy(folder)
    with pytest.raises(PolicyFileError, match='not a folder'):
        load_policy(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(PolicyFileError, match=f'{CARD_FILE}: missing'):
        load_policy(tmp_path / 'empty')


def test_curriculum_anneals_assist_to_zero_and_ends_on_full_task():
    cfg = TrainConfig(out_dir='unused', assist_start=1.0, assist_end_fraction=0.4)
    assert assist_for(0.0, cfg) == 1.0 and assist_for(0.2, cfg) == pytest.approx(0.5)
    assert assist_for(0.4, cfg) == 0.0 and assist_for(2.0, cfg) == 0.0
    assert stage_for(0.0)[0] == 0 and stage_for(0.99)[0] == 2 and stage_for(1.2)[0] == 3
    assert stage_for(5.0)[0] == 4 and stage_for(5.0)[1].slow_fraction > 0
    assert stage_for(1.2)[1].slow_fraction == 0
    full = stage_for(0.99)[1]
    assert full.speed_mps == (0.65, 2.0) and set(full.slopes_deg) == {-10, -5, 0, 5, 10}
    assert set(stage_for(1.0)[1].slopes_deg) == {-10, -5, 0, 5, 10}
    assert stage_for(1.0)[1].size == (0.0, 1.0)


def test_late_slopes_replace_the_slopes_beyond_the_curriculum_only():
    cfg = TrainConfig(out_dir='x', late_slopes_deg=(10.0, 10.0, 0.0))
    assert ranges_for(0.5, cfg) == stage_for(0.5)[1]  # inside the curriculum: unchanged
    late = ranges_for(2.0, cfg)
    assert late.slopes_deg == (10.0, 10.0, 0.0)
    assert late.slow_fraction == stage_for(2.0)[1].slow_fraction
    assert ranges_for(2.0, TrainConfig(out_dir='x')) == stage_for(2.0)[1]


def test_training_logs_of_resumed_jobs_are_joined_at_the_resume_point(tmp_path):
    from exo_sim.core.errors import PolicyFileError
    from exo_sim.core.hcn.publish import read_training_logs
    header = 'steps,wall_s,episodes,mean_reward,mean_episode_s,fall_rate,stage,assist_scale,fps\n'
    first = tmp_path / 'a.csv'
    first.write_text(header + ''.join(f'{s},{s / 10},1,1,1,0,3,0,10\n'
                                      for s in (100, 200, 300, 400)))
    second = tmp_path / 'b.csv'  # resumed from the checkpoint at 200
    second.write_text(header + ''.join(f'{s},{(s - 200) / 10},1,1,1,0,4,0,10\n'
                                       for s in (250, 300, 350)))
    rows = read_training_logs([first, second])
    assert [int(r['steps']) for r in rows] == [100, 200, 250, 300, 350]
    assert [int(r['steps']) for r in read_training_logs([first, second], 300)] == \
        [100, 200, 250, 300]
    with pytest.raises(PolicyFileError, match='no training log'):
        read_training_logs([tmp_path / 'missing.csv'])


def _mlp_policy(rng, sizes=(23, 8, 6), card=None):
    from exo_sim.core.hcn.policy import WalkPolicy
    weights = [(rng.normal(size=(o, i)), rng.normal(size=o)) for i, o in zip(sizes, sizes[1:])]
    return WalkPolicy(weights, activation='tanh', obs_mean=rng.normal(size=23),
                      obs_var=rng.uniform(0.5, 2.0, size=23), clip_obs=10.0, card=card)


def test_average_policies_is_the_parameter_mean_and_rejects_other_architectures():
    from exo_sim.core.hcn.policy import average_policies
    rng = np.random.default_rng(3)
    a, b = _mlp_policy(rng), _mlp_policy(rng)
    same = average_policies([a, a])
    obs = rng.normal(size=23)
    np.testing.assert_allclose(same(obs), a(obs), atol=1e-12)
    mid = average_policies([a, b])
    for (wa, ba), (wb, bb), (wm, bm) in zip(a.weights, b.weights, mid.weights):
        np.testing.assert_allclose(wm, (wa + wb) / 2)
        np.testing.assert_allclose(bm, (ba + bb) / 2)
    np.testing.assert_allclose(mid.obs_mean, (a.obs_mean + b.obs_mean) / 2)
    var = lambda p: 1.0 / p.obs_scale ** 2 - 1e-8  # noqa: E731
    np.testing.assert_allclose(var(mid), (var(a) + var(b)) / 2)
    with pytest.raises(PolicyFileError, match='architecture'):
        average_policies([a, _mlp_policy(rng, sizes=(23, 4, 6))])
    with pytest.raises(ConfigError, match='at least one'):
        average_policies([])


def test_average_policy_cli_records_its_sources_and_keeps_the_input_range(tmp_path):
    from exo_sim.core.hcn.policy import save_policy
    rng = np.random.default_rng(4)
    folders = []
    for i, steps in enumerate((100, 200)):
        folders.append(str(save_policy(tmp_path / f'p{i}', _mlp_policy(rng), {
            'training': {'steps': steps}, 'speed_input_range_mps': [0.45, 2.15]})))
    assert main(['average-policy', '--out', str(tmp_path / 'avg'), *folders]) == 0
    card = load_policy(tmp_path / 'avg').card
    assert card['speed_input_range_mps'] == [0.45, 2.15]
    assert card['training']['steps'] == 200  # the newest source's record
    assert [s['steps'] for s in card['training']['averaged_from']] == [100, 200]
    save_policy(tmp_path / 'other', _mlp_policy(rng), {'training': {'steps': 300}})
    assert main(['average-policy', '--out', str(tmp_path / 'bad'), folders[0],
                 str(tmp_path / 'other')]) == 2  # trained with different speed-input ranges
    assert not (tmp_path / 'bad').exists()


def test_average_ppo_writes_a_resumable_mean_of_checkpoints(tmp_path, capsys):
    from pathlib import Path

    import torch
    from stable_baselines3 import PPO
    src = tmp_path / 'src'
    assert main(['train-hcn', '--smoke', '--out', str(src)]) == 0
    assert main(['train-hcn', '--smoke', '--resume', '--out', str(src)]) == 0
    zips = sorted((src / 'checkpoints').glob('ppo_*.zip'), key=lambda p: int(p.stem[4:]))
    assert len(zips) == 2
    out = tmp_path / 'soup'
    assert main(['average-ppo', '--run', str(src), '--from-steps', '0', '--out', str(out)]) == 0
    state = json.loads((out / 'train_state.json').read_text())
    soup = PPO.load(state['last_checkpoint'], device='cpu').policy.state_dict()
    parts = [PPO.load(z, device='cpu').policy.state_dict() for z in zips]
    for key, value in soup.items():
        assert torch.allclose(value, (parts[0][key] + parts[1][key]) / 2, atol=1e-6), key
    key = 'mlp_extractor.policy_net.0.weight'
    assert not torch.allclose(parts[0][key], parts[1][key])  # a mean of two different ones
    vn = [json.loads((z.parent / f'vecnorm_{z.stem[4:]}.json').read_text()) for z in zips]
    soup_vn = json.loads(Path(state['last_vecnorm']).read_text())
    assert np.allclose(soup_vn['obs_mean'], np.mean([v['obs_mean'] for v in vn], axis=0))
    assert [c['steps'] for c in json.loads((out / 'averaged_from.json').read_text())[
        'checkpoints']] == [int(z.stem[4:]) for z in zips]
    # the soup resumes like any run
    assert main(['train-hcn', '--smoke', '--resume', '--out', str(out)]) == 0
    assert json.loads((out / 'train_state.json').read_text())['steps'] >= state['steps']
    # a missing checkpoint is a clear error
    capsys.readouterr()
    assert main(['average-ppo', '--run', str(src), '--steps', '7', '--out',
                 str(tmp_path / 'bad')]) == 2
    assert 'missing' in capsys.readouterr().err


def test_corner_envs_draw_the_hard_corner_beyond_the_curriculum_only():
    from exo_sim.core.hcn.train import CORNER_RANGES, ranges_per_env
    cfg = TrainConfig(out_dir='x', n_envs=4, corner_envs=1)
    assert ranges_per_env(0.5, cfg) == [stage_for(0.5)[1]] * 4      # curriculum: no corner
    late = ranges_per_env(2.0, cfg)
    assert late[:3] == [ranges_for(2.0, cfg)] * 3 and late[3] == CORNER_RANGES
    assert CORNER_RANGES.size[1] <= 0.3 and min(CORNER_RANGES.slopes_deg) > 0
    assert ranges_per_env(2.0, TrainConfig(out_dir='x')) == [ranges_for(2.0, cfg)] * 4
    with pytest.raises(ConfigError, match='corner_envs'):
        TrainConfig(out_dir='x', n_envs=4, corner_envs=4)


@pytest.mark.parametrize('where', ['absolute', 'relative', 'symlink'])
def test_resume_refuses_a_checkpoint_outside_the_run_folder(tmp_path, capsys, where):
    """train_state.json is a file anyone can edit; the pickle-based zip it names must be ours."""
    out = tmp_path / 'run'
    (out / 'checkpoints').mkdir(parents=True)
    outside = tmp_path / 'elsewhere'
    outside.mkdir()
    (outside / 'ppo_512.zip').write_bytes(b'not a checkpoint of this run')
    (outside / 'vecnorm_512.json').write_text('{}')
    if where == 'absolute':
        ckpt = str(outside / 'ppo_512.zip')
    elif where == 'relative':
        ckpt = str(out / 'checkpoints' / '..' / '..' / 'elsewhere' / 'ppo_512.zip')
    else:
        (out / 'checkpoints' / 'ppo_512.zip').symlink_to(outside / 'ppo_512.zip')
        ckpt = str(out / 'checkpoints' / 'ppo_512.zip')
    (out / 'train_state.json').write_text(json.dumps({
        'total_steps': 512, 'seed': 0, 'curriculum_steps': 512, 'steps': 512,
        'last_checkpoint': ckpt, 'last_vecnorm': str(out / 'checkpoints' / 'vecnorm_512.json')}))
    assert main(['train-hcn', '--smoke', '--resume', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert 'last_checkpoint' in err and 'outside the run folder' in err and str(out) in err
    assert 'Traceback' not in err
    assert not (out / 'progress.csv').exists()  # refused before anything was trained


def test_one_flipped_bit_in_the_policy_weights_is_refused(tmp_path):
    import hashlib
    from exo_sim.core.hcn.policy import save_policy, WEIGHTS_FILE
    folder = save_policy(tmp_path / 'pol', _mlp_policy(np.random.default_rng(5)), {})
    weights = folder / WEIGHTS_FILE
    expected = hashlib.sha256(weights.read_bytes()).hexdigest()
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0x01
    weights.write_bytes(bytes(data))
    with pytest.raises(PolicyFileError, match=expected) as err:
        load_policy(folder)
    assert str(weights) in str(err.value)
    assert hashlib.sha256(bytes(data)).hexdigest() in str(err.value)
