"""The launcher's fork server: node processes forked from one interpreter that has imported numpy and
the ROS-free part of ``fgs_nodes`` once, instead of each node importing them again.

Every node process used to spend about 0.4 s of CPU importing before it did anything (numpy, the core
models, the raw-CDR readers, the console script's entry-point lookup): eight of them at once, 3 s of
CPU, the largest part of a graph run's fixed cost on a 2-core machine. :class:`ForkServer` starts one
``fgs_forkserver`` process per run (:func:`serve`, the server side) that imports those modules and then
forks a child per node on request; the child becomes the node process exactly as the executable would
(own session, its own environment, argv, working directory and CPUs, stdin ``/dev/null``, stdout and
stderr into the launcher's pipe, the domain claim fd held, ``PR_SET_PDEATHSIG``) and calls the
executable's function (:data:`fgs_nodes.executables.CONSOLE_SCRIPTS`). ``rclpy`` is imported in the
child, never in the server: rclpy's import loads Fast DDS, which starts threads, and a process with
threads must not fork (a lock held by a thread that does not exist in the child is never released).
numpy's own BLAS threads are shut down around a fork by OpenBLAS (``pthread_atfork``).

The server is the nodes' parent: it reaps them and reports each exit code to the launcher
(:class:`ForkedPopen` has what :class:`~.processes.NodeProcess` uses of a ``Popen``: ``pid``, ``stdout``,
``poll``, ``wait``, ``returncode``). It gets SIGTERM when the launcher dies (it is started like a node,
:class:`~.processes.NodeProcess`); its children get SIGTERM when it dies. The messages are JSON over a
``SOCK_SEQPACKET`` socket pair, the fds beside them (``SCM_RIGHTS``).

A node with a prefix command (``--split``: another host or network namespace) or an executable given as a
path is started with ``subprocess`` as before; ``ros2 run`` and ``ros2 launch`` start the executables.
"""
from __future__ import annotations

import importlib
import io
import json
import os
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import traceback
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

from ..executables import CONSOLE_SCRIPTS

SERVER_EXE = 'fgs_forkserver'
FORKSERVER_ENV = 'FGS_FORKSERVER'   # 0: every node process is started with subprocess (an executable each)
MAX_MESSAGE = 1 << 20   # [bytes] the largest message (a spawn request carries the node's whole environment)
MAX_FDS = 16
# imported once in the server, before any fork: ROS-free (no rclpy, no Fast DDS, no threads but BLAS's)
PRELOAD = ('numpy', 'yaml', 'fgs_nodes.core.engine', 'fgs_nodes.core.kalman', 'fgs_nodes.core.gate',
           'fgs_nodes.core.estimator', 'fgs_nodes.core.gyro', 'fgs_nodes.core.camera', 'fgs_nodes.core.checks',
           'fgs_nodes.cdr', 'fgs_nodes.topics', 'fgs_nodes.trace', 'fgs_nodes.bag', 'fgs_nodes.bag.write')
FORKED = tuple(name for name in CONSOLE_SCRIPTS if name not in ('fgs', SERVER_EXE))   # executables it starts
_setproctitle = None   # the server's setproctitle.setproctitle (:func:`serve`)


def _send(sock: socket.socket, msg: dict, fds=()) -> None:
    data = json.dumps(msg).encode()
    if fds:
        socket.send_fds(sock, [data], list(fds))
    else:
        sock.send(data)


# --------------------------------------------------------------------------------------------- server side
def _exit_code(value) -> int:
    """What ``sys.exit(value)`` makes the exit status."""
    if value is None:
        return 0
    if isinstance(value, int):
        return value & 0xff
    print(value, file=sys.stderr)
    return 1


def _become_node(req: dict, fds: list, server_pid: int) -> None:
    """In the forked child: become the node process ``req`` describes, run it, and exit (never returns)."""
    code = 1
    try:
        from .processes import _c_signal, _prctl, PR_SET_PDEATHSIG
        for sig in (signal.SIGTERM, signal.SIGCHLD, signal.SIGUSR1):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)   # as a fresh interpreter has it
        signal.pthread_sigmask(signal.SIG_SETMASK, ())
        os.setsid()
        if _prctl is not None:
            _prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != server_pid:   # the server died between the fork and the prctl
            os._exit(128 + int(signal.SIGTERM))
        out, keep = fds[0], fds[1:]
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out, 1)
        os.dup2(out, 2)
        for fd in (null, out):
            if fd > 2:
                os.close(fd)
        for fd in keep:   # the domain claim: held open, as a spawned node inherits it
            os.set_inheritable(fd, True)
        sys.stdin = io.TextIOWrapper(io.FileIO(0, 'r', closefd=False), encoding='utf-8')
        sys.stdout = io.TextIOWrapper(io.FileIO(1, 'w', closefd=False), encoding='utf-8',
                                      errors='backslashreplace', line_buffering=True)
        sys.stderr = io.TextIOWrapper(io.FileIO(2, 'w', closefd=False), encoding='utf-8',
                                      errors='backslashreplace', line_buffering=True, write_through=True)
        sys.__stdout__, sys.__stderr__, sys.__stdin__ = sys.stdout, sys.stderr, sys.stdin
        if _setproctitle is not None:   # /proc/<pid>/cmdline: the node's command line, not the server's
            _setproctitle(' '.join(req['argv']))
        os.chdir(req['cwd'])
        os.environ.clear()
        os.environ.update(req['env'])
        sys.argv = list(req['argv'])
        module, func = CONSOLE_SCRIPTS[req['exe']].split(':')
        code = _exit_code(getattr(importlib.import_module(module), func)())
    except SystemExit as exc:
        code = _exit_code(exc.code)
    except KeyboardInterrupt:   # as the interpreter does: the traceback, then die by SIGINT
        traceback.print_exc()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def serve(fd: int) -> int:
    """The server: preload, then fork a node per request on socket ``fd`` and report every exit, until the
    launcher closes its end (children still running then get SIGTERM when the server exits)."""
    global _setproctitle
    sock = socket.socket(fileno=fd)
    try:   # set up here, before a child changes its environment (setproctitle moves it on first use)
        from setproctitle import setproctitle as _setproctitle
        _setproctitle(' '.join(sys.argv))
    except ImportError:  # pragma: no cover - pinned in requirements.txt
        _setproctitle = None
    failed = {}
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception as exc:   # the node imports it again, and says what is wrong itself
            failed[name] = f'{type(exc).__name__}: {exc}'
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    me = os.getpid()
    sys.stdout.flush()
    sys.stderr.flush()
    _send(sock, {'op': 'ready', 'pid': me, 'failed': failed})
    sel = selectors.DefaultSelector()
    sel.register(sock, selectors.EVENT_READ)
    sel.register(wake_r, selectors.EVENT_READ)
    children: set[int] = set()
    open_ = True
    while open_:
        for key, _ in sel.select():
            if key.fileobj is wake_r:
                try:
                    while os.read(wake_r, 512):
                        pass
                except BlockingIOError:
                    pass
                continue
            data, fds, _flags, _addr = socket.recv_fds(sock, MAX_MESSAGE, MAX_FDS)
            if not data:
                open_ = False
                break
            req = json.loads(data)
            try:
                if req.get('exe') not in FORKED:
                    raise ValueError(f'{req.get("exe")!r} is not an executable the fork server starts')
                pid = os.fork()
            except Exception as exc:
                for f in fds:
                    os.close(f)
                _send(sock, {'op': 'error', 'message': f'{type(exc).__name__}: {exc}'})
                continue
            if pid == 0:
                sock.close()
                signal.set_wakeup_fd(-1)
                os.close(wake_r)
                os.close(wake_w)
                _become_node(req, fds, me)
            for f in fds:
                os.close(f)
            children.add(pid)
            if req.get('cpus'):   # here, before the reply: the launcher reads the child's CPUs once it has the pid
                try:
                    os.sched_setaffinity(pid, req['cpus'])
                except OSError:
                    pass
            _send(sock, {'op': 'spawned', 'pid': pid})
        while children:   # reap: every exit reported
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            children.discard(pid)
            try:
                _send(sock, {'op': 'exit', 'pid': pid, 'returncode': os.waitstatus_to_exitcode(status)})
            except OSError:
                open_ = False
    return 0


def main() -> int:
    """``fgs_forkserver FD``: started by :class:`ForkServer`, not by hand."""
    if len(sys.argv) != 2 or not sys.argv[1].isdigit():
        print('usage: fgs_forkserver FD (started by the fgs launcher)', file=sys.stderr)
        return 2
    return serve(int(sys.argv[1]))


# ------------------------------------------------------------------------------------------- launcher side
class ForkedPopen:
    """A node process forked by the server: the part of ``subprocess.Popen`` the launcher uses.

    ``returncode`` is set when the server reports the exit (negative: killed by that signal, as ``Popen``),
    or, if the server itself is gone, once the process no longer exists (``-SIGTERM``: its parent-death
    signal)."""

    def __init__(self, server: 'ForkServer', pid: int, stdout):
        self.pid = pid
        self.stdout = stdout
        self.returncode: Optional[int] = None
        self._server = server
        self._done = threading.Event()

    def _exited(self, returncode: int) -> None:
        self.returncode = returncode
        self._done.set()

    def poll(self) -> Optional[int]:
        if self.returncode is None and self._server.lost:
            try:
                os.kill(self.pid, 0)
            except ProcessLookupError:
                self._exited(-int(signal.SIGTERM))
            except PermissionError:
                pass
        return self.returncode

    def wait(self, timeout: Optional[float] = None) -> int:
        if not self._done.wait(timeout):
            if self.poll() is None:
                raise subprocess.TimeoutExpired(f'node pid {self.pid}', timeout)
        return self.returncode


class ForkServer:
    """One fork server for one run (see the module docstring); :meth:`close` it when the run's nodes are gone.

    Parameters
    ----------
    env : dict
        The server's environment: the launcher's (what the interpreter and the dynamic loader read at
        start-up); each node gets its own in :meth:`popen`.
    log_path : path
        The server's own output (a preload that failed, a traceback).

    The server is started like a node (:class:`~.processes.NodeProcess`): own session, SIGTERM when the
    launcher dies.
    """

    def __init__(self, env: dict, log_path):
        from .processes import NodeProcess
        from .specs import executable
        self._sock, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._lock = threading.Lock()
        self._replies: list = []
        self._reply = threading.Condition()
        self._children: dict[int, ForkedPopen] = {}
        self._early_exits: dict[int, int] = {}
        self.lost = False
        self.pid: Optional[int] = None
        self.failed: dict = {}
        self.log_hint = str(log_path)   # where its log is once the run is over
        try:
            self.process = NodeProcess(SERVER_EXE, [executable(SERVER_EXE), theirs.fileno()], env=env,
                                       log_path=log_path, inherit_fds=(theirs.fileno(),))
        except BaseException:
            self._sock.close()
            raise
        finally:
            theirs.close()
        self._reader = threading.Thread(target=self._read, name='fgs-forkserver-reader', daemon=True)
        self._reader.start()

    @staticmethod
    def forks(spec) -> bool:
        """Whether the server starts node ``spec``: a node executable of this package (by name, not a path),
        started here (no prefix command)."""
        return not spec.prefix and spec.exe in FORKED

    def _read(self) -> None:
        while True:
            try:
                data = self._sock.recv(MAX_MESSAGE)
            except OSError:
                data = b''
            if not data:
                break
            msg = json.loads(data)
            if msg['op'] == 'exit':
                with self._reply:
                    child = self._children.get(msg['pid'])
                    if child is None:
                        self._early_exits[msg['pid']] = msg['returncode']
                if child is not None:
                    child._exited(msg['returncode'])
                continue
            with self._reply:
                self._replies.append(msg)
                self._reply.notify_all()
        with self._reply:
            self.lost = True
            self._reply.notify_all()

    def _next_reply(self, timeout_s: float) -> dict:
        with self._reply:
            if not self._reply.wait_for(lambda: self._replies or self.lost, timeout_s):
                raise RuntimeError(f'the fork server did not answer within {timeout_s:g} s')
            if not self._replies:
                raise RuntimeError(f'the fork server exited (code {self.process.poll()}); its log: {self.log_hint}')
            return self._replies.pop(0)

    def wait_ready(self, timeout_s: float = 60.0) -> dict:
        """Block until the server has preloaded (its first message); the ``ready`` message."""
        if self.pid is None:
            msg = self._next_reply(timeout_s)
            if msg.get('op') != 'ready':
                raise RuntimeError(f'the fork server said {msg!r} before it was ready')
            self.pid = msg['pid']
            self.failed = msg.get('failed', {})
        return {'pid': self.pid, 'failed': self.failed}

    def popen(self, exe: str, argv, *, env: dict, cwd: Optional[str] = None, cpus=(), pass_fds=(),
              timeout_s: float = 60.0) -> ForkedPopen:
        """Fork node executable ``exe`` (a name of :data:`FORKED`) as ``argv`` with ``env``; stdin
        ``/dev/null``, stdout and stderr together into the returned process's ``stdout`` (text, line by line)."""
        with self._lock:
            self.wait_ready(timeout_s)
            r, w = os.pipe()
            try:
                req = {'op': 'spawn', 'exe': exe, 'argv': [str(a) for a in argv], 'env': dict(env),
                       'cwd': cwd or os.getcwd(), 'cpus': sorted(cpus)}
                _send(self._sock, req, [w, *pass_fds])
            except BaseException:
                os.close(r)
                raise
            finally:
                os.close(w)
            try:
                msg = self._next_reply(timeout_s)
            except BaseException:
                os.close(r)
                raise
            if msg.get('op') != 'spawned':
                os.close(r)
                raise OSError(f'the fork server could not start {exe}: {msg.get("message", msg)}')
            out = io.TextIOWrapper(io.FileIO(r, 'r'), encoding='utf-8', errors='backslashreplace')
            child = ForkedPopen(self, msg['pid'], out)
            with self._reply:
                self._children[child.pid] = child
                early = self._early_exits.pop(child.pid, None)
            if early is not None:
                child._exited(early)
            return child

    def close(self, timeout_s: float = 5.0) -> None:
        """No more nodes (call once they are stopped): the server exits, its log is closed."""
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._sock.close()
        try:
            self.process.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.signal(signal.SIGKILL)
            self.process.popen.wait()
        self.process.close()


@contextmanager
def run_fork_server(run_dir, extra_env: Optional[dict] = None) -> Iterator[Optional[ForkServer]]:
    """The fork server of one run, started at once (it preloads while the launcher prepares the run) and
    closed on leaving; its log then goes to ``<run_dir>/logs/fgs_forkserver.log`` if the run folder was
    made, and is dropped otherwise. None (every node started with ``subprocess``) when ``$FGS_FORKSERVER``
    (in ``extra_env`` or the environment) is ``0``."""
    env = {**os.environ, **(extra_env or {})}
    if env.get(FORKSERVER_ENV, '1').strip() == '0':
        yield None
        return
    fd, tmp = tempfile.mkstemp(prefix='fgs-forkserver-', suffix='.log')
    os.close(fd)
    try:
        server = ForkServer(env, tmp)
    except BaseException:
        os.unlink(tmp)
        raise
    server.log_hint = str(Path(run_dir) / 'logs' / f'{SERVER_EXE}.log')
    try:
        yield server
    finally:
        server.close()
        logs = Path(run_dir) / 'logs'
        try:
            if logs.is_dir():
                shutil.move(tmp, logs / f'{SERVER_EXE}.log')
            else:
                os.unlink(tmp)
        except OSError:
            pass
