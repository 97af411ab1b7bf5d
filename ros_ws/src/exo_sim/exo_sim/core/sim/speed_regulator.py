"""Outer speed loop of the simulated human: keeps the mean walking speed at the command.

The human policy's speed input (observation 19) also sets the reference gait's time scaling
(stride period); it is a gait parameter that the policy tracks with a slope- and body-dependent
bias (on +10 deg at 0.65 m/s it walks at half the speed and falls; at 2.0 m/s the small body
walks 10 % slow). People regulate their speed on top of their gait pattern; this PI loop does
the same for the simulated human: it measures the forward speed averaged with a time constant
``tau_s`` and sets the policy's speed input to

    v_in = v_cmd + kp * e + integral(ki * e dt),   e = v_cmd - v_avg,

with the integral limited to +/- ``integral_limit_mps`` and ``v_in`` clipped to
``[max(min_input_mps, v_cmd - max_deviation_mps), min(max_input_mps, v_cmd +
max_deviation_mps)]`` (the bounds never exclude ``v_cmd`` itself). Walks take the input
bounds from the policy (:func:`exo_sim.core.walk.runner.speed_input_range_mps`): a policy trained
with this loop in the environment records its range (0.45-2.15 m/s for the committed one); the
defaults 0.65-2.0 m/s are the commanded range of a policy trained without it, outside which
such a policy falls (measured with the 11.22 M policy: on -10 deg at 0.65 m/s the loop slowed
the input to 0.52-0.55 m/s and the walks fell after 6-7 s; on +10 deg at 2.0 m/s it raised the
input to 2.1-2.4 m/s and two bodies that walk 30 s without the loop fell within 5 s). All
speeds in m/s, times in s; pure Python, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from exo_sim.core.errors import ConfigError


@dataclass(frozen=True)
class SpeedRegulatorConfig:
    """PI gains and limits (defaults measured on the walk table, docs/simulation.md).

    :param kp: proportional gain, (m/s of input) per (m/s of error).
    :param ki: integral gain, 1/s. :param tau_s: time constant of the measured-speed average.
    :param integral_limit_mps: bound of the integral term.
    :param max_deviation_mps: largest |v_in - v_cmd|.
    :param min_input_mps: smallest speed input (the policy's trained minimum).
    :param max_input_mps: largest speed input (the policy's trained maximum, >= the minimum).
    :param quantum_mps: v_in is rounded to this step (the reference gait is rebuilt only when
        the rounded value changes).
    """

    kp: float = 1.0
    ki: float = 0.5
    tau_s: float = 2.0
    integral_limit_mps: float = 0.5
    max_deviation_mps: float = 0.4
    min_input_mps: float = 0.65
    max_input_mps: float = 2.0
    quantum_mps: float = 0.01

    def __post_init__(self) -> None:
        values = (self.kp, self.ki, self.tau_s, self.integral_limit_mps,
                  self.max_deviation_mps, self.min_input_mps, self.max_input_mps,
                  self.quantum_mps)
        if not all(math.isfinite(v) and v >= 0.0 for v in values):
            raise ConfigError(f'speed regulator settings must be finite and >= 0, got {self}')
        if self.min_input_mps > self.max_input_mps:
            raise ConfigError(f'speed regulator min_input_mps {self.min_input_mps} > '
                              f'max_input_mps {self.max_input_mps}')
        if self.tau_s <= 0.0 or self.quantum_mps <= 0.0:
            raise ConfigError('speed regulator tau_s and quantum_mps must be > 0, got '
                              f'{self.tau_s}, {self.quantum_mps}')


class SpeedRegulator:
    """PI loop from the measured forward speed to the policy's speed input (see module doc)."""

    def __init__(self, command_mps: float,
                 config: SpeedRegulatorConfig = SpeedRegulatorConfig()) -> None:
        if not (math.isfinite(command_mps) and command_mps > 0.0):
            raise ConfigError(f'commanded speed must be > 0 m/s, got {command_mps}')
        self.config = config
        self.command_mps = float(command_mps)
        self.reset()

    def reset(self) -> None:
        """Start again: average = command, integral = 0, input = command."""
        self.average_mps = self.command_mps
        self.integral_mps = 0.0
        self.input_mps = self.command_mps

    def update(self, forward_speed_mps: float, dt_s: float) -> float:
        """Take one forward-speed sample (m/s) after a step of ``dt_s``; return the new input."""
        c = self.config
        self.average_mps += min(1.0, dt_s / c.tau_s) * (forward_speed_mps - self.average_mps)
        error = self.command_mps - self.average_mps
        self.integral_mps = min(c.integral_limit_mps, max(
            -c.integral_limit_mps, self.integral_mps + c.ki * error * dt_s))
        lo = min(self.command_mps, max(c.min_input_mps, self.command_mps - c.max_deviation_mps))
        hi = max(self.command_mps, min(c.max_input_mps, self.command_mps + c.max_deviation_mps))
        raw = min(hi, max(lo, self.command_mps + c.kp * error + self.integral_mps))
        self.input_mps = round(raw / c.quantum_mps) * c.quantum_mps
        return self.input_mps
