"""Offline ``--model auto``: the terrain selector and the blended model switch, sample by sample.

The offline twin of ecn_node with ``model:=auto``. For each 100 Hz sample of a trial, from the
4th on: the selector (:class:`~exo_controller.core.terrain_selector.TerrainSelector`) takes the
32 kinematic features of the current history and names the ECN to run; when that name changes,
:class:`~exo_controller.core.model_switch.ModelSwitch` starts a crossfade to it at this period
(``switch_blend_s``, default 0.1 s), and its output is the torque (clamped, before any slew
stage, as the node's). Both run the same code as the node, one sample at a time.

Faults as in :func:`exo_eval.core.inference.predict_torque_nm_arrays`: rows 0-2 are
``warmup_fill`` (NaN = no command), rows whose 4-sample window holds a non-finite or
out-of-range sample are 0 N*m; there the blend ends at once (nothing to keep continuous) and the
selector drops the stride in progress, keeping its model.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from exo_controller.core.features import DEFAULT_DELAY_S, HISTORY_LEN, SAMPLE_RATE_HZ, \
    build_feature_windows
from exo_controller.core.model_io import LoadedModel
from exo_controller.core.model_switch import ModelSwitch, TorqueSource
from exo_controller.core.terrain_selector import N_KINEMATIC, TerrainSelector

from exo_eval.core.conditions import AUTO_MODEL
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.inference import history_invalid, samples_in_range

__all__ = ['AUTO_MODEL', 'AutoPrediction', 'DEFAULT_SWITCH_BLEND_S', 'predict_auto_nm_arrays',
           'switched_nm_arrays']
#: Crossfade time of a selector switch, s (the node's ``switch_blend_s`` default).
DEFAULT_SWITCH_BLEND_S = 0.1


@dataclass
class AutoPrediction:
    """Torque of a trial under automatic selection, and what the selector did.

    :param torque_nm: (N, 4) N*m, flexion-positive, JOINT_NAMES order (rows 0-2 warmup_fill).
    :param model: (N,) name of the model selected at each sample ('' where no command).
    :param switches: model switches. :param strides: strides the selector completed.
    :param strides_rejected: of those, strides too unlike the training data to vote.
    """

    torque_nm: np.ndarray
    model: list[str]
    switches: int = 0
    strides: int = 0
    strides_rejected: int = 0
    switch_samples: list[int] = field(default_factory=list)

    def summary(self) -> dict:
        """Return the ``selection`` block of an auto record: switches, strides, share per model."""
        counts = Counter(m for m in self.model if m)
        total = sum(counts.values())
        return {'switches': self.switches, 'strides': self.strides,
                'strides_rejected': self.strides_rejected,
                'switch_times_s': [round(i / SAMPLE_RATE_HZ, 2) for i in self.switch_samples],
                'share_by_model': {m: round(c / total, 4) for m, c in sorted(counts.items())}}


def predict_auto_nm_arrays(selector: TerrainSelector, models: Mapping[str, LoadedModel],
                           angle_rad: np.ndarray, velocity_rad_s: np.ndarray, *,
                           switch_blend_s: float = DEFAULT_SWITCH_BLEND_S,
                           network_delay_s: float = DEFAULT_DELAY_S,
                           warmup_fill: float = np.nan) -> AutoPrediction:
    """Run selector and switch over (N, 4) angle/velocity arrays at 100 Hz (module doc).

    :param models: every name of ``selector.model_names`` -> its loaded model.
    :raises ExoEvalError: a model the selector may pick is missing.
    """
    selector.reset()
    pred = switched_nm_arrays(models, angle_rad, velocity_rad_s,
                              choose=lambda _i, kin: selector.update(kin),
                              initial=selector.current, on_fault=selector.interrupt,
                              switch_blend_s=switch_blend_s, network_delay_s=network_delay_s,
                              warmup_fill=warmup_fill, names=selector.model_names)
    pred.strides = selector.strides
    pred.strides_rejected = selector.rejected
    return pred


def switched_nm_arrays(models: Mapping[str, LoadedModel], angle_rad: np.ndarray,
                       velocity_rad_s: np.ndarray, *,
                       choose: Callable[[int, np.ndarray], str], initial: str,
                       on_fault: Callable[[], None] | None = None,
                       switch_blend_s: float = DEFAULT_SWITCH_BLEND_S,
                       network_delay_s: float = DEFAULT_DELAY_S, warmup_fill: float = np.nan,
                       names: Sequence[str] | None = None) -> AutoPrediction:
    """Torque of a trial whose model is chosen per sample, switched as the node switches.

    ``choose(i, kinematic_features_32)`` names the model for sample ``i`` (the selector, or a
    script such as the terrain under foot for an oracle); a new name starts a
    :class:`~exo_controller.core.model_switch.ModelSwitch` crossfade at that period.

    :param names: the models ``choose`` may name (default: all of ``models``).
    :raises ExoEvalError: one of ``names`` (or ``initial``) is not in ``models``.
    """
    names = tuple(names) if names is not None else tuple(models)
    missing = [n for n in dict.fromkeys((initial,) + names) if n not in models]
    if missing:
        raise ExoEvalError(f'switching needs the models {", ".join(missing)} (it picks among '
                           f'{", ".join(names)})')
    angle = np.asarray(angle_rad, dtype=np.float64)
    velocity = np.asarray(velocity_rad_s, dtype=np.float64)
    ok = samples_in_range(angle, velocity)
    if not ok.all():
        angle = np.where(ok[:, None], angle, 0.0)
        velocity = np.where(ok[:, None], velocity, 0.0)
    invalid = history_invalid(ok)
    kinematic = build_feature_windows(angle, velocity, network_delay_s)[:, :N_KINEMATIC]
    sources = {name: TorqueSource(name, models[name].numpy_net, network_delay_s,
                                  models[name].max_torque_nm)
               for name in dict.fromkeys((initial,) + names)}
    switch = ModelSwitch(sources[initial], 1.0 / SAMPLE_RATE_HZ, switch_blend_s)
    n = len(angle)
    torque = np.zeros((n, 4))
    torque[:HISTORY_LEN - 1] = warmup_fill
    picked = [''] * n
    switch_samples = []
    for i in range(HISTORY_LEN - 1, n):
        if invalid[i]:
            switch.finish()
            if on_fault is not None:
                on_fault()
            continue
        name = choose(i, kinematic[i])
        if name != switch.target.name:
            switch.request(sources[name])
            switch_samples.append(i)
        torque[i] = switch.torque_nm(kinematic[i])
        picked[i] = name
    return AutoPrediction(torque, picked, switches=len(switch_samples),
                          switch_samples=switch_samples)
