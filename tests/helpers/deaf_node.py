"""A stand-in for a node that does not stop on SIGINT (nor SIGTERM): for the launcher's stop escalation.

It installs the nodes' own signal machinery (:func:`fgs_nodes.nodes.signals.watch_signals`: SIGUSR1 dumps every
thread's Python stack to stderr), then ignores SIGINT and SIGTERM, says ``ready`` and waits forever in
:func:`wait_for_nothing` (the function a stack dump of it must name). Only SIGKILL ends it.

Run as ``python deaf_node.py [any arguments]`` (a node's ``--ros-args ...`` are accepted and ignored).
"""
import signal
import threading

from fgs_nodes.nodes import signals


def wait_for_nothing() -> None:
    """Block on an event nobody sets (in slices, so that the main thread keeps running Python)."""
    never = threading.Event()
    while not never.wait(0.05):
        pass


def main() -> None:
    signals.watch_signals()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    print('ready', flush=True)
    wait_for_nothing()


if __name__ == '__main__':
    main()
