"""Baselines: ridge fitted on Schwartz, causal phase lookup, and their place in evaluations."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from exo_eval.cli import main
from exo_eval.core import baselines, report
from exo_eval.core.bags import write_trial
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.document import build_metrics_document
from exo_eval.core.evaluate import evaluate_trials
from exo_eval.core.normative import normative_trial

REPO = Path(__file__).resolve().parents[2]


def test_ridge_is_fitted_on_schwartz_with_a_cross_validated_penalty():
    fit = baselines.schwartz_ridge()
    assert fit.alpha in baselines.RIDGE_ALPHAS
    assert fit.cv_r[fit.alpha] == max(fit.cv_r.values())
    assert fit.weights.shape == (32, 4)
    # in-sample on its own training curves it is good (which is why those curves cannot
    # tell a good model from a trivial one)
    trial = normative_trial('Free', duration_s=10.0)
    pred = baselines.predict_ridge_nm(trial) / trial.mass_kg
    r = [np.corrcoef(pred[3:, j], trial.moment_nm_kg[3:, j])[0, 1] for j in range(4)]
    assert min(r) > 0.9


def test_ridge_is_causal_and_zero_after_a_bad_sample():
    trial = normative_trial('Slow', duration_s=5.0)
    full = baselines.predict_ridge_nm(trial)
    assert np.all(np.isnan(full[:3])) and np.all(np.isfinite(full[3:]))
    # changing the future does not change the past
    angle = trial.angle_rad.copy()
    angle[300:] += 0.3
    changed = baselines.predict_ridge_nm(dataclasses.replace(trial, angle_rad=angle))
    np.testing.assert_array_equal(changed[:300], full[:300])
    angle[200, 1] = np.nan
    bad = baselines.predict_ridge_nm(dataclasses.replace(trial, angle_rad=angle))
    assert np.all(bad[200:204] == 0.0) and np.all(bad[204:300] == full[204:300])


def test_phase_is_causal_and_resets_at_each_hip_flexion_peak():
    trial = normative_trial('Free', duration_s=10.0)
    hip = trial.angle_rad[:, 0]
    phase = baselines.causal_phase(hip, nominal_stride_s=1.0)
    first = int(np.argmax(np.isfinite(phase)))
    assert first > 0 and np.all(np.isnan(phase[:first]))
    assert np.nanmin(phase) >= 0 and np.nanmax(phase) <= 1
    # after a stride is known, phase advances by one sample / stride per sample
    later = phase[first + 300:first + 310]
    steps = np.diff(later)[np.diff(later) > 0]
    stride_samples = 1.0 / np.median(steps)
    assert abs(stride_samples - 100 * 120 / 106.8) < 3   # Free class: about 1.12 s strides
    truncated = baselines.causal_phase(hip[:first + 200], nominal_stride_s=1.0)
    np.testing.assert_array_equal(truncated, phase[:first + 200])


def test_phase_lookup_reproduces_its_own_curve():
    trial = normative_trial('Free', duration_s=10.0)
    pred = baselines.predict_phase_nm(trial) / trial.mass_kg
    ok = np.isfinite(pred[:, 0])
    r = np.corrcoef(pred[ok, 0], trial.moment_nm_kg[ok, 0])[0, 1]
    assert r > 0.95
    assert baselines.nearest_class(None) == 'Free'
    assert baselines.nearest_class(0.65) == 'VerySlow'


def test_baselines_are_records_with_role_baseline_and_rows_in_table1(untrained_models_dir):
    trials = [normative_trial('Free', duration_s=8.0), normative_trial('Fast', duration_s=8.0)]
    result = evaluate_trials(trials, models_dir=untrained_models_dir, delays_s=[0.0, 0.1],
                             with_profiles=False, baselines=baselines.BASELINE_NAMES)
    models = {r['model'] for r in result.records}
    assert models == {'ecn_level', 'baseline_ridge', 'baseline_phase'}
    roles = {r['model']: r['model_role'] for r in result.records}
    assert roles['baseline_ridge'] == roles['baseline_phase'] == 'baseline'
    assert len(result.records) == 2 * 3 * 2
    doc = build_metrics_document(result.records, models=result.models)
    envs = [(e['model_role'], tuple(e['models'])) for e in doc['environments']
            if e['delay_s'] == 0]
    assert ('baseline', ('baseline_ridge',)) in envs and ('baseline', ('baseline_phase',)) in envs
    # Table 1 (a) shows the ECN; the baselines have their own block and CSV rows
    assert all(e['model'] == 'ecn_level' for e in report.table1_entries(doc).values())
    md = report.table1_markdown(doc)
    assert 'Hip torque, baseline_ridge' in md and 'Knee torque, ECN' in md
    csv_rows = [line.split(',')[0] for line in report.table1_csv(doc).splitlines()]
    assert csv_rows.count('baseline_ridge') == 4
    with pytest.raises(ExoEvalError, match='unknown baseline'):
        evaluate_trials(trials, models_dir=untrained_models_dir, baselines=('baseline_knn',))


def test_cli_baselines_flag_and_unchanged_output_without_it(tmp_path, untrained_models_dir):
    bags = tmp_path / 'bags'
    write_trial(normative_trial('Free', duration_s=6.0), bags / 'free')
    args = ['evaluate', '--bags', str(bags), '--models', str(untrained_models_dir), '--quiet',
            '--no-figures', '--delays', '0']
    assert main(args + ['--out', str(tmp_path / 'a')]) == 0
    assert main(args + ['--out', str(tmp_path / 'b'), '--baselines']) == 0
    plain = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    with_b = json.loads((tmp_path / 'b' / 'metrics.json').read_text())
    assert 'baselines' not in plain['settings']
    assert with_b['settings']['baselines'] == list(baselines.BASELINE_NAMES)
    assert {t['model'] for t in with_b['trials']} == {'ecn_level', *baselines.BASELINE_NAMES}
    ecn = [t for t in with_b['trials'] if t['model'] == 'ecn_level']
    assert ecn == plain['trials']
