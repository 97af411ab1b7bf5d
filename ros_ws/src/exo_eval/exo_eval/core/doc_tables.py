"""Markdown tables of docs/ecn_training.md from the ECN model cards and the study outputs.

From ``models/ecn_<terrain>/model_card.json`` (training block: iteration log, final loss, wall
time): the per-terrain summary, the per-iteration table of one terrain and the per-terrain seed
ensemble / distillation table; from a delay_input.json (:mod:`exo_eval.core.delay_input`) the
delay-input table, and from an ``exo-eval evaluate`` metrics.json the torque-delay table of one
condition.
"""

from __future__ import annotations

import json
from pathlib import Path

from exo_eval.core.errors import InputFileError

TERRAINS = ('level', 'incline_5', 'incline_10', 'decline_5', 'decline_10')


def _fmt_list(values, fmt: str = '{}') -> str:
    """Join ``values`` formatted with ``fmt`` by commas."""
    return ', '.join(fmt.format(v) for v in values)


def summary_table(cards: dict[str, dict]) -> str:
    """Per-terrain row: iterations, samples, aggregated, loss, bio/total, falls, wall time."""
    lines = ['| terrain | iterations (stop) | samples per iteration | aggregated | final loss '
             '(Eq. 2) | bio/total hip RMS per iteration | falls per iteration | wall time |',
             '|---|---|---|---|---|---|---|---|']
    for terrain, card in cards.items():
        tr = card['training']
        log = tr['iteration_log']
        stop = 'converged' if tr['converged'] else 'max'
        lines.append(
            f'| {terrain} | {len(log)} ({stop}) | {_fmt_list(r["samples"] for r in log)} | '
            f'{tr["aggregated_samples"]} | {tr["final_loss"]:.4f} | '
            f'{_fmt_list((r["bio_fraction_hip"] for r in log), "{:.2f}")} | '
            f'{_fmt_list(r["falls"] for r in log)} | {tr["wall_time_s"]:.0f} s |')
    return '\n'.join(lines)


def distillation_table(cards: dict[str, dict]) -> str:
    """Per-terrain row: the seed ensemble (iterations, final loss) and its distillation."""
    lines = ['| terrain | seeds | iterations per seed | final loss per seed | distillation '
             'samples | student - teacher RMS (N*m) | teacher output RMS (N*m) | distillation '
             'time |', '|---|---|---|---|---|---|---|---|']
    for terrain, card in cards.items():
        tr = card['training']
        members, d = tr.get('ensemble') or [], tr.get('distillation')
        if not d:
            lines.append(f'| {terrain} | {tr["seed"]} | {tr["iterations"]} | '
                         f'{tr["final_loss"]:.4f} | - | - | - | - |')
            continue
        lines.append(
            f'| {terrain} | {_fmt_list(m["seed"] for m in members)} | '
            f'{_fmt_list(m["iterations"] for m in members)} | '
            f'{_fmt_list((m["final_loss"] for m in members), "{:.4f}")} | {d["samples"]} | '
            f'{d["rms_error_nm"]:.2f} | {d["teacher_rms_output_nm"]:.2f} | '
            f'{d["wall_time_s"]:.0f} s |')
    return '\n'.join(lines)


def iteration_table(card: dict) -> str:
    """One row per iteration of a terrain's log (RMS over both legs, N*m)."""
    lines = ['| iter | new samples | falls | RMS bio hip / knee (N*m) | RMS exo hip / knee | '
             'RMS total hip / knee | loss after fit | loss of collecting ECN on new data |',
             '|---|---|---|---|---|---|---|---|']
    for r in card['training']['iteration_log']:
        prev = r['loss_collecting_ecn_on_new_data']
        lines.append(
            f'| {r["iteration"]} | {r["samples"]} | {r["falls"]} | '
            f'{r["rms_bio_hip_nm"]:.1f} / {r["rms_bio_knee_nm"]:.1f} | '
            f'{r["rms_exo_hip_nm"]:.1f} / {r["rms_exo_knee_nm"]:.1f} | '
            f'{r["rms_total_hip_nm"]:.1f} / {r["rms_total_knee_nm"]:.1f} | '
            f'{r["loss_after_fit"]:.4f} | {"-" if prev is None else f"{prev:.3f}"} |')
    return '\n'.join(lines)


def delay_input_table(doc: dict) -> str:
    """One row per delay input: leads, zero-lag r with the ground truth, RMS and power."""
    lines = ['| delay input (ms) | hip lead (ms) | knee lead (ms) | hip r(GT, 0 lag) | knee r(GT, '
             '0 lag) | hip RMS (N*m) | hip MPP / MNP (W/kg) | knee MPP / MNP (W/kg) |',
             '|---|---|---|---|---|---|---|---|']
    for r in doc['rows']:
        h, k = r['hip'], r['knee']
        lines.append(
            f'| {r["delay_input_s"] * 1000:.0f} | {h["lead_ms"]:.0f} | {k["lead_ms"]:.0f} | '
            f'{h["r_gt_zero_lag"]:.2f} | {k["r_gt_zero_lag"]:.2f} | {h["rms_nm"]:.1f} | '
            f'{h["mpp_w_kg"]:.3f} / {h["mnp_w_kg"]:.3f} | '
            f'{k["mpp_w_kg"]:.3f} / {k["mnp_w_kg"]:.3f} |')
    return '\n'.join(lines)


def torque_delay_table(metrics: dict, condition: str) -> str:
    """One row per evaluated torque delay of ``condition`` (first subject), plus the GT power."""
    trials = sorted((t for t in metrics['trials'] if t['condition'] == condition),
                    key=lambda t: t['delay_s'])
    if not trials:
        raise InputFileError('metrics.json', f'no trial of condition {condition!r}')
    lines = ['| torque delay (ms) | hip torque r | knee torque r | hip power r | knee power r | '
             'hip MP / MPP / MNP (W/kg) | knee MP / MPP / MNP (W/kg) |',
             '|---|---|---|---|---|---|---|']

    def power(p: dict) -> str:
        """MP / MPP / MNP of one power block, W/kg."""
        return f'{p["MP"]:.3f} / {p["MPP"]:.3f} / {p["MNP"]:.3f}'
    for t in trials:
        x = t['xcorr']
        lines.append(f'| {t["delay_s"] * 1000:.0f} | {x["hip_torque"]:.2f} | '
                     f'{x["knee_torque"]:.2f} | {x["hip_power"]:.2f} | {x["knee_power"]:.2f} | '
                     f'{power(t["power"]["hip"]["pred"])} | '
                     f'{power(t["power"]["knee"]["pred"])} |')
    gt = trials[0]['power']
    lines.append(f'| GT | | | | | {power(gt["hip"]["gt"])} | {power(gt["knee"]["gt"])} |')
    return '\n'.join(lines)


def read_cards(models_dir: str | Path) -> dict[str, dict]:
    """Return the model card of every terrain in TERRAINS order, read from ``models_dir``.

    :raises InputFileError: a card is missing.
    """
    cards = {}
    for terrain in TERRAINS:
        path = Path(models_dir) / f'ecn_{terrain}' / 'model_card.json'
        if not path.is_file():
            raise InputFileError(path, 'model card not found')
        cards[terrain] = json.loads(path.read_text())
    return cards
