"""``EcnController``: history -> features -> ECN -> safety, with no transport (read-update-write).

Two ways to drive it, matching the node's two trigger modes:

- message mode: :meth:`EcnController.step` per input sample returns the command to publish;
- timer mode: :meth:`EcnController.push` per input sample, :meth:`EcnController.command_at`
  per timer tick.

Faults give zero torque at once (no slew limit on the way to zero): a non-finite or
out-of-range sample (history cleared), no fresh sample for ``watchdog_s`` (both modes; such a
command is stamped with the local clock, since it uses no input), fewer than 4 samples since
start or since a gap.

Watchdog: a sample is *fresh* when it advances the 100 Hz history (a new grid point). Only a
fresh sample restarts the watchdog, since a torque is only ever computed from a new grid point:
a repeated, older or creeping (between grid points, e.g. 1 ns later) stamp neither restarts it
nor makes a torque be computed again from the history it already used. Its age is measured on
the local clock (``received_ns``) and it fires at ``age >= watchdog_s``, so a watchdog timer of
period ``watchdog_s`` started at the last fresh sample always sees the input as stale.

Output delay (``output_delay_s``) is measured in input-stamp time: a command computed from the
input stamped t is released when an input stamped >= t + delay arrives, and it is published with
stamp t + delay.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Callable

import numpy as np

from exo_controller.core.errors import ConfigError
from exo_controller.core.features import (DEFAULT_DELAY_S, MAX_TORQUE_NM, N_JOINTS,
                                          build_features, sample_in_range)
from exo_controller.core.history import KinematicsHistory
from exo_controller.core.safety import DelayLine, clamp_torque, slew_limit

Policy = Callable[[np.ndarray], np.ndarray]
"""(33,) features -> (4,) normalized torques in [-1, 1]."""


class Status(enum.Enum):
    """Why a command has the torque it has."""

    OK = 'ok'
    WARMING_UP = 'warming_up'   # fewer than 4 history samples
    DELAYING = 'delaying'       # output delay line not yet filled
    BAD_INPUT = 'bad_input'     # non-finite or out-of-range sample
    STALE = 'stale'             # no input for longer than watchdog_s


@dataclass(frozen=True)
class ControllerConfig:
    """Validated controller settings.

    :param delay_s: delay parameter fed to the network, s (paper default 0.025).
    :param output_delay_s: extra delay of the published command, s (delay experiments).
    :param max_torque_nm: clamp and scale of the normalized output, N*m.
    :param watchdog_s: input age after which the command is zero, s.
    :param slew_rate_nm_s: max torque change rate, N*m/s; None disables.
    :param max_gap_s: longest input gap the history bridges, s.
    """

    delay_s: float = DEFAULT_DELAY_S
    output_delay_s: float = 0.0
    max_torque_nm: float = MAX_TORQUE_NM
    watchdog_s: float = 0.1
    slew_rate_nm_s: float | None = None
    max_gap_s: float = 0.05

    def __post_init__(self) -> None:
        checks = [
            ('delay_s', self.delay_s, 0.0 <= self.delay_s <= 1.0, '0 <= delay_s <= 1.0 s'),
            ('output_delay_s', self.output_delay_s, 0.0 <= self.output_delay_s <= 1.0,
             '0 <= output_delay_s <= 1.0 s'),
            ('max_torque_nm', self.max_torque_nm, 0.0 < self.max_torque_nm <= 200.0,
             '0 < max_torque_nm <= 200 N*m'),
            ('watchdog_s', self.watchdog_s, 0.0 < self.watchdog_s <= 10.0,
             '0 < watchdog_s <= 10 s'),
            ('max_gap_s', self.max_gap_s, 0.0 < self.max_gap_s <= 1.0, '0 < max_gap_s <= 1 s'),
        ]
        if self.slew_rate_nm_s is not None:
            checks.append(('slew_rate_nm_s', self.slew_rate_nm_s, self.slew_rate_nm_s > 0,
                           '> 0 N*m/s, or unset to disable'))
        for name, value, ok, requirement in checks:
            if not (np.isfinite(value) and ok):
                raise ConfigError(name, value, requirement)


@dataclass(frozen=True)
class JointSample:
    """One kinematics sample, joint order JOINT_NAMES.

    :param stamp_ns: sample time, integer ns.
    :param angle_rad: (4,) flexion-positive angles, rad.
    :param velocity_rad_s: (4,) angular velocities, rad/s.
    """

    stamp_ns: int
    angle_rad: np.ndarray
    velocity_rad_s: np.ndarray


@dataclass(frozen=True)
class TorqueCommand:
    """A command to publish.

    :param stamp_ns: stamp of the newest input used (+ output delay), ns.
    :param torque_nm: (4,) flexion-positive torques, N*m, clamped and finite.
    :param status: why it has this value.
    """

    stamp_ns: int
    torque_nm: np.ndarray
    status: Status


class EcnController:
    """Compose history, features, policy and safety.

    :param policy: (33,) -> (4,) normalized torques, e.g. ``LoadedModel.numpy_net``.
    :param config: validated settings.
    """

    def __init__(self, policy: Policy, config: ControllerConfig | None = None) -> None:
        self.policy = policy
        self.config = config or ControllerConfig()
        self.history = KinematicsHistory(self.config.max_gap_s)
        self._delay = DelayLine(self.config.output_delay_s)
        self._last_output = np.zeros(N_JOINTS)
        self._last_output_stamp_ns: int | None = None
        self._fresh_received_ns: int | None = None
        self._computed_grid_ns: int | None = None
        self._bad_input = False
        self.bad_samples = 0

    def push(self, sample: JointSample, received_ns: int | None = None) -> Status:
        """Store one input sample; ``received_ns`` is the local clock at receipt (watchdog).

        Only an accepted sample feeds the watchdog: a stream of dropped (out-of-order) samples
        must not keep the last torque alive.

        :returns: BAD_INPUT for a rejected sample, else WARMING_UP or OK.
        """
        received = sample.stamp_ns if received_ns is None else int(received_ns)
        if not sample_in_range(sample.angle_rad, sample.velocity_rad_s):
            self._fresh_received_ns = received
            self.bad_samples += 1
            self._bad_input = True
            self.history.reset()
            self._delay.clear()
            return Status.BAD_INPUT
        self._bad_input = False
        if self.history.push(sample.stamp_ns, sample.angle_rad, sample.velocity_rad_s) > 0:
            self._fresh_received_ns = received
        return Status.OK if self.history.ready else Status.WARMING_UP

    @property
    def last_fresh_received_ns(self) -> int | None:
        """Local receipt time (ns) of the newest fresh or rejected sample; None before any.

        The watchdog counts from it; a node can restart a watchdog timer when it changes.
        """
        return self._fresh_received_ns

    def step(self, sample: JointSample, received_ns: int | None = None) -> TorqueCommand:
        """Message mode: push one sample and return the command to publish now.

        Without ``received_ns`` the sample's stamp is the clock (offline use): a repeated
        stamp then never ages, so a node must pass its local receipt time.
        """
        self.push(sample, received_ns)
        now_ns = sample.stamp_ns if received_ns is None else int(received_ns)
        if not self._bad_input and self._is_stale(now_ns):
            return self._stale(now_ns)
        return self._output(sample.stamp_ns)

    def command_at(self, now_ns: int) -> TorqueCommand:
        """Timer mode (and the message-mode watchdog): the command to publish at ``now_ns``."""
        if self._is_stale(now_ns):
            return self._stale(now_ns)
        return self._output(self.history.last_stamp_ns or 0)

    def _is_stale(self, now_ns: int) -> bool:
        return self._fresh_received_ns is None or \
            now_ns - self._fresh_received_ns >= self.config.watchdog_s * 1e9

    def _stale(self, now_ns: int) -> TorqueCommand:
        # Queued commands were computed from inputs that are now too old to act on. The grid
        # point already computed stays marked, so only a fresh sample yields a torque again.
        self._delay.clear()
        computed_grid_ns = self._computed_grid_ns
        command = self._zero(now_ns, Status.STALE)  # no input is used: stamp with the clock
        self._computed_grid_ns = computed_grid_ns
        return command

    def raw_command(self) -> np.ndarray:
        """ECN torque in N*m (clamped) for the current history; zeros when not ready."""
        if not self.history.ready:
            return np.zeros(N_JOINTS)
        angle, velocity = self.history.arrays()
        features = build_features(angle, velocity, self.config.delay_s)
        normalized = np.asarray(self.policy(features), dtype=np.float64).reshape(N_JOINTS)
        return clamp_torque(normalized * self.config.max_torque_nm, self.config.max_torque_nm)

    def _output(self, input_stamp_ns: int) -> TorqueCommand:
        if self._bad_input:
            return self._zero(input_stamp_ns, Status.BAD_INPUT)
        if not self.history.ready:
            return self._zero(input_stamp_ns, Status.WARMING_UP)
        grid_ns = self.history.newest_grid_stamp_ns
        if grid_ns != self._computed_grid_ns:
            self._computed_grid_ns = grid_ns
            self._delay.push(input_stamp_ns, self.raw_command())
        due = self._delay.pop_due(input_stamp_ns)
        if due is None:
            if self._delay.delay_ns and self._last_output_stamp_ns is None:
                return self._zero(input_stamp_ns, Status.DELAYING)
            return TorqueCommand(self._last_output_stamp_ns or input_stamp_ns,
                                 self._last_output.copy(), Status.OK)
        stamp_ns, torque = due
        stamp_ns += self._delay.delay_ns
        dt_s = 0.0 if self._last_output_stamp_ns is None else \
            (stamp_ns - self._last_output_stamp_ns) * 1e-9
        if self.config.slew_rate_nm_s and self._last_output_stamp_ns is not None:
            # both ends are within the clamp, so the slew-limited torque is too
            torque = slew_limit(self._last_output, torque, dt_s, self.config.slew_rate_nm_s)
        self._last_output = torque
        self._last_output_stamp_ns = stamp_ns
        return TorqueCommand(stamp_ns, torque.copy(), Status.OK)

    def _zero(self, stamp_ns: int, status: Status) -> TorqueCommand:
        self._last_output = np.zeros(N_JOINTS)
        self._last_output_stamp_ns = None
        self._computed_grid_ns = None
        return TorqueCommand(int(stamp_ns), np.zeros(N_JOINTS), status)
