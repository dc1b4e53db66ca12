"""`fgs study` prints the table and writes the JSON the issue names."""
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_fgs_study_json_has_the_documented_keys(tmp_path):
    out = tmp_path / "study.json"
    p = subprocess.run([str(REPO / "bin" / "fgs"), "study", "--duration-s", "20", "--json", str(out)],
                       capture_output=True, text=True, timeout=120, env=os.environ.copy())
    assert p.returncode == 0, p.stderr
    assert "superbit" in p.stdout and "gigabit_imx811_field" in p.stdout and "study (SuperBIT row)" in p.stdout
    doc = json.loads(out.read_text())
    # GigaBIT as the study read it (science stars at SuperBIT's positions in mm) and over the IMX811's field
    for geom in ("superbit", "gigabit", "gigabit_imx811_field"):
        d = doc[geom]
        assert set(d) >= {"single", "multi", "reduction_pct", "fsc_rms"}
        assert 0 < d["multi"] < d["single"]
        assert abs(d["reduction_pct"] - 100 * (1 - d["multi"] / d["single"])) < 1e-9
        for mode in ("single", "multi"):
            assert set(d["fsc_rms"][mode]) == {"fsc1", "fsc2"}
        for proj in ("exact", "uniform"):
            assert doc["by_projection"][proj][geom]["single"] > 0
    assert doc["projection"] == "exact"
    assert doc["open_loop"]["x_correlation"] < -0.99


def test_fgs_study_bad_option_is_a_clear_error():
    p = subprocess.run([str(REPO / "bin" / "fgs"), "study", "--projection", "curved"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and "invalid choice" in p.stderr


def test_fgs_study_on_the_graph_records_and_evaluates(tmp_path):
    """The `make demo` path, short: the SuperBIT pair (and open loop) on the node graph, recorded, evaluated."""
    out = tmp_path / "demo"
    p = subprocess.run([str(REPO / "bin" / "fgs"), "study", "--graph", "--geometries", "superbit", "--projection",
                        "exact", "--duration-s", "3", "--evaluate", "--out", str(out), "--json", str(out / "s.json")],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
    doc = json.loads((out / "s.json").read_text())
    assert doc["runner"] == "node graph" and set(doc) >= {"superbit", "open_loop", "by_projection"}
    assert 0 < doc["superbit"]["multi"] < doc["superbit"]["single"]
    for name in ("open_loop_roll-exact", "superbit_single-exact", "superbit_multi-exact"):
        assert (out / name / "bag" / "metadata.yaml").is_file()
        assert json.loads((out / name / "summary.json").read_text())["exit_code"] == 0
    ev = out / "evaluation-superbit-exact"
    table = (ev / "compare.md").read_text()
    assert "| superbit | exact |" in table and "published" in table
    for f in ("closed_loop.png", "superbit_single-exact/report.md", "superbit_multi-exact/trails.png"):
        assert (ev / f).stat().st_size > 500, f
