"""Human control policy for inference: a plain numpy MLP loaded from safetensors + a JSON card.

Files in a policy folder (``models/human_policy/``):
``policy_card.json`` (architecture, activation, obs normalization, obs/action names, training
info) and ``policy.safetensors`` (tensors ``layers.<i>.weight`` (out, in), ``layers.<i>.bias``,
float32, hidden layers then the action layer). Nothing is unpickled.

Inference: ``obs_n = clip((obs - obs_mean) / sqrt(obs_var + 1e-8), -clip_obs, clip_obs)``,
hidden = activation(W obs_n + b) per hidden layer, action = clip(W h + b, -1, 1) (the mean of
the Gaussian PPO policy, i.e. deterministic).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file, save_file

from exo_sim.core.env import ACTION_NAMES, OBS_NAMES
from exo_sim.core.errors import PolicyFileError

CARD_FILE = 'policy_card.json'
WEIGHTS_FILE = 'policy.safetensors'
POLICY_FORMAT_VERSION = 1
_ACTIVATIONS = {'tanh': np.tanh, 'relu': lambda x: np.maximum(x, 0.0)}


class WalkPolicy:
    """Deterministic MLP policy: ``policy(obs (23,)) -> action (6,)`` in [-1, 1]."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], *, activation: str,
                 obs_mean: np.ndarray, obs_var: np.ndarray, clip_obs: float,
                 card: dict | None = None) -> None:
        if activation not in _ACTIVATIONS:
            raise PolicyFileError(f'activation must be one of {sorted(_ACTIVATIONS)}, got '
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


def save_policy(folder: str | os.PathLike, policy: WalkPolicy, card_extra: dict) -> Path:
    """Write ``policy_card.json`` + ``policy.safetensors`` into ``folder`` (created)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tensors = {}
    for i, (w, b) in enumerate(policy.weights):
        tensors[f'layers.{i}.weight'] = np.ascontiguousarray(w, np.float32)
        tensors[f'layers.{i}.bias'] = np.ascontiguousarray(b, np.float32)
    save_file(tensors, str(folder / WEIGHTS_FILE))
    card = {
        'format_version': POLICY_FORMAT_VERSION,
        'kind': 'exo_sim human control policy (HCN), deterministic PPO actor mean',
        'architecture': {'layer_sizes': [int(policy.weights[0][0].shape[1])]
                         + [int(w.shape[0]) for w, _ in policy.weights],
                         'activation': policy.activation, 'output': 'linear, clipped to [-1, 1]'},
        'observation_names': list(OBS_NAMES), 'action_names': list(ACTION_NAMES),
        'obs_normalization': {'mean': [float(v) for v in policy.obs_mean],
                              'var': [float(v) for v in 1.0 / policy.obs_scale ** 2 - 1e-8],
                              'clip': policy.clip_obs, 'epsilon': 1e-8},
        **card_extra,
    }
    (folder / CARD_FILE).write_text(json.dumps(card, indent=2) + '\n')
    return folder


def load_policy(folder: str | os.PathLike) -> WalkPolicy:
    """Load a policy folder; validates names and shapes against this code.

    :raises PolicyFileError: files missing, observation/action layout differs, bad shapes.
    """
    folder = Path(folder)
    card_path, w_path = folder / CARD_FILE, folder / WEIGHTS_FILE
    for p in (card_path, w_path):
        if not p.is_file():
            raise PolicyFileError(f'{p}: missing (a policy folder holds {CARD_FILE} and '
                                  f'{WEIGHTS_FILE})')
    card = json.loads(card_path.read_text())
    if card.get('format_version') != POLICY_FORMAT_VERSION:
        raise PolicyFileError(f'{card_path}: format_version {card.get("format_version")}, '
                              f'expected {POLICY_FORMAT_VERSION}')
    for key, names in (('observation_names', OBS_NAMES), ('action_names', ACTION_NAMES)):
        if card.get(key) != list(names):
            raise PolicyFileError(f'{card_path}: {key} differ from the code: expected '
                                  f'{list(names)}, found {card.get(key)}')
    tensors = load_file(str(w_path))
    n = len(card['architecture']['layer_sizes']) - 1
    try:
        weights = [(tensors[f'layers.{i}.weight'], tensors[f'layers.{i}.bias'])
                   for i in range(n)]
    except KeyError as err:
        raise PolicyFileError(f'{w_path}: missing tensor {err}') from err
    sizes = card['architecture']['layer_sizes']
    for i, (w, b) in enumerate(weights):
        if w.shape != (sizes[i + 1], sizes[i]) or b.shape != (sizes[i + 1],):
            raise PolicyFileError(f'{w_path}: layer {i} has shape {w.shape}/{b.shape}, '
                                  f'expected {(sizes[i + 1], sizes[i])}')
    norm = card['obs_normalization']
    card['path'] = str(folder)  # in memory only: where this policy was loaded from
    return WalkPolicy(weights, activation=card['architecture']['activation'],
                      obs_mean=np.array(norm['mean']), obs_var=np.array(norm['var']),
                      clip_obs=float(norm['clip']), card=card)


def average_policies(policies: list[WalkPolicy]) -> WalkPolicy:
    """Average the parameters of policies of one architecture (checkpoint averaging).

    Every layer's weights and biases and the observation normalization (mean, variance) are
    the arithmetic means over ``policies`` (checkpoints of one training run, whose
    normalization statistics differ little); the returned policy has an empty card.

    :raises PolicyFileError: fewer than one policy, or architectures or activations differ.
    """
    if not policies:
        raise PolicyFileError('average_policies needs at least one policy')
    first = policies[0]
    shapes = [(w.shape, b.shape) for w, b in first.weights]
    for p in policies[1:]:
        if [(w.shape, b.shape) for w, b in p.weights] != shapes or \
                p.activation != first.activation or p.clip_obs != first.clip_obs:
            raise PolicyFileError('policies to average differ in architecture, activation or '
                                  f'observation clip: {p.card.get("path", "?")} vs '
                                  f'{first.card.get("path", "?")}')
    weights = [(np.mean([p.weights[i][0] for p in policies], axis=0),
                np.mean([p.weights[i][1] for p in policies], axis=0))
               for i in range(len(shapes))]
    obs_var = np.mean([1.0 / p.obs_scale ** 2 - 1e-8 for p in policies], axis=0)
    return WalkPolicy(weights, activation=first.activation,
                      obs_mean=np.mean([p.obs_mean for p in policies], axis=0),
                      obs_var=obs_var, clip_obs=first.clip_obs)
