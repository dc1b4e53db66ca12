"""A node's signal handling: SIGINT/SIGTERM marked (never raised), SIGUSR1 dumps the Python stacks."""
from __future__ import annotations

import signal


class _Signalled:
    """Set by the node's own SIGINT/SIGTERM handler (rclpy's handler chains to it). A plain attribute,
    not a ``threading.Event``: ``Event.set`` takes a lock, and a second signal arriving inside it (the
    parent-death SIGTERM right after another) would deadlock the handler on that lock; the node then
    never exits (4 of 28 SIGKILLs of the launcher left a node running)."""

    flag = False

    @classmethod
    def is_set(cls) -> bool:
        return cls.flag


_SIGNALLED = _Signalled


def signalled() -> bool:
    """A SIGINT/SIGTERM reached this node (its handler, :func:`watch_signals`, ran)."""
    return _Signalled.is_set()


def _on_signal(signum, frame):
    """Mark the signal, raise nothing. rclpy's handler (in C, chained in front of this one) has its thread
    shut the context down at once; this one runs only when the main thread next runs Python code, which
    may be much later (a C call such as a publisher's creation returns first). A ``KeyboardInterrupt`` raised here, as
    Python does for SIGINT, then landed wherever that was: in the executor's destruction (an abort:
    "Destroying callback manager with callbacks remaining", exit -6), in a node's teardown after the
    start-up failed on the shut-down context (a traceback, exit -2), or after the process had
    finished (exit -2). :func:`~.spin.spin_node` and :func:`~.spin.spin_main` end on the mark or the context instead."""
    _Signalled.flag = True


def watch_signals() -> None:
    """Install the handler that marks a SIGINT/SIGTERM for :func:`~.spin.spin_node` (:func:`_on_signal`; before
    ``rclpy.init``, whose handler chains to it), and SIGUSR1 to print every thread's Python stack to stderr
    (the node's log): ``kill -USR1 PID`` on a node that hangs (the launcher does, before it escalates a
    stop: ``fgs_nodes.graph.processes.stop``)."""
    import faulthandler
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)
    faulthandler.register(signal.SIGUSR1, all_threads=True)


def ignore_signals() -> None:
    """While finalising (closing a bag): no further signal may interrupt it."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
