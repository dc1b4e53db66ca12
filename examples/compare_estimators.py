"""Compare two estimator settings on the same disturbance, cameras and seeds.

    python examples/compare_estimators.py [--duration-s 30] [--seeds 1:3]

Each setting is a set of overrides by path (``Scenario.with_overrides``, the paths of ``fgs sweep --set``):
here the multi-star estimator's age decay, short against long. Runs on the reference engine (no ROS);
on the node graph in lockstep the figures are the same.
"""
import argparse
import statistics
from pathlib import Path

from fgs_nodes.cli.args import positive_float, seed_list
from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
SETTINGS = {                                   # name: {path: value}; edit or add your own
    "decay 0.25 s": {"estimator.decay_s": 0.25},
    "decay 2 s": {"estimator.decay_s": 2.0},
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "superbit_multi.yaml")
    p.add_argument("--duration-s", type=positive_float, default=30.0, help="simulated run length [s] (default 30)")
    p.add_argument("--seeds", type=seed_list, default=(1, 2, 3), help="seeds a:b or a,b,c (default 1:3)")
    args = p.parse_args(argv)
    base = load_scenario(args.scenario, duration_s=args.duration_s)

    sigma = {}
    for name, overrides in SETTINGS.items():
        runs = [run(base.with_overrides(overrides, seed=seed)).metrics() for seed in args.seeds]
        sigma[name] = [m["sigma_sci_arcsec"] for m in runs]
        fsc = ", ".join(f"{cam} {statistics.fmean(m['fsc_rms'][cam]['total_arcsec'] for m in runs):.4f}"
                        for cam in base.cameras)
        print(f"{name:>14}: sigma_sci {statistics.fmean(sigma[name]):.4f} arcsec "
              f"(min {min(sigma[name]):.4f}, max {max(sigma[name]):.4f}); guide-star residuals [arcsec rms]: {fsc}")
    (a, va), (b, vb) = sigma.items()
    change = [100 * (y / x - 1) for x, y in zip(va, vb)]
    print(f"{b} against {a}: sigma_sci {statistics.fmean(change):+.2f} % (per seed: "
          + ", ".join(f"{c:+.2f} %" for c in change) + f"); {len(args.seeds)} seeds of {args.duration_s:g} s, "
          f"{base.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
