"""``fgs run``: one scenario on the ROS 2 node graph, recorded to an MCAP bag."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def cmd_run(args: argparse.Namespace) -> int:
    from ..graph import run_scenario
    try:
        s = run_scenario(args.scenario, out_dir=args.out, time_mode=args.time_mode, domain_id=args.domain_id,
                         duration_s=args.duration_s, progress=not args.quiet)
    except (FileExistsError, ValueError) as exc:
        print(f'fgs run: {exc}', file=sys.stderr)
        return 2
    d = s.data
    print(f"run folder {s.run_dir}: {d['mode']}, {d['sim_s']:.2f} sim-s in {d['run_wall_s']:.2f} wall-s "
          f"({(d['sim_s_per_wall_s'] or 0):.2f}x real time)")
    for topic, v in d['topics'].items():
        rate = f"{v['per_wall_s']:.2f}/wall-s" if v['per_wall_s'] is not None else ''
        print(f"  {topic:<28} {v['count']:>7}  {rate}")
    if not s.ok:
        print(f'fgs run: FAILED: {s.message}', file=sys.stderr)
    return s.exit_code


def add_run_parser(sub) -> None:
    p = sub.add_parser('run', help='run a scenario on the ROS 2 node graph, recorded to an MCAP bag')
    p.add_argument('scenario', type=Path, help='scenario YAML')
    p.add_argument('--out', type=Path, required=True, help='run folder (bag, logs, summary.json)')
    p.add_argument('--time-mode', choices=('lockstep', 'realtime'), help="default: the scenario's time_mode")
    p.add_argument('--duration-s', type=float, help='override the run length [s]')
    p.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: lease a free one)')
    p.add_argument('--quiet', action='store_true', help='no per-node output')
    p.set_defaults(func=cmd_run)
