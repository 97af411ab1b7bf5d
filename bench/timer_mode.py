"""ecn_node in timer mode at 100 Hz: period of the published commands and the node's CPU use.

The node (``ros2 run exo_controller ecn_node``, trigger=timer, rate_hz=100) gets a 100 Hz gait
stream from the probe, so every tick runs the controller on live input. Periods are the gaps
between the probe's receipt times of consecutive commands (transport jitter included, as a
subscriber sees them). CPU is utime+stime of the node's process group from /proc over the same
window (100 % = one core). Figures: median over windows, with min / median / max and the
1-minute load average of each window.
"""

from __future__ import annotations

import signal
import tempfile
import time
from pathlib import Path

from bench.common import (CLOCK_TICKS_PER_S, DomainLease, gait, group_cpu_ticks,
                          joint_state_msg, NodeProcess, progress, ros_env, save_test_model)
from bench.node_latency import RoundTripProbe
from bench.stats import cpu_percent, load_range, median_of_runs, period_summary_ms, spread

WINDOWS = 3
WINDOW_S = 5.0
RATE_HZ = 100.0
TARGET_P99_PERIOD_MS = 10.5


def run(windows: int = WINDOWS, window_s: float = WINDOW_S) -> dict:
    """Measure timer-mode periods and CPU of both executors; returns the ``timer`` figures.

    ecn_node on its default executor (``/timer``) and with ``EXO_ROS_EXECUTOR=single``
    (``/timer_single``) run at the same time on the same input, so the "before" of the same
    run sits under ``single``.
    """
    import os
    import rclpy
    from exo_controller.core.features import JOINT_NAMES
    lease = DomainLease()
    tmp = Path(tempfile.mkdtemp(prefix='bench_timer_'))
    model = save_test_model(tmp / 'ecn_bench')
    kinds = {'timer': 'events', 'timer_single': 'single'}
    nodes = {ns: NodeProcess('exo_controller', 'ecn_node',
                             env={**ros_env(lease.domain_id), 'EXO_ROS_EXECUTOR': kind},
                             log_path=tmp / f'{ns}_node.log',
                             params={'model': str(model), 'trigger': 'timer',
                                     'rate_hz': RATE_HZ},
                             extra_args=['-r', f'__ns:=/{ns}'])
             for ns, kind in kinds.items()}
    rclpy.init(domain_id=lease.domain_id)
    probe = None
    per_window: dict[str, list[dict]] = {ns: [] for ns in kinds}
    try:
        probe = RoundTripProbe(tuple(kinds))
        probe.wait_matched()
        probe.handshake(JOINT_NAMES)
        n = int(window_s * RATE_HZ)
        angle, velocity = gait(n)
        for w in range(windows):
            load0 = os.getloadavg()[0]
            for ns in kinds:
                probe.arrivals[ns].clear()
            ticks0 = {ns: group_cpu_ticks(p.proc.pid) for ns, p in nodes.items()}
            t0 = time.monotonic()
            _feed(probe, 10_000_000_000 * (w + 1), angle, velocity, JOINT_NAMES)
            t1 = time.monotonic()
            ticks1 = {ns: group_cpu_ticks(p.proc.pid) for ns, p in nodes.items()}
            for ns in kinds:
                stats = period_summary_ms(probe.arrivals[ns])
                stats['cpu_percent'] = cpu_percent(ticks0[ns], ticks1[ns], t1 - t0,
                                                   CLOCK_TICKS_PER_S)
                stats['load_average_1m'] = [round(load0, 2), round(os.getloadavg()[0], 2)]
                per_window[ns].append(stats)
                progress(f"timer window {w + 1}/{windows} ({kinds[ns]} executor): mean "
                         f"{stats['mean_period_ms']:.2f} ms, std {stats['std_period_ms']:.2f} "
                         f"ms, p99 {stats['p99_period_ms']:.2f} ms, cpu "
                         f"{stats['cpu_percent']:.1f} %, load {stats['load_average_1m']}")
    finally:
        if probe is not None:
            probe.close()
        rclpy.try_shutdown()
        codes = {ns: p.stop(signal.SIGINT) for ns, p in nodes.items()}
        lease.release()
    keys = ('mean_period_ms', 'std_period_ms', 'p99_period_ms', 'cpu_percent')
    out = {}
    for ns, kind in kinds.items():
        summary = {k: round(v, 3) for k, v in median_of_runs(per_window[ns], keys).items()}
        summary.update({'executor': kind, 'spread': spread(per_window[ns], keys),
                        'load_average_1m': load_range(per_window[ns]),
                        'exit_code': codes[ns], 'per_window': per_window[ns]})
        out[ns] = summary
    summary = out['timer']
    summary.update({'rate_hz': RATE_HZ, 'windows': windows, 'window_s': window_s,
                    'target_p99_period_ms': TARGET_P99_PERIOD_MS,
                    'meets_target': summary['p99_period_ms'] <= TARGET_P99_PERIOD_MS,
                    'single': out['timer_single']})
    return {'timer': summary}


def _feed(probe: RoundTripProbe, base_ns: int, angle, velocity, names) -> None:
    """Publish one 100 Hz sample per 10 ms of wall time to every node, draining replies."""
    next_tick = time.perf_counter_ns()
    for k in range(len(angle)):
        probe.spin_until(next_tick)
        for pub in probe.pubs.values():
            pub.publish(joint_state_msg(base_ns + k * 10_000_000, names, angle[k],
                                        velocity[k]))
        next_tick += 10_000_000
    probe.spin_until(next_tick)
