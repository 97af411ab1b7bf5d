"""Torque-delay auto-tuning (the paper's future work): the delay per condition from a sweep.

Criterion ``net_power`` (the default and only one): the mean power the predicted torque would
deliver to the joints, hip + knee, legs pooled, W/kg (``power.<joint>.pred.MP`` of the trial
records, paper Eq. 3), averaged over subjects. The paper shows that delaying the ECN's torque
moves its power toward generation (Fig. 7); the tuned delay is the sweep value with the most net
positive assistance power. Ties go to the shorter delay. Pure functions of trial records
(:mod:`exo_eval.core.records`), so the choice is reproducible from metrics.json.

The table is what ecn_node loads (``delay_table:=FILE condition:=LABEL``, format
:mod:`exo_controller.core.delay_table`): the torque delay imposed after the network per
condition; the network's own delay input is not tuned. Tune on development data only
(docs/validation.md); apply the table to reporting data.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from exo_controller.core.delay_table import TABLE_FORMAT

from exo_eval.core.conditions import condition_sort_key

CRITERIA = ('net_power',)


def net_power_w_kg(record: dict) -> float | None:
    """Hip + knee mean predicted power of a trial record, W/kg (None when missing)."""
    values = [record['power'][j]['pred']['MP'] for j in ('hip', 'knee')]
    return None if any(v is None for v in values) else float(sum(values))


def tune(records: list[dict], *, fixed_delay_s: float = 0.0) -> dict:
    """Pick the delay per (condition, model) that maximizes mean net power over subjects.

    :param records: trial records of one sweep (several ``delay_s`` per trial).
    :param fixed_delay_s: the delay the gain is measured against (must be in the sweep).
    :returns: ``{'criterion', 'fixed_delay_s', 'conditions': {condition: {model,
        output_delay_s, net_power_w_kg, fixed_net_power_w_kg, gain_w_kg, n_subjects,
        sweep: {delay_s: net_power_w_kg}}}}``; conditions in paper order.
    :raises ValueError: no records, or the fixed delay is not in the sweep of a condition.
    """
    if not records:
        raise ValueError('no trial records to tune delays on')
    sums: dict[tuple[str, str], dict[float, list[float]]] = defaultdict(lambda: defaultdict(list))
    subjects: dict[tuple[str, str], set[str]] = defaultdict(set)
    for rec in records:
        if rec.get('model_role') == 'baseline':
            continue
        value = net_power_w_kg(rec)
        if value is not None:
            sums[(rec['condition'], rec['model'])][float(rec['delay_s'])].append(value)
            subjects[(rec['condition'], rec['model'])].add(rec['subject'])
    conditions = {}
    for (cond, model) in sorted(sums, key=lambda k: (condition_sort_key(k[0]), k[1])):
        if cond in conditions:      # one model per condition: the first in name order
            continue
        sweep = {d: float(np.mean(v)) for d, v in sorted(sums[(cond, model)].items())}
        if fixed_delay_s not in sweep:
            raise ValueError(f'{cond}: the fixed delay {fixed_delay_s:g} s is not in the sweep '
                             f'{sorted(sweep)}')
        best = max(sweep, key=lambda d: (round(sweep[d], 9), -d))
        conditions[cond] = {
            'model': model, 'output_delay_s': best, 'net_power_w_kg': round(sweep[best], 6),
            'fixed_net_power_w_kg': round(sweep[fixed_delay_s], 6),
            'gain_w_kg': round(sweep[best] - sweep[fixed_delay_s], 6),
            'n_subjects': len(subjects[(cond, model)]),
            'sweep': {f'{d:g}': round(v, 6) for d, v in sweep.items()}}
    return {'format_version': TABLE_FORMAT, 'criterion': 'net_power',
            'fixed_delay_s': fixed_delay_s, 'conditions': conditions}


def table_markdown(table: dict) -> str:
    """``delay_table.md``: the tuned delay per condition and its gain over the fixed one."""
    lines = ['# Tuned torque delay per condition\n',
             'Criterion: mean net predicted assistance power, hip + knee, W/kg (higher = more '
             f"generation); gain against the fixed delay {table['fixed_delay_s']:g} s. "
             "ecn_node loads it: `-p delay_table:=delay_table.json -p condition:=<label>`.\n",
             '| condition | model | tuned delay (s) | net power (W/kg) | at fixed delay | gain |',
             '|---|---|---|---|---|---|']
    for cond, e in table['conditions'].items():
        lines.append(f"| {cond} | `{e['model']}` | {e['output_delay_s']:g} | "
                     f"{e['net_power_w_kg']:.4f} | {e['fixed_net_power_w_kg']:.4f} | "
                     f"{e['gain_w_kg']:+.4f} |")
    return '\n'.join(lines) + '\n'
