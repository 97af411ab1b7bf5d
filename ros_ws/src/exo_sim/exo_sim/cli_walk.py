"""``exo-sim walk``: one headless simulated walk -> ``<out>/summary.json`` (+ timeseries.csv)."""

from __future__ import annotations

import json
from pathlib import Path
import sys


def add_parser(sub) -> None:
    """Register ``walk``."""
    from exo_sim.core.sim.model_builder import FOOT_MODELS
    from exo_sim.core.sim.anthropometry import MEDIAN_HEIGHT_M, MEDIAN_MASS_KG
    p = sub.add_parser('walk', help='simulate one walk and write summary.json')
    p.add_argument('--speed', type=float, required=True, help='commanded speed, m/s')
    p.add_argument('--slope', type=float, default=0.0, help='slope, deg, incline positive')
    p.add_argument('--duration', type=float, default=30.0, help='simulated seconds')
    p.add_argument('--mass', type=float, default=MEDIAN_MASS_KG, help='body mass, kg')
    p.add_argument('--height', type=float, default=MEDIAN_HEIGHT_M, help='body height, m')
    p.add_argument('--ecn', default=None, help='ECN model name under models/ or a folder')
    p.add_argument('--policy', default='', help="human policy folder (default "
                   'models/human_policy, with --human myoleg models/human_policy_myoleg; '
                   "'none' = reference PD only, for myoleg the controller alone)")
    p.add_argument('--delay', type=float, default=0.025, help='actuation delay, s')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--foot', choices=FOOT_MODELS, default=None,
                   help="the planar human's foot model (default: the policy's, from its card)")
    p.add_argument('--bag', action='store_true',
                   help='also write <out>/bag (rosbag2 MCAP of the run)')
    p.add_argument('--no-speed-regulation', action='store_true',
                   help='give the policy the commanded speed unchanged (no outer speed loop)')
    p.add_argument('--human', choices=('planar', 'myoleg'), default='planar',
                   help='human model: planar (torque-driven, trained policy; default) or '
                   'myoleg (myo-sim 80-muscle legs: trained residual policy on a '
                   'reference-tracking controller, MCN)')
    p.add_argument('--mcn', default=None,
                   help='MyoLeg MCN folder for --human myoleg (default models/mcn_myoleg)')
    p.add_argument('--video', default=None,
                   help='--human myoleg: write a video of the walk, .mp4 (H.264) or .gif '
                   '(offscreen MuJoCo rendering, MUJOCO_GL=egl or osmesa), and '
                   '<name>_snapshots.png (gait snapshots over one stride)')
    p.add_argument('--out', required=True, help='output folder')
    p.set_defaults(func=run)
    t = sub.add_parser('walk-table', help='walk every body x speed x slope, one row per walk')
    t.add_argument('--duration', type=float, default=30.0, help='simulated seconds per walk')
    t.add_argument('--policy', default='', help='human policy folder (default '
                   'models/human_policy, with --human myoleg models/human_policy_myoleg; '
                   "'none' = reference PD only, for myoleg the controller alone)")
    t.add_argument('--ecn', default=None, help='ECN model in the loop (default none)')
    t.add_argument('--speeds', default='0.65,1.2,2.0', help='comma-separated, m/s')
    t.add_argument('--slopes', default='-10,-5,0,5,10',
                   help='comma-separated, deg (write --slopes=-5,0,5 for negative values)')
    t.add_argument('--no-speed-regulation', action='store_true',
                   help='give the policy the commanded speed unchanged (no outer speed loop)')
    t.add_argument('--human', choices=('planar', 'myoleg'), default='planar',
                   help='human model, as exo-sim walk --human (myoleg: trained residual '
                   'policy on a reference-tracking controller, MCN)')
    t.add_argument('--mcn', default=None,
                   help='MyoLeg MCN folder for --human myoleg (default models/mcn_myoleg)')
    t.add_argument('--out', required=True, help='output folder (table.json, table.md)')
    from exo_sim.cli_options import add_scale_out_options
    add_scale_out_options(t, 'walks run at once, each in its own process (or Ray task); the '
                          'rows do not depend on it')
    t.set_defaults(func=run_table)


def run_table(args) -> int:
    """Run the walk table; writes table.json and table.md; exit 2 on bad settings."""
    import time
    from exo_sim.cli_options import resolve_workers
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.walk.table import run_walk_table, walk_table_markdown
    try:
        speeds = tuple(float(v) for v in args.speeds.split(','))
        slopes = tuple(float(v) for v in args.slopes.split(','))
    except ValueError:
        print(f'exo-sim walk-table: --speeds and --slopes must be comma-separated numbers, got '
              f'{args.speeds!r} and {args.slopes!r}', file=sys.stderr)
        return 2
    workers = resolve_workers(args, 'exo-sim walk-table')
    if workers is None:
        return 2
    from exo_controller.core.errors import ExoControllerError
    from exo_sim.core.walk.walk import make_ecn_controller
    if args.ecn is not None:
        try:  # once here: a bad model is one message, not one failure per worker
            make_ecn_controller(args.ecn)
        except ExoControllerError as err:
            print(f'exo-sim walk-table: cannot load ECN {args.ecn!r}: {err}', file=sys.stderr)
            return 2
    if args.human == 'myoleg':
        from exo_sim.core.mcn.myoleg_mcn import default_myoleg_mcn_dir, load_myoleg_mcn
        try:  # once here, as the ECN: a missing or bad MCN is one message
            load_myoleg_mcn(args.mcn or default_myoleg_mcn_dir())
        except ExoSimError as err:
            print(f'exo-sim walk-table: --human myoleg: cannot load the MyoLeg MCN: {err}',
                  file=sys.stderr)
            return 2
    t0 = time.monotonic()
    try:
        policy = _policy(args)
        rows = run_walk_table(args.duration, policy=policy, ecn=args.ecn, speeds=speeds,
                              slopes=slopes, speed_regulation=not args.no_speed_regulation,
                              progress=lambda line: print(line, flush=True), workers=workers,
                              ray_address=args.ray_address, human=args.human, mcn=args.mcn)
    except ExoSimError as err:
        print(f'exo-sim walk-table: {err}', file=sys.stderr)
        return 2
    wall_s = time.monotonic() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'table.json').write_text(json.dumps({
        'duration_s': args.duration, 'policy': policy.card.get('path') if policy else None,
        **({'human_controller': _controller(policy)} if args.human == 'myoleg' else {}),
        'ecn': args.ecn, 'speed_regulation': not args.no_speed_regulation,
        **({'human_model': 'myoleg', 'mcn': args.mcn} if args.human == 'myoleg' else {}),
        'workers': workers, 'ray_address': args.ray_address, 'wall_time_s': round(wall_s, 1),
        'rows': rows}, indent=2) + '\n')
    md = walk_table_markdown(rows, args.duration)
    (out / 'table.md').write_text(md)
    print(md.strip().splitlines()[-1] + f' ({len(rows)} walks in {wall_s:.1f} s, {workers} '
          f"worker(s){', Ray ' + args.ray_address if args.ray_address else ''})")
    return 0


def _policy(args):
    """Return the policy of ``--policy`` for ``--human`` (None = reference PD / controller)."""
    if args.human == 'myoleg':
        from exo_sim.core.mcn.myoleg_policy import resolve_myoleg_policy
        return resolve_myoleg_policy(args.policy)
    from exo_sim.core.walk.runner import resolve_policy
    return resolve_policy(args.policy)


def _controller(policy) -> str:
    from exo_sim.core.mcn.myoleg_policy import controller_description
    return controller_description(policy)


def run(args) -> int:
    """Run the walk; exit 0 when the summary was written (even if the human fell)."""
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.walk.runner import WalkConfig
    from exo_sim.core.walk.files import write_walk_files
    from exo_sim.core.walk.walk import run_walk
    if args.human == 'myoleg' and args.foot is not None:
        print('exo-sim walk: --foot is a setting of the planar human', file=sys.stderr)
        return 2
    try:
        config = WalkConfig(speed_mps=args.speed, slope_deg=args.slope, height_m=args.height,
                            mass_kg=args.mass, actuation_delay_s=args.delay, seed=args.seed,
                            speed_regulation=not args.no_speed_regulation, foot=args.foot)
        policy = _policy(args)
        if args.video:  # a file type it cannot write is refused before the walk
            from exo_sim.core.sim.myoleg_render import check_video_path
            check_video_path(args.video)
    except ExoSimError as err:
        print(f'exo-sim walk: {err}', file=sys.stderr)
        return 2
    if policy is None and args.human == 'planar':
        print('exo-sim walk: no human policy (reference PD only); the human will fall soon',
              file=sys.stderr)

    def progress(t: float, total: float) -> None:
        print(f'\rwalk {t:5.1f}/{total:.1f} s', end='', file=sys.stderr, flush=True)

    from exo_controller.core.errors import ExoControllerError
    try:
        if args.human == 'myoleg':
            result = _run_myoleg(config, args, policy, progress)
        else:
            result = run_walk(config, args.duration, policy=policy, ecn=args.ecn,
                              progress=progress)
    except ExoSimError as err:
        print(f'\nexo-sim walk: {err}', file=sys.stderr)
        return 2
    except ExoControllerError as err:
        print(f'exo-sim walk: cannot load ECN {args.ecn!r}: {err}', file=sys.stderr)
        return 2
    print('', file=sys.stderr)
    out = write_walk_files(args.out, result)
    s = result.summary
    if args.bag:
        from exo_sim.core.walk.bag import write_walk_bag
        bag = out / 'bag'
        if bag.exists():
            import shutil
            shutil.rmtree(bag)
        write_walk_bag(bag, result.records, body_mass_kg=s['body_mass_kg'], summary=s)
    print(f'walk: fell={s["fell"]} walked {s["time_walked_s"]:.2f} s, mean speed '
          f'{s["mean_speed_mps"]:.3f} m/s (cmd {s["commanded_speed_mps"]}), slope '
          f'{s["slope_deg"]} deg, rtf {s["real_time_factor"]}x -> {out / "summary.json"}')
    return 0


def _run_myoleg(config, args, policy, progress):
    """Walk the MyoLeg human (policy on its controller, MCN); see core/mcn/myoleg_walk."""
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.mcn.myoleg_mcn import default_myoleg_mcn_dir, load_myoleg_mcn
    from exo_sim.core.mcn.myoleg_walk import run_myoleg_walk
    folder = Path(args.mcn) if args.mcn else default_myoleg_mcn_dir()
    if not folder.is_dir():
        raise ExoSimError(f'--human myoleg needs a MyoLeg MCN folder; {folder} does not exist '
                          '(give --mcn)')
    print(f'exo-sim walk: MyoLeg human, {_controller(policy)}', file=sys.stderr)
    mcn = load_myoleg_mcn(folder)
    if not args.video:
        return run_myoleg_walk(config, args.duration, mcn=mcn, ecn=args.ecn, policy=policy,
                               progress=progress)
    from exo_sim.core.sim.myoleg_render import check_video_path, FrameRecorder, \
        save_animation, save_strip
    video = check_video_path(args.video)
    frames: dict = {}
    every = 4  # 25 frames per simulated second at 100 Hz control

    def capture(runner) -> None:
        if 'rec' not in frames:
            frames['rec'] = FrameRecorder(runner.sim.model, runner.sim.body.root_body)
        if int(round(runner.time_s / runner.config.control_dt_s)) % every == 0:
            frames['rec'].capture(runner.sim.data)

    result = run_myoleg_walk(config, args.duration, mcn=mcn, ecn=args.ecn, policy=policy,
                             progress=progress, after_step=capture)
    rec = frames['rec']
    video.parent.mkdir(parents=True, exist_ok=True)
    save_animation(rec.frames, video, fps=1.0 / (every * config.control_dt_s))
    # the snapshots span one reference stride from the start (paper Fig. 2)
    stride_s = float(result.summary['stride_period_reference_s'])
    stride_frames = max(int(round(stride_s / (every * config.control_dt_s))), 1)
    save_strip(rec.frames[:stride_frames + 1], video.with_name(video.stem + '_snapshots.png'))
    rec.close()
    return result
