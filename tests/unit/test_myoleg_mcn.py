"""MyoLeg MCN: sampled states, smoke training through MuJoCo's map, files, the shipped network."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('myo_sim')

from exo_sim.core.errors import McnFileError  # noqa: E402
from exo_sim.core.mcn.myoleg_mcn import load_myoleg_mcn, reference_cycle, \
    sample_myoleg_dataset, save_myoleg_mcn, train_myoleg_mcn, \
    TrainMyoLegMcnConfig  # noqa: E402
from exo_sim.core.mcn.network import achieved_torque, SampleConfig  # noqa: E402
from exo_sim.core.sim.myoleg import MyoLegModel, MyoLegOptions  # noqa: E402

SHIPPED = Path(__file__).resolve().parents[2] / 'models' / 'mcn_myoleg'


@pytest.fixture(scope='module')
def median():
    return MyoLegModel(MyoLegOptions())


@pytest.fixture(scope='module')
def trained(tmp_path_factory):
    """A smoke training (a few hundred states and steps) saved to a folder."""
    net, card = train_myoleg_mcn(TrainMyoLegMcnConfig(
        samples=800, heldout_samples=60, steps=200, log_every=100, optimal_check_samples=10,
        batch_size=256), progress=None)
    folder = tmp_path_factory.mktemp('mcn') / 'mcn_myoleg'
    save_myoleg_mcn(folder, net, card['output_names'], card)
    return folder, card


def test_sampled_maps_reproduce_mujoco_at_a_few_states(median):
    data = sample_myoleg_dataset(SampleConfig(n_samples=5, seed=4), median)
    assert data.big_l.shape == (5, 6, 80)
    rng = np.random.default_rng(0)
    act = rng.uniform(0, 1, (5, 80))
    for i in range(5):
        big_l, b = median.torque_map(data.angles_rad[i], data.velocities_rad_s[i])
        np.testing.assert_allclose(big_l @ act[i] + b, achieved_torque(data, act)[i],
                                   rtol=1e-12, atol=1e-9)
    # desired torques are reference moments x mass with noise: the same order of magnitude
    assert 5.0 < np.abs(data.torque_des_nm).mean() < 200.0


def test_smoke_training_reduces_the_loss_and_reports_every_joint(trained):
    _folder, card = trained
    hist = card['training']['history']
    assert hist[0]['step'] == 0 and hist[-1]['step'] == 200
    assert hist[-1]['heldout_loss'] < 0.3 * hist[0]['heldout_loss']
    joints = card['results']['heldout_tracking']['joints']
    assert set(joints) == {'hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l',
                           'knee_flexion_r', 'ankle_dorsi_l', 'ankle_dorsi_r'}
    for j in joints.values():
        assert 0.0 <= j['achievable_fraction'] <= 1.0 and j['rms_error_nm'] >= 0.0
    assert set(card['results']['heldout_by_body']) == {'small', 'median', 'large'}


def test_files_round_trip_and_a_wrong_muscle_list_is_refused(trained, median, tmp_path):
    folder, _card = trained
    net = load_myoleg_mcn(folder, median.muscle_names)
    q = np.array([0.2, -0.1, 0.3, 0.1, 0.0, 0.05])
    a = net(q, np.zeros(6), np.array([20.0, -10.0, -15.0, 5.0, -30.0, 0.0]), median.strength)
    assert a.shape == (80,) and np.all((a > 0) & (a < 1))
    with pytest.raises(McnFileError, match='output_names'):
        load_myoleg_mcn(folder, median.muscle_names[::-1])
    card = json.loads((folder / 'model_card.json').read_text())
    card['architecture']['layer_sizes'][-1] = 18
    bad = tmp_path / 'bad'
    bad.mkdir()
    (bad / 'weights.safetensors').write_bytes((folder / 'weights.safetensors').read_bytes())
    (bad / 'model_card.json').write_text(json.dumps(card))
    with pytest.raises(McnFileError, match='layer_sizes'):
        load_myoleg_mcn(bad, median.muscle_names)


@pytest.mark.skipif(not (SHIPPED / 'model_card.json').is_file(), reason='no shipped MCN')
def test_shipped_mcn_tracks_the_reference_cycle(median):
    net = load_myoleg_mcn(SHIPPED, median.muscle_names)
    cycle = reference_cycle(median, n_points=21)
    act = net.forward_inputs(cycle.inputs())
    err = achieved_torque(cycle, act) - cycle.torque_des_nm
    rms = np.sqrt((err ** 2).mean(axis=0))
    ref = np.sqrt((cycle.torque_des_nm ** 2).mean(axis=0))
    # hips and knees within 15 % of the reference moment RMS on the noise-free cycle
    assert np.all(rms[:4] < 0.15 * ref[:4]), (rms, ref)
