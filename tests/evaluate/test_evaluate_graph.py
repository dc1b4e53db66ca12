"""A bag recorded from the node graph (lockstep, with the roll star camera) evaluates to the
reference engine's in-process metrics, and the flight-data analysis runs on it."""
import json
import math

import pytest

from conftest import REPO_ROOT, allocate_domain_id

from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.cli import main
from fgs_nodes.graph.run import run_scenario

DURATION_S = 3.0


def _close(a, b, path):
    if isinstance(b, dict):
        for k in b:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(b, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(b, float):
        assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-300), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def test_graph_bag_with_rsc_evaluates_like_the_engine(tmp_path, capsys):
    scen = f"{REPO_ROOT}/scenarios/superbit_single_rsc.yaml"
    lease = allocate_domain_id()
    try:
        s = run_scenario(scen, out_dir=tmp_path / "run", domain_id=lease.domain_id, duration_s=DURATION_S,
                         progress=False, timeout_s=100)
    finally:
        lease.release()
    assert s.ok, s.message
    assert main(["evaluate", str(s.bag_path), "--out", str(tmp_path / "ev")]) == 0
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert m["missing"] == []
    ref = run(load_scenario(scen, duration_s=DURATION_S)).metrics()
    _close(m, ref, "metrics")
    fl = m["flight_analysis"]["by_fsc"]["fsc1"]
    assert fl["rho"] > 0.9 and fl["alpha"] == 1.0
    for f in ("centroids", "psd", "trails", "triangle"):
        assert (tmp_path / "ev" / f"{f}.png").stat().st_size > 15_000
