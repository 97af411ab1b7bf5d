"""ECN training in the simulation: target pairing, Eq. 2 loss, input folding, smoke run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.features import build_features, DEFAULT_DELAY_S, N_FEATURES
from exo_controller.core.model_io import load_model
from exo_sim.cli import main
from exo_sim.core.ecn.dataset import (collect_episode, draw_episode_specs, EpisodeSpec,
                                      lowpass, mirror, segment_samples)
from exo_sim.core.ecn.fit import ecn_loss, fit_ecn, fold_scaler, InputScaler, \
    normalized_target
from exo_sim.core.ecn.training import TrainEcnConfig
from exo_sim.core.errors import ConfigError
from exo_sim.core.walk.runner import default_policy_dir


def test_episode_specs_are_seeded_and_in_range():
    a = draw_episode_specs(40, slope_deg=5.0, duration_s=10.0, seed=3)
    assert a == draw_episode_specs(40, slope_deg=5.0, duration_s=10.0, seed=3)
    assert a != draw_episode_specs(40, slope_deg=5.0, duration_s=10.0, seed=4)
    speeds = np.array([s.speed_mps for s in a])
    assert speeds.min() >= 0.65 and speeds.max() <= 2.0 and 1.1 < speeds.mean() < 1.5
    assert all(53.6 <= s.mass_kg <= 97.1 and 1.55 <= s.height_m <= 1.94 for s in a)
    assert all(s.delay_s == DEFAULT_DELAY_S for s in a[::4])
    assert all(0.0 <= s.delay_s <= 0.15 for s in a) and all(s.slope_deg == 5.0 for s in a)


def test_targets_are_the_moment_when_the_command_acts():
    n = 50
    ramp = np.tile(np.arange(n, dtype=float)[:, None], (1, 4))
    ang = np.zeros((n, 4))
    feats, tau_d, total, exo = segment_samples(
        ang, ang, ramp, 0.5 * ramp, delay_s=0.025, effective_delay=0.026, control_dt_s=0.01,
        fell=True, warmup_s=0.1, fall_margin_s=0.05)
    # first kept step k = 10 (warm-up 0.1 s); target index k + 2.6; last usable index 49 - 5
    assert feats.shape[1] == N_FEATURES and np.all(feats[:, -1] == 0.025)
    np.testing.assert_allclose(tau_d[:, 0], np.arange(10, len(tau_d) + 10) + 2.6)
    assert tau_d[-1, 0] <= 44.0 and tau_d[-1, 0] > 43.0
    np.testing.assert_allclose(total, tau_d + exo)


def test_target_lowpass_removes_impact_spikes_without_a_phase_shift():
    t_s = np.arange(300) * 0.01
    slow = np.sin(2 * np.pi * 1.0 * t_s)  # a 1 Hz gait-like component
    spikes = np.zeros_like(t_s)
    spikes[50::37] = 5.0  # one-sample impact transients
    x = np.stack([slow + spikes] * 4, axis=1)
    y = lowpass(x, 6.0, 100.0)
    inner = slice(30, -30)
    # the 1 Hz component passes with (almost) no amplitude change and zero lag
    y_slow = lowpass(np.stack([slow] * 4, axis=1), 6.0, 100.0)
    assert np.max(np.abs(y_slow[inner, 0] - slow[inner])) < 0.02
    lags = [np.dot(np.roll(y[:, 0], k)[inner], slow[inner]) for k in range(-5, 6)]
    assert int(np.argmax(lags)) == 5
    # the spikes are attenuated several-fold
    assert np.max(y[inner, 0] - y_slow[inner, 0]) < 0.2 * 5.0
    with pytest.raises(ConfigError, match='cutoff'):
        lowpass(x, 60.0, 100.0)
    with pytest.raises(ConfigError, match='target_lowpass_hz'):
        TrainEcnConfig(terrain='level', out_dir='unused', target_lowpass_hz=0.0)
    # in the pairing only the targets are filtered, the features stay raw
    n = 80
    ang = np.tile(np.arange(n, dtype=float)[:, None], (1, 4))
    bio = np.zeros((n, 4))
    bio[40] = 10.0
    raw = segment_samples(ang, ang, bio, np.zeros((n, 4)), delay_s=0.0, effective_delay=0.0,
                          control_dt_s=0.01, fell=False, warmup_s=0.0, fall_margin_s=0.0)
    filt = segment_samples(ang, ang, bio, np.zeros((n, 4)), delay_s=0.0, effective_delay=0.0,
                           control_dt_s=0.01, fell=False, warmup_s=0.0, fall_margin_s=0.0,
                           target_lowpass_hz=6.0)
    np.testing.assert_array_equal(raw[0], filt[0])
    assert raw[1].max() == 10.0 and filt[1].max() < 5.0
    assert filt[1].sum() == pytest.approx(raw[1].sum(), rel=0.05)


def test_input_noise_blurs_kinematic_inputs_but_not_the_delay_input():
    torch.set_num_threads(1)
    rng = np.random.default_rng(4)
    x = rng.normal(size=(512, N_FEATURES))

    def fitted_loss(column: int, noise: float) -> float:
        y = np.tile(0.5 * np.tanh(x[:, column:column + 1]), (1, 4))
        return fit_ecn(make_network(0), x, y, steps=200, batch_size=128, learning_rate=3e-3,
                       w_reg=0.0, seed=1, input_noise=noise)

    # the target depends on the delay input only: noise on the other inputs does not hurt
    assert fitted_loss(N_FEATURES - 1, 1.5) < 0.02
    # the target depends on one kinematic input: noise of 1.5 std hides most of it
    clean, noisy = fitted_loss(0, 0.0), fitted_loss(0, 1.5)
    assert clean < 0.02 and noisy > 3 * clean
    with pytest.raises(ConfigError, match='input_noise'):
        TrainEcnConfig(terrain='level', out_dir='unused', input_noise=-0.1)


def test_mirror_swaps_left_and_right():
    rng = np.random.default_rng(2)
    ang, vel = rng.normal(size=(4, 4)), rng.normal(size=(4, 4))
    swap = [1, 0, 3, 2]  # JOINT_NAMES: hip_l, hip_r, knee_l, knee_r
    feats = build_features(ang, vel, 0.07)[None]
    torque = np.array([[1.0, 2.0, 3.0, 4.0]])
    m_feats, m_torque = mirror(feats, torque)
    np.testing.assert_array_equal(m_feats[0], build_features(ang[:, swap], vel[:, swap], 0.07))
    np.testing.assert_array_equal(m_torque, [[2.0, 1.0, 4.0, 3.0]])
    again = mirror(m_feats, m_torque)
    np.testing.assert_array_equal(again[0], feats)


def test_eq2_loss_and_its_minimizer():
    target = torch.tensor([[0.5, -0.2, 1.0, 0.0]])
    pred = torch.tensor([[0.1, 0.1, 0.1, 0.1]])
    want = ((0.4 ** 2 + 0.3 ** 2 + 0.9 ** 2 + 0.1 ** 2) + 0.01 * 4 * 0.01)
    assert float(ecn_loss(pred, target)) == pytest.approx(want)
    # the minimizer of (d - e)^2 + 0.01 e^2 is e = d / 1.01
    e = torch.tensor([[0.5 / 1.01]], requires_grad=True)
    ecn_loss(e, torch.tensor([[0.5]])).backward()
    assert abs(float(e.grad)) < 1e-6
    np.testing.assert_array_equal(normalized_target(np.array([100.0, -25.0, -80.0])),
                                  [1.0, -0.5, -1.0])


def test_folded_scaler_gives_the_same_outputs_on_raw_features():
    rng = np.random.default_rng(0)
    raw = rng.normal(0.0, 3.0, (64, N_FEATURES))
    raw[:, -1] = rng.uniform(0.0, 0.15, 64)
    scaler = InputScaler.fit(raw)
    net = make_network(1)
    with torch.no_grad():
        want = net(torch.as_tensor(scaler(raw))).numpy()
        got = fold_scaler(net, scaler)(torch.as_tensor(raw)).numpy()
    np.testing.assert_allclose(got, want, atol=1e-10)


def test_in_loop_exo_torque_is_paired_with_the_command_that_caused_it():
    # ECN output = 0.5 * newest left hip angle (feature 24) on all joints; 20 ms delay is a
    # whole number of control steps, so the paired applied torque must equal the command.
    spec = EpisodeSpec(speed_mps=1.2, slope_deg=0.0, height_m=1.745, mass_kg=75.35,
                       delay_s=0.02, seed=0, duration_s=0.6)

    def ecn(x: np.ndarray) -> np.ndarray:
        return np.full(4, 0.5 * x[24])

    data = collect_episode(spec, None, ecn, warmup_s=0.1, fall_margin_s=0.0)
    assert len(data.features) > 20
    np.testing.assert_allclose(data.exo_nm[:, 0], 25.0 * data.features[:, 24], atol=1e-9)
    assert np.std(data.exo_nm[:, 0]) > 0.1
    np.testing.assert_allclose(data.total_nm, data.tau_d_nm + data.exo_nm)


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_smoke_training_writes_a_loadable_model(tmp_path):
    out = tmp_path / 'ecn_level'
    assert main(['train-ecn', '--terrain', 'level', '--out', str(out), '--smoke', '--log',
                 str(tmp_path / 'log')]) == 0
    model = load_model(out)
    card = model.card
    assert card['terrain'] == 'level' and card['name'] == 'ecn_level'
    tr = card['training']
    assert tr['iterations'] == 1 and tr['data_sizes_per_iteration'][0] > 100
    assert np.isfinite(tr['final_loss'])
    assert len(tr['human_policy']['sha256_policy_safetensors']) == 64
    log = (tmp_path / 'log' / 'iterations.jsonl').read_text()
    rows = [json.loads(x) for x in log.splitlines()]
    assert rows[0]['rms_bio_hip_nm'] > 1.0 and rows[0]['rms_exo_hip_nm'] == 0.0
    load_model(tmp_path / 'log' / 'checkpoints' / 'iter_0')
    y = model.numpy_net(np.zeros(N_FEATURES))
    assert y.shape == (4,) and np.all(np.abs(y) <= 1.0)


def test_bad_terrain_is_rejected(tmp_path, capsys):
    assert main(['train-ecn', '--terrain', 'stairs', '--out', str(tmp_path / 'x'),
                 '--smoke']) == 2
    err = capsys.readouterr().err
    assert "'stairs'" in err and 'Traceback' not in err
    assert not (tmp_path / 'x').exists()


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_same_seed_gives_the_same_model(tmp_path):
    outs = []
    for name in ('a', 'b'):
        assert main(['train-ecn', '--terrain', 'decline_5', '--out', str(tmp_path / name),
                     '--smoke', '--seed', '3']) == 0
        outs.append(load_model(tmp_path / name).network.state_dict())
    for key, tensor in outs[0].items():
        assert torch.equal(tensor, outs[1][key]), key


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_extra_policies_alternate_episodes_and_are_recorded(tmp_path):
    import shutil
    other_dir = tmp_path / 'other_policy'  # a copy of the committed policy file
    shutil.copytree(default_policy_dir(), other_dir)
    out = tmp_path / 'ecn_level'
    assert main(['train-ecn', '--terrain', 'level', '--out', str(out), '--smoke',
                 '--extra-policy', str(other_dir)]) == 0
    extra = load_model(out).card['training']['extra_human_policies']
    assert len(extra) == 1 and extra[0]['path'] == str(other_dir)
    assert len(extra[0]['sha256_policy_safetensors']) == 64
    assert main(['train-ecn', '--terrain', 'level', '--out', str(tmp_path / 'bad'), '--smoke',
                 '--extra-policy', str(tmp_path / 'missing')]) == 2


# --- distillation (exo_sim.core.ecn.distill) ----------------------------------------------


def test_student_fit_matches_its_teacher_on_raw_and_mirrored_states():
    from exo_controller.core.network import NumpyEcn
    from exo_sim.core.ecn.distill import DistillConfig, fit_student
    rng = np.random.default_rng(0)
    teacher_net = make_network(7).double().eval()
    teacher = NumpyEcn(teacher_net.state_dict())
    # raw features on their real scales: angles ~0.5 rad, velocities ~3 rad/s, delay 0-0.15 s
    x = rng.normal(size=(3000, N_FEATURES)) * np.r_[np.tile([0.5] * 4 + [3.0] * 4, 4), 0.0]
    x[:, -1] = rng.uniform(0.0, 0.15, size=len(x))
    cfg = DistillConfig(episodes=1, steps=1500, seed=1)
    student, mse = fit_student(teacher, x, cfg)
    fresh = NumpyEcn(make_network(1).double().state_dict())
    mse_fresh = float(np.mean(np.sum((fresh(x) - teacher(x)) ** 2, axis=1)))
    assert mse < 0.2 * mse_fresh, (mse, mse_fresh)
    # the fit is on raw features (scaling folded in) and covers the mirrored copies
    mirrored = mirror(x, np.zeros((len(x), 4)))[0]
    pred = student(torch.as_tensor(mirrored)).detach().numpy()
    assert np.mean(np.sum((pred - teacher(mirrored)) ** 2, axis=1)) < 0.2 * mse_fresh
    assert next(student.parameters()).dtype == torch.float64


def test_distill_config_is_validated_and_off_with_zero_episodes(tmp_path):
    from exo_sim.core.ecn.distill import DistillConfig
    with pytest.raises(ConfigError):
        DistillConfig(episodes=0)
    with pytest.raises(ConfigError):
        TrainEcnConfig(terrain='level', out_dir=str(tmp_path), distill_episodes=-1)
    with pytest.raises(ConfigError):  # an ensemble ships only as its distilled student
        TrainEcnConfig(terrain='level', out_dir=str(tmp_path), distill_episodes=0)
    assert TrainEcnConfig(terrain='level', out_dir=str(tmp_path), ensemble=1,
                          distill_episodes=0).distill_config() is None
    cfg = TrainEcnConfig(terrain='level', out_dir=str(tmp_path), seed=2).distill_config()
    assert cfg.episodes == 30 and cfg.seed == 2 and cfg.data_seed == 2900


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_smoke_training_ships_the_distilled_student_and_keeps_the_teachers(tmp_path):
    from exo_sim.core.ecn.distill import MeanEcn
    out, log = tmp_path / 'ecn_level', tmp_path / 'log'
    assert main(['train-ecn', '--terrain', 'level', '--out', str(out), '--smoke', '--log',
                 str(log), '--seed', '4']) == 0
    student = load_model(out)
    teachers = [load_model(log / 'teachers' / f'seed_{s}') for s in (4, 5, 6)]
    tr = student.card['training']
    assert [m['seed'] for m in tr['ensemble']] == [4, 5, 6]
    assert (log / 'member_5' / 'iterations.jsonl').is_file()
    block = tr['distillation']
    assert block['teachers'] == 3 and block['teacher_seeds'] == [4, 5, 6]
    assert block['episodes'] == 1 and block['samples'] > 100 and block['steps'] == 100
    assert block['teacher_dirs'] == [str(log / 'teachers' / f'seed_{s}') for s in (4, 5, 6)]
    assert 0.0 <= block['rms_error_nm'] < block['teacher_rms_output_nm']
    # the teachers differ (seeds); the student is a new network near their mean
    x = np.random.default_rng(0).normal(size=(50, N_FEATURES)) * 0.3
    outs = [t.numpy_net(x) for t in teachers]
    assert not np.allclose(outs[0], outs[1])
    mean = MeanEcn([t.numpy_net for t in teachers])(x)
    np.testing.assert_allclose(mean, np.mean(outs, axis=0))
    assert not np.allclose(student.numpy_net(x), mean)


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_without_distillation_the_first_trained_network_is_shipped(tmp_path):
    log = tmp_path / 'log'
    assert main(['train-ecn', '--terrain', 'level', '--out', str(tmp_path / 'a'), '--smoke',
                 '--ensemble', '1', '--log', str(log)]) == 0
    assert main(['train-ecn', '--terrain', 'level', '--out', str(tmp_path / 'plain'),
                 '--smoke', '--ensemble', '1', '--distill-episodes', '0']) == 0
    plain = load_model(tmp_path / 'plain')
    assert plain.card['training']['distillation'] is None
    teacher = load_model(log / 'teachers' / 'seed_0').network.state_dict()
    for key, tensor in plain.network.state_dict().items():
        assert torch.equal(tensor, teacher[key]), key
    # an ensemble without distillation cannot ship as one network
    assert main(['train-ecn', '--terrain', 'level', '--out', str(tmp_path / 'bad'), '--smoke',
                 '--distill-episodes', '0']) == 2


def test_fitting_primitives_import_neither_training_nor_distillation():
    """Training imports distillation and both import ecn_fit; nothing imports back up."""
    import ast
    import exo_sim.core.ecn.distill as distill
    import exo_sim.core.ecn.fit as fit

    def imported(module) -> set[str]:
        tree = ast.parse(open(module.__file__).read())
        return {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)} | {
            alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
            for alias in node.names}

    assert 'exo_sim.core.ecn.training' not in imported(distill)
    assert not {'exo_sim.core.ecn.training', 'exo_sim.core.ecn.distill'} & imported(fit)


def test_train_ecn_all_jobs_take_the_per_terrain_ensemble(tmp_path):
    from exo_sim.core.ecn import method, train_all
    jobs = train_all.terrain_jobs(tmp_path / 'models', tmp_path / 'runs')
    by_terrain = {job.config.terrain: job.config for job in jobs}
    assert set(by_terrain) == set(train_all.TERRAIN_ORDER)
    for terrain, cfg in by_terrain.items():
        expected = method.ENSEMBLE_BY_TERRAIN.get(terrain, TrainEcnConfig.ensemble)
        assert cfg.ensemble == expected
        # the card's command reproduces the run
        assert (f'--ensemble {expected}' in cfg.command) == (terrain in method.ENSEMBLE_BY_TERRAIN)
    assert by_terrain['level'].ensemble == 9 and by_terrain['incline_5'].ensemble == 3


def test_train_ecn_all_jobs_take_the_per_terrain_policy_unless_one_is_given(tmp_path):
    from exo_sim.core.ecn import method, train_all
    for policy in (None, 'some/policy'):
        jobs = train_all.terrain_jobs(tmp_path / 'models', tmp_path / 'runs', policy)
        for job in jobs:
            cfg = job.config
            want = policy or method.POLICY_BY_TERRAIN.get(cfg.terrain, train_all.MAIN_POLICY)
            assert cfg.policy == want and f'--policy {want} ' in cfg.command
    level = train_all.terrain_policy('level')
    assert level == method.POLICY_BY_TERRAIN['level'] != train_all.MAIN_POLICY
    # the shipped policy is committed (a path relative to the repository root)
    assert (Path(__file__).resolve().parents[2] / level / 'policy_card.json').is_file()
    assert train_all.terrain_policy('incline_10') == train_all.MAIN_POLICY
