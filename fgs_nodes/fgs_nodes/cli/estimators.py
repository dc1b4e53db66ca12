"""``fgs estimators``: every estimator mode on the same disturbance for each geometry, on the reference engine.

The work is :func:`fgs_nodes.study.run_estimators` (the scenarios are found and each mode derived as there);
this prints its table and writes the JSON and the figure. Every bad option is one line on stderr naming it
and what was expected, exit 2.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..core.params import PROJECTIONS
from ..core.scenario import ScenarioError
from ..study import ESTIMATOR_GEOMETRIES, GEOMETRIES, SCENARIOS, N_CAMERA_GEOMETRIES, THREE_AXIS_GEOMETRIES, requirement
from .args import one_line_errors, positive_float, seed_list

JSON_NAME, PLOT_NAME = "estimators.json", "estimators.png"
DEFAULT_GYRO = SCENARIOS / "superbit_kalman.yaml"


def _shown(path: Path) -> str:
    """``path`` relative to the checkout when it is inside it (``scenarios/...``), else as given."""
    try:
        return str(path.resolve().relative_to(SCENARIOS.parent))
    except ValueError:
        return str(path)


def _gyro_file(text: str) -> Path | None:
    """``--gyro``: ``none``, or a scenario file with a gyro block (checked here, so a bad one stops before any run)."""
    if text.strip().lower() == "none":
        return None
    from ..study import gyro_block
    path = Path(text)
    try:
        gyro_block(path)
    except (ScenarioError, OSError) as exc:
        raise argparse.ArgumentTypeError(f"expected 'none' or a scenario file with a gyro block, got {text!r}: "
                                         f"{exc}") from None
    return path


def _engine_metrics(scenario) -> dict:
    from ..core.engine import run
    return run(scenario).metrics()


def cmd_estimators(args: argparse.Namespace) -> int:
    from .. import study
    projections = PROJECTIONS if args.projection == "both" else (args.projection,)
    gyro = None if args.gyro is None else study.gyro_block(args.gyro)
    result = study.run_estimators(_engine_metrics, geometries=tuple(dict.fromkeys(args.geometries)),
                                  projections=projections, seeds=args.seeds, duration_s=args.duration_s,
                                  requirement_arcsec=args.requirement_arcsec, gyro=gyro,
                                  gyro_source=None if args.gyro is None else _shown(args.gyro))
    result["runner"] = "reference engine"
    print("\nEvery estimator mode on the same disturbance (reference engine)")
    print(study.format_estimators_table(result))
    json_path = args.json or Path(args.out) / JSON_NAME
    plot_path = args.plot or Path(args.out) / PLOT_NAME
    study.write_json(result, json_path)
    study.estimators_figure(result, plot_path)
    print(f"\nwrote {json_path} and {plot_path}")
    return 0


def add_estimators_parser(sub) -> None:
    req = requirement()
    p = sub.add_parser("estimators", help="every estimator mode on the same disturbance, per geometry: sigma_sci, "
                                          "per-camera residuals, against GigaBIT's pointing requirement",
                       description="Runs every estimator mode (core.params.ESTIMATOR_MODES) on each geometry's "
                                   "<geometry>_multi.yaml with only the mode changed (same disturbance, cameras "
                                   "and seed); a mode the scenario cannot run is skipped with the reason.")
    one_line_errors(p, "estimators")
    known = tuple(dict.fromkeys(GEOMETRIES + N_CAMERA_GEOMETRIES + THREE_AXIS_GEOMETRIES + ESTIMATOR_GEOMETRIES))
    p.add_argument("--geometries", nargs="+", choices=known, default=list(ESTIMATOR_GEOMETRIES),
                   help=f"geometries (rows), each scenarios/<geometry>_multi.yaml (default: {' '.join(ESTIMATOR_GEOMETRIES)})")
    p.add_argument("--projection", choices=PROJECTIONS + ("both",), default="both",
                   help="FSM projection model(s) to run (default: both; exact is listed first)")
    p.add_argument("--duration-s", type=positive_float, help="override the run length [s] (default: the scenarios', 300 s)")
    p.add_argument("--seeds", type=seed_list, help="seeds: N, a:b (inclusive) or a,b,c; the table shows the mean "
                                                   "over them (default: the scenarios', 1)")
    p.add_argument("--requirement-arcsec", type=positive_float, default=req["arcsec"],
                   help=f"[arcsec] pointing requirement sigma_sci is held against (default {req['arcsec']:g}: "
                        f"{req['source']})")
    p.add_argument("--gyro", type=_gyro_file, default=DEFAULT_GYRO,
                   help="a scenario whose gyro block is given to the modes that need a gyro (kalman) on geometries "
                        f"without one; 'none' skips them (default {_shown(DEFAULT_GYRO)}: a DSP-1760-class fibre-optic gyro, "
                        "assumed values with their reasoning in the file)")
    p.add_argument("--out", type=Path, default=Path("runs/estimators"),
                   help=f"folder for {JSON_NAME} and {PLOT_NAME} (default runs/estimators)")
    p.add_argument("--json", type=Path, help=f"write the JSON here instead of <out>/{JSON_NAME}")
    p.add_argument("--plot", type=Path, help=f"write the figure (PNG) here instead of <out>/{PLOT_NAME}")
    p.set_defaults(func=cmd_estimators)
