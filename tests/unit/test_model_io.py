"""Model folders: save, load, validation errors that name the field."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from exo_controller.core.errors import ModelError
from exo_controller.core.model_io import (CARD_FILE, expected_tensor_shapes, WEIGHTS_FILE,
                                          load_model, save_model)
from exo_controller.core.ecn_torch import EcnMlp, make_network
from exo_controller.core.network import NumpyEcn


def _save(tmp_path, seed=0):
    return save_model(tmp_path / 'm', make_network(seed), name='m', terrain='level',
                      training={'note': 'test network, untrained'})


def test_architecture_and_output_range():
    net = make_network(3)
    shapes = [tuple(p.shape) for p in net.parameters()]
    assert shapes == [(64, 33), (64,), (64, 64), (64,), (64, 64), (64,), (4, 64), (4,)]
    out = net(torch.randn(100, 33, dtype=torch.float64) * 50)
    assert out.shape == (100, 4) and float(out.detach().abs().max()) <= 1.0


def test_make_network_is_seeded():
    a, b, c = make_network(1), make_network(1), make_network(2)
    for pa, pb in zip(a.parameters(), b.parameters()):
        assert torch.equal(pa, pb)
    assert not torch.equal(next(a.parameters()), next(c.parameters()))


def test_numpy_forward_matches_torch():
    net = make_network(5)
    x = np.random.default_rng(0).normal(size=(50, 33))
    with torch.no_grad():
        ref = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(NumpyEcn(net.state_dict())(x), ref, atol=1e-12)


def test_round_trip(tmp_path):
    folder = _save(tmp_path)
    model = load_model(folder)
    card = json.loads((folder / CARD_FILE).read_text())
    assert card['feature_layout'][-1] == 'delay_s' and card['max_torque_nm'] == 50.0
    x = np.random.default_rng(1).normal(size=33)
    with torch.no_grad():
        ref = make_network(0)(torch.from_numpy(x[None]))[0].numpy()
    np.testing.assert_allclose(model.numpy_net(x), ref, atol=1e-12)


def test_shapes_from_the_architecture_are_the_modules():
    assert expected_tensor_shapes() == {k: tuple(v.shape)
                                        for k, v in EcnMlp().state_dict().items()}


def test_torch_module_is_made_on_first_use_with_the_loaded_weights(tmp_path):
    model = load_model(_save(tmp_path, seed=4))
    assert 'network' not in vars(model)  # loading made no torch module
    network = model.network
    assert model.network is network and not network.training
    reference = make_network(4).state_dict()
    for key, tensor in network.state_dict().items():
        assert tensor.dtype == torch.float64
        assert torch.equal(tensor, reference[key])
        np.testing.assert_array_equal(model.tensors[key], reference[key].numpy())
    x = np.random.default_rng(2).normal(size=(5, 33))
    with torch.no_grad():
        np.testing.assert_allclose(model.numpy_net(x), network(torch.from_numpy(x)).numpy(),
                                   rtol=0, atol=1e-13)


def test_name_lookup_in_models_dir(tmp_path):
    _save(tmp_path)
    assert load_model('m', tmp_path).name == 'm'
    with pytest.raises(ModelError, match="no model folder 'nope'"):
        load_model('nope', tmp_path)


@pytest.mark.parametrize('field, value', [
    ('feature_layout', ['x'] * 33), ('sample_rate_hz', 200.0), ('history_len', 3),
    ('joint_names', ['a', 'b', 'c', 'd'])])
def test_card_mismatch_names_field(tmp_path, field, value):
    folder = _save(tmp_path)
    card = json.loads((folder / CARD_FILE).read_text())
    card[field] = value
    (folder / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(ModelError, match=f"field '{field}'"):
        load_model(folder)


def test_corrupt_files_are_reported(tmp_path):
    folder = _save(tmp_path)
    (folder / WEIGHTS_FILE).write_bytes(b'not a safetensors file')
    with pytest.raises(ModelError, match='not valid safetensors'):
        load_model(folder)
    (folder / CARD_FILE).write_text('{broken')
    with pytest.raises(ModelError, match='not valid JSON'):
        load_model(folder)


def test_wrong_tensor_shape_is_reported(tmp_path):
    folder = _save(tmp_path)
    tensors = {k: v.double() for k, v in EcnMlp().state_dict().items()}
    tensors['net.0.weight'] = torch.zeros(64, 32, dtype=torch.float64)
    save_file(tensors, str(folder / WEIGHTS_FILE))
    with pytest.raises(ModelError, match="field 'net.0.weight'"):
        load_model(folder)


def _redigest(folder):
    """Store the digest of the current weight file in the card (a deliberate replacement)."""
    import hashlib
    card = json.loads((folder / CARD_FILE).read_text())
    card['weights_sha256'] = hashlib.sha256((folder / WEIGHTS_FILE).read_bytes()).hexdigest()
    (folder / CARD_FILE).write_text(json.dumps(card))


def test_nan_weights_are_rejected(tmp_path):
    folder = _save(tmp_path)
    tensors = {k: v.double() for k, v in EcnMlp().state_dict().items()}
    tensors['net.2.bias'][0] = float('nan')
    save_file(tensors, str(folder / WEIGHTS_FILE))
    _redigest(folder)
    with pytest.raises(ModelError, match='non-finite'):
        load_model(folder)


def _flip_last_bit(path):
    """Flip bit 0 of the file's last byte (an exponent bit of the last float64 weight)."""
    data = bytearray(path.read_bytes())
    data[-1] ^= 0x01
    path.write_bytes(bytes(data))


def test_one_flipped_bit_in_the_weights_is_refused_naming_both_digests(tmp_path):
    import hashlib
    folder = _save(tmp_path)
    weights = folder / WEIGHTS_FILE
    expected = hashlib.sha256(weights.read_bytes()).hexdigest()
    assert json.loads((folder / CARD_FILE).read_text())['weights_sha256'] == expected
    _flip_last_bit(weights)
    found = hashlib.sha256(weights.read_bytes()).hexdigest()
    with pytest.raises(ModelError) as err:
        load_model(folder)
    message = str(err.value)
    assert str(weights) in message and expected in message and found in message
    assert err.value.field == 'weights_sha256'


@pytest.mark.parametrize('value', [True, 0.0, -50.0, 1e6, 'fifty'])
def test_an_unusable_max_torque_is_refused(tmp_path, value):
    folder = _save(tmp_path)
    card = json.loads((folder / CARD_FILE).read_text())
    card['max_torque_nm'] = value
    (folder / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(ModelError, match="field 'max_torque_nm'"):
        load_model(folder)
