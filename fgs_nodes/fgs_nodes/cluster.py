"""Runs on Dask distributed, defined once: the cluster ``fgs sweep`` and ``fgs batch`` use (ROS-free).

:func:`map_as_completed` runs a function over items on a Dask cluster and yields ``(index, result)`` as
each finishes, with a progress line and ETA: an in-process ``LocalCluster`` of worker processes on the
machine's cores by default, or an existing scheduler (``tcp://HOST:8786``; dask-jobqueue's SLURM/PBS
clusters give such an address).
"""
from __future__ import annotations

import os
import time
from typing import Callable, Iterable, Iterator

# Worker settings for engine runs (pure Python + small numpy arrays), measured with benchmarks/sweep.py:
# Dask's default MALLOC_TRIM_THRESHOLD_=65536 for its workers made every point 15-20 % slower (glibc's
# dynamic mmap threshold is off once it is set), the statistical profiler takes the GIL every 10 ms, and
# the 20 ms event-loop tick wakes the worker's event loop 50 times a second.
WORKER_CONFIG = {
    "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1},
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def client(scheduler: str | None = None, workers: int | None = None):
    """``(Client, LocalCluster or None)``: connected to ``scheduler``, or to a new local cluster of ``workers``
    worker processes (default: the cores), one thread each. Close both when done."""
    import dask
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler), None
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    return Client(cluster), cluster


def map_as_completed(func: Callable, items: Iterable, *, keys: Iterable[str], scheduler: str | None = None,
                     workers: int | None = None, what: str = "tasks",
                     log: Callable[[str], None] | None = None) -> Iterator[tuple[int, object]]:
    """``func(item)`` for every item on a Dask cluster; yields ``(index of the item, result)`` as each finishes.

    Parameters
    ----------
    func : callable
        Picklable, run in a worker process.
    items : iterable
    keys : iterable of str
        One unique Dask key per item (names the task in the scheduler).
    scheduler, workers
        See :func:`client`.
    what : str
        What the items are, for the progress line (``sweep: 12/48 points (25 %), 4.1 s, ETA 12 s``).
    log : callable, optional
        Progress lines, at most one a second and the last.
    """
    from dask.distributed import as_completed
    items, keys = list(items), list(keys)
    if not items:
        return
    c, cluster = client(scheduler, workers)
    t0, shown = time.monotonic(), 0.0
    try:
        futures = c.map(func, items, key=keys, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for n, fut in enumerate(as_completed(futures), 1):
            yield index[fut.key], fut.result()
            now = time.monotonic()
            if log and (now - shown > 1.0 or n == len(items)):
                eta = (now - t0) / n * (len(items) - n)
                log(f"{what}: {n}/{len(items)} ({100 * n / len(items):.0f} %), {now - t0:.1f} s, ETA {eta:.0f} s")
                shown = now
    finally:
        c.close()
        if cluster is not None:
            cluster.close()
