"""ecn_node in timer mode at 100 Hz: period of the published commands and the node's CPU use.

The node (``ros2 run exo_controller ecn_node``, trigger=timer, rate_hz=100) gets a 100 Hz gait
stream from the probe, so every tick runs the controller on live input. Periods are the gaps
between the probe's receipt times of consecutive commands (transport jitter included, as a
subscriber sees them); ``p99_send_period_ms`` is the same from the middleware's source
timestamps (the node's publish times: its own tick regularity, transport and probe excluded).
CPU is utime+stime of the node's process group from /proc over the same window (100 % = one
core). Figures: median over windows, with min / median / max and the 1-minute load average of
each window.

Three ecn_node processes are measured one after the other on the same input: the headline one
as a device runs it for control (EventsExecutor, ``realtime_priority``
:data:`REALTIME_PRIORITY`, i.e. SCHED_FIFO), the same on the normal scheduler
(``normal_scheduling``: the default settings) and the single-threaded executor on the normal
scheduler (``single``: the executor before). The probe is the instrument: it runs on SCHED_FIFO
at the same priority where permitted (``probe_realtime``), so its own scheduling does not add
to the periods it measures.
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
from exo_controller.ros.node_main import set_process_scheduling

WINDOWS = 3
WINDOW_S = 5.0
RATE_HZ = 100.0
TARGET_P99_PERIOD_MS = 10.5
#: SCHED_FIFO priority of the headline node and of the probe (ros2_control's default, 50).
REALTIME_PRIORITY = 50
#: namespace -> (executor kind, realtime_priority) of the nodes measured together.
NODES = {'timer': ('events', REALTIME_PRIORITY), 'timer_normal': ('events', 0),
         'timer_single': ('single', 0)}


def run(windows: int = WINDOWS, window_s: float = WINDOW_S) -> dict:
    """Measure timer-mode periods and CPU of the :data:`NODES`; returns the ``timer`` figures.

    ``timer`` holds the headline node's figures, ``timer.normal_scheduling`` and
    ``timer.single`` the others' of the same call. The nodes are measured one after the other,
    each alone with the probe: measured together, the real-time node's messages reached the
    probe late although it sent them on time (presumably a priority inversion in the middleware).
    """
    lease = DomainLease()
    tmp = Path(tempfile.mkdtemp(prefix='bench_timer_'))
    model = save_test_model(tmp / 'ecn_bench')
    out = {}
    try:
        for ns, (kind, priority) in NODES.items():
            out[ns] = _measure_node(ns, kind, priority, lease.domain_id, model, tmp, windows,
                                    window_s)
    finally:
        lease.release()
    summary = out['timer']
    summary.update({'rate_hz': RATE_HZ, 'windows': windows, 'window_s': window_s,
                    'target_p99_period_ms': TARGET_P99_PERIOD_MS,
                    'meets_target': summary['p99_period_ms'] <= TARGET_P99_PERIOD_MS,
                    'normal_scheduling': out['timer_normal'], 'single': out['timer_single']})
    return {'timer': summary}


def _measure_node(ns: str, kind: str, priority: int, domain_id: int, model: Path, tmp: Path,
                  windows: int, window_s: float) -> dict:
    """Start one ecn_node (``kind`` executor, ``realtime_priority``), feed it, summarise."""
    import os
    import rclpy
    from exo_controller.core.features import JOINT_NAMES
    node = NodeProcess('exo_controller', 'ecn_node',
                       env={**ros_env(domain_id), 'EXO_ROS_EXECUTOR': kind},
                       log_path=tmp / f'{ns}_node.log',
                       params={'model': str(model), 'trigger': 'timer', 'rate_hz': RATE_HZ,
                               'realtime_priority': priority},
                       extra_args=['-r', f'__ns:=/{ns}'])
    # after the node started (it would inherit it), before rclpy starts the probe's threads
    probe_realtime = _probe_scheduling(REALTIME_PRIORITY)
    rclpy.init(domain_id=domain_id)
    probe = None
    per_window: list[dict] = []
    try:
        probe = RoundTripProbe((ns,), with_send_times=True)
        probe.wait_matched()
        probe.handshake(JOINT_NAMES)
        n = int(window_s * RATE_HZ)
        angle, velocity = gait(n)
        for w in range(windows):
            load0 = os.getloadavg()[0]
            ticks0 = group_cpu_ticks(node.proc.pid)
            # replies queued while the probe was not spinning (the /proc scan) would arrive as
            # one burst at the start of the window
            probe.spin(0.05)
            probe.arrivals[ns].clear()
            probe.send_times[ns].clear()
            t0 = time.monotonic()
            _feed(probe, 10_000_000_000 * (w + 1), angle, velocity, JOINT_NAMES)
            t1 = time.monotonic()
            ticks1 = group_cpu_ticks(node.proc.pid)
            stats = period_summary_ms(probe.arrivals[ns])
            stats['p99_send_period_ms'] = period_summary_ms(
                sorted(probe.send_times[ns]))['p99_period_ms']
            stats['cpu_percent'] = cpu_percent(ticks0, ticks1, t1 - t0, CLOCK_TICKS_PER_S)
            stats['load_average_1m'] = [round(load0, 2), round(os.getloadavg()[0], 2)]
            per_window.append(stats)
            progress(f"timer window {w + 1}/{windows} ({ns}: {kind} executor, "
                     f"realtime_priority {priority}): mean {stats['mean_period_ms']:.2f} ms, "
                     f"std {stats['std_period_ms']:.2f} ms, p99 {stats['p99_period_ms']:.2f} "
                     f"ms (sent {stats['p99_send_period_ms']:.2f} ms), cpu "
                     f"{stats['cpu_percent']:.1f} %, load {stats['load_average_1m']}")
    finally:
        if probe is not None:
            probe.close()
        rclpy.try_shutdown()
        if probe_realtime:
            set_process_scheduling(0)
        code = node.stop(signal.SIGINT)
    keys = ('mean_period_ms', 'std_period_ms', 'p99_period_ms', 'p99_send_period_ms',
            'cpu_percent')
    summary = {k: round(v, 3) for k, v in median_of_runs(per_window, keys).items()}
    summary.update({'executor': kind, 'realtime_priority': priority,
                    'realtime_applied': 'threads on SCHED_FIFO' in node.output(),
                    'probe_realtime': probe_realtime, 'spread': spread(per_window, keys),
                    'load_average_1m': load_range(per_window), 'exit_code': code,
                    'per_window': per_window})
    return summary


def _probe_scheduling(priority: int) -> bool:
    """Put this process on SCHED_FIFO at ``priority``; False (and a note) where not permitted."""
    try:
        set_process_scheduling(priority)
    except OSError as exc:
        progress(f'timer: the probe runs on the normal scheduler ({exc})')
        return False
    return True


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
