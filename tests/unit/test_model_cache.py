"""ModelCache: models loaded once, reloaded (and validated again) when their files change."""

import os
import shutil

import pytest

from exo_controller.core.errors import ModelError
from exo_controller.core.model_cache import ModelCache
from exo_controller.core.model_io import default_models_dir


@pytest.fixture
def models(tmp_path):
    for name in ('ecn_level', 'ecn_incline_5'):
        shutil.copytree(default_models_dir() / name, tmp_path / name)
    (tmp_path / 'not_a_model').mkdir()
    return tmp_path


def test_a_model_is_loaded_once_and_again_when_its_files_change(models):
    cache = ModelCache(models)
    first = cache.get('ecn_level')
    assert cache.get(str(models / 'ecn_level')) is first and cache.loads == 1
    weights = models / 'ecn_level' / 'weights.safetensors'
    st = os.stat(weights)
    os.utime(weights, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert cache.get('ecn_level') is not first and cache.loads == 2


def test_a_changed_corrupt_file_is_refused_and_not_cached(models):
    cache = ModelCache(models)
    cache.get('ecn_incline_5')
    weights = models / 'ecn_incline_5' / 'weights.safetensors'
    weights.write_bytes(weights.read_bytes()[:-8] + b'\0' * 8)
    with pytest.raises(ModelError, match='ecn_incline_5'):
        cache.get('ecn_incline_5')
    with pytest.raises(ModelError, match="no model folder 'ecn_missing'"):
        cache.get('ecn_missing')


def test_preload_takes_every_valid_model_folder(models):
    (models / 'ecn_bad').mkdir()
    (models / 'ecn_bad' / 'model_card.json').write_text('{')
    cache = ModelCache(models)
    assert cache.preload() == ['ecn_incline_5', 'ecn_level']
    assert cache.loads == 2 and cache.base == models
