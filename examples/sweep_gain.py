"""Sweep the FSM controller's gain scale, single- against multi-star, and find where the loop goes unstable.

    python examples/sweep_gain.py [--duration-s 20] [--gains 0.5:3:0.5] [--workers 2] [--out DIR]

``fgs sweep`` from Python: :func:`fgs_nodes.sweep.plan` turns the base scenario and the axis (the path
``fsm_controller.gain_scale``, as ``--set`` takes it) into validated points, :func:`run_sweep` runs them on
a local Dask cluster and keeps each row in ``OUT/points.jsonl`` (a second run skips the points it has),
:func:`write_outputs` writes ``points.csv``, ``summary.json`` and ``sweep.png``.
"""
import argparse
import sys
from pathlib import Path

from fgs_nodes import sweep as S
from fgs_nodes.cli.args import positive_float, positive_int

REPO = Path(__file__).resolve().parents[1]
AXIS = "fsm_controller.gain_scale"
UNSTABLE_ARCSEC = 1.0   # [arcsec] sigma_sci above this: the loop diverged (guided it is about 0.2 arcsec)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "superbit_multi.yaml")
    p.add_argument("--duration-s", type=positive_float, default=20.0, help="simulated run length [s] (default 20)")
    p.add_argument("--gains", default="0.5:3:0.5", help="gain_scale values, fgs sweep's SPEC (default 0.5:3:0.5)")
    p.add_argument("--workers", type=positive_int, default=2, help="Dask worker processes (default 2)")
    p.add_argument("--out", type=Path, default=Path("runs", "examples", "sweep_gain"),
                   help="sweep folder (default runs/examples/sweep_gain)")
    args = p.parse_args(argv)

    try:
        points = S.plan(args.scenario, [S.parse_set(f"{AXIS}={args.gains}")], modes=("single", "multi"),
                        duration_s=args.duration_s)
    except S.SweepError as exc:   # a bad value, named: exit 2 as fgs sweep does
        print(f"sweep_gain: {exc}", file=sys.stderr)
        return 2
    rows = S.run_sweep(points, args.out, workers=args.workers, log=None)
    paths = S.write_outputs(rows, [AXIS], args.out, title=f"{AXIS}, {args.duration_s:g} s runs")

    print(f"{'gain_scale':>10}  {'single-star sigma_sci':<26}  multi-star sigma_sci")
    for point in S.summarise(rows, [AXIS]):
        cells = [f"{point[m]['mean']:10.4f} arcsec" + (" unstable" if point[m]["mean"] > UNSTABLE_ARCSEC else "")
                 for m in ("single", "multi")]
        print(f"{point['params'][AXIS]:>10.3g}  {cells[0]:<26}  {cells[1]}")
    for mode in ("single", "multi"):
        stable = [r["params"][AXIS] for r in rows if r["mode"] == mode and r["sigma_sci_arcsec"] <= UNSTABLE_ARCSEC]
        print(f"{mode}-star: " + (f"largest stable gain_scale {max(stable):g}" if stable else "no stable gain_scale"))
    print(f"{len(rows)} points of {args.duration_s:g} s in {args.out}: {', '.join(p.name for p in paths.values())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
