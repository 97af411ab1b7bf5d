"""Fit the terrain selector's stride classifier on simulated walks and measure it.

Data: the walk files of :mod:`exo_sim.core.terrain.data`. Each walk is cut into strides by the
run-time code (:func:`exo_controller.core.terrain_selector.stride_table`); strides that end in
the first ``warmup_s`` of a walk (start transient) are dropped. One row per stride: the 21
:data:`~exo_controller.core.terrain_selector.STRIDE_FEATURES`, label = the walk's terrain.

Fit: standardization on the training strides, then a softmax MLP (21 -> hidden -> 5, ReLU) by
L-BFGS on the class-balanced cross-entropy with weight decay, float64, seeded. The
hidden width (0 = multinomial logistic regression) and the weight decay are chosen by
leave-one-training-seed-out accuracy; the test seeds only report.

Measured (:func:`measure`): the per-stride confusion matrix on the test walks, the online
selection there (the :class:`~exo_controller.core.terrain_selector.TerrainSelector` run sample
by sample: share of samples on the right model after the first strides, switches per walk) and
the switching latency on the level -> ramp -> level sequences, in strides after each seam.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
import time
from typing import Callable

import numpy as np

from exo_controller.core.features import build_feature_windows
from exo_controller.core.model_io import MODEL_NAMES
from exo_controller.core.terrain_selector import (SelectionConfig, STRIDE_FEATURES,
                                                  StrideClassifier, TerrainSelector,
                                                  stride_table)
from exo_sim.core.errors import ConfigError
from exo_sim.core.terrain.data import concatenate_at_strides, load_walk, TERRAINS

#: Strides ending this early in a walk are dropped (the reference-state start), s.
WARMUP_S = 2.0
#: Hidden widths tried (0 = no hidden layer: multinomial logistic regression).
HIDDEN_CHOICES: tuple[int, ...] = (0, 16)
#: Quantile of the training strides' input distances that limits a voting stride.
DISTANCE_QUANTILE = 0.99
#: Weight decays tried (times the sum of squared weights).
WEIGHT_DECAYS: tuple[float, ...] = (1e-3, 1e-2, 1e-1)


@dataclass
class StrideSet:
    """Stride rows of many walks: features (S, 21), label (S,) terrain index, walk (S,)."""

    features: np.ndarray
    label: np.ndarray
    walk: np.ndarray
    seed: np.ndarray


def load_split(folder: str | Path, split: str) -> list[dict]:
    """Walk files of one split, sorted by name."""
    paths = sorted(Path(folder).glob(f'{split}_*.npz'))
    return [load_walk(p) for p in paths]


def stride_set(walks: list[dict], *, warmup_s: float = WARMUP_S) -> StrideSet:
    """Cut every walk into strides (run-time code) and label them with the walk's terrain."""
    rows, labels, walk_ids, seeds = [], [], [], []
    for w, walk in enumerate(walks):
        table, ends = stride_table(walk['angle_rad'], walk['velocity_rad_s'])
        keep = ends >= int(round(warmup_s * 100))
        rows.append(table[keep])
        labels += [TERRAINS.index(walk['meta']['terrain'])] * int(keep.sum())
        walk_ids += [w] * int(keep.sum())
        seeds += [walk['meta']['data_seed']] * int(keep.sum())
    features = np.concatenate(rows) if rows else np.empty((0, len(STRIDE_FEATURES)))
    return StrideSet(features, np.array(labels, dtype=np.int64),
                     np.array(walk_ids, dtype=np.int64), np.array(seeds, dtype=np.int64))


def fit_classifier(features: np.ndarray, labels: np.ndarray, *, hidden: int, seed: int = 0,
                   weight_decay: float = 1e-3, max_iter: int = 500) -> StrideClassifier:
    """Fit a softmax classifier (see module doc); returns the numpy run-time form.

    Minimizes the class-balanced mean cross-entropy plus ``weight_decay`` times the sum of
    squared weights (biases free) with L-BFGS (scipy), float64; the initial weights are drawn
    from ``seed``.
    """
    from scipy.optimize import minimize

    n_classes = len(TERRAINS)
    mean = features.mean(axis=0)
    scale = features.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    x = (features - mean) / scale
    onehot = np.eye(n_classes)[labels]
    counts = np.bincount(labels, minlength=n_classes).astype(float)
    class_w = np.where(counts > 0, 1.0 / (n_classes * np.maximum(counts, 1)), 0.0)
    row_w = class_w[labels] / class_w[labels].sum()
    sizes = [x.shape[1]] + ([hidden] if hidden else []) + [n_classes]
    shapes = [(o, i) for i, o in zip(sizes, sizes[1:])]
    rng = np.random.default_rng(seed)
    theta0 = np.concatenate([np.concatenate([rng.normal(size=o * i) / np.sqrt(i), np.zeros(o)])
                             for o, i in shapes])

    def unpack(theta):
        layers, k = [], 0
        for o, i in shapes:
            w = theta[k:k + o * i].reshape(o, i)
            k += o * i
            layers.append((w, theta[k:k + o]))
            k += o
        return layers

    def loss_grad(theta):
        layers = unpack(theta)
        acts = [x]
        for n, (w, b) in enumerate(layers):
            z = acts[-1] @ w.T + b
            acts.append(np.maximum(z, 0.0) if n < len(layers) - 1 else z)
        logits = acts[-1] - acts[-1].max(axis=1, keepdims=True)
        logp = logits - np.log(np.exp(logits).sum(axis=1, keepdims=True))
        loss = -(row_w * (onehot * logp).sum(axis=1)).sum()
        delta = (np.exp(logp) - onehot) * row_w[:, None]
        grads = []
        for n in range(len(layers) - 1, -1, -1):
            w, _ = layers[n]
            grads.append((delta.T @ acts[n] + 2 * weight_decay * w, delta.sum(axis=0)))
            if n:
                delta = (delta @ w) * (acts[n] > 0)
        loss += weight_decay * sum((w * w).sum() for w, _ in layers)
        grad = np.concatenate([np.concatenate([gw.ravel(), gb]) for gw, gb in grads[::-1]])
        return loss, grad

    res = minimize(loss_grad, theta0, jac=True, method='L-BFGS-B',
                   options={'maxiter': max_iter})
    return StrideClassifier(mean, scale, [(w.copy(), b.copy()) for w, b in unpack(res.x)])


def confusion(true: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """(5, 5) counts: row = true terrain, column = predicted (TERRAINS order)."""
    out = np.zeros((len(TERRAINS), len(TERRAINS)), dtype=np.int64)
    np.add.at(out, (true, predicted), 1)
    return out


def choose_settings(train: StrideSet, *, seed: int = 0
                    ) -> tuple[tuple[int, float], dict[str, float]]:
    """Pick (hidden width, weight decay) by leave-one-training-seed-out accuracy.

    Each fold fits on the strides of all training seeds but one and scores the balanced
    accuracy (mean over terrains of the share right) on the one left out; the settings with
    the best mean score win (ties: the smaller model, then the stronger decay).
    """
    seeds = sorted(set(train.seed.tolist()))
    if len(seeds) < 2:
        raise ConfigError(f'need walks of >= 2 training seeds to choose the model, found '
                          f'{seeds}')
    scores: dict[tuple[int, float], float] = {}
    for hidden in HIDDEN_CHOICES:
        for decay in WEIGHT_DECAYS:
            fold_scores = []
            for left_out in seeds:
                val = train.seed == left_out
                clf = fit_classifier(train.features[~val], train.label[~val], hidden=hidden,
                                     seed=seed, weight_decay=decay)
                pred = clf.probabilities(train.features[val]).argmax(axis=1)
                fold_scores.append(balanced_accuracy(train.label[val], pred))
            scores[(hidden, decay)] = round(float(np.mean(fold_scores)), 4)
    best = max(scores, key=lambda k: (scores[k], -k[0], k[1]))
    return best, {f'hidden {h}, weight decay {d:g}': v for (h, d), v in scores.items()}


def balanced_accuracy(true: np.ndarray, predicted: np.ndarray) -> float:
    """Mean over the terrains present in ``true`` of the share predicted right."""
    return float(np.mean([(predicted[true == c] == c).mean() for c in np.unique(true)]))


def run_online(selector: TerrainSelector, angle_rad: np.ndarray, velocity_rad_s: np.ndarray
               ) -> tuple[list[str], list[int]]:
    """Feed a walk sample by sample (rows from the 4th on, as the controller's history).

    :returns: the model name per sample (rows 0-2: the initial model) and the sample index of
        each stride decision.
    """
    selector.reset()
    features = build_feature_windows(angle_rad, velocity_rad_s, 0.0)[:, :32]
    picks = [selector.config.initial_model] * min(3, len(features))
    decisions = []
    for i in range(3, len(features)):
        before = selector.strides
        picks.append(selector.update(features[i]))
        if selector.strides != before:
            decisions.append(i)
    return picks, decisions


def online_summary(selector: TerrainSelector, walks: list[dict], *,
                   settle_s: float = 6.0) -> dict:
    """Run the selector on single-terrain walks: right-model share after ``settle_s``, switches.

    A walk starts on ``ecn_level``; a ramp walk needs strides to switch, so the share is taken
    after ``settle_s`` (enough for the stated hysteresis at the slowest speeds).
    """
    per_terrain: dict[str, dict] = {t: {'samples': 0, 'right': 0, 'switches': 0, 'walks': 0,
                                        'wrong_final': 0} for t in TERRAINS}
    for walk in walks:
        terrain = walk['meta']['terrain']
        picks, _ = run_online(selector, walk['angle_rad'], walk['velocity_rad_s'])
        want = MODEL_NAMES[terrain]
        tail = picks[int(round(settle_s * 100)):]
        row = per_terrain[terrain]
        row['samples'] += len(tail)
        row['right'] += sum(p == want for p in tail)
        row['switches'] += selector.switches
        row['walks'] += 1
        row['wrong_final'] += int(picks[-1] != want) if picks else 0
    out = {}
    for terrain, row in per_terrain.items():
        if row['walks']:
            out[terrain] = {'walks': row['walks'],
                            'right_model_share': round(row['right'] / max(row['samples'], 1),
                                                       4),
                            'switches_per_walk': round(row['switches'] / row['walks'], 3),
                            'walks_ending_on_wrong_model': row['wrong_final']}
    return out


def transition_latency(selector: TerrainSelector, walks: list[dict]) -> dict:
    """Latency in strides of the level -> ramp and ramp -> level switches (seams of the data).

    The latency of a seam counts the selector's stride decisions from the seam up to and
    including the one that switched to the right model (1 = the first stride decision after
    the seam); ``None`` when it never switched before the next seam. Wrong switches: switches
    to a model that is not the terrain under foot.
    """
    sequences: dict[int, list[dict]] = {}
    for walk in walks:
        sequences.setdefault(walk['meta']['sequence'], []).append(walk)
    rows = []
    for q in sorted(sequences):
        parts = sorted(sequences[q], key=lambda w: w['meta']['part'])
        joined = concatenate_at_strides(parts)
        if len(parts) != 3 or joined is None:
            continue
        data, starts = joined
        picks, decisions = run_online(selector, data['angle_rad'], data['velocity_rad_s'])
        bounds = list(starts) + [len(picks)]
        row = {'sequence': q, 'ramp': parts[1]['meta']['terrain'],
               'speed_mps': parts[1]['meta']['episode']['speed_mps'], 'latency_strides': [],
               'latency_s': [], 'wrong_switches': 0}
        for s, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
            want = MODEL_NAMES[data['terrain'][lo]]
            inside = [d for d in decisions if lo <= d < hi]
            hit = next((n + 1 for n, d in enumerate(inside) if picks[d] == want), None)
            row['latency_strides'].append(hit)
            first = next((i for i in range(lo, hi) if picks[i] == want), None)
            row['latency_s'].append(None if first is None else round((first - lo) / 100, 2))
        for i in range(1, len(picks)):
            if picks[i] != picks[i - 1] and picks[i] != MODEL_NAMES[data['terrain'][i]]:
                row['wrong_switches'] += 1
        rows.append(row)
    flat = [x for r in rows for x in r['latency_strides']]
    found = [x for x in flat if x is not None]
    return {'sequences': rows, 'seams': len(flat), 'seams_switched': len(found),
            'latency_strides_max': max(found) if found else None,
            'latency_strides_mean': round(float(np.mean(found)), 3) if found else None,
            'wrong_switches': sum(r['wrong_switches'] for r in rows)}


def measure(selector: TerrainSelector, test: list[dict], transitions: list[dict]) -> dict:
    """Test-split confusion, online selection and transition latency (module doc)."""
    strides = stride_set(test)
    pred = selector.classifier.probabilities(strides.features).argmax(axis=1)
    matrix = confusion(strides.label, pred)
    per_class = {t: round(float(matrix[i, i] / matrix[i].sum()), 4) if matrix[i].sum() else None
                 for i, t in enumerate(TERRAINS)}
    return {'test_strides': int(len(strides.label)),
            'test_walks': len(test),
            'stride_accuracy': round(float((pred == strides.label).mean()), 4),
            'stride_accuracy_per_terrain': per_class,
            'confusion_rows_true_cols_predicted': {
                'order': list(TERRAINS), 'counts': matrix.tolist()},
            'online_test_walks': online_summary(selector, test),
            'transitions': transition_latency(selector, transitions)}


def train_selector(data_dir: str | Path, *, config: SelectionConfig = SelectionConfig(),
                   seed: int = 0, distance_quantile: float | None = DISTANCE_QUANTILE,
                   progress: Callable[[str], None] | None = None
                   ) -> tuple[TerrainSelector, dict]:
    """Fit on the train split, choose the settings leave-one-seed-out, measure.

    ``distance_quantile``: the selector's ``max_input_distance`` becomes this quantile of the
    training strides' distances (None keeps ``config``'s).

    :returns: the selector and a record (data counts, choice scores, measured figures).
    :raises ConfigError: no training walks in ``data_dir``.
    """
    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    train_walks = load_split(data_dir, 'train')
    if not train_walks:
        raise ConfigError(f'{data_dir}: no train_*.npz walk files (run the data step first)')
    train = stride_set(train_walks)
    say(f'{len(train_walks)} training walks, {len(train.label)} strides')
    (hidden, decay), scores = choose_settings(train, seed=seed)
    say(f'leave-one-seed-out balanced accuracy {scores}: hidden {hidden}, weight decay '
        f'{decay:g}')
    clf = fit_classifier(train.features, train.label, hidden=hidden, seed=seed,
                         weight_decay=decay)
    if distance_quantile is not None:
        limit = float(np.quantile(clf.distance(train.features), distance_quantile))
        config = replace(config, max_input_distance=round(limit, 4))
        say(f'max input distance {limit:.3f} ({distance_quantile:g} quantile of the training '
            'strides)')
    selector = TerrainSelector(tuple(MODEL_NAMES[t] for t in TERRAINS), clf, config)
    test = load_split(data_dir, 'test')
    transitions = load_split(data_dir, 'transition')
    figures = measure(selector, test, transitions)
    falls = sum(w['meta']['fell'] for w in train_walks + test + transitions)
    record = {'hidden': hidden, 'weight_decay': decay,
              'leave_one_seed_out_balanced_accuracy': scores,
              'train_walks': len(train_walks), 'train_strides': int(len(train.label)),
              'train_strides_per_terrain': {t: int((train.label == i).sum())
                                            for i, t in enumerate(TERRAINS)},
              'walks_with_a_fall': int(falls), 'seed': seed,
              'fit_s': round(time.perf_counter() - t0, 1), 'measured': figures}
    return selector, record
