"""Torque-delay tuning: the delay with the most net power per condition, from a sweep."""

from __future__ import annotations

import argparse
import json

import pytest

from exo_eval.cli import main
from exo_eval.cli_tune_delay import parse_sweep
from exo_eval.core import delay_tuning
from exo_eval.core.bags import write_trial
from exo_eval.core.normative import normative_trial


def _rec(cond, subject, delay, hip, knee, role='matched'):
    return {'condition': cond, 'subject': subject, 'model': 'ecn_level', 'model_role': role,
            'delay_s': delay, 'power': {'hip': {'pred': {'MP': hip}},
                                        'knee': {'pred': {'MP': knee}}}}


def test_tune_picks_the_most_net_power_averaged_over_subjects():
    recs = [_rec('level_1.2', 'A', 0.0, 0.1, 0.0), _rec('level_1.2', 'A', 0.1, 0.3, 0.1),
            _rec('level_1.2', 'B', 0.0, 0.1, 0.0), _rec('level_1.2', 'B', 0.1, -0.2, 0.0),
            _rec('level_1.2', 'A', 0.05, 0.2, 0.0), _rec('level_1.2', 'B', 0.05, 0.2, 0.0),
            _rec('level_1.2', 'A', 0.15, 9.0, 9.0, role='baseline')]
    table = delay_tuning.tune(recs, fixed_delay_s=0.0)
    entry = table['conditions']['level_1.2']
    assert entry['output_delay_s'] == 0.05          # 0.2 beats 0.1 (mean of 0.4, -0.2)
    assert entry['gain_w_kg'] == pytest.approx(0.1)
    assert entry['n_subjects'] == 2 and '0.15' not in entry['sweep']
    with pytest.raises(ValueError, match='not in the sweep'):
        delay_tuning.tune(recs, fixed_delay_s=0.02)


def test_sweep_parsing():
    assert parse_sweep('0:0.03:0.01') == [0.0, 0.01, 0.02, 0.03]
    assert parse_sweep('0.1,0,0.05') == [0.0, 0.05, 0.1]
    for bad in ('0:1:0.01', '-0.1', 'a:b:c', '0:0.1:0'):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_sweep(bad)


def test_cli_writes_a_table_ecn_node_can_take(tmp_path):
    bags = tmp_path / 'bags'
    write_trial(normative_trial('Free', duration_s=6.0), bags / 'free')
    out = tmp_path / 'out'
    repo_models = __import__('pathlib').Path(__file__).resolve().parents[2] / 'models'
    assert main(['tune-delay', '--bags', str(bags), '--models', str(repo_models),
                 '--sweep', '0,0.05,0.1', '--quiet', '--out', str(out)]) == 0
    table = json.loads((out / 'delay_table.json').read_text())
    entry = table['conditions']['level_1.2']
    assert entry['output_delay_s'] in (0.0, 0.05, 0.1)
    best = max(entry['sweep'].values())
    assert entry['net_power_w_kg'] == pytest.approx(best)
    assert main(['tune-delay', '--bags', str(bags), '--models', str(repo_models),
                 '--sweep', '0.05,0.1', '--quiet', '--out', str(out)]) == 2
