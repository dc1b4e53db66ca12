"""A delaying, lossy link between two ROS domains (a test fixture, not product code).

This kernel has no ``tc netem``, so the delay and loss of a link between the "flight computer" and
the "simulator" are made here, above DDS: one process, two rclpy Contexts (one per ROS_DOMAIN_ID,
each with its own node, executor and thread), and for every route a serialized subscription in the
source domain whose bytes are published, unchanged, in the destination domain

* after a fixed one-way delay ``delay_s``, counted from the message's DDS *source timestamp* (the
  writer's send time, CLOCK_REALTIME: sender and bridge must share a clock, i.e. one host), so the
  bridge's own receive hop is absorbed in the delay: a subscriber sees a message ``delay_s`` plus
  one ordinary DDS hop after it was sent (``--delay-from arrival`` counts from the bridge's
  callback instead, adding its receive hop on top; use it across real machines). The scheduler
  thread wakes early by its own median lateness (a sign-step tracker, at most 2 ms; ``--no-lead``
  switches it off), so the median publish time is on the due time. Order is kept: one queue
  ordered by due time. A delay of 0 forwards at once, from the subscription callback; that is
  the bridge's floor (measured 0.3-0.8 ms one-way above a direct DDS hop at p50);
* or not at all, with probability ``drop`` drawn per message from a seeded
  ``numpy.random.Generator`` per route (:func:`route_rng`): the k-th message a route receives is
  dropped iff ``route_rng(seed, i).random(k + 1)[k] < drop``, whatever the timing
  (:func:`expected_drops`).

Usage::

    link_bridge.py --domain-a 11 --domain-b 12 --delay 0.010 --drop 0.01 --seed 3 \\
        --route /fgs/fsm/command fgs_msgs/msg/FsmCommand a2b reliable \\
        --route /fgs/estimator/estimate fgs_msgs/msg/Estimate b2a best_effort
    link_bridge.py ... --routes '[{"topic": "/t", "type": "std_msgs/msg/String", "dir": "both",
                                   "qos": {"reliability": "reliable", "depth": 100}}]'
    link_bridge.py ... --routes @routes.json

A JSON route may also set ``dst_publishers`` (default 1) and ``dst_subscribers`` (default 0): that many
publishers and (idle) subscribers of the topic in the destination domain, standing in for the far
side's endpoints for a node that counts them (the FGS coordinator, ``expected_endpoints``); only
the first publisher carries the messages.

A route is topic, type (``pkg/msg/Type``), direction (``a2b``, ``b2a`` or ``both``) and QoS: a
preset name (:data:`QOS_PRESETS`) or a dict ``{"reliability": "reliable"|"best_effort",
"durability": "volatile"|"transient_local", "history": "keep_last"|"keep_all", "depth": N}``
(:func:`qos_dict` turns a ``QoSProfile`` into one). A JSON route may carry its own ``delay`` and
``drop``. ``both`` means two routes, and the bridge ignores its own publications coming back to it
in either domain (it remembers the bytes it published there for ECHO_TTL_S), so no message loops;
a genuine message with the very same bytes arriving in that window would be taken for an echo
(FGS messages carry a step and a node name, so that does not happen for them).

Output (stdout, flushed, ``KEYWORD {json}``)::

    BRIDGE_READY {"routes": [...], "domain_a", "domain_b"}    endpoints created
    BRIDGE_STATS {"lead_ms", "routes": [{"topic", "dir", "received", "dropped", "forwarded",
                  "echoes", "pending", "late_ms": {p50, p99, max, min}}]}   every --stats-every s
    BRIDGE_DONE  {...same...}                                 on SIGINT / SIGTERM / --timeout (before its teardown)

On a signal or the timeout the bridge first drains: it waits (up to its longest delay + DRAIN_SLACK_S) until
every message it accepted (received, not dropped) is forwarded, so the counts of BRIDGE_DONE are final
(``forwarded == received - dropped`` on every route unless a message was lost inside the bridge).

``late_ms``: publish time minus due time (the scheduling error; negative = early, by at most the
lead; at delay 0 it is the bridge's receive hop). ``lead_ms``: the scheduler's current lead.
Loss other than ``drop``: none on reliable routes as long as the route's KEEP_LAST depth exceeds
what can be in flight (a reader that falls behind loses the oldest samples, as everywhere in DDS).
Exit code 0 after a signal or the timeout.

What the bridge means for a graph's discovery: in each domain it *is* a publisher (of the routes
into that domain) and a subscriber (of the routes out of it), one per topic and direction,
whatever the number of real endpoints on the other side; it is matched as soon as it runs, not
when the far side is there. A node counting publishers/subscribers (``count_publishers``) sees the
bridge's, never the far nodes'; and its node (``link_bridge_a`` / ``link_bridge_b``) appears in
each domain's node list.
"""
from __future__ import annotations

import argparse
import hashlib
import heapq
import importlib
import itertools
import json
import os
import signal
import sys
import threading
import time
from collections import Counter, deque

import numpy as np

DIRECTIONS = ('a2b', 'b2a', 'both')
LEAD_STEP_NS = 20_000    # [ns] step of the scheduler's lead (median tracker of its wake-up lateness)
LEAD_MAX_NS = 2_000_000  # [ns] the lead never exceeds 2 ms
ECHO_TTL_S = 5.0  # [s] how long a published message is remembered for echo suppression ('both')
DRAIN_SLACK_S = 1.0  # [s] how long past its longest delay the bridge waits, at its stop, for its queue to empty
QOS_PRESETS = {
    'reliable': {'reliability': 'reliable', 'durability': 'volatile', 'history': 'keep_last', 'depth': 100},
    'best_effort': {'reliability': 'best_effort', 'durability': 'volatile', 'history': 'keep_last', 'depth': 50},
    'transient_local': {'reliability': 'reliable', 'durability': 'transient_local', 'history': 'keep_last',
                        'depth': 1},
    'lockstep': {'reliability': 'reliable', 'durability': 'transient_local', 'history': 'keep_last',
                 'depth': 2000},
}


# ---------------------------------------------------------------- pure helpers (no rclpy)

def route_rng(seed: int, index: int) -> np.random.Generator:
    """The drop generator of route ``index`` (0-based, in the expanded route list: ``both`` is
    its ``a2b`` then its ``b2a``)."""
    return np.random.default_rng([int(seed), int(index)])


def expected_drops(seed: int, index: int, n: int, drop: float) -> np.ndarray:
    """Which of the first ``n`` messages route ``index`` drops (bool array): the bridge's draws."""
    return route_rng(seed, index).random(n) < drop


def expand_routes(routes: list[dict], delay_s: float = 0.0, drop: float = 0.0) -> list[dict]:
    """Normalised one-way routes: ``topic, type, dir ('a2b'|'b2a'), qos (dict), delay, drop``."""
    out = []
    for r in routes:
        d = r.get('dir', 'a2b')
        if d not in DIRECTIONS:
            raise ValueError(f'route {r.get("topic")}: dir must be one of {DIRECTIONS}, not {d!r}')
        qos = r.get('qos', 'reliable')
        if isinstance(qos, str):
            if qos not in QOS_PRESETS:
                raise ValueError(f'route {r.get("topic")}: unknown QoS preset {qos!r} (have {sorted(QOS_PRESETS)})')
            qos = QOS_PRESETS[qos]
        for one in (('a2b', 'b2a') if d == 'both' else (d,)):
            out.append({'topic': r['topic'], 'type': r['type'], 'dir': one, 'qos': dict(qos),
                        'delay': float(r.get('delay', delay_s)), 'drop': float(r.get('drop', drop)),
                        'both': d == 'both', 'dst_publishers': int(r.get('dst_publishers', 1)),
                        'dst_subscribers': int(r.get('dst_subscribers', 0))})
    return out


def qos_dict(profile) -> dict:
    """``{"reliability", "durability", "history", "depth"}`` of an rclpy ``QoSProfile``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    return {'reliability': 'best_effort' if profile.reliability == ReliabilityPolicy.BEST_EFFORT else 'reliable',
            'durability': 'transient_local' if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            else 'volatile',
            'history': 'keep_all' if profile.history == HistoryPolicy.KEEP_ALL else 'keep_last',
            'depth': int(profile.depth)}


def _percentiles_ms(values_s) -> dict:
    if not values_s:
        return {}
    a = np.asarray(values_s) * 1e3
    return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)), 'max': float(a.max()),
            'min': float(a.min())}


# ---------------------------------------------------------------- the bridge

def message_type(name: str):
    """``'pkg/msg/Type'`` -> the Python message class."""
    try:
        from rosidl_runtime_py.utilities import get_message  # not in the PyPI wheels used here
        return get_message(name)
    except ImportError:
        pass
    parts = name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        raise ValueError(f'{name!r}: expected a type like pkg/msg/Type')
    return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])


def make_qos(d: dict):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if d.get('history') == 'keep_all' else HistoryPolicy.KEEP_LAST,
        depth=int(d.get('depth', 10)),
        reliability=(ReliabilityPolicy.BEST_EFFORT if d.get('reliability') == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if d.get('durability') == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


class _Route:
    def __init__(self, index, spec, seed):
        self.index, self.spec = index, spec
        self.rng = route_rng(seed, index)
        self.delay_ns = int(round(spec['delay'] * 1e9))
        self.drop = spec['drop']
        self.received = self.dropped = self.forwarded = self.echoes = 0
        self.queued = 0  # messages of this route in the scheduler's queue
        self.late = deque(maxlen=20000)
        self.pub = None

    def stats(self, pending):
        return {'topic': self.spec['topic'], 'dir': self.spec['dir'], 'delay_s': self.spec['delay'],
                'drop': self.drop, 'received': self.received, 'dropped': self.dropped,
                'forwarded': self.forwarded, 'echoes': self.echoes, 'pending': pending,
                'late_ms': _percentiles_ms(list(self.late))}


class LinkBridge:
    """Two contexts (domains ``a`` and ``b``), one node each, the routes between them."""

    def __init__(self, domain_a: int, domain_b: int, routes: list[dict], *, seed: int = 0,
                 delay_from: str = 'source', adaptive: bool = True):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self.domains = {'a': int(domain_a), 'b': int(domain_b)}
        self.delay_from = delay_from
        self.adaptive = adaptive
        self.lead_ns = 0  # the scheduler wakes this much before the due time (its median lateness)
        self.ctx, self.node, self.executor, self.threads = {}, {}, {}, {}
        for side, did in self.domains.items():
            ctx = rclpy.Context()
            rclpy.init(context=ctx, domain_id=did, signal_handler_options=SignalHandlerOptions.NO)
            self.ctx[side] = ctx
            self.node[side] = rclpy.create_node(f'link_bridge_{side}', context=ctx)
            self.executor[side] = SingleThreadedExecutor(context=ctx)
            self.executor[side].add_node(self.node[side])
        self.lock = threading.Lock()
        self.cond = threading.Condition(self.lock)
        self.heap = []          # (due_monotonic_ns, seq, route, bytes)
        self.seq = itertools.count()
        self.echo = {'a': Counter(), 'b': Counter()}     # digests we published into that domain
        self.echo_times = {'a': deque(), 'b': deque()}   # (t, digest), for expiry
        self.routes = []
        for i, spec in enumerate(routes):
            r = _Route(i, spec, seed)
            src, dst = spec['dir'][0], spec['dir'][2]
            cls = message_type(spec['type'])
            qos = make_qos(spec['qos'])
            r.pub = self.node[dst].create_publisher(cls, spec['topic'], qos)
            # stand-ins for the far side's endpoints, for a node that counts them (the FGS coordinator):
            # extra idle publishers, and idle subscribers, of the topic in the destination domain
            r.mirrors = [self.node[dst].create_publisher(cls, spec['topic'], qos)
                         for _ in range(spec.get('dst_publishers', 1) - 1)]
            r.mirrors += [self.node[dst].create_subscription(cls, spec['topic'], lambda _m: None, qos, raw=True)
                          for _ in range(spec.get('dst_subscribers', 0))]
            r.src, r.dst = src, dst
            self.node[src].create_subscription(cls, spec['topic'], self._callback(r), qos, raw=True)
            self.routes.append(r)
        self.stopping = False
        self.scheduler = threading.Thread(target=self._run_scheduler, name='bridge-scheduler', daemon=True)

    # -------------------------------------------------------- data path

    def _callback(self, r: _Route):
        both = r.spec['both']

        def on_message(data: bytes, info: dict):
            now = time.monotonic_ns()
            if both:
                digest = hashlib.blake2b(data, digest_size=12).digest()
                with self.lock:
                    if self.echo[r.src][digest] > 0:  # our own publication into r.src, coming back
                        self.echo[r.src][digest] -= 1
                        r.echoes += 1
                        return
            else:
                digest = None
            r.received += 1
            if r.drop > 0.0 and r.rng.random() < r.drop:
                r.dropped += 1
                return
            if self.delay_from == 'source' and info.get('source_timestamp'):
                # source_timestamp is the writer's CLOCK_REALTIME stamp; one host, one clock
                due = now + (info['source_timestamp'] + r.delay_ns - time.time_ns())
            else:
                due = now + r.delay_ns
            with self.cond:
                # at once if due, unless older messages of this route still wait (keep their order)
                inline = r.queued == 0 and (r.delay_ns == 0 or due - self.lead_ns <= now)
                if not inline:
                    r.queued += 1
                    heapq.heappush(self.heap, (due, next(self.seq), r, data, digest))
                    self.cond.notify()
            if inline:
                self._publish(r, data, digest, due)

        return on_message

    def _publish(self, r: _Route, data: bytes, digest, due_ns: int):
        if digest is not None:
            with self.lock:
                self.echo[r.dst][digest] += 1
                self.echo_times[r.dst].append((time.monotonic(), digest))
                self._expire_echoes(r.dst)
        try:
            r.pub.publish(data)
        except Exception:  # noqa: BLE001 - shutting down (InvalidHandle, RCLError)
            if self.stopping:
                return
            raise
        r.forwarded += 1
        late = time.monotonic_ns() - due_ns
        r.late.append(late / 1e9)
        return late

    def _expire_echoes(self, side):
        q, c, t = self.echo_times[side], self.echo[side], time.monotonic()
        while q and t - q[0][0] > ECHO_TTL_S:
            _, d = q.popleft()
            if c[d] > 0:
                c[d] -= 1
                if not c[d]:
                    del c[d]

    def _run_scheduler(self):
        while True:
            with self.cond:
                while not self.stopping:
                    if not self.heap:
                        self.cond.wait()
                        continue
                    wait_ns = self.heap[0][0] - self.lead_ns - time.monotonic_ns()
                    if wait_ns <= 0:
                        break
                    self.cond.wait(wait_ns / 1e9)
                if self.stopping:
                    return
                due, _, r, data, digest = heapq.heappop(self.heap)
                r.queued -= 1
            late = self._publish(r, data, digest, due)
            if late is not None and self.adaptive:
                # track the median wake-up lateness: aim earlier by it (sign steps converge to the median)
                self.lead_ns = min(LEAD_MAX_NS, max(0, self.lead_ns + (LEAD_STEP_NS if late > 0 else -LEAD_STEP_NS)))

    # -------------------------------------------------------- life cycle

    def start(self):
        for side, ex in self.executor.items():
            t = threading.Thread(target=self._spin, args=(ex,), name=f'bridge-{side}', daemon=True)
            t.start()
            self.threads[side] = t
        self.scheduler.start()

    @staticmethod
    def _spin(ex):
        from rclpy.executors import ExternalShutdownException
        try:
            ex.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except Exception:  # noqa: BLE001 - a context shut down under a wait: the bridge is stopping
            pass

    def stats(self) -> dict:
        with self.lock:
            return {'lead_ms': self.lead_ns / 1e6, 'routes': [r.stats(r.queued) for r in self.routes]}

    def drain(self, timeout_s: float) -> bool:
        """Wait (polling, up to ``timeout_s``) until every accepted message is forwarded: none waits out its delay
        in the queue, none is between a callback's count and its publish. True if drained."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self.lock:
                done = all(r.forwarded + r.dropped >= r.received for r in self.routes)
            if done or time.monotonic() >= deadline:
                return done
            time.sleep(0.001)

    def stop(self):
        with self.cond:
            self.stopping = True
            self.cond.notify_all()
        self.scheduler.join(timeout=2.0)
        for side in ('a', 'b'):
            self.executor[side].shutdown(timeout_sec=1.0)
        for side in ('a', 'b'):
            self.node[side].destroy_node()
            self.ctx[side].try_shutdown()
        for t in self.threads.values():
            t.join(timeout=2.0)


# ---------------------------------------------------------------- command line

def parse_routes(a) -> list[dict]:
    routes = []
    if a.routes:
        text = open(a.routes[1:]).read() if a.routes.startswith('@') else a.routes
        routes.extend(json.loads(text))
    for r in a.route or []:
        topic, typ, d, *rest = r
        routes.append({'topic': topic, 'type': typ, 'dir': d, 'qos': rest[0] if rest else a.qos})
    if not routes:
        raise SystemExit('link_bridge: no routes (give --route TOPIC TYPE DIR [QOS] or --routes JSON)')
    return expand_routes(routes, a.delay, a.drop)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--domain-a', type=int, required=True)
    ap.add_argument('--domain-b', type=int, required=True)
    ap.add_argument('--route', nargs='+', action='append', metavar='TOPIC TYPE DIR [QOS]',
                    help='a route; DIR a2b|b2a|both; QOS a preset (default --qos)')
    ap.add_argument('--routes', help='JSON list of routes, or @file')
    ap.add_argument('--qos', default='reliable', choices=sorted(QOS_PRESETS))
    ap.add_argument('--delay', type=float, default=0.0, help='one-way delay [s] (default 0)')
    ap.add_argument('--drop', type=float, default=0.0, help='drop probability per message (default 0)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--delay-from', choices=('source', 'arrival'), default='source')
    ap.add_argument('--no-lead', action='store_true',
                    help='do not wake early by the median lateness (the scheduler then publishes late by it)')
    ap.add_argument('--stats-every', type=float, default=0.0, help='[s] print BRIDGE_STATS (0: only at the end)')
    ap.add_argument('--timeout', type=float, default=3600.0, help='[s] exit by itself after this long')
    a = ap.parse_args(argv)
    for r in a.route or []:
        if len(r) not in (3, 4):
            ap.error(f'--route takes TOPIC TYPE DIR [QOS], not {r}')
    if a.domain_a == a.domain_b:
        ap.error('--domain-a and --domain-b must differ (the bridge would loop)')
    routes = parse_routes(a)

    sys.setswitchinterval(0.0005)  # [s] the GIL hand-over: 5 ms by default, which would add to the delay
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    bridge = LinkBridge(a.domain_a, a.domain_b, routes, seed=a.seed, delay_from=a.delay_from,
                        adaptive=not a.no_lead)
    bridge.start()
    print('BRIDGE_READY ' + json.dumps({'domain_a': a.domain_a, 'domain_b': a.domain_b, 'pid': os.getpid(),
                                        'routes': [{k: r[k] for k in ('topic', 'type', 'dir', 'delay', 'drop')}
                                                   for r in routes]}), flush=True)
    deadline = time.monotonic() + a.timeout
    next_stats = time.monotonic() + a.stats_every if a.stats_every > 0 else None
    while not stop.is_set() and time.monotonic() < deadline:
        stop.wait(0.2 if next_stats is None else max(0.0, min(0.2, next_stats - time.monotonic())))
        if next_stats is not None and time.monotonic() >= next_stats:
            print('BRIDGE_STATS ' + json.dumps(bridge.stats()), flush=True)
            next_stats += a.stats_every
    bridge.drain(max((r['delay'] for r in routes), default=0.0) + DRAIN_SLACK_S)
    # the final counts first, then the teardown (up to seconds when a context's shutdown waits on a spinning
    # executor): a reader of BRIDGE_DONE waits for the counts, not for rclpy to stop
    print('BRIDGE_DONE ' + json.dumps(bridge.stats()), flush=True)
    bridge.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
