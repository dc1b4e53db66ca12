#!/usr/bin/env python3
"""Cost of the recorder's crash-safe flushing: messages/s of BagWriter with and without ``flush_s``.

Replays the raw CDR messages of a recorded run (a 300 s SuperBIT single-star engine bag,
in log-time order, as the recorder receives them) into ``BagWriter`` the way the recorder
writes them, and prints messages per second for:

* the unflushed writer (rosbags' 1 MiB chunks, written only on close; the baseline),
* ``flush_s=1`` with fsync (what the recorder uses: a chunk closed, written and fsynced
  every 1 s of log time per topic or 1 s of wall time),
* ``flush_s=1`` without fsync, and ``flush_s=0.1`` with fsync (10x as many flushes),

each as the best of ``--repeat`` runs, and its ratio to the baseline measured in the same run.
A lockstep run records about 5000 messages per wall second at 5x real time, so the ratio
says how much headroom the flushing leaves.

Usage: python benchmarks/recorder_flush.py [--repeat N] [--duration-s S] [--dir DIR]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "fgs_nodes"))

from fgs_nodes import bag as B  # noqa: E402
from fgs_nodes.core.scenario import load_scenario  # noqa: E402


def write_all(path: Path, types: dict, msgs: list, **kw) -> tuple[float, int]:
    t0 = time.perf_counter()
    w = B.BagWriter(path, types, **kw)
    for t, topic, raw in msgs:
        w.write(topic, t, raw)
    w.close()
    return time.perf_counter() - t0, w.flushes


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per variant; the best is reported (default 3)")
    ap.add_argument("--duration-s", type=float, default=300.0, help="[s] length of the recorded run (default 300)")
    ap.add_argument("--dir", type=Path, help="where to write the bags (default: a temporary folder; "
                                             "the disk under it is what fsync measures)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="fgs-flush-", dir=args.dir))
    try:
        sc = load_scenario(REPO / "scenarios" / "superbit_single.yaml", duration_s=args.duration_s)
        _res, src = B.record(sc, tmp / "source")
        infos = B.topic_infos(src)
        types = {t: i.msgtype for t, i in infos.items()}
        msgs = sorted(B.messages(src), key=lambda m: m[0])
        n = len(msgs)
        variants = [("unflushed (baseline)", {}), ("flush_s=1, fsync (recorder)", {"flush_s": 1.0}),
                    ("flush_s=1, no fsync", {"flush_s": 1.0, "fsync": False}),
                    ("flush_s=0.1, fsync", {"flush_s": 0.1})]
        print(f"recorder flush benchmark: {n} messages ({args.duration_s:g} s of superbit_single), "
              f"best of {args.repeat}, bags under {tmp}")
        base = None
        k = 0
        for name, kw in variants:
            best, flushes = None, 0
            for _ in range(args.repeat):
                k += 1
                wall, flushes = write_all(tmp / f"bag{k}", types, msgs, **kw)
                shutil.rmtree(tmp / f"bag{k}")
                best = wall if best is None else min(best, wall)
            rate = n / best
            if base is None:
                base, base_wall = rate, best
            print(f"  {name:<30} {rate:10.0f} msg/s  ({best:.3f} s, {flushes:5d} flushes)  ratio {rate / base:.3f}")
            if flushes:
                per = (best - base_wall) / flushes
                print(f"  {'':<30} {per * 1e3:6.2f} ms per flush: at 5 flushes per wall-s (lockstep at 5x real "
                      f"time) {100 * 5 * per:.2f} % of the recorder's time")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
