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

``time_mode='realtime'`` (``fgs hil --time-mode realtime``): the units run in
realtime and the driver publishes the same per-step messages on the wall clock,
at ``epoch + k dt`` (absolute deadlines), the centroids' stamps re-based to the
new epoch (``/clock`` carries the epoch first, then the wall time at 10 Hz, as
the coordinator does). Timing now matters, so the comparison is statistical
(:func:`realtime_comparison`): rms difference per axis, the lag of the new
commands by cross-correlation, and σ̄_sci re-evaluated through the plant model
on the recorded attitude and the new FSM angles; and the loop's latency, the
driver's send time of a step's centroids to its receive time of that step's
FsmCommand, beside the floor measured in the same run: the driver's own
lateness against its deadlines.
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


def _lag_stats(lags_s) -> dict:
    from ..evaluate.timing import lag_stats
    return lag_stats(lags_s)


def realtime_comparison(p, new_cmd: np.ndarray, new_fsm: np.ndarray, *, max_lag_steps: int = 50) -> dict:
    """How the realtime run's commands compare with the recorded ones (steps present in both).

    Parameters
    ----------
    p : dict
        :func:`plan`'s result (recorded commands, the recorded bag, the scenario).
    new_cmd, new_fsm : ndarray, shape (K', 2)
        The new FsmCommand [tip, tilt] and FsmState angles per step [rad] (NaN where a step is missing).
    max_lag_steps : int
        Keyword only: the cross-correlation looks for the lag within ± this many steps.

    Returns
    -------
    dict
        ``axes``: ``{tip|tilt: {rms_diff_rad, recorded_rms_rad, lag_steps, lag_s, correlation}}``
        (``lag_steps`` > 0: the new commands trail the recorded ones); ``sigma_sci_arcsec``: the new
        FSM angles with the recorded attitude through the plant model; ``recorded_sigma_sci_arcsec``:
        the recorded run's, the same way; ``steps_compared``.
    """
    from ..core.metrics import sigma_sci
    from ..core.model import scenario_plant_model
    rec = p['recorded_cmd']
    n = min(len(rec), len(new_cmd))
    ok = np.all(np.isfinite(new_cmd[:n]), axis=1)
    out = {'steps_compared': int(ok.sum()), 'steps_recorded': len(rec), 'axes': {}}
    for j, ax in enumerate(('tip', 'tilt')):
        a, b = rec[:n, j][ok], new_cmd[:n, j][ok]
        d = b - a
        a0, b0 = a - a.mean(), b - b.mean()
        best, corr = 0, -np.inf
        for lag in range(-max_lag_steps, max_lag_steps + 1):
            x, y = (a0[:len(a0) - lag], b0[lag:]) if lag >= 0 else (a0[-lag:], b0[:len(b0) + lag])
            den = np.sqrt((x ** 2).sum() * (y ** 2).sum())
            c = float((x * y).sum() / den) if den > 0 else 0.0
            if c > corr:
                best, corr = lag, c
        out['axes'][ax] = {'rms_diff_rad': float(np.sqrt(np.mean(d ** 2))) if d.size else 0.0,
                           'recorded_rms_rad': float(np.sqrt(np.mean(a0 ** 2))) if a.size else 0.0,
                           'lag_steps': int(best), 'lag_s': best * p['scenario'].dt_s, 'correlation': corr}
    data = B.read_bag(p['bag'].path)
    plant = scenario_plant_model(p['scenario'])
    att = data.attitude_rad[:n]
    okf = np.all(np.isfinite(new_fsm[:n]), axis=1) & np.isfinite(att).all(axis=1)

    def sig(fsm):
        disp = plant.science_truth_mm(att[okf], fsm[okf, 0], fsm[okf, 1])
        return float(sigma_sci(disp, plant.plate_scale_arcsec_per_mm))
    out['sigma_sci_arcsec'] = sig(new_fsm[:n])
    out['recorded_sigma_sci_arcsec'] = sig(data.truth_fsm_rad[:n])
    return out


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


def run_hil(bag_path, *, replace, estimator=None, out_dir, tolerance_rad=0.0, timeout_s=None, progress=True,
            domain_id=None, time_mode='lockstep', external=False) -> dict:
    """Run the units under test on a recorded run; returns the report (also ``<out>/report.json``).

    ``time_mode`` (keyword only): ``lockstep`` (exact: the commands are compared step for step with
    ``tolerance_rad``) or ``realtime`` (the units on the wall clock; the report adds
    ``realtime`` = :func:`realtime_comparison` and the latency beside the floor). ``external``
    (keyword only; ``fgs hil --external``): start no units; the device under test, started by the
    user on the domain (``domain_id`` then required) with the run's parameters (written to
    ``<out>/params/``), is what the driver plays to and records."""
    from .. import graph as L
    if time_mode not in ('lockstep', 'realtime'):
        raise ReplayError(f'--time-mode: expected lockstep or realtime, got {time_mode!r}')
    if external and domain_id is None:
        raise ReplayError('--external: give --domain-id, the domain the units under test are on')
    p = plan(bag_path, replace, estimator)
    if time_mode == 'realtime':
        p['scenario'] = p['scenario'].with_overrides(time_mode='realtime')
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
        specs = [L.NodeSpec(u, u, sc.ros_parameters(u)) for u in UNITS]
        if external:   # the user's device under test: its parameters are written, nothing is started
            for spec in specs:
                L.write_params(out, spec, time_mode=time_mode)
            if progress:
                print(f'fgs hil: waiting for the units under test on ROS domain {domain_id} (parameters in '
                      f'{out / "params"})', file=sys.stderr, flush=True)
        else:
            L.start_nodes(specs, out, time_mode=time_mode, env=L.ros_env(domain_id), echo=progress, started=procs,
                          lease=lease)
        driver = (_RealtimeDriver if time_mode == 'realtime' else _Driver)(p, domain_id, out / 'bag')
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
              'time_mode': time_mode, 'external': bool(external), **info, 'comparison': comparison}
    if time_mode == 'realtime' and driver is not None:
        def series(d):
            return np.array([d.get(k, (np.nan, np.nan)) for k in range(p['K'])], float).reshape(-1, 2)
        steps_missing = [k for k in range(p['K']) if k not in driver.cmd]
        report['ok'] = error is None and len(steps_missing) <= 0.01 * p['K']   # realtime: a few may be skipped
        report['realtime'] = {**realtime_comparison(p, series(driver.cmd), series(driver.fsm)), **driver.latency(),
                              'steps_without_command': len(steps_missing)}
    from ..bag.files import atomic_write_text
    atomic_write_text(out / 'report.json', json.dumps(report, indent=2))
    if error is not None:
        raise HilError(error)
    return report
