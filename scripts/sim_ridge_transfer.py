"""Does the simulator's kinematics-to-moment map transfer? A ridge map fitted on simulated walks.

A diagnostic that separates the simulator from the network: the ridge regression of
``exo_eval.core.baselines`` (the ECN's 32 kinematic features -> the 4 moments, N*m/kg) is fitted
on simulated walks of a human policy instead of the Schwartz curves, at fixed penalties, and
scored on real trial bags (zero-lag Pearson r of hip and of knee torque, both legs pooled, as
``exo-eval transfer``; the Schwartz-fitted baseline is printed beside it for reference). If a
strongly penalized linear map of the simulated data transfers but the ECN does not, the network
fits details of the simulation that real walking does not share; if neither transfers, the
simulated moments are the problem.

    python scripts/sim_ridge_transfer.py --policy models/human_policy \\
        --bags out/transfer/bags [--hip-offset-rad -0.25] [--alphas 1,100,10000]

``--bags``: trial bag folders, e.g. the ``bags/`` that ``exo-eval transfer`` writes. The
simulated data: one 15 s walk per speed of ``--speeds`` (median body, level, the first 1 s
dropped), sensed angles (hip relative to the pelvis), as the ECN sees them; ``--hip-offset-rad``
is added to the simulated hip angles before the fit; ``--styles N`` walks N gait styles drawn
from ``exo_sim.core.sim.reference.STYLE_RANGES`` (seed 0) per speed instead of the unvaried
reference. Nothing here trains or ships a model.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np

CONTROL_STEPS = 1500
WARMUP_STEPS = 100


def simulated_classes(policy_dir: str, speeds_mps: list[float], hip_offset_rad: float,
                      n_styles: int = 0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """One ridge training class per speed: (features (N, 32), moments (N, 4) N*m/kg).

    ``n_styles`` > 0: the class holds that many walks, each with its own gait style.
    """
    from exo_eval.core.baselines import kinematic_features
    from exo_eval.core.inference import HISTORY_LEN
    from exo_sim.core.hcn.policy import load_policy
    from exo_sim.core.sim.reference import GaitStyle, STYLE_RANGES
    from exo_sim.core.walk.runner import SimRunner, WalkConfig
    from exo_sim.core.walk.walk import records_arrays

    policy = load_policy(policy_dir)
    rng = np.random.default_rng(0)
    classes = {}
    for speed in speeds_mps:
        styles = ([STYLE_RANGES.draw(rng) for _ in range(n_styles)] if n_styles
                  else [GaitStyle()])
        parts = []
        for style in styles:
            runner = SimRunner(WalkConfig(speed_mps=speed, style=style), policy)
            records = []
            for _ in range(CONTROL_STEPS):
                records.append(runner.step())
                if records[-1].fell:
                    break
            arrays = records_arrays(records[WARMUP_STEPS:])
            angle = arrays['angle_rad'][:, :4].copy()
            angle[:, :2] += hip_offset_rad
            features = kinematic_features(angle, arrays['velocity_rad_s'][:, :4])
            moments = arrays['bio_nm'][:, :4] / runner.body_mass_kg
            parts.append((features[HISTORY_LEN - 1:], moments[HISTORY_LEN - 1:]))
            print(f'simulated {speed:g} m/s: {len(records) / 100:.1f} s', file=sys.stderr)
        classes[f'{speed:g}'] = (np.concatenate([f for f, _ in parts]),
                                 np.concatenate([m for _, m in parts]))
    return classes


def score(fit, bags: list[Path]) -> list[tuple[str, float, float]]:
    """(bag name, hip r, knee r) of a ridge fit on every bag."""
    from exo_eval.core.bags import read_trial
    from exo_eval.core.baselines import predict_ridge_nm
    from exo_eval.core.metrics import pearson

    out = []
    for bag in bags:
        trial = read_trial(bag)
        predicted = predict_ridge_nm(trial, fit) / trial.mass_kg
        measured = trial.moment_nm_kg
        rows = [pearson(reference=measured[:, cols].T.ravel(),
                        predicted=predicted[:, cols].T.ravel()) for cols in ((0, 1), (2, 3))]
        out.append((bag.name, *rows))
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--policy', required=True, help='human policy folder')
    p.add_argument('--bags', required=True, type=Path, help='folder of trial bag folders')
    p.add_argument('--speeds', default='0.8,1.0,1.2,1.5,1.8', help='m/s, comma-separated')
    p.add_argument('--hip-offset-rad', type=float, default=0.0)
    p.add_argument('--alphas', default='1,100,10000,100000', help='ridge penalties')
    p.add_argument('--styles', type=int, default=0,
                   help='gait styles walked per speed (0 = the unvaried reference)')
    a = p.parse_args(argv)
    from exo_eval.core import baselines

    bags = sorted(d for d in a.bags.iterdir() if d.is_dir())
    if not bags:
        p.error(f'no trial bags in {a.bags}')
    classes = simulated_classes(a.policy, [float(s) for s in a.speeds.split(',')],
                                a.hip_offset_rad, a.styles)
    features = np.concatenate([c[0] for c in classes.values()])
    moments = np.concatenate([c[1] for c in classes.values()])
    fits = {'schwartz (baseline_ridge)': baselines.schwartz_ridge()}
    for alpha in (float(x) for x in a.alphas.split(',')):
        fits[f'simulated, alpha {alpha:g}'] = baselines.ridge_at(features, moments, alpha)
    print('| ridge fitted on | ' + ' | '.join(b.name for b in bags) + ' | mean |')
    print('|---' * (len(bags) + 2) + '|')
    for name, fit in fits.items():
        rows = score(fit, bags)
        cells = [f'{h:.2f} / {k:.2f}' for _, h, k in rows]
        mean = f'{np.mean([r[1] for r in rows]):.2f} / {np.mean([r[2] for r in rows]):.2f}'
        print(f'| {name} | ' + ' | '.join(cells) + f' | {mean} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
