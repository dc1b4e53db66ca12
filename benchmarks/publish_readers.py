"""What a publish call and a hop cost here, by the number of reading processes (issue 13: the lockstep chain).

``benchmarks/chain_trace.py`` finds a lockstep frame's path spending about a third of its time inside ``publish``
calls and a quarter in the hops between processes. This measures both with nothing of ours around them, on an
idle machine, with the lockstep QoS (reliable, transient-local, deep) and rclpy's EventsExecutor:

* publish [us]: the wall time of one ``Publisher.publish`` of a 300-byte raw message (a PlantTruth block's size is
  a few times that) with 0, 1, 2 or 3 subscriber processes, one message every millisecond (median, p90);
* round trip [us]: a ping to a process that publishes it straight back (its callback publishes the bytes it got),
  publish start to the pong's callback: two publishes with one reader each and two hops (median, p90). Half of it
  is a publish plus the hop to the next process's callback: the floor under each of a frame's four hand-overs.

Run:  . ros2_ws/env.sh && python benchmarks/publish_readers.py [--count 3000] [--readers 0 1 2 3]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

TOPIC = 'fgs_bench/publish_readers'

READER = r'''
import sys, rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import UInt8MultiArray
from fgs_nodes import qos as Q
rclpy.init()
node = rclpy.create_node('publish_readers_' + sys.argv[2])
topic, echo = sys.argv[1], sys.argv[3] == 'echo'
pub = node.create_publisher(UInt8MultiArray, topic + '_pong', Q._lockstep()) if echo else None
node.create_subscription(UInt8MultiArray, topic, (lambda b: pub.publish(b)) if echo else (lambda b: None),
                         Q._lockstep(), raw=True)
ex = EventsExecutor()
ex.add_node(node)
print('READY', flush=True)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.1)
except Exception:
    pass
'''


def _percentiles(values_ns) -> tuple[float, float]:
    v = sorted(values_ns)
    return v[len(v) // 2] / 1e3, v[int(0.9 * len(v))] / 1e3


def _readers(n: int, topic: str, *, echo: bool = False) -> list[subprocess.Popen]:
    procs = [subprocess.Popen([sys.executable, '-c', READER, topic, str(i), 'echo' if echo else 'read'],
                              stdout=subprocess.PIPE, text=True, env=os.environ.copy()) for i in range(n)]
    for p in procs:
        if not p.stdout.readline().startswith('READY'):
            raise RuntimeError('a reader process did not start')
    return procs


def _stop(procs) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait(timeout=10)


def _matched(ex, pub, n: int, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while pub.get_subscription_count() < n:
        if time.monotonic() > deadline:
            raise RuntimeError(f'{n} readers not matched in {timeout_s:g} s')
        ex.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 1.0   # let discovery settle (transient-local history, heartbeats)
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)


def publish_cost(node, ex, n_readers: int, count: int, raw: bytes) -> tuple[float, float]:
    from std_msgs.msg import UInt8MultiArray

    from fgs_nodes import qos as Q
    topic = f'{TOPIC}_{n_readers}'
    procs = _readers(n_readers, topic)
    pub = node.create_publisher(UInt8MultiArray, topic, Q._lockstep())
    try:
        _matched(ex, pub, n_readers)
        took = []
        for _ in range(count):
            t0 = time.perf_counter_ns()
            pub.publish(raw)
            took.append(time.perf_counter_ns() - t0)
            ex.spin_once(timeout_sec=0.001)   # about one message per millisecond; the readers keep up
        return _percentiles(took)
    finally:
        node.destroy_publisher(pub)
        _stop(procs)


def round_trip(node, ex, count: int, raw: bytes) -> tuple[float, float]:
    from std_msgs.msg import UInt8MultiArray

    from fgs_nodes import qos as Q
    topic = f'{TOPIC}_echo'
    procs = _readers(1, topic, echo=True)
    pub = node.create_publisher(UInt8MultiArray, topic, Q._lockstep())
    got = []
    sub = node.create_subscription(UInt8MultiArray, topic + '_pong', lambda b: got.append(time.perf_counter_ns()),
                                   Q._lockstep(), raw=True)
    try:
        _matched(ex, pub, 1)
        while sub.get_publisher_count() < 1:
            ex.spin_once(timeout_sec=0.05)
        took = []
        for i in range(count):
            t0 = time.perf_counter_ns()
            pub.publish(raw)
            deadline = time.monotonic() + 5.0
            while len(got) <= i:
                if time.monotonic() > deadline:
                    raise RuntimeError('no pong in 5 s')
                ex.spin_once(timeout_sec=0.1)
            took.append(got[i] - t0)
        return _percentiles(took)
    finally:
        node.destroy_subscription(sub)
        node.destroy_publisher(pub)
        _stop(procs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--count', type=int, default=3000, help='messages per measurement (default 3000)')
    ap.add_argument('--readers', type=int, nargs='+', default=[0, 1, 2, 3], help='reader processes (default 0 1 2 3)')
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.serialization import serialize_message
    from std_msgs.msg import UInt8MultiArray
    rclpy.init()
    node = rclpy.create_node('publish_readers')
    ex = EventsExecutor()
    ex.add_node(node)
    m = UInt8MultiArray()
    m.data = bytes(300)
    raw = serialize_message(m)
    try:
        print(f'raw publish of {len(raw)} bytes, lockstep QoS, {a.count} messages each:')
        base = None
        for n in a.readers:
            p50, p90 = publish_cost(node, ex, n, a.count, raw)
            base = p50 if base is None else base
            print(f'  {n} reader process{"es" if n != 1 else "":2s}  publish p50 {p50:6.1f} us  p90 {p90:6.1f} us'
                  f'  ({p50 / base:.2f}x the first row)', flush=True)
        p50, p90 = round_trip(node, ex, a.count, raw)
        print(f'  round trip to an echoing process: p50 {p50:6.1f} us  p90 {p90:6.1f} us '
              f'(a publish and a hop: {p50 / 2:.1f} us)')
    finally:
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
