#!/usr/bin/env python3
"""Markdown training-log tables of docs/ecn_training.md from the model cards and run logs.

Reads ``models/ecn_<terrain>/model_card.json`` (training block: iteration log, final loss,
wall time) and prints (1) the per-terrain summary table, (2) the per-iteration table of one
terrain (default level) and (3) the per-terrain seed-ensemble / distillation table; with
``--delay-json`` (repeatable, ``scripts/ecn_delay_input.py`` output) one delay-input table per
file, and with ``--metrics`` (``exo-eval evaluate``'s
metrics.json) the torque-delay table of one condition. Usage: ``python3
scripts/ecn_doc_tables.py [--models models] [--terrain level] [--delay-json
out/ecn_delay_sim/delay_input.json --delay-json out/ecn_delay/delay_input.json] [--metrics
out/ecn_eval/metrics.json --condition level_1.2]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

TERRAINS = ('level', 'incline_5', 'incline_10', 'decline_5', 'decline_10')


def _fmt_list(values, fmt: str = '{}') -> str:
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
        raise SystemExit(f'ecn_doc_tables: no trial of condition {condition!r} in metrics')
    lines = ['| torque delay (ms) | hip torque r | knee torque r | hip power r | knee power r | '
             'hip MP / MPP / MNP (W/kg) | knee MP / MPP / MNP (W/kg) |',
             '|---|---|---|---|---|---|---|']

    def power(p: dict) -> str:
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--models', default=str(Path(__file__).resolve().parents[1] / 'models'))
    parser.add_argument('--terrain', default='level', choices=TERRAINS)
    parser.add_argument('--delay-json', action='append', default=[],
                        help='delay_input.json of scripts/ecn_delay_input.py (repeatable)')
    parser.add_argument('--metrics', default=None, help='metrics.json of exo-eval evaluate')
    parser.add_argument('--condition', default='level_1.2',
                        help='condition of the torque-delay table')
    args = parser.parse_args(argv)
    cards = {}
    for terrain in TERRAINS:
        path = Path(args.models) / f'ecn_{terrain}' / 'model_card.json'
        if not path.is_file():
            print(f'ecn_doc_tables: {path} not found', file=sys.stderr)
            return 2
        cards[terrain] = json.loads(path.read_text())
    print(summary_table(cards))
    print()
    print(iteration_table(cards[args.terrain]))
    print()
    print(distillation_table(cards))
    for path in args.delay_json:
        print(f'\n{path}:\n')
        print(delay_input_table(json.loads(Path(path).read_text())))
    if args.metrics:
        print(f'\n{args.metrics} ({args.condition}):\n')
        print(torque_delay_table(json.loads(Path(args.metrics).read_text()), args.condition))
    return 0


if __name__ == '__main__':
    sys.exit(main())
