"""bench.controller_step: the A/B baseline package and the in-process step loops."""

import subprocess

import pytest

from bench import controller_step as cs


def _git_has(commit: str) -> bool:
    return subprocess.run(['git', 'cat-file', '-e', f'{commit}^{{commit}}'], cwd=cs.REPO_ROOT,
                          capture_output=True).returncode == 0


@pytest.mark.skipif(not _git_has(cs.BASELINE_COMMIT), reason='baseline commit not in this clone')
def test_baseline_package_has_the_old_step_and_the_current_executor(tmp_path):
    root = cs.baseline_package(tmp_path / 'base')
    package = root / 'exo_controller'
    old_features = subprocess.run(
        ['git', 'show', f'{cs.BASELINE_COMMIT}:ros_ws/src/exo_controller/exo_controller/core/'
         'features.py'], cwd=cs.REPO_ROOT, capture_output=True, text=True, check=True).stdout
    assert (package / 'core' / 'features.py').read_text() == old_features
    assert old_features != (cs.PACKAGE_DIR / 'core' / 'features.py').read_text()
    for rel in cs.CURRENT_MODULES:
        assert (package / rel).read_text() == (cs.PACKAGE_DIR / rel).read_text()
    assert not list(package.rglob('__pycache__'))


@pytest.mark.parametrize('mode', ['hot', 'paced_100hz'])
def test_loop_durations_are_per_step_wall_and_cpu_times(mode):
    out = cs.loop_durations_ns(mode, 12)
    assert len(out['wall']) == len(out['cpu']) == 12
    assert all(isinstance(v, int) and v > 0 for v in out['wall'] + out['cpu'])
    assert max(out['wall']) < 1_000_000_000  # one step, not the pause before it
