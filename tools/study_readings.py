#!/usr/bin/env python3
"""Run the single/multi pair for every discrete reading the study leaves open, SuperBIT and GigaBIT.

Spec §2 says: where the study is ambiguous, pick the reading that reproduces the
SuperBIT row, state it, and change nothing else for GigaBIT; no continuous value
is fitted. The open discrete readings are the science-star layout (4x4 grid or
5x5 border), which detector side lies along the FSC baseline, and which side of
the boresight FSC2 sits on (it matters for the exact projection only); for
GigaBIT also where the science field is: at SuperBIT's positions in mm (the
study's reading: its GigaBIT multi-star sigma_sci is within 2 % of SuperBIT's)
or spread over the IMX811's 53.4 x 40 mm. This prints sigma_sci single, multi
and the reduction for each, under both projections.

Usage: python tools/study_readings.py [--duration-s 300] [--geometry superbit gigabit]
"""
from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "fgs_nodes"))

from fgs_nodes.core.engine import run  # noqa: E402
from fgs_nodes.core.scenario import from_document, load_scenario  # noqa: E402
from fgs_nodes.study import reference  # noqa: E402

FIELDS_MM = {"superbit_mm": (36.0, 24.0), "imx811": (53.4, 40.0)}  # GigaBIT science-field readings [mm]


def variant(path: Path, layout: str, long_side: str, fsc2_side: str, projection: str, duration_s: float,
            field: str | None = None):
    doc = load_scenario(path, duration_s=duration_s).to_document()
    op = doc["optics_plant"]["ros__parameters"]
    extents = FIELDS_MM[field] if field else (op["science_extent_x_mm"], op["science_extent_y_mm"])
    ex, ey = sorted(extents, reverse=True)
    op["science_extent_x_mm"], op["science_extent_y_mm"] = (ex, ey) if long_side == "x" else (ey, ex)
    op["science_layout"] = layout
    op["projection"] = projection
    y = abs(doc["fsc2"]["ros__parameters"]["position_y_mm"])
    doc["fsc2"]["ros__parameters"]["position_y_mm"] = -y if fsc2_side == "-y" else y
    doc["fsc1"]["ros__parameters"]["position_y_mm"] = y if fsc2_side == "-y" else -y
    return from_document(doc)


def _pair(geometry, layout, long_side, side, proj, duration_s, field=None):
    res = {m: run(variant(REPO / "scenarios" / f"{geometry}_{m}.yaml", layout, long_side, side, proj, duration_s,
                          field)).metrics()["sigma_sci_arcsec"] for m in ("single", "multi")}
    return res["single"], res["multi"], 100 * (1 - res["multi"] / res["single"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=300.0)
    ap.add_argument("--geometry", nargs="+", choices=("superbit", "gigabit"), default=["superbit", "gigabit"])
    args = ap.parse_args()
    ref = reference()["superbit"]
    print(f"study SuperBIT row: single {ref['single_arcsec']}\"  multi {ref['multi_arcsec']}\"  reduction {ref['reduction_pct']}%")
    if "superbit" in args.geometry:
        print(f"\nSuperBIT\n{'layout':<10} {'long side':<9} {'FSC2':<5} {'projection':<9} {'single':>7} {'multi':>7} "
              f"{'reduct.':>8}")
        for layout, long_side, side, proj in itertools.product(("border5x5", "grid4x4"), ("x", "y"), ("-y", "+y"),
                                                                ("uniform", "exact")):
            s, m, red = _pair("superbit", layout, long_side, side, proj, args.duration_s)
            print(f"{layout:<10} {long_side:<9} {side:<5} {proj:<9} {s:7.3f} {m:7.3f} {red:7.1f}%")
    if "gigabit" in args.geometry:
        print(f"\nGigaBIT (FSC2 at -l/2, SuperBIT's reading)\n{'field':<12} {'layout':<10} {'long side':<9} "
              f"{'projection':<9} {'single':>7} {'multi':>7} {'reduct.':>8}")
        for field, layout, long_side, proj in itertools.product(FIELDS_MM, ("border5x5", "grid4x4"), ("x", "y"),
                                                                 ("uniform", "exact")):
            s, m, red = _pair("gigabit", layout, long_side, "-y", proj, args.duration_s, field)
            print(f"{field:<12} {layout:<10} {long_side:<9} {proj:<9} {s:7.3f} {m:7.3f} {red:7.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
