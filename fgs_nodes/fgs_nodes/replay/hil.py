"""``fgs hil``: the live estimator and FSM controller (the units under test) on a recorded run.

The recorded camera centroids stand in for the camera nodes, in the graph's
lockstep handshake: for each step k the driver (this process) publishes
``/clock`` = t_k, then for every replaced camera the recorded centroids read
out in step k (the recorded CDR bytes, untouched) and the camera's StepAck(k)
with ``frames_published`` (the recorded ack; else counted from the centroid
stamps, which are t_k in lockstep). The estimator waits for exactly those, as
it does with live cameras. The driver runs at most ``RUN_AHEAD_STEPS`` ahead
of the controller's FsmState (like the coordinator) and records everything
(its own output and the units' Estimate / FsmCommand / FsmState) to a new bag.
Then it compares the new FsmCommand with the recorded one per axis: rms and
max difference and the time of the first divergence. Replaying a lockstep run
into the same estimator and controller reproduces the commands exactly.

The plant is not live: the recorded centroids came from the recorded loop, so
a changed unit (``--estimator multi``) is tested open loop on that data.
"""
from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .. import bag as B
from ..core import timebase as TB
from . import ReplayError

UNITS = ('estimator', 'fsm_controller')


class HilError(RuntimeError):
    """The HIL run failed (units did not start, timed out); the message says why."""


def _steps_of(values: dict) -> int:
    n = 0
    while n in values:
        n += 1
    return n


def plan(bag_path, replace, estimator=None):
    """Validate the inputs and build the per-step replay plan (no ROS).

    Returns
    -------
    dict with ``bag``, ``scenario`` (estimator mode overridden), ``K`` (steps),
    ``steps``: list over k of [(topic, raw), ...] to publish at step k (centroids then acks),
    ``recorded_cmd`` (K, 2) [tip, tilt] rad.
    """
    from .. import topics as T
    from ..core.scenario import ScenarioError, from_document
    bag = B.open_bag(bag_path)
    try:
        sc = B.bag_scenario(bag.path)
    except Exception as exc:
        raise ReplayError(f'{bag.path}: no scenario recorded in the bag ({exc}); fgs hil needs a run of this emulator')
    mode = bag.custom_data.get(B.TIME_MODE_KEY, 'lockstep')
    if mode != 'lockstep':
        raise ReplayError(f'{bag.path}: recorded in {mode} mode; fgs hil replays lockstep runs')
    if not replace:
        raise ReplayError('--replace: name at least one camera')
    for c in replace:
        if c not in sc.cameras:
            raise ReplayError(f'--replace: {c!r} is not a camera of the recorded scenario (cameras: {sc.cameras})')
        if T.centroid_topic(c) not in bag.topics:
            raise ReplayError(f'--replace {c}: topic {T.centroid_topic(c)} is not in {bag.path}')
    if T.FSM_COMMAND not in bag.topics:
        raise ReplayError(f'{bag.path}: topic {T.FSM_COMMAND} (the recorded commands) is not in the bag')
    doc = sc.to_document()
    if estimator:
        doc['estimator']['ros__parameters']['mode'] = estimator
    try:
        sc = from_document(doc)
    except ScenarioError as exc:
        raise ReplayError(f'--estimator {estimator}: {exc}') from None
    inputs = list(sc.nodes['estimator']['inputs'])
    live = [c for c in inputs if c not in replace]
    if live:
        raise ReplayError(f'estimator inputs {live} are not replaced: fgs hil runs no live cameras '
                          f'(add them to --replace)')
    ts = B.decoder(bag)
    dt = sc.dt_s
    cmd = {}
    cent = {c: [] for c in replace}           # (frame_seq, stamp_step, raw)
    acks = {c: {} for c in replace}           # step -> raw
    for _t, topic, raw in bag.messages:
        if topic == T.FSM_COMMAND:
            m = ts.deserialize_cdr(raw, bag.topics[topic].msgtype)
            cmd[int(m.step)] = (m.tip_rad, m.tilt_rad)
        elif topic == T.LOCKSTEP_ACK:
            m = ts.deserialize_cdr(raw, bag.topics[topic].msgtype)
            if m.node_name in acks:
                acks[m.node_name][int(m.step)] = (raw, int(m.frames_published))
        else:
            for c in replace:
                if topic == T.centroid_topic(c):
                    m = ts.deserialize_cdr(raw, bag.topics[topic].msgtype)
                    cent[c].append((int(m.frame_seq), TB.step_of_stamp(m.header.stamp, dt), raw))
    K = min(_steps_of(cmd), TB.n_steps(sc.duration_s, dt))
    if K == 0:
        raise ReplayError(f'{bag.path}: no recorded commands')
    steps = [[] for _ in range(K)]
    out_ts = B.typestore()   # acks are built with rosbags: CDR bytes equal to rclpy's
    StepAck, Header, Time = (out_ts.types[t] for t in (T.MSG_TYPES[T.LOCKSTEP_ACK], 'std_msgs/msg/Header',
                                                       'builtin_interfaces/msg/Time'))
    for c in replace:
        frames = sorted(cent[c])
        if [f[0] for f in frames] != list(range(len(frames))):
            raise ReplayError(f'{bag.path}: {T.centroid_topic(c)}: frame_seq not contiguous from 0 (a cut recording)')
        use_acks = _steps_of(acks[c]) >= K
        announced = 0
        for k in range(K):
            if use_acks:
                raw_ack, fp = acks[c][k]
            else:
                fp = announced
                while fp < len(frames) and frames[fp][1] <= k:
                    fp += 1
                a = StepAck(header=Header(stamp=TB.stamp_from_s(k * dt, Time), frame_id=''), node_name=c, step=k,
                            frames_published=fp)
                raw_ack = bytes(out_ts.serialize_cdr(a, T.MSG_TYPES[T.LOCKSTEP_ACK]))
            if fp > len(frames):
                raise ReplayError(f'{c}: step {k} announces {fp} frames, the bag holds {len(frames)}')
            steps[k].extend((T.centroid_topic(c), frames[j][2]) for j in range(announced, fp))
            steps[k].append((T.LOCKSTEP_ACK, raw_ack))
            announced = fp
    recorded = np.array([cmd[k] for k in range(K)], float)
    return {'bag': bag, 'scenario': sc, 'K': K, 'steps': steps, 'recorded_cmd': recorded, 'replace': list(replace)}


def compare(recorded: np.ndarray, new: np.ndarray, dt_s: float, tolerance_rad: float = 0.0) -> dict:
    """Per axis (tip, tilt): rms and max |new - recorded| [rad], first step/time where it exceeds the tolerance."""
    n = min(len(recorded), len(new))
    d = new[:n] - recorded[:n]
    out = {'steps_compared': n, 'steps_recorded': len(recorded), 'steps_new': len(new),
           'tolerance_rad': tolerance_rad, 'axes': {}}
    first_any = None
    for j, ax in enumerate(('tip', 'tilt')):
        a = np.abs(d[:, j])
        bad = np.flatnonzero(a > tolerance_rad)
        first = int(bad[0]) if bad.size else None
        out['axes'][ax] = {'rms_diff_rad': float(np.sqrt(np.mean(d[:, j] ** 2))) if n else 0.0,
                           'max_abs_diff_rad': float(a.max()) if n else 0.0,
                           'first_divergence_step': first,
                           'first_divergence_s': first * dt_s if first is not None else None}
        if first is not None:
            first_any = first if first_any is None else min(first_any, first)
    out['first_divergence_step'] = first_any
    out['first_divergence_s'] = first_any * dt_s if first_any is not None else None
    out['identical'] = bool(n == len(recorded) and np.array_equal(new[:n], recorded[:n]))
    return out


class _Driver:
    """The in-process lockstep driver node (own rclpy context on the run's domain)."""

    def __init__(self, p, domain_id: int, bag_path: Path, connect_timeout_s: float = 60.0):
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.serialization import serialize_message
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        from fgs_msgs.msg import Centroid, Estimate, FsmCommand, FsmState, StepAck
        from .. import qos as Q
        from .. import topics as T
        self.T = T
        self.p = p
        self.K = p['K']
        self.dt = p['scenario'].dt_s
        self._ser = serialize_message
        self._Clock, self._Time = Clock, Time
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node('hil_driver', context=self.ctx)
        q = 'lockstep'
        topics = {T.CLOCK: T.MSG_TYPES[T.CLOCK], T.LOCKSTEP_ACK: T.MSG_TYPES[T.LOCKSTEP_ACK],
                  T.ESTIMATE: T.MSG_TYPES[T.ESTIMATE], T.FSM_COMMAND: T.MSG_TYPES[T.FSM_COMMAND],
                  T.FSM_STATE: T.MSG_TYPES[T.FSM_STATE]}
        topics.update({T.centroid_topic(c): T.CENTROID_TYPE for c in p['replace']})
        sc = p['scenario']
        self.writer = B.BagWriter(bag_path, topics, scenario_yaml=sc.to_yaml(), seed=sc.seed, time_mode='lockstep')
        self.lock = threading.Lock()
        self.pubs = {t: self.node.create_publisher(Centroid, t, Q.qos_for(t, q))
                     for t in (T.centroid_topic(c) for c in p['replace'])}
        self.pubs[T.LOCKSTEP_ACK] = self.node.create_publisher(StepAck, T.LOCKSTEP_ACK, Q.qos_for(T.LOCKSTEP_ACK, q))
        self.clock_pub = self.node.create_publisher(Clock, T.CLOCK, Q.qos_for(T.CLOCK, q))
        self.cmd = {}
        self.est = {}
        self.completed = 0
        self.next_step = 0
        self.subs = [
            self.node.create_subscription(Estimate, T.ESTIMATE, self._on_estimate, Q.qos_for(T.ESTIMATE, q)),
            self.node.create_subscription(FsmCommand, T.FSM_COMMAND, self._on_cmd, Q.qos_for(T.FSM_COMMAND, q)),
            self.node.create_subscription(FsmState, T.FSM_STATE, self._on_state, Q.qos_for(T.FSM_STATE, q)),
        ]
        self.connect_timeout_s = connect_timeout_s
        self.done = threading.Event()
        self.t_start = None

    def _rec(self, topic, msg, k=None):
        with self.lock:
            self.writer.write(topic, TB.stamp_ns(msg.header.stamp), bytes(self._ser(msg)))

    def _on_estimate(self, msg) -> None:
        self._rec(self.T.ESTIMATE, msg)
        self.est[int(msg.step)] = True

    def _on_cmd(self, msg) -> None:
        self._rec(self.T.FSM_COMMAND, msg)
        self.cmd[int(msg.step)] = (msg.tip_rad, msg.tilt_rad)

    def _on_state(self, msg) -> None:
        self._rec(self.T.FSM_STATE, msg)
        self.completed = max(self.completed, int(msg.step))
        self._pump()
        if self.completed >= self.K:
            self.done.set()

    def _publish_raw(self, topic, raw, stamp_ns):
        self.pubs[topic].publish(raw)
        with self.lock:
            self.writer.write(topic, stamp_ns, raw)

    def _pump(self) -> None:
        T = self.T
        while self.next_step < self.K and self.next_step <= self.completed + T.RUN_AHEAD_STEPS:
            k = self.next_step
            ns = TB.ns_from_s(k * self.dt)
            c = self._Clock(clock=TB.stamp_from_ns(ns, self._Time))
            self.clock_pub.publish(c)
            with self.lock:
                self.writer.write(T.CLOCK, ns, bytes(self._ser(c)))
            for topic, raw in self.p['steps'][k]:
                self._publish_raw(topic, raw, ns)
            self.next_step += 1

    def connected(self) -> list[str]:
        """What is still unmatched ([] when the units are connected)."""
        T = self.T
        miss = []
        inputs = self.p['scenario'].nodes['estimator']['inputs']
        for c in inputs:
            if self.pubs[T.centroid_topic(c)].get_subscription_count() < 1:
                miss.append(f'{T.centroid_topic(c)} has no subscriber')
        if self.pubs[T.LOCKSTEP_ACK].get_subscription_count() < 1:
            miss.append('ack has no subscriber')
        for s in self.subs:
            if s.get_publisher_count() < 1:
                miss.append(f'{s.topic_name} has no publisher')
        n = self.node.count_subscribers(T.ESTIMATE)
        if n < 2:
            miss.append(f'{T.ESTIMATE}: {n}/2 subscribers (controller + driver)')
        return miss

    def run(self, timeout_s: float, procs) -> dict:
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=self.ctx)
        ex.add_node(self.node)
        t0 = time.monotonic()
        try:
            while True:
                ex.spin_once(timeout_sec=0.05)
                miss = self.connected()
                if not miss:
                    break
                dead = [p.name for p in procs if p.poll() is not None]
                if dead:
                    raise HilError(f'unit(s) {dead} exited before connecting (see logs/)')
                if time.monotonic() - t0 > self.connect_timeout_s:
                    raise HilError('units not connected: ' + '; '.join(miss))
            t_conn = time.monotonic() - t0
            self.t_start = time.monotonic()
            self._pump()
            while not self.done.is_set():
                ex.spin_once(timeout_sec=0.05)
                dead = [p.name for p in procs if p.poll() is not None]
                if dead:
                    raise HilError(f'unit(s) {dead} exited during the run at step {self.completed}')
                if time.monotonic() - t0 > timeout_s:
                    raise HilError(f'run did not finish within {timeout_s:.0f} s (step {self.completed}/{self.K})')
            # the last FsmCommands and Estimates may trail the last FsmState (other readers, other callbacks)
            deadline = time.monotonic() + 5.0
            while (_steps_of(self.cmd) < self.K or _steps_of(self.est) < self.K) and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            return {'connect_s': t_conn, 'run_wall_s': time.monotonic() - self.t_start}
        finally:
            ex.remove_node(self.node)

    def close(self) -> None:
        import rclpy
        with self.lock:
            self.writer.close()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def run_hil(bag_path, *, replace, estimator=None, out_dir, tolerance_rad=0.0, timeout_s=None, progress=True,
            domain_id=None) -> dict:
    """Run the units under test on a recorded run; returns the report (also ``<out>/report.json``)."""
    from .. import graph as L
    p = plan(bag_path, replace, estimator)
    sc = p['scenario']
    try:
        out = L.prepare_run_dir(out_dir, sc)
    except FileExistsError as exc:
        raise ReplayError(str(exc)) from None
    note = {'command': 'fgs hil', 'scenario': sc.name, 'run_dir': str(out)}
    try:  # claimed until every unit has exited; the units die with this process (graph.processes.spawn)
        lease = L.lease_domain(claim=note) if domain_id is None else L.claim_domain(domain_id, info=note)
    except L.DomainBusy as exc:
        raise HilError(str(exc)) from None
    domain_id = lease.domain_id
    if timeout_s is None:
        timeout_s = 120.0 + 2.0 * p['K'] * sc.dt_s
    procs = []
    driver = None
    info = {}
    error = None
    try:
        L.start_nodes([L.NodeSpec(u, u, sc.ros_parameters(u)) for u in UNITS], out,
                      time_mode='lockstep', env=L.ros_env(domain_id), echo=progress, started=procs, lease=lease)
        driver = _Driver(p, domain_id, out / 'bag')
        if progress:
            print(f'fgs hil: {p["bag"].path} -> {out}: {p["K"]} steps, replacing {",".join(p["replace"])}, '
                  f'estimator {sc.nodes["estimator"]["mode"]}', file=sys.stderr, flush=True)
        info = driver.run(timeout_s, procs)
    except HilError as exc:
        error = str(exc)
    finally:
        L.stop(procs)
        for pr in procs:
            pr.close()
        if driver is not None:
            driver.close()
        lease.release()
    new = np.array([driver.cmd[k] for k in range(_steps_of(driver.cmd))], float).reshape(-1, 2) if driver else np.zeros((0, 2))
    comparison = compare(p['recorded_cmd'], new, sc.dt_s, tolerance_rad)
    report = {'ok': error is None and comparison['steps_new'] >= p['K'], 'error': error,
              'recorded_bag': str(p['bag'].path), 'new_bag': str(out / 'bag'), 'replaced': p['replace'],
              'estimator': sc.nodes['estimator']['mode'], 'steps': p['K'], 'domain_id': domain_id,
              **info, 'comparison': comparison}
    from ..bag.files import atomic_write_text
    atomic_write_text(out / 'report.json', json.dumps(report, indent=2))
    if error is not None:
        raise HilError(error)
    return report
