"""Robustness of a training method: several ``exo-eval transfer`` runs side by side, and the worst.

A training method is one draw per seed (or per seed ensemble); the transfer targets of
docs/validation.md count only when every draw meets them, so the figure to report is the worst
run's, not the best. Input: the ``metrics.json`` of one ``exo-eval transfer`` per trained model
(each a draw of the same method); per run the zero-delay torque and power cross-correlations of
the model on every data set, their means over the sets, the ridge comparisons won, and which
targets the run meets. Pure functions of the documents, so identical documents give identical
text.
"""

from __future__ import annotations

from statistics import mean

from exo_eval.core.conditions import XCORR_KEYS
from exo_eval.core.transfer_report import transfer_rows, verdicts

#: Development-data targets of the level model (docs/validation.md), mean over the data sets:
#: zero-lag cross-correlation key -> the lowest value that meets it.
DEV_TARGETS: dict[str, float] = {'hip_torque': 0.90, 'knee_torque': 0.65, 'hip_power': 0.85,
                                 'knee_power': 0.60}


def run_summary(label: str, document: dict, model: str) -> dict:
    """Return one run's figures for ``model``.

    :param label: the run's name in the table (e.g. its folder).
    :param document: the run's transfer metrics.json.
    :returns: ``{label, sets {subject: {key: r}}, mean {key: r}, ridge_won, ridge_compared,
        targets {key: bool}, meets_all}``; a set without a value for a key is left out of that
        key's mean.
    :raises ValueError: ``model`` was not evaluated in the document.
    """
    all_rows = transfer_rows(document)
    rows = [r for r in all_rows if r['model'] == model]
    if not rows:
        raise ValueError(f'{label}: no trials of model {model!r} (found: '
                         f'{sorted({r["model"] for r in all_rows})})')
    sets = {r['subject']: {k: r['xcorr'].get(k) for k in XCORR_KEYS} for r in rows}
    means = {}
    for key in XCORR_KEYS:
        values = [v[key] for v in sets.values() if v[key] is not None]
        means[key] = round(mean(values), 4) if values else None
    calls = [ok for subject in verdicts(all_rows).values()
             for name, ok in subject.items() if name.split(':')[0] == model and ok is not None]
    targets = {k: means[k] is not None and means[k] >= t for k, t in DEV_TARGETS.items()}
    won = sum(calls)
    return {'label': label, 'sets': sets, 'mean': means, 'ridge_won': won,
            'ridge_compared': len(calls), 'targets': targets,
            'meets_all': all(targets.values()) and won == len(calls) > 0}


def worst(summaries: list[dict]) -> dict:
    """Return the worst value over the runs of every mean and of the ridge comparisons won."""
    out = {}
    for key in XCORR_KEYS:
        values = [s['mean'][key] for s in summaries if s['mean'][key] is not None]
        out[key] = min(values) if values else None
    out['ridge_won'] = min(s['ridge_won'] for s in summaries)
    return out


def _fmt(v: float | None) -> str:
    return '-' if v is None else f'{v:.2f}'


def spread_markdown(summaries: list[dict], model: str) -> str:
    """Return the markdown of the runs side by side: hip / knee torque per set, means, worst."""
    subjects = sorted({s for summary in summaries for s in summary['sets']})
    header = (['run'] + subjects + ['mean hip / knee torque', 'mean hip / knee power',
                                    'ridge comparisons won', 'targets met'])
    lines = [f'# Transfer over training draws: `{model}`\n',
             'Zero-lag cross-correlation with the biological moment, both legs pooled, torque '
             'delay 0; per data set hip / knee torque. Targets (mean over the sets): '
             + ', '.join(f'{k} >= {v:.2f}' for k, v in DEV_TARGETS.items())
             + ', and the ridge baseline beaten in every comparison. The method meets them '
             'only if its worst run does.\n',
             '| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for s in summaries:
        per_set = [f"{_fmt(s['sets'][j]['hip_torque'])} / {_fmt(s['sets'][j]['knee_torque'])}"
                   if j in s['sets'] else '-' for j in subjects]
        m = s['mean']
        met = [k for k, ok in s['targets'].items() if ok]
        lines.append(f"| {s['label']} | " + ' | '.join(per_set)
                     + f" | {_fmt(m['hip_torque'])} / {_fmt(m['knee_torque'])}"
                     + f" | {_fmt(m['hip_power'])} / {_fmt(m['knee_power'])}"
                     + f" | {s['ridge_won']} of {s['ridge_compared']}"
                     + f" | {', '.join(met) if met else 'none'} |")
    w = worst(summaries)
    lines.append('| **worst** | ' + ' | '.join('' for _ in subjects)
                 + f" | {_fmt(w['hip_torque'])} / {_fmt(w['knee_torque'])}"
                 + f" | {_fmt(w['hip_power'])} / {_fmt(w['knee_power'])}"
                 + f" | {w['ridge_won']} | |")
    verdict = ('meets every target in every run' if all(s['meets_all'] for s in summaries)
               else 'does not meet every target in every run')
    lines.append(f'\n{len(summaries)} runs; the method {verdict}.')
    return '\n'.join(lines) + '\n'
