"""Condition tables and model roles of the offline evaluation (names of the metrics document).

Conditions are the contract labels of :func:`exo_eval.core.trial.condition_label`
(``level_1.2``, ``incline_5``, ...), ordered as the paper's Table 1. ``model_role`` of a trial
record: ``matched`` (the model of :func:`~exo_eval.core.trial.model_for_condition`),
``mismatch`` (``ecn_level`` on a ramp, paper Fig. 5), ``baseline`` (a ``baseline_*`` predictor
of :mod:`exo_eval.core.baselines`), ``auto`` (automatic terrain selection,
:mod:`exo_eval.core.auto_select`) or ``forced`` (any other model).
"""

from __future__ import annotations

from exo_eval.core.trial import model_for_condition

#: Joint types and the (left, right) columns of each in JOINT_NAMES order.
JOINT_TYPES: dict[str, tuple[int, int]] = {'hip': (0, 1), 'knee': (2, 3)}
#: Keys of ``xcorr`` (contract).
XCORR_KEYS: tuple[str, ...] = ('hip_torque', 'knee_torque', 'hip_power', 'knee_power')
#: Condition order of the paper's Table 1.
CONDITION_ORDER: tuple[str, ...] = ('level_0.6', 'level_1.2', 'level_1.8', 'level_2.0',
                                    'level_2.5', 'incline_5', 'incline_10', 'decline_5',
                                    'decline_10')
ENVIRONMENTS: tuple[str, ...] = ('level', 'incline', 'decline')
#: Model names of baseline predictors start with this (contract).
BASELINE_PREFIX = 'baseline_'
#: Model name (and role) of automatic terrain selection, ``--model auto`` (contract).
AUTO_MODEL = 'auto'


def model_role(condition: str, model_name: str) -> str:
    """Return ``matched``, ``mismatch``, ``baseline``, ``auto`` or ``forced`` (module doc)."""
    if model_name.startswith(BASELINE_PREFIX):
        return 'baseline'
    if model_name == AUTO_MODEL:
        return AUTO_MODEL
    if model_name == model_for_condition(condition):
        return 'matched'
    if model_name == 'ecn_level' and not condition.startswith('level'):
        return 'mismatch'
    return 'forced'


def condition_sort_key(condition: str) -> tuple:
    """Paper Table 1 order: level by speed, then incline, then decline by slope; others last."""
    env, _, value = condition.partition('_')
    try:
        number = float(value)
    except ValueError:
        number = float('inf')
    return (ENVIRONMENTS.index(env) if env in ENVIRONMENTS else len(ENVIRONMENTS), number,
            condition)


def record_sort_key(rec: dict) -> tuple:
    """Stable order of trial records: condition (paper order), subject, model, delay."""
    return (condition_sort_key(rec['condition']), rec['subject'], rec['model'], rec['delay_s'])
