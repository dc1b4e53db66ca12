"""Where a lockstep frame's wall time goes (issue 13): the loop's critical path, segment by segment.

Between two camera frames the lockstep graph waits for nothing, so its rate is set by the frames: each one has to
cross four processes in turn (estimator -> controller -> plant -> the framing camera -> estimator) before the next
can start. This runs SuperBIT multi-star in lockstep with ``$FGS_TRACE_DIR`` set (``fgs_nodes.trace``: every
node logs its callbacks and publishes on CLOCK_MONOTONIC) and prints, per frame, the median and mean time of each
segment of that path (``trace.frame_chain``): each process computing, publishing, and the hop from one process's
publish returning to the next one's callback starting (the middleware's delivery and the wake-up, including any
wait for a CPU; a publish that its receiver overtakes ends, on the path, where the receiver starts). Its last
lines sum them by kind (compute / publish / hop) and give the rate the frames make: the loop's frames (Estimate
blocks) per simulated second x the mean frame.

Run:  . ros2_ws/env.sh && python benchmarks/chain_trace.py [--lockstep-s 60] [--pin-cpus] [--compose]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

from fgs_nodes import topics as T  # noqa: E402
from fgs_nodes.core.scenario import load_scenario  # noqa: E402
from fgs_nodes.graph.run import run_scenario  # noqa: E402
from fgs_nodes.trace import CHAIN_SEGMENTS, TRACE_ENV, frame_chain, read_traces  # noqa: E402

SCENARIO = REPO / 'scenarios' / 'superbit_multi.yaml'


def kind(segment: str) -> str:
    return 'hop' if segment.startswith('hop') else 'publish' if 'publish' in segment or 'ack' in segment \
        else 'compute'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--lockstep-s', type=float, default=60.0, help='simulated seconds (default 60)')
    ap.add_argument('--pin-cpus', action='store_true', help='fgs run --pin-cpus')
    ap.add_argument('--compose', action='store_true', help='fgs run --compose (one process: no hops)')
    a = ap.parse_args(argv)
    sc = load_scenario(SCENARIO, duration_s=a.lockstep_s)
    cameras = [c for c in sc.cameras if c in sc.nodes['estimator']['inputs']]
    with tempfile.TemporaryDirectory(prefix='fgs-trace-') as d:
        s = run_scenario(sc, out_dir=Path(d) / 'run', time_mode='lockstep', progress=False, compose=a.compose,
                         pin_cpus=a.pin_cpus, extra_env={TRACE_ENV: str(Path(d) / 'trace')})
        if not s.ok:
            print(f'the run failed: {s.message}', file=sys.stderr)
            return 1
        traces = read_traces(Path(d) / 'trace')
        chain = frame_chain(traces, cameras)
    # the loop's cycles: one Estimate block per frame (two cameras framing within one block make one cycle)
    cycles_per_sim_s = sum(1 for _t, e, tp in traces['estimator'] if e == 'pub0' and tp == T.ESTIMATE) / a.lockstep_s
    frames = chain['frame']
    if not frames:
        print('no frame could be followed through the traces', file=sys.stderr)
        return 1
    mean_frame = statistics.fmean(frames)
    rate = s.data['sim_s_per_wall_s']
    print(f'{SCENARIO.name}, {a.lockstep_s:g} sim-s lockstep{" pinned" if a.pin_cpus else ""}'
          f'{" composed" if a.compose else ""}: {rate:.2f} sim-s per wall-s (traced), {len(frames)} frames '
          f'followed (the middle 60 % of the run)')
    print(f'  {"segment":28s} {"median":>8s} {"mean":>8s} {"share":>7s}')
    print(f'  {"":28s} {"us":>8s} {"us":>8s} {"%":>7s}')
    by_kind = {}
    for name, _what in CHAIN_SEGMENTS:
        v = chain[name]
        m = statistics.fmean(v)
        by_kind[kind(name)] = by_kind.get(kind(name), 0.0) + m
        print(f'  {name:28s} {statistics.median(v):8.0f} {m:8.0f} {100 * m / mean_frame:7.1f}')
    print(f'  {"frame":28s} {statistics.median(frames):8.0f} {mean_frame:8.0f} {100.0:7.1f}')
    for k in ('compute', 'publish', 'hop'):
        print(f'  all {k:24s} {"":8s} {by_kind.get(k, 0.0):8.0f} {100 * by_kind.get(k, 0.0) / mean_frame:7.1f}')
    print(f'  {cycles_per_sim_s:.1f} frames per sim-s x {mean_frame:.0f} us: '
          f'{1e6 / (cycles_per_sim_s * mean_frame):.1f} sim-s per wall-s if every frame took the mean')
    return 0


if __name__ == '__main__':
    sys.exit(main())
