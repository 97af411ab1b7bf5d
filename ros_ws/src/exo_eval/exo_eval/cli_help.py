"""Help text of the ``exo-eval`` subcommands, taken from their module docstrings."""

from __future__ import annotations

import re

_ROLES = re.compile(r':(?:mod|func|class|data):`~?([^`]+)`')


def description(doc: str) -> str:
    """Return a module docstring as argparse ``description``, without its usage block.

    Indented paragraphs and those ending in ``::`` (the usage example) are left out; reST
    markup (double backquotes, ``:mod:``-style roles) is removed.
    """
    paragraphs = [p for p in doc.split('\n\n')
                  if not p.startswith('    ') and not p.endswith('::')]
    return _ROLES.sub(r'\1', '\n\n'.join(paragraphs)).replace('``', '')
