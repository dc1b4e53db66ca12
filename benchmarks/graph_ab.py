"""Lockstep node graph, this tree against a baseline revision, interleaved in one run (issue 13: before / after).

The node processes of a baseline run import ``fgs_nodes`` from a ``git worktree`` of ``--baseline`` (put first on
their ``PYTHONPATH``), everything else (launcher, messages, scenario) is this tree's; runs alternate baseline /
current for ``--rounds`` rounds, so a noisy machine slows both alike. Each run is SuperBIT multi-star, every node its
own process (``--compose`` for the composed mode), ``--lockstep-s`` simulated seconds; per run it prints simulated
seconds per wall second (from the coordinator's first step to its last) and the graph's CPU seconds per simulated
second (every node process, psutil, sampled to their exit), and at the end the medians and their ratio.

The baseline must share this tree's ``fgs_msgs`` definitions and parameter schema (the launcher writes the params).

With ``--realtime-s``, also realtime runs interleaved the same way: centroid-to-command p50/p99 (recorder receive
times, ``evaluate.timing``) beside the bare Python 100 Hz loop's p99 measured during each run (the machine's floor).

``--require-ratio R`` makes it a check: exit 1 when this tree's median rate is under R times the baseline's. Issue
13 states its targets on its own machine, where the tree it started from (612e22d) ran 8.9 sim-s per wall-s: the
20x floor is then 20 / 8.9 = 2.25x that tree and the 30x aim 30 / 8.9 = 3.37x, ratios that hold on a machine
slower or faster than that one (these machines' speed varies from hour to hour: the baseline has run 4.3-6.9 here).

Run:  . ros2_ws/env.sh && python benchmarks/graph_ab.py --baseline 612e22d [--lockstep-s 60] [--rounds 3] [--compose]
                                                          [--realtime-s 30] [--pin-cpus] [--require-ratio 2.25]
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))
sys.path.insert(0, str(REPO / 'benchmarks'))

from graph import SCENARIO, bench_realtime, lockstep_run  # noqa: E402  (benchmarks/graph.py: the same runs and CPU)
from fgs_nodes.core.scenario import load_scenario  # noqa: E402


def _env(pythonpath):
    return {'PYTHONPATH': pythonpath + os.pathsep + os.environ.get('PYTHONPATH', '')} if pythonpath else None


def one_run(label: str, tmp: Path, k: int, sc, *, compose: bool, pythonpath: str | None, pin_cpus: bool = False) -> dict:
    r = lockstep_run(sc, tmp / f'{label}_{k}', compose=compose, extra_env=_env(pythonpath), pin_cpus=pin_cpus)
    return {'rate': r['sim_s_per_wall_s'], 'cpu_per_sim_s': r['cpu_s_per_sim_s']}


def one_realtime_run(label: str, tmp: Path, k: int, duration_s: float, *, pythonpath: str | None) -> dict:
    r = bench_realtime(duration_s, tmp, run_dir=tmp / f'rt_{label}_{k}', extra_env=_env(pythonpath))
    c2c, floor = r['centroid_to_command'], r['floor_bare_loop_100hz']
    return {'c2c_p50_ms': c2c['p50_ms'], 'c2c_p99_ms': c2c['p99_ms'], 'floor_p99_ms': floor['p99_ms']}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--baseline', required=True, help='git revision of the baseline fgs_nodes')
    ap.add_argument('--lockstep-s', type=float, default=60.0)
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--compose', action='store_true')
    ap.add_argument('--pin-cpus', action='store_true',
                    help="this tree's lockstep runs pinned (fgs run --pin-cpus; the baseline's not): with "
                         "--baseline HEAD, what pinning buys")
    ap.add_argument('--realtime-s', type=float, default=0.0,
                    help='also realtime runs of this many wall seconds, interleaved the same way (0: none)')
    ap.add_argument('--require-ratio', type=float, default=None, metavar='R',
                    help="exit 1 when this tree's median lockstep rate is under R x the baseline's")
    a = ap.parse_args()
    if a.require_ratio is not None and not (math.isfinite(a.require_ratio) and a.require_ratio > 0):
        ap.error(f'--require-ratio: expected a finite number > 0, got {a.require_ratio}')
    ratio = None
    with tempfile.TemporaryDirectory(prefix='fgs_graph_ab_') as td:
        tmp = Path(td)
        sc = load_scenario(SCENARIO, duration_s=a.lockstep_s)
        base = tmp / 'baseline'
        made = subprocess.run(['git', '-C', str(REPO), 'worktree', 'add', '--detach', str(base), a.baseline],
                              capture_output=True, text=True)
        if made.returncode:
            ap.error(f'--baseline {a.baseline}: not a revision of {REPO} ({made.stderr.strip().splitlines()[-1]})')
        try:
            rev = subprocess.run(['git', '-C', str(base), 'rev-parse', '--short', 'HEAD'], check=True,
                                 capture_output=True, text=True).stdout.strip()
            mode = ('composed' if a.compose else 'separate processes') + (', this tree pinned (--pin-cpus)'
                                                                          if a.pin_cpus else '')
            print(f'lockstep SuperBIT multi-star {a.lockstep_s:g} s, {mode}: baseline {rev} vs this tree, '
                  f'{a.rounds} rounds interleaved')
            runs = {'baseline': [], 'current': []}
            for k in range(a.rounds):
                for label, pp in (('baseline', str(base / 'fgs_nodes')), ('current', None)):
                    r = one_run(label, tmp, k, sc, compose=a.compose, pythonpath=pp,
                                pin_cpus=a.pin_cpus and label == 'current')
                    runs[label].append(r)
                    print(f'  round {k + 1} {label:9s} {r["rate"]:6.2f} sim-s per wall-s   '
                          f'CPU {r["cpu_per_sim_s"]:.3f} s per sim-s', flush=True)
            med = {lb: {m: statistics.median(x[m] for x in rs) for m in ('rate', 'cpu_per_sim_s')}
                   for lb, rs in runs.items()}
            ratio = med["current"]["rate"] / med["baseline"]["rate"]
            print(f'median: baseline {med["baseline"]["rate"]:.2f}, this tree {med["current"]["rate"]:.2f} sim-s '
                  f'per wall-s ({ratio:.2f}x); CPU '
                  f'{med["baseline"]["cpu_per_sim_s"]:.3f} -> {med["current"]["cpu_per_sim_s"]:.3f} s per sim-s '
                  f'({med["current"]["cpu_per_sim_s"] / med["baseline"]["cpu_per_sim_s"]:.2f}x)')
            if a.realtime_s > 0:
                print(f'realtime SuperBIT multi-star {a.realtime_s:g} s beside the bare 100 Hz loop (the floor), '
                      f'{a.rounds} rounds interleaved')
                rt = {'baseline': [], 'current': []}
                for k in range(a.rounds):
                    for label, pp in (('baseline', str(base / 'fgs_nodes')), ('current', None)):
                        r = one_realtime_run(label, tmp, k, a.realtime_s, pythonpath=pp)
                        rt[label].append(r)
                        print(f'  round {k + 1} {label:9s} centroid -> command p50 {r["c2c_p50_ms"]:.2f} ms, '
                              f'p99 {r["c2c_p99_ms"]:.2f} ms; floor p99 {r["floor_p99_ms"]:.2f} ms', flush=True)
                for label, rs in rt.items():
                    print(f'median {label:9s} centroid -> command p50 '
                          f'{statistics.median(x["c2c_p50_ms"] for x in rs):.2f} ms, p99 '
                          f'{statistics.median(x["c2c_p99_ms"] for x in rs):.2f} ms; floor p99 '
                          f'{statistics.median(x["floor_p99_ms"] for x in rs):.2f} ms')
        finally:
            subprocess.run(['git', '-C', str(REPO), 'worktree', 'remove', '--force', str(base)], capture_output=True)
    if a.require_ratio is not None:
        ok = ratio >= a.require_ratio
        print(f'{"PASS" if ok else "FAIL"}: this tree ran {ratio:.2f}x the baseline (required: {a.require_ratio:g}x)')
        if not ok:
            sys.exit(1)


if __name__ == '__main__':
    main()
