"""Bumpless switching between two ECN torque sources (pure; the node and the offline path).

A *source* is a model with the settings that shape its torque: the network, the delay input
``delay_s`` and the scale ``max_torque_nm`` (:class:`TorqueSource`). A switch from an old to a
new source happens at a control period boundary: the first period computed after the request is
period ``k0``; it runs both sources and still outputs the old torque (weight 0). From ``k0 + 1``
on the output is the per-joint crossfade

    tau_k = (1 - w_k) * tau_old_k + w_k * tau_new_k        (N*m, before clamp and slew)

with both sources fed the same kinematic history. When every joint's weight is 1 the blend is
over: the old source is dropped and the output is exactly the new source's torque.

Why the weights are not the linear ramp ``w_k = min(1, (k - k0) * period_s / blend_s)``: its
per-period change is ``(1 - w) d_old + w d_new + (w_k - w_{k-1}) (tau_new - tau_old)``; the
last term (ramp step times the gap between the models) makes the output move faster than either
model whenever the models disagree and hold still, e.g. near a torque peak. The bound kept here
is, per joint and per period,

    |tau_k - tau_{k-1}| <= max(|tau_old_k - tau_old_{k-1}|, |tau_new_k - tau_new_{k-1}|).

Holding the weight (``w_k = w_{k-1}``) always meets it (the change is then a convex combination
of the two models' changes), so each period the weight advances by the largest step that still
meets it, at most ``period_s / blend_s``: the blend takes at least ``blend_s``, exactly
``blend_s`` where the models move enough, and pauses while both models hold still (a wearer
standing still keeps the mixture until walking resumes). :func:`blend_weight_step` is that
step; :class:`TorqueBlend` applies it period by period and :func:`blend_sequences` over whole
sequences, so the node and ``exo-eval evaluate`` compute the same numbers with one function.
``blend_s = 0`` switches at once: the new torque from period ``k0`` on.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from exo_controller.core.features import N_FEATURES, N_JOINTS
from exo_controller.core.safety import clamp_torque

Policy = Callable[[np.ndarray], np.ndarray]
"""(33,) or (B, 33) features -> (4,) or (B, 4) normalized torques in [-1, 1]."""

#: Slack below the bound left for rounding, N*m (keeps the bound true in floating point).
_BOUND_MARGIN_NM = 1e-12
#: A weight this close to 1 is 1: ten steps of 0.1 sum to 1 - 1.1e-16, and a weight left there
#: would mix old and new in rounding only (changing the output by at most 4e-16 x the gap,
#: far inside the margin).
_WEIGHT_SNAP = 4.0 * np.finfo(np.float64).eps


@dataclass(frozen=True)
class TorqueSource:
    """One model with the settings that shape its torque.

    :param name: model name (logs, records).
    :param policy: (33,) -> (4,) normalized torques (e.g. ``LoadedModel.numpy_net``).
    :param delay_s: delay parameter fed to the network, s (feature 33).
    :param max_torque_nm: scale and clamp of the normalized output, N*m.
    """

    name: str
    policy: Policy
    delay_s: float
    max_torque_nm: float

    def torque_nm(self, kinematic_features: np.ndarray) -> np.ndarray:
        """Return the torque in N*m (clamped) for (32,) or (B, 32) kinematic features.

        The features are the 32 history entries of :func:`~exo_controller.core.features.
        build_features` (all but the delay); the source appends its own ``delay_s``. The
        clamp is at +/-max_torque_nm.
        """
        kin = np.asarray(kinematic_features, dtype=np.float64)
        if kin.shape[-1] != N_FEATURES - 1:
            raise ValueError(f'expected {N_FEATURES - 1} kinematic features in the last axis, '
                             f'found shape {kin.shape}')
        features = np.concatenate([kin, np.full(kin.shape[:-1] + (1,), self.delay_s)], axis=-1)
        normalized = np.asarray(self.policy(features), dtype=np.float64)
        return clamp_torque(normalized * self.max_torque_nm, self.max_torque_nm)


def blend_weight_step(weight: np.ndarray, old_nm: np.ndarray, new_nm: np.ndarray,
                      previous_old_nm: np.ndarray, previous_new_nm: np.ndarray,
                      max_step: float) -> np.ndarray:
    """Next per-joint crossfade weights (see the module docstring for the bound they keep).

    :param weight: (4,) weights of the previous period, in [0, 1].
    :param old_nm: (4,) old source's torque this period, N*m; ``previous_old_nm`` the last one.
    :param new_nm: (4,) new source's torque this period, N*m; ``previous_new_nm`` the last one.
    :param max_step: largest weight increase per period (``period_s / blend_s``), > 0.
    :returns: (4,) weights in [``weight``, min(1, ``weight + max_step``)].
    """
    d_old = old_nm - previous_old_nm
    d_new = new_nm - previous_new_nm
    bound = np.maximum(np.abs(d_old), np.abs(d_new)) - _BOUND_MARGIN_NM
    held = (1.0 - weight) * d_old + weight * d_new   # change when the weight is held
    gap = new_nm - old_nm
    room = np.where(gap > 0, bound - held, bound + held)
    with np.errstate(divide='ignore', invalid='ignore'):
        step = np.where(gap == 0, max_step, room / np.abs(gap))
    step = np.clip(step, 0.0, max_step)
    weight = weight + step
    return np.where(weight >= 1.0 - _WEIGHT_SNAP, 1.0, weight)


class TorqueBlend:
    """Crossfade from one source's torque to another's, one control period per :meth:`step`.

    :param period_s: control period, s (0.01 for the 100 Hz history).
    :param blend_s: crossfade time, s (>= 0; 0 = the new torque at once).
    """

    def __init__(self, period_s: float, blend_s: float) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f'period_s must be > 0 s, found {period_s}')
        if not (math.isfinite(blend_s) and blend_s >= 0):
            raise ValueError(f'blend_s must be >= 0 s, found {blend_s}')
        self.max_step = math.inf if blend_s == 0 else period_s / blend_s
        self.weight = np.zeros(N_JOINTS)
        self.periods = 0
        self._previous: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def done(self) -> bool:
        """True once every joint's weight is 1 (the output is the new torque)."""
        return bool((self.weight >= 1.0).all())

    def step(self, old_nm: np.ndarray, new_nm: np.ndarray) -> np.ndarray:
        """Return the blended torque (4,), N*m, from this period's old and new torques (4,)."""
        old = np.asarray(old_nm, dtype=np.float64)
        new = np.asarray(new_nm, dtype=np.float64)
        if self.max_step == math.inf:
            self.weight = np.ones(N_JOINTS)
        elif self._previous is not None:
            self.weight = blend_weight_step(self.weight, old, new, *self._previous,
                                            self.max_step)
        self._previous = (old, new)
        self.periods += 1
        if self.done:
            return new.copy()
        return (1.0 - self.weight) * old + self.weight * new


def blend_sequences(old_nm: np.ndarray, new_nm: np.ndarray, period_s: float,
                    blend_s: float) -> np.ndarray:
    """Blend whole sequences: row 0 is period ``k0`` (the switch), one row per period.

    :param old_nm: (N, 4) old source's torques, N*m.
    :param new_nm: (N, 4) new source's torques on the same history, N*m.
    :returns: (N, 4) the torques :class:`TorqueBlend` gives period by period.
    """
    old = np.asarray(old_nm, dtype=np.float64)
    new = np.asarray(new_nm, dtype=np.float64)
    if old.shape != new.shape or old.ndim != 2 or old.shape[1] != N_JOINTS:
        raise ValueError(f'expected two (N, {N_JOINTS}) arrays, found {old.shape} and '
                         f'{new.shape}')
    blend = TorqueBlend(period_s, blend_s)
    out = np.empty_like(old)
    for k in range(old.shape[0]):
        if blend.done and k > 0:
            out[k:] = new[k:]
            break
        out[k] = blend.step(old[k], new[k])
    return out


class ModelSwitch:
    """The running torque source and, during a switch, the blend to the next one.

    :param source: the source to start with.
    :param period_s: control period, s.
    :param blend_s: crossfade time of later switches, s (>= 0); :meth:`request` can override.

    Call :meth:`torque_nm` once per control period; :meth:`request` at any time: the switch
    starts at the next period (a boundary). A request during a blend restarts the blend from
    the torque being output: the old side becomes the mix of the two sources it was blending,
    frozen at its current weights. The node (:class:`~exo_controller.core.controller.
    EcnController`) and ``exo-eval evaluate --model auto`` both drive this class.
    """

    def __init__(self, source: TorqueSource, period_s: float, blend_s: float) -> None:
        TorqueBlend(period_s, blend_s)  # validates both
        self.period_s = period_s
        self.blend_s = blend_s
        self.source = source
        self._pending: tuple[TorqueSource, float] | None = None
        self._old: _Mixture | None = None
        self._blend: TorqueBlend | None = None
        self._continuous = False  # a torque was output last period (nothing before the first)
        self.switches = 0

    @property
    def blending(self) -> bool:
        """True while a blend is in progress (the old source still runs)."""
        return self._blend is not None

    @property
    def pending(self) -> bool:
        """True while a request waits for the next period."""
        return self._pending is not None

    @property
    def target(self) -> TorqueSource:
        """The source that runs once pending work is done (the requested one, if any)."""
        return self._pending[0] if self._pending is not None else self.source

    def request(self, source: TorqueSource, blend_s: float | None = None) -> None:
        """Switch to ``source`` at the next period, crossfading over ``blend_s`` (s)."""
        blend_s = self.blend_s if blend_s is None else blend_s
        TorqueBlend(self.period_s, blend_s)
        self._pending = (source, blend_s)

    def finish(self) -> None:
        """Mark a period without torque (zero output): end a blend at once.

        There is nothing to keep continuous: a blend in progress ends, and a request pending
        now or made before the next :meth:`begin_period` switches without a blend, as at the
        very start.
        """
        self._old = None
        self._blend = None
        self._continuous = False

    def begin_period(self) -> TorqueSource:
        """Start a control period whose torque is output; return the source to run now.

        A pending request is applied here: crossfaded when the previous period had a torque
        (no :meth:`finish` since), else at once.
        """
        if self._pending is not None:
            source, blend_s = self._pending
            self._pending = None
            if self._continuous and blend_s > 0:
                self._old = _Mixture(self.source, self._old, self._blend)
                self._blend = TorqueBlend(self.period_s, blend_s)
            else:
                self._old = None
                self._blend = None
            self.source = source
            self.switches += 1
        self._continuous = True
        return self.source

    def begin_steady_period(self) -> TorqueSource | None:
        """:meth:`begin_period` when no switch is pending or blending, else None (no change).

        The source returned is the output as it is (no blend): a caller can compute its torque
        alone, without :meth:`torque_nm`.
        """
        if self._pending is not None or self._blend is not None:
            return None
        self._continuous = True
        return self.source

    def torque_nm(self, kinematic_features: np.ndarray,
                  current_nm: np.ndarray | None = None) -> np.ndarray:
        """Return this period's torque (4,), N*m, before the slew stage, for (32,) features.

        :param current_nm: the running source's torque for these features when the caller
            has computed it already (the node's fast path); None computes it here.
        """
        source = self.begin_period()
        new_nm = source.torque_nm(kinematic_features) if current_nm is None else current_nm
        if self._blend is None:
            return new_nm
        out = self._blend.step(self._old.torque_nm(kinematic_features), new_nm)
        if self._blend.done:
            self.finish()
        return out


class _Mixture:
    """The old side of a blend: a source, or a blend frozen at its current weights."""

    def __init__(self, source: TorqueSource, older: '_Mixture | None',
                 blend: TorqueBlend | None) -> None:
        self.source = source
        self.older = older
        self.weight = None if blend is None else blend.weight.copy()

    def torque_nm(self, kinematic_features: np.ndarray) -> np.ndarray:
        newer = self.source.torque_nm(kinematic_features)
        if self.older is None or self.weight is None:
            return newer
        return (1.0 - self.weight) * self.older.torque_nm(kinematic_features) \
            + self.weight * newer
