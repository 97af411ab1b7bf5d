"""The transfer table: the model beside the baselines on each real data set, from metrics.json.

One row per (data set = trial subject, predictor), zero-lag cross-correlation of torque and
power (legs pooled) at torque delay 0, and whether the model beats ``baseline_ridge`` on hip
and on knee torque. Pure functions of the document, so identical documents give identical text.
"""

from __future__ import annotations

from exo_eval.core.conditions import XCORR_KEYS

#: You & Zhou, Table 1 (a), level 1.2 m/s on GT24 (hip/knee torque, hip/knee power).
PAPER_LEVEL_1_2: dict[str, float] = {'hip_torque': 0.92, 'knee_torque': 0.53,
                                     'hip_power': 0.89, 'knee_power': 0.61}
RIDGE = 'baseline_ridge'


def transfer_rows(document: dict) -> list[dict]:
    """``[{subject, condition, model, model_role, xcorr}]`` at delay 0, models before baselines."""
    rows = [{'subject': t['subject'], 'condition': t['condition'], 'model': t['model'],
             'model_role': t['model_role'], 'xcorr': t['xcorr'],
             'incomplete': t.get('incomplete', False)}
            for t in document.get('trials', []) if t['delay_s'] == 0]
    return sorted(rows, key=lambda r: (r['subject'], r['model_role'] == 'baseline', r['model']))


def verdicts(rows: list[dict]) -> dict[str, dict[str, bool | None]]:
    """Per subject: whether each non-baseline model beats the ridge baseline on hip / knee torque.

    :returns: ``{subject: {'<model>:hip': bool, '<model>:knee': bool}}`` (None when a value is
        missing).
    """
    out: dict[str, dict[str, bool | None]] = {}
    for subject in sorted({r['subject'] for r in rows}):
        mine = [r for r in rows if r['subject'] == subject]
        ridge = next((r for r in mine if r['model'] == RIDGE), None)
        out[subject] = {}
        for r in mine:
            if r['model_role'] == 'baseline':
                continue
            for joint in ('hip', 'knee'):
                a = r['xcorr'].get(f'{joint}_torque')
                b = ridge['xcorr'].get(f'{joint}_torque') if ridge else None
                out[subject][f"{r['model']}:{joint}"] = None if a is None or b is None \
                    else bool(a > b)
    return out


def _fmt(v: float | None) -> str:
    return '-' if v is None else f'{v:.2f}'


def transfer_markdown(document: dict) -> str:
    """Return ``transfer.md``: the table, the verdicts and the paper's 1.2 m/s row."""
    rows = transfer_rows(document)
    lines = ['# Transfer to real walking: model beside the baselines\n',
             'Zero-lag cross-correlation with the biological moment (torque) and its power, '
             'both legs pooled, torque delay 0. Baselines are fitted on the bundled Schwartz '
             'curves only; `*` = coverage below the minimum (incomplete).\n',
             '| data set | condition | predictor | ' + ' | '.join(XCORR_KEYS) + ' |',
             '|---|---|---|' + '---|' * len(XCORR_KEYS)]
    for r in rows:
        flag = '*' if r['incomplete'] else ''
        lines.append(f"| {r['subject']} | {r['condition']} | `{r['model']}`{flag} | "
                     + ' | '.join(_fmt(r['xcorr'].get(k)) for k in XCORR_KEYS) + ' |')
    lines.append('| paper (GT24, 10 subjects) | level_1.2 | ECN | '
                 + ' | '.join(_fmt(PAPER_LEVEL_1_2[k]) for k in XCORR_KEYS) + ' |')
    lines.append('\n## Does the model beat the ridge baseline?\n')
    verdict = verdicts(rows)
    n_yes = n_all = 0
    for subject, calls in verdict.items():
        for key, ok in calls.items():
            n_all += ok is not None
            n_yes += bool(ok)
            lines.append(f"- {subject}, {key.replace(':', ' ')} torque: "
                         f"{'yes' if ok else 'no' if ok is not None else '-'}")
    lines.append(f'\n{n_yes} of {n_all} comparisons won by the model.')
    return '\n'.join(lines) + '\n'
