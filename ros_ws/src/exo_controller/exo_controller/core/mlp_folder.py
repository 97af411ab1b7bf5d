"""An MLP folder: one safetensors weight file and one JSON card, saved and loaded one way.

The ECN (:mod:`exo_controller.core.model_io`), the muscle coordination network
(``exo_sim.core.mcn.network``) and the human policy (``exo_sim.core.hcn.policy``) are each stored
as a folder holding a card and a weight file; what differs between them (file names, card fields,
tensor layout) is described by an :class:`MlpFolderSpec` and checked by the caller's
validators. Everything else is here, once:

* saving writes both files to temporaries and renames them, so an interrupted save leaves no
  half folder; the card gets :data:`SHA256_FIELD`, the hex sha256 of the weight file's bytes;
* loading checks that both files exist, reads the card (a JSON object), runs the card
  validator, reads the weight file (safetensors, never a pickle), runs the tensor validator,
  checks the digest and that every tensor is finite. Any problem raises the spec's error class, a
  :class:`~exo_controller.core.errors.ModelError`, naming the file and, where there is one,
  the field with the expected and the found value;
* a card without the digest (written before cards carried one) still loads, with an
  :class:`UnverifiedWeightsWarning` naming the file: old run folders stay usable, while the
  committed models all carry the digest (a test checks it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
import hashlib
from importlib import metadata
import json
import os
from pathlib import Path
import platform
import warnings

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load as load_safetensors
from safetensors.numpy import save as save_safetensors

from exo_controller.core.errors import ModelError

#: card field holding the hex sha256 of the weight file (the first field of a saved card)
SHA256_FIELD = 'weights_sha256'
#: distributions whose versions :func:`environment_versions` records (card key -> PyPI name)
VERSIONED_PACKAGES: dict[str, str] = {
    'numpy': 'numpy', 'torch': 'torch', 'safetensors': 'safetensors', 'mujoco': 'mujoco',
    'gymnasium': 'gymnasium', 'stable_baselines3': 'stable-baselines3',
}

CardCheck = Callable[[dict, Path], None]
TensorCheck = Callable[[dict[str, np.ndarray], dict, Path], None]


class UnverifiedWeightsWarning(UserWarning):
    """A card has no weights digest, so its weight file was loaded without a check."""


@dataclass(frozen=True)
class MlpFolderSpec:
    """What one kind of MLP folder is called and holds.

    :param kind: words for messages, e.g. ``'ECN model'``.
    :param card_file: card file name inside the folder.
    :param weights_file: safetensors file name inside the folder.
    :param error: the :class:`ModelError` class raised for a bad folder (a package's own
        subclass, so that package's error root catches it too).
    """

    kind: str
    card_file: str
    weights_file: str
    error: type[ModelError] = ModelError

    @property
    def holds(self) -> str:
        """``'a <kind> folder holds <card> and <weights>'``, for messages."""
        return f'a {self.kind} folder holds {self.card_file} and {self.weights_file}'


@dataclass(frozen=True)
class LoadedFolder:
    """A validated folder: the parsed card and the tensors as stored (dtype of the file).

    :param verified: False when the card carried no digest (see the module doc).
    """

    path: Path
    card: dict
    tensors: dict[str, np.ndarray]
    verified: bool


def environment_versions() -> dict[str, str]:
    """Python's version and those of :data:`VERSIONED_PACKAGES` that are installed.

    Read from the installed distributions' metadata, so nothing is imported.
    """
    versions = {'python': platform.python_version()}
    for key, dist in VERSIONED_PACKAGES.items():
        try:
            versions[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return versions


def sha256_hex(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes (read in 1 MiB chunks)."""
    digest = hashlib.sha256()
    with open(path, 'rb') as f:
        for chunk in iter(lambda: f.read(1 << 20), b''):
            digest.update(chunk)
    return digest.hexdigest()


def save_mlp_folder(folder: str | os.PathLike, spec: MlpFolderSpec, card: Mapping,
                    tensors: Mapping[str, np.ndarray]) -> Path:
    """Write ``tensors`` and ``card`` (with :data:`SHA256_FIELD` first) into ``folder``.

    The folder is created; both files go to ``.tmp`` names first and are renamed, weights
    before card, so a reader never sees a card whose digest belongs to other weights.

    :param card: JSON-serializable fields; a stale digest in it is replaced.
    :param tensors: name -> array, written with the array's dtype and shape.
    :returns: the folder path.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = save_safetensors({k: np.ascontiguousarray(v) for k, v in tensors.items()})
    full = {SHA256_FIELD: sha256_hex(data),
            **{k: v for k, v in card.items() if k != SHA256_FIELD}}
    tmp_weights = folder / (spec.weights_file + '.tmp')
    tmp_card = folder / (spec.card_file + '.tmp')
    tmp_weights.write_bytes(data)
    tmp_card.write_text(json.dumps(full, indent=2) + '\n')
    os.replace(tmp_weights, folder / spec.weights_file)
    os.replace(tmp_card, folder / spec.card_file)
    return folder


def read_card(folder: Path, spec: MlpFolderSpec) -> dict:
    """Parse ``folder/<card_file>`` as a JSON object, once both files are known to exist.

    :raises ModelError: (the spec's class) not a folder, card or weight file missing, card
        unreadable, not JSON, or not a JSON object.
    """
    if not folder.is_dir():
        raise spec.error(str(folder), f'not a folder ({spec.holds})')
    card_path = folder / spec.card_file
    for path in (card_path, folder / spec.weights_file):
        if not path.is_file():
            raise spec.error(str(path), f'missing ({spec.holds})')
    try:
        card = json.loads(card_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise spec.error(str(card_path), f'card is not valid JSON: {exc}') from exc
    if not isinstance(card, dict):
        raise spec.error(str(card_path), 'card is not a JSON object', None, 'an object',
                         type(card).__name__)
    return card


def load_mlp_folder(folder: str | os.PathLike, spec: MlpFolderSpec, *,
                    check_card: CardCheck | None = None,
                    check_tensors: TensorCheck | None = None) -> LoadedFolder:
    """Read and validate a folder (the order of checks is the module doc's).

    :param check_card: ``(card, card_path)``, raises for a card that does not fit the code.
    :param check_tensors: ``(tensors, card, weights_path)``, raises for missing, extra or
        misshaped tensors.
    :raises ModelError: (the spec's class) any problem, naming the file; a digest mismatch
        names :data:`SHA256_FIELD` with the card's (expected) and the file's (found) digest.
    :warns UnverifiedWeightsWarning: the card has no digest.
    """
    folder = Path(folder)
    card = read_card(folder, spec)
    card_path = folder / spec.card_file
    if check_card is not None:
        check_card(card, card_path)
    expected = card.get(SHA256_FIELD)
    if expected is not None and not (isinstance(expected, str) and len(expected) == 64):
        raise spec.error(str(card_path), 'bad weights digest', SHA256_FIELD,
                         '64 hex digits', expected)
    weights_path = folder / spec.weights_file
    try:
        data = weights_path.read_bytes()
        tensors = load_safetensors(data)
    except (SafetensorError, OSError, ValueError) as exc:
        raise spec.error(str(weights_path), f'weight file is not valid safetensors: {exc}'
                         ) from exc
    if check_tensors is not None:
        check_tensors(tensors, card, weights_path)
    found = sha256_hex(data)
    if expected is None:
        warnings.warn(UnverifiedWeightsWarning(
            f'{card_path}: no {SHA256_FIELD}; {weights_path} loaded without a digest check'),
            stacklevel=3)
    elif expected.lower() != found:
        raise spec.error(str(weights_path), 'weight file does not match the digest in '
                         f'{card_path.name} (corrupt or replaced)', SHA256_FIELD, expected,
                         found)
    for key, tensor in tensors.items():
        if not np.isfinite(tensor).all():
            raise spec.error(str(weights_path), f"tensor '{key}' holds non-finite values")
    return LoadedFolder(folder, card, tensors, verified=expected is not None)


def card_value(card: Mapping, card_path: Path, field: str, kind: type | tuple[type, ...],
               spec: MlpFolderSpec) -> object:
    """Return ``card[a][b]...`` for ``field`` = ``'a.b...'``, checked to be of ``kind``.

    ``bool`` never passes for a number kind (JSON ``true`` is not a size or a scale).

    :raises ModelError: (the spec's class) the field is missing or of another type.
    """
    value: object = card
    for part in field.split('.'):
        if not isinstance(value, Mapping) or part not in value:
            raise spec.error(str(card_path), 'card field missing', field,
                             _kind_name(kind), 'nothing')
        value = value[part]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        raise spec.error(str(card_path), 'card field has the wrong type', field,
                         _kind_name(kind), value)
    return value


def require_equal(card: Mapping, card_path: Path, expected: Mapping[str, object],
                  spec: MlpFolderSpec, problem: str = 'card does not match the code') -> None:
    """Check top-level card fields against what the code computes (floats compared as floats).

    :raises ModelError: (the spec's class) the first field that differs.
    """
    for field, want in expected.items():
        found = card.get(field)
        if isinstance(want, float) and isinstance(found, (int, float)) \
                and not isinstance(found, bool):
            same = float(found) == want
        else:
            same = found == want
        if not same:
            raise spec.error(str(card_path), problem, field, want, found)


def layer_stack(tensors: Mapping[str, np.ndarray], sizes: list[int], weights_path: Path,
                spec: MlpFolderSpec) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(W (out, in), b (out,)), ...]`` from ``layers.<i>.weight`` / ``layers.<i>.bias``.

    :param sizes: layer widths, input first (the card's ``architecture.layer_sizes``).
    :raises ModelError: (the spec's class) a tensor missing or extra, or of another shape.
    """
    expected = {}
    for i, (n_in, n_out) in enumerate(zip(sizes, sizes[1:])):
        expected[f'layers.{i}.weight'] = (n_out, n_in)
        expected[f'layers.{i}.bias'] = (n_out,)
    for key in sorted(set(expected) | set(tensors)):
        found = tuple(tensors[key].shape) if key in tensors else None
        if expected.get(key) != found:
            raise spec.error(str(weights_path), 'tensor does not match the architecture',
                             key, expected.get(key), found)
    return [(tensors[f'layers.{i}.weight'], tensors[f'layers.{i}.bias'])
            for i in range(len(sizes) - 1)]


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return ' or '.join(k.__name__ for k in kinds)
