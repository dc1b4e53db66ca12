"""Profiling a node's spin (``$FGS_PROFILE_DIR``): cProfile on the spinning thread's CPU clock, messages counted."""
from __future__ import annotations

PROFILE_ENV = 'FGS_PROFILE_DIR'   # set: every node profiles its spin (cProfile) into <dir>/<node>.prof


RECEIVED: dict = {}   # profiling: {(node, topic): messages received}


def _profiling() -> bool:
    import os
    return bool(os.environ.get(PROFILE_ENV))


def _cpu_now() -> tuple[float, float]:
    """(CPU seconds of the whole process, of this thread): the rest is the middleware's threads."""
    import resource
    import time
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime, time.thread_time()


def _profiler():
    """A running ``cProfile.Profile`` (timer: this thread's CPU time, so waiting costs nothing and the
    middleware's own threads are left out) when ``$FGS_PROFILE_DIR`` is set (benchmarks/profile_graph.py),
    else None."""
    if not _profiling():
        return None
    import cProfile
    import time
    prof = cProfile.Profile(time.thread_time)
    prof.enable()
    return prof


def _dump_counts(path, cpu0) -> None:
    """Beside the profile: the messages each node received per topic and the CPU seconds of the process and
    of the spinning thread over the spin."""
    import json
    cpu1 = _cpu_now()
    path.write_text(json.dumps({'received': [[n, t, c] for (n, t), c in sorted(RECEIVED.items())],
                                'process_cpu_s': cpu1[0] - cpu0[0], 'spin_thread_cpu_s': cpu1[1] - cpu0[1]}))


def _profile_path(nodes):
    """``<$FGS_PROFILE_DIR>/<node>.prof``; a composed process's is ``composed.prof``."""
    import os
    from pathlib import Path
    d = Path(os.environ[PROFILE_ENV])
    d.mkdir(parents=True, exist_ok=True)
    return d / f"{nodes[0].get_name() if len(nodes) == 1 else 'composed'}.prof"
