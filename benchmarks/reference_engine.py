#!/usr/bin/env python3
"""Reference-engine speed: simulated seconds per wall second.

Runs the 300 s SuperBIT multi-star scenario (and single-star) on one core and
prints simulated-s / wall-s for each, beside a baseline measured in the same
process: a bare Python loop of the same step count doing the minimum per step
(one float multiply-add), so the ratio says how far the engine is from Python's
loop floor on this machine, whatever else the machine is doing.

Usage: python benchmarks/reference_engine.py [--repeat N]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "fgs_nodes"))

from fgs_nodes.core.engine import run  # noqa: E402
from fgs_nodes.core.scenario import load_scenario  # noqa: E402


def bare_loop(steps: int) -> float:
    t0 = time.perf_counter()
    acc = 0.0
    for k in range(steps):
        acc += k * 0.01
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per scenario; the best is reported (default 5)")
    args = ap.parse_args()
    print(f"reference engine benchmark (best of {args.repeat}; aim: >= 600x real time for superbit_multi)")
    for name in ("superbit_multi", "superbit_single"):
        s = load_scenario(REPO / "scenarios" / f"{name}.yaml")
        walls = [run(s).wall_s for _ in range(args.repeat)]
        base = min(bare_loop(s.n_steps) for _ in range(args.repeat))
        best = min(walls)
        print(f"  {name:<16} {s.duration_s:g} s simulated in {best:.3f} s wall -> {s.duration_s / best:7.0f}x real time"
              f"   (median {sorted(walls)[len(walls) // 2]:.3f} s; bare {s.n_steps}-step loop {base * 1e3:.1f} ms,"
              f" engine/bare = {best / base:.0f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
