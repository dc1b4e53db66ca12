"""Every result the project computes from the shipped scenarios, as one JSON document.

    python tools/golden_results.py            # print the document
    python tools/golden_results.py --check    # compare it with tests/data/golden_results.json
    python tools/golden_results.py --write    # (re)write tests/data/golden_results.json

It holds (JSON floats round-trip exactly):

* ``study``: ``fgs study`` on the reference engine at its defaults (seed 1, 300 s,
  both projections, both geometries, plus the open-loop figures), the JSON ``fgs
  study --json`` writes;
* ``engine``: the reference engine's metrics of every shipped scenario, 20 s;
* ``bag``: for the same runs recorded as bags (``fgs engine-record``): the bag
  evaluation's metrics (``fgs evaluate``'s ``metrics.json`` minus paths) and, per
  topic, the message count, a SHA-256 of everything in its messages but the
  floating-point fields (log times, CDR sizes, integers, flags, strings, array
  lengths, which values are finite) and, per floating-point field, the mean, RMS
  and largest magnitude of its finite values.

What may be asserted exactly across machines (:func:`compare`)
---------------------------------------------------------------
The closed loop's floating-point results go through BLAS/LAPACK (the ray trace's
matrix products, the rigid fit, the Kalman filter's model) and
through numpy's CPU-dispatched transcendental loops; OpenBLAS picks its kernels
by CPU (DYNAMIC_ARCH), so those results round differently on another CPU. Every
such float is compared to ``|now - golden| <= RTOL * |golden| + ATOL``:

* ``RTOL = 1e-7``: between this file's machine and an AMD EPYC with AVX2 (OpenBLAS
  Haswell kernels), the largest relative difference is 9.4e-10 (a Kalman run's
  rotation centre; 1.2e-10 for its FSM and residual figures); forcing OpenBLAS's
  Sandybridge or Prescott kernels on that CPU (for the measurement only) moves no
  value by more than 7e-10 relative, but for rotation centres that sit microns from
  the boresight. 1e-7 leaves a factor of 100 for a longer loop's error growth and
  is 10^4 below the last digit the study prints (0.001" of 0.5").
* ``ATOL = 1e-9`` in the value's own unit (arcsec, mm, µrad, px): for a value that
  is zero up to rounding (an open-loop run's rotation centre, 6.5e-9 mm, moves by
  2.5e-11 mm between kernels; a photometric run's, 3 µm from the boresight, by
  2.8e-11 mm).

For the floating-point fields of the recorded messages (SI units: rad, mm, s) the
mean is compared with ``RTOL`` of the field's RMS as its scale, the RMS and the
largest magnitude with ``RTOL`` of themselves, all with ``MSG_ATOL = 1e-15``.

Exact everywhere: every integer, flag, string, count and digest, and the floats
that come from the cameras' seeded time schedule and plain arithmetic alone
(:data:`EXACT_FLOATS`: frame rates and intervals, input ages, durations, the plate
scale). On one machine nothing may differ at all; the lockstep tests require the
node graph to equal the engine bit for bit.

``tests/test_results_unchanged.py`` recomputes the document and requires
:func:`compare` to find nothing: a refactor that changes a figure beyond rounding,
or any exact value or recorded byte outside the floats, fails. Regenerate the file
only for a change that is meant to change results, and say so in the commit.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import re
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


_PLANS: dict[type, list[tuple[str, str]]] = {}


def _kind(value) -> str:
    import numpy as np
    if hasattr(value, "__dataclass_fields__"):
        return "msg"
    if isinstance(value, np.ndarray):
        return "floats" if value.dtype.kind == "f" else "array"
    if isinstance(value, (list, tuple)):
        return "seq"
    return "float" if isinstance(value, float) else "value"


def _split_fields(value, path: str, exact: list, floats: dict) -> None:
    """Split one decoded message into its exact content (appended to ``exact``) and its floats.

    ``floats`` maps a field path (array elements and sequence items share their field's path) to the list
    of that field's finite values; everything else (integers, flags, strings, array and sequence lengths,
    which floats are finite) goes into ``exact`` in field order. A message type's fields and their kinds are
    looked up once (:data:`_PLANS`).
    """
    import numpy as np
    cls = type(value)
    plan = _PLANS.get(cls)
    if plan is None:
        plan = _PLANS[cls] = [(name, _kind(getattr(value, name))) for name in cls.__dataclass_fields__]
    for name, kind in plan:
        v = getattr(value, name)
        sub = f"{path}.{name}"
        if kind == "msg":
            _split_fields(v, sub, exact, floats)
        elif kind == "float":
            if math.isfinite(v):
                floats.setdefault(sub, []).append(v)
            else:
                exact.append((sub, repr(v)))
        elif kind == "floats":
            ok = np.isfinite(v)
            exact.append((sub, v.size, ok.tobytes()))
            floats.setdefault(sub, []).extend(v[ok].tolist())
        elif kind == "array":
            exact.append((sub, v.dtype.str, v.shape, v.tobytes()))
        elif kind == "seq":
            exact.append((sub, len(v)))
            for item in v:
                if hasattr(item, "__dataclass_fields__"):
                    _split_fields(item, f"{sub}[]", exact, floats)
                else:
                    exact.append(item)
        else:
            exact.append(v)


def _float_stats(values: list[float]) -> dict:
    """Mean, RMS and largest magnitude (correctly rounded sums: independent of the values' order)."""
    n = len(values)
    if not n:
        return {"finite": 0}
    return {"finite": n, "mean": math.fsum(values) / n, "rms": math.sqrt(math.fsum(v * v for v in values) / n),
            "max_abs": max(abs(v) for v in values)}


def _message_digests(bag: Path) -> dict:
    """Per topic: the message count, a SHA-256 of all but the floats (log time and CDR size of each message
    too), and the floats' :func:`_float_stats` per field."""
    from rosbags.rosbag2 import Reader
    from fgs_nodes.bag.typestore import typestore
    ts = typestore()
    h: dict[str, hashlib._Hash] = {}
    n: dict[str, int] = {}
    floats: dict[str, dict[str, list[float]]] = {}
    with Reader(bag) as r:
        for conn, t, raw in r.messages():
            d = h.setdefault(conn.topic, hashlib.sha256())
            d.update(int(t).to_bytes(8, "little", signed=True))
            d.update(len(raw).to_bytes(4, "little"))
            exact: list = []
            _split_fields(ts.deserialize_cdr(bytes(raw), conn.msgtype), "msg", exact, floats.setdefault(conn.topic, {}))
            d.update(repr(exact).encode())
            n[conn.topic] = n.get(conn.topic, 0) + 1
    return {t: {"messages": n[t], "sha256_but_floats": h[t].hexdigest(),
                "floats": {f: _float_stats(v) for f, v in sorted(floats[t].items())}} for t in sorted(h)}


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


RTOL = 1e-7       # [-] relative tolerance of a float that goes through BLAS/LAPACK or SIMD loops (module docstring)
ATOL = 1e-9       # in the value's unit (arcsec, mm, urad, px): floor for a value that is zero up to rounding
MSG_ATOL = 1e-15  # in the message field's SI unit (rad, mm, s): the same floor for the recorded messages' floats
# floats from the cameras' seeded time schedule and plain arithmetic: the same on every machine
EXACT_FLOATS = re.compile(r"(^|\.)(camera_rates|frame_intervals)\.|\.age_(max|mean)_s$"
                          r"|(^|\.)(duration_s|seed|plate_scale_arcsec_per_mm)$")


def _close(now: float, golden: float, path: str, golden_parent: dict | None) -> bool:
    """Whether float ``now`` is within tolerance of ``golden`` at ``path`` (module docstring)."""
    if ".floats." in path:                        # a recorded message field's statistic
        scale = golden_parent.get("rms", abs(golden)) if path.endswith(".mean") else abs(golden)
        return abs(now - golden) <= RTOL * scale + MSG_ATOL
    return abs(now - golden) <= RTOL * abs(golden) + ATOL


def compare(now, golden, path: str = "", out: list[str] | None = None, parent: dict | None = None) -> list[str]:
    """Where ``now`` departs from ``golden``: one line per path (empty: they agree).

    Every value is compared exactly (same type and value; NaN equals NaN) but the floats that may round
    differently on another CPU, which are compared to :data:`RTOL` and :data:`ATOL` (module docstring);
    :data:`EXACT_FLOATS` names the floats that are exact everywhere.
    """
    out = [] if out is None else out
    if isinstance(now, dict) and isinstance(golden, dict):
        for k in sorted(set(now) | set(golden)):
            sub = f"{path}.{k}" if path else str(k)
            if k not in now or k not in golden:
                out.append(f"{sub}: only in {'golden' if k in golden else 'now'}")
            else:
                compare(now[k], golden[k], sub, out, golden)
    elif isinstance(now, list) and isinstance(golden, list) and len(now) == len(golden):
        for i, (x, y) in enumerate(zip(now, golden)):
            compare(x, y, f"{path}[{i}]", out, parent)
    elif isinstance(now, float) and isinstance(golden, float) and math.isnan(now) and math.isnan(golden):
        pass
    elif type(now) is not type(golden):
        out.append(f"{path}: now {now!r}, golden {golden!r}")
    elif isinstance(now, float) and not EXACT_FLOATS.search(path) and math.isfinite(now) and math.isfinite(golden):
        if not _close(now, golden, path, parent):
            out.append(f"{path}: now {now!r}, golden {golden!r} (relative {abs(now - golden) / max(abs(golden), 1e-300):.1e}, "
                       f"beyond rtol {RTOL:g} + atol)")
    elif now != golden:
        out.append(f"{path}: now {now!r}, golden {golden!r}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help=f"write {GOLDEN.relative_to(REPO)}")
    g.add_argument("--check", action="store_true", help=f"compare with {GOLDEN.relative_to(REPO)} (exit 1 on a difference)")
    args = ap.parse_args(argv)
    doc = compute()
    if args.check:
        out = compare(doc, json.loads(GOLDEN.read_text()))
        print("\n".join(out) if out else f"equal to {GOLDEN.relative_to(REPO)} (exact, floats through BLAS to rtol {RTOL:g})")
        return 1 if out else 0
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
