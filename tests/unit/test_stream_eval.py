"""core.stream_eval: streamed trials give the offline record; missing parts are reported."""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import load_model, save_model
from exo_eval.core.alignment import StreamAligner
from exo_eval.core.bags import stamps_ns
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.records import evaluate_trial
from exo_eval.core.report import write_outputs
from exo_eval.core.inference import predict_torque_nm
from exo_eval.core.stream_eval import evaluate_streams, METADATA_FIELDS
from exo_eval.core.synthetic import synthetic_trial


@pytest.fixture(scope='module')
def trial_and_torque(tmp_path_factory):
    trial = synthetic_trial(duration_s=6.0, seed=2, nan_run=(100, 130))
    folder = save_model(tmp_path_factory.mktemp('m') / 'ecn_level', make_network(4),
                        name='ecn_level', terrain='level', training={})
    return trial, predict_torque_nm(load_model(folder), trial)


def stream(trial, torque, drop_commands_after=None):
    aligner = StreamAligner()
    for i, stamp in enumerate(stamps_ns(trial.time_s).tolist()):
        aligner.add_joint_state(stamp, trial.angle_rad[i], trial.velocity_rad_s[i])
        aligner.add_moment(stamp, trial.moment_nm_kg[i])
        if np.isfinite(torque[i]).all() and (drop_commands_after is None
                                             or i < drop_commands_after):
            aligner.add_command(stamp, torque[i])
    return aligner.aligned()


def meta(trial):
    return {k: getattr(trial, k) for k in METADATA_FIELDS}


def test_same_record_as_offline(trial_and_torque, tmp_path):
    trial, torque = trial_and_torque
    result = evaluate_streams(stream(trial, torque), meta(trial), model_name='ecn_level',
                              delay_s=0.0, expected_samples=len(trial.time_s))
    offline = evaluate_trial(trial, torque, model_name='ecn_level', delay_s=0.0)
    assert result.record == offline
    assert result.reasons == [] and 'complete' in result.summary_line()
    written = write_outputs(result.document, tmp_path, figures=True, profiles=result.profiles)
    assert tmp_path / 'metrics.json' in written and (tmp_path / 'table1.md').is_file()
    assert any(p.suffix == '.png' for p in written)
    assert json.loads((tmp_path / 'metrics.json').read_text())['trials'][0] == offline


def test_controller_stop_and_short_replay_are_reasons(trial_and_torque):
    trial, torque = trial_and_torque
    result = evaluate_streams(stream(trial, torque, drop_commands_after=300), meta(trial),
                              model_name='ecn_level', delay_s=0.0, expected_samples=700,
                              replay_finished=False, with_profiles=False)
    text = ' | '.join(result.reasons)
    assert 'controller stopped: no command for the last 300 samples' in text
    assert '600 of 700 bag samples received' in text
    assert 'before the replay reported its end' in text
    assert result.record['incomplete'] is True
    assert result.document['inputs']['stream_counts']['missing_commands'] == 303


def test_missing_metadata_or_data_raise():
    trial = synthetic_trial(duration_s=1.0)
    aligned = stream(trial, np.zeros((len(trial.time_s), 4)))
    with pytest.raises(ExoEvalError, match='mass_kg'):
        evaluate_streams(aligned, {'subject': 'S'}, model_name='m', delay_s=0.0)
    with pytest.raises(ExoEvalError, match='nothing to evaluate'):
        evaluate_streams(StreamAligner().aligned(), meta(trial), model_name='m', delay_s=0.0)
