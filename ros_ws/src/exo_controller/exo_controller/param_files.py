"""Render every node's ``config/<node>.yaml`` and the tables of docs/parameters.md from the specs.

    python -m exo_controller.param_files           # rewrite the files that are not current
    python -m exo_controller.param_files --check   # exit 1 naming the files that are not current

Each node's :class:`~exo_controller.core.param_spec.NodeSpec` is found by its dotted name below
(the packages are imported only here, so exo_controller's code never depends on them). In
docs/parameters.md each table sits between ``<!-- BEGIN <node> parameters -->`` and
``<!-- END <node> parameters -->``; the prose around the markers is hand-written and kept.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
import re
import sys

from exo_controller.core.param_spec import NodeSpec

#: Where each node's spec lives, in the order of docs/parameters.md.
NODE_SPECS: tuple[str, ...] = (
    'exo_controller.core.ecn_params:ECN_NODE_SPEC',
    'exo_sim.core.walk.node_io:SIM_NODE_SPEC',
    'exo_eval.core.node_config:REPLAY_NODE_SPEC',
    'exo_eval.core.node_config:EVALUATOR_NODE_SPEC',
    'exo_eval.core.node_config:RECORDER_NODE_SPEC',
)
DOC = Path('docs') / 'parameters.md'


def load_specs() -> list[NodeSpec]:
    """Import and return the specs of :data:`NODE_SPECS`, in order."""
    specs = []
    for dotted in NODE_SPECS:
        module, _, attr = dotted.partition(':')
        specs.append(getattr(importlib.import_module(module), attr))
    return specs


def repo_root() -> Path:
    """Return the repository holding this file (found by its ``ros_ws`` and ``docs`` folders)."""
    for parent in Path(__file__).resolve().parents:
        if (parent / 'ros_ws').is_dir() and (parent / 'docs').is_dir():
            return parent
    raise FileNotFoundError(f'no repository (ros_ws/ and docs/) above {__file__}')


def yaml_path(root: Path, spec: NodeSpec) -> Path:
    """``ros_ws/src/<package>/config/<node>.yaml`` under ``root``."""
    return root / 'ros_ws' / 'src' / spec.package / 'config' / f'{spec.node}.yaml'


def render_doc(text: str, specs: list[NodeSpec]) -> str:
    """Return ``text`` with each node's table replaced by the one its spec renders.

    :raises ValueError: a node's markers are missing (the doc names which to add).
    """
    for spec in specs:
        begin = f'<!-- BEGIN {spec.node} parameters -->'
        end = f'<!-- END {spec.node} parameters -->'
        pattern = re.compile(re.escape(begin) + r'.*?' + re.escape(end), re.S)
        if not pattern.search(text):
            raise ValueError(f'{DOC}: no table markers for {spec.node}; add the lines '
                             f'{begin!r} and {end!r}')
        table = f'{begin}\n{spec.markdown_table()}{end}'
        text = pattern.sub(lambda _: table, text)
    return text


def rendered_files(root: Path, specs: list[NodeSpec]) -> dict[Path, str]:
    """Path -> the text it should hold (every YAML file and the doc)."""
    files = {yaml_path(root, spec): spec.yaml_text() for spec in specs}
    doc = root / DOC
    files[doc] = render_doc(doc.read_text(encoding='utf-8'), specs)
    return files


def stale_files(root: Path, specs: list[NodeSpec]) -> list[Path]:
    """Files whose text differs from what the specs render."""
    return [path for path, text in rendered_files(root, specs).items()
            if not path.is_file() or path.read_text(encoding='utf-8') != text]


def main(argv: list[str] | None = None) -> int:
    """Write (or with --check, list) the files that are not current; exit 1 on --check misses."""
    parser = argparse.ArgumentParser(prog='python -m exo_controller.param_files',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='change nothing; exit 1 when a file is not current')
    args = parser.parse_args(argv)
    root = repo_root()
    specs = load_specs()
    stale = stale_files(root, specs)
    if args.check:
        for path in stale:
            print(f'not current: {path.relative_to(root)}', file=sys.stderr)
        print(f'{len(specs)} node specs, {len(stale)} file(s) not current')
        return 1 if stale else 0
    files = rendered_files(root, specs)
    for path in stale:
        path.write_text(files[path], encoding='utf-8')
        print(f'wrote {path.relative_to(root)}')
    print(f'{len(specs)} node specs, {len(stale)} file(s) rewritten')
    return 0


if __name__ == '__main__':
    sys.exit(main())
