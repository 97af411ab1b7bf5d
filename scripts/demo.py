"""`make demo`: the whole validation pipeline on the bundled sample bags, results under out/demo.

1. ROS path: replay_node -> ecn_node -> evaluator_node + recorder_node, each started with
   `ros2 run` (exo_eval.pipeline), on the free-speed sample bag; the run is recorded to MCAP.
2. Offline path: `exo-eval evaluate` on all sample bags with torque delays 0-150 ms.
3. Checks that both paths agree (zero-lag cross-correlations) and that the recording reads back
   with rosbags and with the mcap reader, then prints where the report and figures are.

Models come from models/ (the shipped, simulation-trained ECNs). A checkout without
models/ecn_level gets a seeded, UNTRAINED network under out/demo/untrained_models, and every
output says so: the pipeline runs, but its numbers then mean nothing about the paper.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / 'data' / 'samples'
ROS_BAG = SAMPLES / 'SCHWARTZ_level_1.2'
XCORR_KEYS = ('hip_torque', 'knee_torque', 'hip_power', 'knee_power')


def choose_models(out: Path) -> tuple[Path, bool]:
    """Return (models folder, trained?) — the shipped models, or an untrained stand-in."""
    shipped = ROOT / 'models'
    if (shipped / 'ecn_level' / 'model_card.json').is_file():
        return shipped, True
    from exo_controller.core.model_io import save_model
    from exo_controller.core.ecn_torch import make_network
    folder = out / 'untrained_models'
    save_model(folder / 'ecn_level', make_network(0), name='ecn_level', terrain='level',
               training={'note': 'UNTRAINED seeded network (make demo without models/): '
                                 'pipeline check only, metrics are meaningless'},
               description='UNTRAINED stand-in created by make demo')
    return folder, False


def ros_run(models: Path, out: Path, rate: float) -> dict:
    """Run the ROS pipeline on ROS_BAG; returns a summary dict (raises on failure)."""
    from exo_eval.launch import DomainLease
    from exo_eval.pipeline import recorder_counts, run_pipeline

    lease = DomainLease()
    try:
        # replay_node publishes reliable; a reliable controller input drops no sample at 5x
        run = run_pipeline(ROS_BAG, models, out / 'ros', rate=rate, domain_id=lease.domain_id,
                           figures=True, timeout_s=300.0, ecn_params={'sensor_qos': 'reliable'})
    finally:
        lease.release()
    bad = {name: code for name, code in run.returncodes.items() if code not in (0, None)}
    if run.metrics is None or bad:
        for name, text in run.logs.items():
            print(f'--- {name} log (tail) ---\n{text[-2000:]}', file=sys.stderr)
        raise SystemExit(f'demo: ROS pipeline failed (exit codes {run.returncodes})')
    return {'metrics': run.metrics, 'recorded_bag': run.recorded_bag, 'wall_s': run.wall_s,
            'recorder': recorder_counts(run.recorded_bag),
            'lost': run.lost(run.metrics['inputs']['stream_counts']['samples'])}


def offline_run(models: Path, out: Path) -> dict:
    """`exo-eval evaluate` on every sample bag; returns metrics.json."""
    from exo_eval.cli import main as exo_eval_main

    code = exo_eval_main(['evaluate', '--bags', str(SAMPLES), '--models', str(models),
                          '--delays', '0,0.05,0.1,0.15', '--out', str(out / 'offline')])
    if code != 0:
        raise SystemExit(f'demo: exo-eval evaluate exited {code}')
    return json.loads((out / 'offline' / 'metrics.json').read_text())


def read_back(bag: Path) -> dict[str, dict[str, int]]:
    """Message counts per topic of the recorded bag, read with rosbags and with mcap."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        by_rosbags = {c.topic: c.msgcount for c in reader.connections}
    by_mcap: dict[str, int] = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            for _, channel, _ in make_reader(stream).iter_messages():
                by_mcap[channel.topic] = by_mcap.get(channel.topic, 0) + 1
    return {'rosbags': by_rosbags, 'mcap': by_mcap}


def zero_lag(record: dict) -> dict[str, float]:
    """The four zero-lag cross-correlations of one metrics.json trial record."""
    return {k: record['xcorr'][k] for k in XCORR_KEYS}


def main(argv: list[str] | None = None) -> int:
    """Run the demo; exit 0 when both paths ran and agree."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default=str(ROOT / 'out' / 'demo'), help='output folder')
    parser.add_argument('--rate', type=float, default=5.0, help='ROS replay real-time factor')
    args = parser.parse_args(argv)
    t0 = time.monotonic()
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    models, trained = choose_models(out)
    if not trained:
        print('demo: models/ecn_level not found: using an UNTRAINED seeded network; the '
              'numbers below check the pipeline only', file=sys.stderr)
    print(f'[1/3] ROS: replay {ROS_BAG.name} at {args.rate:g}x -> ecn_node -> evaluator + '
          'recorder (ros2 run)', flush=True)
    ros = ros_run(models, out, args.rate)
    print(f'      done in {ros["wall_s"]:.1f} s, lost messages: {ros["lost"]}', flush=True)
    print('[2/3] offline: exo-eval evaluate on data/samples, delays 0-150 ms', flush=True)
    offline = offline_run(models, out)
    print('[3/3] checks', flush=True)
    ros_rec = ros['metrics']['trials'][0]
    off_rec = next(r for r in offline['trials'] if r['subject'] == ros_rec['subject'] and
                   r['condition'] == ros_rec['condition'] and r['delay_s'] == 0 and
                   r['model'] == ros_rec['model'])
    diff = {k: abs(zero_lag(ros_rec)[k] - zero_lag(off_rec)[k]) for k in XCORR_KEYS}
    counts = read_back(ros['recorded_bag'])
    summary = {
        'trained_models': trained, 'models': str(models), 'ros_bag': str(ROS_BAG),
        'replay_rate': args.rate, 'ros_lost_messages': ros['lost'],
        'ros_xcorr': zero_lag(ros_rec), 'offline_xcorr': zero_lag(off_rec),
        'ros_vs_offline_abs_diff': diff, 'recorded_counts': counts,
        'recorder': ros['recorder'], 'wall_s': round(time.monotonic() - t0, 1),
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, default=str) + '\n')
    agree = max(diff.values()) <= 0.02
    same_counts = counts['rosbags'] == counts['mcap']
    print(f'      ROS vs offline zero-lag xcorr: max |diff| {max(diff.values()):.4f} '
          f'({"agree" if agree else "DISAGREE"}); recording: {counts["rosbags"]} '
          f'({"rosbags == mcap" if same_counts else "rosbags != mcap"})')
    print(f'demo: {"trained" if trained else "UNTRAINED"} models, hip torque xcorr '
          f'{off_rec["xcorr"]["hip_torque"]:.3f}, knee {off_rec["xcorr"]["knee_torque"]:.3f} '
          f'at {off_rec["condition"]}; report {out / "offline" / "report.md"}; '
          f'{summary["wall_s"]} s')
    return 0 if agree and same_counts and ros['lost'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
