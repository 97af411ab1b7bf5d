"""Where the real development data lives (``../shared/data`` beside the checkout), or a skip."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def dev_data_root() -> Path:
    """The development data folder (``$EXO_DEV_DATA`` or ``<repo>/../shared/data``).

    Skips the calling test cleanly where it is absent (a user's clone has no ``shared/``).
    """
    root = Path(os.environ.get('EXO_DEV_DATA', REPO.parent / 'shared' / 'data'))
    if not (root / 'winter_adult').is_dir() or not (root / 'opensim_subject01').is_dir():
        pytest.skip(f'development data not found under {root}')
    return root
