"""The ``metrics.json`` document: stable JSON numbers, aggregation over subjects, assembly.

Document (:func:`build_metrics_document`)::

    format_version, units, settings, inputs, models {folder: card summary},
    trials        [trial records (:mod:`exo_eval.core.records`), sorted by condition (paper
                   order), subject, model, delay]
    table         [per (condition, model, delay_s): condition, environment, model, model_role,
                   delay_s, n_subjects, subjects, n_incomplete, xcorr, xcorr_peak, power
                   (means over subjects, same shape as a record) and sd {xcorr, xcorr_peak,
                   power} (sample SD over subjects, 0 for one subject)]
    environments  [per (environment, model_role, delay_s), and per baseline model: conditions,
                   models, xcorr, xcorr_peak, power (mean of the condition means, paper
                   Table 1 b), sd]
    skipped       [{subject, condition, model, reason}]

Floats are rounded to :data:`DECIMALS` decimals, NaN -> null, so identical inputs give an
identical document.
"""

from __future__ import annotations

import json
from json.encoder import encode_basestring_ascii
import math
from collections import defaultdict

import numpy as np

from exo_eval.core.conditions import condition_sort_key, ENVIRONMENTS, record_sort_key

FORMAT_VERSION = 1
DECIMALS = 6
UNITS = {
    'torque_gt': 'N*m/kg (biological moment)',
    'torque_pred': 'N*m/kg (ECN torque in N*m divided by the subject mass)',
    'power': 'W/kg (torque x angular velocity)',
    'lag_s': 's (positive = prediction lags the ground truth)',
    'sign_convention': 'flexion-positive angles, velocities, torques and moments',
}


def clean_number(value: float | int | None) -> float | int | None:
    """Round a float to :data:`DECIMALS` (NaN/inf -> None, -0.0 -> 0.0) for stable JSON."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    v = float(value)
    if not math.isfinite(v):
        return None
    return round(v, DECIMALS) + 0.0


def clean(obj):
    """Recursively apply :func:`clean_number` to every number of a JSON-like structure."""
    kind = type(obj)
    # exact-type fast paths for what documents are made of; everything else as before
    if kind is float:
        return round(obj, DECIMALS) + 0.0 if math.isfinite(obj) else None
    if kind is dict:
        return {str(k): clean(v) for k, v in obj.items()}
    if kind is list:
        return [clean(v) for v in obj]
    if kind is str:
        return obj
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [clean(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_, int, float, np.integer, np.floating)) or obj is None:
        return clean_number(obj)
    return obj


def rounded_lists(values: np.ndarray) -> list:
    """Nested lists of rounded Python floats (NaN/inf -> None, -0.0 -> 0.0), vectorized."""
    arr = np.round(np.asarray(values, dtype=np.float64), DECIMALS) + 0.0
    finite = np.isfinite(arr)
    if finite.all():
        return arr.tolist()
    obj = arr.astype(object)
    obj[~finite] = None
    return obj.tolist()


def _mean_sd(values: list) -> tuple[float | None, float | None]:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return None, None
    arr = np.array(vals)
    sd = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return float(arr.mean()), sd


def _aggregate_tree(trees: list) -> tuple[object, object]:
    """Mean and SD trees of equally shaped nested dicts of numbers."""
    first = trees[0]
    if isinstance(first, dict):
        means, sds = {}, {}
        for key in first:
            means[key], sds[key] = _aggregate_tree([t.get(key) for t in trees
                                                    if isinstance(t, dict)])
        return means, sds
    return _mean_sd(trees)


_AGG_FIELDS = ('xcorr', 'xcorr_peak', 'power')


def aggregate_records(records: list[dict]) -> list[dict]:
    """``table``: per (condition, model, delay_s), mean and SD over subjects.

    Each entry has the record's keys ``xcorr``, ``xcorr_peak``, ``power`` holding the means,
    ``sd`` with the same three trees holding sample SDs (ddof=1; 0 for one subject), and
    ``n_subjects``, ``subjects``, ``n_incomplete``. Missing values (null) are left out of both.
    """
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for rec in records:
        groups[(rec['condition'], rec['model'], rec['delay_s'])].append(rec)
    table = []
    for key in sorted(groups, key=lambda k: (condition_sort_key(k[0]), k[1], k[2])):
        members = groups[key]
        entry = {'condition': key[0], 'environment': members[0]['environment'],
                 'model': key[1], 'model_role': members[0]['model_role'], 'delay_s': key[2],
                 'n_subjects': len({m['subject'] for m in members}),
                 'subjects': sorted({m['subject'] for m in members}),
                 'n_incomplete': sum(1 for m in members if m.get('incomplete'))}
        _add_mean_and_sd(entry, members)
        table.append(entry)
    return table


def _add_mean_and_sd(entry: dict, members: list[dict]) -> None:
    """Put the mean of every aggregated tree of ``members`` into ``entry``, their SDs in ``sd``."""
    sd = {}
    for name in _AGG_FIELDS:
        entry[name], sd[name] = _aggregate_tree([m[name] for m in members])
    entry['sd'] = sd


def aggregate_environments(table: list[dict]) -> list[dict]:
    """Per (environment, model_role, delay_s): mean and SD over the condition means.

    Same as the paper's Table 1 (b): e.g. level = mean of the five level-speed means. Each
    baseline model gets rows of its own (role ``baseline``).
    """
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for entry in table:
        # each baseline is its own row; the ECN roles pool their per-condition models
        model = entry['model'] if entry['model_role'] == 'baseline' else ''
        groups[(entry['environment'], entry['model_role'], entry['delay_s'], model)
               ].append(entry)
    env_order = {e: i for i, e in enumerate(ENVIRONMENTS)}
    out = []
    for key in sorted(groups, key=lambda k: (env_order.get(k[0], 9), k[0], k[1], k[2], k[3])):
        members = groups[key]
        entry = {'environment': key[0], 'model_role': key[1], 'delay_s': key[2],
                 'conditions': [m['condition'] for m in members],
                 'models': sorted({m['model'] for m in members})}
        _add_mean_and_sd(entry, members)
        out.append(entry)
    return out


def build_metrics_document(records: list[dict], *, settings: dict | None = None,
                           models: dict | None = None, inputs: dict | None = None,
                           skipped: list[dict] | None = None) -> dict:
    """Assemble ``metrics.json``: sorted ``trials``, ``table``, ``environments`` and context.

    :param records: outputs of :func:`evaluate_trial` (any order).
    :param settings: evaluation settings to record (delays, max lag, ...).
    :param models: ``{folder name: card summary}`` of the models used.
    :param inputs: description of the inputs (bag names relative to the input root).
    :param skipped: ``[{subject, condition, model, reason}]`` of trials not evaluated.
    :returns: a JSON-ready dict; no timestamps or absolute paths, so identical inputs give an
        identical document.
    """
    trials = sorted((clean(r) for r in records), key=record_sort_key)
    table = clean(aggregate_records(trials))
    doc = {
        'format_version': FORMAT_VERSION,
        'units': dict(UNITS),
        'settings': clean(settings or {}),
        'inputs': clean(inputs or {}),
        'models': clean(models or {}),
        'trials': trials,
        'table': table,
        'environments': clean(aggregate_environments(table)),
        'skipped': sorted(clean(skipped or []), key=lambda s: (
            condition_sort_key(s.get('condition', '')), s.get('subject', ''),
            s.get('model', ''))),
    }
    return doc


def dumps_document(document: dict) -> str:
    """Serialize a metrics document deterministically (indent 1, trailing newline).

    Keys keep their insertion order (the contract's reading order); NaN is refused.
    The text equals ``json.dumps(document, indent=1, allow_nan=False)`` and a newline. The
    standard library's indenting encoder is pure Python and generic, so the usual shapes (str
    keys; str, int, float, bool, None, list, tuple and dict values) are written here in one
    recursive pass with the same separators and number formats (about half the time on a
    paper-sized document); anything else (another key type, a non-finite float, an unknown
    object) goes to ``json.dumps`` itself, which writes it or raises as it always did.
    """
    parts: list[str] = []
    try:
        _encode(document, parts, '\n')
    except _NotPlain:
        return json.dumps(document, indent=1, allow_nan=False) + '\n'
    parts.append('\n')
    return ''.join(parts)


class _NotPlain(Exception):
    """A value :func:`_encode` leaves to ``json.dumps``."""


def _encode(obj, out: list[str], newline: str) -> None:
    """Append the indent-1 JSON of ``obj`` to ``out``; ``newline`` starts its own line.

    Type tests in the order of ``json.encoder`` (so bool before int, float subclasses as
    floats); floats as ``float.__repr__``, ints as ``int.__repr__``, strings ASCII-escaped.
    """
    if type(obj) is float or isinstance(obj, float):
        if not math.isfinite(obj):
            raise _NotPlain
        out.append(float.__repr__(obj))
    elif isinstance(obj, str):
        out.append(encode_basestring_ascii(obj))
    elif obj is None:
        out.append('null')
    elif obj is True:
        out.append('true')
    elif obj is False:
        out.append('false')
    elif isinstance(obj, int):
        out.append(int.__repr__(obj))
    elif isinstance(obj, (list, tuple)):
        if not obj:
            out.append('[]')
            return
        inner = newline + ' '
        out.append('[')
        separator = inner
        for item in obj:
            out.append(separator)
            _encode(item, out, inner)
            separator = ',' + inner
        out.append(newline + ']')
    elif isinstance(obj, dict):
        if not obj:
            out.append('{}')
            return
        inner = newline + ' '
        out.append('{')
        separator = inner
        for key, value in obj.items():
            if not isinstance(key, str):
                raise _NotPlain
            out.append(separator + encode_basestring_ascii(key) + ': ')
            _encode(value, out, inner)
            separator = ',' + inner
        out.append(newline + '}')
    else:
        raise _NotPlain
