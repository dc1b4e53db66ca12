"""Runs on Dask distributed, defined once: the cluster ``fgs sweep`` and ``fgs batch`` use (ROS-free).

:func:`map_as_completed` runs a function over items on a Dask cluster and yields ``(index, result)`` as
each finishes, with a progress line and ETA: an in-process ``LocalCluster`` of worker processes on the
machine's cores by default, an existing scheduler (``tcp://HOST:8786``), or a dask-jobqueue SLURM/PBS
cluster (:class:`JobQueue`: a scheduler in this process, its workers batch jobs).
"""
from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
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


FREEZE_PLUGIN = "fgs-freeze-worker-heap"
"""Name of the worker plugin of :func:`freeze_heap_plugin` on a cluster's scheduler."""


def freeze_heap_plugin():
    """A Dask ``WorkerPlugin`` that, as each worker starts (or when it is registered), collects the worker's
    garbage and moves every object it then holds into the garbage collector's permanent generation
    (``gc.freeze``): Dask's own heap (about 40 000 objects more than a plain process) is then no longer
    walked by the full collections a point's run triggers. Measured with benchmarks/sweep.py: without it a
    point took 10-15 % longer in a worker than in a plain loop. Freezing only what is alive at start-up
    leaks nothing a point makes."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class FreezeWorkerHeap(WorkerPlugin):
        name = FREEZE_PLUGIN
        idempotent = True   # once per cluster: another client of the same scheduler does not register it again

        def setup(self, worker):
            import gc
            gc.collect()
            gc.freeze()

    return FreezeWorkerHeap()


JOBQUEUES = {"slurm": "SLURMCluster", "pbs": "PBSCluster"}
"""Batch systems of :class:`JobQueue` and their dask-jobqueue cluster classes."""

_WALLTIME = re.compile(r"(\d+-)?\d+(:\d\d){0,2}")


class JobQueueError(ValueError):
    """A :class:`JobQueue` setting is not valid (the message names the option and what was expected)."""


@dataclass(frozen=True)
class JobQueue:
    """A dask-jobqueue cluster on a batch system: ``jobs`` batch jobs, each ``cores`` single-threaded Dask
    worker processes (one per core, as the local cluster) with ``memory`` between them.

    Attributes
    ----------
    system : {"slurm", "pbs"}
    jobs : int
        Batch jobs to submit (:meth:`SLURMCluster.scale` ``jobs=``).
    cores : int
        Cores per job, one worker process each.
    memory : str
        Memory per job, a size such as ``16GB`` or ``8GiB``.
    walltime : str, optional
        Per job, ``[D-]HH:MM:SS`` (default: dask-jobqueue's configuration).
    queue, account : str, optional
        The queue (SLURM partition) and the account to charge.
    interface : str, optional
        Network interface of the scheduler and workers (``ib0``); default: the host's address.
    job_extra_directives : tuple of str
        More ``#SBATCH`` / ``#PBS`` lines, e.g. ``--constraint=cpu``.

    Raises
    ------
    JobQueueError
        On construction, naming the CLI option (``--jobqueue``, ``--jobs``, ``--job-cores``, ...).
    """

    system: str
    jobs: int = 1
    cores: int = 1
    memory: str = "4GiB"
    walltime: str | None = None
    queue: str | None = None
    account: str | None = None
    interface: str | None = None
    job_extra_directives: tuple[str, ...] = ()

    def __post_init__(self):
        from dask.utils import parse_bytes
        if self.system not in JOBQUEUES:
            raise JobQueueError(f"--jobqueue {self.system!r}: expected one of {', '.join(JOBQUEUES)}")
        for opt, v in (("--jobs", self.jobs), ("--job-cores", self.cores)):
            if not (isinstance(v, int) and v > 0):
                raise JobQueueError(f"{opt} {v!r}: expected an integer > 0")
        try:
            ok = parse_bytes(self.memory) > 0
        except (ValueError, TypeError):
            ok = False
        if not ok:
            raise JobQueueError(f"--job-memory {self.memory!r}: expected a size such as 16GB or 8GiB")
        if self.walltime is not None and not _WALLTIME.fullmatch(self.walltime):
            raise JobQueueError(f"--job-walltime {self.walltime!r}: expected [D-]HH:MM:SS, e.g. 02:00:00")
        for opt, v in (("--job-queue", self.queue), ("--job-account", self.account),
                       ("--job-interface", self.interface)):
            if v is not None and (not v.strip() or any(ch.isspace() for ch in v)):
                raise JobQueueError(f"{opt} {v!r}: expected a name without spaces")


def worker_environment() -> list[str]:
    """Shell lines that give a batch job's workers :data:`WORKER_CONFIG` (``export`` of the thread limits
    and of Dask's ``DASK_*`` configuration variables): the job script's prologue."""
    lines = [f"export {k}={v}" for k, v in WORKER_CONFIG["distributed.nanny.pre-spawn-environ"].items()]
    for key, v in WORKER_CONFIG.items():
        if key != "distributed.nanny.pre-spawn-environ":
            name = "DASK_" + "__".join(part.upper().replace("-", "_") for part in key.split("."))
            lines.append(f"export {name}={v}")
    return lines


def jobqueue_cluster(spec: JobQueue):
    """The dask-jobqueue cluster of ``spec`` (``SLURMCluster`` or ``PBSCluster``), not yet scaled.

    Creating it starts its scheduler in this process (no dashboard); nothing is submitted until
    ``cluster.scale(jobs=spec.jobs)``. ``cluster.job_script()`` is the script each job runs. Close it when done.
    """
    import dask_jobqueue
    cls = getattr(dask_jobqueue, JOBQUEUES[spec.system])
    kw = dict(cores=spec.cores, processes=spec.cores, memory=spec.memory, job_name="fgs-worker",
              job_script_prologue=worker_environment(), job_extra_directives=list(spec.job_extra_directives),
              scheduler_options={"dashboard_address": None})
    kw.update({k: v for k, v in (("walltime", spec.walltime), ("queue", spec.queue), ("account", spec.account),
                                 ("interface", spec.interface)) if v is not None})
    return cls(**kw)


def options_problem(scheduler: str | None, workers: int | None) -> str | None:
    """Why ``--scheduler`` and ``--workers`` do not go together (the cluster behind a scheduler has its own
    workers, and a worker count would be silently ignored), or None."""
    if scheduler and workers is not None:
        return (f"--scheduler {scheduler} with --workers {workers}: expected one of them (the cluster behind the "
                "scheduler has its own workers; --workers sizes the local cluster made without --scheduler)")
    return None


def client(scheduler: str | None = None, workers: int | None = None, jobqueue: JobQueue | None = None,
           log: Callable[[str], None] | None = None):
    """A Dask client and the cluster it made; close both when done.

    Parameters
    ----------
    scheduler : str, optional
        Connect to this scheduler (``tcp://HOST:8786``); no cluster is made.
    workers : int, optional
        Else a new ``LocalCluster`` of this many worker processes (default: the cores), one thread each.
    jobqueue : JobQueue, optional
        Else a dask-jobqueue cluster (:func:`jobqueue_cluster`) with its ``jobs`` submitted.
    log : callable, optional
        Told where the jobs went (with ``jobqueue``).

    Returns
    -------
    (Client, cluster or None)
    """
    import dask
    from dask.distributed import Client, LocalCluster
    problem = options_problem(scheduler, workers)
    if problem:
        raise ValueError(problem)
    if scheduler:
        return _with_plugin(Client(scheduler)), None
    if jobqueue is not None:
        cluster = jobqueue_cluster(jobqueue)
        try:
            cluster.scale(jobs=jobqueue.jobs)
            if log:
                log(f"{jobqueue.system}: {jobqueue.jobs} job(s) of {jobqueue.cores} worker(s) submitted, scheduler "
                    f"{cluster.scheduler_address}; points start as the jobs do")
            return _with_plugin(Client(cluster)), cluster
        except BaseException:
            cluster.close()
            raise
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    try:
        return _with_plugin(Client(cluster)), cluster
    except BaseException:
        cluster.close()
        raise


def _with_plugin(c):
    """``c`` once its cluster's workers, present and to come, run :func:`freeze_heap_plugin` (closed on failure)."""
    try:
        c.register_plugin(freeze_heap_plugin())
    except BaseException:
        c.close()
        raise
    return c


def map_as_completed(func: Callable, items: Iterable, *, keys: Iterable[str], scheduler: str | None = None,
                     workers: int | None = None, jobqueue: JobQueue | None = None, what: str = "tasks",
                     log: Callable[[str], None] | None = None,
                     in_process: bool = False) -> Iterator[tuple[int, object]]:
    """``func(item)`` for every item on a Dask cluster (or in this process); yields ``(index of the item, result)``
    as each finishes.

    Parameters
    ----------
    func : callable
        Picklable, run in a worker process.
    items : iterable
    keys : iterable of str
        One unique Dask key per item (names the task in the scheduler).
    scheduler, workers, jobqueue
        See :func:`client`.
    what : str
        What the items are, for the progress line (``sweep: 12/48 points (25 %), 4.1 s, ETA 12 s``).
    log : callable, optional
        Progress lines, at most one a second and the last.
    in_process : bool
        Run the items one after another in this process, no cluster (``scheduler``, ``workers`` and ``jobqueue``
        unused): for work too small to repay a cluster's start (a few seconds), or a single item.
    """
    items, keys = list(items), list(keys)
    if not items:
        return
    t0, shown = time.monotonic(), 0.0

    def progress(n: int) -> None:
        nonlocal shown
        now = time.monotonic()
        if log and (now - shown > 1.0 or n == len(items)):
            eta = (now - t0) / n * (len(items) - n)
            log(f"{what}: {n}/{len(items)} ({100 * n / len(items):.0f} %), {now - t0:.1f} s, ETA {eta:.0f} s")
            shown = now

    if in_process:
        for n, item in enumerate(items, 1):
            yield n - 1, func(item)
            progress(n)
        return
    from dask.distributed import as_completed
    c, cluster = client(scheduler, workers, jobqueue, log)
    try:
        futures = c.map(func, items, key=keys, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for n, fut in enumerate(as_completed(futures), 1):
            yield index[fut.key], fut.result()
            progress(n)
    finally:
        c.close()
        if cluster is not None:
            cluster.close()
