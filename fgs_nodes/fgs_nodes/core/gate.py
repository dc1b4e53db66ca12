"""Checks on received messages, defined once: what a node drops, and the counts it reports.

A node takes messages from other processes, a bench or a bag; any of them can be
wrong. :func:`check_centroid` is the estimator's gate for one received
``fgs_msgs/Centroid`` against the camera it is configured for: a step function
on an explicit :class:`GateState` per camera. :class:`Rejections` counts what
each node dropped (or held over) by topic and reason; the nodes publish the
counts as ``diagnostic_msgs/DiagnosticArray`` (key/value pairs from
:func:`count_key`), and the evaluation reads them back with :func:`parse_counts`.

Reasons (:data:`REASONS`):

``non_finite``
    a NaN or infinite value in a field the receiver uses (for a centroid: only
    when it is flagged valid; a frame without a star may carry anything);
``off_detector``
    a valid centroid farther from the camera centre than half the detector
    (in px, or in mm through the pixel pitch);
``wrong_camera``
    ``camera_id`` is not the id configured for the topic's camera;
``future_stamp``
    stamped more than ``future_tolerance_s`` ahead of the receiver's clock;
``stamp_backwards``
    stamped before the camera's last accepted frame, or before the run began;
``seq_repeat``
    ``frame_seq`` (or a step) at or below the last accepted one;
``seq_jump``
    ``frame_seq`` more than ``max_frame_gap`` past the last accepted one
    (three consecutive frames of a new sequence re-synchronise the gate: a
    camera that restarted);
``malformed``
    arrays whose lengths (or names) are not what the receiver expects.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

REASONS = ("non_finite", "off_detector", "wrong_camera", "future_stamp", "stamp_backwards", "seq_repeat",
           "seq_jump", "malformed")
RESYNC_FRAMES = 3  # consecutive frames of a new sequence that re-synchronise the gate


@dataclass(frozen=True)
class GateParams:
    """What one camera's frames must satisfy.

    Attributes
    ----------
    camera_id : int
        The id configured for the camera (``fgs_msgs/Centroid.camera_id``).
    half_width_px, half_height_px : float
        [px] half the detector size along focal-plane x and y.
    pixel_mm : float
        [mm] pixel pitch (bounds the mm fields).
    future_tolerance_s : float
        [s] how far ahead of the receiver's clock a stamp may be.
    max_frame_gap : int
        [-] largest accepted ``frame_seq`` step past the last accepted frame.
    """

    camera_id: int
    half_width_px: float
    half_height_px: float
    pixel_mm: float
    future_tolerance_s: float
    max_frame_gap: int

    @classmethod
    def for_camera(cls, camera, *, future_tolerance_s: float, max_frame_gap: int) -> "GateParams":
        """From a :class:`fgs_nodes.core.camera.CameraParams`."""
        return cls(camera.camera_id, 0.5 * camera.detector_width_px, 0.5 * camera.detector_height_px,
                   camera.pixel_mm, future_tolerance_s, max_frame_gap)


class GateState(NamedTuple):
    """The last accepted frame of one camera, and a candidate new sequence (re-synchronisation)."""

    last_seq: int = -1
    last_stamp_s: float = -math.inf
    pending_seq: int = -2
    pending_n: int = 0


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def check_centroid(params: GateParams, state: GateState, *, camera_id: int, frame_seq: int, valid: bool,
                   x_px: float, y_px: float, x_mm: float, y_mm: float, stamp_s: float,
                   now_s: float, earliest_s: float = -math.inf) -> tuple[str | None, GateState]:
    """Check one received centroid; ``(None, new state)`` when accepted, ``(reason, state)`` when not.

    Parameters
    ----------
    params : GateParams
    state : GateState
        The camera's gate state (``GateState()`` before its first frame).
    camera_id, frame_seq, valid, x_px, y_px, x_mm, y_mm
        The message's fields ([px], [mm]).
    stamp_s : float
        [s] its stamp, on the receiver's clock.
    now_s : float
        [s] the receiver's clock: the latest time a genuine frame can carry.
    earliest_s : float
        [s] the earliest time a genuine frame can carry (the run's start).

    Returns
    -------
    reason : str or None
        One of :data:`REASONS`, or None (accepted: hold it).
    state : GateState
    """
    if camera_id != params.camera_id:
        return "wrong_camera", state
    if not _finite(stamp_s) or (valid and not _finite(x_px, y_px, x_mm, y_mm)):
        return "non_finite", state
    if valid and (abs(x_px) > params.half_width_px or abs(y_px) > params.half_height_px
                  or abs(x_mm) > params.half_width_px * params.pixel_mm
                  or abs(y_mm) > params.half_height_px * params.pixel_mm):
        return "off_detector", state
    if stamp_s > now_s + params.future_tolerance_s:
        return "future_stamp", state
    if stamp_s < earliest_s:
        return "stamp_backwards", state
    return check_sequence(state, frame_seq, params.max_frame_gap, stamp_s=stamp_s)


def check_sequence(state: GateState, seq: int, max_gap: int, *, stamp_s: float = -math.inf
                   ) -> tuple[str | None, GateState]:
    """The sequence part of the gate (frames by ``frame_seq``, per-step messages by ``step``).

    Accepted: ``last < seq <= last + max_gap`` with a stamp not before the last accepted one.
    A rejected ``seq`` that continues the previous rejected one counts towards re-synchronisation:
    :data:`RESYNC_FRAMES` consecutive ones are accepted as the new sequence (a restarted sender).
    """
    reason = None
    if seq <= state.last_seq:
        reason = "seq_repeat"
    elif seq > state.last_seq + max_gap:
        reason = "seq_jump"
    elif stamp_s < state.last_stamp_s:
        reason = "stamp_backwards"
    if reason is None:
        return None, GateState(seq, stamp_s)
    if seq == state.pending_seq + 1:
        n = state.pending_n + 1
        if n >= RESYNC_FRAMES:
            return None, GateState(seq, stamp_s)
        return reason, state._replace(pending_seq=seq, pending_n=n)
    return reason, state._replace(pending_seq=seq, pending_n=1)


def count_key(topic: str, reason: str) -> str:
    """The diagnostics key of a count: ``rejected <reason> <topic>``."""
    return f"rejected {reason} {topic}"


class Rejections:
    """Messages a node dropped (or replaced by the last good value), by topic and reason:
    ``counts[topic][reason]`` [-]. (What it received is the bag's count of the topic; a count of
    messages received by step k would depend on delivery timing, the rejections of a clean run do not.)
    """

    __slots__ = ("counts",)

    def __init__(self) -> None:
        self.counts: dict[str, dict[str, int]] = {}

    def reject(self, topic: str, reason: str) -> int:
        """Count one; returns the count of this topic and reason so far."""
        if reason not in REASONS:
            raise ValueError(f"unknown reason {reason!r} (expected one of {REASONS})")
        by = self.counts.setdefault(topic, {})
        by[reason] = by.get(reason, 0) + 1
        return by[reason]

    @property
    def total(self) -> int:
        return sum(n for by in self.counts.values() for n in by.values())

    def key_values(self) -> list[tuple[str, str]]:
        """``(key, value)`` pairs for a ``DiagnosticStatus``, sorted by topic and reason."""
        return [(count_key(t, r), str(n)) for t, by in sorted(self.counts.items()) for r, n in sorted(by.items())]


def parse_counts(pairs) -> dict[str, dict[str, int]]:
    """:meth:`Rejections.key_values` back to ``{topic: {reason: n}}``; pairs that are not ours are ignored."""
    out: dict[str, dict[str, int]] = {}
    for key, value in pairs:
        parts = str(key).split(" ")
        try:
            n = int(value)
        except (TypeError, ValueError):
            continue
        if len(parts) == 3 and parts[0] == "rejected" and parts[1] in REASONS and n >= 0:
            out.setdefault(parts[2], {})[parts[1]] = n
    return out


DIAGNOSTICS_PREFIX = "fgs/"   # our DiagnosticStatus names: fgs/<node> (fgs_nodes.nodes.inputs)


class LatestRejections:
    """The rejection counts of each FGS node, from the latest (by stamp) of its ``DiagnosticStatus`` on
    /diagnostics (the counts only grow, so the latest holds the run's totals): what ``summary.json``
    (``input_rejections``) and :attr:`fgs_nodes.bag.BagData.rejections` report.

    Fed with :meth:`take` (any object with a status's ``name`` and ``values`` of ``key``/``value``: an rclpy
    message or a rosbags one); :meth:`counts` is ``{node: {topic: {reason: n}}}``, sorted by node.
    """

    def __init__(self) -> None:
        self._latest: dict[str, tuple[float, dict[str, dict[str, int]]]] = {}

    def take(self, t_s: float, statuses) -> None:
        """One /diagnostics message stamped ``t_s`` [s] with ``statuses`` (its ``status`` list)."""
        for status in statuses:
            if status.name.startswith(DIAGNOSTICS_PREFIX) and t_s >= self._latest.get(status.name, (-math.inf,))[0]:
                self._latest[status.name] = (t_s, parse_counts((v.key, v.value) for v in status.values))

    def counts(self) -> dict[str, dict[str, dict[str, int]]]:
        return {name[len(DIAGNOSTICS_PREFIX):]: c for name, (_t, c) in sorted(self._latest.items())}
