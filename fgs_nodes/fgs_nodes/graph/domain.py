"""The ROS_DOMAIN_ID of a run: the lease the launcher and the tests share, and the claim of an id by a graph.

* the lease (an exclusive flock on ``<lock dir>/fgs-ros-domain-<id>.lock``): :func:`lease_domain`;
* the claim of an id by a graph, which refuses a second one naming the first:
  :func:`claim_domain`, :func:`domain_holder`, :class:`DomainBusy`.

A node holds its launcher's claim (an inherited flock fd, :attr:`DomainLease.inherit_fds`) until it
exits, so no next run can start on the domain while it is still there.
"""
from __future__ import annotations

import fcntl
import itertools
import json
import os
import time
from typing import Optional

DOMAIN_MIN, DOMAIN_MAX = 1, 101
_counter = itertools.count()


class DomainBusy(RuntimeError):
    """The ROS_DOMAIN_ID is claimed by another fgs run (or its nodes are still stopping).

    Attributes
    ----------
    domain_id : int
    holder : dict
        What the holder wrote into the claim file (``pid``, ``command``, ``scenario``,
        ``run_dir``, ``started``); empty if unknown.
    """

    def __init__(self, domain_id: int, holder: dict):
        self.domain_id, self.holder = domain_id, dict(holder or {})
        super().__init__(f'domain {domain_id} is in use by {describe_holder(self.holder)}: choose another '
                         f'--domain-id (or none, to lease a free one), or --share-domain to run beside it')


def describe_holder(holder: dict) -> str:
    """``fgs run superbit_multi (pid 123, run folder runs/x)`` from a claim file's content."""
    if not holder:
        return 'another fgs run (unknown)'
    what = [f'pid {holder["pid"]}'] if 'pid' in holder else []
    if holder.get('namespace') not in (None, '/'):
        what.append(f'namespace {holder["namespace"]}')
    if holder.get('run_dir'):
        what.append(f'run folder {holder["run_dir"]}')
    if 'pid' in holder and not _pid_alive(holder['pid']):
        what.append('its launcher has exited; its nodes are still stopping')
    return f'{holder.get("command", "fgs run")} {holder.get("scenario", "?")} ({", ".join(what)})'


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError):
        return False
    return True


def _lock_path(domain_id: int, kind: str = '') -> str:
    lock_dir = os.environ.get('FGS_DOMAIN_LOCK_DIR', '/tmp')
    return os.path.join(lock_dir, f'fgs-ros-domain-{int(domain_id)}{kind}.lock')


def _try_flock(path: str, op: int) -> Optional[int]:
    """An fd of ``path`` locked with ``op | LOCK_NB`` (close-on-exec), or None if someone else holds it."""
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, op | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _run_kind(namespace: Optional[str]) -> str:
    """The claim file's suffix: one claim per (domain, namespace); the root namespace keeps ``.run``."""
    from .. import topics as T
    ns = T.normalize_namespace(namespace)
    return '.run' if ns == '/' else '.run.ns' + ns.replace('/', '.')


def domain_holder(domain_id: int, namespace: Optional[str] = '/') -> Optional[dict]:
    """Who claims ``domain_id`` for ``namespace`` (an fgs run, an fgs hil, or the nodes of a launcher
    that died): the content of its claim file (see :func:`claim_domain`), ``{}`` if unreadable; None if
    unclaimed. Graphs in different namespaces do not share a topic, so each (domain, namespace) is claimed
    apart."""
    path = _lock_path(domain_id, _run_kind(namespace))
    fd = _try_flock(path, fcntl.LOCK_SH)
    if fd is not None:
        os.close(fd)  # closing our own description drops only our lock
        return None
    try:
        with open(path, encoding='utf-8') as f:
            return json.loads(f.read() or '{}')
    except (OSError, ValueError):
        return {}


class DomainLease:
    """A held ROS_DOMAIN_ID: the lease (an exclusive flock on ``<lock dir>/fgs-ros-domain-<id>.lock``,
    "this id is taken", the scheme of :func:`lease_domain` and the tests) and/or the run claim (a flock
    on ``fgs-ros-domain-<id>.run.lock``, "an FGS graph is on this id": :func:`claim_domain`).

    The claim's fd is handed to every node process (:attr:`inherit_fds`, see :func:`~.processes.spawn`): an
    inherited fd shares the open file description and so the lock, which the kernel releases only
    when the last of the launcher and its nodes has closed it, i.e. has exited. A launcher killed by
    SIGKILL thus keeps its domain claimed until its nodes (stopped by their parent-death signal) are
    gone. For the same reason :meth:`release` closes the claim fd and never ``LOCK_UN``s it (that would
    drop the lock for the nodes as well).

    Attributes
    ----------
    domain_id : int
        The leased id, in ``DOMAIN_MIN..DOMAIN_MAX``.
    shared : bool
        The claim is shared (``--share-domain``: other sharing runs may claim it too).
    """

    def __init__(self, domain_id: int, fd: Optional[int] = None, *, run_fd: Optional[int] = None,
                 shared: bool = False):
        self.domain_id, self._fd, self._run_fd, self.shared = domain_id, fd, run_fd, shared

    @property
    def inherit_fds(self) -> tuple:
        """The fds node processes keep open (the claim), ``()`` if there is no claim."""
        return () if self._run_fd is None else (self._run_fd,)

    def release(self) -> None:
        """Give the id back (idempotent). Call it once the nodes are gone (:func:`~.processes.stop`)."""
        if self._run_fd is not None:
            if not self.shared:
                try:
                    os.ftruncate(self._run_fd, 0)  # the holder's note; we hold it exclusively
                except OSError:
                    pass
            os.close(self._run_fd)
            self._run_fd = None
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def _claim_fd(domain_id: int, shared: bool, info: Optional[dict], namespace: Optional[str] = '/') -> Optional[int]:
    fd = _try_flock(_lock_path(domain_id, _run_kind(namespace)), fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
    if fd is not None and info is not None:
        note = json.dumps({'pid': os.getpid(), 'domain_id': int(domain_id), 'shared': shared, 'namespace': namespace,
                           'started': time.strftime('%Y-%m-%dT%H:%M:%S'), **info}).encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, note, 0)
    return fd


def claim_domain(domain_id: int, *, info: Optional[dict] = None, shared: bool = False,
                 namespace: Optional[str] = '/') -> DomainLease:
    """Claim ``domain_id`` for a graph, without waiting (what ``fgs run --domain-id N`` does).

    Parameters
    ----------
    domain_id : int
    info : dict, optional
        Keyword only: written (as JSON, with ``pid`` and ``started``) into the claim file, so that a
        refused run can name this one, e.g. ``{'command': 'fgs run', 'scenario': ..., 'run_dir': ...}``.
    shared : bool
        Keyword only: a shared claim (``--share-domain``): succeeds beside other shared claims; if the
        domain is claimed exclusively, no claim is held (``inherit_fds`` empty) and the caller relies
        on the coordinator's traffic check alone.
    namespace : str
        Keyword only: the graph's ROS namespace; graphs in different namespaces claim the same domain
        apart (they share no topic).

    Returns
    -------
    DomainLease
        Holding only the claim (the caller, e.g. a test, may hold the id's lease itself).

    Raises
    ------
    DomainBusy
        Not shared, and another run (or the nodes of one whose launcher died) holds it.
    """
    for attempt in range(5):
        fd = _claim_fd(domain_id, shared, info, namespace)
        if fd is not None:
            return DomainLease(int(domain_id), run_fd=fd, shared=shared)
        if shared:
            return DomainLease(int(domain_id), shared=True)
        holder = domain_holder(domain_id, namespace)
        if holder:  # an empty note: a lease_domain check of a moment, or a claim being written; retry
            raise DomainBusy(int(domain_id), holder)
        time.sleep(0.01)
    raise DomainBusy(int(domain_id), domain_holder(domain_id, namespace) or {})


def lease_domain(*, claim: Optional[dict] = None, namespace: Optional[str] = '/') -> DomainLease:
    """A ROS_DOMAIN_ID no other flock-honouring process (launcher or test) holds, and no graph claims.

    The lock files live in ``$FGS_DOMAIN_LOCK_DIR`` (default ``/tmp``); the
    search starts at a pid-derived offset to keep contention low.

    Parameters
    ----------
    claim : dict, optional
        Keyword only: also claim the id for a graph (:func:`claim_domain`, exclusive, with this note).
    namespace : str
        Keyword only: the graph's namespace, for the claim.

    Returns
    -------
    DomainLease
        Call :meth:`DomainLease.release` when the run is over.

    Raises
    ------
    RuntimeError
        If every id in ``DOMAIN_MIN..DOMAIN_MAX`` is leased.
    """
    n = DOMAIN_MAX - DOMAIN_MIN + 1
    start = (os.getpid() * 53 + next(_counter) * 11) % n
    for k in range(n):
        did = DOMAIN_MIN + (start + k) % n
        fd = _try_flock(_lock_path(did), fcntl.LOCK_EX)
        if fd is None:
            continue
        if claim is not None:
            run_fd = _claim_fd(did, False, claim, namespace)
            if run_fd is not None:
                return DomainLease(did, fd, run_fd=run_fd)
        elif domain_holder(did) is None:  # the orphans of a killed run may still hold the claim
            return DomainLease(did, fd)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
    raise RuntimeError(f'all ROS domain ids {DOMAIN_MIN}..{DOMAIN_MAX} are leased')
