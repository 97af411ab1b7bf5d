"""Automatic terrain selection (``model:=auto``): which ECN to run, from the kinematics alone.

Once per 100 Hz control period the caller passes the 32 kinematic features of the current
history (:mod:`exo_controller.core.features` layout; a 33rd entry, the delay parameter, is
ignored). Only the newest sample of each window is used (angle rad and velocity rad/s of the 4
joints, flexion-positive), so the selector sees every sample exactly once.

Strides. :class:`StrideAccumulator` cuts the stream into strides at the maximum flexion of the
right hip (its velocity crossing from > 0 to <= 0 while the angle is above the previous
stride's mean), no sooner than ``min_stride_s`` after the previous cut. A stride longer than
``max_stride_s`` (standing, shuffling) is discarded. Over each stride it keeps running sums, so
a push costs a few numpy operations; at the cut it returns the stride's
:data:`STRIDE_FEATURES` (means, standard deviations, minima and maxima of the angles, standard
deviations of the velocities, the stride duration). Statistics over a whole stride do not
depend on where the stride starts, so the exact cut point matters little.

Decision. At each stride end a small classifier (standardization, then an MLP with ReLU hidden
layers and a softmax output over :attr:`TerrainSelector.model_names`) *votes* for the terrain
whose probability is at least ``vote_probability``; a less certain stride casts no vote. The
selector switches to a terrain after ``hysteresis_strides`` consecutive votes for it; a vote for
another terrain or an uncertain stride starts the count again. Hence:

* it never switches more than once per ``hysteresis_strides`` strides, and a stride whose
  probability stays between ``1 - vote_probability`` and ``vote_probability`` (a boundary case)
  never moves it: no chatter;
* on a clear change it switches at the end of the ``hysteresis_strides``-th stride that lies
  wholly on the new terrain, i.e. within ``hysteresis_strides + 1`` strides of the change (the
  stride during which the terrain changed may vote either way).

Out of distribution: with ``max_input_distance`` set, a stride whose standardized features lie
farther than that from the training strides' mean (root mean square z-score) casts no vote and
starts the count again, so a gait unlike every simulated one (a real wearer whose kinematics
the simulator does not produce) keeps the model it has instead of being forced into a class.

It starts (and restarts after :meth:`TerrainSelector.reset`) with ``initial_model``
(``ecn_level``). A non-finite sample discards the stride in progress (a sensor fault is no gait).

Folder ``models/terrain_selector/``: ``model_card.json`` + ``weights.safetensors`` written and
read by :mod:`exo_controller.core.mlp_folder` (sha256 of the weights in the card). Tensors:
``input.mean`` and ``input.scale`` (standardization of the stride features) and
``layers.<i>.weight`` (out, in) / ``layers.<i>.bias`` (out,). No torch is needed at run time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import os
from pathlib import Path

import numpy as np

from exo_controller.core.errors import ModelError
from exo_controller.core.features import (HISTORY_LEN, JOINT_NAMES, N_FEATURES, N_JOINTS,
                                          SAMPLE_RATE_HZ, feature_names)
from exo_controller.core.mlp_folder import (card_value, environment_versions, layer_stack,
                                            load_mlp_folder, MlpFolderSpec, require_equal,
                                            save_mlp_folder)

CARD_FILE = 'model_card.json'
WEIGHTS_FILE = 'weights.safetensors'
CARD_FORMAT_VERSION = 1
FOLDER_SPEC = MlpFolderSpec(kind='terrain selector', card_file=CARD_FILE,
                            weights_file=WEIGHTS_FILE)
#: Folder name of the shipped selector under ``models/``.
SELECTOR_NAME = 'terrain_selector'
#: ECN names the selector may pick (model_io contract names), the order of a default card.
DEFAULT_MODEL_NAMES: tuple[str, ...] = ('ecn_level', 'ecn_incline_5', 'ecn_incline_10',
                                        'ecn_decline_5', 'ecn_decline_10')
#: Kinematic features the selector reads: the 32 of the ECN input without the delay parameter.
N_KINEMATIC = N_FEATURES - 1
_NEWEST = slice((HISTORY_LEN - 1) * 2 * N_JOINTS, HISTORY_LEN * 2 * N_JOINTS)
#: Channels of the newest sample, (joint, quantity) in feature order: hip_l angle, hip_l
#: velocity, hip_r angle, ... (the last 8 of the 32 kinematic features).
_ANGLES = np.arange(0, 2 * N_JOINTS, 2)
_VELOCITIES = _ANGLES + 1
_HIP_R = JOINT_NAMES.index('hip_flexion_r')


def _stride_feature_names() -> tuple[str, ...]:
    names = [f'{j}.angle.mean' for j in JOINT_NAMES]
    names += [f'{j}.angle.std' for j in JOINT_NAMES]
    names += [f'{j}.angle.min' for j in JOINT_NAMES]
    names += [f'{j}.angle.max' for j in JOINT_NAMES]
    names += [f'{j}.velocity.std' for j in JOINT_NAMES]
    names.append('stride_duration_s')
    return tuple(names)


#: Per-stride classifier inputs (rad, rad/s, s), the order of ``input.mean`` and of the first
#: layer's columns; stored in the card and checked on load.
STRIDE_FEATURES: tuple[str, ...] = _stride_feature_names()


@dataclass(frozen=True)
class SelectionConfig:
    """Stride cutting and hysteresis settings (stored in the card's ``selection``).

    :param hysteresis_strides: consecutive confident votes needed to switch (>= 1).
    :param vote_probability: class probability a stride needs to vote, in (0.5, 1].
    :param min_stride_s: shortest stride accepted, s (also the refractory time of a cut).
    :param max_stride_s: a longer stride is discarded, s.
    :param initial_model: model name at start and after a reset.
    :param max_input_distance: a stride whose standardized features lie farther than this from
        the training mean (root mean square of the z-scores) casts no vote: the classifier only
        decides on gaits like those it was trained on; None = no limit.
    """

    hysteresis_strides: int = 2
    vote_probability: float = 0.7
    min_stride_s: float = 0.5
    max_stride_s: float = 2.5
    initial_model: str = 'ecn_level'
    max_input_distance: float | None = None

    def __post_init__(self) -> None:
        ok = (isinstance(self.hysteresis_strides, int) and self.hysteresis_strides >= 1
              and 0.5 < self.vote_probability <= 1.0
              and 0.1 <= self.min_stride_s < self.max_stride_s <= 10.0
              and (self.max_input_distance is None or self.max_input_distance > 0))
        if not ok:
            raise ValueError('selection settings out of range: need hysteresis_strides >= 1, '
                             '0.5 < vote_probability <= 1, 0.1 <= min_stride_s < max_stride_s '
                             f'<= 10 s, max_input_distance > 0 or None; found {self}')

    def as_card(self) -> dict:
        """Card ``selection`` fields."""
        return {'hysteresis_strides': self.hysteresis_strides,
                'vote_probability': self.vote_probability, 'min_stride_s': self.min_stride_s,
                'max_stride_s': self.max_stride_s, 'initial_model': self.initial_model,
                'max_input_distance': self.max_input_distance}


class StrideAccumulator:
    """Cut a 100 Hz stream of newest samples into strides and summarize each (module doc).

    :param min_stride_s: shortest stride, s. :param max_stride_s: longest stride kept, s.
    :param sample_rate_hz: rate of :meth:`push` calls.
    """

    def __init__(self, min_stride_s: float = 0.5, max_stride_s: float = 2.5,
                 sample_rate_hz: float = SAMPLE_RATE_HZ) -> None:
        self.sample_rate_hz = float(sample_rate_hz)
        self._min_n = int(round(min_stride_s * sample_rate_hz))
        self._max_n = int(round(max_stride_s * sample_rate_hz))
        self.restart()

    def restart(self) -> None:
        """Forget the stride in progress and the previous velocity (after a gap or a fault)."""
        self._started = False
        self._n = 0
        self._sum = np.zeros(2 * N_JOINTS)
        self._sum_sq = np.zeros(2 * N_JOINTS)
        self._min = np.full(N_JOINTS, np.inf)
        self._max = np.full(N_JOINTS, -np.inf)
        self._prev_velocity = np.nan
        self._cut_angle = -np.inf

    def push(self, sample: np.ndarray) -> np.ndarray | None:
        """Add one newest sample (8,) = (angle, velocity) per joint in feature order.

        :returns: the :data:`STRIDE_FEATURES` (21,) of the stride that this sample ends, else
            None.
        """
        velocity = sample[2 * _HIP_R + 1]
        cut = (self._prev_velocity > 0.0 >= velocity
               and (not self._started or self._n >= self._min_n)
               and sample[2 * _HIP_R] > self._cut_angle)
        self._prev_velocity = velocity
        out = None
        if cut:
            if self._started:
                out = self._summary()
            self._started = True
            self._reset_sums()
        self._n += 1
        if self._started:
            self._sum += sample
            self._sum_sq += sample * sample
            angles = sample[_ANGLES]
            np.minimum(self._min, angles, out=self._min)
            np.maximum(self._max, angles, out=self._max)
            if self._n > self._max_n:
                self._started = False
        return out

    def _reset_sums(self) -> None:
        self._n = 0
        self._sum[:] = 0.0
        self._sum_sq[:] = 0.0
        self._min[:] = np.inf
        self._max[:] = -np.inf

    def _summary(self) -> np.ndarray:
        n = self._n
        mean = self._sum / n
        std = np.sqrt(np.maximum(self._sum_sq / n - mean * mean, 0.0))
        # the next cut must be near a maximum of this gait, not a wiggle below its mean
        self._cut_angle = mean[2 * _HIP_R]
        return np.concatenate([mean[_ANGLES], std[_ANGLES], self._min, self._max,
                               std[_VELOCITIES], [n / self.sample_rate_hz]])


def stride_table(angle_rad: np.ndarray, velocity_rad_s: np.ndarray, *,
                 min_stride_s: float = 0.5, max_stride_s: float = 2.5
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Run a :class:`StrideAccumulator` over a whole 100 Hz sequence (training and tests).

    :param angle_rad, velocity_rad_s: (N, 4) JOINT_NAMES order; a non-finite row restarts it.
    :returns: (S, 21) stride features and (S,) index of the sample that ended each stride.
    """
    acc = StrideAccumulator(min_stride_s, max_stride_s)
    samples = np.stack([np.asarray(angle_rad, float), np.asarray(velocity_rad_s, float)],
                       axis=-1).reshape(len(angle_rad), -1)
    rows, ends = [], []
    for i, sample in enumerate(samples):
        if not np.isfinite(sample).all():
            acc.restart()
            continue
        out = acc.push(sample)
        if out is not None:
            rows.append(out)
            ends.append(i)
    table = np.array(rows) if rows else np.empty((0, len(STRIDE_FEATURES)))
    return table, np.array(ends, dtype=np.int64)


class StrideClassifier:
    """Standardize -> MLP (ReLU hidden, softmax output): stride features -> probabilities.

    :param mean, scale: (21,) standardization (``scale`` > 0).
    :param layers: ``[(W (out, in), b (out,)), ...]``, input first.
    """

    def __init__(self, mean: np.ndarray, scale: np.ndarray,
                 layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.inv_scale = 1.0 / np.asarray(scale, dtype=np.float64)
        self.layers = [(np.asarray(w, np.float64), np.asarray(b, np.float64))
                       for w, b in layers]

    def distance(self, stride_features: np.ndarray) -> np.ndarray:
        """Root mean square z-score of (21,) or (S, 21) stride features: () or (S,)."""
        z = (np.asarray(stride_features, dtype=np.float64) - self.mean) * self.inv_scale
        return np.sqrt((z * z).mean(axis=-1))

    def probabilities(self, stride_features: np.ndarray) -> np.ndarray:
        """(21,) or (S, 21) stride features -> (C,) or (S, C) class probabilities."""
        x = (np.asarray(stride_features, dtype=np.float64) - self.mean) * self.inv_scale
        last = len(self.layers) - 1
        for k, (w, b) in enumerate(self.layers):
            x = x @ w.T + b
            if k < last:
                x = np.maximum(x, 0.0)
        x = x - x.max(axis=-1, keepdims=True)
        e = np.exp(x)
        return e / e.sum(axis=-1, keepdims=True)


class TerrainSelector:
    """Pick the ECN to run now from the kinematic history (module doc).

    :param model_names: ECN names in the classifier's output order.
    :param classifier: stride features -> probabilities over ``model_names``.
    :param config: stride and hysteresis settings.
    """

    def __init__(self, model_names: Sequence[str], classifier: StrideClassifier,
                 config: SelectionConfig = SelectionConfig(), card: Mapping | None = None,
                 path: Path | None = None) -> None:
        self.model_names: tuple[str, ...] = tuple(model_names)
        if config.initial_model not in self.model_names:
            raise ValueError(f'initial model {config.initial_model!r} is not one of '
                             f'{self.model_names}')
        self.classifier = classifier
        self.config = config
        self.card = dict(card or {})
        self.path = path
        self._acc = StrideAccumulator(config.min_stride_s, config.max_stride_s)
        self.reset()

    @classmethod
    def from_folder(cls, path: str | os.PathLike) -> TerrainSelector:
        """Load and validate ``models/terrain_selector/`` (or another selector folder).

        :raises ModelError: not a folder, card or weights missing or unreadable, a card field
            that differs from this code (feature layout, stride features, rate), bad selection
            settings, tensors that do not fit the architecture, a digest mismatch or non-finite
            weights; the message names the file and the field.
        """
        loaded = load_mlp_folder(path, FOLDER_SPEC, check_card=_check_card,
                                 check_tensors=_check_tensors)
        card = loaded.card
        sizes = list(card['architecture']['layer_sizes'])
        layers = layer_stack({k: v for k, v in loaded.tensors.items() if k.startswith('layers.')},
                             sizes, loaded.path / WEIGHTS_FILE, FOLDER_SPEC)
        classifier = StrideClassifier(loaded.tensors['input.mean'],
                                      loaded.tensors['input.scale'], layers)
        return cls(card['model_names'], classifier, _selection(card, loaded.path / CARD_FILE),
                   card=card, path=loaded.path)

    def reset(self) -> None:
        """Start again: ``initial_model``, no stride in progress, no votes."""
        self._current = self.config.initial_model
        self._acc.restart()
        self._candidate: int | None = None
        self._votes = 0
        self.strides = 0
        self.rejected = 0
        self.switches = 0
        self.last_probabilities: np.ndarray | None = None

    def interrupt(self) -> None:
        """Drop the stride in progress (history broken: input gap, fault); keep the model."""
        self._acc.restart()

    @property
    def current(self) -> str:
        """Model name the selector returns now."""
        return self._current

    def update(self, features_32: np.ndarray) -> str:
        """Take one control period's kinematic features; return the model name to run now.

        :param features_32: (32,) kinematic features of the current 4-sample history (or the
            (33,) ECN input; its delay parameter is ignored), features.py layout.
        :raises ValueError: another shape.
        """
        x = np.asarray(features_32, dtype=np.float64)
        if x.shape != (N_KINEMATIC,) and x.shape != (N_FEATURES,):
            raise ValueError(f'expected ({N_KINEMATIC},) kinematic features (or the '
                             f'({N_FEATURES},) ECN input), found shape {x.shape}')
        sample = x[_NEWEST]
        if not np.isfinite(sample).all():
            self._acc.restart()
            return self._current
        stride = self._acc.push(sample)
        if stride is not None:
            limit = self.config.max_input_distance
            if limit is not None and self.classifier.distance(stride) > limit:
                self.strides += 1
                self.rejected += 1
                self.last_probabilities = None
                self._candidate, self._votes = None, 0
            else:
                self._vote(self.classifier.probabilities(stride))
        return self._current

    def _vote(self, probabilities: np.ndarray) -> None:
        self.strides += 1
        self.last_probabilities = probabilities
        best = int(np.argmax(probabilities))
        if probabilities[best] < self.config.vote_probability \
                or self.model_names[best] == self._current:
            self._candidate, self._votes = None, 0
            return
        if best == self._candidate:
            self._votes += 1
        else:
            self._candidate, self._votes = best, 1
        if self._votes >= self.config.hysteresis_strides:
            self._current = self.model_names[best]
            self._candidate, self._votes = None, 0
            self.switches += 1


def code_card_fields() -> dict:
    """Card fields that must equal what this code computes (checked on load)."""
    return {'card_format_version': CARD_FORMAT_VERSION,
            'feature_layout': feature_names()[:N_KINEMATIC],
            'joint_names': list(JOINT_NAMES),
            'sample_rate_hz': SAMPLE_RATE_HZ,
            'stride_features': list(STRIDE_FEATURES)}


def save_selector(folder: str | os.PathLike, *, model_names: Sequence[str], mean: np.ndarray,
                  scale: np.ndarray, layers: Sequence[tuple[np.ndarray, np.ndarray]],
                  config: SelectionConfig, training: dict, metrics: dict | None = None,
                  description: str = '') -> Path:
    """Write a selector folder (card + safetensors, digest in the card).

    :param layers: ``[(W (out, in), b (out,)), ...]``; the first ``in`` is 21, the last
        ``out`` is ``len(model_names)``.
    """
    sizes = [int(layers[0][0].shape[1])] + [int(w.shape[0]) for w, _ in layers]
    card = {'name': SELECTOR_NAME, 'description': description,
            'model_names': list(model_names),
            **code_card_fields(),
            'architecture': {'layer_sizes': sizes, 'hidden_activation': 'relu',
                             'output_activation': 'softmax'},
            'selection': config.as_card(),
            'weights_file': WEIGHTS_FILE,
            'training': training, 'metrics': metrics or {},
            'versions': environment_versions()}
    tensors = {'input.mean': np.asarray(mean, np.float64),
               'input.scale': np.asarray(scale, np.float64)}
    for i, (w, b) in enumerate(layers):
        tensors[f'layers.{i}.weight'] = np.asarray(w, np.float64)
        tensors[f'layers.{i}.bias'] = np.asarray(b, np.float64)
    return save_mlp_folder(folder, FOLDER_SPEC, card, tensors)


def _selection(card: Mapping, card_path: Path) -> SelectionConfig:
    raw = card_value(card, card_path, 'selection', dict, FOLDER_SPEC)
    try:
        return SelectionConfig(
            hysteresis_strides=raw['hysteresis_strides'],
            vote_probability=float(raw['vote_probability']),
            min_stride_s=float(raw['min_stride_s']), max_stride_s=float(raw['max_stride_s']),
            initial_model=str(raw['initial_model']),
            max_input_distance=(None if raw.get('max_input_distance') is None
                                else float(raw['max_input_distance'])))
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(str(card_path), f'bad selection settings ({exc})', 'selection',
                         'hysteresis_strides, vote_probability, min_stride_s, max_stride_s, '
                         'initial_model in range', raw) from None


def _check_card(card: dict, card_path: Path) -> None:
    require_equal(card, card_path, code_card_fields(), FOLDER_SPEC)
    names = card_value(card, card_path, 'model_names', list, FOLDER_SPEC)
    if len(names) < 2 or len(set(names)) != len(names) \
            or not all(isinstance(n, str) and n for n in names):
        raise ModelError(str(card_path), 'model_names must be two or more distinct names',
                         'model_names', 'distinct names', names)
    sizes = card_value(card, card_path, 'architecture.layer_sizes', list, FOLDER_SPEC)
    if len(sizes) < 2 or not all(isinstance(s, int) and not isinstance(s, bool) and s > 0
                                 for s in sizes) \
            or sizes[0] != len(STRIDE_FEATURES) or sizes[-1] != len(names):
        raise ModelError(str(card_path), 'layer sizes do not fit the stride features and the '
                         'model names', 'architecture.layer_sizes',
                         f'[{len(STRIDE_FEATURES)}, ..., {len(names)}]', sizes)
    selection = _selection(card, card_path)
    if selection.initial_model not in names:
        raise ModelError(str(card_path), 'initial model is not one of model_names',
                         'selection.initial_model', names, selection.initial_model)


def _check_tensors(tensors: dict[str, np.ndarray], card: dict, weights_path: Path) -> None:
    n = len(STRIDE_FEATURES)
    for key in ('input.mean', 'input.scale'):
        found = tuple(tensors[key].shape) if key in tensors else None
        if found != (n,):
            raise ModelError(str(weights_path), 'standardization tensor missing or misshaped',
                             key, (n,), found)
    if not (tensors['input.scale'] > 0).all():
        raise ModelError(str(weights_path), 'standardization scale must be > 0',
                         'input.scale', '> 0', float(tensors['input.scale'].min()))
    layer_tensors = {k: v for k, v in tensors.items() if k.startswith('layers.')}
    extra = sorted(set(tensors) - set(layer_tensors) - {'input.mean', 'input.scale'})
    if extra:
        raise ModelError(str(weights_path), 'unexpected tensor', extra[0], None,
                         tuple(tensors[extra[0]].shape))
    layer_stack(layer_tensors, list(card['architecture']['layer_sizes']), weights_path,
                FOLDER_SPEC)
