"""The lockstep graph's blocks (issue 13): a per-step topic's run of steps sent as one ``fgs_msgs/StepBlock``.

In lockstep the per-step topics (``topics.STEP_TOPICS``: Attitude, PlantTruth, Estimate, FsmCommand, FsmState)
travel on their block topics (``topics.block_topic``): a node collects what it publishes during a callback and
sends it as one sample when the callback returns (:class:`BlockPublisher`), and a subscriber gets each carried
message as if it had come alone (:func:`block_reading`). Between two camera frames the loop waits for nothing,
so a block carries the steps up to the next frame: a few samples per frame on each topic instead of one per
step, and the same messages in the bag (the recorder writes each carried one on its own topic).
"""
from __future__ import annotations

from rclpy.node import Node

from . import cdr
from . import qos as Q
from . import topics as T
from .trace import TracedPublisher


class BlockPublisher:
    """lockstep: the publisher of a per-step topic (``topics.STEP_TOPICS``). What the node publishes on it during
    a callback is collected and sent, when the callback returns (``nodes.base.FgsNode.flush_blocks``), as one
    ``fgs_msgs/StepBlock`` on the topic's block topic (``topics.block_topic``): a run of steps computed at once
    costs one DDS sample instead of one per step. ``publish`` takes the CDR bytes of one message (an
    ``fgs_nodes.cdr`` encoder's) or a message, serialised here."""

    def __init__(self, node: Node, topic: str):
        from fgs_msgs.msg import StepBlock
        self.topic = topic
        self.publisher = node.create_publisher(StepBlock, T.wire(T.block_topic(topic)),
                                               Q.qos_for(topic, node.time_mode))
        tracer = getattr(node, 'tracer', None)   # $FGS_TRACE_DIR: a block's publish traced on its carried topic
        if tracer is not None:
            self.publisher = TracedPublisher(self.publisher, topic, tracer)
        self._encoder = cdr.StepBlockEncoder(topic)
        self._pending: list[bytes] = []

    def publish(self, msg) -> None:
        if not isinstance(msg, (bytes, bytearray, memoryview)):
            from rclpy.serialization import serialize_message
            msg = serialize_message(msg)
        self._pending.append(bytes(msg))

    def flush(self) -> None:
        """Send what was published since the last flush as one block (nothing when nothing was)."""
        if self._pending:
            out, self._pending = self._pending, []
            self.publisher.publish(self._encoder.pack(out))


def block_reading(per_step, reject, topic: str, msg_type=None):
    """lockstep: a raw ``fgs_msgs/StepBlock`` subscription's callback that gives ``per_step`` each carried message
    in step order: its CDR bytes, or with ``msg_type`` the message deserialised; a block that does not parse, or
    carries another topic than ``topic``, goes to ``reject(reason, detail)`` as ``'malformed'``."""
    if msg_type is not None:
        from rclpy.serialization import deserialize_message
        typed = per_step

        def per_step(b: bytes) -> None:
            typed(deserialize_message(b, msg_type))

    def cb(raw: bytes) -> None:
        try:
            v = cdr.step_block(raw)
            if v.topic != topic:
                raise cdr.CdrError(f'a block of {v.topic!r} on {topic}')
        except ValueError as exc:
            reject('malformed', f'{len(raw)} bytes: {exc}')
            return
        for m in v.messages:
            per_step(m)
    return cb


def step_topic_subscription(node: Node, msg_type, topic: str, callback, time_mode: str):
    """A typed subscription of a plain rclpy ``node`` (not an :class:`FgsNode`: ``fgs hil``'s driver, a test's
    observer) to the canonical per-step ``topic`` (``topics.STEP_TOPICS``) in ``time_mode``: in lockstep its
    blocks, ``callback`` getting each carried message deserialised (a block that does not parse is logged and
    dropped), otherwise the topic itself."""
    qos = Q.qos_for(topic, time_mode)
    wire = T.wire_topic(topic, time_mode)
    if wire == topic:
        return node.create_subscription(msg_type, topic, callback, qos)
    from fgs_msgs.msg import StepBlock
    cb = block_reading(callback, lambda reason, detail: node.get_logger().warning(
        f'{topic}: dropped a {reason} block ({detail})'), topic, msg_type)
    return node.create_subscription(StepBlock, wire, cb, qos, raw=True)
