"""Evaluation from recorded bags (issue 5): bag metrics equal the engine's, figures, foreign bags, CLI."""
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.bag import read_bag, typestore, write_result
from fgs_nodes.core.timebase import ns_from_s, stamp_from_s
from fgs_nodes.evaluate import bagmetrics, report

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCEN = os.path.join(REPO, "scenarios")
DURATION_S = 20.0
NAMES = ("open_loop_roll", "superbit_single", "superbit_multi", "gigabit_single", "superbit_single_rsc")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{name: (Result, bag path)} for short engine runs recorded as MCAP bags."""
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for name in NAMES:
        sc = load_scenario(os.path.join(SCEN, f"{name}.yaml"), duration_s=DURATION_S)
        result = run(sc)
        out[name] = (result, write_result(result, root / name))
    return out


def _assert_close(a, b, path="metrics"):
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys differ: {sorted(set(a) ^ set(b))}"
        for k in a:
            _assert_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"{path}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return
        assert a == pytest.approx(b, rel=1e-9, abs=1e-300), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.mark.parametrize("name", NAMES)
def test_bag_metrics_equal_engine_metrics(runs, name):
    result, bag = runs[name]
    m, _ = bagmetrics.evaluate(read_bag(bag))
    assert m["missing"] == []
    ref = result.metrics()
    _assert_close({k: m[k] for k in ref}, ref)


def test_bag_contents_match_result(runs):
    result, bag = runs["superbit_single_rsc"]
    d = read_bag(bag)
    assert d.has_scenario and d.topics["/fgs/plant/truth"] == len(result.t_s)
    np.testing.assert_array_equal(d.attitude_rad, result.attitude_rad)
    np.testing.assert_array_equal(d.command_rad, result.command_rad)
    np.testing.assert_array_equal(d.fsm_rad, result.fsm_rad)
    np.testing.assert_array_equal(d.weights, result.weights)
    for n, c in result.cameras.items():
        np.testing.assert_array_equal(d.cameras[n].x_px, c.x_px)
        np.testing.assert_allclose(d.cameras[n].stamp_s, c.stamp_s, rtol=0, atol=1e-9)
    assert d.cameras["rsc"].role == "roll_sensor" and d.cameras["fsc1"].role == "passive"
    assert np.all(np.isfinite(d.roll_sensor_x_px))


def _png_ok(path, min_bytes=15_000):
    import matplotlib.image as mpimg
    assert os.path.isfile(path), f"{path} missing"
    assert os.path.getsize(path) > min_bytes, f"{path}: only {os.path.getsize(path)} bytes"
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
    assert float(img[..., :3].std()) > 0.03, f"{path}: looks blank"
    # not just a frame: a good fraction of pixels differ from the background (white)
    assert float(np.mean(img[..., :3].min(-1) < 0.9)) > 0.01, f"{path}: almost nothing drawn"


def test_figures_open_loop_superbit_gigabit(runs, tmp_path):
    ol = report.evaluate_bags([runs["open_loop_roll"][1]], tmp_path / "ol")
    for f in ("centroids", "psd", "trails"):
        _png_ok(tmp_path / "ol" / f"{f}.png")
    m = json.loads((tmp_path / "ol" / "metrics.json").read_text())
    assert m["sigma_sci_arcsec"] == pytest.approx(next(iter(ol.values()))["sigma_sci_arcsec"])
    assert "σ̄_sci" in (tmp_path / "ol" / "report.md").read_text()
    # open loop: FSC x equal and opposite (the figure's point)
    d = read_bag(runs["open_loop_roll"][1])
    assert np.corrcoef(d.camera_truth_mm[:, 0, 0], d.camera_truth_mm[:, 1, 0])[0, 1] < -0.999

    report.evaluate_bags([runs["superbit_single"][1], runs["superbit_multi"][1]], tmp_path / "sb")
    _png_ok(tmp_path / "sb" / "closed_loop.png")
    for run_name in ("superbit_single", "superbit_multi"):
        for f in ("centroids", "psd", "trails"):
            _png_ok(tmp_path / "sb" / run_name / f"{f}.png")
    table = json.loads((tmp_path / "sb" / "compare.json").read_text())
    (row,) = table["rows"]
    assert row["geometry"] == "superbit" and row["single_arcsec"] > row["multi_arcsec"]
    assert row["reduction_pct"] == pytest.approx(100 * (1 - row["multi_arcsec"] / row["single_arcsec"]))

    report.evaluate_bags([runs["gigabit_single"][1]], tmp_path / "gb")
    for f in ("centroids", "psd", "trails", "closed_loop"):
        _png_ok(tmp_path / "gb" / f"{f}.png")


def test_rsc_flight_analysis_and_triangle(runs, tmp_path):
    res = report.evaluate_bags([runs["superbit_single_rsc"][1]], tmp_path / "rsc")
    m = next(iter(res.values()))
    fl = m["flight_analysis"]["by_fsc"]["fsc1"]
    # FSC2 pins its star, so FSC1 (passive) sees the roll at lever arm l: k = l*gain*(RSC scale)/FSC1 pixel
    result = runs["superbit_single_rsc"][0]
    sc = result.scenario
    k_geo = (40.6 * 1e3 * math.radians(1 / 3600) * sc.nodes["optics_plant"]["empirical_gain"] / 3.45) * 2.37
    assert fl["rho"] > 0.9
    assert fl["k_fit"] == pytest.approx(k_geo, rel=0.1)
    assert fl["alpha"] == 1.0
    _png_ok(tmp_path / "rsc" / "triangle.png")


def _plain_bag(result, path):
    """A bag from a plain rosbags writer (sqlite3 storage) with only the FGS topics, no /fgs/scenario."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = typestore()
    T = ts.types

    def hdr(t):
        return T["std_msgs/msg/Header"](stamp=stamp_from_s(t, T["builtin_interfaces/msg/Time"]), frame_id="x")
    names = list(result.cameras)
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        ct = w.add_connection("/fgs/plant/truth", "fgs_msgs/msg/PlantTruth", typestore=ts)
        cc = w.add_connection("/fgs/fsm/command", "fgs_msgs/msg/FsmCommand", typestore=ts)
        cams = {n: w.add_connection(f"/fgs/{n}/centroid", "fgs_msgs/msg/Centroid", typestore=ts) for n in names}
        ce = w.add_connection("/fgs/estimator/estimate", "fgs_msgs/msg/Estimate", typestore=ts)
        for k, t in enumerate(result.t_s):
            ns = ns_from_s(t) + 12345  # log time = receive time, a little after the stamp
            m = T["fgs_msgs/msg/PlantTruth"](header=hdr(t), step=k, fsm_tip_rad=0.0, fsm_tilt_rad=0.0,
                                             camera_names=names, camera_x_mm=result.camera_truth_mm[k, :, 0].copy(),
                                             camera_y_mm=result.camera_truth_mm[k, :, 1].copy(),
                                             science_x_mm=result.science_truth_mm[k, :, 0].copy(),
                                             science_y_mm=result.science_truth_mm[k, :, 1].copy(),
                                             roll_sensor_x_px=0.0, roll_sensor_valid=False)
            w.write(ct, ns, ts.serialize_cdr(m, "fgs_msgs/msg/PlantTruth"))
            m = T["fgs_msgs/msg/FsmCommand"](header=hdr(t), step=k, tip_rad=float(result.command_rad[k, 0]),
                                             tilt_rad=float(result.command_rad[k, 1]), integral_x_mm_s=0.0,
                                             integral_y_mm_s=0.0)
            w.write(cc, ns, ts.serialize_cdr(m, "fgs_msgs/msg/FsmCommand"))
            m = T["fgs_msgs/msg/Estimate"](header=hdr(t), step=k, mode=0, valid=True, x_mm=0.0, y_mm=0.0,
                                           camera_names=names, weights=result.weights[k].copy(),
                                           ages_s=result.ages_s[k].copy(), roll_rad=0.0, roll_valid=False)
            w.write(ce, ns, ts.serialize_cdr(m, "fgs_msgs/msg/Estimate"))
        for n, c in result.cameras.items():
            for i in range(len(c.stamp_s)):
                m = T["fgs_msgs/msg/Centroid"](header=hdr(c.stamp_s[i]), camera_id=1, role=1 if n == "fsc1" else 0,
                                               frame_seq=int(c.frame_seq[i]), valid=True, x_px=float(c.x_px[i]),
                                               y_px=float(c.y_px[i]), x_mm=float(c.x_mm[i]), y_mm=float(c.y_mm[i]),
                                               exposure_start=hdr(c.stamp_s[i]).stamp, exposure_s=0.0, mode=0,
                                               snr=0.0, flux_e=0.0)
                w.write(cams[n], ns_from_s(c.stamp_s[i]) + 999, ts.serialize_cdr(m, "fgs_msgs/msg/Centroid"))
    return path


def test_foreign_bag_without_scenario_still_evaluates(runs, tmp_path, capsys):
    from fgs_nodes.cli import main
    result = runs["superbit_single"][0]
    bag = _plain_bag(result, tmp_path / "foreign")
    d = read_bag(bag)
    assert not d.has_scenario and d.attitude_rad.shape == (0, 3)
    m, _ = bagmetrics.evaluate(d)
    ref = result.metrics()
    # the default plate scale is SuperBIT's, so sigma_sci and the FSC residuals come out as in-process
    assert m["sigma_sci_arcsec"] == pytest.approx(ref["sigma_sci_arcsec"], rel=1e-9)
    _assert_close(m["fsc_rms"], ref["fsc_rms"])
    _assert_close(m["fsm_command"], ref["fsm_command"])
    assert m["rotation_centre_mm"] is None
    assert any("/fgs/scenario" in x and "plate scale" in x for x in m["missing"])
    assert main([ "evaluate", str(bag), "--out", str(tmp_path / "ev"), "--plate-scale", "0.0376"]) == 0
    out = capsys.readouterr()
    assert "missing: /fgs/scenario" in out.out and "rotation centre" in out.out
    _png_ok(tmp_path / "ev" / "centroids.png")
    _png_ok(tmp_path / "ev" / "psd.png")
    assert not (tmp_path / "ev" / "trails.png").exists()  # needs the nominal positions
    assert "Missing from the bag" in (tmp_path / "ev" / "report.md").read_text()


def test_cli_record_and_compare(tmp_path, capsys):
    from fgs_nodes.cli import main  # the top-level fgs command registers the evaluate subcommands
    for mode in ("single", "multi"):
        assert main(["engine-record", os.path.join(SCEN, f"superbit_{mode}.yaml"), "--out", str(tmp_path / mode),
                     "--duration-s", "10"]) == 0
    assert main(["compare", str(tmp_path / "single"), str(tmp_path / "multi"), "--out", str(tmp_path / "cmp"),
                 "--figures"]) == 0
    out = capsys.readouterr()
    assert "| superbit | exact |" in out.out
    md = (tmp_path / "cmp" / "compare.md").read_text()
    assert "reduction" in md and "%" in md
    _png_ok(tmp_path / "cmp" / "closed_loop.png")
    assert "bag:" in out.err or "read" in out.err  # progress on stderr


def test_batch_histograms(tmp_path, capsys):
    from fgs_nodes.cli import main
    assert main(["batch", "-n", "4", "--duration-s", "10", "--seed", "7", "--out", str(tmp_path / "b"),
                 "--scenario", os.path.join(SCEN, "superbit_single_rsc.yaml"),
                 os.path.join(SCEN, "superbit_single_fsc1_rsc.yaml")]) == 0
    err = capsys.readouterr().err
    assert "batch: 4 exposures in 1 batch" in err and "batch batches: 1/1 (100 %)" in err   # on Dask workers
    assert all(Path(r["bag"], "metadata.yaml").is_file() for r in rows_of(tmp_path / "b"))   # bags kept
    data = json.loads((tmp_path / "b" / "batch.json").read_text())
    rows = data["exposures"]
    assert [r["passive"] for r in rows] == ["fsc1", "fsc2", "fsc1", "fsc2"]
    amps = [r["roll_amplitudes_arcsec"][0] for r in rows]
    assert all(0.5 <= a <= 2.0 for a in amps) and len(set(amps)) == 4
    assert all(abs(r["rho"]) > 0.5 for r in rows)
    _png_ok(tmp_path / "b" / "histograms.png", min_bytes=10_000)
    # same seed, same draws
    assert main(["batch", "-n", "2", "--duration-s", "5", "--seed", "7", "--no-bags", "--out", str(tmp_path / "c"),
                 "--scenario", os.path.join(SCEN, "superbit_single_rsc.yaml"),
                 os.path.join(SCEN, "superbit_single_fsc1_rsc.yaml")]) == 0
    again = json.loads((tmp_path / "c" / "batch.json").read_text())["exposures"]
    assert [r["roll_phases_rad"] for r in again] == [r["roll_phases_rad"] for r in rows[:2]]
    assert not (tmp_path / "c" / "bags").exists()   # --no-bags: no bag written at all
    # an exposure run alone on the scalar engine, recorded and read back, gives the batch's rows (σ̄_sci to 1e-12)
    import numpy as np
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.evaluate import batch
    sc, drawn = batch.draw_scenario(load_scenario(os.path.join(SCEN, "superbit_single_rsc.yaml")),
                                    np.random.default_rng(7), 0, seed=7, duration_s=10.0, roll_amplitude_arcsec=(0.5, 2.0),
                                    roll_frequency_hz=(0.4, 0.6), slow_amplitude_arcsec=(2.0, 6.0))
    here = batch.run_exposure((0, sc.to_yaml(), drawn, str(tmp_path / "here" / sc.name), False))
    mine = [r for r in rows if r["exposure"] == 0]
    assert [{k: v for k, v in r.items() if k not in ("bag", "sigma_sci_arcsec")} for r in here] == [
        {k: v for k, v in r.items() if k not in ("bag", "sigma_sci_arcsec")} for r in mine]
    assert all(abs(a["sigma_sci_arcsec"] - b["sigma_sci_arcsec"]) <= 1e-12 * b["sigma_sci_arcsec"]
               for a, b in zip(here, mine))


def rows_of(out):
    return json.loads((out / "batch.json").read_text())["exposures"]


def test_batch_refuses_workers_with_a_scheduler_before_anything_runs(tmp_path, capsys):
    """--workers sizes the local cluster; with --scheduler it would be ignored: refused in one line, nothing written."""
    from fgs_nodes.cli import main
    code = main(["batch", "-n", "2", "--duration-s", "5", "--out", str(tmp_path / "b"), "--scheduler",
                 "tcp://127.0.0.1:1", "--workers", "2"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "--scheduler tcp://127.0.0.1:1 with --workers 2: expected one of them" in err
    assert not (tmp_path / "b").exists()
