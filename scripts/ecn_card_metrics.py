#!/usr/bin/env python3
"""Store evaluation results in the ECN model cards (``metrics.reference_gait``, ``metrics.transfer``,
``metrics.delay_input``).

Reads an ``exo-eval evaluate`` output on the Schwartz sample bags (metrics.json; the
reference-gait check, in distribution), optionally an ``exo-eval transfer`` output (real adult
development data, with the baselines) and the output of scripts/ecn_delay_input.py, and writes
each model's rows (its own trials, every torque delay: zero-lag and peak cross-correlation, mean
powers) into ``models/<name>/model_card.json``.

    python3 scripts/ecn_card_metrics.py --eval out/ecn_eval --transfer out/transfer \
        --delay out/ecn_delay/delay_input.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--eval', required=True, help='exo-eval evaluate output folder')
    p.add_argument('--delay', default=None, help='delay_input.json of ecn_delay_input.py')
    p.add_argument('--transfer', default=None, help='exo-eval transfer output folder')
    p.add_argument('--models', default='models')
    p.add_argument('--command', default='exo-eval evaluate --bags data/samples --models models '
                   '--out out/ecn_eval')
    args = p.parse_args()
    from exo_controller.core.model_io import load_model, save_model
    doc = json.loads((Path(args.eval) / 'metrics.json').read_text())
    delay = json.loads(Path(args.delay).read_text()) if args.delay else None
    transfer = (json.loads((Path(args.transfer) / 'metrics.json').read_text())
                if args.transfer else None)
    names = sorted({r['model'] for r in doc['table']})
    for name in names:
        folder = Path(args.models) / name
        if not folder.is_dir():
            continue
        m = load_model(folder)
        metrics = dict(m.card.get('metrics', {}))
        metrics.pop('real_data', None)
        metrics['reference_gait'] = {
            'command': args.command, 'settings': doc['settings'],
            'rows': [{k: r[k] for k in ('condition', 'model_role', 'delay_s', 'subjects',
                                        'xcorr', 'xcorr_peak', 'power')}
                     for r in doc['table'] if r['model'] == name]}
        if transfer is not None and any(t['model'] == name for t in transfer['trials']):
            metrics['transfer'] = {
                'command': 'exo-eval transfer --data ../shared/data --models models --out '
                           'out/transfer',
                'trials': [{k: t[k] for k in ('subject', 'condition', 'model', 'xcorr')}
                           for t in transfer['trials'] if t['delay_s'] == 0]}
        if delay is not None and Path(delay['model']).name == name:
            metrics['delay_input'] = {
                'command': 'python3 scripts/ecn_delay_input.py --model ' + delay['model']
                           + ' --bag ' + delay['bag'], **delay}
        save_model(folder, m.network, name=m.card['name'], terrain=m.card['terrain'],
                   training=m.card['training'], metrics=metrics,
                   max_torque_nm=m.card['max_torque_nm'],
                   default_delay_s=m.card['default_delay_s'],
                   description=m.card.get('description', ''))
        print(f'{name}: metrics.reference_gait ({len(metrics["reference_gait"]["rows"])} rows)'
              + (', metrics.transfer' if 'transfer' in metrics else '')
              + (', metrics.delay_input' if 'delay_input' in metrics else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
