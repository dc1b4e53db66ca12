#!/usr/bin/env python3
"""The study's figures under both calibrations of the empirical gain, side by side (docs/results.md).

* literal: the study's 58.39 (every shipped scenario's ``optics_plant.empirical_gain``, the default);
* flight: the gain derived from the flight's mean |k_fit| and geometry, the ``calibration:`` block of
  ``scenarios/flight/superbit_single_rsc_flight.yaml`` (core/calibration.py), applied to every scenario
  (GigaBIT takes SuperBIT's flight: the study gives GigaBIT the same gain).

It prints markdown tables: the flight analysis of ``fgs batch``'s exposures (the same draws, k_fit from the
engine's frames, which the bag holds unchanged) beside the closed-form k_fit (core/coupling.py); the study
table (``fgs study``); ``fgs estimators``' GigaBIT requirement figures (exact projection); the focal-plane-size
curve (``fgs sweep --preset focal-plane-size``, seeds 1-3). Seed 1 and 300 s as the study; about 10 minutes
on a 2-core machine.

Usage: python tools/calibrations.py [--exposures 100] [--json runs/calibrations.json]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "fgs_nodes"))

from fgs_nodes import study  # noqa: E402
from fgs_nodes import sweep as S  # noqa: E402
from fgs_nodes.core.coupling import predict_k_fit  # noqa: E402
from fgs_nodes.core.engine import run  # noqa: E402
from fgs_nodes.core.flight_analysis import analyse_cameras  # noqa: E402
from fgs_nodes.core.scenario import Scenario, from_document, load_scenario, parse_yaml  # noqa: E402
from fgs_nodes.evaluate.batch import draw_scenario  # noqa: E402

SCEN = REPO / "scenarios"
FLIGHT_BLOCK = load_scenario(SCEN / "flight" / "superbit_single_rsc_flight.yaml").calibration
RSC = {"literal": ("superbit_single_rsc.yaml", "superbit_single_fsc1_rsc.yaml"),
       "flight": ("flight/superbit_single_rsc_flight.yaml", "flight/superbit_single_fsc1_rsc_flight.yaml")}
GIGABIT = ("gigabit", "gigabit_4cam", "gigabit_asym")


def calibrated(sc: Scenario, calibration: str) -> Scenario:
    """``sc`` as it is (literal), or with the flight calibration block (its gain derived from it)."""
    if calibration == "literal":
        return sc
    doc = sc.to_document()
    doc["calibration"] = dict(FLIGHT_BLOCK)
    return from_document(doc, source=sc.source)


def runner(calibration: str):
    return lambda sc: run(calibrated(sc, calibration)).metrics()


def flight_analysis(calibration: str, n: int) -> dict:
    """``fgs batch -n N --seed 1``'s exposures: measured and closed-form k_fit by passive FSC."""
    bases = [load_scenario(SCEN / s) for s in RSC[calibration]]
    rng = np.random.default_rng(1)
    rows = []
    for i in range(n):
        sc, _ = draw_scenario(bases[i % len(bases)], rng, i, seed=1, duration_s=60.0, roll_amplitude_arcsec=(0.5, 2.0),
                              roll_frequency_hz=(0.4, 0.6), slow_amplitude_arcsec=(2.0, 6.0))
        r = run(sc)
        an = analyse_cameras(r.cameras, {c: sc.nodes[c]["pixel_um"] for c in sc.cameras})["by_fsc"]
        pr = predict_k_fit(sc)
        for cam, a in an.items():
            p = pr[cam]
            rows.append({"passive": cam, "k_fit": a["k_fit"], "stderr": a["k_fit_stderr"], "rho": a["rho"],
                         "closed_form": p.k_fit, "static": p.k_fit_static, "lock": p.lock, "gain": p.gain})
        print(f"  {calibration} exposure {i}: {rows[-1]['passive']} k_fit {rows[-1]['k_fit']:+.3f} "
              f"closed form {rows[-1]['closed_form']:+.3f}", file=sys.stderr, flush=True)
    out = {}
    for cam in ("fsc1", "fsc2", "both"):
        rs = [r for r in rows if cam in ("both", r["passive"])]
        out[cam] = {k: float(np.mean([abs(r[k]) for r in rs])) for k in ("k_fit", "closed_form", "static", "rho")}
        out[cam]["lock"] = float(np.mean([r["lock"] for r in rs]))
        out[cam]["max_z"] = float(max(abs(r["k_fit"] - r["closed_form"]) / r["stderr"] for r in rs))
        out[cam]["exposures"] = len(rs)
    out["gain"] = rows[0]["gain"]
    return out


def focal_plane(calibration: str) -> list[dict]:
    base, axes = S.focal_plane_size(n=8)
    points = S.plan(calibrated(load_scenario(base), calibration), axes, seeds=(1, 2, 3), modes=("single", "multi"),
                    zip_axes=True)
    acc: dict[float, dict] = {}
    for pt in points:
        sig = run(from_document(parse_yaml(pt.scenario_yaml))).metrics()["sigma_sci_arcsec"]
        half = pt.params["fsc1.position_y_mm"]
        row = acc.setdefault(half, {"l_mm": 2 * half, "field_mm": (pt.params["optics_plant.science_extent_x_mm"],
                                                                   pt.params["optics_plant.science_extent_y_mm"]),
                                    "single": [], "multi": []})
        row[pt.mode].append(sig)
    out = []
    for row in acc.values():
        s, m = float(np.mean(row["single"])), float(np.mean(row["multi"]))
        out.append({"l_mm": row["l_mm"], "field_mm": row["field_mm"], "single": s, "multi": m,
                    "reduction_pct": 100 * (1 - m / s)})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--exposures", type=int, default=100, help="fgs batch exposures per calibration (default 100)")
    ap.add_argument("--json", type=Path, help="also write everything as JSON here")
    args = ap.parse_args()
    cals = ("literal", "flight")
    res: dict = {"flight_block": FLIGHT_BLOCK}
    for c in cals:
        res[c] = {"flight": flight_analysis(c, args.exposures),
                  "study": study.run_study(runner(c)),
                  "estimators": study.run_estimators(runner(c), geometries=GIGABIT, projections=("exact",),
                                                     gyro=study.gyro_block(SCEN / "superbit_kalman.yaml")),
                  "focal_plane": focal_plane(c)}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2, default=str) + "\n")
    L, F = res["literal"], res["flight"]
    print(f"\nempirical gain: literal {L['flight']['gain']:.2f}, flight {F['flight']['gain']:.2f} "
          f"(calibration block {FLIGHT_BLOCK})\n")
    print("| passive FSC | mean \\|k_fit\\| literal | closed form | static (Λ = 1) | mean Λ | "
          "mean \\|k_fit\\| flight | closed form | static (Λ = 1) | mean Λ |")
    print("|---|---|---|---|---|---|---|---|---|")
    for cam in ("fsc1", "fsc2", "both"):
        a, b = L["flight"][cam], F["flight"][cam]
        print(f"| {cam} | {a['k_fit']:.2f} | {a['closed_form']:.2f} | {a['static']:.2f} | {a['lock']:.2f} | "
              f"{b['k_fit']:.2f} | {b['closed_form']:.2f} | {b['static']:.2f} | {b['lock']:.2f} |")
    print(f"\nlargest |k_fit - closed form| / stderr: literal {max(L['flight'][c]['max_z'] for c in ('fsc1', 'fsc2')):.2f}, "
          f"flight {max(F['flight'][c]['max_z'] for c in ('fsc1', 'fsc2')):.2f}\n")
    print("| geometry | FSM projection | single literal | multi literal | reduction | single flight | "
          "multi flight | reduction |")
    print("|---|---|---|---|---|---|---|---|")
    for proj in L["study"]["by_projection"]:
        for g, a in L["study"]["by_projection"][proj].items():
            b = F["study"]["by_projection"][proj][g]
            print(f"| {g} | {proj} | {a['single']:.3f}″ | {a['multi']:.3f}″ | {a['reduction_pct']:.1f} % | "
                  f"{b['single']:.3f}″ | {b['multi']:.3f}″ | {b['reduction_pct']:.1f} % |")
    req = L["estimators"]["requirement"]["arcsec"]
    print(f"\n| geometry | mode | σ̄_sci literal | vs {req}″ | σ̄_sci flight | vs {req}″ |")
    print("|---|---|---|---|---|---|")
    for g in GIGABIT:
        for mode, a in L["estimators"]["by_projection"]["exact"][g]["modes"].items():
            b = F["estimators"]["by_projection"]["exact"][g]["modes"][mode]
            print(f"| {g} | {mode} | {a['sigma_sci_arcsec']:.3f}″ | ×{a['times_requirement']:.1f} | "
                  f"{b['sigma_sci_arcsec']:.3f}″ | ×{b['times_requirement']:.1f} |")
    print("\n| ℓ [mm] | science field [mm] | single literal | multi literal | reduction | single flight | "
          "multi flight | reduction |")
    print("|---|---|---|---|---|---|---|---|")
    for a, b in zip(L["focal_plane"], F["focal_plane"]):
        print(f"| {a['l_mm']:.1f} | {a['field_mm'][0]:.1f} × {a['field_mm'][1]:.1f} | {a['single']:.3f}″ | "
              f"{a['multi']:.3f}″ | {a['reduction_pct']:.1f} % | {b['single']:.3f}″ | {b['multi']:.3f}″ | "
              f"{b['reduction_pct']:.1f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
