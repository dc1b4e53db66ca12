"""Message helpers of the nodes: a stamp from a time, the stamp of a raw message, in-place reading of raw bytes."""
from __future__ import annotations

from builtin_interfaces.msg import Time

from ..core.timebase import stamp_from_s


def to_time(t_s: float) -> Time:
    """``builtin_interfaces/Time`` for ``t_s`` [s] (``core.timebase`` rounding)."""
    return stamp_from_s(t_s, Time)


def reading(read, callback, reject):
    """A raw subscription's callback that reads each message in place with ``read`` (an ``fgs_nodes.cdr`` reader:
    bytes -> view) and gives ``callback`` the view; bytes ``read`` refuses (``ValueError``: shorter than the
    fields they claim, a publisher of raw bytes on the topic) go to ``reject(reason, detail)`` instead, as
    ``'malformed'`` (counted and reported like every other bad input, :class:`~.inputs.InputChecks`)."""
    def cb(raw: bytes) -> None:
        try:
            view = read(raw)
        except ValueError as exc:   # fgs_nodes.cdr.CdrError, bag.step_ack_fields
            reject('malformed', f'{len(raw)} bytes: {exc}')
            return
        callback(view)
    return cb


def view_stamp(view) -> Time:
    """The ``header.stamp`` of a raw message read in place (an ``fgs_nodes.cdr`` view: ``sec``, ``nanosec``)."""
    return Time(sec=view.sec, nanosec=view.nanosec)
