"""``fgs evaluate``, ``fgs repair``, ``fgs compare``, ``fgs engine-record`` and ``fgs batch``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .args import SET_HELP, nonneg_float, nonneg_int, override, positive_float, positive_int

from ..evaluate.bagmetrics import DEFAULT_PLATE_SCALE_ARCSEC_PER_UM


def cmd_evaluate(args) -> int:
    from ..evaluate import report
    out = args.out or (Path(args.bags[0]) / "evaluation" if len(args.bags) == 1 else Path("runs/evaluation"))
    res = report.evaluate_bags([Path(b) for b in args.bags], Path(out), plate_scale=args.plate_scale,
                               labels=args.labels, figures=not args.no_figures)
    for b, m in res.items():
        s = m.get("sigma_sci_arcsec")
        print(f"{b}: sigma_sci = {s:.4f} arcsec" if s is not None else f"{b}: no science truth in the bag")
        for msg in m["missing"]:
            print(f"  missing: {msg}")
        part = m.get("partial")
        if part:
            planned = part.get("planned_s")
            print(f"  partial: recorded {part['recorded_s']:.2f} s"
                  + (f" of the planned {planned:g} s ({100 * part['fraction']:.1f} %)" if planned else "")
                  + ("; bag recovered after being cut short" if part.get("bag_recovered") else ""))
    print(f"wrote {out}")
    return 0


def cmd_repair(args) -> int:
    from ..bag.repair import repair
    res = repair(args.bag, keep_backup=not args.no_backup)
    if res.action != "repaired":
        print(res.message)
        return 0
    rec = res.recovery
    print(f"{res.folder}: {rec.reason}: recovered {rec.total} complete messages"
          + (f" of the {rec.listed} metadata.yaml listed" if rec.listed is not None else "")
          + f", {rec.span_s:.3f} s of log time ({rec.start_ns * 1e-9:.3f} .. {rec.end_ns * 1e-9:.3f} s)")
    for line in rec.table():
        print(line)
    for stop in rec.stops:
        if stop:
            print(f"  stopped: {stop}")
    print(f"wrote {res.folder / 'metadata.yaml'} and an indexed {res.folder / (res.folder.name + '.mcap')}"
          + (f"; the damaged original kept as {', '.join(str(b) for b in res.backup)}" if res.backup else ""))
    return 0


def cmd_compare(args) -> int:
    from ..evaluate import report
    loaded = [report.load(Path(b), plate_scale=args.plate_scale) for b in args.bags]
    out = Path(args.out)
    t = report.write_compare([m for _, m, _ in loaded], out)
    if args.figures:
        from ..evaluate import figures
        figures.closed_loop_pair([(m.get("estimator") or Path(b).name, d, c)
                                  for b, (d, m, c) in zip(args.bags, loaded)], out / "closed_loop.png")
    print(report.compare_markdown(t))
    print(f"wrote {out / 'compare.md'} and {out / 'compare.json'}")
    return 0


def cmd_record(args) -> int:
    from ..core.engine import print_progress, run
    from ..core.scenario import load_scenario
    from ..bag import write_result
    over = {k: v for k, v in (("duration_s", args.duration_s), ("seed", args.seed)) if v is not None}
    sc = load_scenario(args.scenario, dict(args.set), **over)
    print(f"running {sc.name} in the reference engine ({sc.duration_s:g} s)", file=sys.stderr)
    result = run(sc, progress=print_progress("engine"))
    write_result(result, args.out, overwrite=args.overwrite, progress=print_progress("bag"))
    print(f"wrote {args.out} (sigma_sci = {result.metrics()['sigma_sci_arcsec']:.4f} arcsec)")
    return 0


def cmd_batch(args) -> int:
    from ..cluster import options_problem
    from ..evaluate import batch
    problem = options_problem(args.scheduler, args.workers)
    if problem:
        print(f"fgs batch: {problem}", file=sys.stderr)
        return 2
    rows = batch.run_batch(scenarios=[Path(s) for s in args.scenario], n=args.n, out=Path(args.out), seed=args.seed,
                           duration_s=args.duration_s, roll_amplitude_arcsec=tuple(args.roll_amplitude_arcsec),
                           roll_frequency_hz=tuple(args.roll_frequency_hz),
                           slow_amplitude_arcsec=tuple(args.slow_amplitude_arcsec), keep_bags=not args.no_bags,
                           scheduler=args.scheduler, workers=args.workers, engine=args.engine)
    print(batch.summary(rows))
    print(f"wrote {args.out}")
    return 0


def add_parsers(sub) -> None:
    p = sub.add_parser("evaluate", help="metrics.json, report.md and figures from recorded bag(s)")
    p.add_argument("bags", nargs="+", help="rosbag2 folder(s); two bags (e.g. single, multi) add side-by-side figures")
    p.add_argument("--out", type=Path, help="output folder (default: BAG/evaluation, or runs/evaluation for several)")
    p.add_argument("--labels", nargs="+", help="column labels for the side-by-side figure (default: estimator mode)")
    p.add_argument("--plate-scale", type=positive_float, default=DEFAULT_PLATE_SCALE_ARCSEC_PER_UM,
                   help="[arcsec/um] plate scale for bags without /fgs/scenario (default: SuperBIT's 0.0376, spec §2)")
    p.add_argument("--no-figures", action="store_true",
                   help="metrics.json and report.md only, no PNG figures (about 2 s of CPU less a bag)")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("repair", help="recover every complete message of a cut-short MCAP bag (recorder killed, "
                                      "disk full) and rewrite its index and metadata.yaml")
    p.add_argument("bag", type=Path, help="rosbag2 folder (with or without metadata.yaml)")
    p.add_argument("--no-backup", action="store_true",
                   help="delete the damaged original instead of keeping it as <file>.damaged")
    p.set_defaults(func=cmd_repair)

    p = sub.add_parser("compare", help="the study's result table (geometry, sigma_sci single, multi, reduction)")
    p.add_argument("bags", nargs="+", help="rosbag2 folders (pairs of single- and multi-star runs)")
    p.add_argument("--out", type=Path, default=Path("runs/compare"), help="folder for compare.md and compare.json")
    p.add_argument("--figures", action="store_true", help="also the side-by-side closed-loop figure")
    p.add_argument("--plate-scale", type=positive_float, default=DEFAULT_PLATE_SCALE_ARCSEC_PER_UM,
                   help="[arcsec/um] plate scale for bags without /fgs/scenario")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("engine-record", help="run a scenario in the in-process reference engine and record it as a bag (MCAP)")
    p.add_argument("scenario", type=Path)
    p.add_argument("--out", type=Path, required=True, help="bag folder to write")
    p.add_argument("--duration-s", type=positive_float)
    p.add_argument("--seed", type=nonneg_int)
    p.add_argument("--set", action="append", default=[], type=override, metavar="PATH=VALUE", help=SET_HELP)
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("batch", help="many emulated exposures with random roll phases/amplitudes, then the "
                                     "study's histograms (RSC rms, |rho| by passive FSC, |k_fit|)")
    p.add_argument("--scenario", nargs="+", default=["scenarios/superbit_single_rsc.yaml",
                                                     "scenarios/superbit_single_fsc1_rsc.yaml"],
                   help="scenario(s) with an RSC; exposures cycle through them (default: FSC1- and FSC2-passive)")
    p.add_argument("-n", type=positive_int, default=20, help="number of exposures (default 20)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the numpy Generator drawing phases and amplitudes")
    p.add_argument("--duration-s", type=positive_float, default=60.0, help="[s] exposure length (default 60)")
    p.add_argument("--roll-amplitude-arcsec", nargs=2, type=nonneg_float, default=[0.5, 2.0], metavar=("LO", "HI"),
                   help="[arcsec] range of the pendulation-mode roll amplitude (uniform draw)")
    p.add_argument("--roll-frequency-hz", nargs=2, type=nonneg_float, default=[0.4, 0.6], metavar=("LO", "HI"),
                   help="[Hz] range of the pendulation-mode roll frequency (uniform draw)")
    p.add_argument("--slow-amplitude-arcsec", nargs=2, type=nonneg_float, default=[2.0, 6.0], metavar=("LO", "HI"),
                   help="[arcsec] range of the slow (1/300 Hz) roll-mode amplitude (uniform draw)")
    p.add_argument("--out", type=Path, default=Path("runs/batch"))
    p.add_argument("--no-bags", action="store_true", help="write no bags (the batched engine's frames are analysed in "
                   "memory; with --engine scalar each bag is removed once analysed)")
    p.add_argument("--engine", choices=("batch", "scalar"), default="batch",
                   help="reference engine: batch (default) runs the exposures together as batches; scalar runs, "
                        "records and reads back each exposure alone (the same table and histograms)")
    p.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (default: a local cluster)")
    p.add_argument("--workers", type=positive_int, help="local cluster worker processes (default: the cores)")
    p.set_defaults(func=cmd_batch)
