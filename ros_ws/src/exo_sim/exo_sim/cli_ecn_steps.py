r"""``exo-sim ecn-sim-table`` and ``exo-sim train-ecn-all``: the ECN study steps of the simulator.

``ecn-sim-table`` walks every terrain and speed with and without the terrain's ECN and writes
``sim_table.json`` / ``sim_table.md`` (:mod:`exo_sim.core.ecn.sim_table`); ``--write-cards``
stores each terrain's rows in its model card (``metrics.in_simulation``). ``train-ecn-all``
trains the five terrain ECNs as the shipped ones were trained (:mod:`exo_sim.core.ecn.train_all`)
and then builds their in-simulation table into the cards; the evaluation steps on the sample
bags follow with ``exo-eval`` (printed at the end, docs/ecn_training.md). Exit codes: 0 done, 2
bad settings or models.

::

    exo-sim ecn-sim-table --policy models/human_policy_pool/hcn10_avg_13862380 \\
        --out out/ecn_sim --write-cards
    exo-sim train-ecn-all --jobs 2          # ~13 min of training with 2 jobs, then the table
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def _table_options() -> argparse.ArgumentParser:
    """Options of the in-simulation table, shared by both subcommands."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument('--models', default='models', help='folder with ecn_<terrain>/ '
                        '(default: %(default)s)')
    parent.add_argument('--speeds', default='0.65,1.2,2.0',
                        help='comma-separated, m/s (default: %(default)s)')
    parent.add_argument('--duration', type=float, default=30.0,
                        help='simulated s per walk (default: %(default)s)')
    return parent


def add_parsers(sub) -> None:
    """Register ``ecn-sim-table`` and ``train-ecn-all``."""
    from exo_sim.core.ecn.sim_table import TERRAINS
    from exo_sim.core.ecn.train_all import MAIN_POLICY, TERRAIN_ORDER
    p = sub.add_parser('ecn-sim-table', parents=[_table_options()],
                       help='walks with vs without each terrain ECN: the in-simulation table',
                       description=__doc__.split('\n\n')[0],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--policy', default=None,
                   help='human policy folder of every walk (default: the one each ECN was '
                   'trained with, its card\'s training.human_policy)')
    p.add_argument('--terrains', default=','.join(TERRAINS),
                   help='comma-separated (default: %(default)s)')
    p.add_argument('--out', default='out/ecn_sim', help='output folder (default: %(default)s)')
    p.add_argument('--reuse', action='store_true',
                   help='reuse walks already in --out that are the same walk (duration, '
                   'speed, slope, delay, foot, human policy and ECN weights); others are '
                   'walked again')
    p.add_argument('--write-cards', action='store_true',
                   help='store the rows in models/ecn_<terrain>/model_card.json')
    p.set_defaults(func=run_sim_table)

    p = sub.add_parser('train-ecn-all', parents=[_table_options()],
                       help='train the five terrain ECNs as shipped, then their sim table',
                       description=__doc__.split('\n\n')[0],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--policy', default=None,
                   help=f'human policy of every terrain (default: each terrain\'s shipped one, '
                   f'{MAIN_POLICY} but for {_shipped_policies()}); the in-simulation table '
                   f'walks with it (default: each ECN with its own)')
    p.add_argument('--terrains', default=','.join(TERRAIN_ORDER),
                   help='comma-separated, in training order (default: %(default)s)')
    p.add_argument('--jobs', type=int, default=1,
                   help='terrains trained at once, each in its own process (default 1; the '
                   'weights do not depend on it)')
    p.add_argument('--runs', default='runs/ecn', help='log folder (default: %(default)s)')
    p.add_argument('--sim-out', default='out/ecn_sim',
                   help='output folder of the in-simulation table (default: %(default)s)')
    p.add_argument('--smoke', action='store_true',
                   help='CI smoke: the settings of train-ecn --smoke, no table')
    p.set_defaults(func=run_train_all)


def _shipped_policies() -> str:
    """'terrain: policy' of the terrains whose shipped ECN has its own human policy."""
    from exo_sim.core.ecn import method
    return ', '.join(f'{t}: {p}' for t, p in method.POLICY_BY_TERRAIN.items())


def _terrains(text: str, command: str) -> list[str] | None:
    """Terrain names of ``--terrains``, or None after printing the error."""
    from exo_sim.core.ecn.sim_table import TERRAINS
    names = [t.strip() for t in text.split(',')]
    if not names or any(t not in TERRAINS for t in names) or len(set(names)) != len(names):
        print(f'exo-sim {command}: --terrains must be distinct names of {list(TERRAINS)}, '
              f'comma-separated; got {text!r}', file=sys.stderr)
        return None
    return names


def _speeds(text: str, command: str) -> list[float] | None:
    """Speeds of ``--speeds`` in m/s, or None after printing the error."""
    try:
        return [float(v) for v in text.split(',')]
    except ValueError:
        print(f'exo-sim {command}: --speeds must be comma-separated numbers in m/s, got '
              f'{text!r}', file=sys.stderr)
        return None


def _table(args, out: str, policy_arg: str | None, write_cards: bool, command: str) -> int:
    """Build, write and report the in-simulation table; returns the exit code.

    ``policy_arg`` None: each ECN walks with the human it was trained with.
    """
    import json
    from exo_controller.core.errors import ExoControllerError
    from exo_sim.core.ecn import sim_table
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.walk.runner import resolve_policy
    terrains = _terrains(args.terrains, command)
    speeds = _speeds(args.speeds, command)
    if terrains is None or speeds is None:
        return 2

    def report(row: dict) -> None:
        hip = row['hip']
        print(f"{row['terrain']} {row['speed_mps']} m/s: walked {row['walked_s']}, hip RMS "
              f"{hip['none']['bio_rms_nm']:.1f} -> {hip['ecn']['bio_rms_nm']:.1f} N*m "
              f"({hip['bio_rms_change_pct']:+.1f} %), knee RMS "
              f"{row['knee']['bio_rms_change_pct']:+.1f} %, angle diff "
              f"{row['angle_rms_difference_deg']:.2f} deg", flush=True)

    try:
        policy = None if policy_arg is None else resolve_policy(policy_arg)
        rows = sim_table.sim_table(out, args.models, terrains, speeds, args.duration, policy,
                                   reuse=getattr(args, 'reuse', False), progress=report)
    except (ExoSimError, ExoControllerError) as err:
        print(f'exo-sim {command}: {err}', file=sys.stderr)
        return 2
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    doc = {'policy': ('each ECN\'s training human' if policy_arg is None
                      else policy_arg or 'models/human_policy'), 'duration_s': args.duration,
           'actuation_delay_s': sim_table.ACTUATION_DELAY_S, 'rows': rows}
    (folder / 'sim_table.json').write_text(json.dumps(doc, indent=2) + '\n')
    (folder / 'sim_table.md').write_text(sim_table.markdown(rows))
    if write_cards:
        argv = sys.argv[2:] if len(sys.argv) > 2 and sys.argv[1] == command else []
        sim_table.write_cards(args.models, doc, f'exo-sim {command} '
                              + ' '.join(shlex.quote(a) for a in argv))
    level = [r for r in rows if r['terrain'] == 'level' and r['speed_mps'] == 1.2]
    if level:
        r = level[0]
        print(f"level 1.2 m/s: RMS bio hip {r['hip']['bio_rms_change_pct']:+.1f} % "
              f"(target <= -30 %), angle difference {r['angle_rms_difference_deg']:.2f} deg "
              f"(target <= 3) -> {folder / 'sim_table.md'}")
    return 0


def run_sim_table(args) -> int:
    """Execute ``exo-sim ecn-sim-table``; returns the exit code."""
    return _table(args, args.out, args.policy, args.write_cards, 'ecn-sim-table')


def run_train_all(args) -> int:
    """Execute ``exo-sim train-ecn-all``; returns the exit code."""
    from exo_sim.core.ecn import train_all
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.scale.workers import available_cpus
    terrains = _terrains(args.terrains, 'train-ecn-all')
    if terrains is None:
        return 2
    if args.jobs < 1:
        print(f'exo-sim train-ecn-all: --jobs must be >= 1, got {args.jobs}', file=sys.stderr)
        return 2
    smoke = (dict(iterations=1, episodes=2, episode_s=2.0, fit_steps=200, min_iterations=1,
                  distill_episodes=1, distill_steps=100) if args.smoke else {})
    try:
        jobs = train_all.terrain_jobs(args.models, args.runs, args.policy,
                                      terrains=tuple(terrains),
                                      workers=available_cpus() if args.jobs == 1 else 1,
                                      **smoke)
        summaries = train_all.train_terrains(jobs, parallel=args.jobs,
                                             progress=lambda line: print(line, flush=True))
    except ExoSimError as err:
        print(f'exo-sim train-ecn-all: {err}', file=sys.stderr)
        return 2
    print(f'train-ecn-all: {len(summaries)} terrains trained -> {args.models}', flush=True)
    if args.smoke:
        return 0
    code = _table(args, args.sim_out, args.policy, True, 'train-ecn-all')
    if code == 0:
        print('next, the evaluation on the sample bags into the cards (docs/ecn_training.md):\n'
              '  exo-eval evaluate --bags data/samples --models models --out out/ecn_eval '
              '--quiet\n'
              '  exo-eval delay-input --model models/ecn_level --out out/ecn_delay\n'
              '  exo-eval card-metrics --eval out/ecn_eval --delay out/ecn_delay/delay_input.json')
    return code
