"""Starting, supervising and stopping node processes: the one place that knows how.

Every node is its own process, started like ``ros2 run`` does: the executable
under ``lib/fgs_nodes/`` with ``--ros-args -r __node:=<name> --params-file
<run>/params/<name>.yaml``, in its own session (so a signal reaches its
children too), stdout and stderr into ``<run>/logs/<name>.log`` and, if asked,
echoed to stderr as ``[name] line``. Stopping is SIGINT -> SIGTERM -> SIGKILL
with timeouts, like ROS 2 launch. A node never outlives its launcher: it gets
SIGTERM when the launcher process dies, however (``PR_SET_PDEATHSIG``, set by
the one spawner thread, :class:`_Spawner`), and it holds the launcher's domain
claim (an inherited flock fd) until it exits, so no next run can start on the
domain while it is still there.

Used by :func:`fgs_nodes.graph.run.run_scenario` (``fgs run``),
:func:`fgs_nodes.replay.hil.run_hil` (``fgs hil``), the ROS 2 launch file and
the tests. No rclpy here: this module only spawns processes.

The rules said once:

* the ROS environment of a run: :func:`ros_env`;
* the params file and ``use_sim_time`` (true in lockstep for every node but
  ``lockstep_clock``, which publishes ``/clock``): :func:`write_params`;
* when a run is over (a node died, the clock finished, the recorder completed
  the bag, the time ran out): :func:`supervise`;
* the ROS_DOMAIN_ID lease the launcher and the tests share: :func:`lease_domain`;
  the claim of an id by a graph, which refuses a second one naming the first:
  :func:`claim_domain`, :func:`domain_holder`;
* a domain that already carries another graph (the coordinator's
  ``GRAPH_CONFLICT``): :func:`await_domain_clear`, :func:`supervise`,
  :func:`conflict_message`.
"""
from __future__ import annotations

import ctypes
import fcntl
import itertools
import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Optional

import yaml

from ..core.params import TIME_MODES

REPO = Path(__file__).resolve().parents[3]
DOMAIN_MIN, DOMAIN_MAX = 1, 101
SIGINT_TIMEOUT_S = 5.0
SIGTERM_TIMEOUT_S = 3.0
SIGKILL_TIMEOUT_S = 5.0
RECORDER_GRACE_S = 30.0
CLOCK_NODE = 'lockstep_clock'
RECORDER_NODE = 'recorder'
CONFLICT_EXIT = 4              # the coordinator's exit code after GRAPH_CONFLICT (another graph on the domain)
PROBE_ENV = 'FGS_DOMAIN_PROBE_S'   # the coordinator's env: watch the domain alone this long [s], then DOMAIN_CLEAR
SHARE_PROBE_S = 3.0            # [s] the probe of a --share-domain run: Fast DDS discovery of a busy graph took
#                                up to 2.1 s on 2 loaded cores (time until a new participant saw every node)
_counter = itertools.count()


# ---------------------------------------------------------------- domain lease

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

    The claim's fd is handed to every node process (:attr:`inherit_fds`, see :func:`spawn`): an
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
        """Give the id back (idempotent). Call it once the nodes are gone (:func:`stop`)."""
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


# ---------------------------------------------------------------- environment, run folder, params

def ros_env(domain_id: int, *, extra: Optional[dict] = None) -> dict:
    """The environment of a node process: ``os.environ`` plus the run's ROS settings.

    Parameters
    ----------
    domain_id : int
        ``ROS_DOMAIN_ID`` of the run.
    extra : dict, optional
        Applied last, over everything (e.g. a test's ``FGS_*`` switches).

    Returns
    -------
    dict
        A new dict (``os.environ`` is not changed): ``ROS_DOMAIN_ID``,
        ``PYTHONUNBUFFERED=1`` (output is line by line), and, unless already
        set, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
        ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``.
    """
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(int(domain_id)), 'PYTHONUNBUFFERED': '1'})
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.update({k: str(v) for k, v in (extra or {}).items()})
    return env


def prepare_run_dir(out_dir, scenario, *, allow_non_empty: bool = True) -> Path:
    """Create a run folder with ``params/``, ``logs/`` and the resolved ``scenario.yaml``.

    Parameters
    ----------
    out_dir : path
        The run folder (created with its parents).
    scenario : Scenario
        Written as ``scenario.yaml`` (``Scenario.to_yaml()``).
    allow_non_empty : bool
        Keyword only. False (``fgs run`` without ``--force``): an existing folder that is not
        empty is refused. True (``--force``, and the default for library callers): it is used.

    Raises
    ------
    FileExistsError
        If it already holds a ``bag/`` (a run never overwrites a recording, not even with
        ``--force``), or it is not empty and ``allow_non_empty`` is False.
    OSError
        The folder cannot be created or written (read-only, full disk).
    """
    run_dir = Path(out_dir)
    if (run_dir / 'bag').exists():
        raise FileExistsError(f'{run_dir / "bag"} already exists: a run never overwrites a recording '
                              '(not even with --force); choose a new --out folder')
    if not allow_non_empty and run_dir.is_dir() and any(run_dir.iterdir()):
        raise FileExistsError(f'{run_dir} exists and is not empty; choose a new --out folder, or pass --force '
                              '(which uses it but still never overwrites a bag)')
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / 'params').mkdir(exist_ok=True)
    (run_dir / 'logs').mkdir(exist_ok=True)
    (run_dir / 'scenario.yaml').write_text(scenario.to_yaml())
    return run_dir


def executable(name) -> Path:
    """The node executable ``<prefix>/lib/fgs_nodes/<name>``.

    Parameters
    ----------
    name : str or path
        An executable name (searched in ``AMENT_PREFIX_PATH``, then the repo's
        ``ros2_ws/install``), or a path to an executable file (used as is).

    Raises
    ------
    FileNotFoundError
        If there is no such executable (the workspace is not built).
    """
    if os.sep in str(name):
        p = Path(name)
        if p.is_file():
            return p
        raise FileNotFoundError(f'executable {name} not found')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        p = Path(prefix) / 'lib' / 'fgs_nodes' / name
        if prefix and p.is_file():
            return p
    p = REPO / 'ros2_ws' / 'install' / 'fgs_nodes' / 'lib' / 'fgs_nodes' / name
    if p.is_file():
        return p
    raise FileNotFoundError(f'executable {name} not found under lib/fgs_nodes (run make setup)')


@dataclass
class NodeSpec:
    """One node process of a run.

    Attributes
    ----------
    name : str
        The ROS node name (``__node:=``); also the params and log file names.
    exe : str
        The executable (see :func:`executable`), e.g. ``fsc_camera`` for every camera.
    params : dict
        ROS parameters, ``{name: value}`` (without ``use_sim_time``).
    namespace : str
        The node's ROS namespace (``__ns:=``; ``'/'``, the default, adds no remap): every FGS topic
        moves with it (:mod:`fgs_nodes.topics`).
    prefix : tuple of str
        Put before the command line, e.g. ``('ip', 'netns', 'exec', 'sim')`` to run the node in a network
        namespace (the command must ``exec`` the node, so signals and the parent-death signal reach it).
    children : tuple of NodeSpec
        A composed process (``exe`` ``composed``, :mod:`fgs_nodes.nodes.composed`): the nodes it holds, each
        with its own params file; ``params`` is then unused.
    cpus : tuple of int
        The CPUs the process may run on (``sched_setaffinity`` before exec, inherited by every thread and
        by a prefix command's exec); empty: wherever the launcher may (``fgs run --pin-cpus``:
        :func:`fgs_nodes.graph.run.cpu_plan`).
    """
    name: str
    exe: str
    params: dict = field(default_factory=dict)
    namespace: str = '/'
    prefix: tuple = ()
    children: tuple = ()
    cpus: tuple = ()


def uses_sim_time(node: str, time_mode: str) -> bool:
    """``use_sim_time`` of a node: true in lockstep for every node but the clock (it publishes ``/clock``)."""
    if time_mode not in TIME_MODES:
        raise ValueError(f'time_mode: expected lockstep or realtime, got {time_mode!r}')
    return time_mode == 'lockstep' and node != CLOCK_NODE


def params_document(node: str, params: dict, *, use_sim_time: bool) -> dict:
    """A ``--params-file`` document ``{'/**': {ros__parameters: {...}}}`` of ``params`` (nested dicts are
    nested parameters: ``{'camera': {'fsc1': {...}}}`` declares ``camera.fsc1.*``). Keyed ``/**`` (every
    node, any namespace), since each node gets a file of its own: it applies whatever the node's name
    or namespace (``ros2 run ... --ros-args -r __ns:=/bench1 --params-file <file>``); ``node`` names
    the node in error messages.

    Empty lists are left out: rcl's YAML parser cannot type them, and the node's declared default
    is ``[]``. A non-finite number is an error (``ValueError`` naming it): a params file carries what
    the scenario says or nothing.
    """
    def clean(d: dict, where: str) -> dict:
        out = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out[k] = clean(v, f'{where}{k}.')
            elif isinstance(v, (list, tuple)):
                if len(v) == 0:
                    continue
                if any(isinstance(x, float) and not math.isfinite(x) for x in v):
                    raise ValueError(f'{node}: parameter {where}{k}: non-finite value in {list(v)}')
                out[k] = list(v)
            else:
                if isinstance(v, float) and not math.isfinite(v):
                    raise ValueError(f'{node}: parameter {where}{k}: non-finite value {v}')
                out[k] = v
        return out
    body = clean(params, '')
    body['use_sim_time'] = bool(use_sim_time)
    return {'/**': {'ros__parameters': body}}


def write_params(run_dir, spec: NodeSpec, *, time_mode: str) -> Path:
    """Write the node's ``--params-file``: ``<run_dir>/params/<name>.yaml``.

    Parameters
    ----------
    run_dir : path
        The run folder (``params/`` is created if missing).
    spec : NodeSpec
        The node; its ``params`` are written with ``use_sim_time`` added.
    time_mode : {"lockstep", "realtime"}
        Keyword only; decides ``use_sim_time`` (:func:`uses_sim_time`).

    Returns
    -------
    Path
        The file, a ``{'/**': {ros__parameters: {...}}}`` YAML document
        (:func:`params_document`).
    """
    sim = uses_sim_time(spec.name, time_mode)
    pf = Path(run_dir) / 'params' / f'{spec.name}.yaml'
    pf.parent.mkdir(parents=True, exist_ok=True)
    pf.write_text(yaml.safe_dump(params_document(spec.name, spec.params, use_sim_time=sim), sort_keys=False))
    return pf


def node_command(spec: NodeSpec, params_file) -> list[str]:
    """The ``ros2 run``-style command line of a node: ``[prefix] exe --ros-args -r __node:=<name>
    [-r __ns:=<ns> -r /clock:=<ns>/clock] --params-file <file>`` (:func:`fgs_nodes.topics.node_remaps`);
    of a composed process (``spec.children``; ``params_file`` one per child, in order): ``[prefix] composed
    --node <name>=<type>=<file> ... --namespace <ns>``.

    In a namespace, rclpy's sim-time subscription (the absolute ``/clock``) is remapped to the
    namespace's clock, the one the graph's coordinator publishes (:func:`fgs_nodes.topics.resolved`).
    """
    from .. import topics as T
    if spec.children:   # a composed process: its nodes' own params files (written by start_nodes)
        nodes = [a for c, pf in zip(spec.children, params_file) for a in ('--node', f'{c.name}={c.exe}={pf}')]
        return [*map(str, spec.prefix), str(executable(spec.exe)), *nodes, '--namespace',
                T.normalize_namespace(spec.namespace)]
    return [*map(str, spec.prefix), str(executable(spec.exe)), '--ros-args', *T.node_remaps(spec.name, spec.namespace),
            '--params-file', str(params_file)]


# ---------------------------------------------------------------- processes

def _signal_group(popen: subprocess.Popen, sig: int) -> None:
    if popen.poll() is None:
        try:
            os.killpg(popen.pid, sig)
        except ProcessLookupError:
            pass


PR_SET_PDEATHSIG = 1
try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved here, not in the forked child
except (OSError, AttributeError):  # pragma: no cover - not Linux
    _prctl = None


def _die_with_launcher(launcher_pid: int, cpus=()) -> Callable[[], None]:
    """A ``preexec_fn``: in the forked child, before exec, ask for SIGTERM when the parent dies
    (``prctl(PR_SET_PDEATHSIG)``, kept across exec), then close the race with a launcher that died
    between the fork and the prctl (the child was already re-parented: do not start the node); with
    ``cpus``, restrict the child to them (``sched_setaffinity``, kept across exec)."""
    def preexec() -> None:
        if _prctl is not None:
            _prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != launcher_pid:
            os._exit(128 + int(signal.SIGTERM))
        if cpus:
            os.sched_setaffinity(0, cpus)
    return preexec


class _Spawner:
    """The one thread that forks node processes, alive as long as the launcher process.

    ``PR_SET_PDEATHSIG`` fires when the *thread* that forked the child exits, not the process: a
    node forked from a short-lived thread (a worker of the caller's) would get SIGTERM when that
    thread ends. So every :func:`spawn` forks from this daemon thread, which never exits before the
    process does, whichever thread calls :func:`spawn`.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._queue: 'queue.SimpleQueue' = queue.SimpleQueue()
        self._thread: Optional[threading.Thread] = None
        self._pid = None

    def _loop(self) -> None:
        while True:
            fn, box, done = self._queue.get()
            try:
                box['value'] = fn()
            except BaseException as exc:  # handed to the caller
                box['error'] = exc
            done.set()

    def call(self, fn):
        """Run ``fn()`` (a ``Popen``) on the spawner thread; its result, or its exception raised here."""
        with self._lock:
            if self._thread is None or not self._thread.is_alive() or self._pid != os.getpid():
                self._queue = queue.SimpleQueue()
                self._thread = threading.Thread(target=self._loop, name='fgs-spawner', daemon=True)
                self._thread.start()
                self._pid = os.getpid()
            box, done = {}, threading.Event()
            self._queue.put((fn, box, done))
        try:
            done.wait()
        except BaseException:  # Ctrl-C while the fork is under way: do not lose the child
            done.wait()
            if 'value' in box:
                _signal_group(box['value'], signal.SIGKILL)
                box['value'].wait()
            raise
        if 'error' in box:
            raise box['error']
        return box['value']


_spawner = _Spawner()


class NodeProcess:
    """A started node process: its ``Popen`` (own session), its log, the thread pumping its output.

    Parameters
    ----------
    name : str
        Used in the ``[name]`` echo prefix and by :func:`supervise` / :func:`stop`.
    args : sequence
        The command line (converted with ``str``).
    env : dict
        The process environment (see :func:`ros_env`).
    log_path : path
        Every output line (stdout and stderr, merged) is written here.
    echo : bool
        Keyword only: echo lines to stderr as ``[name] line`` (those ``on_line`` accepts).
    on_line : callable, optional
        Keyword only: ``on_line(proc, line) -> bool`` for every line, from the pump
        thread; a false return suppresses the echo of that line. Default: echo all.
    spec : NodeSpec, optional
        Keyword only: the node this process runs.
    inherit_fds : sequence of int
        Keyword only: fds the process keeps open (the domain claim, :attr:`DomainLease.inherit_fds`).

    The process gets SIGTERM when the launcher process dies, however it dies (SIGKILL included):
    ``PR_SET_PDEATHSIG``, set between fork and exec, from the :class:`_Spawner` thread.
    """

    def __init__(self, name: str, args, *, env: dict, log_path, echo: bool = False,
                 on_line: Optional[Callable[['NodeProcess', str], bool]] = None, spec: Optional[NodeSpec] = None,
                 inherit_fds=()):
        self.name = name
        self.spec = spec
        self.log_path = Path(log_path)
        self.echo = echo
        self.on_line = on_line
        self.log = open(self.log_path, 'w', encoding='utf-8')
        argv, preexec = [str(a) for a in args], _die_with_launcher(os.getpid(), spec.cpus if spec else ())
        try:
            self.popen = _spawner.call(lambda: subprocess.Popen(
                argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                text=True, start_new_session=True, bufsize=1, pass_fds=tuple(inherit_fds), preexec_fn=preexec))
        except BaseException:
            self.log.close()
            raise
        self.thread = threading.Thread(target=self._pump, name=f'pump-{name}', daemon=True)
        self.thread.start()
        try:   # the CPUs it runs on, as the OS has them (Popen returns once the child has exec'd)
            self.cpus = tuple(sorted(os.sched_getaffinity(self.popen.pid)))
        except (OSError, AttributeError):
            self.cpus = ()

    def _pump(self) -> None:
        """Drain the node's output to its log (and the status-line handler) until it exits. A log that can
        no longer be written (disk full, read-only) is reported once and dropped; the draining goes on,
        or the node would block on a full pipe."""
        log_ok = True
        for line in self.popen.stdout:
            line = line.rstrip('\n')
            if log_ok:
                try:
                    self.log.write(line + '\n')
                    self.log.flush()
                except OSError as exc:
                    log_ok = False
                    print(f'[{self.name}] log {self.log.name} not written further: {exc}', file=sys.stderr, flush=True)
            show = self.on_line(self, line) if self.on_line is not None else True
            if show and self.echo:
                print(f'[{self.name}] {line}', file=sys.stderr, flush=True)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> Optional[int]:
        """The exit code (negative: killed by that signal), or None while it runs."""
        return self.popen.poll()

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the process's session (it and its children), if it still runs."""
        _signal_group(self.popen, sig)

    def wait_output(self, timeout_s: float = 2.0) -> bool:
        """Wait until every output line is pumped (the process closed its output); True if so."""
        self.thread.join(timeout=timeout_s)
        return not self.thread.is_alive()

    def close(self) -> None:
        """After the process ended: finish pumping its output and close the log."""
        self.wait_output(2.0)
        if self.popen.stdout and not self.thread.is_alive():
            self.popen.stdout.close()
        try:
            self.log.close()
        except OSError:  # the last flush of a log on a full disk: already reported by the pump
            pass


def spawn(spec: NodeSpec, params_file, *, env: dict, log_path, echo: bool = False,
          on_line: Optional[Callable[[NodeProcess, str], bool]] = None, inherit_fds=()) -> NodeProcess:
    """Start one node like ``ros2 run``: ``exe --ros-args -r __node:=<name> --params-file <file>``.

    Parameters
    ----------
    spec : NodeSpec
        The node (its ``exe`` is resolved with :func:`executable`).
    params_file : path
        Its ``--params-file`` (see :func:`write_params`).
    env, log_path, echo, on_line, inherit_fds
        Keyword only; see :class:`NodeProcess`.

    Returns
    -------
    NodeProcess
        It gets SIGTERM if the launcher process dies (see :class:`NodeProcess`).
    """
    return NodeProcess(spec.name, node_command(spec, params_file), env=env, log_path=log_path,
                       echo=echo, on_line=on_line, spec=spec, inherit_fds=inherit_fds)


def start_nodes(specs: Iterable[NodeSpec], run_dir, *, time_mode: str, env: dict, echo: bool = False,
                on_line=None, started: Optional[list] = None, lease: Optional[DomainLease] = None,
                env_for: Optional[Callable[[str], dict]] = None) -> list[NodeProcess]:
    """Write each node's params file and spawn it, in order; logs in ``<run_dir>/logs/<name>.log``.

    Parameters
    ----------
    specs : iterable of NodeSpec
    run_dir : path
        The run folder (:func:`prepare_run_dir`).
    time_mode : {"lockstep", "realtime"}
        Keyword only, for :func:`write_params`.
    env, echo, on_line
        Keyword only; see :class:`NodeProcess`.
    started : list, optional
        Keyword only: each process is appended as soon as it runs, so that the
        caller can stop the ones already started if a later one fails to start.
    lease : DomainLease, optional
        Keyword only: the run's domain; every node inherits its claim (see :class:`DomainLease`).
    env_for : callable, optional
        Keyword only: ``env_for(name)`` overrides ``env`` per node.

    Returns
    -------
    list of NodeProcess
        ``started`` (a new list if not given).
    """
    started = [] if started is None else started
    for spec in specs:
        if spec.children:
            pf = [write_params(run_dir, c, time_mode=time_mode) for c in spec.children]
        else:
            pf = write_params(run_dir, spec, time_mode=time_mode)
        started.append(spawn(spec, pf, env=env_for(spec.name) if env_for else env,
                             log_path=Path(run_dir) / 'logs' / f'{spec.name}.log', echo=echo, on_line=on_line,
                             inherit_fds=lease.inherit_fds if lease is not None else ()))
    return started


STACKS_WAIT_S = 1.0   # [s] at most, for a stuck node's Python stacks (SIGUSR1) to reach its log before it is
#                      signalled harder (the dump itself is written at once, by faulthandler's C handler)
STACKS_MARK = '(most recent call first)'   # faulthandler's line heading each thread's stack


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (``SigCgt`` of ``/proc/<pid>/status``): only such a
    process is sent SIGUSR1 (the default action of SIGUSR1 is to terminate)."""
    try:
        with open(f'/proc/{int(pid)}/status', encoding='ascii') as f:
            for line in f:
                if line.startswith('SigCgt:'):
                    return bool((int(line.split()[1], 16) >> (int(sig) - 1)) & 1)
    except (OSError, ValueError):
        pass
    return False


def request_stacks(procs, *, wait_s: float = STACKS_WAIT_S, poll_s: float = 0.02) -> dict[str, bool]:
    """Ask each running process that dumps its Python stacks on SIGUSR1 (every node: :func:`fgs_nodes.nodes.base.
    watch_signals`) for them, and wait until they are in its log (``log_path``), at most ``wait_s`` [s] for all.

    Parameters
    ----------
    procs : sequence
        Objects with ``name``, ``popen`` and ``log_path`` (:class:`NodeProcess`); others are left out.
    wait_s, poll_s : float
        Keyword only: the longest wait [s] for every dump together; how often [s] the logs are read.

    Returns
    -------
    dict
        ``{name: True if its stacks reached its log, else False}``, for each process that was asked.
    """
    asked = {}
    for p in procs:
        log = getattr(p, 'log_path', None)
        if log is None or p.popen.poll() is not None or not _catches(p.popen.pid, signal.SIGUSR1):
            continue
        try:
            offset = os.path.getsize(log)
            os.kill(p.popen.pid, signal.SIGUSR1)   # the node's process only: its children may not catch it
        except OSError:
            continue
        asked[p.name] = [p, offset, None]   # None: no dump seen yet; then (size, time) when it last grew
    deadline = time.monotonic() + wait_s
    while True:
        now = time.monotonic()
        for name, entry in asked.items():
            p, offset, seen = entry
            try:
                size = os.path.getsize(p.log_path)
                if seen is None:
                    with open(p.log_path, 'rb') as f:
                        f.seek(offset)
                        if STACKS_MARK.encode() in f.read():
                            entry[2] = (size, now)
                elif size != seen[0]:
                    entry[2] = (size, now)
            except OSError:
                pass
        # done once every dump is in and has not grown for a few polls (the pump writes it line by line)
        if all(e[2] is not None and now - e[2][1] >= 3 * poll_s for e in asked.values()) or now >= deadline:
            break
        time.sleep(poll_s)
    return {name: e[2] is not None for name, e in asked.items()}


def stop(procs, *, sigint_timeout_s: float = SIGINT_TIMEOUT_S, sigterm_timeout_s: float = SIGTERM_TIMEOUT_S,
         sigkill_timeout_s: float = SIGKILL_TIMEOUT_S, stacks: Optional[dict] = None,
         stacks_wait_s: float = STACKS_WAIT_S) -> dict[str, str]:
    """Stop processes like ROS 2 launch: SIGINT, then SIGTERM, then SIGKILL to those still running.

    Each signal goes to the process's session (its children too); the next
    stage starts when the stage's timeout [s] has passed with some still alive.
    Before the SIGTERM and the SIGKILL, each node still running is asked for its
    Python stacks (:func:`request_stacks`), which land in its log: why it did not stop.

    Parameters
    ----------
    procs : sequence
        Objects with ``name`` and ``popen`` (:class:`NodeProcess`, or the tests' processes).
    sigint_timeout_s, sigterm_timeout_s, sigkill_timeout_s : float
        Keyword only: how long each stage waits [s].
    stacks : dict, optional
        Keyword only: filled with ``{name: {'stage': 'SIGINT' | 'SIGTERM', 'log': path, 'dumped': bool}}``
        for each node that did not stop on that signal and was asked for its stacks (the first such
        stage; ``dumped``: they reached the log within ``stacks_wait_s``).
    stacks_wait_s : float
        Keyword only: the longest wait [s] for the stacks, per stage.

    Returns
    -------
    dict
        ``{name: 'SIGINT' | 'SIGTERM' | 'SIGKILL'}``: the last signal each
        process was sent (processes that had already ended are not listed).
    """
    procs = list(procs)
    how = {}
    stages = (('SIGINT', signal.SIGINT, sigint_timeout_s), ('SIGTERM', signal.SIGTERM, sigterm_timeout_s),
              ('SIGKILL', signal.SIGKILL, sigkill_timeout_s))
    for i, (stage, sig, timeout) in enumerate(stages):
        alive = [p for p in procs if p.popen.poll() is None]
        if alive and i > 0:   # why they did not stop on the last signal: their stacks, before the next one
            before, waited = stages[i - 1][0], stages[i - 1][2]
            dumped = request_stacks(alive, wait_s=stacks_wait_s)
            for p in alive:
                if p.name in dumped:
                    where = (f'its Python stacks are in {p.log_path}' if dumped[p.name] else
                             f'it did not write its Python stacks to {p.log_path} within {stacks_wait_s:g} s')
                    print(f'[{p.name}] did not stop within {waited:g} s of {before}; {where}; sending {stage}',
                          file=sys.stderr, flush=True)
                    if stacks is not None and p.name not in stacks:
                        stacks[p.name] = {'stage': before, 'log': str(p.log_path), 'dumped': dumped[p.name]}
            alive = [p for p in alive if p.popen.poll() is None]
        if not alive:
            break
        for p in alive:
            _signal_group(p.popen, sig)
            how[p.name] = stage
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(p.popen.poll() is None for p in alive):
            time.sleep(0.02)
    for p in procs:
        try:
            p.popen.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            pass
    return how


# ---------------------------------------------------------------- supervision

class GraphEvents:
    """The status lines the nodes print (``TAG {json}``), the last payload of each kind.

    Kinds (``key``: tag): ``progress``: ``PROGRESS`` (``step``, ``steps``,
    ``sim_s``, ``wall_s``), ``clock_done``: ``CLOCK_DONE``, ``recorder_done``:
    ``RECORDER_DONE`` (``why``), ``connected``: ``GRAPH_CONNECTED`` (``wait_s``),
    ``conflict``: ``GRAPH_CONFLICT`` (the coordinator found another graph on the domain:
    ``scenario``, ``reason``, ``nodes``, ...), ``clear``: ``DOMAIN_CLEAR`` (its probe, alone on
    the domain, found no other FGS publisher: ``probe_s``).

    Parameters
    ----------
    on_progress : callable, optional
        ``on_progress(proc, payload)`` for each progress line, which is then
        not echoed raw. Default: progress lines are echoed like any other.
    """
    TAGS = {'progress': 'PROGRESS ', 'clock_done': 'CLOCK_DONE ', 'recorder_done': 'RECORDER_DONE ',
            'connected': 'GRAPH_CONNECTED ', 'conflict': 'GRAPH_CONFLICT ', 'clear': 'DOMAIN_CLEAR '}

    def __init__(self, on_progress: Optional[Callable[[NodeProcess, dict], None]] = None):
        self._on_progress = on_progress
        self._lock = threading.Lock()
        self._last = dict.fromkeys(self.TAGS)

    def get(self, key: str) -> Optional[dict]:
        """The last payload of that kind, or None."""
        with self._lock:
            return self._last[key]

    def on_line(self, proc, line: str) -> bool:
        """A :class:`NodeProcess` ``on_line`` callback: record tagged lines; returns whether to echo."""
        for key, tag in self.TAGS.items():
            if line.startswith(tag):
                try:
                    payload = json.loads(line[len(tag):])
                except ValueError:
                    return True
                with self._lock:
                    self._last[key] = payload
                if key == 'progress' and self._on_progress is not None:
                    self._on_progress(proc, payload)
                    return False
                return True
        return True


@dataclass(frozen=True)
class Outcome:
    """How a supervised run ended.

    Attributes
    ----------
    status : {"complete", "failed", "timeout", "conflict"}
        ``conflict``: the domain already carries another graph (:func:`conflict_message`).
    failed : tuple of str
        The nodes that failed (``("timeout",)`` on a timeout), empty if complete.
    message : str
        Why, e.g. ``node fsc1 exited unexpectedly with code -9``; '' if complete.
    """
    status: str
    failed: tuple = ()
    message: str = ''

    @property
    def ok(self) -> bool:
        return self.status == 'complete'


def conflict_message(domain_id, conflict: dict, holder: Optional[dict] = None) -> str:
    """``domain 17 already carries run superbit_multi (pid 123, run folder runs/x; ...): choose another
    --domain-id``, from the coordinator's ``GRAPH_CONFLICT`` payload and the domain's claim note."""
    conflict, holder = dict(conflict or {}), dict(holder or {})
    name = conflict.get('scenario') or holder.get('scenario')
    who = ([f'pid {holder["pid"]}'] if holder.get('pid') is not None else []) + (
        [f'run folder {holder["run_dir"]}'] if holder.get('run_dir') else [])
    what = [', '.join(who)] if who else []
    if conflict.get('reason'):
        what.append(conflict['reason'])
    detail = f' ({"; ".join(what)})' if what else ''
    other = f'run {name}' if name else 'another FGS graph'
    return f'domain {domain_id} already carries {other}{detail}: choose another --domain-id'


def _clock_outcome(clock: NodeProcess, events: GraphEvents, domain_id) -> Optional[Outcome]:
    """The outcome of a coordinator that exited non-zero, or 0 without ``CLOCK_DONE`` (stopped by a
    signal: it exits 0 then, as every node does, and says so with ``CLOCK_STOPPED``); None while it
    runs or once it finished the run."""
    rc = clock.poll()
    if rc is None:
        return None
    if rc == 0:
        if events.get('clock_done') is None:
            clock.wait_output(2.0)  # its CLOCK_DONE line may still be in the pipe
        if events.get('clock_done') is not None:
            return None
        return Outcome('failed', (CLOCK_NODE,), 'node lockstep_clock was stopped (signal) before the run ended')
    clock.wait_output(2.0)  # its GRAPH_CONFLICT line may still be in the pipe
    conflict = events.get('conflict')
    if rc == CONFLICT_EXIT or conflict is not None:
        holder = domain_holder(domain_id) if domain_id is not None else None
        if holder and holder.get('pid') == os.getpid():
            holder = None  # our own claim (the other graph is not an fgs run of this machine)
        return Outcome('conflict', (CLOCK_NODE,), conflict_message(domain_id, conflict or {}, holder))
    return Outcome('failed', (CLOCK_NODE,), f'node lockstep_clock exited with code {rc}')


def await_domain_clear(clock: NodeProcess, events: GraphEvents, *, timeout_s: float, domain_id=None,
                       poll_s: float = 0.02) -> Optional[Outcome]:
    """Wait for the coordinator's probe (started alone with ``PROBE_ENV`` set): None once it printed
    ``DOMAIN_CLEAR``; else the :class:`Outcome` (``conflict``, ``failed`` or ``timeout``). The other
    nodes start only after it, so they never see (nor feed) another graph's messages."""
    deadline = time.monotonic() + timeout_s
    while True:
        if events.get('clear') is not None:
            return None
        out = _clock_outcome(clock, events, domain_id)
        if out is not None or clock.poll() is not None:
            return out or Outcome('failed', (CLOCK_NODE,), 'node lockstep_clock exited during its domain probe')
        if time.monotonic() > deadline:
            return Outcome('timeout', ('timeout',), f'the domain probe did not finish within {timeout_s:.0f} s')
        time.sleep(poll_s)


def supervise(procs, events: GraphEvents, *, time_mode: str, timeout_s: float, since: Optional[float] = None,
              poll_s: float = 0.05, recorder_grace_s: float = RECORDER_GRACE_S, domain_id=None) -> Outcome:
    """Wait until the run is over; the caller then stops the processes (:func:`stop`).

    The rules: the run fails as soon as a node other than the clock and the
    recorder exits (any code), the recorder exits without having reported a
    complete bag (``RECORDER_DONE {"why": "complete"}`` and code 0), or the
    clock exits non-zero (``conflict`` if it found another graph on the domain:
    ``GRAPH_CONFLICT``, exit code ``CONFLICT_EXIT``). When the clock exits 0 the run is complete
    (realtime), or complete once the recorder has finished the bag, which it
    must within ``recorder_grace_s`` (lockstep). Otherwise it times out.

    Parameters
    ----------
    procs : sequence of NodeProcess
        Must include ``lockstep_clock`` and ``recorder``.
    events : GraphEvents
        Their status lines (the processes' ``on_line``).
    time_mode : {"lockstep", "realtime"}
        Keyword only.
    timeout_s : float
        Keyword only: give up this long [s] after ``since``.
    since : float, optional
        Keyword only: ``time.monotonic()`` the timeout counts from (default: now).
    poll_s, recorder_grace_s : float
        Keyword only: poll interval [s]; how long [s] the recorder may take to
        finish the bag after the clock is done (lockstep).
    domain_id : int, optional
        Keyword only: the run's domain, to name the other run of a conflict (:func:`domain_holder`).

    Returns
    -------
    Outcome
        A signal handler that raises (Ctrl-C) ends the wait with that exception.
    """
    t0 = time.monotonic() if since is None else since
    by_name = {p.name: p for p in procs}
    clock, rec = by_name[CLOCK_NODE], by_name[RECORDER_NODE]
    others = [p for p in procs if p not in (clock, rec)]
    clock_exit_t = None
    while True:
        time.sleep(poll_s)
        out = _clock_outcome(clock, events, domain_id)
        if out is not None and out.status == 'conflict':
            return out
        dead = [p for p in others if p.poll() is not None]
        if dead:
            return Outcome('failed', tuple(p.name for p in dead),
                           ', '.join(f'node {p.name} exited unexpectedly with code {p.poll()}' for p in dead))
        if rec.poll() is not None:
            rec.wait_output(2.0)  # its RECORDER_DONE line may still be in the pipe
            if not ((events.get('recorder_done') or {}).get('why') == 'complete' and rec.poll() == 0):
                return Outcome('failed', (RECORDER_NODE,), f'node recorder exited unexpectedly with code {rec.poll()}')
        if out is not None:
            return out
        if clock.poll() is not None:
            if time_mode == 'realtime' or rec.poll() is not None:
                return Outcome('complete')
            clock_exit_t = clock_exit_t or time.monotonic()
            if time.monotonic() - clock_exit_t > recorder_grace_s:
                return Outcome('failed', (RECORDER_NODE,),
                               f'node recorder did not complete the bag within {recorder_grace_s:.0f} s of the end')
        if time.monotonic() - t0 > timeout_s:
            return Outcome('timeout', ('timeout',), f'run did not finish within {timeout_s:.0f} s '
                                                    f'(step {(events.get("progress") or {}).get("step")})')
