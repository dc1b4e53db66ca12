"""When a run is over: the nodes' status lines, and the rules that end a supervised run.

The rules said once:

* when a run is over (a node died, the clock finished, the recorder completed
  the bag, the time ran out): :func:`supervise`;
* a domain that already carries another graph (the coordinator's
  ``GRAPH_CONFLICT``): :func:`await_domain_clear`, :func:`supervise`,
  :func:`conflict_message`;
* a node that fell silent (the coordinator's ``GRAPH_STALLED``, its liveness bound): :func:`stall_outcome`,
  which has the silent nodes' Python stacks dumped to their logs before the graph is stopped.
"""
from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional

from .domain import domain_holder
from .processes import NodeProcess, request_stacks
from .specs import CLOCK_NODE

RECORDER_GRACE_S = 30.0
RECORDER_NODE = 'recorder'
CONFLICT_EXIT = 4              # the coordinator's exit code after GRAPH_CONFLICT (another graph on the domain)
STALL_EXIT = 5                 # the coordinator's exit code after GRAPH_STALLED (a node silent past the liveness bound)
PROBE_ENV = 'FGS_DOMAIN_PROBE_S'   # the coordinator's env: watch the domain alone this long [s], then DOMAIN_CLEAR
SHARE_PROBE_S = 3.0            # [s] the probe of a --share-domain run: Fast DDS discovery of a busy graph took
#                                up to 2.1 s on 2 loaded cores (time until a new participant saw every node)


class GraphEvents:
    """The status lines the nodes print (``TAG {json}``), the last payload of each kind.

    Kinds (``key``: tag): ``progress``: ``PROGRESS`` (``step``, ``steps``,
    ``sim_s``, ``wall_s``), ``clock_done``: ``CLOCK_DONE``, ``recorder_done``:
    ``RECORDER_DONE`` (``why``), ``connected``: ``GRAPH_CONNECTED`` (``wait_s``),
    ``conflict``: ``GRAPH_CONFLICT`` (the coordinator found another graph on the domain:
    ``scenario``, ``reason``, ``nodes``, ...), ``clear``: ``DOMAIN_CLEAR`` (its probe, alone on
    the domain, found no other FGS publisher: ``probe_s``), ``stalled``: ``GRAPH_STALLED`` (a node silent past
    the liveness bound: ``why``, ``silent``, ``nodes``, ``step``, ``bound_s``, ...).

    Parameters
    ----------
    on_progress : callable, optional
        ``on_progress(proc, payload)`` for each progress line, which is then
        not echoed raw. Default: progress lines are echoed like any other.
    """
    TAGS = {'progress': 'PROGRESS ', 'clock_done': 'CLOCK_DONE ', 'recorder_done': 'RECORDER_DONE ',
            'connected': 'GRAPH_CONNECTED ', 'conflict': 'GRAPH_CONFLICT ', 'clear': 'DOMAIN_CLEAR ',
            'stalled': 'GRAPH_STALLED '}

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
    status : {"complete", "failed", "timeout", "conflict", "stalled"}
        ``conflict``: the domain already carries another graph (:func:`conflict_message`); ``stalled``: a node
        fell silent past the liveness bound (:func:`stall_outcome`).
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


def procs_of(procs, nodes) -> list:
    """The processes that run ``nodes`` (a node process by its name, a composed one by its children's)."""
    want, out = set(nodes), []
    for p in procs:
        children = {c.name for c in (getattr(getattr(p, 'spec', None), 'children', None) or ())}
        if p.name in want or children & want:
            out.append(p)
    return out


def process_stopped(pid: int) -> bool:
    """Whether process ``pid`` is stopped (``T``: SIGSTOP, a terminal stop; ``t``: a debugger), from ``/proc``."""
    try:
        with open(f'/proc/{int(pid)}/stat', 'rb') as f:
            return f.read().rsplit(b')', 1)[1].split()[0] in (b'T', b't')
    except (OSError, IndexError, ValueError):
        return False


def stall_outcome(procs, stalled: dict, *, stacks_wait_s: float = 2.0) -> Outcome:
    """The run's :class:`Outcome` (``stalled``) from the coordinator's ``GRAPH_STALLED`` payload, once the silent
    nodes' Python stacks are in their logs: each is sent SIGUSR1 (and SIGCONT, so a stopped process acts on it;
    :func:`~.processes.request_stacks`). ``failed`` names the silent nodes (the coordinator when none is)."""
    silent = list(stalled.get('silent') or [])
    dumped = request_stacks(procs_of(procs, silent), wait_s=stacks_wait_s, resume=True) if silent else {}
    logs = {p.name: str(p.log_path) for p in procs if getattr(p, 'log_path', None) is not None}
    parts = []
    for n in silent:
        r = (stalled.get('nodes') or {}).get(n) or {}
        did = ('it never sent a heartbeat' if not r.get('heard') else
               f"its last callback {r['last_callback']} (#{r.get('callbacks')})" if r.get('last_callback')
               else 'no callback of it had returned')
        host = next((p.name for p in procs_of(procs, [n])), n)
        where = (f'its Python stacks are in {logs[host]}' if dumped.get(host) else
                 f'its stacks did not reach {logs[host]}' if host in logs else 'not a process of this launcher')
        parts.append(f"node {n} silent for {float(r.get('silent_s', 0)):.1f} s ({did}); {where}")
    message = f"{stalled.get('why', 'the graph stalled')}: " + ('; '.join(parts) or 'no node silent (every heartbeat came)')
    return Outcome('stalled', tuple(silent) or (CLOCK_NODE,), message)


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
    if rc == STALL_EXIT:
        clock.wait_output(2.0)   # its GRAPH_STALLED line may still be in the pipe
        return Outcome('stalled', (), '')   # completed by supervise (stall_outcome: it has the processes)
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


def bag_complete(events: GraphEvents) -> bool:
    """The recorder said it closed a complete bag (``RECORDER_DONE {"why": "complete"}``, lockstep): it has
    nothing more to record (and exits on its own)."""
    return (events.get('recorder_done') or {}).get('why') == 'complete'


def supervise(procs, events: GraphEvents, *, time_mode: str, timeout_s: float, since: Optional[float] = None,
              poll_s: float = 0.05, recorder_grace_s: float = RECORDER_GRACE_S, domain_id=None,
              liveness_s: Optional[float] = None) -> Outcome:
    """Wait until the run is over; the caller then stops the processes (:func:`~.processes.stop`).

    The rules: the run ends ``stalled`` when the clock reports a node silent past the liveness bound
    (``GRAPH_STALLED``, exit code ``STALL_EXIT``: :func:`stall_outcome`, the silent nodes' stacks dumped
    first); it fails as soon as a node other than the clock and the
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
    liveness_s : float, optional
        Keyword only: the liveness bound [s]; the coordinator applies it to the other nodes (``GRAPH_STALLED``),
        and here to the coordinator itself, which nothing else watches: its process found stopped (SIGSTOP,
        :func:`process_stopped`) this long ends the run ``stalled`` naming it. None: not checked.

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
    stopped_since: dict[str, float] = {}   # a process found stopped: since when (time.monotonic())
    next_state_t = 0.0
    while True:
        time.sleep(poll_s)
        now = time.monotonic()
        if liveness_s is not None and now >= next_state_t:   # the coordinator stopped? every 0.25 s
            next_state_t = now + 0.25
            for p in (clock,):
                if p.poll() is None and process_stopped(p.pid):
                    stopped_since.setdefault(p.name, now)
                else:
                    stopped_since.pop(p.name, None)
            late = sorted(n for n, t in stopped_since.items() if now - t > liveness_s)
            if late:
                return stall_outcome(procs, {
                    'why': f'stopped (process state T) for more than the liveness bound of {liveness_s:g} s',
                    'silent': late, 'nodes': {n: {'silent_s': now - stopped_since[n], 'heard': True}
                                              for n in late}})
        out = _clock_outcome(clock, events, domain_id)
        if out is not None and out.status == 'conflict':
            return out
        if out is not None and out.status == 'stalled':
            return stall_outcome(procs, events.get('stalled') or {})
        dead = [p for p in others if p.poll() is not None]
        if dead:
            return Outcome('failed', tuple(p.name for p in dead),
                           ', '.join(f'node {p.name} exited unexpectedly with code {p.poll()}' for p in dead))
        if rec.poll() is not None:
            rec.wait_output(2.0)  # its RECORDER_DONE line may still be in the pipe
            if not (bag_complete(events) and rec.poll() == 0):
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
