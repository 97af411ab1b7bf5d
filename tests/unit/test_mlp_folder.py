"""MLP folders (card + safetensors) of the ECN, the MCN and the human policy: one format."""

import hashlib
import json
from pathlib import Path
import warnings

import numpy as np
import pytest

from exo_controller.core.errors import ModelError
from exo_controller.core.mlp_folder import environment_versions, load_mlp_folder, \
    MlpFolderSpec, save_mlp_folder, SHA256_FIELD, UnverifiedWeightsWarning
from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import load_model, save_model
from exo_controller.core.terrain_selector import TerrainSelector
from exo_sim.core.errors import ExoSimError, McnFileError, PolicyFileError
from exo_sim.core.mcn.myoleg_mcn import load_myoleg_mcn
from exo_sim.core.mcn.network import load_mcn
from exo_sim.core.hcn.policy import CARD_FILE as POLICY_CARD, load_policy, save_policy, WalkPolicy

MODELS = Path(__file__).resolve().parents[2] / 'models'
SPEC = MlpFolderSpec(kind='test', card_file='card.json', weights_file='w.safetensors')


def _load_myoleg_policy(folder):
    from exo_sim.core.hcn import myoleg_env
    return load_policy(folder, observation_names=myoleg_env.OBS_NAMES,
                       action_names=myoleg_env.ACTION_NAMES)


def _committed_folders():
    """(folder, loader) of every committed MLP folder under models/."""
    folders = []
    for card in sorted(MODELS.glob('**/*card.json')):
        if card.name == POLICY_CARD and card.parent.name == 'human_policy_myoleg':
            folders.append((card.parent, _load_myoleg_policy))
        elif card.name == POLICY_CARD:
            folders.append((card.parent, load_policy))
        elif card.parent.name == 'mcn':
            folders.append((card.parent, load_mcn))
        elif card.parent.name == 'mcn_myoleg':
            folders.append((card.parent, load_myoleg_mcn))
        elif card.parent.name == 'terrain_selector':
            folders.append((card.parent, TerrainSelector.from_folder))
        else:
            folders.append((card.parent, load_model))
    return folders


def _policy(seed=0):
    rng = np.random.default_rng(seed)
    sizes = (23, 8, 6)
    weights = [(rng.normal(size=(o, i)), rng.normal(size=o)) for i, o in zip(sizes, sizes[1:])]
    return WalkPolicy(weights, activation='tanh', obs_mean=rng.normal(size=23),
                      obs_var=rng.uniform(0.5, 2.0, size=23), clip_obs=10.0)


def test_every_committed_card_carries_the_digest_of_its_weights():
    folders = _committed_folders()
    # 5 ECNs, the MCN, the MyoLeg MCN, the terrain selector, the human policy, the MyoLeg human
    # policy and the 9 of the pool
    assert len(folders) == 19
    with warnings.catch_warnings():
        warnings.simplefilter('error', UnverifiedWeightsWarning)
        for folder, loader in folders:
            card = json.loads(next(folder.glob('*card.json')).read_text())
            weights = next(folder.glob('*.safetensors'))
            assert card[SHA256_FIELD] == hashlib.sha256(weights.read_bytes()).hexdigest(), folder
            loader(folder)


def test_save_puts_the_digest_first_and_load_returns_the_tensors(tmp_path):
    tensors = {'a': np.arange(6, dtype=np.float32).reshape(2, 3), 'b': np.ones(2)}
    folder = save_mlp_folder(tmp_path / 'f', SPEC, {'x': 1, SHA256_FIELD: 'stale'}, tensors)
    card = json.loads((folder / 'card.json').read_text())
    assert list(card) == [SHA256_FIELD, 'x']
    assert card[SHA256_FIELD] == hashlib.sha256((folder / 'w.safetensors').read_bytes()
                                                ).hexdigest()
    assert not list(folder.glob('*.tmp'))
    loaded = load_mlp_folder(folder, SPEC)
    assert loaded.verified and loaded.card['x'] == 1
    assert loaded.tensors['a'].dtype == np.float32
    np.testing.assert_array_equal(loaded.tensors['a'], tensors['a'])


def test_a_card_without_the_digest_loads_with_a_warning_naming_the_file(tmp_path):
    folder = save_model(tmp_path / 'm', make_network(0), name='m', terrain='level',
                        training={})
    card = json.loads((folder / 'model_card.json').read_text())
    del card[SHA256_FIELD]
    (folder / 'model_card.json').write_text(json.dumps(card))
    with pytest.warns(UnverifiedWeightsWarning, match='model_card.json: no weights_sha256'):
        model = load_model(folder)
    assert model.name == 'm'
    # a digest that is not a sha256 at all is refused
    card[SHA256_FIELD] = 'abc'
    (folder / 'model_card.json').write_text(json.dumps(card))
    with pytest.raises(ModelError, match="field 'weights_sha256'"):
        load_model(folder)


def test_one_error_class_for_a_bad_folder_of_any_kind(tmp_path):
    assert issubclass(PolicyFileError, ModelError) and issubclass(McnFileError, ModelError)
    assert issubclass(PolicyFileError, ExoSimError) and issubclass(McnFileError, ExoSimError)
    for loader in (load_model, load_mcn, load_policy):
        with pytest.raises(ModelError) as err:
            loader(tmp_path / 'nowhere' if loader is not load_model else tmp_path)
        assert str(tmp_path) in str(err.value)


@pytest.mark.parametrize('edit, field', [
    (lambda c: c.pop('obs_normalization'), 'obs_normalization.mean'),
    (lambda c: c['obs_normalization'].pop('clip'), 'obs_normalization.clip'),
    (lambda c: c['architecture'].pop('layer_sizes'), 'architecture.layer_sizes'),
    (lambda c: c['architecture'].update(layer_sizes='23,8,6'), 'architecture.layer_sizes'),
    (lambda c: c['architecture'].update(layer_sizes=[23, 9, 6]), 'layers.0.bias'),
    (lambda c: c['architecture'].update(activation='gelu'), 'architecture.activation'),
    (lambda c: c['obs_normalization'].update(var=[1.0] * 22), 'obs_normalization.var'),
    (lambda c: c['obs_normalization'].update(clip=True), 'obs_normalization.clip'),
])
def test_a_bad_policy_card_names_the_file_and_the_field(tmp_path, edit, field):
    folder = save_policy(tmp_path / 'p', _policy(), {})
    path = folder / POLICY_CARD
    card = json.loads(path.read_text())
    edit(card)
    path.write_text(json.dumps(card))
    with pytest.raises(PolicyFileError, match=f"field '{field}'") as err:
        load_policy(folder)
    assert str(folder) in str(err.value)


def test_a_policy_card_that_is_not_json_names_the_file(tmp_path):
    folder = save_policy(tmp_path / 'p', _policy(), {})
    (folder / POLICY_CARD).write_text('{"format_version": 1,')
    with pytest.raises(PolicyFileError, match='not valid JSON') as err:
        load_policy(folder)
    assert str(folder / POLICY_CARD) in str(err.value)
    (folder / POLICY_CARD).write_text('[1, 2]')
    with pytest.raises(PolicyFileError, match='not a JSON object'):
        load_policy(folder)


def test_environment_versions_name_the_libraries_that_shape_the_weights():
    versions = environment_versions()
    assert {'python', 'numpy', 'torch', 'safetensors', 'mujoco'} <= set(versions)
    assert all(isinstance(v, str) and v for v in versions.values())
