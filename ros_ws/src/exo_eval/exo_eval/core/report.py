"""Write the output folder of an evaluation: metrics.json, Table 1, report.md, figures.

Table 1 follows the paper's layout: (a) rows Hip torque / Knee torque / Hip power / Knee power x
columns 0.6 1.2 1.8 2.0 2.5 m/s, +5 +10 -5 -10 deg, zero-lag cross-correlation (mean over
subjects, both legs pooled); (b) the mean of the condition means per environment (over the
conditions evaluated in it). Conditions without data show ``-``; other evaluated conditions
(e.g. level 0.9 m/s) get their own column in paper order. Each condition uses its own model
(``model_role`` ``matched``) at torque delay 0 when present, else the forced model;
``table1.md`` adds the paper's published numbers and, when evaluated, the baselines beside the
model (``model_role`` ``baseline``, same trials and delay) and the mismatch block (``ecn_level``
on ramps).

Everything here is a pure function of the document, so identical documents give identical files.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Iterable, TYPE_CHECKING

from exo_eval.core.conditions import (CONDITION_ORDER, condition_sort_key, ENVIRONMENTS,
                                      XCORR_KEYS)
from exo_eval.core.document import dumps_document
from exo_eval.core.records import aggregate_profiles, trials_without_cycle
from exo_eval.core.table1 import (auto_entries, baseline_entries, column_label, conditions_shown,
                                  ENV_LABELS, environment_means, mismatch_entries, MISSING,
                                  PAPER_TABLE1A, PAPER_TABLE1B, reference_delay, ROW_LABELS,
                                  table1_entries)

if TYPE_CHECKING:  # figures imports matplotlib: only when figures are drawn
    from exo_eval.core.figures import FigureInfo


def _fmt(value: float | None, digits: int) -> str:
    return MISSING if value is None else f'{value:.{digits}f}'


def _digest(sha256: str | None) -> str:
    """First 12 hex digits of a weights digest (enough to tell two models apart)."""
    return MISSING if not sha256 else f'`{sha256[:12]}`'


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def table1_markdown(document: dict) -> str:
    """Return the text of ``table1.md``."""
    chosen = table1_entries(document)
    conds = conditions_shown(document, chosen)
    header = [''] + [column_label(c) for c in conds]
    delay = reference_delay(document.get('table', []))
    parts = ['# Table 1: cross-correlation of inferred torque and power with ground truth\n',
             'Zero-lag normalized cross-correlation (Pearson), both legs pooled, mean over '
             'subjects; each condition evaluated with its own model'
             + (f', torque delay {delay:g} s' if delay is not None else '') + '. '
             '`-` = condition not evaluated.\n',
             '## (a) Cross-correlation between inference and GT across walking conditions\n']
    rows = [[ROW_LABELS[k]] + [_fmt(chosen[c]['xcorr'].get(k), 2) if c in chosen else MISSING
                               for c in conds] for k in XCORR_KEYS]
    rows.append(['Subjects'] + [str(chosen[c]['n_subjects']) if c in chosen else MISSING
                                for c in conds])
    rows.append(['Model'] + [chosen[c]['model'] if c in chosen else MISSING for c in conds])
    parts.append(_md_table(header, rows))
    parts.append('\nPaper (You & Zhou, Table 1 a), for comparison:\n')
    paper = {k: dict(zip(CONDITION_ORDER, PAPER_TABLE1A[k])) for k in XCORR_KEYS}
    paper_rows = [[ROW_LABELS[k]] + [f'{paper[k][c]:.2f}' if c in paper[k] else MISSING
                                     for c in conds] for k in XCORR_KEYS]
    parts.append(_md_table(header, paper_rows))
    env = environment_means(chosen)
    env_header = [''] + [ENV_LABELS[e] for e in ENVIRONMENTS]
    parts.append('\n## (b) Mean values across three environments\n')
    parts.append(_md_table(env_header, [[ROW_LABELS[k]] + [_fmt(env[e][k], 2)
                                                           for e in ENVIRONMENTS]
                                        for k in XCORR_KEYS]))
    parts.append('\nPaper (You & Zhou, Table 1 b), for comparison:\n')
    parts.append(_md_table(env_header, [[ROW_LABELS[k]] + [f'{v:.2f}' for v in PAPER_TABLE1B[k]]
                                        for k in XCORR_KEYS]))
    base = baseline_entries(document)
    if base:
        parts.append('\n## Baselines beside the model (same trials and torque delay)\n')
        parts.append('`baseline_ridge`: ridge regression of the 32 kinematic features; '
                     '`baseline_phase`: normative moment curve by gait phase; both fitted on '
                     'the bundled Schwartz 2008 curves only. The model must beat them.\n')
        evaluated = [c for c in conds if c in chosen or any(c in b for b in base.values())]
        predictors = [('ECN', chosen)] + list(base.items())
        rows = []
        for k in XCORR_KEYS:
            for label, entries in predictors:
                means = environment_means(entries)
                rows.append([f'{ROW_LABELS[k]}, {label}']
                            + [_fmt(entries[c]['xcorr'].get(k), 2) if c in entries else MISSING
                               for c in evaluated]
                            + [_fmt(means[e][k], 2) for e in ENVIRONMENTS])
        parts.append(_md_table([''] + [column_label(c) for c in evaluated]
                               + [ENV_LABELS[e] for e in ENVIRONMENTS], rows))
    mism = mismatch_entries(document)
    if mism:
        ramp = sorted({c for c in CONDITION_ORDER if not c.startswith('level')} | set(mism),
                      key=condition_sort_key)
        parts.append('\n## Mismatch: level-ground model `ecn_level` on ramps (paper Fig. 5)\n')
        parts.append(_md_table([''] + [column_label(c) for c in ramp],
                               [[ROW_LABELS[k]] + [_fmt(mism[c]['xcorr'].get(k), 2)
                                                   if c in mism else MISSING for c in ramp]
                                for k in XCORR_KEYS]))
    auto = auto_entries(document)
    if auto:
        parts.append('\n## Automatic terrain selection (`--model auto`) beside the own model '
                     'and the level model\n')
        parts.append('`auto`: the terrain selector picks the ECN stride by stride and the '
                     'switch crossfades, as ecn_node with `model:=auto`; own model: the '
                     "condition's ECN throughout (the oracle); level: `ecn_level` throughout.\n")
        cols = sorted(auto, key=condition_sort_key)
        level = {c: chosen[c] for c in cols if c in chosen and chosen[c]['model'] == 'ecn_level'}
        level.update({c: e for c, e in mism.items() if c in auto})
        rows = []
        for k in XCORR_KEYS:
            for label, entries in (('own model', chosen), ('auto', auto), ('level', level)):
                rows.append([f'{ROW_LABELS[k]}, {label}']
                            + [_fmt(entries[c]['xcorr'].get(k), 2) if c in entries
                               else MISSING for c in cols])
        parts.append(_md_table([''] + [column_label(c) for c in cols], rows))
    return '\n'.join(parts)


def table1_csv(document: dict) -> str:
    """Return the text of ``table1.csv``.

    One header; part ``a`` rows fill the condition columns, part ``b`` rows the environment
    columns (6 decimals, ``-`` = not evaluated, empty = not applicable); rows whose part is a
    baseline's name (``baseline_ridge``, ...) or ``auto`` give those values in both.
    """
    chosen = table1_entries(document)
    conds = conditions_shown(document, chosen)
    env = environment_means(chosen)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator='\n')
    writer.writerow(['part', 'quantity'] + [column_label(c) for c in conds]
                    + [ENV_LABELS[e] for e in ENVIRONMENTS])
    for key in XCORR_KEYS:
        writer.writerow(['a', ROW_LABELS[key]]
                        + [_fmt(chosen[c]['xcorr'].get(key), 6) if c in chosen else MISSING
                           for c in conds] + [''] * len(ENVIRONMENTS))
    for key in XCORR_KEYS:
        writer.writerow(['b', ROW_LABELS[key]] + [''] * len(conds)
                        + [_fmt(env[e][key], 6) for e in ENVIRONMENTS])
    extra = list(baseline_entries(document).items())
    auto = auto_entries(document)
    if auto:
        extra.append(('auto', auto))
    for model, entries in extra:
        means = environment_means(entries)
        for key in XCORR_KEYS:
            writer.writerow([model, ROW_LABELS[key]]
                            + [_fmt(entries[c]['xcorr'].get(key), 6) if c in entries
                               else MISSING for c in conds]
                            + [_fmt(means[e][key], 6) for e in ENVIRONMENTS])
    return buf.getvalue()


def write_tables(document: dict, out_dir: Path) -> list[Path]:
    """Write ``table1.md`` and ``table1.csv`` into ``out_dir``; returns their paths."""
    md = Path(out_dir) / 'table1.md'
    csv_path = Path(out_dir) / 'table1.csv'
    md.write_text(table1_markdown(document))
    csv_path.write_text(table1_csv(document))
    return [md, csv_path]


def _pm(tree_mean: dict, tree_sd: dict, *keys: str) -> str:
    m, s = tree_mean, tree_sd
    for k in keys:
        m = (m or {}).get(k)
        s = (s or {}).get(k)
    if m is None:
        return MISSING
    return f'{m:.3f} ± {s:.3f}' if s is not None else f'{m:.3f}'


def power_table_markdown(document: dict) -> str:
    """MP / MPP / MNP (W/kg, mean ± SD over subjects) per condition, prediction vs GT."""
    chosen = table1_entries(document)
    rows = []
    for cond in conditions_shown(document, chosen):
        if cond not in chosen:
            continue
        e = chosen[cond]
        for joint in ('hip', 'knee'):
            row = [column_label(cond), joint]
            for who in ('pred', 'gt'):
                row += [_pm(e['power'], e['sd']['power'], joint, who, q)
                        for q in ('MP', 'MPP', 'MNP')]
            rows.append(row)
    header = ['condition', 'joint', 'pred MP', 'pred MPP', 'pred MNP', 'GT MP', 'GT MPP',
              'GT MNP']
    return _md_table(header, rows) if rows else 'No evaluated conditions.\n'


def delay_table_markdown(document: dict) -> str:
    """Mean power (W/kg) per torque delay for the conditions evaluated at several delays."""
    by_cond: dict[tuple[str, str], list[dict]] = {}
    for e in sorted(document.get('table', []), key=lambda e: condition_sort_key(e['condition'])):
        by_cond.setdefault((e['condition'], e['model']), []).append(e)
    rows = []
    for (cond, model), entries in by_cond.items():
        if len(entries) < 2 or entries[0]['model_role'] == 'mismatch':
            continue
        for e in sorted(entries, key=lambda x: x['delay_s']):
            rows.append([column_label(cond), model, f"{e['delay_s']:g}"]
                        + [_fmt(e['power'][j]['pred'].get(q), 3) for j in ('hip', 'knee')
                           for q in ('MP', 'MPP', 'MNP')]
                        + [_fmt(e['xcorr'].get(k), 2) for k in ('hip_power', 'knee_power')])
    if not rows:
        return 'Only one torque delay was evaluated.\n'
    header = ['condition', 'model', 'delay s', 'hip MP', 'hip MPP', 'hip MNP', 'knee MP',
              'knee MPP', 'knee MNP', 'xcorr hip power', 'xcorr knee power']
    return _md_table(header, rows)


def report_markdown(document: dict, figures: list[FigureInfo]) -> str:
    """Return the text of ``report.md``."""
    trials = document.get('trials', [])
    settings = document.get('settings', {})
    inputs = document.get('inputs', {})
    subjects = sorted({t['subject'] for t in trials})
    conditions = sorted({t['condition'] for t in trials}, key=condition_sort_key)
    lines = ['# ECN offline evaluation report\n',
             'Generated by `exo-eval evaluate` (in-process batch inference, no ROS). '
             'Files: [metrics.json](metrics.json) (all numbers), [table1.md](table1.md), '
             '[table1.csv](table1.csv), `figures/`.\n',
             '## Inputs\n']
    bags = inputs.get('bags', [])
    n_trials = len({(t['subject'], t['condition']) for t in trials})
    source = (f"{len(bags)} trial bag(s) from `{inputs['root']}`" if bags and 'root' in inputs
              else f'{n_trials} trial(s)')
    lines.append(f"- {source}; {len(subjects)} subject(s): "
                 f"{', '.join(subjects) or MISSING}; conditions: "
                 f"{', '.join(conditions) or MISSING}.")
    lines.append(f'- {len(trials)} trial evaluation(s) (trial x model x torque delay); '
                 f"{sum(1 for t in trials if t.get('incomplete'))} flagged incomplete "
                 f"(coverage < {settings.get('min_coverage', 0.95)}).")
    no_cycle = trials_without_cycle(trials)
    if no_cycle:
        lines.append(f'- {len(no_cycle)} trial(s) without a complete gait cycle (cycles run '
                     'from one maximum hip flexion to the next), so their phase profiles are '
                     'empty: ' + ', '.join(f'{s}/{c}' for s, c, _ in no_cycle) + '.')
    skipped = document.get('skipped', [])
    if skipped:
        lines.append(f'- {len(skipped)} trial(s) skipped:')
        lines += [f"  - {s.get('subject')}/{s.get('condition')} with `{s.get('model')}`: "
                  f"{s.get('reason')}" for s in skipped]
    lines.append('\n## Models\n')
    models = document.get('models', {})
    if models:
        rows = [[f'`{name}`', str(card.get('card_name')), str(card.get('terrain')),
                 f"{card.get('max_torque_nm')}", _digest(card.get('weights_sha256')),
                 str(card.get('description') or MISSING)]
                for name, card in models.items()]
        lines.append(_md_table(['folder', 'card name', 'terrain', 'max torque N*m',
                                'weights sha256', 'description'], rows))
    else:
        lines.append('No model information recorded.\n')
    lines.append('## Units, signs and method\n')
    lines += [
        '- Sign convention: flexion-positive joint angles (rad), angular velocities (rad/s), '
        'torques and moments (project README). The paper\'s figures draw hip flexion '
        'negative; ours do not.',
        '- Ground truth: biological joint moments in N*m/kg. The ECN predicts torque in N*m '
        '(normalized output x max torque, clamped); it is made **per kg by dividing by the '
        'subject mass** (`mass_kg` of each trial), so predicted torque is N*m/kg and all powers '
        '(torque x angular velocity of the dataset) are **W/kg**.',
        '- Cross-correlation: zero-lag Pearson coefficient over the samples where prediction '
        'and ground truth are both valid, left and right leg pooled (coefficient of the '
        'concatenated samples); `xcorr_peak` in metrics.json gives the peak within '
        f"+/- {settings.get('max_lag_s', 0.2)} s and its lag (positive = prediction lags GT).",
        '- MP, MPP, MNP: paper Eq. 3-5; n counts all valid samples, MPP = sum of positive '
        'power / n, MNP = sum of negative power / n, MP = MPP + MNP; both legs pooled.',
        '- Network delay input (33rd ECN feature) stays at '
        f"{settings.get('network_delay_s', 0.025)} s. The torque delays "
        f"{settings.get('torque_delays_s', [0.0])} s of the delay sweep are imposed on the "
        'inferred torque afterwards (torque inferred at t applied at t + delay; first samples '
        'masked), as in the paper\'s Fig. 7.',
        '- The first 3 samples of a trial (no full 4-sample history) carry no prediction.',
        '- Gait cycles start at maximum hip flexion of each leg; profiles are phase-normalized '
        '(0-100 %, 101 points), averaged over the cycles of both legs per trial, then over '
        'subjects (shaded: SD over subjects). In the torque profiles the predicted mean curve '
        'is rescaled to the GT amplitude range preserving zero (positive part x max(GT)/max('
        'pred), negative part x min(GT)/min(pred)), as in the paper; metrics and power use '
        'the unscaled per-kg torque.',
        '']
    lines.append('## Table 1\n')
    table_md = table1_markdown(document).split('\n', 1)[1]
    lines.append(table_md.replace('## ', '### '))
    lines.append('## Mean power (paper Fig. 6), W/kg, mean ± SD over subjects\n')
    lines.append(power_table_markdown(document))
    lines.append('## Torque delay sweep (paper Fig. 7), predicted power W/kg\n')
    lines.append(delay_table_markdown(document))
    lines.append('## Figures\n')
    if figures:
        for fig in figures:
            lines.append(f'### {fig.caption}\n\n![{fig.name}](figures/{fig.path.name})\n')
    else:
        lines.append('No figures were drawn.\n')
    return '\n'.join(lines).rstrip('\n') + '\n'


def write_report(document: dict, out_dir: Path, figures: list[FigureInfo]) -> Path:
    """Write ``report.md`` into ``out_dir``; returns its path."""
    path = Path(out_dir) / 'report.md'
    path.write_text(report_markdown(document, figures))
    return path


def write_outputs(document: dict, out_dir: str | Path, *, figures: bool = True,
                  profiles: Iterable[dict] | None = None) -> list[Path]:
    """Write ``metrics.json``, ``table1.md``, ``table1.csv``, ``report.md`` and figures.

    :param document: from :func:`build_metrics_document`.
    :param out_dir: created if missing; files of the same names are replaced.
    :param figures: draw ``figures/*.png`` (needs ``profiles``; without profiles only the
        Fig. 6 power bars, which come from the document, are drawn).
    :param profiles: :func:`trial_profiles` outputs for the phase-profile figures (Figs 3-5, 7).
    :returns: the written files, sorted.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / 'metrics.json']
    (out / 'metrics.json').write_text(dumps_document(document))
    written += write_tables(document, out)
    figure_list = []
    if figures:
        from exo_eval.core import figures as figs  # matplotlib only when drawing
        aggregated = aggregate_profiles(profiles) if profiles is not None else {}
        figure_list = figs.make_figures(document, aggregated, out / 'figures')
        written += [f.path for f in figure_list]
    written.append(write_report(document, out, figure_list))
    return sorted(written)
