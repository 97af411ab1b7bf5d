"""One headless walk (``exo-sim walk``): SimRunner + optional in-process ECN -> summary dict.

The ECN is the real controller core (exo_controller.core.controller.EcnController, message
mode), fed with the simulated hip/knee angles and velocities every 10 ms (stamps = sim time);
its command goes through the simulator's actuation delay line before it is applied.
"""

from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable

import numpy as np

from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.walk.runner import SimRunner, StepRecord, WalkConfig
from exo_sim.core.walk.summary import build_summary

_EXO_IN_LEG = [LEG_JOINTS.index(j) for j in EXO_JOINTS]


@dataclass
class WalkResult:
    """Summary dict and the step records of a walk."""

    summary: dict
    records: list[StepRecord]


def make_ecn_controller(model: str):
    """Build an EcnController of a saved ECN (name under models/ or folder); also the model."""
    from exo_controller.core.controller import ControllerConfig, EcnController
    from exo_controller.core.model_io import load_model

    loaded = load_model(model)
    ctrl = EcnController(loaded.numpy_net, ControllerConfig(
        delay_s=float(loaded.card.get('default_delay_s', 0.025)),
        max_torque_nm=loaded.max_torque_nm))
    return ctrl, loaded


def drive_walk(runner: SimRunner, duration_s: float, *, ecn: str | None = None,
               progress: Callable[[float, float], None] | None = None
               ) -> tuple[list[StepRecord], float, dict | None]:
    """Step ``runner`` for ``duration_s`` simulated seconds or until a fall.

    With ``ecn`` (model name or folder) the real controller core runs in message mode on the
    runner's sensed hip/knee angles and velocities every control step and its command goes to
    the runner (through the actuation delay). Used by :func:`run_walk` and the muscle walk.
    :returns: (step records, wall time s, {'name', 'path', 'weights_sha256'} of the ECN or
        None).
    """
    ctrl = None
    ecn_info = None
    if ecn is not None:
        from exo_controller.core.controller import JointSample
        ctrl, loaded = make_ecn_controller(ecn)
        ecn_info = {'name': loaded.name, 'path': str(loaded.path),
                    'weights_sha256': loaded.card.get('weights_sha256')}
    n_steps = int(round(duration_s / runner.config.control_dt_s))
    records: list[StepRecord] = []
    t0 = time.perf_counter()
    for k in range(n_steps):
        if ctrl is not None:
            q, qd = runner.joint_state()
            stamp_ns = int(round(runner.time_s * 1e9))
            cmd = ctrl.step(JointSample(stamp_ns=stamp_ns, angle_rad=q[_EXO_IN_LEG],
                                        velocity_rad_s=qd[_EXO_IN_LEG]))
            runner.set_exo_command(cmd.torque_nm)
        rec = runner.step()
        records.append(rec)
        if progress is not None and k % 100 == 99:
            progress(rec.time_s, duration_s)
        if rec.fell:
            break
    return records, time.perf_counter() - t0, ecn_info


def run_walk(config: WalkConfig, duration_s: float, *, policy: WalkPolicy | None,
             ecn: str | None = None,
             progress: Callable[[float, float], None] | None = None) -> WalkResult:
    """Walk for ``duration_s`` simulated seconds or until the human falls.

    :param ecn: ECN model name or folder; None = exo torque zero.
    :param progress: called as progress(time_s, duration_s) about once per simulated second.
    """
    runner = SimRunner(config, policy)
    records, wall, ecn_info = drive_walk(runner, duration_s, ecn=ecn, progress=progress)
    summary = walk_summary(runner, records, wall, duration_s=duration_s, policy=policy,
                           ecn_info=ecn_info)
    return WalkResult(summary=summary, records=records)


def _foot(runner) -> str | None:
    """Return the planar human's foot model (``SimConfig.foot``); None for other runners."""
    sim = getattr(getattr(runner, 'env', None), 'sim', None)
    return getattr(getattr(sim, 'config', None), 'foot', None)


def walk_summary(runner: SimRunner, records: list[StepRecord], wall_s: float, *,
                 duration_s: float, policy: WalkPolicy | None, ecn_info: dict | None,
                 extra: dict | None = None) -> dict:
    """``summary.json`` of a walk driven by :func:`drive_walk` (settings from the runner).

    :param extra: more top-level fields (e.g. the muscle walk's model settings).
    """
    config = runner.config
    gait = runner.command_gait
    inputs = [r.speed_input_mps for r in records]
    return build_summary(
        records, commanded_speed_mps=config.speed_mps, slope_deg=config.slope_deg,
        body_mass_kg=round(runner.body_mass_kg, 3), body_height_m=config.height_m,
        wall_time_s=wall_s, reference=gait,
        extra={'duration_s': duration_s, 'actuation_delay_s': config.actuation_delay_s,
               'seed': config.seed, 'control_rate_hz': 1.0 / config.control_dt_s,
               'physics_dt_s': config.physics_dt_s, 'ecn': ecn_info,
               'speed_regulation': config.speed_regulation,
               'speed_input_mean_mps': (round(float(np.mean(inputs)), 4) if inputs
                                        else config.speed_mps),
               'policy': (policy.card.get('path') if policy is not None else None),
               'policy_weights_sha256': (policy.card.get('weights_sha256')
                                         if policy is not None else None),
               # the torque-driven planar human; a muscle model's extra overrides these
               'human_model': 'planar', 'muscle_count': 0,
               'foot': _foot(runner),
               'effort': {'activation_sq_mean': None},
               **(extra or {}),
               'stride_period_reference_s': round(gait.stride_period_s, 4),
               'wall_time_s': round(wall_s, 3)})


def records_arrays(records: list[StepRecord]) -> dict[str, np.ndarray]:
    """Stack records into arrays (for files and tests)."""
    return {
        'time_s': np.array([r.time_s for r in records]),
        'angle_rad': np.array([r.angle_rad for r in records]),
        'velocity_rad_s': np.array([r.velocity_rad_s for r in records]),
        'bio_nm': np.array([r.bio_nm for r in records]),
        'total_nm': np.array([r.total_nm for r in records]),
        'exo_nm': np.array([r.exo_nm for r in records]),
        'grf_n': np.array([r.grf_n for r in records]),
    }
