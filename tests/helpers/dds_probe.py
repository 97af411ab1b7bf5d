"""A two-way DDS probe process: publishes ``probe/from_<name>``, counts ``probe/from_<peer>``.

``python dds_probe.py NAME --listen PEER [PEER ...] [--until N] [--timeout-s T]`` publishes a
String at 50 Hz and counts the messages received from each PEER. It ends when every PEER sent
``--until`` messages (0: never), after ``--timeout-s``, or on SIGINT, and then prints one JSON
line: ``{"name", "received": {peer: n}, "first_s": {peer: s or null}, "matched": n}`` (first_s =
time from start to the first message of that peer, s; matched = subscriptions its publisher
matched at the end). Used by tests/integration/test_localhost_transport.py.
"""

from __future__ import annotations

import argparse
import json
import signal
import time


def main() -> None:
    """Run the probe (see module doc)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('name')
    parser.add_argument('--listen', nargs='+', required=True)
    parser.add_argument('--until', type=int, default=0)
    parser.add_argument('--timeout-s', type=float, default=60.0)
    args = parser.parse_args()

    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = Node(f'probe_{args.name}')
    t0 = time.monotonic()
    received = {peer: 0 for peer in args.listen}
    first_s: dict[str, float | None] = {peer: None for peer in args.listen}

    def on_message(peer: str, _msg) -> None:
        received[peer] += 1
        if first_s[peer] is None:
            first_s[peer] = round(time.monotonic() - t0, 3)

    for peer in args.listen:
        node.create_subscription(String, f'probe/from_{peer}',
                                 lambda m, peer=peer: on_message(peer, m), 10)
    pub = node.create_publisher(String, f'probe/from_{args.name}', 10)
    k = 0
    while not stop and time.monotonic() - t0 < args.timeout_s:
        if args.until and all(n >= args.until for n in received.values()):
            break
        pub.publish(String(data=str(k)))
        k += 1
        rclpy.spin_once(node, timeout_sec=0.02)
    print(json.dumps({'name': args.name, 'received': received, 'first_s': first_s,
                      'matched': pub.get_subscription_count()}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
