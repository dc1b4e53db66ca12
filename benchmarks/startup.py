"""Where a graph run's fixed cost goes: ``fgs run`` of a 1 s run, this tree against a baseline, in one run.

For each mode (lockstep, realtime, composed lockstep) and each tree (``--baseline`` REV, checked out with
``git worktree`` and put first on ``PYTHONPATH`` for the launcher and every node, and this tree), runs alternate
baseline / current for ``--rounds`` rounds, so that a noisy machine slows both alike. Each run is
``python -m fgs_nodes.cli run scenarios/superbit_multi.yaml --duration-s 1``; measured from the moment it is
started (every time in seconds from there):

- ``spawned``: each node process first seen (its process tree, polled every ``--poll-s``), the last of them;
- ``ready``: each node's first log line (the ROS log stamp: the imports, ``rclpy.init`` and the node's
  creation are behind it), the last of them;
- ``connected``: the coordinator's ``GRAPH_CONNECTED`` line;
- ``first step`` / ``last step``: the coordinator's first and last step (``CLOCK_DONE`` and its ``wall_s``);
- ``stopped``: every node process gone; ``exit``: ``fgs run`` exited (``summary.json`` written);
- per node, its CPU seconds (user + system; sampled with the tree, so a lower bound), and ``cpu``: the whole
  run's, ``fgs run`` and every node (from the OS's accounting of the children it reaped).

The fixed cost is ``exit`` minus the run itself (last step minus first step). It prints a table per tree with
the median of each column and, at the end, the fixed cost of each mode, baseline and current, and their ratio.
``--require-fixed-s LOCKSTEP,REALTIME,COMPOSED`` makes it a check: exit 1 when a current median is over its
bound. The baseline must share this tree's ``fgs_msgs`` definitions (the node executables are this tree's
``ros2_ws/install`` entry points, which import ``fgs_nodes`` from ``PYTHONPATH``).

Run:  . ros2_ws/env.sh && python benchmarks/startup.py [--baseline REV] [--rounds 3]
      [--modes lockstep,realtime,composed] [--require-fixed-s 3,4,2] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'scenarios' / 'superbit_multi.yaml'
MODES = {'lockstep': [], 'realtime': ['--time-mode', 'realtime'], 'composed': ['--compose']}
ROS_STAMP = re.compile(r'\[(?:INFO|WARN|ERROR|DEBUG)\] \[(\d+\.\d+)\]')
COLUMNS = ('spawned', 'ready', 'connected', 'first_step', 'last_step', 'stopped', 'exit', 'fixed', 'cpu')


def _node_name(cmdline: list[str]) -> str | None:
    """The node a process runs: ``__node:=NAME`` (one node) or ``composed`` (``--node`` NAME=...). A node the
    fork server forked has its command line as one string (its process title)."""
    cmdline = [w for a in cmdline for w in a.split(' ')]
    for a in cmdline:
        if a.startswith('__node:='):
            return a.split(':=', 1)[1]
    if '--node' in cmdline:
        return 'composed'
    return None


class TreeWatch(threading.Thread):
    """Polls the process tree of ``fgs run``: when each node process is first seen and last seen."""

    def __init__(self, pid: int, t0: float, poll_s: float):
        super().__init__(daemon=True)
        self.root, self.t0, self.poll_s = psutil.Process(pid), t0, poll_s
        self.first: dict[str, float] = {}
        self.last: dict[str, float] = {}
        self.cpu: dict[str, float] = {}   # CPU seconds (user + system) last seen
        self.stop_event = threading.Event()

    def run(self) -> None:
        names: dict[int, str] = {}
        while not self.stop_event.is_set():
            now = time.monotonic() - self.t0
            try:
                kids = self.root.children(recursive=True)
            except psutil.Error:
                kids = []
            for p in kids:
                if p.pid not in names:
                    try:
                        name = _node_name(p.cmdline())
                    except psutil.Error:
                        continue
                    if name is None:
                        continue
                    names[p.pid] = name
                    self.first.setdefault(name, now)
                if p.pid in names:
                    self.last[names[p.pid]] = now
                    try:
                        c = p.cpu_times()
                        self.cpu[names[p.pid]] = c.user + c.system
                    except psutil.Error:
                        pass
            time.sleep(self.poll_s)


def one_run(out: Path, mode: str, *, pythonpath: str | None, poll_s: float) -> dict:
    """One ``fgs run`` of 1 s; the times of its phases [s from its start]."""
    env = dict(os.environ)
    if pythonpath:
        env['PYTHONPATH'] = pythonpath + os.pathsep + env.get('PYTHONPATH', '')
    cmd = [sys.executable, '-m', 'fgs_nodes.cli', 'run', str(SCENARIO), '--duration-s', '1', '--out', str(out),
           *MODES[mode]]
    lines: list[tuple[float, str]] = []
    t0_wall, t0 = time.time(), time.monotonic()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, bufsize=1)
    watch = TreeWatch(proc.pid, t0, poll_s)
    watch.start()
    for line in proc.stderr:
        lines.append((time.monotonic() - t0, line.rstrip('\n')))
    _, status, usage = os.wait4(proc.pid, 0)   # its usage and that of every child it reaped (the nodes)
    rc = proc.returncode = os.waitstatus_to_exitcode(status)
    t_exit = time.monotonic() - t0
    watch.stop_event.set()
    watch.join()
    if rc != 0:
        tail = '\n'.join(text for _, text in lines[-15:])
        raise RuntimeError(f'{" ".join(cmd)} exited {rc}:\n{tail}')
    ready, connected, clock_done = {}, None, None
    for t, text in lines:
        m = re.match(r'\[([\w/]+)\] (.*)', text)
        if not m:
            continue
        node, rest = m.groups()
        stamp = ROS_STAMP.search(rest)
        if stamp and node not in ready:
            ready[node] = float(stamp.group(1)) - t0_wall
        if rest.startswith('GRAPH_CONNECTED '):
            connected = t
        elif rest.startswith('CLOCK_DONE '):
            clock_done = (t, json.loads(rest.split(' ', 1)[1]))
    if connected is None or clock_done is None:
        raise RuntimeError(f'{out}: no GRAPH_CONNECTED or CLOCK_DONE line in the output of fgs run')
    last_step, run_s = clock_done[0], clock_done[1]['wall_s']
    row = {'spawned': max(watch.first.values()), 'ready': max(ready.values()), 'connected': connected,
           'first_step': last_step - run_s, 'last_step': last_step, 'stopped': max(watch.last.values()),
           'exit': t_exit, 'fixed': t_exit - run_s,
           'cpu': usage.ru_utime + usage.ru_stime,
           'per_node': {n: {'spawned': watch.first.get(n), 'ready': ready.get(n), 'gone': watch.last.get(n),
                            'cpu_s': watch.cpu.get(n)}
                        for n in sorted(set(watch.first) | set(ready))}}
    return row


def _table(title: str, rows: list[dict]) -> str:
    head = f'{title:<22}' + ''.join(f'{c:>11}' for c in COLUMNS)
    out = [head]
    for k, r in enumerate(rows):
        out.append(f'{"  run " + str(k + 1):<22}' + ''.join(f'{r[c]:>11.2f}' for c in COLUMNS))
    out.append(f'{"  median":<22}' + ''.join(f'{statistics.median(r[c] for r in rows):>11.2f}' for c in COLUMNS))
    return '\n'.join(out)


def _per_node(rows: list[dict]) -> str:
    """Median per node: spawned, ready - spawned (imports, rclpy init, node creation), gone, its CPU seconds
    (user + system, the last sample before it exited: a lower bound)."""
    nodes = sorted({n for r in rows for n in r['per_node']})
    out = [f'{"  node":<22}{"spawned":>11}{"imports+init":>14}{"gone":>11}{"CPU s":>9}']
    for n in nodes:
        vals = [r['per_node'].get(n) or {} for r in rows]

        def med(f):
            xs = [x for x in (f(v) for v in vals) if x is not None]
            return statistics.median(xs) if xs else float('nan')
        out.append(f'{"  " + n:<22}{med(lambda v: v.get("spawned")):>11.2f}'
                   f'{med(lambda v: (v["ready"] - v["spawned"]) if v.get("ready") is not None and v.get("spawned") is not None else None):>14.2f}'
                   f'{med(lambda v: v.get("gone")):>11.2f}{med(lambda v: v.get("cpu_s")):>9.2f}')
    return '\n'.join(out)


def _worktree(rev: str, where: Path) -> Path:
    try:
        subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--verify', f'{rev}^{{commit}}'], check=True,
                       capture_output=True)
    except subprocess.CalledProcessError:
        raise SystemExit(f'startup.py: --baseline {rev!r} is not a revision of {REPO}')
    subprocess.run(['git', '-C', str(REPO), 'worktree', 'add', '--detach', str(where), rev], check=True,
                   capture_output=True)
    return where


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--baseline', help='a revision to compare with (default: none, this tree only)')
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--modes', default='lockstep,realtime,composed')
    ap.add_argument('--poll-s', type=float, default=0.01, help='process-tree polling period [s]')
    ap.add_argument('--require-fixed-s', help='LOCKSTEP,REALTIME,COMPOSED: exit 1 if a current median is over')
    ap.add_argument('--json', type=Path)
    a = ap.parse_args()
    modes = [m.strip() for m in a.modes.split(',') if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or a.rounds < 1:
        ap.error(f'--modes: expected some of {", ".join(MODES)}, got {a.modes!r}' if bad else '--rounds: expected >= 1')
    bounds = None
    if a.require_fixed_s:
        try:
            bounds = dict(zip(MODES, (float(x) for x in a.require_fixed_s.split(','))))
        except ValueError:
            ap.error(f'--require-fixed-s: expected three numbers [s], got {a.require_fixed_s!r}')
    with tempfile.TemporaryDirectory(prefix='fgs_startup_') as tmp_s:
        tmp = Path(tmp_s)
        trees = {'current': None}
        if a.baseline:
            trees = {'baseline': str(_worktree(a.baseline, tmp / 'baseline') / 'fgs_nodes'), 'current': None}
        results = {m: {t: [] for t in trees} for m in modes}
        try:
            for k in range(a.rounds):
                for m in modes:
                    for t, pp in trees.items():
                        r = one_run(tmp / f'{m}_{t}_{k}', m, pythonpath=pp, poll_s=a.poll_s)
                        results[m][t].append(r)
                        print(f'round {k + 1}/{a.rounds} {m:<9} {t:<9} fixed {r["fixed"]:.2f} s '
                              f'(exit {r["exit"]:.2f} s)', file=sys.stderr, flush=True)
        finally:
            if a.baseline:
                subprocess.run(['git', '-C', str(REPO), 'worktree', 'remove', '--force', str(tmp / 'baseline')],
                               capture_output=True)
    print('seconds from `fgs run` (1 s runs of superbit_multi), medians over', a.rounds, 'rounds')
    for m in modes:
        for t in trees:
            print(_table(f'{m} {t}' + (f' ({a.baseline})' if t == 'baseline' else ''), results[m][t]))
            print(_per_node(results[m][t]))
        print()
    fixed = {m: {t: statistics.median(r['fixed'] for r in results[m][t]) for t in trees} for m in modes}
    print('fixed cost [s]   ' + '  '.join(f'{m}: ' + (f'{fixed[m]["baseline"]:.2f} -> ' if a.baseline else '')
                                        + f'{fixed[m]["current"]:.2f}'
                                        + (f' ({fixed[m]["baseline"] / fixed[m]["current"]:.1f}x)' if a.baseline else '')
                                        for m in modes))
    if a.json:
        a.json.write_text(json.dumps({'baseline': a.baseline, 'rounds': a.rounds, 'results': results,
                                      'fixed_s': fixed}, indent=2))
    if bounds:
        over = [f'{m} {fixed[m]["current"]:.2f} s > {bounds[m]:.2f} s' for m in modes if fixed[m]['current'] > bounds[m]]
        if over:
            print('over the bound: ' + '; '.join(over), file=sys.stderr)
            sys.exit(1)


if __name__ == '__main__':
    main()
