"""Every node's config/<node>.yaml and docs/parameters.md are the ones its spec renders."""

from pathlib import Path

import pytest
import yaml

from exo_controller.param_files import load_specs, render_doc, repo_root, stale_files, yaml_path

ROOT = Path(__file__).resolve().parents[2]
SPECS = load_specs()


def test_rendered_files_are_current():
    stale = [str(p.relative_to(ROOT)) for p in stale_files(repo_root(), SPECS)]
    assert not stale, f'not current: {stale}; run python -m exo_controller.param_files'


@pytest.mark.parametrize('spec', SPECS, ids=lambda s: s.node)
def test_param_file_holds_every_default(spec):
    params = yaml.safe_load(yaml_path(ROOT, spec).read_text())[spec.node]['ros__parameters']
    assert list(params) == list(spec.names)
    for param in spec.params:
        assert params[param.name] == param.default_for_ros(), param.name
        assert type(params[param.name]) is type(param.default_for_ros()), param.name


@pytest.mark.parametrize('spec', SPECS, ids=lambda s: s.node)
def test_node_is_an_installed_executable(spec):
    setup = (ROOT / 'ros_ws' / 'src' / spec.package / 'setup.py').read_text()
    assert f"'{spec.node} = {spec.package}.ros.{spec.node}:main'" in setup


def test_a_doc_without_the_markers_is_refused():
    with pytest.raises(ValueError, match='BEGIN ecn_node parameters'):
        render_doc('# no tables\n', SPECS[:1])
