"""``fgs hil``'s driver: the in-process node that plays the plan to the units under test and records their output.

Lockstep (:class:`_Driver`): ``/clock`` = t_k, then the step's messages, at most ``RUN_AHEAD_STEPS``
ahead of the controller's FsmState (like the coordinator). Realtime (:class:`_RealtimeDriver`): the
step's messages at ``epoch + k dt`` on the wall clock, stamps re-based to the new epoch.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

from .. import bag as B
from ..core import timebase as TB
from .hilcompare import _lag_stats
from .hilplan import _steps_of


class HilError(RuntimeError):
    """The HIL run failed (units did not start, timed out); the message says why."""


class _Driver:
    """The in-process lockstep driver node (own rclpy context on the run's domain)."""

    time_mode = 'lockstep'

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
        q = self.time_mode
        topics = {T.CLOCK: T.MSG_TYPES[T.CLOCK], T.LOCKSTEP_ACK: T.MSG_TYPES[T.LOCKSTEP_ACK],
                  T.ESTIMATE: T.MSG_TYPES[T.ESTIMATE], T.FSM_COMMAND: T.MSG_TYPES[T.FSM_COMMAND],
                  T.FSM_STATE: T.MSG_TYPES[T.FSM_STATE]}
        topics.update({T.centroid_topic(c): T.CENTROID_TYPE for c in p['replace']})
        sc = p['scenario']
        self.writer = B.BagWriter(bag_path, topics, scenario_yaml=sc.to_yaml(), seed=sc.seed, time_mode=q)
        self.lock = threading.Lock()
        self.pubs = {t: self.node.create_publisher(Centroid, t, Q.qos_for(t, q))
                     for t in (T.centroid_topic(c) for c in p['replace'])}
        self.pubs[T.LOCKSTEP_ACK] = self.node.create_publisher(StepAck, T.LOCKSTEP_ACK, Q.qos_for(T.LOCKSTEP_ACK, q))
        self.clock_pub = self.node.create_publisher(Clock, T.CLOCK, Q.qos_for(T.CLOCK, q))
        self.cmd = {}
        self.est = {}
        self.fsm = {0: (0.0, 0.0)}   # the FSM starts at rest (the engine's initial state)
        self.completed = 0
        self.next_step = 0
        from ..blocks import step_topic_subscription   # lockstep: the units' blocks (topics.STEP_TOPICS)
        self.subs = [step_topic_subscription(self.node, ty, topic, cb, q) for ty, topic, cb in (
            (Estimate, T.ESTIMATE, self._on_estimate), (FsmCommand, T.FSM_COMMAND, self._on_cmd),
            (FsmState, T.FSM_STATE, self._on_state))]
        self.connect_timeout_s = connect_timeout_s
        self.done = threading.Event()
        self.t_start = None
        self.cmd_recv_s = {}

    def _rec(self, topic, msg, k=None):
        t_ns = TB.stamp_ns(msg.header.stamp) if self.time_mode == 'lockstep' else time.time_ns()  # receive time
        with self.lock:
            self.writer.write(topic, t_ns, bytes(self._ser(msg)))

    def _on_estimate(self, msg) -> None:
        self._rec(self.T.ESTIMATE, msg)
        self.est[int(msg.step)] = True

    def _on_cmd(self, msg) -> None:
        self._rec(self.T.FSM_COMMAND, msg)
        self.cmd[int(msg.step)] = (msg.tip_rad, msg.tilt_rad)
        self.cmd_recv_s[int(msg.step)] = time.monotonic()

    def _on_state(self, msg) -> None:
        self._rec(self.T.FSM_STATE, msg)
        self.fsm[int(msg.step)] = (msg.tip_rad, msg.tilt_rad)   # FsmState(k): the angles applied at step k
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
        est = T.wire_topic(T.ESTIMATE, self.time_mode)
        n = self.node.count_subscribers(est)
        if n < 2:
            miss.append(f'{est}: {n}/2 subscribers (controller + driver)')
        return miss

    def _connect(self, ex, procs, t0: float) -> float:
        """Spin until the units are matched (:meth:`connected`); the time it took [s]."""
        while True:
            ex.spin_once(timeout_sec=0.05)
            miss = self.connected()
            if not miss:
                return time.monotonic() - t0
            dead = [p.name for p in procs if p.poll() is not None]
            if dead:
                raise HilError(f'unit(s) {dead} exited before connecting (see logs/)')
            if time.monotonic() - t0 > self.connect_timeout_s:
                raise HilError('units not connected: ' + '; '.join(miss))

    def _check_running(self, procs, t0: float, timeout_s: float) -> None:
        """Raise :class:`HilError` if a unit died or the run is past ``timeout_s``."""
        dead = [p.name for p in procs if p.poll() is not None]
        if dead:
            raise HilError(f'unit(s) {dead} exited during the run at step {self.completed}')
        if time.monotonic() - t0 > timeout_s:
            raise HilError(f'run did not finish within {timeout_s:.0f} s (step {self.completed}/{self.K})')

    def run(self, timeout_s: float, procs) -> dict:
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=self.ctx)
        ex.add_node(self.node)
        t0 = time.monotonic()
        try:
            t_conn = self._connect(ex, procs, t0)
            self.t_start = time.monotonic()
            self._pump()
            while not self.done.is_set():
                ex.spin_once(timeout_sec=0.05)
                self._check_running(procs, t0, timeout_s)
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


class _RealtimeDriver(_Driver):
    """The realtime driver: the plan's messages of step k at ``epoch + k dt`` on the wall clock
    (absolute deadlines, from a thread), stamps re-based to the new epoch; the executor spins in
    :meth:`run`'s thread and records what the units publish with its receive time."""

    time_mode = 'realtime'
    START_DELAY_S = 0.5        # [s] t0 is this long after the start message (the coordinator's REALTIME_START_DELAY_S)
    CLOCK_EVERY_STEPS = 10     # /clock: the wall time every 10 steps (0.1 s at 100 Hz), as the coordinator

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        from rclpy.serialization import deserialize_message
        from fgs_msgs.msg import Centroid, StepAck
        self._deser, self._types = deserialize_message, {self.T.LOCKSTEP_ACK: StepAck}
        self._types.update({self.T.centroid_topic(c): Centroid for c in self.p['replace']})
        self.sent_s = {}       # step -> monotonic send time of its centroids
        self.late_s = []       # the driver's lateness against its deadlines (the machine's floor)
        self.epoch = None

    def _rebased(self, topic, raw):
        m = self._deser(raw, self._types[topic])
        m.header.stamp = TB.stamp_from_s(self.epoch + TB.stamp_s(m.header.stamp), self._Time)
        if hasattr(m, 'exposure_start'):
            m.exposure_start = TB.stamp_from_s(self.epoch + TB.stamp_s(m.exposure_start), self._Time)
        return m

    def _play(self) -> None:
        T = self.T
        for k in range(self.K):
            deadline = self.epoch + k * self.dt
            while not self.done.is_set():
                left = deadline - time.time()
                if left <= 0:
                    break
                time.sleep(min(left, 0.05))
            if self.done.is_set():
                return
            self.late_s.append(time.time() - deadline)
            if k % self.CLOCK_EVERY_STEPS == 0 and k:
                self.clock_pub.publish(self._Clock(clock=TB.stamp_from_s(time.time(), self._Time)))
            msgs = [(topic, self._rebased(topic, raw)) for topic, raw in self.p['steps'][k]]
            self.sent_s[k] = time.monotonic()
            for topic, m in msgs:
                raw = bytes(self._ser(m))
                self.pubs[topic].publish(raw)
                with self.lock:
                    self.writer.write(topic, time.time_ns(), raw)

    def _on_state(self, msg) -> None:
        self._rec(self.T.FSM_STATE, msg)
        self.fsm[int(msg.step)] = (msg.tip_rad, msg.tilt_rad)
        self.completed = max(self.completed, int(msg.step))
        if self.completed >= self.K:
            self.done.set()

    def run(self, timeout_s: float, procs) -> dict:
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=self.ctx)
        ex.add_node(self.node)
        t0 = time.monotonic()
        player = None
        try:
            t_conn = self._connect(ex, procs, t0)
            self.epoch = time.time() + self.START_DELAY_S
            c = self._Clock(clock=TB.stamp_from_s(self.epoch, self._Time))
            self.clock_pub.publish(c)
            with self.lock:
                self.writer.write(self.T.CLOCK, time.time_ns(), bytes(self._ser(c)))
            self.t_start = time.monotonic() + self.START_DELAY_S
            player = threading.Thread(target=self._play, name='hil-player', daemon=True)
            player.start()
            end = self.t_start + self.K * self.dt + 2.0   # the last commands may trail the last step a little
            while time.monotonic() < end and not (self.done.is_set() and _steps_of(self.cmd) >= self.K):
                ex.spin_once(timeout_sec=0.02)
                self._check_running(procs, t0, timeout_s)
            return {'connect_s': t_conn, 'run_wall_s': time.monotonic() - self.t_start}
        finally:
            self.done.set()
            if player is not None:
                player.join(5.0)
            ex.remove_node(self.node)

    def latency(self) -> dict:
        """Centroid -> command: send time of step k's messages to the receive time of FsmCommand(k), over
        the steps that carried a centroid; and the floor: the driver's own lateness against its deadlines."""
        T = self.T
        with_centroids = {k for k, msgs in enumerate(self.p['steps']) if any(t != T.LOCKSTEP_ACK for t, _ in msgs)}
        lat = [self.cmd_recv_s[k] - self.sent_s[k] for k in sorted(with_centroids)
               if k in self.cmd_recv_s and k in self.sent_s]
        return {'centroid_to_command': _lag_stats(lat), 'floor_driver_lateness': _lag_stats(self.late_s)}
