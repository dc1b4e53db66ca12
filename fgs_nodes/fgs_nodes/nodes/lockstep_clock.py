"""lockstep_clock: the run's coordinator (publishes /clock and /fgs/scenario).

0. Refuses a domain that already carries another FGS graph: started alone with
   ``$FGS_DOMAIN_PROBE_S`` set (``fgs run --share-domain``), it watches the
   domain that long for any FGS publisher but its own, then prints
   ``DOMAIN_CLEAR`` (the launcher starts the other nodes after it); and while it
   waits for the graph (1.), more publishers on a topic than one run has (two
   /clock, two /fgs/scenario, ...) mean another graph. Either way it reads the
   other run's /fgs/scenario (transient local) for its name, prints
   ``GRAPH_CONFLICT {json}`` and exits with ``CONFLICT_EXIT`` (4), having
   published nothing.
1. Waits until the graph is connected: every FGS topic has its publishers and
   subscribers (counted in the ROS graph, and matched to this node's own
   endpoints) — time does not start before; realtime also until every node
   reported its own endpoints matched (/fgs/graph/matched,
   :func:`unmatched_endpoints`): seeing an endpoint in the graph is not being
   matched with it; a volatile sample sent before that is lost, and a reliable
   one waits for the writer's next heartbeat (Fast DDS: every 3 s).
2. Publishes the resolved scenario on /fgs/scenario (transient-local).
3. lockstep: publishes /clock = t_0, then advances /clock to t_{k+1} only when
   step k is complete and recorded: with a recorder, by its progress alone
   (/fgs/recorder/progress, every RECORDER_ACK_EVERY steps; the nodes work up to
   RUN_AHEAD_STEPS past the last tick meanwhile), without one by the
   controller's FsmState(step=k+1); it ticks every
   CLOCK_EVERY_STEPS steps (topics.clock_ticks), t_K marks the end.
   realtime: publishes one /clock message carrying the wall-clock start time
   t0 (the start signal; nodes run on the wall clock), then waits for the
   run's duration.
4. Liveness: every other node sends a heartbeat on /fgs/graph/alive (:meth:`FgsNode._start_alive`, steady
   clock). lockstep: no step progress for the scenario's liveness bound (``Scenario.liveness_bound_s``)
   ends the run: ``GRAPH_STALLED {json}`` names the nodes silent meanwhile and what each last did, and the
   coordinator exits with ``STALL_EXIT`` (5). realtime: a node silent past the bound is reported on
   /diagnostics (ERROR, status ``lockstep_clock/liveness``, ``hardware_id`` the node) and, unless the
   scenario's ``on_silent_node`` is ``continue``, ends the run the same way.
Prints ``PROGRESS``/``CLOCK_DONE`` lines (JSON) for the launcher.
"""
from __future__ import annotations

import json
import os
import sys
import time

import yaml

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.duration import Duration
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from fgs_msgs.msg import FsmState, StepAck

from .. import topics as T
from .base import FgsNode
from .messages import to_time
from .signals import signalled, watch_signals
from .spin import exit_process, init_ros, spin_node

REALTIME_START_DELAY_S = 0.5
REALTIME_CLOCK_PERIOD_S = 0.1  # [s] realtime: /clock carries the wall time from t0 on at 10 Hz (the first
#                                message, t0 itself, is the start signal the nodes take their epoch from)
CONFLICT_EXIT = 4            # = graph.supervise.CONFLICT_EXIT
STALL_EXIT = 5               # = graph.supervise.STALL_EXIT: a node fell silent (GRAPH_STALLED)
LIVENESS_CHECK_S = 0.25      # [s] how often the heartbeats and the progress are looked at (steady clock)
START_GRACE_S = 20.0         # [s] lockstep: a node's first heartbeat may come this long (+ the bound) after the start
PROBE_ENV = 'FGS_DOMAIN_PROBE_S'
NAME_WAIT_S = 10.0           # [s] how long a conflict waits for the other run's /fgs/scenario (to name it):
#                              discovery of a busy graph took up to 2.1 s on 2 cores, longer under a full test run;
#                              only a refused run waits


def paced_by_recorder(*, lockstep: bool, recorder: bool) -> bool:
    """Whether the coordinator paces /clock by the recorder's progress alone (lockstep with a recorder: the
    recorder has every step's messages only after the step is complete) rather than by the controller's
    FsmState (no recorder, or realtime, where a run ends when the loop has made its steps)."""
    return bool(lockstep and recorder)


def expected_endpoints(cameras, inputs, *, recorder: bool = True, gyro: bool = False, kalman: bool = False,
                       kalman_gyro: bool = False, lockstep: bool = True, viewer: bool = False,
                       roll: bool = False) -> dict[str, tuple[int, int]]:
    """``{topic: (min publishers, min subscribers)}`` of the connected graph (the recorder, which
    subscribes to every recorded topic and publishes its progress, included unless ``recorder`` is false); in
    lockstep a per-step topic is counted on its block topic, where its messages travel (``topics.wire_topic``).

    ``gyro``: the graph has a gyro node (it publishes /fgs/gyro/rate and takes /clock); ``kalman``: the
    estimator is a Kalman filter (it also takes /fgs/fsm/state) and ``kalman_gyro`` a gyro-aided one (it
    takes /fgs/gyro/rate); ``lockstep``: the time mode (the coordinator takes the recorder's progress or the
    FsmState, :func:`paced_by_recorder`); ``viewer``: the graph has a Foxglove bridge (``topics.VIEWER_NODE``), one
    more subscriber of each topic it serves (``topics.viewed_topics``, but /fgs/scenario); ``roll``: the graph has
    a roll actuator (it takes the Estimate, publishes /fgs/roll/command and /fgs/roll/state, which the plant takes,
    and /diagnostics)."""
    C, r, g, kf, ra = len(cameras), int(bool(recorder)), int(bool(gyro)), int(bool(kalman)), int(bool(roll))
    by_rec = int(paced_by_recorder(lockstep=lockstep, recorder=recorder))
    e = {
        T.ATTITUDE: (1, 1 + r), T.PLANT_TRUTH: (1, C + r), T.ESTIMATE: (1, 1 + ra + r), T.FSM_COMMAND: (1, r),
        T.FSM_STATE: (1, 1 + (1 - by_rec) + kf + r), T.LOCKSTEP_ACK: (C, 1 + r), T.CLOCK: (1, C + 2 + g + r),
        T.SCENARIO: (1, r), T.DIAGNOSTICS: (len(T.diagnostic_nodes(cameras, roll=roll)), r),
    }
    if roll:
        e[T.ROLL_COMMAND], e[T.ROLL_STATE] = (1, r), (1, 1 + r)
    if by_rec:
        e[T.RECORDER_PROGRESS] = (1, 1)
    for c in cameras:
        e[T.centroid_topic(c)] = (1, r + (1 if c in inputs else 0))
    if gyro:
        e[T.GYRO] = (1, r + int(bool(kalman_gyro)))
    if lockstep:   # the cameras read their truth from topics.CAMERA_TRUTH, the PlantTruth is the recorder's
        e[T.PLANT_TRUTH], e[T.CAMERA_TRUTH] = (1, r), (1, C)
    if viewer:
        for topic in T.viewed_topics(cameras, roll=roll):
            if topic != T.SCENARIO:
                e[topic] = (e[topic][0], e[topic][1] + 1)
    mode = 'lockstep' if lockstep else 'realtime'
    return {T.wire_topic(topic, mode): n for topic, n in e.items()}   # lockstep: the per-step topics' blocks


def scenario_endpoints(sc, *, recorder: bool = True, viewer: bool = False) -> dict[str, tuple[int, int]]:
    """:func:`expected_endpoints` of a run of scenario ``sc``."""
    est = sc.nodes['estimator']
    kalman = est['mode'] == 'kalman'
    gyro = 'gyro' in sc.nodes
    return expected_endpoints(sc.cameras, est['inputs'], recorder=recorder, gyro=gyro, kalman=kalman,
                              kalman_gyro=kalman and gyro and est['gyro_aided'], lockstep=sc.time_mode == 'lockstep',
                              viewer=viewer, roll='roll_actuator' in sc.nodes)


def silent_nodes(last_heard: dict, nodes, now: float, since: float, min_silent_s: float) -> dict[str, float]:
    """``{node: seconds silent}`` of each of ``nodes`` not heard for more than ``min_silent_s`` [s]:
    ``last_heard[node]`` the ``time.monotonic()`` of its last heartbeat, a node never heard counted from
    ``since`` (the run's start)."""
    ages = {n: now - max(last_heard.get(n, since), since) for n in sorted(nodes)}
    return {n: a for n, a in ages.items() if a > min_silent_s}


def unmatched_endpoints(reports: dict, expected: dict, nodes) -> list[str]:
    """What keeps a realtime graph from starting: each of ``nodes`` must have reported (``reports[node]``, a
    node's :meth:`FgsNode.matched_counts`) every publisher on an FGS topic matched with at least that topic's
    subscribers in ``expected`` (:func:`expected_endpoints`) and every subscription with at least its
    publishers. Returns one line per shortfall (empty: connected); topics not in ``expected`` are not checked."""
    out = []
    for node in sorted(nodes):
        r = reports.get(node)
        if r is None:
            out.append(f'{node}: no endpoint report yet')
            continue
        for kind, idx, what in (('pubs', 1, 'subscribers'), ('subs', 0, 'publishers')):
            for topic, n in sorted(r.get(kind, {}).items()):
                if topic in expected and n < expected[topic][idx]:
                    out.append(f'{node}: {topic} matched with {n}/{expected[topic][idx]} {what}')
    return out


class LockstepClock(FgsNode):
    node_type = 'lockstep_clock'
    reports_matched = False   # it is the one the reports go to

    def __init__(self):
        super().__init__('lockstep_clock')
        sc = self.load_run_scenario()
        self.dt = sc.dt_s
        self.duration = sc.duration_s
        self.connect_timeout = self.p['connect_timeout_s']
        self.K = sc.n_steps
        self.recorder = self.p['expect_recorder']
        self.viewer = self.p['expect_viewer']
        self.max_speed = self.p['max_sim_s_per_wall_s'] if self.lockstep else 0.0   # 0: as fast as it goes
        self.expected = scenario_endpoints(sc, recorder=self.recorder, viewer=self.viewer)
        if not self.lockstep:   # this node reports silent nodes on /diagnostics
            npub, nsub = self.expected[T.DIAGNOSTICS]
            self.expected[T.DIAGNOSTICS] = (npub + 1, nsub)
        self.bound_s = sc.liveness_bound_s
        self.on_silent = sc.on_silent_node
        q = self.time_mode
        self.clock_pub = self.topic_publisher(Clock, T.CLOCK)
        self.scenario_pub = self.topic_publisher(String, T.SCENARIO)
        # what says a step is done: lockstep with a recorder, its progress alone (it has a step's every message
        # only once the step is complete; one message per RECORDER_ACK_EVERY steps instead of C acks and an
        # FsmState per step); otherwise the controller's FsmState
        if paced_by_recorder(lockstep=self.lockstep, recorder=self.recorder):
            self.own_sub = (T.RECORDER_PROGRESS,
                            self.topic_subscription(StepAck, T.RECORDER_PROGRESS, self.on_progress))
        else:
            self.own_sub = (T.wire_topic(T.FSM_STATE, self.time_mode),
                            self.topic_subscription(FsmState, T.FSM_STATE, self.on_fsm))
        # realtime: the sensor topics are volatile, so time starts only once every node's endpoints are matched
        # (each node reports its own counts; the ROS graph seen from here says only that the endpoints exist)
        self.graph_nodes = {*sc.node_types, *(('recorder',) if self.recorder else ()),
                            *((T.VIEWER_NODE,) if self.viewer else ())}
        self.live_nodes = self.graph_nodes - {T.VIEWER_NODE}   # liveness: an observer's silence never stops a run
        self.matched = {}
        self.t_counted = None
        if not self.lockstep:
            self.matched_sub = self.topic_subscription(String, T.GRAPH_MATCHED, self.on_matched)
            from diagnostic_msgs.msg import DiagnosticArray
            self.diag_pub = self.topic_publisher(DiagnosticArray, T.DIAGNOSTICS)
        self.heard: dict[str, float] = {}    # node -> time.monotonic() of its last heartbeat
        self.last_did: dict[str, dict] = {}  # node -> its last heartbeat
        self.reported: set[str] = set()      # realtime: the silent nodes already reported
        self.alive_sub = self.topic_subscription(String, T.GRAPH_ALIVE, self.on_alive)
        self.completed = 0
        self.recorded = 0 if self.recorder else self.K  # no recorder: nothing paces the clock but the loop
        self.clock_step = -1
        self.started = None
        self.done = Future()
        self.t_create = time.monotonic()
        self.next_report = 0.1
        self.probe_until = self.t_create + float(os.environ.get(PROBE_ENV) or 0.0)
        self.probing = self.probe_until > self.t_create
        self.conflict = None
        self.wait_timer = self.create_timer(0.05, self.check_graph)

    def describe(self) -> str:
        return (f'run coordinator, {self.K} steps of {self.dt:g} s'
                + (f', /clock every {T.CLOCK_EVERY_STEPS} steps' if self.lockstep else ', wall clock'))

    # ------------------------------------------------------------ another graph on the domain?

    def foreign_publishers(self) -> list[str]:
        """FGS topics with publishers that are not this run's: while probing alone, any but our own
        /clock, /fgs/scenario and (realtime: the silent nodes' reports) /diagnostics; later, more than one run
        has (``expected_endpoints``)."""
        out = []
        mine = {T.CLOCK, T.SCENARIO} | (set() if self.lockstep else {T.DIAGNOSTICS})
        for topic, (npub, _) in self.expected.items():
            own = 1 if topic in mine else 0
            n = self.count_publishers(T.wire(topic))
            if n > (own if self.probing else npub):
                out.append(topic)
        return sorted(out, key=lambda t: (t not in (T.CLOCK, T.SCENARIO), t))

    def start_conflict(self, foreign: list[str]) -> None:
        """Another graph: stop waiting for ours, read its /fgs/scenario (transient local), then report."""
        self.wait_timer.cancel()
        mine = {self.get_name()}
        ns = self.get_namespace()
        nodes = sorted({n for n, n_ns in self.get_node_names_and_namespaces() if n_ns == ns}
                       - (mine if self.probing else set()))
        more = f' (+{len(foreign) - 2} more topics)' if len(foreign) > 2 else ''
        self.conflict = {'reason': 'other publishers on ' + ', '.join(foreign[:2]) + more, 'nodes': nodes,
                         'phase': 'probe' if self.probing else 'connect', 'scenario': None,
                         'wait_s': time.monotonic() - self.t_create}
        self.other_scenario = self.topic_subscription(String, T.SCENARIO, self.on_other_scenario)
        self.conflict_t = time.monotonic()
        self.conflict_timer = self.create_timer(0.05, self.report_conflict)

    def on_other_scenario(self, msg: String) -> None:
        """Only the other graph's: ours is published after the graph connected, never with a conflict."""
        try:
            sc = (yaml.safe_load(msg.data) or {}).get('scenario') or {}
        except yaml.YAMLError:
            sc = {}
        self.conflict.update(scenario=sc.get('name') or '?', seed=sc.get('seed'), time_mode=sc.get('time_mode'))
        self.report_conflict()

    def report_conflict(self) -> None:
        if self.done.done() or (self.conflict['scenario'] is None and time.monotonic() - self.conflict_t < NAME_WAIT_S):
            return
        self.conflict_timer.cancel()
        print('GRAPH_CONFLICT ' + json.dumps(self.conflict), flush=True)
        self.get_logger().error(f"domain already carries another FGS graph (run {self.conflict['scenario']}, "
                                f"{self.conflict['reason']}): refusing to start")
        self.done.set_result(CONFLICT_EXIT)

    # ------------------------------------------------------------ the run

    def check_graph(self) -> None:
        foreign = self.foreign_publishers()
        if foreign:
            self.start_conflict(foreign)
            return
        if self.probing:
            if time.monotonic() < self.probe_until:
                return
            self.probing = False
            print('DOMAIN_CLEAR ' + json.dumps({'probe_s': time.monotonic() - self.t_create}), flush=True)
        missing = []
        for topic, (npub, nsub) in self.expected.items():
            p, s = self.count_publishers(T.wire(topic)), self.count_subscribers(T.wire(topic))
            if p < npub or s < nsub:
                missing.append(f'{topic} pubs {p}/{npub} subs {s}/{nsub}')
        if self.clock_pub.get_subscription_count() < self.expected[T.CLOCK][1]:
            missing.append('/clock not matched')
        own_topic, own_sub = self.own_sub
        if own_sub.get_publisher_count() < self.expected[own_topic][0]:
            missing.append(f'own subscription {own_topic} not matched')
        if not missing and not self.lockstep:
            self.t_counted = self.t_counted or time.monotonic()
            missing = unmatched_endpoints(self.matched, self.expected, self.reporting_nodes())
        if missing:
            if time.monotonic() - self.t_create > self.connect_timeout:
                print('GRAPH_TIMEOUT ' + '; '.join(missing), flush=True)
                self.get_logger().error('graph not connected: ' + '; '.join(missing))
                self.done.set_result(2)
                self.wait_timer.cancel()
            return
        self.wait_timer.cancel()
        now = time.monotonic()
        # realtime: matched_wait_s, from every endpoint seen in the ROS graph to every node's endpoints matched
        print('GRAPH_CONNECTED ' + json.dumps({'wait_s': now - self.t_create,
                                               **({} if self.lockstep else {'matched_wait_s': now - self.t_counted})}),
              flush=True)
        self.scenario_pub.publish(String(data=self.scenario_text))
        self.started = time.monotonic()
        from rclpy.clock import Clock as RosClock, ClockType
        self.t_progress, self.seen_completed = self.started, self.completed
        # the nodes whose heartbeats are watched: those this coordinator sees (a node on another domain, behind
        # a bridge, cannot send them here), and any heard later
        self.watched = self.reporting_nodes() & self.live_nodes
        self.live_timer = self.create_timer(LIVENESS_CHECK_S, self._check_alive,
                                            clock=RosClock(clock_type=ClockType.STEADY_TIME))
        if self.lockstep:
            if self.max_speed:   # paced: a tick held for its wall time is published by this timer
                period = min(0.05, max(0.005, T.CLOCK_EVERY_STEPS * self.dt / self.max_speed / 5.0))
                self.pace_timer = self.create_timer(period, self._tick)
            self._tick()
            self._seen = -1
            self.heartbeat = self.create_timer(0.5, self._heartbeat)
        else:
            self.epoch = time.time() + REALTIME_START_DELAY_S
            self.started += REALTIME_START_DELAY_S  # wall time counts from t0, as the run's steps do
            self.clock_pub.publish(Clock(clock=to_time(self.epoch)))
            self.end_timer = self.create_timer(0.1, self._rt_check)
            self.rt_clock_timer = self.create_timer(REALTIME_CLOCK_PERIOD_S, self._rt_clock)

    def reporting_nodes(self) -> set[str]:
        """The run's nodes this coordinator sees in its namespace (on another domain, e.g. behind a bridge,
        a node cannot report here; the endpoints standing in for it are counted by the nodes that match them)."""
        ns = self.get_namespace()
        return {n for n, n_ns in self.get_node_names_and_namespaces() if n_ns == ns} & self.graph_nodes

    def on_matched(self, msg: String) -> None:
        try:
            r = json.loads(msg.data)
            self.matched[str(r['node'])] = {k: dict(r.get(k) or {}) for k in ('pubs', 'subs')}
        except (ValueError, KeyError, TypeError, AttributeError):
            pass  # not a node's report: ignored (nothing else publishes here)

    def on_alive(self, msg: String) -> None:
        try:
            r = json.loads(msg.data)
            node = str(r['node'])
        except (ValueError, KeyError, TypeError):
            return   # not a node's heartbeat
        self.heard[node] = time.monotonic()
        self.last_did[node] = r

    def _what(self, node: str, silent_s: float) -> dict:
        r = self.last_did.get(node) or {}
        return {'silent_s': round(silent_s, 3), 'last_callback': r.get('in'), 'callbacks': r.get('n'),
                'heard': node in self.heard}

    def _describe(self, node: str, silent_s: float) -> str:
        r = self.last_did.get(node)
        did = ('never sent a heartbeat' if r is None else
               f"its last callback: {r.get('in')} (#{r.get('n')})" if r.get('in') else 'no callback returned yet')
        return f'node {node} silent for {silent_s:.1f} s ({did})'

    def _check_alive(self) -> None:
        """The liveness bound (module docstring, 4.)."""
        if self.done.done():
            return
        now = time.monotonic()
        if self.completed != self.seen_completed:
            self.seen_completed, self.t_progress = self.completed, now
        since = self.started
        if self.lockstep:
            watched = self.watched | (set(self.heard) & self.live_nodes)
            missing = watched - set(self.heard)
            if missing:   # a node still starting (the recorder makes its bag writer after the graph connected)
                if now - since > self.bound_s + START_GRACE_S:
                    self._stalled({n: now - since for n in sorted(missing)},
                                  f'no heartbeat for {now - since:.1f} s since the start (liveness bound {self.bound_s:g} s '
                                  f'+ {START_GRACE_S:g} s of start-up)', now - since)
                self.t_progress = now   # the bound counts once every node runs
                return
            stalled_s = now - self.t_progress
            if stalled_s <= self.bound_s:
                return
            silent = silent_nodes(self.heard, watched, now, since, max(1.0, 0.5 * self.bound_s))
            why = f'no step progress for {stalled_s:.1f} s (liveness bound {self.bound_s:g} s) after step {self.completed}'
            self._stalled(silent, why, stalled_s)
            return
        silent = silent_nodes(self.heard, self.watched | (set(self.heard) & self.live_nodes), now, since, self.bound_s)
        new = {n: a for n, a in silent.items() if n not in self.reported}
        if not new:
            return
        self.reported |= set(new)
        self._report_silent(new)
        if self.on_silent == 'stop':
            self._stalled(new, f'silent past the liveness bound of {self.bound_s:g} s', max(new.values()))

    def _report_silent(self, silent: dict) -> None:
        """Realtime: one ERROR status per silent node on /diagnostics."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        arr = DiagnosticArray()
        arr.header.stamp = to_time(time.time())
        for node, age in silent.items():
            st = DiagnosticStatus(level=DiagnosticStatus.ERROR, name='lockstep_clock/liveness', hardware_id=node,
                                  message=f'{self._describe(node, age)}; liveness bound {self.bound_s:g} s')
            st.values = [KeyValue(key=k, value=str(v)) for k, v in self._what(node, age).items()]
            arr.status.append(st)
            self.get_logger().error(st.message)
        self.diag_pub.publish(arr)

    def _stalled(self, silent: dict, why: str, stalled_s: float) -> None:
        """End the run: ``GRAPH_STALLED`` for the launcher (which dumps the silent nodes' stacks and stops the graph)."""
        report = {'why': why, 'silent': sorted(silent), 'step': self.completed, 'steps': self.K,
                  'bound_s': self.bound_s, 'stalled_s': round(stalled_s, 3), 'mode': self.time_mode,
                  'nodes': {n: self._what(n, a) for n, a in silent.items()}}
        names = '; '.join(self._describe(n, a) for n, a in silent.items()) or 'no node silent'
        print('GRAPH_STALLED ' + json.dumps(report), flush=True)
        self.get_logger().error(f'{why}: {names}')
        self.done.set_result(STALL_EXIT)

    def _rt_clock(self) -> None:
        """Realtime: /clock is a clock, the wall time (the stamps' time base) every 0.1 s from t0 on."""
        now = time.time()
        if now > self.epoch and not self.done.done():
            self.clock_pub.publish(Clock(clock=to_time(now)))

    def _heartbeat(self) -> None:
        """No step completed for 0.5 s: re-send the current tick (a node whose executor attached
        after the tick arrived, e.g. rclpy's EventsExecutor, would otherwise never see it). The
        recorder drops repeated ticks, so bags stay identical."""
        if self.done.done() or self.clock_step < 0:
            return
        if self.completed == self._seen:
            self.clock_pub.publish(Clock(clock=to_time(self.clock_step * self.dt)))
        self._seen = self.completed

    def _publish(self, k: int) -> None:
        self.clock_step = k
        self.clock_pub.publish(Clock(clock=to_time(k * self.dt)))

    def _tick(self) -> None:
        # tick at every CLOCK_EVERY_STEPS-th completed step (deterministic tick steps; the nodes
        # work up to RUN_AHEAD_STEPS > CLOCK_EVERY_STEPS past the last tick, so this never stalls)
        # paced (max_sim_s_per_wall_s): a tick also waits for its wall time, the run's start + its sim time / speed
        every = T.CLOCK_EVERY_STEPS
        if self.done.done():
            return
        while True:
            nxt = min((self.clock_step // every + 1) * every, self.K)
            if nxt > self.completed or nxt - self.recorded > T.RECORDER_LAG_STEPS or self.clock_step >= self.K:
                break
            if self.max_speed:
                now = time.monotonic()
                if now - self.started < nxt * self.dt / self.max_speed:
                    self.t_progress = now   # held on purpose: not a stall (the liveness bound counts from here)
                    break
            self._publish(nxt)
        if self.K and self.completed >= self.next_report * self.K:
            wall = time.monotonic() - self.started
            print('PROGRESS ' + json.dumps({'step': self.completed, 'steps': self.K,
                                            'sim_s': self.completed * self.dt, 'wall_s': wall}), flush=True)
            while self.completed >= self.next_report * self.K:
                self.next_report += 0.1
        if self.clock_step >= self.K:
            self._finish()

    def _rt_check(self) -> None:
        now = time.time()
        late = now > self.epoch + self.duration + 5.0
        if self.reported and now > self.epoch + self.duration + 1.0:
            # on_silent_node continue: the run's time is over; a silent camera's last steps never come (the
            # estimator holds the last RT_SKIP_STEPS for its ack), so the run ends here, complete
            self._finish(late=False, accept=True)
        elif self.completed >= self.K or late:
            self._finish(late=late)
        elif self.K and self.completed >= self.next_report * self.K:
            print('PROGRESS ' + json.dumps({'step': self.completed, 'steps': self.K, 'sim_s': self.completed * self.dt,
                                            'wall_s': time.monotonic() - self.started}), flush=True)
            while self.completed >= self.next_report * self.K:
                self.next_report += 0.1

    def _finish(self, late: bool = False, accept: bool = False) -> None:
        """End the run: exit 0 when every step completed (or ``accept``: realtime, silent nodes carried on), else 3."""
        if self.done.done():
            return
        wall = time.monotonic() - self.started
        # the final tick must reach every reliable subscriber (the recorder) before this process exits
        self.clock_pub.wait_for_all_acked(Duration(seconds=5.0))
        print('CLOCK_DONE ' + json.dumps({'steps': self.completed, 'expected_steps': self.K, 'wall_s': wall,
                                          'sim_s': self.completed * self.dt, 'late': late,
                                          'silent_nodes': sorted(self.reported)}), flush=True)
        self.done.set_result(0 if self.completed >= self.K or accept else 3)

    def on_fsm(self, msg: FsmState) -> None:
        self.completed = max(self.completed, msg.step)
        if self.lockstep and self.started is not None:
            self._tick()

    def on_progress(self, msg: StepAck) -> None:
        """The recorder's progress (lockstep): every step it recorded is also complete."""
        self.recorded = max(self.recorded, msg.step)
        self.completed = max(self.completed, self.recorded)
        if self.started is not None:
            self._tick()


def main(args=None):
    watch_signals()
    init_ros(args)
    node = LockstepClock()
    node.announce()
    interrupted = False
    try:
        spin_node(node, until=node.done)
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    finally:
        if node.done.done():
            rc = node.done.result()
        elif interrupted or signalled() or not rclpy.ok(context=node.context):
            # stopped by SIGINT/SIGTERM: an orderly end, exit 0 like every node (ros2 launch reports any other
            # code as "process has died"); the line tells a launcher that the run did not finish
            print('CLOCK_STOPPED ' + json.dumps({'steps': node.completed, 'expected_steps': node.K}), flush=True)
            rc = 0
        else:
            rc = 1
        node.destroy_node()
        rclpy.try_shutdown()
    exit_process(rc)


if __name__ == '__main__':
    sys.exit(main())
