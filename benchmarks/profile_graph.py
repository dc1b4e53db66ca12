"""Where the lockstep graph's CPU goes, per node and per message (issue 13: measure first).

Runs SuperBIT multi-star in lockstep twice, every node its own process and composed (``fgs run
--compose``), with ``FGS_PROFILE_DIR`` set: each process profiles its spin with cProfile on its spinning
thread's CPU clock (``fgs_nodes.nodes.spin.spin_node``) and counts the messages it receives per topic.
For each process it prints:

* received / published: messages taken by its subscriptions / ``publish`` calls;
* executor [us per received]: CPU inside rclpy's ``spin_once`` (the C++ EventsExecutor: waiting for,
  taking and deserialising messages, dispatching callbacks), per received message;
* publish [us per message]: CPU of ``Publisher.publish`` (serialisation and the DDS write), per message;
* callbacks [us per step]: everything else on the spinning thread (our Python: message handling, the
  core, building messages), per simulated step;
* DDS threads [s]: the process's CPU on its other threads (Fast DDS's receive and event threads);
* total [ms per sim-s]: the process's CPU per simulated second.

cProfile adds its own cost to every Python call (the run is about half as fast profiled), so the
callbacks column is inflated against an unprofiled run; executor and publish are one C call each per
message and stay close to their unprofiled cost. Compare processes and runs of this script, not its
figures with benchmarks/graph.py's.

Run:  . ros2_ws/env.sh && python benchmarks/profile_graph.py [--duration-s 60] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import pstats
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

from fgs_nodes.graph.run import run_scenario  # noqa: E402
from fgs_nodes.nodes.profiling import PROFILE_ENV  # noqa: E402

SCENARIO = REPO / 'scenarios' / 'superbit_multi.yaml'


def _costs(prof: Path, steps: int) -> dict:
    counts = json.loads(prof.with_suffix('.json').read_text())
    st = pstats.Stats(str(prof)).stats     # {(file, line, func): (cc, nc, tottime, cumtime, callers)}
    total = sum(v[2] for v in st.values())
    spin = sum(v[2] for k, v in st.items() if k[2] == "<built-in method rclpy._rclpy_pybind11.spin_once>")
    pub = [v for k, v in st.items() if k[0].endswith('rclpy/publisher.py') and k[2] == 'publish']
    n_pub = sum(v[1] for v in pub)
    pub_s = sum(v[3] for v in pub)
    n_recv = sum(c for _n, _t, c in counts['received'])
    return {'received': n_recv, 'published': n_pub,
            'executor_us_per_received': 1e6 * spin / n_recv if n_recv else None,
            'publish_us_per_message': 1e6 * pub_s / n_pub if n_pub else None,
            'callbacks_us_per_step': 1e6 * (total - spin - pub_s) / steps,
            'dds_threads_cpu_s': counts['process_cpu_s'] - counts['spin_thread_cpu_s'],
            'process_cpu_s': counts['process_cpu_s'],
            'received_by_topic': {t: c for _n, t, c in counts['received']}}


def profile(duration_s: float, tmp: Path, *, compose: bool) -> dict:
    prof_dir = tmp / ('composed' if compose else 'separate') / 'prof'
    s = run_scenario(SCENARIO, out_dir=prof_dir.parent / 'run', duration_s=duration_s, progress=False,
                     compose=compose, extra_env={PROFILE_ENV: str(prof_dir)})
    if not s.ok:
        raise SystemExit(f'run failed: {s.message}')
    steps = int(round(s.data['sim_s'] / s.data['dt_s']))
    out = {p.stem: _costs(p, steps) for p in sorted(prof_dir.glob('*.prof'))}
    return {'sim_s': s.data['sim_s'], 'steps': steps, 'sim_s_per_wall_s': s.data['sim_s_per_wall_s'], 'processes': out,
            'cpu_s_per_sim_s': sum(v['process_cpu_s'] for v in out.values()) / s.data['sim_s']}


def _table(name: str, r: dict) -> None:
    print(f"\n{name}: {r['sim_s']:g} sim-s, {r['sim_s_per_wall_s']:.2f} sim-s per wall-s (profiled), "
          f"graph CPU {r['cpu_s_per_sim_s']:.3f} s per sim-s")
    print(f"  {'process':<16} {'received':>9} {'published':>9} {'executor':>10} {'publish':>9} {'callbacks':>10} "
          f"{'DDS thr.':>9} {'total':>9}")
    print(f"  {'':<16} {'':>9} {'':>9} {'us/recv':>10} {'us/msg':>9} {'us/step':>10} {'s':>9} {'ms/sim-s':>9}")
    for p, c in r['processes'].items():
        ex = f"{c['executor_us_per_received']:10.1f}" if c['executor_us_per_received'] is not None else f"{'-':>10}"
        pb = f"{c['publish_us_per_message']:9.1f}" if c['publish_us_per_message'] is not None else f"{'-':>9}"
        print(f"  {p:<16} {c['received']:>9} {c['published']:>9} {ex} {pb} {c['callbacks_us_per_step']:10.1f} "
              f"{c['dds_threads_cpu_s']:9.2f} {1e3 * c['process_cpu_s'] / r['sim_s']:9.1f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration-s', type=float, default=60.0)
    ap.add_argument('--json', type=Path)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='fgs-prof-') as d:
        res = {'separate': profile(args.duration_s, Path(d), compose=False),
               'composed': profile(args.duration_s, Path(d), compose=True)}
    _table('every node its own process', res['separate'])
    _table('composed (fgs run --compose)', res['composed'])
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
