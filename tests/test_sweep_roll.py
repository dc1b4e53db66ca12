"""``fgs sweep --preset roll-actuator-bandwidth``: σ̄_sci against the roll actuator's bandwidth for the derotator
and the roll stage (short runs on the reference engine; the 300 s curve is docs/results.md's)."""
import json

import pytest

from fgs_nodes import sweep as S
from fgs_nodes.core.batch_engine import unsupported
from fgs_nodes.core.scenario import from_document, parse_yaml

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along


@pytest.fixture(scope="module")
def rows():
    points = S.roll_actuator_bandwidth(n=2, duration_s=3.0)
    return [{"params": p.params, "seed": p.seed, "mode": p.mode, **S.run_point(p.scenario_yaml)} for p in points]


def test_the_preset_plans_both_architectures_at_log_spaced_bandwidths():
    points = S.roll_actuator_bandwidth(n=3, seeds=(1, 2), duration_s=3.0)
    assert len(points) == 2 * 3 * 2
    seen = set()
    for p in points:
        sc = from_document(parse_yaml(p.scenario_yaml))
        ra = sc.nodes["roll_actuator"]
        assert p.mode == "rigid" and sc.nodes["estimator"]["mode"] == "rigid"
        assert ra["bandwidth_hz"] == p.params["roll_actuator.bandwidth_hz"]
        assert ra["architecture"] == p.params["roll_actuator.architecture"]
        assert unsupported(sc) == "a roll actuator"      # run on the scalar engine
        seen.add((ra["architecture"], ra["bandwidth_hz"]))
    assert seen == {(a, b) for a in ("derotator", "roll_stage") for b in (0.1, 3.162278, 100.0)}


def test_the_table_reads_the_smallest_bandwidth_off_the_curve(rows, tmp_path):
    table = S.roll_table(rows)
    assert {(c["architecture"], c["mode"]) for c in table} == {("derotator", "rigid"), ("roll_stage", "rigid")}
    for c in table:
        pts = c["points"]
        assert [p["bandwidth_hz"] for p in pts] == [0.1, 100.0]
        assert pts[1]["sigma_sci_arcsec"]["mean"] < pts[0]["sigma_sci_arcsec"]["mean"]   # faster corrects more
        assert all(p["travel_rad"] > 0 and p["rate_max_rad_per_s"] > 0 for p in pts)
        assert c["smallest_bandwidth_hz"] is None            # 0.020" is below the translation-only residual
        assert all(p["sigma_sci_translation_only_arcsec"] > S.REQUIREMENT_ARCSEC for p in pts)
    loose = S.roll_table(rows, requirement_arcsec=10.0)
    assert all(c["smallest_bandwidth_hz"] == 0.1 for c in loose)
    paths = S.write_roll(rows, tmp_path)
    assert json.loads(paths["roll table"].read_text())["curves"] == json.loads(json.dumps(table))
    assert paths["roll figure"].stat().st_size > 10_000


def test_a_sweep_over_a_list_valued_parameter_is_summarised():
    """``--set disturbance.roll_amplitudes_arcsec=[[1, 4], [0.5, 2]]``: each point's value is a list."""
    rows = [{"params": {"disturbance.roll_amplitudes_arcsec": a}, "seed": s, "mode": "rigid",
             "sigma_sci_arcsec": x} for a, s, x in (([1.0, 4.0], 1, 0.06), ([1.0, 4.0], 2, 0.07), ([0.5, 2.0], 1, 0.03))]
    summ = S.summarise(rows, ["disturbance.roll_amplitudes_arcsec"])
    assert [d["params"]["disturbance.roll_amplitudes_arcsec"] for d in summ] == [[1.0, 4.0], [0.5, 2.0]]
    assert summ[0]["rigid"] == {"mean": pytest.approx(0.065), "min": 0.06, "max": 0.07, "n": 2}


def test_the_node_graph_runs_the_roll_actuator_node_only_for_a_roll_actuator_scenario(tmp_path):
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.graph.run import graph_nodes
    from pathlib import Path
    scenarios = Path(__file__).resolve().parents[1] / "scenarios"
    names = [n.name for n in graph_nodes(load_scenario(scenarios / "gigabit_derotator.yaml"), tmp_path / "a")]
    assert names.count("roll_actuator") == 1 and "optics_plant" in names
    assert "roll_actuator" not in [n.name for n in graph_nodes(load_scenario(scenarios / "gigabit_rigid.yaml"),
                                                                tmp_path / "b")]
