"""Muscle coordination network: smoke training through the affine map, files, CLI, errors."""

import argparse
import json

import numpy as np
import pytest
from safetensors.numpy import load_file, save_file

from exo_sim import cli_mcn
from exo_sim.core.mcn.network import achieved_torque, load_mcn, make_mcn, mcn_loss, McnFileError, \
    NumpyMcn, optimal_activations, reference_cycle, sample_dataset, SampleConfig, save_mcn, \
    subset
from exo_sim.core.sim.muscles import MUSCLE_NAMES


def _parser():
    parser = argparse.ArgumentParser(prog='exo-sim')
    cli_mcn.add_parser(parser.add_subparsers(dest='command', required=True))
    return parser


def _run(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


@pytest.fixture(scope='module')
def trained(tmp_path_factory):
    """One CLI smoke training shared by the tests (a few seconds)."""
    out = tmp_path_factory.mktemp('mcn') / 'mcn'
    assert _run(['train-mcn', '--out', str(out), '--smoke', '--seed', '3']) == 0
    return out


def test_smoke_training_reduces_the_loss(trained):
    card = json.loads((trained / 'model_card.json').read_text())
    hist = card['training']['history']
    assert hist[0]['step'] == 0 and hist[-1]['step'] == 300
    assert hist[-1]['heldout_loss'] < 0.2 * hist[0]['heldout_loss']
    res = card['results']
    assert res['final_heldout_loss'] == pytest.approx(hist[-1]['heldout_loss'], rel=1e-9)
    # The exact per-state optimum bounds any network from below.
    assert res['optimal_heldout_loss'] <= res['mcn_loss_on_optimal_subset'] + 1e-12
    assert card['training']['seed'] == 3 and card['training']['versions']['mujoco']
    assert card['output_names'] == list(MUSCLE_NAMES)


def test_save_load_roundtrip_and_numpy_equals_torch(tmp_path):
    import torch
    net = make_mcn(seed=5)
    np_net = NumpyMcn.from_torch(net)
    folder = save_mcn(tmp_path / 'm', np_net, {'training': {'note': 'test network'}})
    loaded = load_mcn(folder)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 18))
    with torch.no_grad():
        ref = net(torch.tensor(x, dtype=torch.float32)).double().numpy()
    out = loaded.forward_inputs(x)
    assert out.shape == (50, 18) and np.all((out > 0) & (out < 1))
    assert np.allclose(out, ref, atol=1e-6)
    assert np.array_equal(out, np_net.forward_inputs(x))  # weights were float32 already
    assert loaded.card['training'] == {'note': 'test network'}


def test_optimum_reproduces_a_reachable_torque():
    cyc = reference_cycle(1.2, n_points=5)
    a_true = np.random.default_rng(1).uniform(0.1, 0.6, (5, 18))
    cyc.torque_des_nm = achieved_torque(cyc, a_true)
    a_opt = optimal_activations(cyc, w_effort=0.0)
    assert np.allclose(achieved_torque(cyc, a_opt), cyc.torque_des_nm, atol=1e-6)
    assert mcn_loss(cyc, a_opt, 0.0) < 1e-12


def test_dataset_is_deterministic_and_labelled():
    a = sample_dataset(SampleConfig(n_samples=30, seed=4, n_bodies=2))
    b = sample_dataset(SampleConfig(n_samples=30, seed=4, n_bodies=2))
    assert np.array_equal(a.inputs(), b.inputs()) and np.array_equal(a.big_l, b.big_l)
    assert a.inputs().shape == (30, 18) and a.big_l.shape == (30, 6, 18)
    assert set(np.round(a.mass_kg, 2)) <= {53.6, 97.1}
    assert len(subset(a, 7)) == 7


def test_bad_model_folders_give_clear_errors(tmp_path, trained):
    with pytest.raises(McnFileError, match='not a folder'):
        load_mcn(tmp_path / 'nope')
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(McnFileError, match='model_card.json: missing'):
        load_mcn(empty)
    bad = tmp_path / 'bad'
    bad.mkdir()
    card = json.loads((trained / 'model_card.json').read_text())
    tensors = load_file(str(trained / 'weights.safetensors'))
    save_file(tensors, str(bad / 'weights.safetensors'))
    (bad / 'model_card.json').write_text('{not json')
    with pytest.raises(McnFileError, match='not valid JSON'):
        load_mcn(bad)
    wrong = dict(card, output_names=list(reversed(MUSCLE_NAMES)))
    (bad / 'model_card.json').write_text(json.dumps(wrong))
    with pytest.raises(McnFileError, match="field 'output_names'"):
        load_mcn(bad)
    (bad / 'model_card.json').write_text(json.dumps(card))
    save_file({k: v for k, v in tensors.items() if k != 'layers.2.bias'},
              str(bad / 'weights.safetensors'))
    with pytest.raises(McnFileError, match="field 'layers.2.bias'"):
        load_mcn(bad)
    (bad / 'weights.safetensors').write_bytes(b'garbage')
    with pytest.raises(McnFileError, match='weights.safetensors'):
        load_mcn(bad)
    assert _run(['mcn-check', '--model', str(empty), '--out', str(tmp_path / 'c')]) == 2


def test_mcn_check_writes_metrics_and_figure(tmp_path, trained):
    out = tmp_path / 'check'
    assert _run(['mcn-check', '--model', str(trained), '--out', str(out), '--samples', '200',
                 '--optimal', '20']) == 0
    res = json.loads((out / 'metrics.json').read_text())
    joints = res['heldout']['joints']
    assert list(joints) == ['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l',
                            'knee_flexion_r', 'ankle_dorsi_l', 'ankle_dorsi_r']
    for j in joints.values():
        assert 0.0 < j['rms_error_nm'] < j['desired_rms_nm'] * 1.5
        assert 0.0 <= j['achievable_fraction'] <= 1.0
    assert res['optimal']['loss'] <= res['optimal']['mcn_loss_same_states'] + 1e-12
    assert (out / 'mcn_tracking_1p2mps.png').stat().st_size > 10_000


def test_one_flipped_bit_in_the_weights_is_refused(tmp_path, trained):
    import hashlib
    import shutil
    folder = tmp_path / 'flipped'
    shutil.copytree(trained, folder)
    weights = folder / 'weights.safetensors'
    expected = hashlib.sha256(weights.read_bytes()).hexdigest()
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0x01
    weights.write_bytes(bytes(data))
    load_file(str(weights))  # still a readable safetensors file: only the digest can tell
    with pytest.raises(McnFileError, match=expected) as err:
        load_mcn(folder)
    assert str(weights) in str(err.value)
    assert hashlib.sha256(bytes(data)).hexdigest() in str(err.value)
