"""Human control policy for inference: a plain numpy MLP loaded from safetensors + a JSON card.

Files in a policy folder (``models/human_policy/``):
``policy_card.json`` (architecture, activation, obs normalization, obs/action names, training
info) and ``policy.safetensors`` (tensors ``layers.<i>.weight`` (out, in), ``layers.<i>.bias``,
float32, hidden layers then the action layer). Nothing is unpickled; the card carries the
weights' sha256 (files written and read by :mod:`exo_controller.core.mlp_folder`).

Inference: ``obs_n = clip((obs - obs_mean) / sqrt(obs_var + 1e-8), -clip_obs, clip_obs)``,
hidden = activation(W obs_n + b) per hidden layer, action = clip(W h + b, -1, 1) (the mean of
the Gaussian PPO policy, i.e. deterministic).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from exo_controller.core.mlp_folder import card_value, layer_stack, load_mlp_folder, \
    MlpFolderSpec, require_equal, save_mlp_folder
from exo_sim.core.hcn.env import ACTION_NAMES, OBS_NAMES
from exo_sim.core.errors import ConfigError, PolicyFileError

CARD_FILE = 'policy_card.json'
WEIGHTS_FILE = 'policy.safetensors'
POLICY_FORMAT_VERSION = 1
_ACTIVATIONS = {'tanh': np.tanh, 'relu': lambda x: np.maximum(x, 0.0)}
FOLDER_SPEC = MlpFolderSpec(kind='policy', card_file=CARD_FILE, weights_file=WEIGHTS_FILE,
                            error=PolicyFileError)


class WalkPolicy:
    """Deterministic MLP policy: ``policy(obs (23,)) -> action (6,)`` in [-1, 1]."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], *, activation: str,
                 obs_mean: np.ndarray, obs_var: np.ndarray, clip_obs: float,
                 card: dict | None = None) -> None:
        if activation not in _ACTIVATIONS:
            raise ConfigError(f'activation must be one of {sorted(_ACTIVATIONS)}, got '
                              f'{activation!r}')
        self.weights = [(np.asarray(w, np.float64), np.asarray(b, np.float64))
                        for w, b in weights]
        self.activation = activation
        self._act = _ACTIVATIONS[activation]
        self.obs_mean = np.asarray(obs_mean, np.float64)
        self.obs_scale = 1.0 / np.sqrt(np.asarray(obs_var, np.float64) + 1e-8)
        self.clip_obs = clip_obs
        self.card = card or {}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.clip((np.asarray(obs, np.float64) - self.obs_mean) * self.obs_scale,
                    -self.clip_obs, self.clip_obs)
        for w, b in self.weights[:-1]:
            x = self._act(w @ x + b)
        w, b = self.weights[-1]
        return np.clip(w @ x + b, -1.0, 1.0)


def save_policy(folder: str | os.PathLike, policy: WalkPolicy, card_extra: dict, *,
                observation_names: tuple[str, ...] = OBS_NAMES,
                action_names: tuple[str, ...] = ACTION_NAMES) -> Path:
    """Write ``policy_card.json`` + ``policy.safetensors`` into ``folder`` (created).

    :param observation_names, action_names: the environment's layouts (default the planar
        human's; :mod:`exo_sim.core.hcn.myoleg_env` has its own).
    """
    tensors = {}
    for i, (w, b) in enumerate(policy.weights):
        tensors[f'layers.{i}.weight'] = np.ascontiguousarray(w, np.float32)
        tensors[f'layers.{i}.bias'] = np.ascontiguousarray(b, np.float32)
    card = {
        'format_version': POLICY_FORMAT_VERSION,
        'kind': 'exo_sim human control policy (HCN), deterministic PPO actor mean',
        'architecture': {'layer_sizes': [int(policy.weights[0][0].shape[1])]
                         + [int(w.shape[0]) for w, _ in policy.weights],
                         'activation': policy.activation, 'output': 'linear, clipped to [-1, 1]'},
        'observation_names': list(observation_names), 'action_names': list(action_names),
        'obs_normalization': {'mean': [float(v) for v in policy.obs_mean],
                              'var': [float(v) for v in 1.0 / policy.obs_scale ** 2 - 1e-8],
                              'clip': policy.clip_obs, 'epsilon': 1e-8},
        **card_extra,
    }
    return save_mlp_folder(folder, FOLDER_SPEC, card, tensors)


def load_policy(folder: str | os.PathLike, *, observation_names: tuple[str, ...] = OBS_NAMES,
                action_names: tuple[str, ...] = ACTION_NAMES) -> WalkPolicy:
    """Load a policy folder; validates the card and the tensors against this code.

    :param observation_names, action_names: the layouts the card must name (default the
        planar human's).

    :raises PolicyFileError: (a :class:`~exo_controller.core.errors.ModelError`) files
        missing, unreadable JSON, a card field missing, mistyped or differing from the code
        (format version, observation/action names, architecture, normalization), missing or
        misshaped tensors, weights that do not match the card's digest, non-finite weights.
    :warns UnverifiedWeightsWarning: the card has no weights digest (loaded unchecked).
    """
    loaded = load_mlp_folder(folder, FOLDER_SPEC,
                             check_card=lambda card, path: _check_card(
                                 card, path, observation_names, action_names),
                             check_tensors=_check_tensors)
    card = loaded.card
    weights = layer_stack(loaded.tensors, card['architecture']['layer_sizes'],
                          loaded.path / WEIGHTS_FILE, FOLDER_SPEC)
    norm = card['obs_normalization']
    card['path'] = str(loaded.path)  # in memory only: where this policy was loaded from
    return WalkPolicy(weights, activation=card['architecture']['activation'],
                      obs_mean=np.array(norm['mean'], np.float64),
                      obs_var=np.array(norm['var'], np.float64),
                      clip_obs=float(norm['clip']), card=card)


def _check_card(card: dict, card_path: Path, obs_names: tuple[str, ...] = OBS_NAMES,
                action_names: tuple[str, ...] = ACTION_NAMES) -> None:
    require_equal(card, card_path, {'format_version': POLICY_FORMAT_VERSION,
                                    'observation_names': list(obs_names),
                                    'action_names': list(action_names)}, FOLDER_SPEC)
    sizes = card_value(card, card_path, 'architecture.layer_sizes', list, FOLDER_SPEC)
    if len(sizes) < 2 or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0
                                 for n in sizes) \
            or sizes[0] != len(obs_names) or sizes[-1] != len(action_names):
        raise PolicyFileError(str(card_path), 'card does not match the code',
                              'architecture.layer_sizes',
                              f'positive integers from {len(obs_names)} to {len(action_names)}',
                              sizes)
    activation = card_value(card, card_path, 'architecture.activation', str, FOLDER_SPEC)
    if activation not in _ACTIVATIONS:
        raise PolicyFileError(str(card_path), 'unknown activation', 'architecture.activation',
                              sorted(_ACTIVATIONS), activation)
    for key in ('mean', 'var'):
        field = f'obs_normalization.{key}'
        values = card_value(card, card_path, field, list, FOLDER_SPEC)
        if len(values) != len(obs_names) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                and (key == 'mean' or v >= 0) for v in values):
            raise PolicyFileError(str(card_path), 'bad observation normalization', field,
                                  f'{len(obs_names)} finite numbers'
                                  + (' >= 0' if key == 'var' else ''), values)
    clip = card_value(card, card_path, 'obs_normalization.clip', (int, float), FOLDER_SPEC)
    if not (np.isfinite(clip) and clip > 0):
        raise PolicyFileError(str(card_path), 'bad observation clip', 'obs_normalization.clip',
                              'a finite number > 0', clip)


def _check_tensors(tensors: dict[str, np.ndarray], card: dict, weights_path: Path) -> None:
    layer_stack(tensors, card['architecture']['layer_sizes'], weights_path, FOLDER_SPEC)


def average_policies(policies: list[WalkPolicy]) -> WalkPolicy:
    """Average the parameters of policies of one architecture (checkpoint averaging).

    Every layer's weights and biases and the observation normalization (mean, variance) are
    the arithmetic means over ``policies`` (checkpoints of one training run, whose
    normalization statistics differ little); the returned policy has an empty card.

    :raises ConfigError: no policy. :raises PolicyFileError: architectures, activations or
        observation clips differ (naming the policy that differs from the first).
    """
    if not policies:
        raise ConfigError('average_policies needs at least one policy, got none')
    first = policies[0]

    def layout(p: WalkPolicy) -> dict:
        return {'layer_shapes': [(w.shape, b.shape) for w, b in p.weights],
                'activation': p.activation, 'clip_obs': p.clip_obs}

    for p in policies[1:]:
        if layout(p) != layout(first):
            raise PolicyFileError(p.card.get('path', '?'), 'policies to average differ in '
                                  'architecture, activation or observation clip from '
                                  f'{first.card.get("path", "?")}', 'architecture',
                                  layout(first), layout(p))
    shapes = layout(first)['layer_shapes']
    weights = [(np.mean([p.weights[i][0] for p in policies], axis=0),
                np.mean([p.weights[i][1] for p in policies], axis=0))
               for i in range(len(shapes))]
    obs_var = np.mean([1.0 / p.obs_scale ** 2 - 1e-8 for p in policies], axis=0)
    return WalkPolicy(weights, activation=first.activation,
                      obs_mean=np.mean([p.obs_mean for p in policies], axis=0),
                      obs_var=obs_var, clip_obs=first.clip_obs)
