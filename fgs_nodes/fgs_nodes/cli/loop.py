"""``fgs loop``: the loop's linear model, margins, Bode figure and the measured sensitivity; ``fgs tune``: PI
gains (and the multi-star decay) that minimise σ̄_sci under margin constraints, as a scenario overlay."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .args import SET_HELP, nonneg_float, one_line_errors, override, positive_float, positive_int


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
                          nperseg=args.nperseg, progress=not args.quiet)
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
    p.add_argument("--quiet", action="store_true", help="no per-node output (--graph)")
    p.set_defaults(func=cmd_loop)
