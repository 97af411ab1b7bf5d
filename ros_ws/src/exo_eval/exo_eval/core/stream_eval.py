"""Evaluate a trial that arrived as ROS streams, with the offline path's functions (pure).

:func:`evaluate_streams` turns :class:`~exo_eval.core.alignment.AlignedStreams` plus trial
metadata into the same ``metrics.json`` document ``exo-eval evaluate`` writes
(:func:`~exo_eval.core.records.evaluate_trial`, :func:`~exo_eval.core.document.
build_metrics_document`), so the two paths give the same numbers on the same data. What the
streams lacked is recorded: the trial record's ``incomplete`` is also set when ground truth was
lost, the replay did not reach its end, or the controller stopped publishing; the reasons and
the stream counts are under ``inputs`` of the document.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_eval.core.alignment import AlignedStreams
from exo_eval.core.bags import START_NS
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.document import build_metrics_document
from exo_eval.core.records import evaluate_trial, trial_profiles
from exo_eval.core.trial import Trial

#: Metadata fields a trial needs (from the bag or the replay status).
METADATA_FIELDS = ('subject', 'condition', 'speed_mps', 'slope_deg', 'mass_kg')


@dataclass(frozen=True)
class StreamEvaluation:
    """Result of :func:`evaluate_streams`.

    :param document: the metrics.json document (one trial).
    :param profiles: :func:`~exo_eval.core.records.trial_profiles` output, for the figures.
    :param reasons: why the trial is incomplete (empty = complete).
    """

    document: dict
    profiles: list[dict]
    reasons: list[str]

    @property
    def record(self) -> dict:
        """The single trial record."""
        return self.document['trials'][0]

    def summary_line(self) -> str:
        """One line: trial, model, zero-lag xcorr, counts, completeness."""
        rec = self.record
        xc = ' '.join(f'{k}={v:.3f}' if isinstance(v, float) else f'{k}={v}'
                      for k, v in rec['xcorr'].items())
        state = 'complete' if not rec['incomplete'] else 'INCOMPLETE (' + '; '.join(
            self.reasons or [f"coverage {rec['coverage']}"]) + ')'
        return (f"{rec['subject']} {rec['condition']} model {rec['model']}: {xc}; "
                f"{rec['n_samples']} samples, coverage {rec['coverage']}, {state}")


def trial_from_streams(aligned: AlignedStreams, metadata: dict) -> Trial:
    """Build a :class:`Trial` of the received samples (``time_s`` = stamp - START_NS, as bags).

    :raises ExoEvalError: fewer than 2 samples, or a metadata field missing.
    """
    if len(aligned.stamps_ns) < 2:
        raise ExoEvalError(f'nothing to evaluate: {len(aligned.stamps_ns)} ground-truth '
                           'samples received')
    missing = [f for f in METADATA_FIELDS if f not in metadata]
    if missing:
        raise ExoEvalError(f'trial metadata lacks {missing} (give the bag parameter, or run '
                           'replay_node, which publishes them on replay/status)')
    return Trial(subject=str(metadata['subject']), condition=str(metadata['condition']),
                 speed_mps=metadata['speed_mps'], slope_deg=float(metadata['slope_deg']),
                 mass_kg=float(metadata['mass_kg']),
                 time_s=(aligned.stamps_ns - START_NS) / 1e9, angle_rad=aligned.angle_rad,
                 velocity_rad_s=aligned.velocity_rad_s, moment_nm_kg=aligned.moment_nm_kg,
                 valid=np.isfinite(aligned.moment_nm_kg), metadata={'source': 'ros streams'})


def incomplete_reasons(aligned: AlignedStreams, *, expected_samples: int | None,
                       replay_finished: bool) -> list[str]:
    """Why the streamed trial is not the whole bag with a command for every sample."""
    c = aligned.counts
    reasons = []
    lost = c['grid_gaps'] + c['unpaired_joint_states'] + c['unpaired_moments']
    if lost:
        reasons.append(f'{lost} ground-truth samples lost or unpaired')
    if expected_samples is not None and c['samples'] < expected_samples:
        reasons.append(f"{c['samples']} of {expected_samples} bag samples received")
    if not replay_finished:
        reasons.append('stopped before the replay reported its end')
    commanded = np.flatnonzero(np.isfinite(aligned.torque_nm).all(axis=1))
    if len(commanded) == 0:
        reasons.append('no torque command matched any sample (controller not running?)')
    elif commanded[-1] < len(aligned.stamps_ns) - 1:
        tail = len(aligned.stamps_ns) - 1 - int(commanded[-1])
        reasons.append(f'controller stopped: no command for the last {tail} samples')
    return reasons


def evaluate_streams(aligned: AlignedStreams, metadata: dict, *, model_name: str,
                     delay_s: float, expected_samples: int | None = None,
                     replay_finished: bool = True, with_profiles: bool = True,
                     inputs: dict | None = None) -> StreamEvaluation:
    """Metrics of the streamed trial: one record, the document, the reasons.

    :param expected_samples: samples the replay sent (``replay/status``), None if unknown.
    :param replay_finished: the replay reported its end (else the run was cut short).
    :param inputs: extra description stored under the document's ``inputs``.
    :raises ExoEvalError: nothing to evaluate or metadata missing.
    """
    trial = trial_from_streams(aligned, metadata)
    record = evaluate_trial(trial, aligned.torque_nm, model_name=model_name, delay_s=delay_s)
    reasons = incomplete_reasons(aligned, expected_samples=expected_samples,
                                 replay_finished=replay_finished)
    record['incomplete'] = bool(record['incomplete'] or reasons)
    document = build_metrics_document(
        [record], settings={'source': 'evaluator_node', 'delays_s': [float(delay_s)]},
        inputs={**(inputs or {}), 'stream_counts': dict(aligned.counts),
                'incomplete_reasons': reasons})
    profiles = ([trial_profiles(trial, aligned.torque_nm, model_name=model_name,
                                delay_s=delay_s)] if with_profiles else [])
    return StreamEvaluation(document, profiles, reasons)
