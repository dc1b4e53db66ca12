"""The launcher's fork server: node processes forked from one interpreter that has imported numpy and
the ROS-free part of ``fgs_nodes`` once, instead of each node importing them again.

A node process started as its executable spends about 0.4 s of CPU importing before it does anything
(numpy, the core models, the raw-CDR readers, the console script's entry-point lookup): eight of them at
once, 3 s of CPU, most of a graph run's fixed cost on a 2-core machine. :class:`ForkServer` starts one
server process per run (``python -m fgs_nodes.forking``, :mod:`fgs_nodes.forking`) that imports those
modules once and then forks a child per node on request; the child becomes the node process exactly as the executable would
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

import io
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

from ..forking import FORKED, MAX_MESSAGE, _send

SERVER_NAME = 'fgs_forkserver'      # its process name to the launcher, and its log: logs/fgs_forkserver.log
SERVER_MODULE = 'fgs_nodes.forking'
FORKSERVER_ENV = 'FGS_FORKSERVER'   # 0: every node process is started with subprocess (an executable each)


def node_interpreter() -> str:
    """The Python the node executables run under: the ``#!`` line of one of them (:func:`~.specs.executable`)."""
    from .specs import executable
    exe = executable('recorder')
    with open(exe, 'rb') as f:
        first = f.readline().decode(errors='replace').strip()
    if not first.startswith('#!') or not first[2:].strip():
        raise RuntimeError(f'{exe}: no #! line naming its Python interpreter')
    return first[2:].split()[0]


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
        self._sock, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._lock = threading.Lock()
        self._replies: list = []
        self._reply = threading.Condition()
        self._children: dict[int, ForkedPopen] = {}
        self._early_exits: dict[int, int] = {}
        self.lost = False
        self.pid: Optional[int] = None
        self.log_hint = str(log_path)   # where its log is once the run is over
        try:
            self.process = NodeProcess(SERVER_NAME, [node_interpreter(), '-m', SERVER_MODULE, theirs.fileno()],
                                       env=env, log_path=log_path, inherit_fds=(theirs.fileno(),))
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

    def wait_ready(self, timeout_s: float = 60.0) -> int:
        """Block until the server has preloaded (its first message); its pid."""
        if self.pid is None:
            msg = self._next_reply(timeout_s)
            if msg.get('op') != 'ready':
                raise RuntimeError(f'the fork server said {msg!r} before it was ready')
            self.pid = msg['pid']
        return self.pid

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
    server.log_hint = str(Path(run_dir) / 'logs' / f'{SERVER_NAME}.log')
    try:
        yield server
    finally:
        server.close()
        logs = Path(run_dir) / 'logs'
        try:
            if logs.is_dir():
                shutil.move(tmp, logs / f'{SERVER_NAME}.log')
            else:
                os.unlink(tmp)
        except OSError:
            pass
