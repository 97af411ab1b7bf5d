"""``exo-sim train-mcn``, ``mcn-check``, ``mcn-walk``: the muscle coordination network (MCN).

Examples::

    exo-sim train-mcn --out models/mcn                     # a few minutes on one core
    exo-sim train-mcn --out /tmp/mcn --smoke               # CI smoke, a few seconds
    exo-sim mcn-check --model models/mcn --out out/mcn_check
    exo-sim mcn-walk --speed 1.2 --no-activation-dynamics --duration 30 --out out/mcn_walk

Until ``exo_sim/cli.py`` registers this module, ``python3 -m exo_sim.cli_mcn <subcommand>``
runs the same commands.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import shlex
import sys


def add_parser(sub) -> None:
    """Register ``train-mcn``, ``mcn-check`` and ``mcn-walk``."""
    p = sub.add_parser('train-mcn', help='train the muscle coordination network (MCN)')
    p.add_argument('--out', required=True, help='model folder to write (models/mcn)')
    p.add_argument('--samples', type=int, default=None, help='training states (80000)')
    p.add_argument('--steps', type=int, default=None, help='Adam steps (20000)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--w-effort', type=float, default=None,
                   help='activation effort weight of the loss (0.001)')
    p.add_argument('--smoke', action='store_true',
                   help='CI smoke: 2000 states, 300 steps, 200 held-out states')
    p.set_defaults(func=run_train)
    c = sub.add_parser('mcn-check', help='held-out torque tracking of an MCN (+ figure)')
    c.add_argument('--model', required=True, help='MCN folder (models/mcn)')
    c.add_argument('--out', required=True, help='output folder (metrics.json, figure)')
    c.add_argument('--samples', type=int, default=5000, help='held-out states')
    c.add_argument('--seed', type=int, default=777, help='held-out sampling seed')
    c.add_argument('--optimal', type=int, default=500,
                   help='states also solved exactly (bounded least squares) for comparison')
    c.set_defaults(func=run_check)
    _add_walk_parser(sub)


def _add_walk_parser(sub) -> None:
    from exo_sim.core.sim.anthropometry import MEDIAN_HEIGHT_M, MEDIAN_MASS_KG
    w = sub.add_parser('mcn-walk', help='closed-loop walk on the muscle model: human policy '
                       '-> PD torque -> MCN -> muscles (summary.json, timeseries.csv)')
    w.add_argument('--speed', type=float, required=True, help='commanded speed, m/s')
    w.add_argument('--slope', type=float, default=0.0, help='slope, deg, incline positive')
    w.add_argument('--duration', type=float, default=30.0, help='simulated seconds')
    w.add_argument('--mass', type=float, default=MEDIAN_MASS_KG, help='body mass, kg')
    w.add_argument('--height', type=float, default=MEDIAN_HEIGHT_M, help='body height, m')
    w.add_argument('--ecn', default=None, help='ECN model name under models/ or a folder')
    w.add_argument('--mcn', default=None, help='MCN folder (default models/mcn)')
    w.add_argument('--policy', default='', help='human policy folder (default '
                   'models/human_policy)')
    w.add_argument('--no-activation-dynamics', action='store_true',
                   help='activation = MCN output (no 10/40 ms muscle activation dynamics)')
    w.add_argument('--activation-compensation', action='store_true',
                   help='with activation dynamics: excitation chosen so the activation '
                   'reaches the MCN output in one physics step where it can')
    w.add_argument('--physics-dt', type=float, default=0.002, help='MuJoCo step, s (0.002 '
                   'or 0.001; the control step is 0.01)')
    w.add_argument('--fmax-scale', type=float, default=1.0,
                   help='muscle-strength scale: factor on every F_max (1 = the table)')
    w.add_argument('--delay', type=float, default=0.025, help='actuation delay, s')
    w.add_argument('--seed', type=int, default=0)
    w.add_argument('--no-speed-regulation', action='store_true',
                   help='give the policy the commanded speed unchanged (no outer speed loop)')
    w.add_argument('--out', required=True, help='output folder')
    w.set_defaults(func=run_walk)


def default_mcn_dir() -> Path:
    """models/mcn of the repository (EXO_REPO_ROOT or above this file), else ./models/mcn."""
    import os
    roots = [Path(os.environ['EXO_REPO_ROOT'])] if os.environ.get('EXO_REPO_ROOT') else []
    roots += list(Path(__file__).resolve().parents)
    for root in roots:
        if (root / 'models' / 'mcn' / 'model_card.json').is_file():
            return root / 'models' / 'mcn'
    return Path('models') / 'mcn'


def run_walk(args) -> int:
    """Run ``mcn-walk``; exit 0 when the summary was written (even after a fall), 2 on errors."""
    import csv
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.mcn.network import load_mcn
    from exo_sim.core.mcn.walk import run_mcn_walk, timeseries_rows
    from exo_sim.core.sim.muscles import MuscleOptions
    from exo_sim.core.walk.runner import resolve_policy, WalkConfig
    try:
        config = WalkConfig(speed_mps=args.speed, slope_deg=args.slope, height_m=args.height,
                            mass_kg=args.mass, actuation_delay_s=args.delay, seed=args.seed,
                            physics_dt_s=args.physics_dt,
                            speed_regulation=not args.no_speed_regulation)
        muscle_options = MuscleOptions(activation_dynamics=not args.no_activation_dynamics,
                                       fmax_scale=args.fmax_scale)
        mcn = load_mcn(args.mcn if args.mcn else default_mcn_dir())
        policy = resolve_policy(args.policy)
    except ExoSimError as err:
        print(f'exo-sim mcn-walk: {err}', file=sys.stderr)
        return 2
    if policy is None:
        print('exo-sim mcn-walk: no human policy (reference PD only); the human will fall '
              'soon', file=sys.stderr)

    def progress(t: float, total: float) -> None:
        print(f'\rmcn-walk {t:5.1f}/{total:.1f} s', end='', file=sys.stderr, flush=True)

    from exo_controller.core.errors import ExoControllerError
    try:
        result = run_mcn_walk(config, args.duration, policy=policy, mcn=mcn,
                              muscle_options=muscle_options,
                              compensate_activation=args.activation_compensation,
                              ecn=args.ecn, progress=progress)
    except ExoControllerError as err:
        print(f'exo-sim mcn-walk: cannot load ECN {args.ecn!r}: {err}', file=sys.stderr)
        return 2
    print('', file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    s = result.summary
    s['command'] = _command('exo-sim mcn-walk')
    (out / 'summary.json').write_text(json.dumps(s, indent=2) + '\n')
    head, rows = timeseries_rows(result.records)
    with open(out / 'timeseries.csv', 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(head)
        writer.writerows(rows)
    mu = s['muscle']
    print(f'mcn-walk: fell={s["fell"]} walked {s["time_walked_s"]:.2f} s, mean speed '
          f'{s["mean_speed_mps"]:.3f} m/s (cmd {s["commanded_speed_mps"]}), slope '
          f'{s["slope_deg"]} deg, tracking RMS {mu["tracking_rms_all_nm"]} N*m, hip_r bio RMS '
          f'{s["moments"]["hip_r"]["bio_rms_nm"]} N*m, rtf {s["real_time_factor"]}x -> '
          f'{out / "summary.json"}')
    return 0


def _command(default: str) -> str:
    argv = sys.argv[1:]
    for name in ('train-mcn', 'mcn-check', 'mcn-walk'):
        if name in argv:
            return 'exo-sim ' + ' '.join(shlex.quote(a) for a in argv[argv.index(name):])
    return default


def run_train(args) -> int:
    """Train and save; exit 0, or 2 on bad settings."""
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.mcn.network import save_mcn, train_mcn, TrainMcnConfig
    cmd = _command(f'exo-sim train-mcn --out {args.out}')
    kw = {'seed': args.seed, 'command': cmd}
    if args.smoke:
        kw.update(samples=2000, heldout_samples=200, steps=300, log_every=100,
                  optimal_check_samples=50, n_bodies=2)
    if args.samples is not None:
        kw['samples'] = args.samples
    if args.steps is not None:
        kw['steps'] = args.steps
    if args.w_effort is not None:
        kw['w_effort'] = args.w_effort
    if kw.get('samples', 1) < 1 or kw.get('steps', 1) < 1:
        print('exo-sim train-mcn: --samples and --steps must be >= 1', file=sys.stderr)
        return 2
    try:
        net, card = train_mcn(TrainMcnConfig(**kw))
        out = save_mcn(args.out, net, card)
    except ExoSimError as err:
        print(f'exo-sim train-mcn: {err}', file=sys.stderr)
        return 2
    print(f'train-mcn: wrote {out}')
    return 0


def run_check(args) -> int:
    """Evaluate an MCN on held-out states and the 1.2 m/s reference cycle; exit 2 on errors."""
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.mcn.network import load_mcn, mcn_loss, optimal_activations, \
        reference_cycle, sample_dataset, SampleConfig, subset, tracking_metrics
    try:
        net = load_mcn(args.model)
    except ExoSimError as err:
        print(f'exo-sim mcn-check: {err}', file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    w = float(net.card.get('training', {}).get('w_effort', 1e-3))
    print(f'mcn-check: sampling {args.samples} held-out states (seed {args.seed})', flush=True)
    held = sample_dataset(SampleConfig(n_samples=args.samples, seed=args.seed),
                          progress=lambda m: print('mcn-check: ' + m, flush=True))
    act = net.forward_inputs(held.inputs())
    result = {'model': str(args.model), 'command': _command('exo-sim mcn-check'),
              'heldout': tracking_metrics(held, act), 'heldout_loss': mcn_loss(held, act, w),
              'w_effort': w, 'seed': args.seed}
    if args.optimal > 0:
        n = min(args.optimal, len(held))
        print(f'mcn-check: exact optimum on {n} states', flush=True)
        sub = subset(held, n)
        opt = optimal_activations(sub, w)
        result['optimal'] = {'n_samples': n, 'loss': mcn_loss(sub, opt, w),
                             'mcn_loss_same_states': mcn_loss(sub, act[:n], w),
                             'tracking': tracking_metrics(sub, opt)}
    cycle = reference_cycle(1.2)
    cyc_act = net.forward_inputs(cycle.inputs())
    result['reference_cycle_1p2_mps'] = tracking_metrics(cycle, cyc_act)
    cyc_opt = optimal_activations(cycle, w)
    _figure(cycle, cyc_act, cyc_opt, out / 'mcn_tracking_1p2mps.png')
    (out / 'metrics.json').write_text(json.dumps(result, indent=2) + '\n')
    _print_table(result)
    print(f'mcn-check: wrote {out / "metrics.json"} and {out / "mcn_tracking_1p2mps.png"}; '
          f'held-out RMS error {result["heldout"]["rms_error_all_nm"]:.2f} N*m over '
          f'{len(held)} states')
    return 0


def _print_table(result: dict) -> None:
    print('joint            RMS err N*m  % of ref RMS  % of range  in range')
    for name, j in result['heldout']['joints'].items():
        print(f'{name:16s} {j["rms_error_nm"]:10.2f}  {j["rms_error_pct_of_ref_rms"]:11.1f}  '
              f'{j["rms_error_pct_of_range"]:9.2f}  {j["achievable_fraction"]:8.3f}')


def _figure(cycle, act, opt, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    from exo_sim.core.mcn.network import achieved_torque
    from exo_sim.core.sim.model_builder import LEG_JOINTS
    phase = np.linspace(0.0, 100.0, len(cycle))
    tau = achieved_torque(cycle, act)
    tau_opt = achieved_torque(cycle, opt)
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    for j, name in enumerate(LEG_JOINTS):
        ax = axes[j // 2, j % 2]
        ax.plot(phase, cycle.torque_des_nm[:, j], 'k-', lw=2, label='desired (Schwartz x mass)')
        ax.plot(phase, tau[:, j], 'C1--', label='MCN: L a + b')
        ax.plot(phase, tau_opt[:, j], 'C0:', label='exact optimum')
        ax.set_title(name)
        ax.set_ylabel('torque (N*m, flexion +)')
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('gait cycle (%), right heel strike = 0')
    axes[0, 0].legend(fontsize=8)
    fig.suptitle('MCN torque tracking, reference gait 1.2 m/s, median body (75.35 kg)')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """``python3 -m exo_sim.cli_mcn``: the two subcommands without the exo-sim dispatcher."""
    parser = argparse.ArgumentParser(prog='exo-sim', description=__doc__.splitlines()[0])
    add_parser(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == '__main__':
    sys.exit(main())
