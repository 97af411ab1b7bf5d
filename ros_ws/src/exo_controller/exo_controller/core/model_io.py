"""Saving and loading ``models/<name>/``: ``weights.safetensors`` + ``model_card.json``.

Weights are stored as safetensors (never a pickle), with their sha256 in the card; files are
written and read by :mod:`exo_controller.core.mlp_folder`. Loading validates the card against
the code: feature layout, joint names, rates, history length, architecture, maximum torque,
tensor names and shapes, the weights digest and finiteness; any difference raises
:class:`~exo_controller.core.errors.ModelError` naming the file and the field.

Loading needs no torch: shapes are checked against
:data:`~exo_controller.core.network.ARCHITECTURE` and the numpy forward pass is built from the
file's arrays. The torch module (:attr:`LoadedModel.network`, for training and saving) is made
on first use, so a process that only evaluates or controls never imports torch (about 1.6 s
CPU of start-up).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from exo_controller.core.errors import ModelError
from exo_controller.core.features import (DEFAULT_DELAY_S, HISTORY_LEN, JOINT_NAMES,
                                          MAX_TORQUE_NM, SAMPLE_RATE_HZ, feature_names)
from exo_controller.core.mlp_folder import (environment_versions, load_mlp_folder,
                                            MlpFolderSpec, require_equal, save_mlp_folder)
from exo_controller.core.network import ARCHITECTURE, NumpyEcn

if TYPE_CHECKING:
    from exo_controller.core.ecn_torch import EcnMlp

CARD_FILE = 'model_card.json'
WEIGHTS_FILE = 'weights.safetensors'
CARD_FORMAT_VERSION = 1
FOLDER_SPEC = MlpFolderSpec(kind='ECN model', card_file=CARD_FILE, weights_file=WEIGHTS_FILE)
#: Contract names of the shipped models, by terrain.
MODEL_NAMES: dict[str, str] = {
    'level': 'ecn_level', 'incline_5': 'ecn_incline_5', 'incline_10': 'ecn_incline_10',
    'decline_5': 'ecn_decline_5', 'decline_10': 'ecn_decline_10',
}


def code_card_fields() -> dict:
    """Card fields that must equal what this code computes (checked on load)."""
    return {
        'card_format_version': CARD_FORMAT_VERSION,
        'feature_layout': feature_names(),
        'joint_names': list(JOINT_NAMES),
        'sample_rate_hz': SAMPLE_RATE_HZ,
        'history_len': HISTORY_LEN,
        'architecture': dict(ARCHITECTURE),
    }


@dataclass(frozen=True)
class LoadedModel:
    """A validated model.

    :param path: the model folder.
    :param card: the parsed model card.
    :param tensors: the validated weights, float64 arrays by state-dict name.
    :param numpy_net: the same weights as a numpy forward pass.
    """

    path: Path
    card: dict
    tensors: dict[str, np.ndarray] = field(repr=False, compare=False)
    numpy_net: NumpyEcn = field(repr=False)

    @cached_property
    def network(self) -> EcnMlp:
        """The weights as a torch module in eval mode, float64 (imports torch; made once)."""
        import torch

        from exo_controller.core.ecn_torch import EcnMlp
        network = EcnMlp().double()
        network.load_state_dict({k: torch.from_numpy(v.copy()).double()
                                 for k, v in self.tensors.items()})
        network.eval()
        return network

    @property
    def name(self) -> str:
        """Model name from the card."""
        return str(self.card.get('name', self.path.name))

    @property
    def max_torque_nm(self) -> float:
        """Torque in N*m that a normalized output of 1 stands for."""
        return float(self.card['max_torque_nm'])


def save_model(folder: str | os.PathLike, network: EcnMlp, *, name: str, terrain: str,
               training: dict, metrics: dict | None = None,
               max_torque_nm: float = MAX_TORQUE_NM,
               default_delay_s: float = DEFAULT_DELAY_S, description: str = '') -> Path:
    """Write ``folder/weights.safetensors`` and ``folder/model_card.json``.

    Files are written to temporaries and renamed, so an interrupted save leaves no half model;
    the card carries the weights' sha256 (:func:`~exo_controller.core.mlp_folder.save_mlp_folder`).

    :param training: free-form training record (command, data size, seed, versions, loss).
    :param metrics: in-simulation or evaluation results to store with the model.
    :returns: the folder path.
    """
    card = {
        'name': name,
        'description': description,
        'terrain': terrain,
        'max_torque_nm': float(max_torque_nm),
        'default_delay_s': float(default_delay_s),
        'output_units': 'normalized torque in [-1, 1]; x max_torque_nm = N*m, flexion-positive',
        'weights_file': WEIGHTS_FILE,
        **code_card_fields(),
        'training': training,
        'metrics': metrics or {},
        'versions': environment_versions(),
    }
    tensors = {k: v.detach().cpu().contiguous().double().numpy()
               for k, v in network.state_dict().items()}
    return save_mlp_folder(folder, FOLDER_SPEC, card, tensors)


def resolve_model_path(model: str, models_dir: str | os.PathLike | None = None) -> Path:
    """Resolve ``model`` (a folder path, or a name under ``models_dir``) to a folder.

    ``models_dir`` defaults to ``$EXO_MODELS_DIR``, else ``models/`` of this repository.
    :raises ModelError: when neither exists.
    """
    candidate = Path(model).expanduser()
    if candidate.is_dir():
        return candidate
    base = Path(models_dir) if models_dir else default_models_dir()
    named = base / model
    if named.is_dir():
        return named
    raise ModelError(str(candidate), f"no model folder '{model}' (also looked in {base})")


def default_models_dir() -> Path:
    """Return ``$EXO_MODELS_DIR`` or the repository's ``models/`` folder."""
    env = os.environ.get('EXO_MODELS_DIR')
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'models').is_dir() and (parent / 'ros_ws').is_dir():
            return parent / 'models'
    return Path.cwd() / 'models'


def load_model(model: str | os.PathLike, models_dir: str | os.PathLike | None = None
               ) -> LoadedModel:
    """Load and validate a model folder (or a name under ``models_dir``).

    :raises ModelError: missing files, unreadable JSON, a card field that differs from the code,
        missing/extra/misshaped tensors, weights that do not match the card's digest, or
        non-finite weights.
    :warns UnverifiedWeightsWarning: the card has no weights digest (loaded unchecked).
    """
    folder = resolve_model_path(str(model), models_dir)
    loaded = load_mlp_folder(folder, FOLDER_SPEC, check_card=_check_card,
                             check_tensors=_check_tensors)
    tensors = {k: np.asarray(v, dtype=np.float64) for k, v in loaded.tensors.items()}
    return LoadedModel(folder, loaded.card, tensors, NumpyEcn(tensors))


def expected_tensor_shapes(architecture: dict = ARCHITECTURE) -> dict[str, tuple[int, ...]]:
    """State-dict name -> shape of the network ``architecture`` describes.

    The Linear layers sit at even positions of the module's Sequential (``net.0``, ``net.2``,
    ...), each with a (out, in) weight and an (out,) bias.
    """
    widths = [architecture['input_dim'], *architecture['hidden_sizes'],
              architecture['output_dim']]
    shapes: dict[str, tuple[int, ...]] = {}
    for k, (n_in, n_out) in enumerate(zip(widths[:-1], widths[1:])):
        shapes[f'net.{2 * k}.weight'] = (int(n_out), int(n_in))
        shapes[f'net.{2 * k}.bias'] = (int(n_out),)
    return shapes


def _check_card(card: dict, card_path: Path) -> None:
    require_equal(card, card_path, code_card_fields(), FOLDER_SPEC)
    max_torque = card.get('max_torque_nm')
    if isinstance(max_torque, bool) or not isinstance(max_torque, (int, float)) \
            or not 0 < max_torque <= 1000:
        raise ModelError(str(card_path), 'bad max torque', 'max_torque_nm', '0 < x <= 1000',
                         max_torque)


def _check_tensors(tensors: dict[str, np.ndarray], card: dict, weights_path: Path) -> None:
    expected = expected_tensor_shapes()
    for key in sorted(set(expected) | set(tensors)):
        found = tuple(tensors[key].shape) if key in tensors else None
        if expected.get(key) != found:
            raise ModelError(str(weights_path), 'tensor does not match the architecture', key,
                             expected.get(key), found)
