"""The offline batch runner of ``exo-eval evaluate``: models per trial, inference, records.

:func:`evaluate_trials` runs each trial's model(s) in-process (no ROS) and evaluates the
predicted torque at every torque delay into trial records (:mod:`exo_eval.core.records`);
``exo-eval evaluate`` then assembles the document (:mod:`exo_eval.core.document`) and writes the
files (:func:`exo_eval.core.report.write_outputs`). The ROS evaluator node computes the same
records from recorded streams (:mod:`exo_eval.core.stream_eval`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

import numpy as np

from exo_controller.core.errors import ModelError
from exo_controller.core.features import DEFAULT_DELAY_S, SAMPLE_RATE_HZ
from exo_controller.core.mlp_folder import SHA256_FIELD
from exo_controller.core.model_io import LoadedModel, load_model, resolve_model_path
from exo_controller.core.terrain_selector import SELECTOR_NAME, TerrainSelector

from exo_eval.core import blas_threads, metrics
from exo_eval.core.auto_select import DEFAULT_SWITCH_BLEND_S, predict_auto_nm_arrays
from exo_eval.core.baselines import BASELINE_NAMES, baseline_summary, predict_baseline_nm
from exo_eval.core.conditions import AUTO_MODEL
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.inference import delay_samples, delay_torque, predict_torque_nm
from exo_eval.core.records import (DEFAULT_MIN_COVERAGE, evaluate_trial_batch, trial_cycles,
                                   trial_profiles)
from exo_eval.core.trial import model_for_condition, Trial

DEFAULT_DELAYS_S: tuple[float, ...] = (0.0, 0.05, 0.1, 0.15)


@dataclass
class EvaluationResult:
    """Outcome of :func:`evaluate_trials`.

    :param records: trial records (one per trial x model x delay).
    :param profiles: :func:`trial_profiles` per record (empty when not requested).
    :param skipped: trials not evaluated, with the reason.
    :param models: card summaries of the models used, by folder name.
    :param n_sample_evaluations: sum of ``n_samples`` over the records.
    :param compute_s: wall time of inference + metrics only (no I/O, no profiles), s.
    """

    records: list[dict] = field(default_factory=list)
    profiles: list[dict] = field(default_factory=list)
    skipped: list[dict] = field(default_factory=list)
    models: dict = field(default_factory=dict)
    n_sample_evaluations: int = 0
    compute_s: float = 0.0

    @property
    def samples_per_s(self) -> float:
        """Sample evaluations per second of compute time (inference + metrics)."""
        return self.n_sample_evaluations / self.compute_s if self.compute_s > 0 else 0.0


def card_summary(model: LoadedModel) -> dict:
    """Return the model-card fields the report shows, with the weights' sha256 digest.

    The digest ties the results to the weights they came from (``exo-eval card-metrics``
    refuses to store results in a card whose weights differ).
    """
    card = model.card
    return {'card_name': model.name, 'weights_sha256': card.get(SHA256_FIELD),
            'terrain': card.get('terrain'),
            'description': card.get('description', ''),
            'max_torque_nm': model.max_torque_nm,
            'default_delay_s': card.get('default_delay_s'),
            'training_command': (card.get('training') or {}).get('command')}


class ModelLibrary:
    """Load models by name from one folder once; missing ones are remembered as missing.

    :param models_dir: folder holding ``<name>/model_card.json`` + weights.
    """

    def __init__(self, models_dir: str | Path) -> None:
        self.models_dir = Path(models_dir)
        self._cache: dict[str, LoadedModel | None] = {}

    def get(self, name: str) -> LoadedModel | None:
        """Return the model, or None when ``models_dir/name`` does not exist.

        :raises exo_controller.core.errors.ModelError: the folder exists but is not a valid
            model (a broken model is an error, not a skip).
        """
        if name not in self._cache:
            folder = self.models_dir / name
            if Path(name).name != name or name in ('.', '..'):
                raise ModelError(self.models_dir, 'a model name must be a folder directly under '
                                 'the models folder', field='name', expected='a plain name',
                                 found=name)
            self._cache[name] = load_model(folder) if folder.is_dir() else None
        return self._cache[name]

    def forced(self, name: str) -> LoadedModel:
        """Resolve ``--model NAME`` (a name under ``models_dir`` or a folder path).

        :raises exo_controller.core.errors.ModelError: not found or invalid.
        """
        folder = resolve_model_path(name, self.models_dir)
        model = load_model(folder)
        self._cache[folder.name] = model
        return model


def models_for_trial(trial: Trial, *, forced: str | None, mismatch: bool) -> list[str]:
    """Return the model names to run on a trial.

    The forced one or the condition's, plus ``ecn_level`` on ramps with ``mismatch``.
    """
    names = [forced if forced else model_for_condition(trial.condition)]
    if mismatch and not trial.condition.startswith('level') and 'ecn_level' not in names:
        names.append('ecn_level')
    return names


def evaluate_trials(trials: Iterable[Trial], *, models_dir: str | Path,
                    model: str | None = None,
                    delays_s: Sequence[float] = DEFAULT_DELAYS_S, mismatch: bool = False,
                    max_lag_s: float = metrics.DEFAULT_MAX_LAG_S,
                    with_profiles: bool = True,
                    baselines: Sequence[str] = (),
                    on_skip: Callable[[str], None] | None = None,
                    switch_blend_s: float = DEFAULT_SWITCH_BLEND_S) -> EvaluationResult:
    """Batch-evaluate trials offline (no ROS).

    Inference runs once per trial x model, then the metrics per torque delay.

    Model choice: ``model`` (``--model``) forces one model for every trial; otherwise each
    trial gets :func:`~exo_eval.core.trial.model_for_condition` (``ecn_level`` for level speeds,
    ``ecn_incline_5`` ... for ramps), and ``mismatch`` adds ``ecn_level`` on ramp trials. A
    condition whose model folder is missing from ``models_dir`` is **skipped with a message**
    (passed to ``on_skip`` and listed under ``skipped`` in metrics.json), so a partial model set
    still evaluates what it can; a forced model that is missing or any invalid model raises.

    The network runs in numpy (:func:`~exo_eval.core.inference.forward_normalized`) with
    OpenBLAS on one thread for the duration (restored afterwards,
    :func:`exo_eval.core.blas_threads.limited`): the per-trial matrices are small, and extra
    threads only contend with other processes.

    Torque delays (``delays_s``) shift the inferred torque (:func:`~exo_eval.core.inference.
    delay_torque`); the network's delay input stays at 0.025 s.

    ``model='auto'`` (:data:`~exo_eval.core.conditions.AUTO_MODEL`) keeps each trial's own
    model and adds automatic terrain selection beside it: ``models_dir/terrain_selector`` picks
    among the five ECNs sample by sample, switching with a ``switch_blend_s`` crossfade
    (:mod:`exo_eval.core.auto_select`, the node's code); its records have ``model`` and
    ``model_role`` ``auto`` and a ``selection`` block (switches, strides, share per model).

    ``baselines`` (names of :data:`exo_eval.core.baselines.BASELINE_NAMES`) are evaluated on
    every trial that any model was evaluated on, with the same delays; their records have
    ``model`` = the baseline's name and ``model_role`` ``baseline``.

    :param trials: any iterable (a generator reading bags keeps memory flat).
    :raises exo_controller.core.errors.ModelError: forced model missing, or an invalid model.
    :raises ExoEvalError: bad delays, unknown baseline.
    """
    delays = [float(d) for d in delays_s]
    unknown = [b for b in baselines if b not in BASELINE_NAMES]
    if unknown:
        raise ExoEvalError(f'unknown baseline(s) {", ".join(unknown)}; known: '
                           f'{", ".join(BASELINE_NAMES)}')
    if not delays:
        raise ExoEvalError('no torque delays given (need at least one, e.g. 0)')
    for d in delays:
        delay_samples(d)
    library = ModelLibrary(models_dir)
    forced_name = None
    selector = None
    if model == AUTO_MODEL:
        selector = load_auto_selector(library)
    elif model is not None:
        forced_name = library.forced(model).path.name
    result = EvaluationResult()
    with blas_threads.limited(1):
        _evaluate_loop(trials, library, result, forced_name=forced_name, mismatch=mismatch,
                       delays=delays, max_lag_s=max_lag_s, with_profiles=with_profiles,
                       baselines=tuple(baselines), on_skip=on_skip,
                       selector=selector, switch_blend_s=switch_blend_s)
    return result


def _evaluate_loop(trials: Iterable[Trial], library: ModelLibrary, result: EvaluationResult, *,
                   forced_name: str | None, mismatch: bool, delays: list[float],
                   max_lag_s: float, with_profiles: bool, baselines: tuple[str, ...],
                   on_skip: Callable[[str], None] | None,
                   selector: TerrainSelector | None = None,
                   switch_blend_s: float = DEFAULT_SWITCH_BLEND_S) -> None:
    for trial in trials:
        cycles = None
        evaluated = False
        for name in models_for_trial(trial, forced=forced_name, mismatch=mismatch):
            loaded = library.get(name)
            if loaded is None:
                reason = f"no model folder '{name}' in {library.models_dir}"
                result.skipped.append({'subject': trial.subject, 'condition': trial.condition,
                                       'model': name, 'reason': f"model '{name}' not found"})
                if on_skip:
                    on_skip(f'skipped {trial.subject}/{trial.condition}: {reason}')
                continue
            result.models[name] = card_summary(loaded)
            t0 = time.perf_counter()
            if cycles is None:
                cycles = trial_cycles(trial)
            torque = predict_torque_nm(loaded, trial)
            _add_prediction(result, trial, torque, name, delays=delays, max_lag_s=max_lag_s,
                            cycles=cycles, with_profiles=with_profiles, started=t0)
            evaluated = True
        if not evaluated:
            continue
        if selector is not None:
            t0 = time.perf_counter()
            models = {n: library.get(n) for n in selector.model_names}
            pred = predict_auto_nm_arrays(selector, models, trial.angle_rad,
                                          trial.velocity_rad_s, switch_blend_s=switch_blend_s)
            result.models.setdefault(AUTO_MODEL, selector_summary(selector, switch_blend_s))
            for rec in _add_prediction(result, trial, pred.torque_nm, AUTO_MODEL, delays=delays,
                                       max_lag_s=max_lag_s, cycles=cycles,
                                       with_profiles=with_profiles, started=t0):
                rec['selection'] = pred.summary()
        for name in baselines:
            result.models.setdefault(name, baseline_summary(name))
            t0 = time.perf_counter()
            torque = predict_baseline_nm(name, trial)
            _add_prediction(result, trial, torque, name, delays=delays, max_lag_s=max_lag_s,
                            cycles=cycles, with_profiles=with_profiles, started=t0)


def _add_prediction(result: EvaluationResult, trial: Trial, torque_nm: np.ndarray, name: str, *,
                    delays: list[float], max_lag_s: float,
                    cycles: tuple[np.ndarray, np.ndarray], with_profiles: bool,
                    started: float) -> list[dict]:
    """Evaluate one (N, 4) N*m prediction of a trial at every delay into ``result``.

    :param started: ``time.perf_counter()`` when its inference began (for ``compute_s``).
    :returns: the records added (one per delay).
    """
    shifted = [(d, torque_nm if d == 0 else delay_torque(torque_nm, d)) for d in delays]
    recs = evaluate_trial_batch(trial, [tq for _, tq in shifted], model_name=name,
                                delays_s=delays, max_lag_s=max_lag_s, cycles=cycles)
    result.compute_s += time.perf_counter() - started
    result.records.extend(recs)
    result.n_sample_evaluations += sum(r['n_samples'] for r in recs)
    if with_profiles:
        result.profiles.extend(trial_profiles(trial, tq, model_name=name, delay_s=d,
                                              cycles=cycles) for d, tq in shifted)
    return recs


def load_auto_selector(library: ModelLibrary) -> TerrainSelector:
    """Load ``<models>/terrain_selector`` and check that every model it picks is there.

    :raises exo_controller.core.errors.ModelError: the selector folder or one of its models
        is missing or invalid.
    """
    selector = TerrainSelector.from_folder(library.models_dir / SELECTOR_NAME)
    missing = [n for n in selector.model_names if library.get(n) is None]
    if missing:
        raise ModelError(library.models_dir, 'automatic selection needs every model the '
                         'selector picks', field='model_names', expected=list(
                             selector.model_names), found=f'missing {", ".join(missing)}')
    return selector


def selector_summary(selector: TerrainSelector, switch_blend_s: float) -> dict:
    """Return the selector-card fields the report shows (``models['auto']``)."""
    card = selector.card
    return {'card_name': card.get('name', SELECTOR_NAME),
            'weights_sha256': card.get(SHA256_FIELD), 'terrain': 'auto',
            'description': card.get('description', ''), 'model_names': list(
                selector.model_names), 'hysteresis_strides': selector.config.hysteresis_strides,
            'vote_probability': selector.config.vote_probability,
            'switch_blend_s': switch_blend_s,
            'training_command': (card.get('training') or {}).get('command')}


def evaluation_settings(*, delays_s: Sequence[float],
                        max_lag_s: float = metrics.DEFAULT_MAX_LAG_S, mismatch: bool = False,
                        forced_model: str | None = None,
                        baselines: Sequence[str] = (),
                        switch_blend_s: float = DEFAULT_SWITCH_BLEND_S) -> dict:
    """Return the ``settings`` of metrics.json for a batch evaluation.

    The values :func:`evaluate_trials` runs with; ``baselines`` only when some were evaluated,
    ``switch_blend_s`` only with automatic selection (``forced_model`` ``auto``).
    """
    settings = {'torque_delays_s': list(delays_s), 'network_delay_s': DEFAULT_DELAY_S,
                'max_lag_s': max_lag_s, 'sample_rate_hz': SAMPLE_RATE_HZ,
                'min_coverage': DEFAULT_MIN_COVERAGE, 'mismatch': bool(mismatch),
                'forced_model': forced_model}
    if baselines:
        settings['baselines'] = list(baselines)
    if forced_model == AUTO_MODEL:
        settings['switch_blend_s'] = switch_blend_s
    return settings


def iter_with_progress(items: Sequence, desc: str, enabled: bool = True) -> Iterator:
    """Iterate with a tqdm bar on stderr (plain iteration when disabled)."""
    if not enabled:
        yield from items
        return
    from tqdm import tqdm
    yield from tqdm(items, desc=desc, unit='trial', dynamic_ncols=True, leave=False)
