"""``fgs run``: one scenario on the ROS 2 node graph, recorded to an MCAP bag."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..core.params import TIME_MODES
from .args import SET_HELP, domain_id, override, positive_float, ros_namespace


def cmd_run(args: argparse.Namespace) -> int:
    from ..graph import DomainBusy, run_scenario
    did = args.domain_id
    exported = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if did is None and exported:   # the user's shell is on this domain: run there, so ros2 topic sees it
        try:
            did = domain_id(exported)
        except argparse.ArgumentTypeError as exc:
            print(f'fgs run: ROS_DOMAIN_ID={exported!r} in the environment: {exc} (or pass --domain-id)',
                  file=sys.stderr)
            return 2
    scenario, allow_non_empty = args.scenario, args.force
    if args.liveness_s is not None:   # the scenario's liveness_s, as --set liveness_s=S
        args.set = [*args.set, ('liveness_s', args.liveness_s)]
    if args.set:   # checked here, before anything starts (ScenarioError: one line, exit 2)
        from ..core.scenario import load_scenario
        scenario = load_scenario(args.scenario, dict(args.set))
    if args.attitude_bag is not None:
        from ..graph import load_run_scenario
        from ..replay import ReplayError
        from ..replay.attitude import with_bag_attitude
        from ..bag import BagError
        try:
            sc = load_run_scenario(scenario, args.duration_s, time_mode=args.time_mode)
            if args.out.is_dir() and any(args.out.iterdir()) and not args.force:
                raise FileExistsError(f'{args.out} exists and is not empty; choose a new --out folder, or pass --force')
            if (args.out / 'bag').exists():
                raise FileExistsError(f'{args.out / "bag"} already exists: a run never overwrites a recording')
            scenario = with_bag_attitude(sc, args.attitude_bag, args.out / 'attitude_from_bag.csv',
                                         any_geometry=args.any_geometry)
            allow_non_empty = True   # holds the attitude just written
        except (ReplayError, BagError, FileExistsError, ValueError) as exc:
            print(f'fgs run: {exc}', file=sys.stderr)
            return 2
    elif args.any_geometry:
        print('fgs run: --any-geometry: only with --attitude-bag', file=sys.stderr)
        return 2
    foxglove = None
    if args.foxglove is not None:
        from ..graph import parse_foxglove
        try:
            foxglove = parse_foxglove(args.foxglove)
        except ValueError as exc:
            print(f'fgs run: {exc}', file=sys.stderr)
            return 2
    try:   # the domain is claimed, then the --out rule applied, before anything starts
        s = run_scenario(scenario, out_dir=args.out, time_mode=args.time_mode, duration_s=args.duration_s,
                         domain_id=did, progress=not args.quiet, share_domain=args.share_domain,
                         allow_non_empty=allow_non_empty, namespace=args.namespace, split=args.split,
                         compose=args.compose, pin_cpus=args.pin_cpus, foxglove=foxglove,
                         max_speed=args.max_speed, domain_source=('ROS_DOMAIN_ID from the environment; --domain-id N for another'
                                        if did is not None and args.domain_id is None else None))
    except DomainBusy as exc:
        print(f'fgs run: {exc}', file=sys.stderr)
        return 3
    except (FileExistsError, ValueError) as exc:
        print(f'fgs run: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:   # a read-only --out, a full disk
        print(f'fgs run: cannot write the run folder {args.out}: {exc.strerror or exc}'
              + (f' ({exc.filename})' if exc.filename else ''), file=sys.stderr)
        return 2
    d = s.data
    print(f"run folder {s.run_dir}: {d['mode']}, {d['sim_s']:.2f} sim-s in {d['run_wall_s']:.2f} wall-s "
          f"({(d['sim_s_per_wall_s'] or 0):.2f}x real time)")
    for topic, v in d['topics'].items():
        rate = f"{v['per_wall_s']:.2f}/wall-s" if v['per_wall_s'] is not None else ''
        print(f"  {topic:<28} {v['count']:>7}  {rate}")
    if not s.ok:
        rec_error = (d.get('recorder') or {}).get('error')
        print(f'fgs run: FAILED: {s.message}' + (f' ({rec_error})' if rec_error else ''), file=sys.stderr)
    return s.exit_code


def add_run_parser(sub) -> None:
    p = sub.add_parser('run', help='run a scenario on the ROS 2 node graph, recorded to an MCAP bag')
    p.add_argument('scenario', type=Path, help='scenario YAML')
    p.add_argument('--out', type=Path, required=True, help='run folder (bag, logs, summary.json)')
    p.add_argument('--time-mode', choices=TIME_MODES, help="default: the scenario's time_mode")
    p.add_argument('--duration-s', type=positive_float, help='override the run length [s]')
    p.add_argument('--set', action='append', default=[], type=override, metavar='PATH=VALUE', help=SET_HELP)
    p.add_argument('--liveness-s', type=positive_float, metavar='S',
                   help="the liveness bound [s] (the scenario's liveness_s): lockstep, no step progress this long, "
                        "or realtime, a node silent this long, ends the run naming the silent node(s) (default: "
                        "max(5 s, 3 frame intervals of the slowest camera))")
    p.add_argument('--max-speed', type=positive_float, metavar='SIM_S_PER_WALL_S',
                   help='lockstep: time goes at most this fast (1: at the run\'s own pace, to watch it live or act '
                        'on it while it is on; default: as fast as the graph goes); the results do not depend on it')
    p.add_argument('--domain-id', type=domain_id, help='ROS_DOMAIN_ID (default: an exported ROS_DOMAIN_ID, else a free one is leased)')
    p.add_argument('--share-domain', action='store_true',
                   help='with --domain-id: run even if another fgs run holds it (a 3 s probe still refuses a '
                        'domain that carries FGS traffic)')
    p.add_argument('--namespace', type=ros_namespace, default='/',
                   help='ROS namespace of the whole graph (e.g. bench1: topics /bench1/fgs/..., /bench1/clock); '
                        'graphs in different namespaces can share a domain; the bag keeps the canonical names')
    p.add_argument('--split', action='append', default=[], metavar='NODES@COMMAND',
                   help="run these nodes through COMMAND, on another host or network namespace, e.g. "
                        "'estimator,fsm_controller@ip netns exec flight' or '...@ssh -tt flight' (same paths on "
                        "both hosts); repeatable; DDS then goes over the network (ROS_AUTOMATIC_DISCOVERY_RANGE="
                        "SUBNET, FASTDDS_BUILTIN_TRANSPORTS=UDPv4 unless set)")
    p.add_argument('--compose', action='store_true',
                   help='run every scenario node in one process on one executor (as ROS 2 components would be; '
                        'the recorder and the coordinator stay processes of their own); the same topics on the '
                        'wire, the same bag; logs in logs/composed.log')
    p.add_argument('--pin-cpus', action='store_true',
                   help='pin the processes to CPUs: the closed loop (plant, estimator, controller, every other '
                        'camera) on the first CPU this command may use, the rest (recorder, coordinator, '
                        'disturbance, the other cameras) on the others; lockstep runs faster on few cores '
                        '(README, Performance); summary.json lists each process\'s CPUs')
    p.add_argument('--foxglove', nargs='?', const='8765', metavar='[HOST:]PORT',
                   help='serve the run live to Foxglove (WebSocket, ws://127.0.0.1:8765 by default; 0: a free port; '
                        '0.0.0.0:PORT: every interface): centroids, estimate, FSM command and state, plant truth, '
                        '/diagnostics, /fgs/scenario at simulated time; layout: docs/foxglove-layout.json')
    p.add_argument('--attitude-bag', type=Path, metavar='BAG',
                   help='drive the plant with the attitude recorded in BAG (/fgs/disturbance/attitude) instead of the '
                        "scenario's disturbance; refused if BAG was recorded with another geometry")
    p.add_argument('--any-geometry', action='store_true',
                   help='with --attitude-bag: play a bag recorded with another geometry (step, optics, cameras)')
    p.add_argument('--quiet', action='store_true', help='no per-node output')
    p.add_argument('--force', action='store_true',
                   help='use an --out folder that exists and is not empty (an existing bag is never overwritten)')
    p.set_defaults(func=cmd_run)
