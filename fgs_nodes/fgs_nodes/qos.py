"""QoS profiles of the FGS topics, chosen on purpose and defined once (rclpy).

Publishers and subscribers of a topic use :func:`qos_for` (topic names in
:mod:`fgs_nodes.topics`):

* ``lockstep``: everything the loop and the recorder depend on is RELIABLE,
  KEEP_LAST with a depth (:data:`LOCKSTEP_DEPTH`) far above the number of
  messages that can be in flight (the coordinator bounds run-ahead to
  ``topics.RUN_AHEAD_STEPS`` steps and the recorder's lag to
  ``topics.RECORDER_LAG_STEPS``), and TRANSIENT_LOCAL so a subscriber matched a
  little late still gets the first messages. Nothing is dropped: determinism.
* ``realtime``: sensor streams (attitude, truth, centroids, estimate) are
  BEST_EFFORT, KEEP_LAST shallow, VOLATILE; commands (FSM and roll command and
  applied state, lockstep acks, /clock) RELIABLE; configuration (/fgs/scenario) is
  RELIABLE + TRANSIENT_LOCAL depth 1 in both modes (late joiners get it);
  the nodes' realtime connection reports (/fgs/graph/matched) the same, deeper; their heartbeats
  (/fgs/graph/alive) best effort and volatile in both modes.
* an observer (the Foxglove bridge, :func:`viewer_qos`): best effort, volatile, in both modes.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .core.gyro import MAX_SAMPLES_PER_STEP
from .topics import CLOCK, COMMAND_TOPICS, GRAPH_ALIVE, GRAPH_MATCHED, GYRO, SCENARIO

LOCKSTEP_DEPTH = 2000
VIEWER_DEPTH = 100   # an observer's subscriptions (viewer_qos)
GYRO_LOCKSTEP_DEPTH = LOCKSTEP_DEPTH * MAX_SAMPLES_PER_STEP
"""The gyro topic carries up to ``core.gyro.MAX_SAMPLES_PER_STEP`` samples per step, so its lockstep depth is that
many times the per-step topics' (the samples of the run-ahead and of the recorder's lag fit with the same margin)."""


def _lockstep(depth: int = LOCKSTEP_DEPTH) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def config_qos() -> QoSProfile:
    """Configuration: reliable, transient-local, depth 1."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def report_qos() -> QoSProfile:
    """Reports of many writers read by one node (each node's matched endpoint counts, ``topics.GRAPH_MATCHED``):
    reliable, transient-local, deep enough that no writer's latest report is pushed out of the reader's history by
    the others' (a keyless topic keeps one history for all writers)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def alive_qos() -> QoSProfile:
    """The nodes' heartbeats (``topics.GRAPH_ALIVE``), in both modes: best effort, volatile (only the latest
    one of each node matters, and a late one is no news)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


def sensor_qos(time_mode: str) -> QoSProfile:
    """Sensor streams: best effort in realtime; reliable deep transient-local in lockstep."""
    if time_mode == 'lockstep':
        return _lockstep()
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


def command_qos(time_mode: str) -> QoSProfile:
    """Commands and handshakes: reliable (deep transient-local in lockstep)."""
    if time_mode == 'lockstep':
        return _lockstep()
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def viewer_qos() -> QoSProfile:
    """An observer that must not hold the loop back (the Foxglove bridge), in both time modes: best effort,
    volatile, shallow. It matches the reliable, transient-local writers of lockstep too, and no writer waits
    for its acknowledgements or keeps history for it: what it cannot take in time is dropped for it alone."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=VIEWER_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


def qos_for(topic: str, time_mode: str) -> QoSProfile:
    """The QoS profile of ``topic`` in ``time_mode`` (publishers and subscribers use the same)."""
    if topic == SCENARIO:
        return config_qos()
    if topic == GRAPH_MATCHED:
        return report_qos()
    if topic == GRAPH_ALIVE:
        return alive_qos()
    if topic == CLOCK:
        return _lockstep()  # the start signal must reach late joiners in both modes
    if topic in COMMAND_TOPICS:
        return command_qos(time_mode)
    if topic == GYRO and time_mode == 'lockstep':
        return _lockstep(GYRO_LOCKSTEP_DEPTH)   # sensor QoS, deeper: several samples per step
    return sensor_qos(time_mode)
