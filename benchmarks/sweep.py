"""Sweep benchmark, in one run: points per wall second for a plain loop, 1 Dask worker and 2 Dask workers.

The same points (SuperBIT multi/single, science extent swept, several seeds; --duration-s each) are run
three ways on this machine, one after the other: a plain Python loop over ``fgs_nodes.sweep.run_point``
(the baseline), and ``fgs_nodes.sweep.run_sweep`` on an in-process LocalCluster of 1 and of 2 worker
processes (cluster start-up included, as a user sees it). Prints points/s and the ratio to the loop (also
the steady rate after start-up: first finished point to last), and
each worker's RSS after its first and after its last point (memory flat over a sweep). Also checks that
all three give the same metrics, bit for bit.

Run:  . ros2_ws/env.sh && python benchmarks/sweep.py [--points 24] [--duration-s 60]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

from fgs_nodes import sweep as S  # noqa: E402


def _rss_mb() -> float:
    import psutil
    return psutil.Process().memory_info().rss / 1e6


def run_point_with_rss(text: str) -> dict:
    """run_point, plus the worker's pid and RSS after the point (for the memory figure)."""
    import os
    out = S.run_point(text)
    out.update(pid=os.getpid(), rss_mb=_rss_mb(), t_done=time.time())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--points', type=int, default=24, help='points (a multiple of 4: 2 modes x extents x seeds)')
    ap.add_argument('--duration-s', type=float, default=60.0)
    args = ap.parse_args(argv)
    n_ext = max(1, args.points // 4)
    axes = [S.Axis('optics_plant.science_extent_x_mm', tuple(24.0 + 6.0 * i for i in range(n_ext)))]
    points = S.plan(REPO / 'scenarios' / 'superbit_multi.yaml', axes, seeds=(1, 2), duration_s=args.duration_s)
    print(f'{len(points)} points of {args.duration_s:g} s (SuperBIT, science extent x {n_ext} values, 2 seeds, '
          f'single + multi)')
    t0 = time.perf_counter()
    loop = [S.run_point(p.scenario_yaml) for p in points]
    t_loop = time.perf_counter() - t0
    res = {'loop': (t_loop, None)}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            rows = S.run_sweep(points, d, workers=workers, runner=run_point_with_rss, log=None)
            res[f'{workers} worker' + ('s' if workers > 1 else '')] = (time.perf_counter() - t0, rows)
        same = all(r['sigma_sci_arcsec'] == a['sigma_sci_arcsec'] for r, a in zip(rows, loop))
        print(f'  {workers} worker(s): metrics equal to the loop, bit for bit: {same}')
    print(f"\n  {'runner':<10} {'wall [s]':>9} {'points/s':>9} {'vs loop':>8}   {'steady points/s':>15} {'vs loop':>8}")
    for name, (wall, rows) in res.items():
        steady = ''
        if rows:   # after cluster start-up: from the first finished point to the last (each worker warm)
            done = sorted(r['t_done'] for r in rows)
            rate = (len(done) - 1) / (done[-1] - done[0])
            steady = f'{rate:15.2f} {rate / (len(points) / t_loop):7.2f}x'
        print(f'  {name:<10} {wall:9.2f} {len(points) / wall:9.2f} {t_loop / wall:7.2f}x   {steady}')
    rows = res['2 workers'][1]
    by_pid: dict = {}
    for r in sorted(rows, key=lambda r: r['t_done']):   # in the order each worker finished them
        by_pid.setdefault(r['pid'], []).append(r['rss_mb'])
    print('\n  worker RSS after its first / last point [MB] (2 workers):')
    for pid, rss in by_pid.items():
        print(f'    pid {pid}: {rss[0]:.1f} -> {rss[-1]:.1f} ({len(rss)} points)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
