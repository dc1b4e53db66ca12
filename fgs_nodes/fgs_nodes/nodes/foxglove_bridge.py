"""foxglove_bridge: the graph's topics served live over the Foxglove WebSocket protocol (``fgs run --foxglove``).

An observer, not part of the loop: it subscribes best effort and volatile (``qos.viewer_qos``), so no writer of
the graph waits for it or keeps history for it, and it publishes nothing on ROS but, in realtime, its connection
report (``topics.GRAPH_MATCHED``): the coordinator starts time once the bridge is connected too
(``expect_viewer``), so a live view has the run from its first step. Every topic of
``topics.viewed_topics`` (each camera's centroids, the estimate, the FSM command and state, the plant truth with
the science stars' displacements, /diagnostics, /fgs/scenario; with a roll actuator its command and state:
:func:`channel_topics`) is a channel of the same name in its own ROS 2
schema (``ros2msg``, the text a bag's MCAP carries) with ``cdr`` encoding: the bytes go out as they came, so
Foxglove decodes them as it decodes the run's bag. In lockstep the per-step topics arrive in blocks
(``topics.BLOCK_TOPICS``); each carried message goes out on its own topic, as in the bag. A message's log time is
its header stamp (simulated time in lockstep) and the server's time (``Capability.Time``) follows the latest
stamp, so Foxglove's clock is the run's. A channel no client subscribes to costs a callback per DDS sample and
no more. /fgs/scenario (published once by the coordinator) is sent to each client that subscribes to it, from
the run's ``scenario_file``.

Once started, the process runs at niceness :data:`NICE` (every thread: DDS's, the SDK's, the executor's):
where the CPUs are short, the loop's nodes run first and the bridge takes what is left, falling behind (and
dropping, best effort) rather than slowing the run.

At the start it prints ``FOXGLOVE_BRIDGE {"url": ..., "port": ..., "channels": [...]}``; a port it cannot
listen on stops it with exit 1 (the run then fails naming it).
"""
from __future__ import annotations

import json
import os
import sys
import threading

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException

from .. import qos as Q
from .. import topics as T
from ..bag.typestore import stamp_ns, typestore
from ..msgtypes import message_class
from .base import FgsNode
from .parameters import ParameterError
from .signals import watch_signals
from .spin import exit_process, spin_node

TIME_EVERY_NS = 50_000_000   # [ns] the server's time is sent when the stamps have moved on this much (20 Hz sim)
RESEND_CHECK_S = 0.25        # [s] steady-clock period of the check for clients that want /fgs/scenario
NICE = 5                     # [-] the bridge's niceness once started: the loop's nodes (0) get the CPUs first


class _Listener:
    """foxglove ``ServerListener``: notes which channels clients subscribe to (called on the SDK's threads)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.scenario_wanted = False
        self.scenario_topic = T.SCENARIO

    def on_subscribe(self, client, channel) -> None:
        if channel.topic == self.scenario_topic:
            with self.lock:
                self.scenario_wanted = True

    def on_unsubscribe(self, client, channel) -> None:
        pass


def channel_topics(sc) -> dict[str, str]:
    """``{topic: type}`` of the bridge's channels for scenario ``sc``: ``topics.viewed_topics`` of its cameras, with
    the roll command and state when it has a ``roll_actuator`` block."""
    return T.viewed_topics(sc.cameras, roll='roll_actuator' in sc.nodes)


class FoxgloveBridge(FgsNode):
    node_type = T.VIEWER_NODE

    def __init__(self):
        super().__init__(T.VIEWER_NODE)
        sc = self.load_run_scenario()
        import foxglove
        from foxglove.websocket import Capability
        self.topics = channel_topics(sc)
        self.listener = _Listener()
        ts = typestore()
        self.channels = {}   # before the server: a client that connects gets every channel in its first advertise
        for topic, ty in self.topics.items():
            text, _ = ts.generate_msgdef(ty, ros_version=2)   # the schema a bag's MCAP carries for this type
            self.channels[topic] = foxglove.Channel(
                topic, message_encoding='cdr',
                schema=foxglove.Schema(name=ty, encoding='ros2msg', data=text.encode()))
        try:
            self.server = foxglove.start_server(name=f'fgs {sc.name}', host=self.p['host'], port=self.p['port'],
                                                capabilities=[Capability.Time], server_listener=self.listener,
                                                supported_encodings=['cdr', 'json'])
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own errors for a port in use, a bad host
            self._fail(f'cannot serve Foxglove on {self.p["host"]}:{self.p["port"]}: {exc}')
        self.latest_ns = 0
        self.sent_ns = -TIME_EVERY_NS
        self.subs = [self.topic_subscription(message_class(ty), topic, self._forward(topic), raw=True,
                                             qos=Q.viewer_qos())
                     for topic, ty in self.topics.items() if topic != T.SCENARIO]
        from std_msgs.msg import String
        from rclpy.serialization import serialize_message
        self.scenario_cdr = serialize_message(String(data=self.scenario_text))
        self.resend_timer = self.create_timer(RESEND_CHECK_S, self._send_scenario,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        port = self.server.port
        host = self.p['host']
        print('FOXGLOVE_BRIDGE ' + json.dumps({'url': f'ws://{host}:{port}', 'port': port,
                                               'channels': list(self.channels)}), flush=True)

    def describe(self) -> str:
        return f'Foxglove WebSocket server on ws://{self.p["host"]}:{self.server.port}, {len(self.channels)} channels'

    def _forward(self, topic: str):
        """The callback of ``topic``'s subscription: each message (lockstep: each one a block carries, the block
        having been split by ``topic_subscription``) logged on its channel at its header stamp."""
        channel = self.channels[topic]
        has_header = topic != T.SCENARIO

        def cb(raw: bytes) -> None:
            if not channel.has_sinks():
                return
            t = stamp_ns(raw) if has_header else None
            channel.log(raw, log_time=t)
            if t is not None and t > self.latest_ns:
                self.latest_ns = t
                if t - self.sent_ns >= TIME_EVERY_NS:
                    self.sent_ns = t
                    self.server.broadcast_time(t)
        return cb

    def _send_scenario(self) -> None:
        with self.listener.lock:
            wanted, self.listener.scenario_wanted = self.listener.scenario_wanted, False
        if wanted:
            self.channels[T.SCENARIO].log(self.scenario_cdr, log_time=self.latest_ns)

    def close(self) -> None:
        self.server.stop()


def _lower_priority(nice: int) -> None:
    """Every thread of this process at niceness ``nice`` at least (Linux: niceness is per thread, and a thread
    started later inherits its creator's)."""
    try:
        tids = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:   # a thread that ended meanwhile
            pass


def main(args=None):
    watch_signals()
    rclpy.init(args=args)
    try:
        node = FoxgloveBridge()
    except ParameterError as exc:
        print(f'foxglove_bridge: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        exit_process(1)
    node.announce()
    _lower_priority(NICE)   # its start-up at the loop's priority: the coordinator waits for it
    try:
        spin_node(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    exit_process(0)


if __name__ == '__main__':
    sys.exit(main())
