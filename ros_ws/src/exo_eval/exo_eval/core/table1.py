"""What Table 1 shows: the entry per condition, baselines, mismatch, labels, the paper's values.

Table 1 follows the paper's layout: (a) rows Hip torque / Knee torque / Hip power / Knee power x
columns 0.6 1.2 1.8 2.0 2.5 m/s, +5 +10 -5 -10 deg, zero-lag cross-correlation (mean over
subjects, both legs pooled); (b) the mean of the condition means per environment (over the
conditions evaluated in it). Each condition uses its own model (``model_role`` ``matched``) at
torque delay 0 when present, else the forced model; baselines (role ``baseline``), the
mismatch model and automatic selection (role ``auto``) are picked separately. Pure functions
of the metrics document.
"""

from __future__ import annotations

from exo_eval.core.conditions import (CONDITION_ORDER, condition_sort_key, ENVIRONMENTS,
                                      XCORR_KEYS)

ROW_LABELS: dict[str, str] = {'hip_torque': 'Hip torque', 'knee_torque': 'Knee torque',
                              'hip_power': 'Hip power', 'knee_power': 'Knee power'}
COLUMN_LABELS: dict[str, str] = {
    'level_0.6': '0.6 m/s', 'level_1.2': '1.2 m/s', 'level_1.8': '1.8 m/s',
    'level_2.0': '2.0 m/s', 'level_2.5': '2.5 m/s', 'incline_5': '+5 deg',
    'incline_10': '+10 deg', 'decline_5': '-5 deg', 'decline_10': '-10 deg'}
ENV_LABELS: dict[str, str] = {'level': 'Level-ground', 'incline': 'Incline',
                              'decline': 'Decline'}
#: You & Zhou, Table 1 (a): zero-lag cross-correlation per condition, CONDITION_ORDER.
PAPER_TABLE1A: dict[str, tuple[float, ...]] = {
    'hip_torque': (0.78, 0.92, 0.94, 0.92, 0.91, 0.97, 0.96, 0.98, 0.97),
    'knee_torque': (0.27, 0.53, 0.54, 0.61, 0.61, 0.71, 0.66, 0.76, 0.71),
    'hip_power': (0.90, 0.89, 0.83, 0.67, 0.61, 0.88, 0.86, 0.75, 0.69),
    'knee_power': (0.68, 0.61, 0.56, 0.63, 0.60, 0.76, 0.62, 0.54, 0.48),
}
#: You & Zhou, Table 1 (b): environment means (level, incline, decline).
PAPER_TABLE1B: dict[str, tuple[float, ...]] = {
    'hip_torque': (0.89, 0.97, 0.98), 'knee_torque': (0.51, 0.68, 0.74),
    'hip_power': (0.78, 0.87, 0.72), 'knee_power': (0.62, 0.69, 0.51),
}
MISSING = '-'


def reference_delay(entries: list[dict]) -> float | None:
    delays = sorted({e['delay_s'] for e in entries})
    if not delays:
        return None
    return 0.0 if 0.0 in delays else delays[0]


def table1_entries(document: dict) -> dict[str, dict]:
    """Pick the ``table`` entry shown per condition in Table 1 (a).

    Baseline delay; the condition's own model first, then a forced model, then the mismatch one.
    """
    table = document.get('table', [])
    delay = reference_delay(table)
    rank = {'matched': 0, 'forced': 1, 'mismatch': 2}
    chosen: dict[str, dict] = {}
    for entry in table:
        if entry['delay_s'] != delay or entry['model_role'] in ('baseline', 'auto'):
            continue
        cond = entry['condition']
        best = chosen.get(cond)
        key = (rank.get(entry['model_role'], 3), entry['model'])
        if best is None or key < (rank.get(best['model_role'], 3), best['model']):
            chosen[cond] = entry
    return chosen


def baseline_entries(document: dict) -> dict[str, dict[str, dict]]:
    """``{baseline model: {condition: table entry}}`` at the baseline delay, models sorted."""
    table = document.get('table', [])
    delay = reference_delay([e for e in table if e['model_role'] != 'baseline'] or table)
    out: dict[str, dict[str, dict]] = {}
    for e in table:
        if e['model_role'] == 'baseline' and e['delay_s'] == delay:
            out.setdefault(e['model'], {})[e['condition']] = e
    return dict(sorted(out.items()))


def mismatch_entries(document: dict) -> dict[str, dict]:
    """Ramp entries evaluated with ``ecn_level`` at the baseline delay (paper Fig. 5)."""
    table = document.get('table', [])
    delay = reference_delay(table)
    return {e['condition']: e for e in table
            if e['model_role'] == 'mismatch' and e['delay_s'] == delay}


def auto_entries(document: dict) -> dict[str, dict]:
    """Entries of automatic terrain selection (``model_role`` ``auto``) at the baseline delay."""
    table = document.get('table', [])
    delay = reference_delay([e for e in table if e['model_role'] != 'baseline'] or table)
    return {e['condition']: e for e in table
            if e['model_role'] == 'auto' and e['delay_s'] == delay}


def environment_means(chosen: dict[str, dict]) -> dict[str, dict[str, float | None]]:
    """Table 1 (b): per environment, the mean over conditions of each xcorr value."""
    out: dict[str, dict[str, float | None]] = {}
    for env in ENVIRONMENTS:
        members = [e for c, e in chosen.items() if e['environment'] == env]
        out[env] = {}
        for key in XCORR_KEYS:
            vals = [e['xcorr'][key] for e in members if e['xcorr'].get(key) is not None]
            out[env][key] = round(sum(vals) / len(vals), 6) if vals else None
    return out


def column_label(condition: str) -> str:
    """Column title: ``0.6 m/s``, ``+5 deg``, ``-10 deg``; other labels unchanged."""
    if condition in COLUMN_LABELS:
        return COLUMN_LABELS[condition]
    env, _, value = condition.partition('_')
    return {'level': f'{value} m/s', 'incline': f'+{value} deg',
            'decline': f'-{value} deg'}.get(env, condition)


def conditions_of(document: dict, environment: str) -> list[str]:
    """List the evaluated conditions of one environment (``table``), in paper order."""
    conds = {e['condition'] for e in document.get('table', [])
             if e['environment'] == environment}
    return sorted(conds, key=condition_sort_key)


def conditions_shown(document: dict, chosen: dict[str, dict]) -> list[str]:
    """List the paper's nine columns plus any other evaluated condition, in paper order."""
    return sorted(set(CONDITION_ORDER) | set(chosen), key=condition_sort_key)
