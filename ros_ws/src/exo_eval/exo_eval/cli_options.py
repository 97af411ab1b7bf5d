"""Options shared by several ``exo-eval`` subcommands, as argparse parent parsers."""

from __future__ import annotations

import argparse
from pathlib import Path


def models_dir_parent(default: str | None = 'models') -> argparse.ArgumentParser:
    """``--models DIR``: the folder holding ``<name>/`` model folders."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument('--models', type=Path, default=default, required=default is None,
                        help='folder of models/<name>/ model folders'
                        + (' (default: %(default)s)' if default else ''))
    return parent


def bags_parent(default: str | None = 'data/samples') -> argparse.ArgumentParser:
    """``--bags DIR``: a folder of trial bags (searched recursively)."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument('--bags', type=Path, default=default, required=default is None,
                        help='folder of trial bags' + (' (default: %(default)s)' if default
                                                       else ''))
    return parent


def out_parent(default: str | None = None) -> argparse.ArgumentParser:
    """``--out DIR``: the output folder."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument('--out', type=Path, default=default, required=default is None,
                        help='output folder' + (' (default: %(default)s)' if default else ''))
    return parent
