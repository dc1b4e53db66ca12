"""``fgs import`` and ``fgs export``: a bench's or a flight's logs (CSV / Parquet + a column mapping file) to a bag
and a scenario stub, and a bag back to that CSV layout (:mod:`fgs_nodes.bag.logimport`,
:mod:`fgs_nodes.bag.logexport`).

Every bad input (the mapping, a table, the scenario, the out folder) ends the command with one line on stderr
naming the file, the key or column, the row and what was expected, exit 2, before anything is written.
"""
from __future__ import annotations

from pathlib import Path

from ..core.attitude_series import ANGLE_UNITS
from .args import one_line_errors


def cmd_import(args) -> int:
    from ..bag.logimport import import_log
    rep = import_log(args.mapping, args.out, scenario=args.scenario, like=args.like, force=args.force)
    for key, s in rep['streams'].items():
        print(f"{key}: {s['rows']} rows from {Path(s['file']).name} -> {s['topic']} ({s['type']}), "
              f"t = {s['first_s']:.3f} .. {s['last_s']:.3f} s"
              + (f"; filled: {', '.join(s['filled'])}" if s['filled'] else ''))
    if rep['epoch_start_s'] is not None:
        print(f"epoch streams: t = 0 is {rep['epoch_start_s']} s on their clock")
    print(f"wrote {rep['bag']} and {Path(args.out) / 'import.json'}")
    if rep['scenario'] is not None:
        print(f"the bag holds the scenario {rep['scenario']}: fgs evaluate {rep['bag']}")
    else:
        print(f"wrote {rep['scenario_stub']} (a stub: complete the values marked GUESSED, then "
              f"fgs import {args.mapping} --out {args.out} --force --scenario {rep['scenario_stub']})")
        if rep['stub_problem']:
            print(f"  the scenario loader refuses the stub as it stands: {rep['stub_problem']}")
    return 0


def cmd_export(args) -> int:
    from ..bag.logexport import MAPPING_NAME, export_log
    files = export_log(args.bag, args.out, angle_unit=args.angle_unit, length_unit=args.length_unit,
                       force=args.force)
    for key, (path, n) in files.items():
        print(f"{key}: {n} rows -> {path}")
    print(f"wrote {Path(args.out) / MAPPING_NAME} (fgs import {Path(args.out) / MAPPING_NAME} --out DIR reads it back)")
    return 0


def add_parsers(sub) -> None:
    p = sub.add_parser("import", help="CSV / Parquet logs (centroids, attitude, gyro, FSM) and a column mapping file "
                                      "-> a bag with the project's types and a scenario stub",
                       description="Reads the logs a mapping file (YAML: per stream the file, the time column and "
                                   "base, a column and a unit per field; format in fgs_nodes/bag/logmap.py) names, "
                                   "converts them to the bag's units and writes OUT/bag, OUT/import.json and "
                                   "OUT/scenario.yaml (a stub: GUESSED values marked). With --scenario the "
                                   "completed scenario goes into the bag instead.")
    one_line_errors(p, "import")
    p.add_argument("mapping", type=Path, help="the column mapping file (YAML)")
    p.add_argument("--out", type=Path, required=True, help="run folder to write (bag/, import.json, scenario.yaml)")
    p.add_argument("--scenario", type=Path, help="a completed scenario (e.g. the stub) to store in the bag; its "
                                                 "cameras must agree with the mapping's (id, role, pixel pitch)")
    p.add_argument("--like", type=Path, help="scenario the stub's guesses are copied from (default: "
                                             "scenarios/superbit_single.yaml, _rsc with a roll-sensor camera)")
    p.add_argument("--force", action="store_true",
                   help="replace bag/, import.json and scenario.yaml in a non-empty --out (other files are kept)")
    p.set_defaults(func=cmd_import)

    e = sub.add_parser("export", help="a bag's attitude, gyro, FSM command / state and centroids as CSV files and "
                                      "the mapping.yaml that fgs import reads back")
    one_line_errors(e, "export")
    e.add_argument("bag", type=Path, help="rosbag2 folder")
    e.add_argument("--out", type=Path, required=True, help="folder for the CSV files and mapping.yaml")
    e.add_argument("--angle-unit", choices=tuple(ANGLE_UNITS), default="arcsec",
                   help="unit of the angle columns, rates in it per second (default arcsec)")
    e.add_argument("--length-unit", choices=("mm", "um"), default="um",
                   help="unit of the centroid positions and FSM integrator states (default um)")
    e.add_argument("--force", action="store_true", help="replace the files in a non-empty --out")
    e.set_defaults(func=cmd_export)
