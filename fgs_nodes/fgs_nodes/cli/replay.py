"""``fgs replay``, ``fgs hil`` and ``fgs attitude-csv``: parsers and runners.

The node executable ``replay`` (``ros2 run fgs_nodes replay BAG ...``) is
:func:`node_main`: the same parser (:func:`add_replay_arguments`) and runner
(:func:`run_replay`).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..core.params import ESTIMATOR_MODES, TIME_MODES
from .args import domain_id, nonneg_float, positive_float, ros_namespace

from ..bag import BagError
from ..replay import ReplayError


def _csv_list(text: str) -> list[str]:
    return [t for t in (s.strip() for s in text.split(',')) if t]


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('bag', type=Path, help='rosbag2 bag folder (MCAP or sqlite3 storage)')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics (default: all)')
    p.add_argument('--exclude', nargs='+', metavar='TOPIC', default=[], help='do not play these topics')
    p.add_argument('--remap', nargs='+', metavar='OLD:=NEW', default=[], help='publish topic OLD on NEW')
    p.add_argument('--rate', type=positive_float, default=1.0, help='playback rate factor (default 1)')
    p.add_argument('--loop', action='store_true', help='play again from the start when done')
    p.add_argument('--start-offset', type=nonneg_float, default=0.0, metavar='S',
                   help='start this many seconds into the bag')
    p.add_argument('--start-paused', action='store_true',
                   help='start paused (services ~/resume, ~/pause, ~/toggle_paused, ~/step, std_srvs/Trigger)')
    p.add_argument('--clock', type=positive_float, nargs='?', const=100.0, default=None, metavar='HZ',
                   help='publish /clock from the bag time at HZ (default 100 Hz when given)')
    p.add_argument('--qos-mode', choices=TIME_MODES,
                   help="QoS of FGS topics (default: the bag's recorded time mode, else realtime)")
    p.add_argument('--wait-subscribers', type=nonneg_float, default=10.0, metavar='S',
                   help='wait up to S seconds for every topic to match a subscriber before the first message '
                        '(0 = do not wait; default 10)')
    p.add_argument('--node-name', default='replay', help='node name (default replay)')
    p.add_argument('--namespace', type=ros_namespace, default='/',
                   help='play the FGS topics into the graph of this ROS namespace (fgs run --namespace)')
    p.add_argument('--summary-json', type=Path, help='write the replay summary (timing errors) here')


def prepare_replay(args):
    """Validate every input before ROS starts: (bag contents, selected messages, remaps)."""
    from ..bag import open_bag, parse_remaps, select
    if not args.rate > 0:
        raise ReplayError(f'--rate: expected > 0, got {args.rate}')
    remap = parse_remaps(args.remap)
    bag = open_bag(args.bag)
    for old in remap:
        if old not in bag.topics:
            raise ReplayError(f'--remap: topic {old} is not in {bag.path} (topics: {", ".join(sorted(bag.topics))})')
    msgs = select(bag, topics=args.topics, exclude=args.exclude, start_offset_s=args.start_offset)
    if not msgs:
        raise ReplayError(f'{bag.path}: nothing to play with these options')
    return bag, msgs, remap


def run_replay(args, ros_args=None) -> int:
    try:
        bag, msgs, remap = prepare_replay(args)
    except BagError as exc:
        print(f'fgs replay: error: {exc}', file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from ..replay.player import Player, run_player
    rclpy.init(args=ros_args if ros_args is not None else ['fgs'])
    rc = 0
    try:
        player = Player(bag, msgs, rate=args.rate, loop=args.loop, remap=remap, start_paused=args.start_paused,
                        clock_hz=args.clock, wait_subscribers_s=args.wait_subscribers, qos_mode=args.qos_mode,
                        explicit_topics=args.topics or (), node_name=args.node_name, namespace=args.namespace,
                        log=lambda s: print(s, flush=True))
        summary = run_player(player)
        if 'error' in summary:
            print(f'fgs replay: error: {summary["error"]}', file=sys.stderr)
            rc = 1
        print('REPLAY_DONE ' + json.dumps(summary), flush=True)
        if args.summary_json:
            args.summary_json.write_text(json.dumps(summary, indent=2))
        player.node.destroy_node()
    except BagError as exc:
        print(f'fgs replay: error: {exc}', file=sys.stderr)
        rc = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        rc = 130
    finally:
        rclpy.try_shutdown()
    return rc


def cmd_replay(args) -> int:
    return run_replay(args)


def add_hil_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('bag', type=Path, help='a recorded run (rosbag2 bag folder with the scenario in its metadata)')
    p.add_argument('--replace', type=_csv_list, required=True, metavar='CAM[,CAM]',
                   help='camera nodes whose recorded centroids stand in for them (e.g. fsc1,fsc2)')
    p.add_argument('--estimator', choices=ESTIMATOR_MODES, help='run the live estimator in this mode '
                   '(default: the recorded scenario\'s)')
    p.add_argument('--out', type=Path, required=True, help='run folder for the new bag, logs and report')
    p.add_argument('--tolerance-rad', type=nonneg_float, default=0.0,
                   help='a command differs when |new - recorded| > this (default 0: exact)')
    p.add_argument('--timeout-s', type=positive_float, default=None, help='give up after this long')
    p.add_argument('--expect-identical', action='store_true',
                   help='exit 1 unless the new commands equal the recorded ones exactly')
    p.add_argument('--time-mode', choices=TIME_MODES, default='lockstep',
                   help='lockstep (default: exact, step for step) or realtime (the units on the wall clock; '
                        'commands compared statistically, latency beside the floor)')
    p.add_argument('--external', action='store_true',
                   help='start no units: play to and record a device under test you started on --domain-id')
    p.add_argument('--domain-id', type=domain_id, help='ROS_DOMAIN_ID (default: a free one is leased)')
    p.add_argument('--quiet', action='store_true', help='do not echo node output')


def cmd_hil(args) -> int:
    from ..replay.hil import run_hil
    from ..replay.hildriver import HilError
    try:
        report = run_hil(args.bag, replace=args.replace, estimator=args.estimator, out_dir=args.out,
                         tolerance_rad=args.tolerance_rad, timeout_s=args.timeout_s, progress=not args.quiet,
                         time_mode=args.time_mode, external=args.external, domain_id=args.domain_id)
    except (BagError, HilError, ReplayError) as exc:
        print(f'fgs hil: error: {exc}', file=sys.stderr)
        return 2
    c = report['comparison']
    if 'realtime' in report:
        r = report['realtime']
        print(json.dumps(r, indent=2))
        lat, floor = r['centroid_to_command'], r['floor_driver_lateness']
        print(f"fgs hil (realtime): {r['steps_compared']} of {report['steps']} steps; " + ', '.join(
            f"{a} rms diff {v['rms_diff_rad']:.3e} rad (recorded rms {v['recorded_rms_rad']:.3e}), lag {v['lag_s']:+.3f} s"
            for a, v in r['axes'].items()) + f"; sigma_sci {r['sigma_sci_arcsec']:.4f} arcsec (recorded "
            f"{r['recorded_sigma_sci_arcsec']:.4f}); centroid -> command p50 {lat['p50_ms']:.2f} ms p99 "
            f"{lat['p99_ms']:.2f} ms (floor p99 {floor['p99_ms']:.2f} ms); new bag {report['new_bag']}",
            file=sys.stderr)
        return 0 if report['ok'] else 1
    print(json.dumps(c, indent=2))
    print(f"fgs hil: {report['steps']} steps; commands " + ('identical to the recorded ones' if c['identical'] else
          f"differ from {c['first_divergence_s']} s: " + ', '.join(
              f"{a} rms {v['rms_diff_rad']:.3e} max {v['max_abs_diff_rad']:.3e} rad" for a, v in c['axes'].items()))
          + f"; new bag {report['new_bag']}, report {Path(args.out) / 'report.json'}", file=sys.stderr)
    if not report['ok']:
        return 1
    return 1 if (args.expect_identical and not c['identical']) else 0


def cmd_attitude_csv(args) -> int:
    from ..replay.attitude import bag_attitude_csv
    try:
        path, n = bag_attitude_csv(args.bag, args.out, topic=args.topic, unit=args.unit)
    except BagError as exc:
        print(f'fgs attitude-csv: error: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {n} samples to {path}')
    return 0


def add_parsers(sub) -> None:
    p = sub.add_parser('replay', help='replay a bag with its recorded timing (like ros2 bag play)')
    add_replay_arguments(p)
    p.set_defaults(func=cmd_replay)
    h = sub.add_parser('hil', help='run the live estimator and FSM controller on a recorded run\'s camera '
                       'centroids (lockstep) and compare their commands with the recorded ones')
    add_hil_arguments(h)
    h.set_defaults(func=cmd_hil)
    a = sub.add_parser('attitude-csv', help='export a bag\'s attitude topic as an attitude CSV '
                       '(for disturbance.attitude_csv)')
    a.add_argument('bag', type=Path)
    a.add_argument('--topic', default='/fgs/disturbance/attitude')
    a.add_argument('--unit', default='arcsec', help='angle unit of the CSV columns (default arcsec)')
    a.add_argument('--out', type=Path, required=True)
    a.set_defaults(func=cmd_attitude_csv)


def node_main(argv=None) -> int:
    """The ``replay`` node executable: ``replay BAG [options] [--ros-args ...]``."""
    argv = list(sys.argv if argv is None else argv)
    ours, ros = split_ros_args(argv[1:])
    p = argparse.ArgumentParser(prog='replay', description='FGS bag replay node')
    add_replay_arguments(p)
    args = p.parse_args(ours)
    return run_replay(args, ros_args=argv[:1] + ros)


def split_ros_args(argv):
    """(our arguments, the ``--ros-args ... [--]`` sections). Not rclpy's remove_ros_args: rcl also takes
    bare ``old:=new`` as a (deprecated) global remap, which would swallow ``--remap old:=new``."""
    ours, ros, inside = [], [], False
    for a in argv:
        if a == '--ros-args':
            inside = True
            ros.append(a)
        elif inside and a == '--':
            inside = False
            ros.append(a)
        elif inside:
            ros.append(a)
        else:
            ours.append(a)
    return ours, ros
