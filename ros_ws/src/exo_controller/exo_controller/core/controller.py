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
stamp t + delay. While the delay line fills (no command released since the start or a restart)
the command is zero with status DELAYING; the periods are computed meanwhile as without a delay
(a crossfade and the model chooser go on).

Clock jumps: the history's rule for the input stamp decides, and a jump is handled the same way
with and without an output delay, in both trigger modes:

- a step back of at most ``max_gap_s`` (a repeated or reordered sample): the sample is dropped;
  nothing is computed or released from it, the last command stands (until the watchdog);
- a jump back of more than ``max_gap_s`` (a replay restarted, a looped bag, a sim reset) or
  forward by more than ``max_gap_s`` (a pause, a clock jump): a restart. Commands still queued
  in the delay line are dropped (none computed from samples before the restart is ever
  published), and the commands after it are those of a fresh controller fed the new samples
  only: zero with WARMING_UP for 3 samples, then, with an output delay, zero with DELAYING until
  the first new command is due, then OK. The slew limit starts again as at the start (from
  the first new command), the model chooser's stride is interrupted, a crossfade ends.

A forward jump is a restart whether or not the watchdog fired meanwhile (a clock jump with the
input arriving on time does not make it fire; a real pause longer than ``watchdog_s`` does, in a
node, and gives one STALE zero first).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Callable, Mapping, NamedTuple, Protocol

import numpy as np

from exo_controller.core.ecn_params import ECN_NODE_SPEC
from exo_controller.core.errors import ConfigError
from exo_controller.core.features import (checked_sample, feature_buffer, N_JOINTS, N_WINDOW,
                                          SAMPLE_PERIOD_NS)
from exo_controller.core.history import KinematicsHistory
from exo_controller.core.model_switch import ModelSwitch, TorqueSource
from exo_controller.core.safety import (clamp_torque, clamp_torque_values, DelayLine,
                                        slew_limit)

assert N_JOINTS == 4  # the step unpacks one sample as 4 named floats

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


class JointSample(NamedTuple):
    """One kinematics sample, joint order JOINT_NAMES.

    :param stamp_ns: sample time, integer ns.
    :param angle_rad: (4,) flexion-positive angles, rad.
    :param velocity_rad_s: (4,) angular velocities, rad/s.
    """

    stamp_ns: int
    angle_rad: np.ndarray
    velocity_rad_s: np.ndarray


class TorqueCommand(NamedTuple):
    """A command to publish (immutable; a named tuple, cheap to build once per step).

    :param stamp_ns: stamp of the newest input used (+ output delay), ns.
    :param torque_nm: (4,) flexion-positive torques, N*m, clamped and finite; the command's
        own array.
    :param status: why it has this value.
    """

    stamp_ns: int
    torque_nm: np.ndarray
    status: Status


# Plain names for the statuses: an enum member lookup costs more than the rest of a step's
# bookkeeping.
_OK, _WARMING_UP, _DELAYING = Status.OK, Status.WARMING_UP, Status.DELAYING
_BAD_INPUT, _STALE = Status.BAD_INPUT, Status.STALE
_new_command = tuple.__new__  # TorqueCommand without its Python-level __new__: (cls, fields)
_multiply = np.multiply


class EcnController:
    """Compose history, features, policy and safety.

    :param policy: (33,) -> (4,) normalized torques, e.g. ``LoadedModel.numpy_net``.
    :param config: validated settings.
    :param model_name: name of the policy's model (logs, :attr:`model_name`).

    :meth:`reconfigure` changes the settings and the model while running: a new model,
    ``delay_s`` or ``max_torque_nm`` starts a crossfade at the next control period (a new
    100 Hz grid point) through :class:`~exo_controller.core.model_switch.ModelSwitch`; the
    history is kept.

    A step does as little as it can, since at 100 Hz it runs with cold caches and every
    Python or numpy call costs several times its hot time: the history writes its window into
    the network's input buffer in place, the 4-joint bookkeeping (range check, clamp, last
    output) is plain Python floats, and the common case (no output delay, slew limit, model
    chooser or switch in progress) bypasses the delay line and the switch's blend. The other
    paths compute the same numbers the general way.
    """

    def __init__(self, policy: Policy, config: ControllerConfig | None = None,
                 model_name: str = 'model') -> None:
        self.config = config or ControllerConfig()
        self.switch = ModelSwitch(TorqueSource(model_name, policy, self.config.delay_s,
                                               self.config.max_torque_nm),
                                  SAMPLE_PERIOD_S, self.config.switch_blend_s)
        self._chooser: ModelChooser | None = None
        self._chooser_policies: Mapping[str, Policy] = {}
        # the network's input: the history keeps its window in [:32], the delay goes in [32]
        self._features = feature_buffer(self.config.delay_s)
        self._features_view = memoryview(self._features)
        self.history = KinematicsHistory(self.config.max_gap_s, window=self._features)
        self._delay = DelayLine(self.config.output_delay_s)
        self._last_output: list[float] = [0.0] * N_JOINTS
        self._last_output_stamp_ns: int | None = None
        # stamp of the newest zero command (warming up, bad input, stale, delay line filling):
        # with a slew limit the first torque after it ramps up from zero
        self._zero_stamp_ns: int | None = None
        self._fresh_received_ns: int | None = None
        self._computed_grid_ns: int | None = None
        self._bad_input = False
        self._forward_policy: Policy | None = None
        self._forward_one: Callable[[np.ndarray], np.ndarray] | None = None
        self.bad_samples = 0
        self._derive_settings()

    def _derive_settings(self) -> None:
        # what a step reads per call, worked out once per change of settings
        self._watchdog_ns = self.config.watchdog_s * 1e9
        self._direct = (self._delay.delay_ns == 0 and not self.config.slew_rate_nm_s
                        and self._chooser is None)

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
        self._derive_settings()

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
        self._derive_settings()

    def push(self, sample: JointSample, received_ns: int | None = None) -> Status:
        """Store one input sample; ``received_ns`` is the local clock at receipt (watchdog).

        Only an accepted sample feeds the watchdog: a stream of dropped (out-of-order) samples
        must not keep the last torque alive.

        :returns: BAD_INPUT for a rejected sample, else WARMING_UP or OK.
        """
        stamp_ns = sample.stamp_ns
        return self._push(stamp_ns, sample.angle_rad, sample.velocity_rad_s,
                          stamp_ns if received_ns is None else int(received_ns))

    def _push(self, stamp_ns: int, angle_rad, velocity_rad_s, received_ns: int) -> Status:
        values = checked_sample(angle_rad, velocity_rad_s)
        if values is None:
            self._reject(received_ns)
            return _BAD_INPUT
        self._bad_input = False
        history = self.history
        if history.push_values(stamp_ns, values[0], values[1]) > 0:
            self._fresh_received_ns = received_ns
        if history.ready:
            return _OK
        # a restart (or the start): drop what was queued before it now, since the timer may
        # not tick before the history is ready again
        self._delay.clear()
        return _WARMING_UP

    def reject(self, stamp_ns: int, received_ns: int) -> TorqueCommand:
        """Take a message that yields no sample (a joint or a value missing) as a bad sample.

        Zero torque at once, the history restarts, ``bad_samples`` counts it and the watchdog
        restarts from ``received_ns`` (the input is there, just unusable), exactly as for a
        non-finite sample; until a good sample arrives the commands are ``bad_input`` zeros.

        :returns: the zero command to publish now, stamped ``stamp_ns``.
        """
        self._reject(int(received_ns))
        return self._zero(stamp_ns, _BAD_INPUT)

    def _reject(self, received_ns: int) -> None:
        # a bad sample restarts the watchdog (the node knows the input is there) and the history
        self._fresh_received_ns = received_ns
        self.bad_samples += 1
        self._bad_input = True
        self.history.reset()
        self._delay.clear()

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
        # :meth:`push` then :meth:`_output`, written out for the common case (a valid sample
        # on a new grid point, computed without delay line, slew limit, chooser or blend);
        # every other case goes through the general methods.
        stamp_ns = sample.stamp_ns
        now_ns = stamp_ns if received_ns is None else int(received_ns)
        values = checked_sample(sample.angle_rad, sample.velocity_rad_s)
        if values is None:
            self._reject(now_ns)
            return self._zero(stamp_ns, _BAD_INPUT)
        self._bad_input = False
        history = self.history
        if history.push_values(stamp_ns, values[0], values[1]) > 0:
            # fresh, so not stale: the watchdog (> 0 s) starts from now
            self._fresh_received_ns = now_ns
            grid_ns = history.newest_grid_stamp_ns
            source = (self.switch.begin_steady_period()
                      if history.ready and grid_ns != self._computed_grid_ns and self._direct
                      and not self._delay.items else None)
            if source is not None:
                self._computed_grid_ns = grid_ns
                torque, self._last_output = self._source_torque(source)
                stamp_ns = int(stamp_ns)
                self._last_output_stamp_ns = stamp_ns
                return _new_command(TorqueCommand, (stamp_ns, torque, _OK))
        else:
            fresh_ns = self._fresh_received_ns
            if fresh_ns is None or now_ns - fresh_ns >= self._watchdog_ns:
                return self._stale(now_ns)
        return self._output(stamp_ns)

    def command_at(self, now_ns: int) -> TorqueCommand:
        """Timer mode (and the message-mode watchdog): the command to publish at ``now_ns``."""
        fresh_ns = self._fresh_received_ns
        if fresh_ns is None or now_ns - fresh_ns >= self._watchdog_ns:
            return self._stale(now_ns)
        return self._output(self.history.last_stamp_ns or 0)

    def _stale(self, now_ns: int) -> TorqueCommand:
        # Queued commands were computed from inputs that are now too old to act on (the zero
        # drops them). The grid point already computed stays marked, so only a fresh sample
        # yields a torque again.
        computed_grid_ns = self._computed_grid_ns
        command = self._zero(now_ns, _STALE)  # no input is used: stamp with the clock
        self._computed_grid_ns = computed_grid_ns
        return command

    def raw_command(self) -> np.ndarray:
        """ECN torque in N*m (clamped) for the current history; zeros when not ready."""
        if not self.history.ready:
            return np.zeros(N_JOINTS)
        features = self._features  # the history's window is in [:32]
        if self._chooser is not None:
            self._choose(features[:N_WINDOW].copy())
        source = self.switch.begin_period()  # a pending switch starts here, a period boundary
        torque = self._source_torque(source)[0]
        if not self.switch.blending:
            return torque
        blended = self.switch.torque_nm(features[:N_WINDOW], current_nm=torque)
        return clamp_torque(blended, self.config.max_torque_nm)

    def _source_torque(self, source: TorqueSource) -> tuple[np.ndarray, list[float]]:
        """Compute ``source``'s clamped torque (N*m) for the history in the input buffer.

        :returns: the torque as a new (4,) array and as 4 floats (equal values).
        """
        features = self._features
        self._features_view[N_WINDOW] = source.delay_s
        policy = source.policy
        if policy is not self._forward_policy:
            self._forward_policy = policy
            self._forward_one = getattr(policy, 'forward_one', None)
        forward_one = self._forward_one
        if forward_one is not None:
            normalized = forward_one(features)
        else:  # a plain callable may keep its input: give it its own
            normalized = np.asarray(policy(features.copy()), dtype=np.float64).reshape(N_JOINTS)
        max_nm = source.max_torque_nm
        # one ufunc (its machinery is warm from the network) makes the command's own array
        torque = _multiply(normalized, max_nm)
        values = torque.tolist()
        t0, t1, t2, t3 = values
        low_nm = -max_nm
        if low_nm <= t0 <= max_nm and low_nm <= t1 <= max_nm and low_nm <= t2 <= max_nm \
                and low_nm <= t3 <= max_nm:
            return torque, values  # within the clamp (a tanh output always is)
        values = clamp_torque_values(normalized.tolist(), max_nm)
        return np.array(values), values

    def _choose(self, kinematic_features: np.ndarray) -> None:
        name = self._chooser.update(kinematic_features)
        if name != self.switch.target.name:
            self.switch.request(TorqueSource(name, self._chooser_policies[name],
                                             self.config.delay_s, self.config.max_torque_nm),
                                self.config.switch_blend_s)

    def _output(self, input_stamp_ns: int) -> TorqueCommand:
        if self._bad_input:
            return self._zero(input_stamp_ns, _BAD_INPUT)
        history = self.history
        if not history.ready:
            return self._zero(input_stamp_ns, _WARMING_UP)
        grid_ns = history.newest_grid_stamp_ns
        delay = self._delay
        if grid_ns != self._computed_grid_ns:
            self._computed_grid_ns = grid_ns
            source = self.switch.begin_steady_period() if self._direct and not delay.items \
                else None
            if source is not None:
                # nothing queued, slewed, chosen or blended: the source's torque is the output
                torque, self._last_output = self._source_torque(source)
                stamp_ns = int(input_stamp_ns)
                self._last_output_stamp_ns = stamp_ns
                return _new_command(TorqueCommand, (stamp_ns, torque, _OK))
            delay.push(input_stamp_ns, self.raw_command())
        due = delay.pop_due(input_stamp_ns)
        if due is None:
            last_stamp_ns = self._last_output_stamp_ns
            if delay.delay_ns and last_stamp_ns is None:
                # the line is filling: the output is already zero, and the period computed,
                # a crossfade and the chooser's stride go on as without a delay
                self._zero_stamp_ns = int(input_stamp_ns)
                return TorqueCommand(int(input_stamp_ns), np.zeros(N_JOINTS), _DELAYING)
            return _new_command(TorqueCommand, (last_stamp_ns or input_stamp_ns,
                                                np.array(self._last_output), _OK))
        stamp_ns, torque = due
        stamp_ns += delay.delay_ns
        # the previous command: a torque, or else a zero (``_last_output`` is zeros after one)
        previous_ns = self._last_output_stamp_ns
        if previous_ns is None:
            previous_ns = self._zero_stamp_ns
        if self.config.slew_rate_nm_s and previous_ns is not None:
            # a clock step back (dt <= 0) keeps the previous command, a zero after a zero
            dt_s = (stamp_ns - previous_ns) * 1e-9
            # both ends are within the clamp, so the slew-limited torque is too
            torque = slew_limit(np.array(self._last_output), torque, dt_s,
                                self.config.slew_rate_nm_s)
        self._last_output = torque.tolist()
        self._last_output_stamp_ns = stamp_ns
        return TorqueCommand(stamp_ns, torque, _OK)  # the queued array, referenced nowhere else

    def _zero(self, stamp_ns: int, status: Status) -> TorqueCommand:
        # bad input, a history warming up (the start or a restart) or a stale input: nothing
        # computed before may still be released
        self._delay.clear()
        self.switch.finish()  # nothing to crossfade from a zero output
        if self._chooser is not None and status in (_BAD_INPUT, _WARMING_UP):
            self._chooser.interrupt()  # the history broke: the stride in progress is lost
        self._last_output = [0.0] * N_JOINTS
        self._last_output_stamp_ns = None
        self._zero_stamp_ns = int(stamp_ns)
        self._computed_grid_ns = None
        return TorqueCommand(int(stamp_ns), np.zeros(N_JOINTS), status)
