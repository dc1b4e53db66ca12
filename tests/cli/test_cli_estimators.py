"""``fgs estimators``: every estimator mode on the same disturbance for each geometry; the table's and the JSON's
σ̄_sci are the reference engine's for that scenario with only the mode changed, rigid beats multi on the
asymmetric layout, a mode the scenario cannot run is skipped with the reason, bad options are one line."""
import contextlib
import io
import json
import math
from pathlib import Path

import pytest
import yaml

from fgs_nodes.cli import main
from fgs_nodes.core.engine import run
from fgs_nodes.core.params import ESTIMATOR_MODES, PROJECTIONS
from fgs_nodes.core.scenario import from_document, load_scenario
from fgs_nodes.study import ESTIMATOR_GEOMETRIES, mode_scenarios, requirement

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

REPO = Path(__file__).resolve().parents[2]
SCEN = REPO / "scenarios"
DURATION_S = 10.0   # [s] the table is the engine's run whatever the length; rigid beats multi by far at any length


def _fgs(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(["estimators", *map(str, argv)])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def _engine_sigma(geometry, mode, projection, *, seed=None, duration_s=DURATION_S):
    """σ̄_sci of ``<geometry>_multi.yaml`` with estimator.mode and optics_plant.projection set, run on the engine
    (the document edited here, roles left as the file has them: they only label frames)."""
    over = {"duration_s": duration_s, **({"seed": seed} if seed is not None else {})}
    doc = load_scenario(SCEN / f"{geometry}_multi.yaml", **over).to_document()
    doc["estimator"]["ros__parameters"]["mode"] = mode
    doc["optics_plant"]["ros__parameters"]["projection"] = projection
    if mode == "kalman" and "gyro" not in doc:      # the default --gyro: superbit_kalman.yaml's block, as written there
        doc["gyro"] = {"ros__parameters": yaml.safe_load((SCEN / "superbit_kalman.yaml").read_text())["gyro"]
                       ["ros__parameters"]}
    return run(from_document(doc)).metrics()["sigma_sci_arcsec"]


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp("est")
    code, stdout, stderr = _fgs("--duration-s", DURATION_S, "--out", out)
    assert code == 0, stderr
    return json.loads((out / "estimators.json").read_text()), stdout, stderr, out


def test_every_mode_of_every_geometry_is_run_or_skipped_with_a_reason(comparison):
    doc, stdout, stderr, out = comparison
    assert doc["projections"] == list(PROJECTIONS) and doc["modes"] == list(ESTIMATOR_MODES)
    assert doc["seeds"] == [1] and doc["duration_s"] == DURATION_S
    for proj in PROJECTIONS:
        assert list(doc["by_projection"][proj]) == list(ESTIMATOR_GEOMETRIES)
        for geom, row in doc["by_projection"][proj].items():
            assert set(row["modes"]) | set(row["skipped"]) == set(ESTIMATOR_MODES), geom
            assert not set(row["modes"]) & set(row["skipped"])
            assert all(isinstance(why, str) and why for why in row["skipped"].values())
            for mode, d in row["modes"].items():
                assert set(d["fsc_rms_arcsec"]) == set(row["cameras"]), (geom, mode)
    assert "superbit_3axis" in doc["by_projection"]["exact"]        # the 3-axis disturbance as an extra row
    for geoms in doc["by_projection"].values():                     # kalman runs everywhere, with the default gyro
        assert all("kalman" in row["modes"] and row["gyro_added"] == ["kalman"] for row in geoms.values())
    assert doc["gyro"]["source"] == "scenarios/superbit_kalman.yaml"
    assert "kalman: with the gyro of scenarios/superbit_kalman.yaml" in stdout
    n = sum(len(row["modes"]) for geoms in doc["by_projection"].values() for row in geoms.values())
    assert n >= len(PROJECTIONS) * 15 and f"[{n}/{n}] estimators:" in stderr   # progress, run by run
    png = (out / "estimators.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_the_table_and_json_are_the_engine_s_run_of_that_scenario_with_that_mode(comparison):
    doc, stdout, _, _ = comparison
    for proj in PROJECTIONS:
        block = stdout.split(f"FSM projection: {proj}")[1].split("FSM projection:")[0]
        for geom, row in doc["by_projection"][proj].items():
            for mode, d in row["modes"].items():
                want = _engine_sigma(geom, mode, proj)
                assert d["sigma_sci_arcsec"] == want, (proj, geom, mode)          # bit-equal (JSON round-trips)
                assert d["sigma_sci_by_seed_arcsec"] == {"1": want}
                line = next(ln for ln in block.splitlines() if ln.split()[:2] == [geom, mode])
                assert line.split()[2] == f"{want:.3f}", line


def test_rigid_beats_multi_on_the_asymmetric_layout(comparison):
    doc = comparison[0]
    for proj in PROJECTIONS:
        m = doc["by_projection"][proj]["gigabit_asym"]["modes"]
        assert m["rigid"]["sigma_sci_arcsec"] <= m["multi"]["sigma_sci_arcsec"], proj
        assert m["rigid"]["sigma_sci_arcsec"] < 0.7 * m["multi"]["sigma_sci_arcsec"], proj   # by far, not by noise


def test_the_residual_is_held_against_gigabit_s_requirement(comparison):
    doc, stdout, _, _ = comparison
    req = requirement()
    assert req["arcsec"] == 0.020 and "Voyer et al. 2026" in req["source"]
    assert doc["requirement"] == req
    assert f'sigma_sci <= 0.020" ({req["source"]})' in stdout
    for geoms in doc["by_projection"].values():
        for row in geoms.values():
            for d in row["modes"].values():
                s = d["sigma_sci_arcsec"]
                assert d["margin_arcsec"] == 0.020 - s and d["times_requirement"] == s / 0.020
                assert d["meets_requirement"] is (s <= 0.020)


def test_seeds_average_runs_of_each_seed_and_the_requirement_is_an_option(tmp_path):
    code, stdout, stderr = _fgs("--geometries", "superbit", "--projection", "uniform", "--duration-s", 5,
                                "--seeds", "2,3", "--requirement-arcsec", 0.5, "--json", tmp_path / "e.json",
                                "--plot", tmp_path / "e.png", "--out", tmp_path / "unused")
    assert code == 0, stderr
    doc = json.loads((tmp_path / "e.json").read_text())
    assert doc["seeds"] == [2, 3] and (tmp_path / "e.png").is_file() and not (tmp_path / "unused").exists()
    assert doc["requirement"]["arcsec"] == 0.5 and "--requirement-arcsec" in doc["requirement"]["source"]
    for mode, d in doc["by_projection"]["uniform"]["superbit"]["modes"].items():
        per = {str(s): _engine_sigma("superbit", mode, "uniform", seed=s, duration_s=5.0) for s in (2, 3)}
        assert d["sigma_sci_by_seed_arcsec"] == per
        assert d["sigma_sci_arcsec"] == (per["2"] + per["3"]) / 2
        assert d["meets_requirement"] is (d["sigma_sci_arcsec"] <= 0.5)
    assert "(min-max)" in stdout and "mean over seeds" in stdout


def test_without_a_gyro_kalman_is_skipped_with_the_reason_and_the_other_modes_are_unchanged(comparison, tmp_path):
    code, stdout, stderr = _fgs("--geometries", "superbit", "--projection", "exact", "--duration-s", DURATION_S,
                                "--gyro", "none", "--out", tmp_path)
    assert code == 0, stderr
    doc = json.loads((tmp_path / "estimators.json").read_text())
    row = doc["by_projection"]["exact"]["superbit"]
    assert doc["gyro"] is None and row["gyro_added"] == [] and "kalman" not in row["modes"]
    assert "needs a gyro block" in row["skipped"]["kalman"] and "skipped: kalman on superbit" in stdout
    with_gyro = comparison[0]["by_projection"]["exact"]["superbit"]["modes"]
    assert {m: d["sigma_sci_arcsec"] for m, d in row["modes"].items()} == \
        {m: with_gyro[m]["sigma_sci_arcsec"] for m in row["modes"]}       # the gyro only goes to kalman


def test_derived_modes_are_the_shipped_mode_files():
    """Only the mode (and the roles that label it) changes: where a <geometry>_<mode>.yaml ships, the derived
    scenario has exactly its node parameters."""
    seen = 0
    for geom in ESTIMATOR_GEOMETRIES:
        scen, _ = mode_scenarios(load_scenario(SCEN / f"{geom}_multi.yaml"), geom)
        for mode, sc in scen.items():
            shipped = SCEN / f"{geom}_{mode}.yaml"
            if shipped.is_file():
                assert sc.nodes == load_scenario(shipped).nodes, (geom, mode)
                seen += 1
    assert seen >= 12


def test_a_mode_the_scenario_cannot_run_is_skipped_with_the_reason():
    # the roll star camera as an estimator input: rigid fits focal-plane displacements and multi would fuse its
    # roll reading with the stars, so both are refused; single-star only observes it (FSC2 is active)
    doc = load_scenario(SCEN / "superbit_single_rsc.yaml", duration_s=2.0).to_document()
    doc["estimator"]["ros__parameters"].update(inputs=["fsc1", "fsc2", "rsc"], weights=[1.0, 1.0, 1.0])
    scen, skipped = mode_scenarios(from_document(doc), "superbit_rsc")
    assert skipped["rigid"].startswith("estimator.ros__parameters.inputs: rsc is a roll_sensor"), skipped
    assert skipped["multi"].startswith("estimator.ros__parameters.inputs: rsc is a roll_sensor, not on the focal "
                                       "plane: mode multi"), skipped
    assert "single" in scen and set(scen) | set(skipped) == set(ESTIMATOR_MODES)
    assert all(math.isfinite(run(s).metrics()["sigma_sci_arcsec"]) for s in scen.values())


@pytest.mark.parametrize("argv,fragment", [
    (["--projection", "curved"], "argument --projection: invalid choice: 'curved'"),
    (["--geometries", "hubble"], "argument --geometries: invalid choice: 'hubble'"),
    (["--duration-s", "0"], "argument --duration-s: expected a number > 0, got '0'"),
    (["--duration-s", "nan"], "argument --duration-s: expected a finite number, got 'nan'"),
    (["--seeds", "x"], "argument --seeds: expected an integer >= 0, a:b (a <= b) or a list a,b,c, got 'x'"),
    (["--seeds", "3:1"], "argument --seeds: expected an integer >= 0, a:b (a <= b) or a list a,b,c, got '3:1'"),
    (["--seeds", "1,-2"], "argument --seeds: expected an integer >= 0"),
    (["--requirement-arcsec", "-0.02"], "argument --requirement-arcsec: expected a number > 0"),
    (["--json"], "argument --json: expected one argument"),
    (["--gyro", "scenarios/superbit_multi.yaml"], "argument --gyro: expected 'none' or a scenario file with a gyro "
                                                  "block, got 'scenarios/superbit_multi.yaml'"),
    (["--gyro", "nope.yaml"], "nope.yaml: scenario file not found"),
])
def test_bad_options_are_one_line_naming_the_option(argv, fragment, tmp_path):
    code, stdout, stderr = _fgs(*argv, "--out", tmp_path / "est")
    assert code == 2, stderr
    assert len(stderr.strip().splitlines()) == 1 and fragment in stderr and "Traceback" not in stderr, stderr
    assert stderr.startswith("fgs estimators: ")
    assert not (tmp_path / "est").exists(), "nothing ran"
