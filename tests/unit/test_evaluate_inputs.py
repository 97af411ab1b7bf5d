"""exo-eval evaluate on careless input: unusable samples, bad options, unwritable output."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from exo_eval.cli import main
from exo_eval.core.bags import write_trial
from exo_eval.core.evaluate import evaluate_trials
from exo_eval.core.normative import normative_trial


def test_a_trial_of_rejected_samples_is_incomplete_not_covered(untrained_models_dir):
    good = normative_trial('Free', duration_s=5.0)
    # degrees stored as radians: every sample is outside the controller's plausible range
    bad = dataclasses.replace(good, subject='DEG', angle_rad=np.rad2deg(good.angle_rad))
    half = good.angle_rad.copy()
    half[250:] = np.rad2deg(half[250:])
    part = dataclasses.replace(good, subject='HALF', angle_rad=half)
    result = evaluate_trials([good, bad, part], models_dir=untrained_models_dir,
                             delays_s=[0.0, 0.1], with_profiles=False)
    cov = {(r['subject'], r['delay_s']): (r['coverage'], r['incomplete'])
           for r in result.records}
    assert cov[('SCHWARTZ', 0.0)] == (1.0, False)
    assert cov[('DEG', 0.0)] == (0.0, True) and cov[('DEG', 0.1)] == (0.0, True)
    assert 0.4 < cov[('HALF', 0.0)][0] < 0.6 and cov[('HALF', 0.0)][1]


def test_bad_max_lag_and_unwritable_out_exit_2(tmp_path, untrained_models_dir, capsys):
    bags = tmp_path / 'bags'
    write_trial(normative_trial('Free', duration_s=4.0), bags / 'free')
    base = ['evaluate', '--bags', str(bags), '--models', str(untrained_models_dir), '--quiet',
            '--no-figures']
    for lag in ('-0.1', 'nan', '1e6'):
        with pytest.raises(SystemExit) as stop:
            main(base + ['--max-lag-s', lag, '--out', str(tmp_path / 'o')])
        assert stop.value.code == 2
    assert 'max lag must be' in capsys.readouterr().err
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    assert main(base + ['--out', str(blocker / 'out')]) == 2
    err = capsys.readouterr().err
    assert 'cannot write' in err and 'Traceback' not in err


def test_a_trial_without_a_complete_cycle_is_named(tmp_path, untrained_models_dir, capsys):
    bags = tmp_path / 'bags'
    write_trial(normative_trial('Free', duration_s=0.6), bags / 'short')
    out = tmp_path / 'out'
    assert main(['evaluate', '--bags', str(bags), '--models', str(untrained_models_dir), '--quiet',
                 '--delays', '0', '--out', str(out)]) == 0
    assert 'no complete gait cycle in SCHWARTZ/level_1.2' in capsys.readouterr().err
    assert 'without a complete gait cycle' in (out / 'report.md').read_text()
    doc = json.loads((out / 'metrics.json').read_text())
    assert doc['trials'][0]['n_cycles'] == {'left': 0, 'right': 0}
