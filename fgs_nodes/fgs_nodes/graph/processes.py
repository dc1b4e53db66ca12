"""Starting and stopping node processes: the one place that knows how.

Every node is its own process (its command line: :func:`fgs_nodes.graph.specs.node_command`), in its
own session (so a signal reaches its children too), stdout and stderr into ``<run>/logs/<name>.log``
and, if asked, echoed to stderr as ``[name] line``. Stopping is SIGINT -> SIGTERM -> SIGKILL with
timeouts, like ROS 2 launch. A node never outlives its launcher: it gets SIGTERM when the launcher
process dies, however (``PR_SET_PDEATHSIG``, set by the one spawner thread, :class:`_Spawner`), and it
holds the launcher's domain claim (an inherited flock fd, :mod:`.domain`) until it exits, so no next
run can start on the domain while it is still there.

Used by :func:`fgs_nodes.graph.run.run_scenario` (``fgs run``),
:func:`fgs_nodes.replay.hil.run_hil` (``fgs hil``), the ROS 2 launch file and
the tests. No rclpy here: this module only spawns processes.
"""
from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Iterable, Optional

from ..forking import PR_SET_PDEATHSIG, _c_signal, _prctl   # libc's prctl and signal, resolved once
from .domain import DomainLease
from .specs import NodeSpec, node_command, write_params

SIGINT_TIMEOUT_S = 5.0
SIGTERM_TIMEOUT_S = 3.0
SIGKILL_TIMEOUT_S = 5.0

_ECHO_LOCK = threading.Lock()


def echo_line(name: str, text: str) -> None:
    """``[name] text`` to stderr as one whole line. Every process has its own pump thread; ``print`` writes
    the text and its newline apart, and two nodes' lines then join on one line (8 to 2356 of 12000 lines
    with four nodes printing at once: tests/graph/test_graph_processes.py), which breaks the ``[name]``
    prefix a reader goes by. One write per line, under one lock for the launcher."""
    with _ECHO_LOCK:
        sys.stderr.write(f'[{name}] {text}\n')
        sys.stderr.flush()


def _signal_group(popen: subprocess.Popen, sig: int) -> None:
    if popen.poll() is None:
        try:
            os.killpg(popen.pid, sig)
        except ProcessLookupError:
            pass




def _die_with_launcher(launcher_pid: int, cpus=()) -> Callable[[], None]:
    """A ``preexec_fn``: in the forked child, before exec, ask for SIGTERM when the parent dies
    (``prctl(PR_SET_PDEATHSIG)``, kept across exec), then close the race with a launcher that died
    between the fork and the prctl (the child was already re-parented: do not start the node); with
    ``cpus``, restrict the child to them (``sched_setaffinity``, kept across exec). The child starts with
    no signal blocked and SIGINT / SIGTERM at their default action (a blocked mask and an ignored
    disposition survive exec): the forking thread's mask, and what the launcher ignores, are not the node's
    (a shell stand-in could not be stopped by SIGINT otherwise)."""
    def preexec() -> None:
        signal.pthread_sigmask(signal.SIG_SETMASK, ())
        if _c_signal is not None:
            for sig in (signal.SIGINT, signal.SIGTERM):
                _c_signal(int(sig), 0)   # SIG_DFL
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
        Used in the ``[name]`` echo prefix and by :func:`~.supervise.supervise` / :func:`stop`.
    args : sequence
        The command line (converted with ``str``).
    env : dict
        The process environment (see :func:`~.specs.ros_env`).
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
    forkserver : ForkServer, optional
        Keyword only: the node is forked by it (:mod:`.forkserver`) when it can be (``forks(spec)``: a
        local node executable, no prefix command), else started with ``subprocess``.

    The process gets SIGTERM when the launcher process dies, however it dies (SIGKILL included):
    ``PR_SET_PDEATHSIG``, set between fork and exec, from the :class:`_Spawner` thread.
    """

    def __init__(self, name: str, args, *, env: dict, log_path, echo: bool = False,
                 on_line: Optional[Callable[['NodeProcess', str], bool]] = None, spec: Optional[NodeSpec] = None,
                 inherit_fds=(), forkserver=None):
        self.name = name
        self.spec = spec
        self.log_path = Path(log_path)
        self.echo = echo
        self.on_line = on_line
        self.log = open(self.log_path, 'w', encoding='utf-8')
        argv, preexec = [str(a) for a in args], _die_with_launcher(os.getpid(), spec.cpus if spec else ())
        try:
            if forkserver is not None and spec is not None and forkserver.forks(spec):
                self.popen = forkserver.popen(spec.exe, argv, env=env, cpus=spec.cpus, pass_fds=tuple(inherit_fds))
            else:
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
                    echo_line(self.name, f'log {self.log.name} not written further: {exc}')
            show = self.on_line(self, line) if self.on_line is not None else True
            if show and self.echo:
                echo_line(self.name, line)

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
          on_line: Optional[Callable[[NodeProcess, str], bool]] = None, inherit_fds=(),
          forkserver=None) -> NodeProcess:
    """Start one node like ``ros2 run``: ``exe --ros-args -r __node:=<name> --params-file <file>``.

    Parameters
    ----------
    spec : NodeSpec
        The node (its ``exe`` is resolved with :func:`~.specs.executable`).
    params_file : path
        Its ``--params-file`` (see :func:`~.specs.write_params`).
    env, log_path, echo, on_line, inherit_fds, forkserver
        Keyword only; see :class:`NodeProcess`.

    Returns
    -------
    NodeProcess
        It gets SIGTERM if the launcher process dies (see :class:`NodeProcess`).
    """
    return NodeProcess(spec.name, node_command(spec, params_file), env=env, log_path=log_path,
                       echo=echo, on_line=on_line, spec=spec, inherit_fds=inherit_fds, forkserver=forkserver)


def start_nodes(specs: Iterable[NodeSpec], run_dir, *, time_mode: str, env: dict, echo: bool = False,
                on_line=None, started: Optional[list] = None, lease: Optional[DomainLease] = None,
                env_for: Optional[Callable[[str], dict]] = None, forkserver=None) -> list[NodeProcess]:
    """Write each node's params file and spawn it, in order; logs in ``<run_dir>/logs/<name>.log``.

    Parameters
    ----------
    specs : iterable of NodeSpec
    run_dir : path
        The run folder (:func:`~.specs.prepare_run_dir`).
    time_mode : {"lockstep", "realtime"}
        Keyword only, for :func:`~.specs.write_params`.
    env, echo, on_line
        Keyword only; see :class:`NodeProcess`.
    started : list, optional
        Keyword only: each process is appended as soon as it runs, so that the
        caller can stop the ones already started if a later one fails to start.
    lease : DomainLease, optional
        Keyword only: the run's domain; every node inherits its claim (see :class:`DomainLease`).
    env_for : callable, optional
        Keyword only: ``env_for(name)`` overrides ``env`` per node.
    forkserver : ForkServer, optional
        Keyword only: the nodes it can start are forked by it (:mod:`.forkserver`).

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
                             inherit_fds=lease.inherit_fds if lease is not None else (), forkserver=forkserver))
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


def request_stacks(procs, *, wait_s: float = STACKS_WAIT_S, poll_s: float = 0.02, resume: bool = False) -> dict[str, bool]:
    """Ask each running process that dumps its Python stacks on SIGUSR1 (every node: :func:`fgs_nodes.nodes.signals.
    watch_signals`) for them, and wait until they are in its log (``log_path``), at most ``wait_s`` [s] for all.

    Parameters
    ----------
    procs : sequence
        Objects with ``name``, ``popen`` and ``log_path`` (:class:`NodeProcess`); others are left out.
    wait_s, poll_s : float
        Keyword only: the longest wait [s] for every dump together; how often [s] the logs are read.
    resume : bool
        Keyword only: also send SIGCONT after the SIGUSR1, so that a stopped process (SIGSTOP, a debugger's
        stop) handles it (a process that runs ignores SIGCONT).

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
            if resume:
                os.kill(p.popen.pid, signal.SIGCONT)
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

    Each signal goes to the process's session (its children too), with SIGCONT (a stopped process acts on
    a signal only once continued); the next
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
                    echo_line(p.name, f'did not stop within {waited:g} s of {before}; {where}; sending {stage}')
                    if stacks is not None and p.name not in stacks:
                        stacks[p.name] = {'stage': before, 'log': str(p.log_path), 'dumped': dumped[p.name]}
            alive = [p for p in alive if p.popen.poll() is None]
        if not alive:
            break
        for p in alive:
            _signal_group(p.popen, sig)
            if sig != signal.SIGKILL:
                _signal_group(p.popen, signal.SIGCONT)   # a stopped process (SIGSTOP) acts on it only once continued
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
