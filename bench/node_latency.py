"""ecn_node (message mode) round trip against a bare relay, measured in the same run.

The nodes run as processes in one ROS domain, in namespaces ``/ecn``, ``/ecn_single`` and
``/relay``: ecn_node with ``ros2 run exo_controller ecn_node`` on its default executor (the
EventsExecutor of :mod:`exo_controller.ros.node_main`) and again with
``EXO_ROS_EXECUTOR=single`` (the SingleThreadedExecutor: the "before" of the same run), the
bare relay (:mod:`bench.relay_node`, single-threaded ``rclpy.spin``) with
``python -m bench.relay_node``, all inheriting the same environment. One probe process publishes
``joint_states`` (normative gait, 100 Hz stamps) to each node in turn, one every 10/3 ms in a
rotating order, so each node gets a 100 Hz stream and no two compete for the CPU in the same
instant, and stamps the
wall time of each send (``perf_counter_ns``). The round trip of a sample is the time until the
probe's callback sees the command with that sample's stamp (ecn_node stamps its command with
the input stamp; the relay republishes the message). The first 4 samples of a run (ecn_node's
warm-up: no network call) are left out for both nodes.

Figures: per run p50/p99 of each node; reported = median over runs, with min / median / max
over runs and the 1-minute load average at each run; ``ratio_p50`` = median over runs of ecn p50
/ relay p50 of that run (``ratio_single_p50`` the same for the single-threaded ecn_node).

:func:`profile_callback` times ecn_node's subscription callback in-process (no transport) and
profiles it with cProfile, to say where the time goes.
"""

from __future__ import annotations

import cProfile
import io
import json
import pstats
import signal
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from bench.common import (CLOCK_TICKS_PER_S, DomainLease, gait, group_cpu_ticks,
                          joint_state_msg, NodeProcess, progress, PythonNodeProcess, ros_env,
                          save_test_model, stamp_ns_of, wait_until)
from bench.stats import (cpu_percent, latency_summary_us, load_range, median, median_of_runs,
                         ratio, spread)

NAMESPACES = ('ecn', 'relay')
#: run(): ecn_node on its default executor, on the single-threaded one, and the relay.
LATENCY_NAMESPACES = ('ecn', 'ecn_single', 'relay')
RUNS = 5
SAMPLES_PER_RUN = 400
TICK_S = 0.005
WARMUP_SAMPLES = 4
TARGET_RATIO_P50 = 1.0
TARGET_P99_US = 2000.0


class RoundTripProbe:
    """Publish to ``/<ns>/joint_states`` and time ``/<ns>/exo/torque_command`` replies.

    :param with_send_times: also keep each reply's middleware source timestamp (the node's
        publish time, system clock ns) in :attr:`send_times`.
    """

    def __init__(self, namespaces=NAMESPACES, with_send_times: bool = False) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        self.node = rclpy.create_node('bench_probe')
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {}
        self.received: dict[str, dict[int, int]] = {ns: {} for ns in namespaces}
        self.arrivals: dict[str, list[int]] = {ns: [] for ns in namespaces}
        self.send_times: dict[str, list[int]] = {ns: [] for ns in namespaces}
        self._with_send_times = with_send_times
        for ns in namespaces:
            self.pubs[ns] = self.node.create_publisher(JointState, f'/{ns}/joint_states',
                                                       reliable)
            self.node.create_subscription(JointState, f'/{ns}/exo/torque_command',
                                          self._receiver(ns), reliable)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.lost: dict[str, int] = {ns: 0 for ns in namespaces}

    def _receiver(self, ns: str):
        store = self.received[ns]
        arrivals = self.arrivals[ns]
        send_times = self.send_times[ns]

        def on_reply(msg) -> None:
            now = time.perf_counter_ns()
            store.setdefault(stamp_ns_of(msg), now)
            arrivals.append(now)

        def on_reply_with_info(msg, info) -> None:
            on_reply(msg)
            send_times.append(info['source_timestamp'])
        return on_reply_with_info if self._with_send_times else on_reply

    def spin_until(self, deadline_ns: int) -> None:
        """Handle callbacks until ``perf_counter_ns() >= deadline_ns`` (wakes on data)."""
        while True:
            left = deadline_ns - time.perf_counter_ns()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=left / 1e9)

    def spin(self, duration_s: float) -> None:
        """Handle callbacks for ``duration_s``."""
        self.spin_until(time.perf_counter_ns() + int(duration_s * 1e9))

    def wait_matched(self, timeout_s: float = 60.0) -> None:
        """Wait until every node's subscription and publisher are in the probe's graph."""
        for ns in self.pubs:
            wait_until(lambda ns=ns: (self.node.count_subscribers(f'/{ns}/joint_states') >= 1
                                      and self.node.count_publishers(
                                          f'/{ns}/exo/torque_command') >= 1),
                       timeout_s, spin=lambda: self.spin(0.02), what=f'/{ns} node in the graph')

    def handshake(self, names, timeout_s: float = 30.0) -> None:
        """Send warm-up samples until every node answered (both links matched), then clear."""
        k = 0

        def all_replied() -> bool:
            nonlocal k
            for ns, pub in self.pubs.items():
                pub.publish(joint_state_msg(1_000_000_000 + k * 10_000_000, names, [0.1] * 4,
                                            [0.0] * 4))
            k += 1
            self.spin(0.02)
            return all(self.received[ns] for ns in self.pubs)
        wait_until(all_replied, timeout_s, what='a first reply from every node')
        self.spin(0.3)
        for ns in self.pubs:
            self.received[ns].clear()
            self.arrivals[ns].clear()
            self.send_times[ns].clear()

    def run(self, base_stamp_ns: int, angle: np.ndarray, velocity: np.ndarray, names
            ) -> dict[str, list[int]]:
        """Alternate the nodes every TICK_S for len(angle) samples each; round trips in ns."""
        sent: dict[str, dict[int, int]] = {ns: {} for ns in self.pubs}
        order = list(self.pubs)
        tick_ns = int(TICK_S * 2 / len(order) * 1e9)  # each node at 100 Hz
        next_tick = time.perf_counter_ns()
        for k in range(len(angle)):
            stamp = base_stamp_ns + k * 10_000_000
            for ns in order[k % len(order):] + order[:k % len(order)]:
                msg = joint_state_msg(stamp, names, angle[k], velocity[k])
                self.spin_until(next_tick)
                sent[ns][stamp] = time.perf_counter_ns()
                self.pubs[ns].publish(msg)
                next_tick += tick_ns
        self.spin(0.3)
        latencies = {}
        for ns in self.pubs:
            got = self.received[ns]
            stamps = sorted(sent[ns])[WARMUP_SAMPLES:]
            latencies[ns] = [got[s] - sent[ns][s] for s in stamps if s in got]
            self.lost[ns] += sum(1 for s in stamps if s not in got)
            got.clear()
        return latencies

    def close(self) -> None:
        """Destroy the probe node."""
        self.executor.shutdown()
        self.node.destroy_node()


def run(runs: int = RUNS, samples: int = SAMPLES_PER_RUN) -> dict:
    """Measure ecn_node (both executors) vs relay round trips; the ``node_latency`` figures."""
    import os
    import rclpy
    from exo_controller.core.features import JOINT_NAMES
    lease = DomainLease()
    tmp = Path(tempfile.mkdtemp(prefix='bench_latency_'))
    env = ros_env(lease.domain_id)
    model = save_test_model(tmp / 'ecn_bench')
    nodes = {ns: NodeProcess('exo_controller', 'ecn_node',
                             env={**env, 'EXO_ROS_EXECUTOR': kind},
                             log_path=tmp / f'{ns}_node.log',
                             params={'model': str(model), 'trigger': 'message'},
                             extra_args=['-r', f'__ns:=/{ns}'])
             for ns, kind in (('ecn', 'events'), ('ecn_single', 'single'))}
    nodes['relay'] = PythonNodeProcess('bench.relay_node', env=env,
                                       log_path=tmp / 'relay_node.log',
                                       extra_args=['-r', '__ns:=/relay'])
    rclpy.init(domain_id=lease.domain_id)
    probe = None
    try:
        probe = RoundTripProbe(LATENCY_NAMESPACES)
        probe.wait_matched()
        probe.handshake(JOINT_NAMES)
        angle, velocity = gait(samples)
        per_run = []
        for r in range(runs):
            load0 = os.getloadavg()[0]
            lat = probe.run(10_000_000_000 * (r + 1), angle, velocity, JOINT_NAMES)
            s = {ns: latency_summary_us(lat[ns]) for ns in LATENCY_NAMESPACES}
            row = {}
            for ns in LATENCY_NAMESPACES:
                row[f'{ns}_p50_us'] = s[ns]['p50_us']
                row[f'{ns}_p99_us'] = s[ns]['p99_us']
            row['ratio_p50'] = ratio(s['ecn']['p50_us'], s['relay']['p50_us'])
            row['ratio_single_p50'] = ratio(s['ecn_single']['p50_us'], s['relay']['p50_us'])
            row.update({f'n_{ns}': s[ns]['n'] for ns in LATENCY_NAMESPACES})
            row['load_average_1m'] = [round(load0, 2), round(os.getloadavg()[0], 2)]
            per_run.append(row)
            progress(f"node_latency run {r + 1}/{runs}: ecn p50 {row['ecn_p50_us']:.0f} us, "
                     f"ecn single-threaded {row['ecn_single_p50_us']:.0f} us, relay "
                     f"{row['relay_p50_us']:.0f} us, ratio {row['ratio_p50']:.2f} (single "
                     f"{row['ratio_single_p50']:.2f}), load {row['load_average_1m']}")
        lost = dict(probe.lost)
    finally:
        if probe is not None:
            probe.close()
        rclpy.try_shutdown()
        codes = {ns: proc.stop(signal.SIGINT) for ns, proc in nodes.items()}
        lease.release()
    keys = [f'{ns}_{q}_us' for ns in LATENCY_NAMESPACES for q in ('p50', 'p99')]
    keys += ['ratio_p50', 'ratio_single_p50']
    summary = {k: round(v, 3 if k.startswith('ratio') else 1)
               for k, v in median_of_runs(per_run, keys).items()}
    summary.update({'target_ratio_p50': TARGET_RATIO_P50, 'target_p99_us': TARGET_P99_US,
                    'meets_target': (summary['ratio_p50'] <= TARGET_RATIO_P50
                                     and summary['ecn_p99_us'] <= TARGET_P99_US),
                    'spread': spread(per_run, keys),
                    'load_average_1m': load_range(per_run),
                    'runs': runs, 'samples_per_run': samples - WARMUP_SAMPLES,
                    'lost_replies': lost, 'exit_codes': codes, 'per_run': per_run})
    return {'node_latency': summary}


def flood(rate_hz: float = 500.0, n: int = 2000, sensor_qos: str = 'reliable') -> dict:
    """Send ``n`` samples at ``rate_hz`` to ecn_node, then to the relay; count the replies.

    What a 5x replay asks of ecn_node (500 joint_states/s): if the relay keeps up and ecn_node
    does not, the controller's per-message cost is the limit, not the transport. Both nodes use
    the same ``sensor_qos`` and queue depth (50).
    """
    import rclpy
    from exo_controller.core.features import JOINT_NAMES
    lease = DomainLease()
    tmp = Path(tempfile.mkdtemp(prefix='bench_flood_'))
    env = ros_env(lease.domain_id)
    model = save_test_model(tmp / 'ecn_bench')
    ecn = NodeProcess('exo_controller', 'ecn_node', env=env, log_path=tmp / 'ecn_node.log',
                      params={'model': str(model), 'trigger': 'message',
                              'sensor_qos': sensor_qos},
                      extra_args=['-r', '__ns:=/ecn'])
    relay = PythonNodeProcess('bench.relay_node', env=env, log_path=tmp / 'relay_node.log',
                              params={'sensor_qos': sensor_qos},
                              extra_args=['-r', '__ns:=/relay'])
    rclpy.init(domain_id=lease.domain_id)
    probe = None
    counts = {}
    try:
        probe = RoundTripProbe()
        probe.wait_matched()
        probe.handshake(JOINT_NAMES)
        angle, velocity = gait(n)
        procs = {'ecn': ecn, 'relay': relay}
        cpu = {}
        for r, ns in enumerate(NAMESPACES):
            base = 10_000_000_000 * (r + 1)
            ticks0, t0 = group_cpu_ticks(procs[ns].proc.pid), time.monotonic()
            next_tick = time.perf_counter_ns()
            for k in range(n):
                probe.spin_until(next_tick)
                probe.pubs[ns].publish(joint_state_msg(base + k * 10_000_000, JOINT_NAMES,
                                                       angle[k], velocity[k]))
                next_tick += int(1e9 / rate_hz)
            ticks1, t1 = group_cpu_ticks(procs[ns].proc.pid), time.monotonic()
            cpu[ns] = round(cpu_percent(ticks0, ticks1, t1 - t0, CLOCK_TICKS_PER_S), 1)
            probe.spin(1.0)
            counts[ns] = sum(1 for stamp in probe.received[ns]
                             if base <= stamp < base + n * 10_000_000)
            progress(f'flood {rate_hz:g} Hz: {ns} answered {counts[ns]} of {n}, '
                     f'cpu {cpu[ns]} %')
    finally:
        if probe is not None:
            probe.close()
        rclpy.try_shutdown()
        ecn.stop(signal.SIGINT)
        relay.stop(signal.SIGINT)
        lease.release()
    return {'rate_hz': rate_hz, 'sent': n, 'sensor_qos': sensor_qos, 'queue_depth': 50,
            'ecn_replies': counts.get('ecn'), 'relay_replies': counts.get('relay'),
            'cpu_percent': cpu}


def feed_timed_node(samples: int, *, model: Path, tmp: Path, out: Path,
                    wrap_env: Callable[[dict], dict] | None = None) -> dict:
    """Run :mod:`bench.ecn_node_timed` (message mode, ``model``) as a process and feed it.

    ``samples`` gait samples are published at 100 Hz (stamps 10 ms apart) after discovery and a
    handshake; the node writes its per-callback timings (ns) to ``out``, returned as read.
    ``wrap_env`` edits the node's environment (the ROS one of a leased domain id); its log is
    ``tmp/ecn_node_timed.log``.
    """
    import rclpy
    from exo_controller.core.features import JOINT_NAMES
    lease = DomainLease()
    env = ros_env(lease.domain_id)
    node = PythonNodeProcess('bench.ecn_node_timed', env=wrap_env(env) if wrap_env else env,
                             log_path=tmp / 'ecn_node_timed.log',
                             params={'model': str(model), 'trigger': 'message',
                                     'timings_out': str(out)},
                             extra_args=['-r', '__ns:=/ecn'])
    rclpy.init(domain_id=lease.domain_id)
    probe = None
    try:
        probe = RoundTripProbe(('ecn',))
        probe.wait_matched()
        probe.handshake(JOINT_NAMES)
        angle, velocity = gait(samples)
        next_tick = time.perf_counter_ns()
        for k in range(samples):
            probe.spin_until(next_tick)
            probe.pubs['ecn'].publish(joint_state_msg(10_000_000_000 + k * 10_000_000,
                                                      JOINT_NAMES, angle[k], velocity[k]))
            next_tick += 10_000_000
        probe.spin(0.3)
    finally:
        if probe is not None:
            probe.close()
        rclpy.try_shutdown()
        node.stop(signal.SIGINT)
        lease.release()
    return json.loads(out.read_text())


def timed_callback(samples: int = SAMPLES_PER_RUN) -> dict:
    """Time the callback of :mod:`bench.ecn_node_timed` run as a process, fed at 100 Hz.

    :returns: p50/p99 (us) of the whole joint_states callback and of its two parts.
    """
    tmp = Path(tempfile.mkdtemp(prefix='bench_timed_'))
    model = save_test_model(tmp / 'ecn_bench')
    timings = feed_timed_node(samples, model=model, tmp=tmp, out=tmp / 'timings.json')
    result = {}
    for part, values in timings.items():
        s = latency_summary_us(values[-samples + WARMUP_SAMPLES:])
        result[part] = {'p50_us': round(s['p50_us'], 1), 'p99_us': round(s['p99_us'], 1)}
    progress(f"ecn_node callback at 100 Hz: p50 {result['callback']['p50_us']} us "
             f"(controller.step {result['controller_step']['p50_us']} us, publish "
             f"{result['publish']['p50_us']} us)")
    return {'ecn_callback_100hz': result}


def profile_callback(n_calls: int = 3000) -> dict:
    """Time ecn_node's joint_states callback in-process, and where its time goes.

    The node is built in this process with its publishers live (no subscriber), and
    ``_on_joint_state`` is called directly with gait messages of 100 Hz stamps. The relay's
    whole callback is one ``publish`` of the received message, timed the same way.
    """
    import rclpy
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from exo_controller.core.features import JOINT_NAMES
    from exo_controller.ros.ecn_node import EcnNode
    from rclpy.parameter import Parameter
    lease = DomainLease()
    tmp = Path(tempfile.mkdtemp(prefix='bench_profile_'))
    model = save_test_model(tmp / 'ecn_bench')
    rclpy.init(domain_id=lease.domain_id)
    try:
        node = EcnNode(parameter_overrides=[Parameter('model', value=str(model)),
                                            Parameter('trigger', value='message')])
        angle, velocity = gait(n_calls)
        msgs = [joint_state_msg(5_000_000_000 + k * 10_000_000, JOINT_NAMES, angle[k],
                                velocity[k]) for k in range(n_calls)]
        half = n_calls // 2
        for msg in msgs[:100]:
            node._on_joint_state(msg)
        times = []
        for msg in msgs[100:half]:
            t0 = time.perf_counter_ns()
            node._on_joint_state(msg)
            times.append(time.perf_counter_ns() - t0)
        profiler = cProfile.Profile()
        profiler.enable()
        for msg in msgs[half:]:
            node._on_joint_state(msg)
        profiler.disable()
        relay_pub = node.create_publisher(JointState, 'relay_probe', QoSProfile(depth=100))
        relay_times = []
        for msg in msgs[100:half]:
            t0 = time.perf_counter_ns()
            relay_pub.publish(msg)
            relay_times.append(time.perf_counter_ns() - t0)
        step_times = _time_core(node, angle, velocity)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        lease.release()
    text = io.StringIO()
    stats = pstats.Stats(profiler, stream=text)
    n_prof = n_calls - half
    rows = []
    for (file, line, func), (_, ncalls, _, cum, _) in sorted(
            stats.stats.items(), key=lambda kv: kv[1][3], reverse=True)[:25]:
        short = f'{Path(file).name}:{line}({func})'
        rows.append([short, round(cum / n_prof * 1e6, 1), round(ncalls / n_prof, 2)])
    return {'ecn_callback': {
        'callback_us_p50': round(median(times) / 1e3, 1),
        'relay_publish_us_p50': round(median(relay_times) / 1e3, 1),
        'core_us_p50': step_times,
        'profile_top_cumulative': [{'function': f, 'us_per_callback': us, 'calls_per_callback': c}
                                   for f, us, c in rows],
        'note': 'in-process, no subscriber; cProfile inflates absolute times, use the shares',
    }}


def _time_core(node, angle: np.ndarray, velocity: np.ndarray) -> dict:
    """p50 of the callback's pieces, us: name mapping, controller.step, message building."""
    from exo_controller.core.controller import (ControllerConfig, EcnController,
                                                JointSample)
    from exo_controller.core.features import JOINT_NAMES
    controller = EcnController(node.controller.policy, ControllerConfig())
    names = list(JOINT_NAMES)
    pieces: dict[str, list[int]] = {'mapper_select_x2': [], 'controller_step': [],
                                    'policy_only': [], 'build_message': [], 'publish': []}
    for k in range(len(angle)):
        pos, vel = angle[k].tolist(), velocity[k].tolist()
        t0 = time.perf_counter_ns()
        a = node.mapper.select(names, pos)
        v = node.mapper.select(names, vel)
        t1 = time.perf_counter_ns()
        cmd = controller.step(JointSample(5_000_000_000 + k * 10_000_000, a, v), 0)
        t2 = time.perf_counter_ns()
        # what the node's _publish does: its preallocated message rewritten in place
        node._outbox.write(cmd)
        t3 = time.perf_counter_ns()
        node.torque_pub.publish(node._outbox.torque_msg)
        t4 = time.perf_counter_ns()
        x = np.zeros(33)
        t5 = time.perf_counter_ns()
        controller.policy(x)
        t6 = time.perf_counter_ns()
        if k >= 100:
            for key, dt in (('mapper_select_x2', t1 - t0), ('controller_step', t2 - t1),
                            ('build_message', t3 - t2), ('publish', t4 - t3),
                            ('policy_only', t6 - t5)):
                pieces[key].append(dt)
    return {key: round(median(v) / 1e3, 1) for key, v in pieces.items()}
