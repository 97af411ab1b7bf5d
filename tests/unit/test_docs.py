"""README.md as the front door: its first commands, and every relative link in the docs."""

from __future__ import annotations

from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted([ROOT / 'README.md'] + list((ROOT / 'docs').glob('*.md')))
# [text](target) outside inline code; the target up to a space or ')'
LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')


def code_blocks(text: str) -> list[str]:
    """The contents of the fenced code blocks of a markdown text, in order."""
    return re.findall(r'^```[^\n]*\n(.*?)^```', text, flags=re.S | re.M)


def test_readme_opens_with_make_demo_then_make_test():
    text = (ROOT / 'README.md').read_text()
    first = code_blocks(text)[0]
    commands = [line.split('#')[0].strip() for line in first.splitlines() if line.strip()]
    assert commands == ['make demo', 'make test']
    # nothing but the title and one paragraph before the two commands
    before = text[:text.index('```')]
    assert before.count('\n## ') == 0 and before.count('```') == 0


def test_the_two_commands_exist_in_the_makefile():
    makefile = (ROOT / 'Makefile').read_text()
    assert re.search(r'^demo:', makefile, flags=re.M)
    assert re.search(r'^test:', makefile, flags=re.M)


def test_readme_is_a_front_door_not_a_manual():
    lines = (ROOT / 'README.md').read_text().splitlines()
    assert len(lines) <= 240, len(lines)


def _relative_links(path: Path) -> list[str]:
    text = re.sub(r'`[^`\n]*`', '', path.read_text())  # inline code is not a link
    return [t for t in LINK.findall(text) if not re.match(r'[a-z][a-z0-9+.-]*:', t)
            and not t.startswith('#')]


@pytest.mark.parametrize('doc', DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves_to_a_file(doc):
    missing = []
    for target in _relative_links(doc):
        file = target.split('#')[0]
        if not (doc.parent / file).exists():
            missing.append(target)
    assert not missing, f'{doc.relative_to(ROOT)}: links to missing files {missing}'


def test_links_are_found():
    # the checker sees README's links to docs/ (a regex that matched nothing would pass)
    assert 'docs/validation.md' in _relative_links(ROOT / 'README.md')


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors of a markdown file (lower case, punctuation dropped)."""
    text = re.sub(r'^```.*?^```', '', path.read_text(), flags=re.S | re.M)
    heads = re.findall(r'^#{1,6} (.+)$', text, flags=re.M)
    return {re.sub(r'[^\w\- ]', '', h.strip().lower()).replace(' ', '-') for h in heads}


@pytest.mark.parametrize('doc', DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_anchor_of_a_markdown_link_exists(doc):
    bad = []
    for target in _relative_links(doc):
        file, _, anchor = target.partition('#')
        if anchor and file.endswith('.md') and (doc.parent / file).is_file():
            if anchor not in _anchors(doc.parent / file):
                bad.append(target)
    assert not bad, f'{doc.relative_to(ROOT)}: anchors not found {bad}'
