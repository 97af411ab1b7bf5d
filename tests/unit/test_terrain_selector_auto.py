"""``exo-eval evaluate --model auto`` offline: selector + blended switch, sample by sample."""

import json
from pathlib import Path

import numpy as np
import pytest

from exo_controller.core.model_io import load_model
from exo_controller.core.terrain_selector import (DEFAULT_MODEL_NAMES, SelectionConfig,
                                                  STRIDE_FEATURES, save_selector)
from exo_eval.cli import main as exo_eval_main
from exo_eval.core.auto_select import predict_auto_nm_arrays
from exo_eval.core.bags import read_trial
from exo_eval.core.inference import predict_torque_nm

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / 'data' / 'samples' / 'SCHWARTZ_level_1.2'
MODELS = REPO / 'models'
pytestmark = pytest.mark.skipif(not (SAMPLE.is_dir() and (MODELS / 'ecn_level').is_dir()),
                                reason='needs data/samples and the committed ECNs')


def _models_dir(tmp_path, favourite='ecn_incline_5'):
    """The five committed ECNs (links) and a selector that always votes for ``favourite``."""
    folder = tmp_path / 'models'
    folder.mkdir()
    for name in DEFAULT_MODEL_NAMES:
        (folder / name).symlink_to(MODELS / name)
    n = len(STRIDE_FEATURES)
    bias = np.where(np.array(DEFAULT_MODEL_NAMES) == favourite, 10.0, 0.0)
    save_selector(folder / 'terrain_selector', model_names=DEFAULT_MODEL_NAMES,
                  mean=np.zeros(n), scale=np.ones(n), layers=[(np.zeros((5, n)), bias)],
                  config=SelectionConfig(hysteresis_strides=2), training={'command': 'test'})
    return folder


def test_auto_switches_once_and_ends_on_the_new_model(tmp_path):
    from exo_controller.core.terrain_selector import TerrainSelector
    folder = _models_dir(tmp_path)
    selector = TerrainSelector.from_folder(folder / 'terrain_selector')
    models = {n: load_model(folder / n) for n in DEFAULT_MODEL_NAMES}
    trial = read_trial(SAMPLE)
    pred = predict_auto_nm_arrays(selector, models, trial.angle_rad, trial.velocity_rad_s)
    assert pred.switches == 1 and pred.strides >= 3
    k0 = pred.switch_samples[0]
    level = predict_torque_nm(models['ecn_level'], trial)
    incline = predict_torque_nm(models['ecn_incline_5'], trial)
    # before the switch: the level model; 0.5 s after it (blend of 0.1 s over): the new one
    assert np.allclose(pred.torque_nm[3:k0], level[3:k0], atol=1e-9)
    assert np.allclose(pred.torque_nm[k0 + 50:], incline[k0 + 50:], atol=1e-9)
    assert pred.model[k0 - 1] == 'ecn_level' and pred.model[k0] == 'ecn_incline_5'
    # the crossfade stays between the two models joint by joint
    lo = np.minimum(level, incline)[k0:k0 + 50] - 1e-9
    hi = np.maximum(level, incline)[k0:k0 + 50] + 1e-9
    assert ((pred.torque_nm[k0:k0 + 50] >= lo) & (pred.torque_nm[k0:k0 + 50] <= hi)).all()


def test_cli_model_auto_writes_auto_rows(tmp_path, capsys):
    folder = _models_dir(tmp_path)
    out = tmp_path / 'out'
    rc = exo_eval_main(['evaluate', '--bags', str(SAMPLE), '--models', str(folder),
                        '--model', 'auto', '--delays', '0', '--no-figures', '--quiet',
                        '--out', str(out)])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / 'metrics.json').read_text())
    roles = {t['model']: t['model_role'] for t in doc['trials']}
    assert roles == {'ecn_level': 'matched', 'auto': 'auto'}
    auto = next(t for t in doc['trials'] if t['model'] == 'auto')
    assert auto['selection']['switches'] == 1
    assert doc['settings']['switch_blend_s'] == 0.1
    assert 'auto' in (out / 'table1.md').read_text()


def test_cli_model_auto_without_selector_is_a_clear_error(tmp_path, capsys):
    folder = tmp_path / 'models'
    folder.mkdir()
    (folder / 'ecn_level').symlink_to(MODELS / 'ecn_level')
    rc = exo_eval_main(['evaluate', '--bags', str(SAMPLE), '--models', str(folder),
                        '--model', 'auto', '--no-figures', '--quiet',
                        '--out', str(tmp_path / 'out')])
    assert rc == 2
    assert 'terrain_selector' in capsys.readouterr().err
