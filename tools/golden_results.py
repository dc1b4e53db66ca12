"""Every result the project computes from the shipped scenarios, as one JSON document.

    python tools/golden_results.py            # print the document
    python tools/golden_results.py --write    # (re)write tests/data/golden_results.json

It holds, to the last bit (JSON floats round-trip exactly):

* ``study``: ``fgs study`` on the reference engine at its defaults (seed 1, 300 s,
  both projections, both geometries, plus the open-loop figures), the JSON ``fgs
  study --json`` writes;
* ``engine``: the reference engine's metrics of every shipped scenario, 20 s;
* ``bag``: for the same runs recorded as bags (``fgs engine-record``): the bag
  evaluation's metrics (``fgs evaluate``'s ``metrics.json`` minus paths) and a
  SHA-256 of every topic's messages (log time and CDR bytes, in bag order).

``tests/test_results_unchanged.py`` recomputes it and requires equality with the
committed file: a refactor that changes any figure or any recorded byte fails.
Regenerate the file only for a change that is meant to change results, and say
so in the commit.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"
GOLDEN = REPO / "tests" / "data" / "golden_results.json"
DURATION_S = 20.0
NOT_SCENARIOS = {"study_reference.yaml"}  # published figures, not a run


def shipped_scenarios() -> list[Path]:
    return sorted(p for p in SCENARIOS.glob("*.yaml") if p.name not in NOT_SCENARIOS)


def _study() -> dict:
    import contextlib
    import io
    from fgs_nodes import cli
    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
        out = Path(d) / "study.json"
        rc = cli.main(["study", "--json", str(out)])
        if rc != 0:
            raise SystemExit(f"fgs study exited {rc}")
        return json.loads(out.read_text())


def _message_digests(bag: Path) -> dict:
    from rosbags.rosbag2 import Reader
    h: dict[str, hashlib._Hash] = {}
    n: dict[str, int] = {}
    with Reader(bag) as r:
        for conn, t, raw in r.messages():
            d = h.setdefault(conn.topic, hashlib.sha256())
            d.update(int(t).to_bytes(8, "little", signed=True))
            d.update(len(raw).to_bytes(4, "little"))
            d.update(bytes(raw))
            n[conn.topic] = n.get(conn.topic, 0) + 1
    return {t: {"messages": n[t], "sha256": h[t].hexdigest()} for t in sorted(h)}


def _strip_paths(m: dict) -> dict:
    return {k: v for k, v in m.items() if k not in ("bag", "figures")}


def compute() -> dict:
    from fgs_nodes.core.engine import run
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.evaluate import report
    from fgs_nodes.bag import write_result
    doc = {"duration_s": DURATION_S, "study": _study(), "engine": {}, "bag": {}}
    with tempfile.TemporaryDirectory() as d:
        for path in shipped_scenarios():
            name = path.stem
            result = run(load_scenario(path, duration_s=DURATION_S))
            doc["engine"][name] = result.metrics()
            bag = write_result(result, Path(d) / name)
            _data, m, _ctx = report.load(bag, quiet=True)
            doc["bag"][name] = {"metrics": _strip_paths(m), "messages": _message_digests(bag)}
    return json.loads(json.dumps(doc))  # the JSON view: tuples as lists, numpy scalars as floats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--write", action="store_true", help=f"write {GOLDEN.relative_to(REPO)}")
    args = ap.parse_args(argv)
    doc = compute()
    text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
    if args.write:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(text)
        print(f"wrote {GOLDEN}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
