"""Batched reference engine against the scalar one, in one run, on one core (points of 300 s, exact projection).

1. ``focal-plane-size``: the sweep preset's 48 points (8 geometries x 3 seeds x single/multi), in this process:
   the scalar engine on ``--scalar-points`` of them (its points/s), the batched engine on all 48 in one batch;
   the ratio of points/s (CPU time of this process, which other load on the machine inflates less than wall
   time; wall time printed too), after an untimed 10 s warm-up of each, ``--rounds`` times alternated and its
   median given (a slow minute of a shared
   machine then falls on one round, not on one side); every batched point's metrics against the scalar ones
   run.
2. ``fgs sweep --preset focal-plane-size`` end to end (a fresh process: planning, the batch, in that process as
   the work is small, the table and figure), wall time.
3. ``fgs batch -n 100 --seed 1 --no-bags`` end to end, wall time; with ``--batch-scalar`` also the same command
   with ``--engine scalar`` and the two tables compared.
4. ``kalman``: ``--kalman-points`` (default 48) points of ``scenarios/superbit_kalman.yaml`` (the gyro-aided
   Kalman filter; seeds 1.., controller gain scales 0.8 to 1.2), in this process: the scalar engine on
   ``--kalman-scalar-points`` of them, the batched engine on all in one batch; the ratio of points/s (CPU) and
   every batched point's metrics against the scalar ones run.
5. ``dropouts``: ``--dropout-points`` (default 48) points of ``scenarios/superbit_multi.yaml`` whose cameras drop
   frames (both cameras' ``dropout_probability`` from 0.05 to 0.3; seeds 1..), as ``kalman``: the scalar engine on
   ``--dropout-scalar-points`` of them, the ratio of points/s (CPU), the metrics compared.
6. A ``fgs batch`` Monte Carlo of ``--exposures`` (default 1000) SuperBIT exposures (random roll phases and
   amplitudes, the study's histograms), in this process: the batched engine on all, the scalar path (run,
   record, read back, analyse: ``fgs batch --engine scalar``'s task) on the first ``--scalar-exposures``; the
   ratio of exposures/s per core, the rows of the exposures both ran compared (equal but for σ̄_sci's last
   digits), the histograms' counts of those rows compared, and the peak RSS of this process.

Run:  . ros2_ws/env.sh && python benchmarks/batch_engine.py [--duration-s 300] [--scalar-points 4] [--rounds 3]
          [--exposures 1000] [--scalar-exposures 8] [--batch-scalar] [--skip-cli]
          [--kalman-points 48] [--kalman-scalar-points 2] [--dropout-points 48] [--dropout-scalar-points 2]
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

from fgs_nodes import sweep as S  # noqa: E402
from fgs_nodes.core.batch_engine import run_batch  # noqa: E402
from fgs_nodes.core.engine import run  # noqa: E402
from fgs_nodes.core.scenario import from_document, load_scenario, parse_yaml  # noqa: E402
from fgs_nodes.evaluate import batch as EB  # noqa: E402


def timed(f):
    w0, c0 = time.perf_counter(), time.process_time()
    out = f()
    return out, time.perf_counter() - w0, time.process_time() - c0


def worst_rel(a: dict, b: dict) -> float:
    """Largest relative difference of the floats of two metrics tables (same layout)."""
    def flat(d, p=''):
        if isinstance(d, dict):
            for k, v in d.items():
                yield from flat(v, f'{p}/{k}')
        elif isinstance(d, list):
            for i, v in enumerate(d):
                yield from flat(v, f'{p}[{i}]')
        else:
            yield p, d
    fa, fb = dict(flat(a)), dict(flat(b))
    return max((abs(fa[k] - v) / abs(v) for k, v in fb.items() if isinstance(v, float) and v), default=0.0)


def focal_plane(duration_s: float, n_scalar: int, rounds: int) -> None:
    base, axes = S.focal_plane_size()
    pts = S.plan(base, axes, zip_axes=True, seeds=(1, 2, 3), duration_s=duration_s)
    scs = [from_document(parse_yaml(p.scenario_yaml)) for p in pts]
    pick = np.linspace(0, len(scs) - 1, n_scalar).round().astype(int)
    print(f'focal-plane-size, {len(scs)} points of {duration_s:g} s, exact projection, one core '
          f'(after a 10 s warm-up of each; {rounds} rounds of scalar then batched, the ratio their median):')
    warm = [sc.with_overrides(duration_s=10.0) for sc in scs]   # untimed: the first calls' imports and caches
    run(warm[pick[0]])
    run_batch(warm)
    ratios, walls = [], []
    for k in range(rounds):   # alternated: a slow minute of the machine falls on one round, not on one side
        scalar, sw, sc_cpu = timed(lambda: [run(scs[i]).metrics() for i in pick])
        res, bw, b_cpu = timed(lambda: run_batch(scs))
        s_rate, b_rate = n_scalar / sc_cpu, len(scs) / b_cpu
        ratios.append(b_rate / s_rate)
        walls.append((len(scs) / bw) / (n_scalar / sw))
        if k == 0:
            worst = max(worst_rel(res.metrics[i], m) for i, m in zip(pick, scalar))
        print(f'  round {k + 1}: scalar {n_scalar} points {sc_cpu:.2f} s CPU ({sw:.2f} s wall) {s_rate:.3f} points/s; '
              f'batched {len(scs)} points {b_cpu:.2f} s CPU ({bw:.2f} s wall) {b_rate:.3f} points/s; '
              f'ratio {ratios[-1]:.1f}x')
    print(f'  ratio {float(np.median(ratios)):.1f}x (CPU, median; rounds {", ".join(f"{r:.1f}" for r in ratios)}); '
          f'{float(np.median(walls)):.1f}x (wall); metrics worst relative difference {worst:.1e}')


def line(title: str, scs: list, n_scalar: int) -> None:
    """One batch of ``scs`` against the scalar engine on ``n_scalar`` of them (spread over the list), in this
    process: points/s of each (CPU), their ratio, and the batched points' metrics against the scalar ones."""
    pick = np.linspace(0, len(scs) - 1, n_scalar).round().astype(int)
    scalar, sw, sc_cpu = timed(lambda: [run(scs[i]).metrics() for i in pick])
    res, bw, b_cpu = timed(lambda: run_batch(scs))
    worst = max(worst_rel(res.metrics[i], m) for i, m in zip(pick, scalar))
    s_rate, b_rate = n_scalar / sc_cpu, len(scs) / b_cpu
    print(f'{title}, {len(scs)} points of {scs[0].duration_s:g} s, one core:')
    print(f'  scalar  {n_scalar} points: {sc_cpu:.2f} s CPU ({sw:.2f} s wall)  {s_rate:.3f} points/s')
    print(f'  batched {len(scs)} points: {b_cpu:.2f} s CPU ({bw:.2f} s wall)  {b_rate:.3f} points/s')
    print(f'  ratio {b_rate / s_rate:.1f}x (CPU); {(len(scs) / bw) / (n_scalar / sw):.1f}x (wall); '
          f'metrics worst relative difference {worst:.1e}')


def kalman(n_points: int, n_scalar: int, duration_s: float) -> None:
    line('superbit_kalman', [load_scenario(REPO / 'scenarios' / 'superbit_kalman.yaml',
                                           {'fsm_controller.gain_scale': 0.8 + 0.4 * i / max(n_points - 1, 1)},
                                           duration_s=duration_s, seed=i + 1) for i in range(n_points)], n_scalar)


def dropouts(n_points: int, n_scalar: int, duration_s: float) -> None:
    """superbit_multi points whose cameras drop frames: both cameras' ``dropout_probability`` from 0.05 to 0.3."""
    def p(i):
        return 0.05 + 0.25 * i / max(n_points - 1, 1)
    line('superbit_multi with dropouts (0.05-0.3)',
         [load_scenario(REPO / 'scenarios' / 'superbit_multi.yaml',
                        {'fsc1.dropout_probability': p(i), 'fsc2.dropout_probability': p(i)},
                        duration_s=duration_s, seed=i + 1) for i in range(n_points)], n_scalar)


def cli(args: list[str], cwd: Path) -> tuple[float, str]:
    w0 = time.perf_counter()
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', *args], capture_output=True, text=True, cwd=cwd)
    if r.returncode:
        raise SystemExit(f'fgs {" ".join(args)} failed:\n{r.stderr}')
    return time.perf_counter() - w0, r.stdout


def cli_runs(batch_scalar: bool) -> None:
    with tempfile.TemporaryDirectory() as d:
        wall, _ = cli(['sweep', '--preset', 'focal-plane-size', '--out', f'{d}/sweep'], REPO)
        print(f'fgs sweep --preset focal-plane-size: {wall:.1f} s end to end')
        wall, out = cli(['batch', '-n', '100', '--seed', '1', '--no-bags', '--out', f'{d}/b'], REPO)
        print(f'fgs batch -n 100 --seed 1 --no-bags: {wall:.1f} s end to end')
        if batch_scalar:
            wall_s, out_s = cli(['batch', '-n', '100', '--seed', '1', '--no-bags', '--engine', 'scalar',
                                 '--out', f'{d}/s'], REPO)
            same = out.split('wrote')[0] == out_s.split('wrote')[0]
            print(f'  --engine scalar: {wall_s:.1f} s; the tables {"are the same" if same else "DIFFER"}')


def monte_carlo(n: int, n_scalar: int, duration_s: float = 60.0) -> None:
    bases = [load_scenario(REPO / 'scenarios' / s) for s in ('superbit_single_rsc.yaml', 'superbit_single_fsc1_rsc.yaml')]
    rng = np.random.default_rng(1)
    drawn = [EB.draw_scenario(bases[i % 2], rng, i, seed=1, duration_s=duration_s, roll_amplitude_arcsec=(0.5, 2.0),
                              roll_frequency_hz=(0.4, 0.6), slow_amplitude_arcsec=(2.0, 6.0)) for i in range(n)]
    scs = [sc for sc, _ in drawn]

    def batched():
        res = run_batch(scs)
        return [EB.exposure_rows(i, scs[i], res.cameras[i], res.metrics[i]['sigma_sci_arcsec'], drawn[i][1], None)
                for i in range(n)]
    rows, bw, b_cpu = timed(batched)
    with tempfile.TemporaryDirectory() as d:
        scalar, sw, s_cpu = timed(lambda: [EB.run_exposure((i, scs[i].to_yaml(), drawn[i][1], f'{d}/{i}', False))
                                           for i in range(n_scalar)])
    rss_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    b_rate, s_rate = n / b_cpu, n_scalar / s_cpu
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ('bag', 'sigma_sci_arcsec')} for r in rs]   # noqa: E731
    same = all(strip(a) == strip(b) for a, b in zip(rows, scalar))
    sig = max(abs(a['sigma_sci_arcsec'] - b['sigma_sci_arcsec']) / b['sigma_sci_arcsec']
              for ra, rb in zip(rows, scalar) for a, b in zip(ra, rb))
    flat = [r for rs in rows[:n_scalar] for r in rs]
    flat_s = [r for rs in scalar for r in rs]
    bins = np.linspace(0, 1, 21)
    hist_same = all(np.array_equal(np.histogram([abs(r[k]) for r in a], bins=bins if k == 'rho' else 24)[0],
                                   np.histogram([abs(r[k]) for r in b], bins=bins if k == 'rho' else 24)[0])
                    for k in ('rho', 'k_fit', 'rsc_rms_px') for a, b in ((flat, flat_s),))
    print(f'fgs batch Monte Carlo, SuperBIT, {n} exposures of {duration_s:g} s, one core:')
    print(f'  batched {n}: {b_cpu:.1f} s CPU ({bw:.1f} s wall)  {b_rate:.2f} exposures/s')
    print(f'  scalar (run, bag, read back, analyse) {n_scalar}: {s_cpu:.1f} s CPU ({sw:.1f} s wall)  '
          f'{s_rate:.3f} exposures/s')
    print(f'  ratio {b_rate / s_rate:.0f}x per core (CPU); rows of the {n_scalar} both ran '
          f'{"equal" if same else "DIFFER"} (sigma_sci to {sig:.1e} relative), histogram counts '
          f'{"equal" if hist_same else "DIFFER"}; peak RSS {rss_gb:.2f} GB')
    print(json.dumps({'batched_exposures_per_s': b_rate, 'scalar_exposures_per_s': s_rate, 'peak_rss_gb': rss_gb}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration-s', type=float, default=300.0, help='focal-plane-size points [s] (default 300)')
    ap.add_argument('--scalar-points', type=int, default=4, help='focal-plane-size points run on the scalar engine')
    ap.add_argument('--rounds', type=int, default=3, help='focal-plane-size: rounds of scalar then batched (default 3)')
    ap.add_argument('--exposures', type=int, default=1000, help='Monte Carlo exposures (default 1000; 0: skip)')
    ap.add_argument('--scalar-exposures', type=int, default=8, help='of them run on the scalar path too')
    ap.add_argument('--batch-scalar', action='store_true', help='also fgs batch -n 100 --engine scalar (about 100 s)')
    ap.add_argument('--skip-cli', action='store_true', help='skip the fgs sweep and fgs batch command lines')
    ap.add_argument('--kalman-points', type=int, default=48, help='superbit_kalman points in the batch (0: skip)')
    ap.add_argument('--kalman-scalar-points', type=int, default=2, help='of them run on the scalar engine')
    ap.add_argument('--dropout-points', type=int, default=48,
                    help='superbit_multi points with camera dropouts in the batch (0: skip)')
    ap.add_argument('--dropout-scalar-points', type=int, default=2, help='of them run on the scalar engine')
    a = ap.parse_args()
    if a.rounds < 1:
        ap.error('--rounds: expected at least 1')
    for name in ('kalman_points', 'dropout_points', 'exposures'):
        if getattr(a, name) < 0:
            ap.error(f'--{name.replace("_", "-")}: expected 0 (skip) or more, got {getattr(a, name)}')
    for name, of in (('scalar_points', None), ('kalman_scalar_points', 'kalman_points'),
                     ('dropout_scalar_points', 'dropout_points'), ('scalar_exposures', 'exposures')):
        n, most = getattr(a, name), None if of is None else getattr(a, of)
        if n < 1 or (most and n > most):
            ap.error(f'--{name.replace("_", "-")}: expected 1 to {most or "any number"}, got {n}')
    if not a.duration_s > 0 or not math.isfinite(a.duration_s):
        ap.error(f'--duration-s: expected a finite number above 0, got {a.duration_s}')
    focal_plane(a.duration_s, a.scalar_points, a.rounds)
    if not a.skip_cli:
        cli_runs(a.batch_scalar)
    if a.kalman_points:
        kalman(a.kalman_points, a.kalman_scalar_points, a.duration_s)
    if a.dropout_points:
        dropouts(a.dropout_points, a.dropout_scalar_points, a.duration_s)
    if a.exposures:
        monte_carlo(a.exposures, a.scalar_exposures)


if __name__ == '__main__':
    main()
