"""``fgs sweep``: any scenario parameter over a range, single- vs multi-star at every point, on Dask (a local
cluster, a scheduler address, or a SLURM/PBS cluster through dask-jobqueue), on the reference engine or the node
graph. Every bad option is one line on stderr naming it and what was expected, exit 2."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cluster import JOBQUEUES
from ..core.params import ESTIMATOR_MODES
from .args import one_line_errors, positive_float, positive_int

PRESETS = ("focal-plane-size", "guide-star-trade", "roll-actuator-bandwidth")
MODES_DEFAULT = "single,multi"   # roll-actuator-bandwidth: rigid unless --modes is given
JOB_OPTIONS = ("jobs", "job_cores", "job_memory", "job_walltime", "job_queue", "job_account", "job_interface",
               "job_extra")


def _jobqueue(args: argparse.Namespace):
    """The :class:`~fgs_nodes.cluster.JobQueue` of the ``--jobqueue`` options, or None without ``--jobqueue``."""
    from .. import sweep as S
    from ..cluster import JobQueue, JobQueueError, options_problem
    problem = options_problem(args.scheduler, args.workers)
    if problem:
        raise S.SweepError(problem)
    given = [o for o in JOB_OPTIONS if getattr(args, o) not in (None, [])]
    if args.jobqueue is None:
        if given:
            raise S.SweepError(f"--{given[0].replace('_', '-')}: needs --jobqueue slurm|pbs")
        return None
    for opt, v in (("--scheduler", args.scheduler), ("--workers", args.workers)):
        if v is not None:
            raise S.SweepError(f"--jobqueue {args.jobqueue} with {opt}: expected one of them (the jobqueue cluster "
                               "has its own scheduler and workers)")
    kw = {k: v for k, v in (("jobs", args.jobs), ("cores", args.job_cores), ("memory", args.job_memory),
                            ("walltime", args.job_walltime), ("queue", args.job_queue), ("account", args.job_account),
                            ("interface", args.job_interface)) if v is not None}
    try:
        return JobQueue(args.jobqueue, job_extra_directives=tuple(args.job_extra), **kw)
    except JobQueueError as exc:
        raise S.SweepError(str(exc)) from None


def cmd_sweep(args: argparse.Namespace) -> int:
    from .. import sweep as S
    from ..sweep.outputs import FigureProcess
    figure = FigureProcess()   # imports matplotlib beside the sweep
    try:
        return _sweep(args, S, figure)
    finally:
        figure.close()


def _sweep(args: argparse.Namespace, S, figure) -> int:
    try:
        axes = [S.parse_set(t) for t in args.set]
        links = [S.parse_link(t) for t in args.link]
        seeds = S.seeds_of(args.seeds) if args.seeds else None
        zip_axes, base, title, x_label, points = args.zip, args.base, "", None, None
        if args.preset == "guide-star-trade":
            if axes or links or base:
                raise S.SweepError("--preset guide-star-trade sets the base scenarios and the axes itself")
            points = S.guide_star_trade(n=args.points, seeds=seeds, modes=args.modes.split(","),
                                        duration_s=args.duration_s)
            axes = [S.Axis(a, ()) for a in S.TRADE_AXES]
            title, x_label = "guide-star trade: SuperBIT 0.5 m and GigaBIT 1.2 m apertures", "guide-star magnitude [V]"
        elif args.preset == "roll-actuator-bandwidth":
            if axes or links or base:
                raise S.SweepError("--preset roll-actuator-bandwidth sets the base scenarios and the axes itself")
            modes = ("rigid",) if args.modes == MODES_DEFAULT else args.modes.split(",")
            points = S.roll_actuator_bandwidth(n=args.points, seeds=seeds, modes=modes, duration_s=args.duration_s)
            axes = [S.Axis(a, ()) for a in S.ROLL_AXES]
            title = (f"roll actuator: derotator and roll stage, GigaBIT rigid estimator (requirement "
                     f"{S.REQUIREMENT_ARCSEC:g}\")")
            x_label = "roll_actuator.bandwidth_hz [Hz]"
        elif args.preset == "focal-plane-size":
            if axes or base:
                raise S.SweepError("--preset focal-plane-size sets the base and the axes itself")
            base, axes = S.focal_plane_size(n=args.points)
            zip_axes, title = True, ("multi-star benefit vs focal-plane size: GigaBIT optics; FSC separation and "
                                     "science field from SuperBIT's to GigaBIT's scale")
            x_label = "l/2 = fsc1.position_y_mm [mm]"
            seeds = seeds or (1, 2, 3)
        if points is None:
            if base is None:
                raise S.SweepError("a base scenario (or --preset) is required")
            points = S.plan(base, axes, links, seeds=seeds, modes=args.modes.split(","), duration_s=args.duration_s,
                            zip_axes=zip_axes)
        jobqueue = _jobqueue(args)
    except S.SweepError as exc:
        print(f"fgs sweep: {exc}", file=sys.stderr)
        return 2
    try:
        rows = S.run_sweep(points, args.out, scheduler=args.scheduler, workers=args.workers, jobqueue=jobqueue,
                           graph=args.graph, limit=args.limit, engine=args.engine)
    except S.SweepError as exc:      # --graph with a realtime point, --out holding the other runner's points
        print(f"fgs sweep: {exc}", file=sys.stderr)
        return 2
    except (RuntimeError, ValueError) as exc:   # a point failed (a graph run, a non-finite metric)
        print(f"fgs sweep: {exc}; the points done are kept in {args.out}, running the sweep again resumes",
              file=sys.stderr)
        return 1
    paths = S.write_outputs(rows, [a.path for a in axes], args.out, title=title, zipped=zip_axes, x_label=x_label,
                            figure=figure)
    if args.preset == "guide-star-trade":
        paths.update(S.write_trade(rows, args.out))
    if args.preset == "roll-actuator-bandwidth":
        paths.update(S.write_roll(rows, args.out))
    print(f"fgs sweep: {len(rows)} of {len(points)} points in {args.out}: "
          + ", ".join(f"{k} {p.name}" for k, p in paths.items()))
    return 0 if len(rows) == len(points) or args.limit else 1


def add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="sweep scenario parameters, every estimator mode at every point (Dask)",
                       description="Sweep scenario parameters: SPEC is a:b:step (inclusive), v1,v2,..., [v1, v2] "
                                   "or one value; block is a node block (optics_plant, fsc1, ...) or scenario.")

    one_line_errors(p, "sweep")
    p.add_argument("base", nargs="?", type=Path, help="base scenario YAML")
    p.add_argument("--set", action="append", default=[], metavar="BLOCK.KEY=SPEC",
                   help="a swept parameter (repeat for more: their product, or zipped with --zip)")
    p.add_argument("--link", action="append", default=[], metavar="TARGET=[-][K*]SOURCE",
                   help="a parameter set from another at every point, e.g. fsc2.position_y_mm=-fsc1.position_y_mm")
    p.add_argument("--zip", action="store_true", help="zip the --set axes (equal lengths) instead of their product")
    p.add_argument("--seeds", help="scenario seeds, a:b (inclusive) or a list (default: the base's)")
    p.add_argument("--modes", default=MODES_DEFAULT, help=f"estimator modes ({', '.join(ESTIMATOR_MODES)})")
    p.add_argument("--duration-s", type=positive_float, help="override the run length of every point [s]")
    p.add_argument("--preset", choices=PRESETS, help="focal-plane-size: the study's question as a curve; "
                   "guide-star-trade: guide-star magnitude V 8 to 18 against update rate (10, 20, 40, 80 Hz, "
                   "exposure = 1/rate - readout) for SuperBIT's and GigaBIT's apertures, photometric cameras "
                   "(trade.json, trade.png: centroid noise, sigma_sci, the faintest usable star); "
                   "roll-actuator-bandwidth: sigma_sci against the roll actuator's bandwidth 0.1 to 100 Hz for "
                   "gigabit_derotator and gigabit_roll_feedback (rigid unless --modes)")
    p.add_argument("--points", type=positive_int, default=8, help="points of a preset's curve (default 8; "
                   "guide-star-trade: magnitudes, 11 for whole ones)")
    p.add_argument("--out", type=Path, required=True,
                   help="sweep folder (points.jsonl, points.csv, points.parquet, summary.json, sweep.png; with "
                        "--graph runs/<point>-<mode>/ with each bag); points already in it are not re-run")
    p.add_argument("--graph", action="store_true",
                   help="run every point on the ROS 2 node graph in lockstep (one graph per worker, each on its own "
                        "ROS domain; metrics equal the engine's) instead of the reference engine")
    p.add_argument("--engine", choices=("batch", "scalar"), default="batch",
                   help="reference engine: batch (default) runs the points of one structure together as batches, "
                        "Dask hands out batches; scalar runs each point alone (the metrics agree to 1e-12 relative)")
    p.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (default: a local cluster)")
    p.add_argument("--workers", type=positive_int, help="local cluster worker processes (default: the cores)")
    q = p.add_argument_group("batch system (dask-jobqueue)", "run the points on SLURM or PBS jobs: each job runs "
                             "--job-cores single-threaded workers; the scheduler runs in this process")
    q.add_argument("--jobqueue", choices=list(JOBQUEUES), help="the batch system")
    q.add_argument("--jobs", type=positive_int, help="batch jobs to submit (default 1)")
    q.add_argument("--job-cores", type=positive_int, help="cores per job, one worker each (default 1)")
    q.add_argument("--job-memory", help="memory per job, e.g. 16GB (default 4GiB)")
    q.add_argument("--job-walltime", help="wall time per job, [D-]HH:MM:SS (default: dask-jobqueue's)")
    q.add_argument("--job-queue", help="queue (SLURM partition)")
    q.add_argument("--job-account", help="account to charge")
    q.add_argument("--job-interface", help="network interface of the scheduler and workers, e.g. ib0")
    q.add_argument("--job-extra", action="append", default=[], metavar="DIRECTIVE",
                   help="another #SBATCH/#PBS directive, e.g. --job-extra=--constraint=cpu (repeat for more)")
    p.add_argument("--limit", type=positive_int, help="run at most this many new points (resume later)")
    p.set_defaults(func=cmd_sweep)
