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
from typing import Callable, Mapping, Protocol

import numpy as np

from exo_controller.core.ecn_params import ECN_NODE_SPEC
from exo_controller.core.errors import ConfigError
from exo_controller.core.features import (feature_buffer, joint_values, N_JOINTS, N_WINDOW,
                                          SAMPLE_PERIOD_NS, values_in_range)
from exo_controller.core.history import KinematicsHistory
from exo_controller.core.model_switch import ModelSwitch, TorqueSource
from exo_controller.core.safety import (clamp_torque, clamp_torque_values, DelayLine,
                                        slew_limit)

_SPEC = ECN_NODE_SPEC
#: Period of the ECN (its 100 Hz history), s: the step of a model switch's crossfade.
SAMPLE_PERIOD_S = SAMPLE_PERIOD_NS / 1e9
_CONTROLLER_FIELDS = ('delay_s', 'output_delay_s', 'max_torque_nm', 'watchdog_s',
                      'slew_rate_nm_s', 'max_gap_s', 'switch_blend_s')

Policy = Callable[[np.ndarray], np.ndarray]
"""(33,) features -> (4,) normalized torques in [-1, 1].

A policy may also offer ``forward_one(features) -> (4,)`` that returns the same values into a
reused buffer (:meth:`~exo_controller.core.network.NumpyEcn.forward_one`); the step uses it."""


class ModelChooser(Protocol):
    """Names the model to run from the kinematic history (e.g. the terrain selector)."""

    def update(self, features_32: np.ndarray) -> str:
        """Take one period's (32,) kinematic features; return the model name to run now."""

    def interrupt(self) -> None:
        """Forget the stride in progress (the history broke)."""


class Status(enum.Enum):
    """Why a command has the torque it has."""

    OK = 'ok'
    WARMING_UP = 'warming_up'   # fewer than 4 history samples
    DELAYING = 'delaying'       # output delay line not yet filled
    BAD_INPUT = 'bad_input'     # non-finite or out-of-range sample
    STALE = 'stale'             # no input for longer than watchdog_s


@dataclass(frozen=True)
class ControllerConfig:
    """Validated controller settings; defaults and ranges from ECN_NODE_SPEC (ecn_params).

    :param delay_s: delay parameter fed to the network, s (paper default 0.025).
    :param output_delay_s: extra delay of the published command, s (delay experiments).
    :param max_torque_nm: clamp and scale of the normalized output, N*m.
    :param watchdog_s: input age after which the command is zero, s.
    :param slew_rate_nm_s: max torque change rate, N*m/s; None (or 0) disables.
    :param max_gap_s: longest input gap the history bridges, s.
    :param switch_blend_s: crossfade time of a model switch, s (0 = at once).
    """

    delay_s: float = _SPEC['delay_s'].default
    output_delay_s: float = _SPEC['output_delay_s'].default
    max_torque_nm: float = _SPEC['max_torque_nm'].default
    watchdog_s: float = _SPEC['watchdog_s'].default
    slew_rate_nm_s: float | None = None
    max_gap_s: float = _SPEC['max_gap_s'].default
    switch_blend_s: float = _SPEC['switch_blend_s'].default

    def __post_init__(self) -> None:
        for name in _CONTROLLER_FIELDS:
            value = getattr(self, name)
            if value is not None:
                _SPEC[name].validate(value, ConfigError)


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
    :param model_name: name of the policy's model (logs, :attr:`model_name`).

    :meth:`reconfigure` changes the settings and the model while running: a new model,
    ``delay_s`` or ``max_torque_nm`` starts a crossfade at the next control period (a new
    100 Hz grid point) through :class:`~exo_controller.core.model_switch.ModelSwitch`; the
    history is kept.
    """

    def __init__(self, policy: Policy, config: ControllerConfig | None = None,
                 model_name: str = 'model') -> None:
        self.config = config or ControllerConfig()
        self.switch = ModelSwitch(TorqueSource(model_name, policy, self.config.delay_s,
                                               self.config.max_torque_nm),
                                  SAMPLE_PERIOD_S, self.config.switch_blend_s)
        self._chooser: ModelChooser | None = None
        self._chooser_policies: Mapping[str, Policy] = {}
        self.history = KinematicsHistory(self.config.max_gap_s)
        self._delay = DelayLine(self.config.output_delay_s)
        self._features = feature_buffer(self.config.delay_s)
        self._last_output = np.zeros(N_JOINTS)
        self._last_output_stamp_ns: int | None = None
        self._fresh_received_ns: int | None = None
        self._computed_grid_ns: int | None = None
        self._bad_input = False
        self.bad_samples = 0

    @property
    def policy(self) -> Policy:
        """The policy running now (the new one from the first period of a switch)."""
        return self.switch.source.policy

    @property
    def model_name(self) -> str:
        """Name of the model running now, or of the one a pending switch will run."""
        return self.switch.target.name

    def reconfigure(self, config: ControllerConfig, policy: Policy | None = None,
                    model_name: str | None = None) -> None:
        """Take new settings now and, when the torque source changes, switch at the next period.

        The torque source is (policy, ``delay_s``, ``max_torque_nm``); a change of any of them
        crossfades over ``config.switch_blend_s``. ``output_delay_s``, ``slew_rate_nm_s`` and
        ``watchdog_s`` apply from the next command on; commands already queued keep their
        stamps and are released ``output_delay_s`` after them.

        :raises ConfigError: ``max_gap_s`` differs (the history's grid depends on it).
        """
        if config.max_gap_s != self.config.max_gap_s:
            raise ConfigError('max_gap_s', config.max_gap_s,
                              f'{self.config.max_gap_s} (fixed while running)')
        target = self.switch.target
        source = TorqueSource(model_name or target.name, policy or target.policy,
                              config.delay_s, config.max_torque_nm)
        self.config = config
        self._delay.delay_ns = int(round(config.output_delay_s * 1e9))
        self.switch.blend_s = config.switch_blend_s
        if source != target:
            self.switch.request(source, config.switch_blend_s)

    def choose_models_with(self, chooser: ModelChooser | None,
                           policies: Mapping[str, Policy] | None = None) -> None:
        """Let ``chooser`` name the model each control period (``model:=auto``); None = stop.

        Each period, before the torque is computed, ``chooser.update`` gets the 32 kinematic
        features of the history; a name other than the running model's starts the same
        blended switch as :meth:`reconfigure`, at this period. When the history breaks (bad
        input, warm-up after a gap) ``chooser.interrupt()`` is called.

        :param policies: model name -> policy, for every name the chooser can return.
        """
        self._chooser = chooser
        self._chooser_policies = dict(policies or {})

    def push(self, sample: JointSample, received_ns: int | None = None) -> Status:
        """Store one input sample; ``received_ns`` is the local clock at receipt (watchdog).

        Only an accepted sample feeds the watchdog: a stream of dropped (out-of-order) samples
        must not keep the last torque alive.

        :returns: BAD_INPUT for a rejected sample, else WARMING_UP or OK.
        """
        received = sample.stamp_ns if received_ns is None else int(received_ns)
        angle = joint_values(sample.angle_rad)
        velocity = joint_values(sample.velocity_rad_s)
        if not values_in_range(angle, velocity):
            self._fresh_received_ns = received
            self.bad_samples += 1
            self._bad_input = True
            self.history.reset()
            self._delay.clear()
            return Status.BAD_INPUT
        self._bad_input = False
        if self.history.push_values(sample.stamp_ns, angle, velocity) > 0:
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
        features = self._features  # reused: no per-step allocation on the way in
        self.history.write_window(features)
        if self._chooser is not None:
            self._choose(features[:N_WINDOW].copy())
        source = self.switch.begin_period()  # a pending switch starts here, a period boundary
        features[N_WINDOW] = source.delay_s
        forward_one = getattr(source.policy, 'forward_one', None)
        if forward_one is not None:
            normalized = forward_one(features)
        else:  # a plain callable may keep its input: give it its own
            normalized = np.asarray(source.policy(features.copy()),
                                    dtype=np.float64).reshape(N_JOINTS)
        torque = np.array(clamp_torque_values(normalized.tolist(), source.max_torque_nm))
        if not self.switch.blending:
            return torque
        blended = self.switch.torque_nm(features[:N_WINDOW], current_nm=torque)
        return clamp_torque(blended, self.config.max_torque_nm)

    def _choose(self, kinematic_features: np.ndarray) -> None:
        name = self._chooser.update(kinematic_features)
        if name != self.switch.target.name:
            self.switch.request(TorqueSource(name, self._chooser_policies[name],
                                             self.config.delay_s, self.config.max_torque_nm),
                                self.config.switch_blend_s)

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
        self.switch.finish()  # nothing to crossfade from a zero output
        if self._chooser is not None and status in (Status.BAD_INPUT, Status.WARMING_UP):
            self._chooser.interrupt()  # the history broke: the stride in progress is lost
        self._last_output = np.zeros(N_JOINTS)
        self._last_output_stamp_ns = None
        self._computed_grid_ns = None
        return TorqueCommand(int(stamp_ns), np.zeros(N_JOINTS), status)
