"""Node-graph benchmark, in one run.

1. lockstep: simulated seconds per wall second for SuperBIT multi-star (300 s
   by default), all nodes as separate processes, the same pinned to CPUs
   (``fgs run --pin-cpus``: the loop on one CPU, the rest on the others) and
   composed (``fgs run --compose``: the scenario nodes in one process), with the
   graph's CPU seconds per simulated second, beside the reference engine's
   figure for the same scenario;
2. realtime (wall clock, --realtime-s): per-topic rates, disturbance step lag
   (message receive time minus its absolute deadline), centroid-to-command
   latency p50/p99 (recorder receive time of FsmCommand(k) minus that of the
   Centroid read out at step k) and CPU per node (psutil), beside the floor
   measured at the same time: the wake-up lag of a bare Python
   absolute-deadline loop at 100 Hz.

With ``--foxglove``, instead: the Foxglove bridge's cost (``fgs run --foxglove``). Lockstep runs alternate
without and with the bridge, a WebSocket client subscribed to every channel it serves (``--rounds`` rounds:
sim-s per wall-s and CPU s per sim-s, the bridge's own CPU apart, medians), then one realtime run without and one
with it: centroid-to-command latency beside the floor, and what the client received.

Run:  . ros2_ws/env.sh && python benchmarks/graph.py [--lockstep-s 300] [--realtime-s 60] [--json out.json]
      python benchmarks/graph.py --foxglove [--lockstep-s 60] [--rounds 3] [--realtime-s 30]
"""
from __future__ import annotations

import argparse
import json
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))
sys.path.insert(0, str(REPO / 'tests' / 'helpers'))   # foxglove_client: the Foxglove protocol client of the tests

from fgs_nodes.core.engine import run  # noqa: E402
from fgs_nodes.core.scenario import load_scenario  # noqa: E402
from fgs_nodes.evaluate.timing import lag_stats, realtime_timing  # noqa: E402
from fgs_nodes.graph.run import BRIDGE_NODE, run_scenario  # noqa: E402

SCENARIO = REPO / 'scenarios' / 'superbit_multi.yaml'

FLOOR_CODE = r'''
import json, sys, time
dt, n = 0.01, int(float(sys.argv[1]) / 0.01)
t0 = time.monotonic() + 0.1
lags = []
for k in range(n):
    d = t0 + k * dt
    s = d - time.monotonic()
    if s > 0:
        time.sleep(s)
    lags.append(time.monotonic() - d)
print(json.dumps(lags))
'''


class CpuSampler(threading.Thread):
    """Samples the CPU time of every node process of a run (found by its params file)."""

    def __init__(self, run_dir: Path):
        super().__init__(daemon=True)
        self.run_dir = run_dir
        self.cpu = {}
        self.first = {}
        self.stop = False

    def _procs(self):
        out = {}
        params = str(self.run_dir / 'params')
        for p in psutil.process_iter(['pid', 'cmdline']):
            cmd = p.info['cmdline'] or []
            if any(x.endswith('/composed') for x in cmd[:2]) and any(params in a for a in cmd):
                out['composed'] = p          # fgs run --compose: every scenario node in this one process
                continue
            for a in cmd:
                if a.startswith(params):
                    out[Path(a).stem] = p
        return out

    def run(self):
        while not self.stop:
            for name, p in self._procs().items():
                try:
                    ct = p.cpu_times()
                    now = time.monotonic()
                    self.first.setdefault(name, (now, ct.user + ct.system))
                    self.cpu[name] = (now, ct.user + ct.system)
                except psutil.Error:
                    pass
            time.sleep(0.2)

    def cpu_s(self) -> float:
        """CPU seconds of every sampled process between its first and last sample (a lower bound: up to
        0.2 s of each process's start and end fall outside)."""
        return sum(self.cpu[n][1] - self.first[n][1] for n in self.cpu)

    def percent(self):
        return {n: 100.0 * (self.cpu[n][1] - self.first[n][1]) / max(self.cpu[n][0] - self.first[n][0], 1e-9)
                for n in self.cpu}


def lockstep_run(sc, run_dir, *, compose, extra_env=None, pin_cpus=False, foxglove=None):
    """One lockstep run of ``sc``: its rate, wall times and graph CPU per simulated second (benchmarks/graph_ab.py
    too; ``extra_env`` goes to the node processes; ``pin_cpus``: ``fgs run --pin-cpus``; ``foxglove``: ``(host,
    port)`` of ``fgs run --foxglove``, the bridge's CPU given apart)."""
    sampler = CpuSampler(run_dir)
    sampler.start()
    s = run_scenario(sc, out_dir=run_dir, time_mode='lockstep', progress=False, compose=compose, extra_env=extra_env,
                     pin_cpus=pin_cpus, foxglove=foxglove)
    sampler.stop = True
    sampler.join()
    if not s.ok:
        raise SystemExit(f'lockstep run failed ({"composed" if compose else "separate processes"}): {s.message}')
    bridge = sampler.cpu.get(BRIDGE_NODE)
    return {'sim_s_per_wall_s': s.data['sim_s_per_wall_s'], 'run_wall_s': s.data['run_wall_s'],
            'total_wall_s_incl_startup': s.data['total_wall_s'],
            'cpu_s_per_sim_s': sampler.cpu_s() / s.data['sim_s'], 'processes': len(sampler.cpu),
            'bridge_cpu_s_per_sim_s': (bridge[1] - sampler.first[BRIDGE_NODE][1]) / s.data['sim_s'] if bridge else None}


def bench_lockstep(duration_s, tmp):
    """The engine, the graph as separate processes and the graph composed (one process for the scenario
    nodes), on the same scenario one after the other."""
    sc = load_scenario(SCENARIO, duration_s=duration_s)
    ref = run(sc)
    eng = duration_s / ref.wall_s
    sep = lockstep_run(sc, tmp / 'lockstep', compose=False)
    pinned = lockstep_run(sc, tmp / 'lockstep_pinned', compose=False, pin_cpus=True)
    comp = lockstep_run(sc, tmp / 'lockstep_composed', compose=True)
    return {'duration_s': duration_s, 'graph_sim_s_per_wall_s': sep['sim_s_per_wall_s'], 'pinned': pinned,
            'graph_run_wall_s': sep['run_wall_s'], 'graph_total_wall_s_incl_startup': sep['total_wall_s_incl_startup'],
            'graph_cpu_s_per_sim_s': sep['cpu_s_per_sim_s'], 'composed': comp,
            'engine_sim_s_per_wall_s': eng, 'engine_wall_s': ref.wall_s,
            'engine_over_graph': eng / sep['sim_s_per_wall_s']}


def bench_realtime(duration_s, tmp, *, run_dir=None, extra_env=None, foxglove=None):
    """A realtime run of ``duration_s`` beside the bare-loop floor: rates, timing, CPU per node (benchmarks/graph_ab.py
    too; ``extra_env`` goes to the node processes; ``foxglove``: as :func:`lockstep_run`)."""
    run_dir = run_dir or tmp / 'realtime'
    sampler = CpuSampler(run_dir)
    sampler.start()
    floor = subprocess.Popen([sys.executable, '-c', FLOOR_CODE, str(duration_s)], stdout=subprocess.PIPE, text=True)
    s = run_scenario(SCENARIO, out_dir=run_dir, time_mode='realtime', duration_s=duration_s, progress=False,
                     extra_env=extra_env, foxglove=foxglove)
    sampler.stop = True
    floor_lags = json.loads(floor.communicate()[0])
    if not s.ok:
        raise SystemExit(f'realtime run failed: {s.message}')
    t = realtime_timing(s.bag_path)
    return {'duration_s': duration_s, **t, 'cpu_percent': sampler.percent(),
            'floor_bare_loop_100hz': lag_stats(floor_lags)}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def watched(run, **kw):
    """``run(..., foxglove=(host, port), **kw)`` with a Foxglove client subscribed to every channel of the bridge;
    returns the run's result with ``viewer``: the messages and bytes the client received."""
    from foxglove_client import FoxgloveClient
    port = _free_port()
    client = FoxgloveClient(port, None, connect_timeout_s=120.0, keep_payload=False)
    client.start()
    try:
        r = run(foxglove=('127.0.0.1', port), **kw)
    finally:
        client.close()
    if client.error is not None:
        raise SystemExit(f'the Foxglove client failed: {client.error!r}')
    r['viewer'] = {'messages': sum(len(v) for v in client.messages.values()), 'mbytes': client.bytes / 1e6,
                   'channels': len(client.channels)}
    return r


def bench_foxglove(lockstep_s, realtime_s, rounds, tmp):
    """Lockstep without / with the bridge (and a client on every channel), alternating; realtime without and with."""
    sc = load_scenario(SCENARIO, duration_s=lockstep_s)
    off, on = [], []
    for k in range(rounds):
        off.append(lockstep_run(sc, tmp / f'fox_off_{k}', compose=False))
        on.append(watched(lockstep_run, sc=sc, run_dir=tmp / f'fox_on_{k}', compose=False))
        print(f"  round {k + 1}: {off[-1]['sim_s_per_wall_s']:.2f} without, {on[-1]['sim_s_per_wall_s']:.2f} with the "
              f"bridge [sim-s per wall-s]", file=sys.stderr, flush=True)
    med = lambda rs, key: statistics.median(r[key] for r in rs)  # noqa: E731
    out = {'lockstep_s': lockstep_s, 'rounds': rounds, 'off': off, 'on': on,
           'median_off': {k: med(off, k) for k in ('sim_s_per_wall_s', 'cpu_s_per_sim_s')},
           'median_on': {k: med(on, k) for k in ('sim_s_per_wall_s', 'cpu_s_per_sim_s', 'bridge_cpu_s_per_sim_s')}}
    if realtime_s > 0:
        out['realtime_off'] = bench_realtime(realtime_s, tmp, run_dir=tmp / 'fox_rt_off')
        out['realtime_on'] = watched(bench_realtime, duration_s=realtime_s, tmp=tmp, run_dir=tmp / 'fox_rt_on')
    return out


def print_foxglove(fx) -> None:
    mo, mn = fx['median_off'], fx['median_on']
    print(f"\nFoxglove bridge, lockstep SuperBIT multi-star {fx['lockstep_s']:g} s, {fx['rounds']} rounds alternating "
          f"(medians):")
    print(f"  without the bridge   {mo['sim_s_per_wall_s']:7.2f} sim-s per wall-s   CPU {mo['cpu_s_per_sim_s']:.3f} s per sim-s")
    print(f"  with it and a client {mn['sim_s_per_wall_s']:7.2f} sim-s per wall-s   CPU {mn['cpu_s_per_sim_s']:.3f} s per sim-s "
          f"(the bridge {mn['bridge_cpu_s_per_sim_s']:.3f}); {mn['sim_s_per_wall_s'] / mo['sim_s_per_wall_s']:.2f}x")
    v = fx['on'][-1]['viewer']
    print(f"  the client got {v['messages']} messages ({v['mbytes']:.1f} MB) on {v['channels']} channels in the last run")
    for key, label in (('realtime_off', 'realtime, without the bridge'), ('realtime_on', 'realtime, with it and a client')):
        if key in fx:
            rt = fx[key]
            c, f = rt['centroid_to_command'], rt['floor_bare_loop_100hz']
            print(f"  {label:<32} centroid -> command p50 {c['p50_ms']:.3f} ms p99 {c['p99_ms']:.3f} ms "
                  f"(floor p99 {f['p99_ms']:.3f} ms; n={c['n']})")
    if 'realtime_on' in fx:
        print(f"  the client got {fx['realtime_on']['viewer']['messages']} messages in the realtime run; bridge CPU "
              f"{fx['realtime_on']['cpu_percent'].get(BRIDGE_NODE, float('nan')):.1f} % of one core")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--lockstep-s', type=float, default=None, help='default 300 s (--foxglove: 60 s)')
    ap.add_argument('--realtime-s', type=float, default=None, help='default 60 s (--foxglove: 30 s)')
    ap.add_argument('--foxglove', action='store_true', help="the Foxglove bridge's cost instead (see above)")
    ap.add_argument('--rounds', type=int, default=3, help='--foxglove: lockstep rounds without / with the bridge')
    ap.add_argument('--json', type=Path)
    args = ap.parse_args(argv)
    if args.foxglove:
        with tempfile.TemporaryDirectory(prefix='fgs-bench-') as d:
            print('Foxglove bridge: lockstep without / with, then realtime ...', file=sys.stderr, flush=True)
            fx = bench_foxglove(args.lockstep_s or 60.0, 30.0 if args.realtime_s is None else args.realtime_s,
                                args.rounds, Path(d))
        print_foxglove(fx)
        if args.json:
            args.json.write_text(json.dumps({'foxglove': fx}, indent=2, default=str))
        return 0
    args.lockstep_s = args.lockstep_s or 300.0
    args.realtime_s = 60.0 if args.realtime_s is None else args.realtime_s
    with tempfile.TemporaryDirectory(prefix='fgs-bench-') as d:
        tmp = Path(d)
        print(f'lockstep: SuperBIT multi-star, {args.lockstep_s:g} s ...', file=sys.stderr, flush=True)
        ls = bench_lockstep(args.lockstep_s, tmp)
        print(f'realtime: SuperBIT multi-star, {args.realtime_s:g} s ...', file=sys.stderr, flush=True)
        rt = bench_realtime(args.realtime_s, tmp)
    c = ls['composed']
    print(f"\nlockstep, SuperBIT multi-star {ls['duration_s']:g} s:")
    print(f"  node graph, separate processes {ls['graph_sim_s_per_wall_s']:8.2f} sim-s per wall-s  "
          f"({ls['graph_run_wall_s']:.1f} s; {ls['graph_total_wall_s_incl_startup']:.1f} s with start-up; "
          f"CPU {ls['graph_cpu_s_per_sim_s']:.3f} s per sim-s)")
    pn = ls['pinned']
    print(f"  separate processes, pinned     {pn['sim_s_per_wall_s']:8.2f} sim-s per wall-s  ({pn['run_wall_s']:.1f} s; "
          f"{pn['total_wall_s_incl_startup']:.1f} s with start-up; CPU {pn['cpu_s_per_sim_s']:.3f} s per sim-s; "
          f"fgs run --pin-cpus; {pn['sim_s_per_wall_s'] / ls['graph_sim_s_per_wall_s']:.2f}x unpinned)")
    print(f"  node graph, composed           {c['sim_s_per_wall_s']:8.2f} sim-s per wall-s  ({c['run_wall_s']:.1f} s; "
          f"{c['total_wall_s_incl_startup']:.1f} s with start-up; CPU {c['cpu_s_per_sim_s']:.3f} s per sim-s; "
          f"{c['sim_s_per_wall_s'] / ls['graph_sim_s_per_wall_s']:.2f}x the separate processes)")
    print(f"  reference engine               {ls['engine_sim_s_per_wall_s']:8.1f} sim-s per wall-s  ({ls['engine_wall_s']:.2f} s)")
    print(f"  engine / graph                 {ls['engine_over_graph']:8.1f}x      (issue 13's aim: separate processes "
          f">= 30x real time)")
    print(f"\nrealtime, {rt['duration_s']:g} s wall clock:")
    print('  topic                          count    rate [Hz]')
    for t, v in rt['rates'].items():
        r = f"{v['rate_hz']:.3f}" if v['rate_hz'] else '-'
        print(f"  {t:<30} {v['count']:>6} {r:>11}")

    def row(label, s):
        print(f"  {label:<40} p50 {s['p50_ms']:7.3f} ms  p99 {s['p99_ms']:7.3f} ms  max {s['max_ms']:7.2f} ms  "
              f">5 ms {s['late_gt_5ms_pct']:5.2f} %  (n={s['n']})")
    row('floor: bare Python 100 Hz deadline loop', rt['floor_bare_loop_100hz'])
    row('step lag (Attitude recv - deadline)', rt['step_lag'])
    row('centroid -> command (recorder recv)', rt['centroid_to_command'])
    row('deadline -> command, readout steps', rt['deadline_to_command_at_readout'])
    row('deadline -> command, all steps', rt['command_lag_all_steps'])
    print('  CPU per node [% of one core]: ' + ', '.join(f'{n} {v:.1f}' for n, v in sorted(rt['cpu_percent'].items())))
    if args.json:
        args.json.write_text(json.dumps({'lockstep': ls, 'realtime': rt}, indent=2, default=str))
    return 0


if __name__ == '__main__':
    sys.exit(main())
