"""Validated ECN models kept ready for a run-time switch (pure; no ROS).

Loading and validating a model folder takes about 8 ms here (card checks, sha256 of the
weights, building the network): most of a 10 ms control period. ecn_node therefore loads the
models it may switch to when it starts (:meth:`ModelCache.preload`), and a switch looks the
model up here: a stat of its two files (tens of microseconds) tells whether the cached copy is
still the one on disk; only a folder not seen before, or one whose files changed, is loaded
again (and validated as at start).
"""

from __future__ import annotations

import os
from pathlib import Path

from exo_controller.core.errors import ModelError
from exo_controller.core.model_io import (CARD_FILE, default_models_dir, load_model, LoadedModel,
                                          resolve_model_path, WEIGHTS_FILE)

_Signature = tuple[tuple[int, int] | None, ...]


def _signature(folder: Path) -> _Signature:
    """(mtime_ns, size) of the card and the weights (None for a missing file)."""
    out = []
    for name in (CARD_FILE, WEIGHTS_FILE):
        try:
            st = os.stat(folder / name)
        except OSError:
            out.append(None)
        else:
            out.append((st.st_mtime_ns, st.st_size))
    return tuple(out)


class ModelCache:
    """Loaded models by resolved folder, reloaded when their files change.

    :param models_dir: folder for model names (None = ``$EXO_MODELS_DIR`` or ``models/``).
    """

    def __init__(self, models_dir: str | os.PathLike | None = None) -> None:
        self.models_dir = Path(models_dir) if models_dir else None
        self._models: dict[Path, tuple[_Signature, LoadedModel]] = {}
        self.loads = 0

    @property
    def base(self) -> Path:
        """The folder model names resolve in."""
        return self.models_dir or default_models_dir()

    def get(self, model: str) -> LoadedModel:
        """Return the validated model ``model`` (a folder, or a name under models_dir).

        :raises ModelError: no such folder, or the folder does not validate (see
            :func:`~exo_controller.core.model_io.load_model`); nothing is cached then.
        """
        folder = resolve_model_path(model, self.models_dir).resolve()
        signature = _signature(folder)
        cached = self._models.get(folder)
        if cached is not None and cached[0] == signature:
            return cached[1]
        loaded = load_model(folder)
        self.loads += 1
        self._models[folder] = (signature, loaded)
        return loaded

    def preload(self) -> list[str]:
        """Load every model folder under models_dir (a folder with a model card).

        Folders that do not validate are skipped here; a switch to one is refused then with
        the reason. :returns: the names loaded.
        """
        base = self.base
        names = []
        for folder in sorted(base.iterdir()) if base.is_dir() else []:
            if (folder / CARD_FILE).is_file():
                try:
                    self.get(str(folder))
                except ModelError:
                    continue
                names.append(folder.name)
        return names
