"""Run a scenario on the ROS 2 node graph and read its metrics.

    python examples/graph_metrics.py [--scenario FILE] [--duration-s 20] [--out DIR]

Every node is its own process, in lockstep, recorded to an MCAP bag in the run folder; the bag is
evaluated into the reference engine's metrics table. In lockstep the graph's figures are the engine's,
bit for bit: the last line checks that.
"""
import argparse
import time
from pathlib import Path

from fgs_nodes.cli.args import positive_float
from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.graph.run import run_and_evaluate

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "superbit_multi.yaml")
    p.add_argument("--duration-s", type=positive_float, default=20.0, help="simulated run length [s] (default 20)")
    p.add_argument("--out", type=Path, help="new run folder (default runs/examples/graph_metrics-<time>)")
    args = p.parse_args(argv)
    scenario = load_scenario(args.scenario, duration_s=args.duration_s)
    out = args.out or Path("runs", "examples", f"graph_metrics-{time.strftime('%Y%m%d-%H%M%S')}")

    metrics, summary = run_and_evaluate(scenario, out_dir=out, progress=False)
    if metrics is None:
        raise SystemExit(f"the graph run failed: {summary.message} (see {out})")

    g = metrics["graph"]
    print(f"{scenario.name} on the node graph: {g['sim_s']:.1f} s simulated in {g['run_wall_s']:.1f} s wall "
          f"({g['sim_s_per_wall_s']:.2f}x real time); bag {metrics['bag']}")
    lines = [("sigma_sci, science-field image motion", f"{metrics['sigma_sci_arcsec']:.4f} arcsec")]
    lines += [(f"{cam} guide-star residual", f"{rms['total_arcsec']:.4f} arcsec")
              for cam, rms in metrics["fsc_rms"].items()]
    lines += [(f"FSM {axis} command", f"{cmd['rms_urad']:.4f} urad") for axis, cmd in metrics["fsm_command"].items()]
    for label, value in lines:
        print(f"  {label + ', rms:':<44} {value}")
    engine = run(scenario).metrics()["sigma_sci_arcsec"]
    same = "equal, bit for bit" if engine == metrics["sigma_sci_arcsec"] else "DIFFERENT"
    print(f"  reference engine, same scenario: sigma_sci {engine:.4f} arcsec ({same})")
    return 0 if same != "DIFFERENT" else 1


if __name__ == "__main__":
    raise SystemExit(main())
