"""The loop results of docs/results.md: for SuperBIT and GigaBIT, single- and multi-star (and SuperBIT under the
3-axis disturbance), the linear model's margins (LTI and sampled-data), the sensitivity measured on a broadband
engine run against the model's, the gains of ``fgs tune`` against the study's §7 gains (reference engine, the
scenario's 300 s), and the tuned gains on the node graph in lockstep (``--graph-duration-s`` each) against the
engine at that length. Writes OUT/loop_results.json and one folder per scenario (loop.json/png, tune.json/png,
tuned.yaml); prints the Markdown tables.

    python tools/loop_results.py --out runs/loop_results [--graph-duration-s 30]
"""
import argparse
import json
import sys
from pathlib import Path

from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.loop.figures import search_figure
from fgs_nodes.loop.run import _json_ready, loop_report
from fgs_nodes.loop.tune import overlay_yaml, tune

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("superbit_single", "superbit_multi", "gigabit_single", "gigabit_multi", "superbit_3axis_multi")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--graph-duration-s", type=float, default=30.0, help="0: no graph runs")
    ap.add_argument("--names", default=",".join(NAMES))
    a = ap.parse_args()
    rows = {}
    for name in a.names.split(","):
        src = ROOT / "scenarios" / f"{name}.yaml"
        sc = load_scenario(src)
        out = a.out / name
        rep = loop_report(sc, out, measure=True)
        res = tune(sc, log=lambda s: print(s, file=sys.stderr, flush=True))
        (out / "tuned.yaml").write_text(overlay_yaml(res, src, out / "tuned.yaml"))
        tuned = res.pop("tuned_scenario")
        if a.graph_duration_s > 0:
            from fgs_nodes.graph.run import run_and_evaluate
            short = tuned.with_overrides(duration_s=a.graph_duration_s)
            m, s = run_and_evaluate(short, out_dir=out / "graph", time_mode="lockstep", progress=False)
            eng = run(short).metrics()["sigma_sci_arcsec"]
            res["graph_check"] = {"duration_s": a.graph_duration_s, "engine_sigma_sci_arcsec": eng,
                                  "graph_sigma_sci_arcsec": None if m is None else m["sigma_sci_arcsec"],
                                  "equal": m is not None and m["sigma_sci_arcsec"] == eng}
        (out / "tune.json").write_text(json.dumps(_json_ready(res), indent=2) + "\n")
        search_figure(res, out / "tune.png")
        rows[name] = {"loop": rep, "tune": res}
        print(f"{name}: done", file=sys.stderr, flush=True)
    (a.out / "loop_results.json").write_text(json.dumps(_json_ready(rows), indent=2) + "\n")
    print("| scenario | GM LTI x / y [dB] | GM sampled x / y [dB] | PM x / y [deg] | crossover x / y [Hz] | "
          "-3 dB rejection x / y [Hz] | measured - predicted, max over coherent bins x / y [dB] |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        ax = r["loop"]["axes"]
        me = r["loop"]["measured"]["axes"]
        f = lambda k, d=1: " / ".join(f"{ax[q][k]:.{d}f}" if ax[q][k] is not None else "n/a" for q in "xy")
        print(f"| {name} | {f('gain_margin_db')} | {f('gain_margin_sampled_db')} | {f('phase_margin_deg', 0)} | "
              f"{f('crossover_hz', 2)} | {f('rejection_bandwidth_hz', 2)} | "
              + " / ".join(f"{me[q]['max_abs_diff_db']:.2f} ({me[q]['n_compared']} bins)" for q in "xy") + " |")
    print()
    print("| scenario | σ̄_sci, §7 gains | σ̄_sci, tuned | gain × / integral ratio × | GM (binding) §7 → tuned [dB] | "
          "PM §7 → tuned [deg] | graph = engine (lockstep) |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        t = r["tune"]
        st, b = t["start"], t["best"]
        g = t.get("graph_check")
        print(f"| {name} | {st['sigma_sci_arcsec']:.4f}″ | {b['sigma_sci_arcsec']:.4f}″ | {b['gain_factor']:.3g} / "
              f"{b['ratio_factor']:.3g} | {st['margins']['gain_margin_db']:.1f} → {b['margins']['gain_margin_db']:.1f} | "
              f"{st['margins']['phase_margin_deg']:.0f} → {b['margins']['phase_margin_deg']:.0f} | "
              + ("n/a" if not g else f"{g['graph_sigma_sci_arcsec']:.6f}″ {'=' if g['equal'] else '≠'} "
                 f"{g['engine_sigma_sci_arcsec']:.6f}″ ({g['duration_s']:g} s)") + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
