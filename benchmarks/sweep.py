"""Sweep benchmark, in one run: points per wall second for a plain loop, 1 Dask worker and 2 Dask workers.

The same points (SuperBIT multi/single, science extent swept, several seeds; --duration-s each) are run
on this machine by: a plain Python loop over ``fgs_nodes.sweep.run_point`` in a fresh process (the
baseline), and ``fgs_nodes.sweep.run_sweep`` on an in-process LocalCluster of 1 and of 2 worker processes
(cluster start-up included, as a user sees it), and of 2 workers without
``fgs_nodes.cluster.freeze_heap_plugin`` (its A/B); and, as what a second process gives without Dask, two
plain loops at once, each over half the points (split in advance) in its own new interpreter. The runners take turns,
--rounds times, so that the machine's drift falls on all of them. Prints each round's ratios to that
round's loop and their medians (also the steady rate after start-up:
each worker's from its first finished point to its last), and each worker's RSS after its first and after
its last point (memory flat over a sweep). Stops with an error if any runner's metrics differ from the
loop's, bit for bit.

Run:  . ros2_ws/env.sh && python benchmarks/sweep.py [--points 24] [--duration-s 60] [--rounds 3]
      . ros2_ws/env.sh && python benchmarks/sweep.py --preset focal-plane-size   (the study's sweep, 300 s points)
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

from fgs_nodes import cluster as C  # noqa: E402
from fgs_nodes.cli.args import positive_float, positive_int  # noqa: E402
from fgs_nodes import sweep as S  # noqa: E402
from fgs_nodes.core.scenario import from_document, parse_yaml  # noqa: E402


def _rss_mb() -> float:
    import psutil
    return psutil.Process().memory_info().rss / 1e6


def run_point_with_rss(text: str) -> dict:
    """run_point, plus the worker's pid and RSS after the point (for the memory figure) and when it started
    and ended [s, epoch]."""
    import os
    t_start = time.time()
    out = S.run_point(text)
    out.update(pid=os.getpid(), rss_mb=_rss_mb(), t_start=t_start, t_done=time.time())
    return out


def steady_rate(rows: list[dict]) -> float:
    """Points per second once the workers are warm: per worker, the points it finished after its first one
    over the time from its first finish to its last, summed over the workers (points/s)."""
    by_pid: dict = {}
    for r in rows:
        by_pid.setdefault(r['pid'], []).append(r['t_done'])
    return sum((len(t) - 1) / (max(t) - min(t)) for t in by_pid.values() if len(t) > 1)


RUNNERS = ('loop', '1 worker', '2 workers', '2 workers, heap not frozen', '2 loops in parallel, no Dask')


def run_one(name: str, points: list, loop_rows: list | None) -> tuple[float, list | None, float]:
    """Wall time [s] of the points on one runner, the rows (None for the loop) and the start-up [s]: from the
    call to the first point's start (the cluster's start and the task's hand-over; 0 for the loop)."""
    if name == 'loop':
        return _timed_loop(points, loop_rows), None, 0.0
    if name.startswith('2 loops'):
        return _two_loops(points, loop_rows), None, 0.0
    workers = int(name[0])
    saved = C._with_plugin
    if 'not frozen' in name:   # the A/B of fgs_nodes.cluster.freeze_heap_plugin: the same cluster without it
        C._with_plugin = lambda c: c
    try:
        with tempfile.TemporaryDirectory() as d:
            t0, epoch0 = time.perf_counter(), time.time()
            rows = S.run_sweep(points, d, workers=workers, runner=run_point_with_rss, log=None)
            wall = time.perf_counter() - t0
    finally:
        C._with_plugin = saved
    if loop_rows is not None and any(r['sigma_sci_arcsec'] != a['sigma_sci_arcsec'] for r, a in zip(rows, loop_rows)):
        raise SystemExit(f'{name}: metrics differ from the loop\'s')
    return wall, rows, min(r['t_start'] for r in rows) - epoch0


def _loop(texts: list[str]) -> tuple[float, list]:
    """The plain loop, run in a fresh process: its wall time [s] and each point's sigma_sci."""
    t0 = time.perf_counter()
    sigmas = [S.run_point(t)['sigma_sci_arcsec'] for t in texts]
    return time.perf_counter() - t0, sigmas


def _timed_loop(points: list, loop_rows: list | None) -> float:
    """The plain loop over the points in a new interpreter each time (spawned: it imports what a user's loop
    would, not this process's Dask client and scheduler, whose heap would slow its garbage collections)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as ex:
        wall, sigmas = ex.submit(_loop, [p.scenario_yaml for p in points]).result()
    if loop_rows is not None and sigmas != [r['sigma_sci_arcsec'] for r in loop_rows]:
        raise SystemExit("loop: metrics differ from this process's")
    return wall


def _two_loops(points: list, loop_rows: list | None) -> float:
    """What the machine gives two independent processes: the points split in two plain loops, each in its own
    new interpreter, run at once (wall time [s] from starting the processes to both loops done)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    texts = [p.scenario_yaml for p in points]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context('spawn')) as ex:
        halves = [ex.submit(_loop, texts[0::2]), ex.submit(_loop, texts[1::2])]
        (_, even), (_, odd) = (f.result() for f in halves)
    wall = time.perf_counter() - t0
    sigmas = [None] * len(texts)
    sigmas[0::2], sigmas[1::2] = even, odd
    if loop_rows is not None and sigmas != [r['sigma_sci_arcsec'] for r in loop_rows]:
        raise SystemExit("2 loops: metrics differ from this process's")
    return wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--points', type=positive_int, default=24,
                    help='points (a multiple of 4: 2 modes x extents x seeds)')
    ap.add_argument('--duration-s', type=positive_float, default=None,
                    help='simulated seconds per point (default: 60, or the base scenario\'s with --preset)')
    ap.add_argument('--preset', choices=('focal-plane-size',),
                    help='instead of --points: the points of `fgs sweep --preset focal-plane-size` (8 x 3 seeds x 2)')
    ap.add_argument('--rounds', type=positive_int, default=3,
                    help='rounds of every runner, interleaved (this machine drifts by 10-20 %% over minutes)')
    args = ap.parse_args(argv)
    if args.preset:   # the study's sweep, as `fgs sweep --preset focal-plane-size` plans it
        base, axes = S.focal_plane_size(n=8)
        points = S.plan(base, axes, seeds=(1, 2, 3), duration_s=args.duration_s, zip_axes=True)
        what = f'--preset {args.preset} (GigaBIT, 8 sizes, 3 seeds, single + multi)'
    else:
        n_ext = max(1, args.points // 4)
        axes = [S.Axis('optics_plant.science_extent_x_mm', tuple(24.0 + 6.0 * i for i in range(n_ext)))]
        points = S.plan(REPO / 'scenarios' / 'superbit_multi.yaml', axes, seeds=(1, 2),
                        duration_s=args.duration_s or 60.0)
        what = f'SuperBIT, science extent x {n_ext} values, 2 seeds, single + multi'
    duration_s = from_document(parse_yaml(points[0].scenario_yaml)).duration_s
    print(f'{len(points)} points of {duration_s:g} s ({what}), {args.rounds} round(s) of: {", ".join(RUNNERS)}')
    loop_rows = [S.run_point(p.scenario_yaml) for p in points]   # the reference metrics (and a warm-up)
    ratios: dict = {n: [] for n in RUNNERS}
    steady: dict = {n: [] for n in RUNNERS}
    startup: dict = {n: [] for n in RUNNERS}
    last_rows: dict = {}
    for k in range(args.rounds):
        walls = {}
        for name in RUNNERS:
            walls[name], rows, t_up = run_one(name, points, loop_rows)
            startup[name].append(t_up)
            if rows:
                last_rows[name] = rows
                steady[name].append(steady_rate(rows) / (len(points) / walls['loop']))
            ratios[name].append(walls['loop'] / walls[name])
        print(f'  round {k + 1}: loop {len(points) / walls["loop"]:.2f} points/s; vs loop: '
              + ', '.join(f'{n} {ratios[n][-1]:.2f}x' + (f' (steady {steady[n][-1]:.2f}x)' if steady[n] else '')
                          for n in RUNNERS[1:]))
    print(f"\n  {'runner':<28} {'vs loop, median (min-max)':>26}   {'steady vs loop, median':>22}   "
          f"{'start-up [s], median':>20}")
    for name in RUNNERS:
        r = ratios[name]
        st = f'{statistics.median(steady[name]):21.2f}x' if steady[name] else f'{"":22}'
        print(f'  {name:<28} {statistics.median(r):10.2f}x ({min(r):.2f}-{max(r):.2f})       {st}   '
              f'{statistics.median(startup[name]):20.2f}')
    ceiling = [a / b for a, b in zip(ratios['2 workers'], ratios[RUNNERS[-1]])]
    print(f'\n  2 workers against 2 loops in parallel (a second process without Dask), median: '
          f'{statistics.median(ceiling):.2f} ({min(ceiling):.2f}-{max(ceiling):.2f})')
    by_pid: dict = {}
    for r in sorted(last_rows['2 workers'], key=lambda r: r['t_done']):   # in the order each worker finished them
        by_pid.setdefault(r['pid'], []).append(r['rss_mb'])
    print('\n  worker RSS after its first / last point [MB] (2 workers, last round):')
    for pid, rss in by_pid.items():
        print(f'    pid {pid}: {rss[0]:.1f} -> {rss[-1]:.1f} ({len(rss)} points)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
