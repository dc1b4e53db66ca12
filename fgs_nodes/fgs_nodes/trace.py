"""Event traces of a run (``$FGS_TRACE_DIR``, ``benchmarks/chain_trace.py``): where a lockstep frame's wall time goes.

With ``$FGS_TRACE_DIR`` set, every node of the graph appends one line per event to ``<dir>/<node>.trace``:
``<CLOCK_MONOTONIC ns> <event> <topic>``, the events being

* ``cb0`` / ``cb1``: a lockstep subscription callback starts / ends (its blocks sent), on the wire topic;
* ``pub0`` / ``pub1``: a publish call starts / returns, on the canonical topic (a block's on the carried topic).

CLOCK_MONOTONIC is one clock for every process of the machine, so the traces of a run merge. Unset (the default),
nothing is traced and the nodes run the code they run untraced (no wrapper is installed).

:func:`frame_chain` follows the lockstep loop's critical path once per estimate, through the four processes a
frame has to cross (estimator -> controller -> plant -> camera -> estimator), and splits it into the time each
spends computing, publishing, and the hop from one process's publish to the next one's callback.
"""
from __future__ import annotations

import atexit
import bisect
import os
import time
from pathlib import Path
from typing import Optional

from . import topics as T

TRACE_ENV = 'FGS_TRACE_DIR'
SUFFIX = '.trace'


class Tracer:
    """Appends ``<monotonic ns> <event> <topic>`` lines to ``path`` (buffered; flushed when the process exits)."""

    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, 'a', encoding='utf-8', buffering=1 << 16)
        self._write = self._file.write
        self._now = time.monotonic_ns
        atexit.register(self.close)

    def __call__(self, event: str, topic: str) -> None:
        self._write(f'{self._now()} {event} {topic}\n')

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def tracer(node_name: str) -> Optional[Tracer]:
    """The node's :class:`Tracer` when ``$FGS_TRACE_DIR`` is set (``<dir>/<node_name>.trace``), else None.

    Raises
    ------
    OSError
        The folder or the file cannot be created.
    """
    d = os.environ.get(TRACE_ENV)
    return Tracer(Path(d) / f'{node_name}{SUFFIX}') if d else None


def check_dir(directory) -> None:
    """Make the trace folder ``directory`` (``$FGS_TRACE_DIR``) before a run starts.

    Raises
    ------
    ValueError
        It cannot be created or written, naming the variable, the path and why.
    """
    try:
        Path(directory).mkdir(parents=True, exist_ok=True)
        if not os.access(directory, os.W_OK):
            raise PermissionError(13, 'Permission denied', str(directory))
    except OSError as exc:
        raise ValueError(f'{TRACE_ENV}={directory}: cannot create or write the trace folder '
                         f'({exc.strerror or exc})') from None


class TracedPublisher:
    """A publisher whose ``publish`` is traced (``pub0`` / ``pub1`` on ``topic``); everything else is the
    wrapped publisher's."""

    def __init__(self, publisher, topic: str, trace: Tracer):
        self._publisher, self._topic, self._trace = publisher, topic, trace

    def publish(self, msg) -> None:
        self._trace('pub0', self._topic)
        self._publisher.publish(msg)
        self._trace('pub1', self._topic)

    def __getattr__(self, name):
        return getattr(self._publisher, name)


def read_traces(directory) -> dict[str, list[tuple[int, str, str]]]:
    """``{node: [(t_ns, event, topic), ...]}`` from the ``*.trace`` files of ``directory``, each in time order.

    Raises
    ------
    ValueError
        A line that is not ``<int> <event> <topic>`` (naming the file and line).
    """
    out = {}
    for path in sorted(Path(directory).glob(f'*{SUFFIX}')):
        events = []
        with open(path, encoding='utf-8') as f:
            for i, line in enumerate(f, 1):
                parts = line.split()
                if len(parts) != 3 or not parts[0].isdigit():
                    raise ValueError(f'{path}:{i}: expected "<ns> <event> <topic>", got {line.rstrip()!r}')
                events.append((int(parts[0]), parts[1], parts[2]))
        events.sort()
        out[path.name[:-len(SUFFIX)]] = events
    return out


CHAIN_SEGMENTS = (   # a frame's critical path, in order: (name, from -> to)
    ('estimator publish', 'publishing the Estimate block -> it returns (or the controller starts, if sooner)'),
    ('hop estimator -> controller', '-> the controller callback starts'),
    ('controller compute', '-> publishing the FsmState block'),
    ('controller publish', '-> it returns (or the plant starts)'),
    ('hop controller -> plant', '-> the plant callback starts'),
    ('plant compute', '-> publishing the cameras\' truth block (topics.CAMERA_TRUTH: their points traced)'),
    ('plant publish', '-> it returns (or the framing camera starts)'),
    ('hop plant -> camera', '-> the framing camera\'s callback starts'),
    ('camera compute', '-> publishing the Centroid (exposure, readout)'),
    ('camera publish centroid', '-> it returns'),
    ('camera ack', '-> its StepAck published (or the estimator starts on it)'),
    ('hop camera -> estimator', '-> the estimator\'s ack callback starts'),
    ('estimator compute', '-> publishing the next Estimate block'),
)


def frame_chain(traces: dict, cameras, *, estimator: str = 'estimator', controller: str = 'fsm_controller',
                plant: str = 'optics_plant', skip: float = 0.2) -> dict[str, list[float]]:
    """A lockstep frame's critical path, segment by segment (:data:`CHAIN_SEGMENTS`), in microseconds.

    From each Estimate block the estimator starts to publish (the first and last ``skip`` of the run's left out:
    start-up and wind-down) the path is followed forward: the controller's next callback on the Estimate blocks,
    its FsmState publish, the plant's next callback on those, its publish of the cameras' truth, then, back from the
    estimator's next Estimate publish, the ack callback before it and the camera whose Centroid was published
    last before that ack (the framing camera): its callback on the truth, its Centroid and StepAck publishes.
    A receiver may start before the publish call that woke it returns: the publish then ends, on the path, where
    the receiver starts (what is left of the call runs beside it), so the segments add up to the frame. A path
    that cannot be followed in order (an Estimate with no frame behind it) is skipped.

    Parameters
    ----------
    traces : dict
        :func:`read_traces`'s ``{node: events}``.
    cameras : sequence of str
        The estimator's input cameras (node names).

    Returns
    -------
    dict
        ``{segment: [us per frame]}`` plus ``'frame'``: from one Estimate publish starting to the next; every list
        has one value per frame followed, in time order.
    """
    def times(node, event, topic):
        return [t for t, e, tp in traces.get(node, ()) if e == event and tp == topic]

    def after(ts, t):
        i = bisect.bisect_left(ts, t)
        return ts[i] if i < len(ts) else None

    def before(ts, t):
        i = bisect.bisect_right(ts, t)
        return ts[i - 1] if i else None

    est_block, state_block, truth_block = (T.block_topic(t) for t in (T.ESTIMATE, T.FSM_STATE, T.CAMERA_TRUTH))
    e_pub0, e_pub1 = times(estimator, 'pub0', T.ESTIMATE), times(estimator, 'pub1', T.ESTIMATE)
    e_ack = times(estimator, 'cb0', T.LOCKSTEP_ACK)
    c_cb = times(controller, 'cb0', est_block)
    c_pub0, c_pub1 = times(controller, 'pub0', T.FSM_STATE), times(controller, 'pub1', T.FSM_STATE)
    p_cb = times(plant, 'cb0', state_block)
    p_pub0, p_pub1 = times(plant, 'pub0', T.CAMERA_TRUTH), times(plant, 'pub1', T.CAMERA_TRUTH)
    cams = [(times(c, 'cb0', truth_block), times(c, 'pub0', T.centroid_topic(c)),
             times(c, 'pub1', T.centroid_topic(c)), times(c, 'pub1', T.LOCKSTEP_ACK)) for c in cameras]
    out = {name: [] for name, _ in CHAIN_SEGMENTS}
    out['frame'] = []
    n = len(e_pub0)
    for i in range(int(skip * n), min(n - 1, int((1 - skip) * n))):
        e0, e0_next = e_pub0[i], e_pub0[i + 1]
        e1 = after(e_pub1, e0)
        c0 = after(c_cb, e0)
        cs0 = c0 and after(c_pub0, c0)
        cs1 = cs0 and after(c_pub1, cs0)
        p0 = cs0 and after(p_cb, cs0)
        pt0 = p0 and after(p_pub0, p0)
        pt1 = pt0 and after(p_pub1, pt0)
        ack = before(e_ack, e0_next)
        if None in (e1, c0, cs0, cs1, p0, pt0, pt1, ack) or not pt0 < ack:
            continue
        framing = None   # the camera whose centroid was the last one published before the ack
        for f_cb, f_pub0, f_pub1, f_ack in cams:
            fc1 = before(f_pub1, ack)
            if fc1 is not None and fc1 > pt0 and (framing is None or fc1 > framing[2]):
                framing = (before(f_cb, fc1), before(f_pub0, fc1), fc1, after(f_ack, fc1))
        if framing is None or None in framing:
            continue
        f0, fc0, fc1, fa1 = framing
        marks = (e0, min(e1, c0), c0, cs0, min(cs1, p0), p0, pt0, min(pt1, f0), f0, fc0, fc1, min(fa1, ack), ack,
                 e0_next)
        if any(b < a for a, b in zip(marks, marks[1:])):
            continue
        for (name, _), a, b in zip(CHAIN_SEGMENTS, marks, marks[1:]):
            out[name].append((b - a) / 1e3)
        out['frame'].append((e0_next - e0) / 1e3)
    return out
