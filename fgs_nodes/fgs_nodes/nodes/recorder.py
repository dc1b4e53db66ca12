"""recorder: records every FGS topic to a rosbag2 bag folder (MCAP storage) via ``fgs_nodes.bag``.

Subscribes with ``raw=True`` and writes the CDR bytes as received (lockstep: each message a
per-step topic's blocks carry, on that topic: ``topics.step_topics``). Log time is
the message's header stamp in lockstep (deterministic bags), receive wall time
in realtime. The resolved scenario and seed go into the bag's custom metadata
(and the /fgs/scenario topic is recorded). It reports its progress on
/fgs/recorder/progress (a StepAck, node_name "recorder", not recorded): the
lockstep coordinator paces /clock by it, so the recorder never falls further
behind than the QoS depth covers.

lockstep: once every message of the run is in (K per-step messages per topic,
the /clock ticks (topics.clock_ticks), C acks per step, as many centroids per camera as its
last ack announced, the /diagnostics of every checking node at each of
topics.diagnostics_steps, and with a gyro every sample of its fixed schedule,
core.gyro.run_samples) it closes the bag and exits 0. On Ctrl-C / SIGTERM it
first writes what already waits in its readers (:meth:`Recorder.drain`: the launcher stops it last, once every
publisher has exited, so a recorder that was behind still gets every message published before the stop), then
closes the bag (metadata.yaml written). A camera's StepAck(k)
acks every step since its previous one; the steps in between are written as it
would have acked them (``_fill_acks``), so the bag holds one ack per step.

Crash safety (issue 10): the writer closes, writes and fsyncs its MCAP chunk as
soon as the pending messages span FLUSH_S of log time or the oldest is FLUSH_S
old on the wall clock (checked on each message and by a steady-clock timer, in
both time modes), so a SIGKILL loses at most about FLUSH_S of messages and the
rest is recovered by every reader (``fgs repair`` rewrites the index). A write
error (full disk, read-only folder) stops the recording: the bag keeps what was
flushed, ``RECORDER_DONE {"why": "write_error", "error": ...}`` says why, exit 1.

``RECORDER_DONE`` also carries the message count of every topic (``counts``, as the bag's metadata) and what
each node's latest /diagnostics says it rejected (``rejections``, :class:`fgs_nodes.core.gate.LatestRejections`,
as :func:`fgs_nodes.bag.read_rejections` of the bag): the launcher's ``summary.json`` without reading the bag.
"""
from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.task import Future

from diagnostic_msgs.msg import DiagnosticArray
from fgs_msgs.msg import StepAck
from rclpy.serialization import deserialize_message

from .. import bag as B
from .. import topics as T
from ..core.gate import LatestRejections
from ..core.timebase import ns_from_s, stamp_s
from ..msgtypes import message_class
from .base import FgsNode
from .messages import to_time
from .signals import ignore_signals, watch_signals
from .spin import exit_process, init_ros, spin_node

FLUSH_S = 1.0          # [s] at most this much log time / wall time of messages is unflushed
FLUSH_CHECK_S = 0.25   # [s] steady-clock timer period checking the wall-time bound
SIGNAL_WAKE_S = 0.02   # [s] a stop signal is seen within this (no rclpy handler wakes the executor: init_ros)
DRAIN_IDLE_S = 0.1     # [s] after a stop signal, the drain ends once no message came for this long
DRAIN_MAX_S = 3.0      # [s] and at the latest this long after it began (the launcher escalates to SIGTERM at 5 s)


class Recorder(FgsNode):
    node_type = 'recorder'

    def __init__(self):
        super().__init__('recorder')
        sc = self.load_run_scenario()
        self.bag_path = self.p['bag_path']
        self.cameras = sc.cameras
        self.K = sc.n_steps
        roll = 'roll_actuator' in sc.nodes   # a roll actuator: its command and state are per-step topics too
        self.n_diagnostics = len(T.diagnostic_nodes(self.cameras, roll=roll)) * len(T.diagnostics_steps(self.K))
        seed = sc.seed
        self.topics = T.all_topics(self.cameras, roll=roll)
        self.step_topics = T.step_topics(roll)
        self.n_gyro = 0   # samples the run's gyro takes (its schedule is fixed: no acks)
        if 'gyro' in sc.nodes:
            from ..core.gyro import GyroParams, run_samples
            self.n_gyro = run_samples(GyroParams.from_params(sc.nodes['gyro']), self.K, sc.dt_s)
        self.error = None
        self.drained = 0   # messages written after the stop signal (drain)
        self.rejections, self.rejections_ok = LatestRejections(), True   # what /diagnostics says each node rejected
        self.last_frames = {}
        self.acked_steps = {}   # lockstep: camera -> the last step its acks covered (_fill_acks)
        self.dt = sc.dt_s
        self.last_clock_ns = -1
        self.acked = 0
        self.done = Future()
        self.ack_pub = self.topic_publisher(StepAck, T.RECORDER_PROGRESS)
        self.subs = [self.topic_subscription(message_class(ty), topic, self._cb(topic), raw=True)
                     for topic, ty in self.topics.items()]
        self.flush_timer = self.create_timer(FLUSH_CHECK_S, self._flush_tick,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        # the bag last: its typestore takes a few tenths of a second, during which DDS already matches the
        # subscriptions above (their callbacks run only once the node spins, after this)
        self.writer = B.BagWriter(self.bag_path, self.topics, scenario_yaml=self.scenario_text, seed=seed,
                                  time_mode=self.time_mode, flush_s=FLUSH_S)

    def describe(self) -> str:
        return f'recording {len(self.topics)} topics to {self.bag_path} (flushed every {FLUSH_S:g} s)'

    def _flush_tick(self) -> None:
        try:
            self.writer.flush_if_due()
        except OSError as exc:
            self._write_failed(exc)

    def _write_failed(self, exc: OSError) -> None:
        """The bag cannot be written (full disk, read-only): stop recording, say so, end the node."""
        if self.error is None:
            n = sum(self.writer.counts.values())
            self.error = (f'cannot write the bag {self.bag_path}: {exc.strerror or exc}; recording stopped after '
                          f'{n} messages, those flushed before are recoverable (fgs repair)')
            self.get_logger().error(self.error)
        self.finish('write_error')

    def _cb(self, topic: str):
        is_ack = topic == T.LOCKSTEP_ACK
        no_header = topic == T.SCENARIO
        is_clock = topic == T.CLOCK
        is_diagnostics = topic == T.DIAGNOSTICS
        per_step = topic in self.step_topics

        def cb(raw: bytes) -> None:
            if not self.writer.is_open:
                return
            if is_ack:   # the cameras' acks: the last step's says how many centroids the camera published
                try:
                    v = B.step_ack_fields(raw)
                except ValueError as exc:   # too short for a StepAck: recorded as it came, covers nothing
                    self.get_logger().warning(f'{T.LOCKSTEP_ACK}: a malformed ack ({len(raw)} bytes: {exc})')
                    v = None
            if is_ack and v is not None:
                if v.step == self.K - 1:
                    self.last_frames[v.node_name] = v.frames_published
                # only a run camera's ack of a run step covers steps (a stray one is recorded as it came, so a
                # bad step number cannot make the recorder write an unbounded run of acks)
                if self.lockstep and v.node_name in self.cameras and v.step < self.K and not self._fill_acks(v, raw):
                    return
            if is_clock:
                stamp = B.stamp_ns(raw)
                if stamp <= self.last_clock_ns:
                    return  # a repeated tick (coordinator heartbeat): record each tick once
                self.last_clock_ns = stamp
            ts = (0 if no_header else B.stamp_ns(raw)) if self.lockstep else time.time_ns()
            try:
                self.writer.write(topic, ts, raw)
            except OSError as exc:
                self._write_failed(exc)
                return
            if is_diagnostics:   # the nodes' rejection counts, for RECORDER_DONE (the launcher's summary.json)
                self._take_diagnostics(raw)
            if per_step:   # progress (the least count of the step topics) can only have moved when this count passed it
                n = self.writer.counts[topic]
                if n >= self.acked + T.RECORDER_ACK_EVERY or n == self.K:
                    self._progress()
            elif is_ack or self.acked == self.K:
                self._progress()
        return cb

    def _take_diagnostics(self, raw: bytes) -> None:
        try:
            m = deserialize_message(raw, DiagnosticArray)
        except Exception as exc:  # noqa: BLE001 - recorded as it came; the count is then the bag's to give
            self.get_logger().warning(f'{T.DIAGNOSTICS}: a message that does not deserialise ({exc})')
            self.rejections_ok = False
            return
        self.rejections.take(stamp_s(m.header.stamp), m.status)

    def _fill_acks(self, v, raw: bytes) -> bool:
        """lockstep: a camera's StepAck(k) acks every step since its previous ack, with the same frame count; the
        bag holds one ack per step, so the steps in between are written first, as the camera would have acked them
        (its bytes re-stamped: ``bag.step_ack_restamped``). False if the bag could not be written."""
        first = self.acked_steps.get(v.node_name, -1) + 1
        self.acked_steps[v.node_name] = max(v.step, first - 1)
        for j in range(first, v.step):
            ns = ns_from_s(j * self.dt)
            try:
                self.writer.write(T.LOCKSTEP_ACK, ns, B.step_ack_restamped(raw, v, j, ns))
            except OSError as exc:
                self._write_failed(exc)
                return False
        return True

    def _progress(self) -> None:
        c = self.writer.counts
        prog = min(c[t] for t in self.step_topics)
        if prog >= self.acked + T.RECORDER_ACK_EVERY or prog == self.K:
            if prog != self.acked:
                self.acked = prog
                a = StepAck()
                a.header.stamp = to_time(0.0)
                a.node_name = 'recorder'
                a.step = prog
                self.ack_pub.publish(a)
        if self.lockstep and prog == self.K and self._complete():
            self.finish('complete')

    def _complete(self) -> bool:
        c = self.writer.counts
        if c[T.CLOCK] < len(T.clock_ticks(self.K)):
            return False
        if any(self.acked_steps.get(n, -1) < self.K - 1 for n in self.cameras):   # every run camera's every step
            return False   # (not the topic's count: a stray ack recorded as it came must not end the bag early)
        if len(self.last_frames) < len(self.cameras) or c[T.DIAGNOSTICS] < self.n_diagnostics:
            return False
        if self.n_gyro and c.get(T.GYRO, 0) < self.n_gyro:
            return False
        return all(c[T.centroid_topic(n)] >= self.last_frames[n] for n in self.cameras)

    def drain(self, executor, *, idle_s: float = DRAIN_IDLE_S, max_s: float = DRAIN_MAX_S) -> int:
        """After a stop signal: spin ``executor`` (the one the node spun in: :func:`~.spin.spin_node`'s
        ``on_signal``) on, writing what waits in the readers, until no message came for ``idle_s`` [s] or
        ``max_s`` [s] have passed (keyword only), or the bag closed; returns how many messages it wrote
        (``RECORDER_DONE``'s ``drained``). The context is still up: rclpy's own signal handler, which shuts it
        down, is not installed (:func:`~.spin.init_ros` ``rclpy_signals=False``)."""
        counts = self.writer.counts
        n0 = n_last = sum(counts.values())
        t0 = t_last = time.monotonic()
        try:
            while self.writer.is_open:
                executor.spin_once(timeout_sec=0.02)
                now, n = time.monotonic(), sum(counts.values())
                if n != n_last:
                    n_last, t_last = n, now
                if now - t_last >= idle_s or now - t0 >= max_s:
                    break
        except Exception as exc:  # noqa: BLE001 - the bag is closed with what it has, whatever the drain met
            self.get_logger().warning(f'the drain after the stop signal ended early: {exc}')
        self.drained = sum(counts.values()) - n0
        return self.drained

    def finish(self, why: str) -> None:
        report = self.writer.is_open or (why == 'write_error' and not self.done.done())
        if self.writer.is_open:
            try:
                self.writer.close()
            except OSError as exc:
                self.error = self.error or f'cannot finish the bag {self.bag_path}: {exc.strerror or exc}'
                self.get_logger().error(self.error)
                why = 'write_error'
        if report:
            done = {'why': why, 'counts': self.writer.counts, 'flushes': self.writer.flushes, 'drained': self.drained}
            if self.rejections_ok:
                done['rejections'] = self.rejections.counts()
            if self.error:
                done['error'] = self.error
            print('RECORDER_DONE ' + json.dumps(done), flush=True)
        if not self.done.done():
            self.done.set_result(why)


def main(args=None):
    watch_signals()
    init_ros(args, rclpy_signals=False)   # a signal leaves the context up, for the drain
    try:
        node = Recorder()
        node.announce()
    except (OSError, FileExistsError) as exc:
        print(f'recorder: cannot create the bag: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 1
    try:
        spin_node(node, until=node.done, on_signal=node.drain, wake_s=SIGNAL_WAKE_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        ignore_signals()  # a second Ctrl-C must not tear the bag being finalised
        node.finish('interrupted')
        node.destroy_node()
        rclpy.try_shutdown()
    exit_process(1 if node.error else 0)


if __name__ == '__main__':
    sys.exit(main())
