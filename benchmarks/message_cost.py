"""What one message costs in rclpy here, with no work of ours around it: the floor under the lockstep graph's rate.

A publisher (this process) sends ``--count`` messages of each kind to a subscriber process (rclpy's
EventsExecutor, as the nodes spin), with the lockstep QoS (reliable, transient-local, deep), paced so that no more
than ``--window`` are unacknowledged; each side measures its own CPU (user + system, every thread: DDS's included)
over the messages, divided by their number:

* publish [us]: typed, building the message in Python and ``Publisher.publish`` (rclpy's conversion and
  serialisation, the DDS write); raw, the CDR bytes from ``fgs_nodes.cdr``'s encoder (serialised once from the
  values, as the nodes publish their per-step messages) and ``Publisher.publish`` of those bytes (the DDS write);
* receive [us]: the executor taking the message and the callback getting it, typed (rclpy deserialises it into its
  Python class) or raw (``raw=True``: the recorder's way, and the nodes' for their per-step inputs, which they read
  in place with ``fgs_nodes.cdr``), the callback doing nothing else.

Then it prices a lockstep step of SuperBIT multi-star with the message counts of ``benchmarks/profile_graph.py``
(passed with ``--per-step PUBLISHED RECEIVED``): CPU per step >= published x publish + received x receive, so on
``--cores`` cores the graph cannot run faster than cores / (100 x that) x real time, whatever our own code costs.

Run:  . ros2_ws/env.sh && python benchmarks/message_cost.py [--count 5000] [--per-step 5.7 11.3] [--cores 2]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

KINDS = ('StepAck', 'Estimate', 'PlantTruth')
TOPIC = '/fgs_bench/message_cost'

SUBSCRIBER = r'''
import json, resource, sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from fgs_nodes import qos as Q
from fgs_msgs import msg as M
kind, count, raw = sys.argv[1], int(sys.argv[2]), sys.argv[3] == 'raw'
rclpy.init()
node = rclpy.create_node('message_cost_sub')
state = {'n': 0, 't0': None}
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
def cb(_msg):
    state['n'] += 1
    if state['n'] == 1:
        state['t0'] = cpu()
    if state['n'] == count:
        state['t1'] = cpu()
sub = node.create_subscription(getattr(M, kind), sys.argv[4], cb, Q._lockstep(), raw=raw)
ack = node.create_publisher(getattr(M, 'StepAck'), sys.argv[4] + '_ack', Q._lockstep())
ex = EventsExecutor()
ex.add_node(node)
print('READY', flush=True)
last = 0
while state['n'] < count:
    ex.spin_once(timeout_sec=0.1)
    if state['n'] - last >= 100 or state['n'] == count:   # progress back to the publisher (its pacing window)
        last = state['n']
        a = M.StepAck(); a.step = state['n']; ack.publish(a)
print('DONE ' + json.dumps({'cpu_s': state['t1'] - state['t0'], 'n': count - 1}), flush=True)
for _ in range(20):
    ex.spin_once(timeout_sec=0.05)
'''


def _message(kind: str, M, Time):
    m = getattr(M, kind)()
    m.header.stamp = Time(sec=1, nanosec=2)
    if kind == 'Estimate':
        m.camera_names = ['fsc1', 'fsc2']
        m.weights = [0.5, 0.5]
        m.ages_s = [0.01, 0.02]
    if kind == 'PlantTruth':   # SuperBIT: two cameras, 16 science stars
        m.camera_names = ['fsc1', 'fsc2']
        m.camera_x_mm, m.camera_y_mm = [0.1, 0.2], [0.3, 0.4]
        m.science_x_mm = [0.01 * i for i in range(16)]
        m.science_y_mm = [0.02 * i for i in range(16)]
    return m


def _encoded(kind: str):
    """The bytes of :func:`_message`'s message from ``fgs_nodes.cdr``'s encoder, per step (the nodes' way)."""
    from fgs_nodes import cdr
    if kind == 'StepAck':
        e = cdr.StepAckEncoder('')
        return lambda i: e.pack(1, 2, i, 0)
    if kind == 'Estimate':
        e = cdr.EstimateEncoder('', ['fsc1', 'fsc2'])
        return lambda i: e.pack(1, 2, i, 0, False, 0.0, 0.0, [0.5, 0.5], [0.01, 0.02], 0.0, False)
    e = cdr.PlantTruthEncoder('', ['fsc1', 'fsc2'], 16)
    sx, sy = [0.01 * i for i in range(16)], [0.02 * i for i in range(16)]
    return lambda i: e.pack(1, 2, i, 0.0, 0.0, [0.1, 0.2], [0.3, 0.4], sx, sy, 0.0, False)


def measure(kind: str, count: int, raw: bool, window: int) -> dict:
    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.experimental import EventsExecutor

    from fgs_msgs import msg as M
    from fgs_nodes import qos as Q
    topic = f'{TOPIC}_{kind.lower()}_{"raw" if raw else "typed"}'
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER, kind, str(count), 'raw' if raw else 'typed', topic],
                           stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    assert sub.stdout.readline().startswith('READY')
    node = rclpy.create_node(f'message_cost_pub_{kind.lower()}')
    pub = node.create_publisher(getattr(M, kind), topic, Q._lockstep())
    acked = {'n': 0}
    node.create_subscription(M.StepAck, topic + '_ack', lambda a: acked.__setitem__('n', max(acked['n'], a.step)),
                             Q._lockstep())
    ex = EventsExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    encode = _encoded(kind) if raw else None
    for i in range(count):
        while i - acked['n'] > window:   # waiting blocks (no CPU); the progress acks are 1 per 100 messages
            ex.spin_once(timeout_sec=0.01)
        if raw:
            pub.publish(encode(i))
        else:
            m = _message(kind, M, Time)
            m.step = i
            pub.publish(m)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu_pub = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)   # every thread: DDS's sending too
    line = ''
    while not line.startswith('DONE'):
        ex.spin_once(timeout_sec=0.01)
        line = sub.stdout.readline() if acked['n'] >= count - 1 else ''
    done = json.loads(line.split(' ', 1)[1])
    sub.wait(timeout=30)
    ex.remove_node(node)
    node.destroy_node()
    return {'publish_us': 1e6 * cpu_pub / count, 'receive_us': 1e6 * done['cpu_s'] / done['n']}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--count', type=int, default=5000)
    ap.add_argument('--window', type=int, default=200, help='unacknowledged messages at most (pacing)')
    ap.add_argument('--per-step', type=float, nargs=2, default=(5.7, 11.3), metavar=('PUBLISHED', 'RECEIVED'),
                    help='messages published and received per lockstep step (benchmarks/profile_graph.py)')
    ap.add_argument('--cores', type=int, default=2)
    ap.add_argument('--json', type=Path)
    a = ap.parse_args()
    import rclpy
    rclpy.init()
    out = {}
    try:
        for kind in KINDS:
            for raw in (False, True):
                r = measure(kind, a.count, raw, a.window)
                out[f'{kind} {"raw" if raw else "typed"}'] = r
                print(f'{kind:10s} {"raw" if raw else "typed":5s}  publish {r["publish_us"]:6.1f} us   '
                      f'receive {r["receive_us"]:6.1f} us', flush=True)
    finally:
        rclpy.try_shutdown()
    n_pub, n_recv = a.per_step
    summary = {}
    for way in ('typed', 'raw'):
        pub_us = sum(out[f'{k} {way}']['publish_us'] for k in KINDS) / len(KINDS)
        recv_us = sum(out[f'{k} {way}']['receive_us'] for k in KINDS) / len(KINDS)
        step_us = n_pub * pub_us + n_recv * recv_us
        ceiling = a.cores * 1e6 / (100.0 * step_us)
        summary[way] = {'step_us': step_us, 'ceiling_x_real_time': ceiling}
        print(f'a lockstep step, {way}: {n_pub:g} published x {pub_us:.1f} us + {n_recv:g} received x '
              f'{recv_us:.1f} us (mean of the kinds) = {step_us:.0f} us of CPU in messages alone; on {a.cores} '
              f'cores at most {ceiling:.1f}x real time (100 steps per simulated second), before any work of the nodes')
    if a.json:
        a.json.write_text(json.dumps({'messages': out, 'per_step': a.per_step, **summary}, indent=2))


if __name__ == '__main__':
    main()
