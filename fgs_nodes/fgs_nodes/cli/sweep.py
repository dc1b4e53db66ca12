"""``fgs sweep``: any scenario parameter over a range, single- vs multi-star at every point, on Dask."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core.params import ESTIMATOR_MODES
from .args import positive_float, positive_int

PRESETS = ("focal-plane-size",)


def cmd_sweep(args: argparse.Namespace) -> int:
    from .. import sweep as S
    try:
        axes = [S.parse_set(t) for t in args.set]
        links = [S.parse_link(t) for t in args.link]
        seeds = S.seeds_of(args.seeds) if args.seeds else None
        zip_axes, base, title, x_label = args.zip, args.base, "", None
        if args.preset == "focal-plane-size":
            if axes or base:
                raise S.SweepError("--preset focal-plane-size sets the base and the axes itself")
            base, axes = S.focal_plane_size(n=args.points)
            zip_axes, title = True, ("multi-star benefit vs focal-plane size: GigaBIT optics; FSC separation and "
                                     "science field from SuperBIT's to GigaBIT's scale")
            x_label = "l/2 = fsc1.position_y_mm [mm]"
            seeds = seeds or (1, 2, 3)
        if base is None:
            raise S.SweepError("a base scenario (or --preset) is required")
        points = S.plan(base, axes, links, seeds=seeds, modes=args.modes.split(","), duration_s=args.duration_s,
                        zip_axes=zip_axes)
    except S.SweepError as exc:
        print(f"fgs sweep: {exc}", file=sys.stderr)
        return 2
    rows = S.run_sweep(points, args.out, scheduler=args.scheduler, workers=args.workers, limit=args.limit)
    paths = S.write_outputs(rows, [a.path for a in axes], args.out, title=title, zipped=zip_axes, x_label=x_label)
    print(f"fgs sweep: {len(rows)} of {len(points)} points in {args.out}: "
          + ", ".join(f"{k} {p.name}" for k, p in paths.items()))
    return 0 if len(rows) == len(points) or args.limit else 1


def add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="sweep scenario parameters, every estimator mode at every point (Dask)",
                       description="Sweep scenario parameters: SPEC is a:b:step (inclusive), v1,v2,..., [v1, v2] "
                                   "or one value; block is a node block (optics_plant, fsc1, ...) or scenario.")
    p.add_argument("base", nargs="?", type=Path, help="base scenario YAML")
    p.add_argument("--set", action="append", default=[], metavar="BLOCK.KEY=SPEC",
                   help="a swept parameter (repeat for more: their product, or zipped with --zip)")
    p.add_argument("--link", action="append", default=[], metavar="TARGET=[-][K*]SOURCE",
                   help="a parameter set from another at every point, e.g. fsc2.position_y_mm=-fsc1.position_y_mm")
    p.add_argument("--zip", action="store_true", help="zip the --set axes (equal lengths) instead of their product")
    p.add_argument("--seeds", help="scenario seeds, a:b (inclusive) or a list (default: the base's)")
    p.add_argument("--modes", default="single,multi", help=f"estimator modes ({', '.join(ESTIMATOR_MODES)})")
    p.add_argument("--duration-s", type=positive_float, help="override the run length of every point [s]")
    p.add_argument("--preset", choices=PRESETS, help="focal-plane-size: the study's question as a curve")
    p.add_argument("--points", type=positive_int, default=8, help="points of a preset's curve (default 8)")
    p.add_argument("--out", type=Path, required=True,
                   help="sweep folder (points.jsonl, points.csv, summary.json, sweep.png); points already in it "
                        "are not re-run")
    p.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (default: a local cluster)")
    p.add_argument("--workers", type=positive_int, help="local cluster worker processes (default: the cores)")
    p.add_argument("--limit", type=positive_int, help="run at most this many new points (resume later)")
    p.set_defaults(func=cmd_sweep)
