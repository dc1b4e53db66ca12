"""Spinning nodes: the executor, the spin loop, and the jazzy-style main of a node executable."""
from __future__ import annotations

from typing import NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from .profiling import _cpu_now, _dump_counts, _profile_path, _profiler
from .signals import _SIGNALLED, _Signalled, signalled, watch_signals


def make_executor():
    """The executor nodes spin in: rclpy's EventsExecutor by default (about 4.5x less CPU per
    received message than the SingleThreadedExecutor here: 33 vs 148 us, measured with
    benchmarks/executors.py); ``FGS_EXECUTOR=single`` selects the SingleThreadedExecutor."""
    import os
    if os.environ.get('FGS_EXECUTOR', 'events') == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


OK_CHECK_S = 0.02   # [s] spin_node asks whether the context is still up at most this often (and after every idle wait)


def spin_node(node: Node | list, *, until=None, on_signal=None, wake_s: float = 0.1) -> None:
    """Spin ``node`` (or a list of nodes, all on one executor: a composed process) on :func:`make_executor`
    until shutdown, or until the future ``until`` is done.

    Loops ``spin_once`` with a timeout: the EventsExecutor runs no callbacks from a
    timeout-less ``spin_once`` (which is what ``rclpy.spin`` calls), and the timeout
    lets shutdown be seen. A SIGINT/SIGTERM ends the loop at its next turn: rclpy's
    handler shuts the context down (and wakes the executor), the node's own marks it
    (:func:`watch_signals`; it raises nothing). An exception from ``spin_once`` once a
    signal arrived or the context is down (a callback publishing on the shut-down
    context) is that shutdown, not a fault.

    ``on_signal`` (keyword only): ``on_signal(executor)`` is called when a signal ended the loop and the context
    is still up (no rclpy signal handler: :func:`init_ros` ``rclpy_signals=False``), to spin on in the same
    executor (the recorder's drain: events already queued in it are not lost to a new one). ``wake_s``
    (keyword only) [s]: the longest ``spin_once`` wait, so without rclpy's handler (which wakes the executor)
    the longest a signal waits to be seen.
    """
    nodes = list(node) if isinstance(node, (list, tuple)) else [node]
    context = nodes[0].context
    ex = make_executor()
    for n in nodes:
        ex.add_node(n)
    profiler = _profiler()
    cpu0 = _cpu_now() if profiler is not None else None
    import time
    monotonic = time.monotonic
    next_ok = 0.0
    try:
        while not (until is not None and until.done()) and not _Signalled.flag:
            now = monotonic()
            if now >= next_ok:   # rclpy.ok takes the context's lock: 5 % of a busy recorder's CPU, asked per message
                if not rclpy.ok(context=context):
                    break
                next_ok = now + OK_CHECK_S
            try:
                ex.spin_once(timeout_sec=wake_s)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception:
                if context.ok() and not _SIGNALLED.is_set():
                    raise
                return
        if on_signal is not None and _Signalled.flag and context.ok():
            on_signal(ex)
    finally:
        if profiler is not None:
            profiler.disable()
            path = _profile_path(nodes)
            profiler.dump_stats(str(path))
            _dump_counts(path.with_suffix('.json'), cpu0)
        for n in nodes:
            ex.remove_node(n)


def init_ros(args=None, *, rclpy_signals: bool = True) -> None:
    """``rclpy.init(args=args)``; a command line rcl refuses (a ``--params-file`` that is not a YAML parameter
    file: rcl's message names it) ends the process with that message on one line and exit code 2, no traceback.

    ``rclpy_signals=False`` (keyword only) installs no rclpy signal handler: a SIGINT/SIGTERM only marks the
    node (:func:`~.signals.watch_signals`), whose context stays up, so it can still take what waits in its
    readers (the recorder's drain); :func:`spin_node` ends within one ``spin_once`` timeout of the signal."""
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.signals import SignalHandlerOptions
    try:
        rclpy.init(args=args, signal_handler_options=None if rclpy_signals else SignalHandlerOptions.NO)
    except RCLError as exc:
        import os
        import sys
        print(f'{os.path.basename(sys.argv[0])}: ' + ' '.join(str(exc).split()), file=sys.stderr, flush=True)
        exit_process(2)


def spin_main(node_cls, args=None) -> None:
    """The jazzy-style main: init, construct, spin until Ctrl-C / shutdown, clean up."""
    watch_signals()
    init_ros(args)
    node = None
    try:
        node = node_cls()
        node.announce()
        spin_node(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:   # a signal during the start-up: the context was shut down under the node's creation
        if rclpy.ok() and not signalled():
            raise
    finally:
        if node is not None:
            node.stop_threads()
            node.destroy_node()
        rclpy.try_shutdown()
    exit_process(0)


def exit_process(code: int = 0) -> NoReturn:
    """End a node process with exit ``code``, its nodes destroyed and rclpy shut down: the ``atexit``
    handlers run (the event traces of ``FGS_TRACE_DIR`` are written there, a coverage run's data too),
    stdout and stderr are flushed, then ``os._exit`` — without the interpreter's teardown of every
    module, which took about 0.2 s of each node's stop."""
    import atexit
    import os
    import sys
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a closed or broken pipe: nothing more to say
            pass
    os._exit(code)
