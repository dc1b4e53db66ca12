"""The fork server process (``python -m fgs_nodes.forking FD``), started by the launcher
(:class:`fgs_nodes.graph.forkserver.ForkServer`; the design is described there).

It imports :data:`PRELOAD` once (numpy and the ROS-free modules the nodes share: no rclpy, so no Fast DDS
and no threads but BLAS's, which OpenBLAS stops around a fork), then forks one child per request on
socket ``FD`` and reports every child's exit. A child becomes its node process as the executable would
and calls the executable's function (:data:`fgs_nodes.executables.CONSOLE_SCRIPTS`), which imports rclpy.
Messages are JSON over a ``SOCK_SEQPACKET`` socket, fds beside them (``SCM_RIGHTS``).

Light on purpose: it imports nothing of ``fgs_nodes`` but the executables' table before the preload.
"""
from __future__ import annotations

import ctypes
import importlib
import io
import json
import os
import selectors
import signal
import socket
import sys
import traceback

from .executables import CONSOLE_SCRIPTS

MAX_MESSAGE = 1 << 20   # [bytes] the largest message (a spawn request carries the node's whole environment)
MAX_FDS = 16
# imported once in the server, before any fork: what two or more node executables import, and ROS-free
PRELOAD = ('numpy', 'yaml', 'fgs_nodes.trace', 'fgs_nodes.topics', 'fgs_nodes.cdr', 'fgs_nodes.core.checks',
           'fgs_nodes.core.gate', 'fgs_nodes.core.guiding', 'fgs_nodes.core.camera', 'fgs_nodes.core.estimator',
           'fgs_nodes.core.control', 'fgs_nodes.core.rng', 'fgs_nodes.core.model', 'fgs_nodes.core.kalman',
           'fgs_nodes.bag')
FORKED = tuple(name for name in CONSOLE_SCRIPTS if name not in ('fgs', 'fgs_probe'))   # the executables it starts
PR_SET_PDEATHSIG = 1
try:
    _libc = ctypes.CDLL(None, use_errno=True)
    _prctl, _c_signal = _libc.prctl, _libc.signal  # resolved here, not in a forked child
    _c_signal.restype = ctypes.c_void_p
    _c_signal.argtypes = (ctypes.c_int, ctypes.c_void_p)
except (OSError, AttributeError):  # pragma: no cover - not Linux
    _prctl = _c_signal = None
_setproctitle = None   # setproctitle.setproctitle, set up in :func:`serve`


def _send(sock: socket.socket, msg: dict, fds=()) -> None:
    data = json.dumps(msg).encode()
    if fds:
        socket.send_fds(sock, [data], list(fds))
    else:
        sock.send(data)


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
        _setproctitle(f'fgs_forkserver {fd}')   # its name in ps (a node's parent)
    except ImportError:  # pragma: no cover - pinned in requirements.txt
        _setproctitle = None
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception as exc:   # the node imports it again, and says what is wrong itself
            print(f'fgs_forkserver: not preloaded: {name}: {type(exc).__name__}: {exc}', file=sys.stderr)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    me = os.getpid()
    sys.stdout.flush()
    sys.stderr.flush()
    _send(sock, {'op': 'ready', 'pid': me})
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
    """``python -m fgs_nodes.forking FD``: started by the launcher, not by hand."""
    if len(sys.argv) != 2 or not sys.argv[1].isdigit():
        print('usage: python -m fgs_nodes.forking FD (started by the fgs launcher)', file=sys.stderr)
        return 2
    code = serve(int(sys.argv[1]))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)   # without the interpreter's teardown of numpy and the rest (a few tenths of a second)


if __name__ == '__main__':
    main()


