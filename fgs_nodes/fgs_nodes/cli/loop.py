"""``fgs loop``: the loop's linear model, margins, Bode figure and the measured sensitivity; ``fgs tune``: PI
gains (and the multi-star decay) that minimise σ̄_sci under margin constraints, as a scenario overlay."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .args import SET_HELP, nonneg_float, nonneg_int, one_line_errors, override, positive_float, positive_int


def _scenario(args):
    from ..core.scenario import load_scenario
    return load_scenario(args.scenario, dict(args.set))


def _fmt(v, unit, spec=".2f"):
    return "n/a" if v is None else f"{v:{spec}} {unit}"


def cmd_loop(args: argparse.Namespace) -> int:
    from ..loop.model import LoopError
    from ..loop.run import loop_report
    if args.graph and not args.measure:
        print("fgs loop: --graph: only with --measure (the run that measures S)", file=sys.stderr)
        return 2
    if not args.band_hz[0] < args.band_hz[1]:
        print(f"fgs loop: --band-hz: expected LO < HI, got {args.band_hz[0]:g} {args.band_hz[1]:g}", file=sys.stderr)
        return 2
    try:
        rep = loop_report(_scenario(args), args.out, measure=args.measure, graph=args.graph,
                          duration_s=args.duration_s, rms_arcsec=args.rms_arcsec, band_hz=tuple(args.band_hz),
                          nperseg=args.nperseg, sim_s=args.schedule_s, progress=not args.quiet)
    except LoopError as exc:
        print(f"fgs loop: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"fgs loop: {exc}", file=sys.stderr)
        return 1
    print(f"fgs loop {rep['scenario']} ({rep['estimator']}-star): {'stable' if rep['stable'] else 'UNSTABLE'}")
    for ax, m in rep["axes"].items():
        print(f"  {ax}: GM {_fmt(m['gain_margin_db'], 'dB', '.2f')} at {_fmt(m['phase_crossover_hz'], 'Hz')}, "
              f"PM {_fmt(m['phase_margin_deg'], 'deg', '.1f')} at crossover {_fmt(m['crossover_hz'], 'Hz')}, "
              f"-3 dB rejection below {_fmt(m['rejection_bandwidth_hz'], 'Hz')}, "
              f"|S| peak {m['peak_sensitivity_db']:.2f} dB")
    if "measured" in rep:
        me = rep["measured"]
        for ax, s in me["axes"].items():
            band = s["band_compared_hz"]
            print(f"  measured S ({me['runner']}, {me['duration_s']:g} s), {ax}: {s['n_compared']} of {s['n_in_band']} "
                  f"bins with coherence > {me['coherence_min']:g}"
                  + (f" ({band[0]:.2f}-{band[1]:.2f} Hz): max |measured - predicted| {s['max_abs_diff_db']:.2f} dB, "
                     f"rms {s['rms_diff_db']:.2f} dB" if band else ""))
    print(f"  {Path(args.out) / 'loop.json'}, {Path(args.out) / 'loop.png'}")
    return 0


def add_parsers(sub) -> None:
    p = sub.add_parser("loop", help="the loop's linear model: L, S, T, margins, Bode figure (--measure: S from a run)",
                       description="The fine-guidance loop's linear model from a scenario (python-control): the PI at "
                                   "its rate, the first-order FSM, each guide camera's exposure, latency, frame rate "
                                   "and hold, the multi-star weights; per axis the open loop L, the sensitivity S, "
                                   "the complementary T, gain and phase margins, crossover and the -3 dB rejection "
                                   "bandwidth. Writes loop.json and loop.png.")
    one_line_errors(p, "loop")
    p.add_argument("scenario", type=Path, help="scenario YAML (estimator mode single or multi)")
    p.add_argument("--out", type=Path, required=True, help="output folder (loop.json, loop.png)")
    p.add_argument("--set", action="append", default=[], type=override, metavar="PATH=VALUE", help=SET_HELP)
    p.add_argument("--measure", action="store_true",
                   help="drive pitch and cross-pitch with a seeded broadband multisine (the roll modes off), run it, "
                        "estimate S from the run (Welch cross-spectra, coherence) and overlay it")
    p.add_argument("--graph", action="store_true", help="with --measure: run on the ROS 2 node graph in lockstep "
                   "(bag under OUT/graph) instead of the reference engine")
    p.add_argument("--duration-s", type=positive_float, help="with --measure: the run's length [s] (default the scenario's)")
    p.add_argument("--rms-arcsec", type=positive_float, default=1.0, help="with --measure: rms of each driven axis [arcsec]")
    p.add_argument("--band-hz", type=nonneg_float, nargs=2, default=[0.05, 4.0], metavar=("LO", "HI"),
                   help="with --measure: the drive's flat band [Hz] (default 0.05 4: below FSC1's frame Nyquist)")
    p.add_argument("--nperseg", type=positive_int, default=1024, help="with --measure: Welch segment [steps]")
    p.add_argument("--schedule-s", type=positive_float, default=400.0,
                   help="simulated camera schedule the estimator's kernel and the sampled-data margin are taken "
                        "over [s] (default 400)")
    p.add_argument("--quiet", action="store_true", help="no per-node output (--graph)")
    p.set_defaults(func=cmd_loop)
    add_tune_parser(sub)


def _factors(text: str) -> tuple[float, ...]:
    """A comma list of numbers > 0."""
    try:
        return tuple(positive_float(t) for t in text.split(","))
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"expected a comma list of numbers > 0: {exc}") from None


def cmd_tune(args: argparse.Namespace) -> int:
    import json
    from ..loop.figures import search_figure
    from ..loop.model import LoopError
    from ..loop.run import _json_ready
    from ..loop.tune import overlay_yaml, tune
    out = Path(args.out)
    try:
        sc = _scenario(args)
        res = tune(sc, min_gm_db=args.min_gain_margin_db, min_pm_deg=args.min_phase_margin_deg,
                   estimator=args.estimator, duration_s=args.duration_s, refine=args.refine, sim_s=args.schedule_s,
                   **({"ratio_factors": args.ratios} if args.ratios else {}),
                   **({"gain_fractions": args.fractions} if args.fractions else {}),
                   log=lambda s: print(s, file=sys.stderr, flush=True))
    except LoopError as exc:
        print(f"fgs tune: {exc}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    tuned_path = out / "tuned.yaml"
    tuned_path.write_text(overlay_yaml(res, args.scenario, tuned_path))
    tuned_sc = res.pop("tuned_scenario")
    if args.graph_check:
        from ..graph.run import run_and_evaluate
        m, s = run_and_evaluate(tuned_sc.with_overrides(duration_s=res["duration_s"]), out_dir=out / "graph",
                                time_mode="lockstep", progress=False)
        if m is None:
            print(f"fgs tune: the graph check failed: {s.message} (see {out / 'graph'})", file=sys.stderr)
            return 1
        res["graph_check"] = {"sigma_sci_arcsec": m["sigma_sci_arcsec"], "bag": m["bag"],
                              "equals_engine": m["sigma_sci_arcsec"] == res["best"]["sigma_sci_arcsec"]}
    (out / "tune.json").write_text(json.dumps(_json_ready(res), indent=2) + "\n")
    search_figure(res, out / "tune.png")
    b, st = res["best"], res["start"]
    print(f"fgs tune {res['scenario']}: sigma_sci {st['sigma_sci_arcsec']:.4f}\" -> {b['sigma_sci_arcsec']:.4f}\" "
          f"({res['duration_s']:g} s, reference engine); gain x{b['gain_factor']:.3g}, integral ratio "
          f"x{b['ratio_factor']:.3g}" + (f", decay {b['decay_s']:.3g} s" if res["estimator"] else "")
          + f"; GM {st['margins']['gain_margin_db']:.2f} -> {b['margins']['gain_margin_db']:.2f} dB, "
          f"PM {st['margins']['phase_margin_deg']:.1f} -> {b['margins']['phase_margin_deg']:.1f} deg")
    if "graph_check" in res:
        g = res["graph_check"]
        print(f"  node graph (lockstep): sigma_sci {g['sigma_sci_arcsec']:.4f}\" "
              f"({'equal to' if g['equals_engine'] else 'DIFFERS from'} the engine's)")
    print(f"  {tuned_path} (fgs run takes it), {out / 'tune.json'}, {out / 'tune.png'}")
    return 0


def add_tune_parser(sub) -> None:
    p = sub.add_parser("tune", help="PI gains (and the multi-star decay) minimising sigma_sci under margin constraints",
                       description="Search the PI gains (a factor on all four, a factor on the integral gains) and, "
                                   "with --estimator, the multi-star decay that minimise sigma_sci on the scenario's "
                                   "disturbance (reference engine), every point meeting the gain margin (the smaller "
                                   "of the linear model's and the sampled-data one) and the phase margin. Writes "
                                   "tuned.yaml (an overlay that extends the scenario), tune.json and tune.png.")
    one_line_errors(p, "tune")
    p.add_argument("scenario", type=Path, help="scenario YAML (estimator mode single or multi)")
    p.add_argument("--out", type=Path, required=True, help="output folder (tuned.yaml, tune.json, tune.png)")
    p.add_argument("--set", action="append", default=[], type=override, metavar="PATH=VALUE", help=SET_HELP)
    p.add_argument("--min-gain-margin-db", type=nonneg_float, default=6.0, help="gain margin to keep [dB] (default 6)")
    p.add_argument("--min-phase-margin-deg", type=nonneg_float, default=30.0,
                   help="phase margin to keep [deg] (default 30)")
    p.add_argument("--estimator", action="store_true", help="also tune the multi-star decay estimator.decay_s")
    p.add_argument("--duration-s", type=positive_float, help="each run's length [s] (default the scenario's)")
    p.add_argument("--ratios", type=_factors, help="integral-gain factors r of the grid, a comma list "
                   "(default 0.25,1,4,16)")
    p.add_argument("--fractions", type=_factors, help="fractions of the largest gain factor at each r, a comma "
                   "list (default 0.1,0.3,0.55,0.8,1)")
    p.add_argument("--refine", type=nonneg_int, default=8, help="engine runs refining the best grid point (default 8)")
    p.add_argument("--schedule-s", type=positive_float, default=400.0,
                   help="simulated camera schedule the estimator's kernel and the sampled-data margin are taken "
                        "over [s] (default 400)")
    p.add_argument("--graph-check", action="store_true",
                   help="run the tuned scenario on the ROS 2 node graph in lockstep (bag under OUT/graph) and "
                        "compare its sigma_sci with the engine's")
    p.set_defaults(func=cmd_tune)
