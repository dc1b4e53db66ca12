"""Helper process for tests/msgs/test_pubsub_processes.py.

  pubsub_node.py pub NAME...   publish msg_samples.sample(NAME) on
                               /fgs_test/NAME every 50 ms until killed
  pubsub_node.py sub NAME...   subscribe to each, print one JSON line
                               {"name": ..., "hex": <CDR bytes>} per first
                               message received, exit when all arrived
Exits on its own after 60 s (the test kills it much earlier).
"""
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import rclpy  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

import msg_samples  # noqa: E402

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)


def main():
    mode, names = sys.argv[1], sys.argv[2:]
    rclpy.init()
    node = rclpy.create_node(f'fgs_test_{mode}')
    deadline = time.monotonic() + 60.0
    if mode == 'pub':
        pubs = [(node.create_publisher(msg_samples.msg_class(n), f'/fgs_test/{n}', QOS),
                 msg_samples.sample(n)) for n in names]

        def tick():
            for pub, msg in pubs:
                pub.publish(msg)
        node.create_timer(0.05, tick)
        print('PUB_READY', flush=True)
        while rclpy.ok() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    else:
        got = {}

        def make_cb(n):
            def cb(msg):
                if n not in got:
                    got[n] = True
                    print(json.dumps({'name': n, 'hex': serialize_message(msg).hex()}),
                          flush=True)
            return cb
        for n in names:
            node.create_subscription(msg_samples.msg_class(n), f'/fgs_test/{n}',
                                     make_cb(n), QOS)
        print('SUB_READY', flush=True)
        while rclpy.ok() and len(got) < len(names) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        print('SUB_DONE', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    from rclpy.executors import ExternalShutdownException
    try:
        main()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # SIGTERM/SIGINT from the test's clean-up
