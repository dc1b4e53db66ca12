"""Scenario files: validated on load, errors name the file and the key."""
import re
from pathlib import Path

import pytest
import yaml

from fgs_nodes.core.scenario import ScenarioError, load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SCEN = REPO_ROOT / "scenarios"
ALL = ["open_loop_roll", "superbit_single", "superbit_multi", "gigabit_single", "gigabit_multi",
       "gigabit_imx811_field_single", "gigabit_imx811_field_multi"]


@pytest.mark.parametrize("name", ALL)
def test_shipped_scenarios_load(name):
    s = load_scenario(SCEN / f"{name}.yaml")
    assert s.name == name
    assert set(s.nodes) == {"disturbance", "optics_plant", "estimator", "fsm_controller", *s.cameras}
    for params in s.nodes.values():
        assert params["seed"] == s.seed and params["dt_s"] == s.dt_s


def test_overrides_change_only_what_they_say():
    base = load_scenario(SCEN / "gigabit_multi.yaml")
    sb = load_scenario(SCEN / "superbit_multi.yaml")
    # GigaBIT differs from SuperBIT only in geometry, detectors and gain scale (spec §2)
    diff = {(n, k) for n in base.nodes for k in base.nodes[n] if base.nodes[n][k] != sb.nodes[n][k]}
    assert diff == {("optics_plant", "fsm_to_focal_plane_mm"), ("fsc1", "position_y_mm"), ("fsc2", "position_y_mm"),
                    ("fsc1", "pixel_um"), ("fsc2", "pixel_um"), ("fsm_controller", "gain_scale")} | {
                    (c, f"detector_{k}_px") for c in ("fsc1", "fsc2") for k in ("width", "height")}
    assert base.nodes["fsm_controller"]["gain_scale"] == pytest.approx(180 / 610)
    # the second GigaBIT reading differs from the first in the science field only: the IMX811's 53.4 x 40 mm
    for m in ("single", "multi"):
        a, b = load_scenario(SCEN / f"gigabit_{m}.yaml"), load_scenario(SCEN / f"gigabit_imx811_field_{m}.yaml")
        diff = {(n, k) for n in a.nodes for k in a.nodes[n] if a.nodes[n][k] != b.nodes[n][k]}
        assert diff == {("optics_plant", "science_extent_x_mm"), ("optics_plant", "science_extent_y_mm")}
        assert (b.nodes["optics_plant"]["science_extent_x_mm"], b.nodes["optics_plant"]["science_extent_y_mm"]) == (
            53.4, 40.0)


def test_round_trip_through_yaml(tmp_path):
    s = load_scenario(SCEN / "superbit_single.yaml")
    p = tmp_path / "resolved.yaml"
    p.write_text(s.to_yaml())
    assert load_scenario(p).nodes == s.nodes


BAD = [
    # (block, key, value, message fragment)
    ("fsc1", "rate_hz", "fast", "expected a number"),
    ("fsc1", "rate_hz", -8.0, "expected >= 0.01"),
    ("fsc1", "colour", 1, "unknown key"),
    ("estimator", "mode", "triple", "expected one of"),
    ("optics_plant", "projection", "curved", "expected one of"),
    ("disturbance", "random_phases", "yes", "expected true or false"),
    ("estimator", "weights", [1.0], "expected 2 values"),
    ("fsm_controller", "tau_s", 0.0, "expected >= 1e-06"),
    ("fsc1", "star_lost_intervals_s", [3.0, 1.0], "expected ordered start/end pairs"),
    ("fsc1", "star_lost_intervals_s", [1.0, 2.0, 5.0], "expected ordered start/end pairs"),
    ("fsc1", "star_lost_intervals_s", [4.0, 5.0, 1.0, 2.0], "expected ordered start/end pairs"),
    ("fsc1", "star_lost_mode", "sometimes", "expected one of"),
    ("fsc1", "detector_width_px", 0, "expected >= 1"),
    ("estimator", "max_age_s", 1.5, "not above fsc1's longest frame interval 1/min_rate_hz = 2 s"),
    ("estimator", "max_frame_gap", 0, "expected >= 1"),
]


@pytest.mark.parametrize("block,key,value,fragment", BAD)
def test_bad_values_are_refused_naming_file_and_key(tmp_path, block, key, value, fragment):
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump({"scenario": {"extends": str(SCEN / "superbit_single.yaml"), "name": "bad"},
                                 block: {"ros__parameters": {key: value}}}))
    with pytest.raises(ScenarioError) as err:
        load_scenario(p)
    msg = str(err.value)
    assert fragment in msg
    assert key in msg
    assert ("bad.yaml" in msg) or (block == "estimator" and key == "weights")


def test_missing_required_key_is_named(tmp_path):
    doc = yaml.safe_load((SCEN / "superbit_base.yaml").read_text())
    del doc["fsc2"]["ros__parameters"]["noise_px"]
    p = tmp_path / "partial.yaml"
    p.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError, match=r"partial.yaml: fsc2.ros__parameters.noise_px: required key missing"):
        load_scenario(p)


def test_unknown_scenario_key_and_missing_file(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"scenario": {"extends": str(SCEN / "superbit_single.yaml"), "duraton_s": 3}}))
    with pytest.raises(ScenarioError, match=r"s.yaml: scenario.duraton_s: unknown key"):
        load_scenario(p)
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.yaml")


def test_camera_block_not_listed_is_refused(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"scenario": {"extends": str(SCEN / "superbit_single.yaml")},
                                 "fsc3": {"ros__parameters": {"rate_hz": 5.0}}}))
    with pytest.raises(ScenarioError, match="fsc3: unknown node block"):
        load_scenario(p)


def test_a_key_given_twice_is_refused_with_its_lines(tmp_path):
    f = tmp_path / "twice.yaml"
    f.write_text(f"scenario:\n  extends: {REPO_ROOT}/scenarios/superbit_multi.yaml\n"
                 "estimator:\n  ros__parameters:\n    decay_s: 1.0\n    decay_s: 2.0\n")
    with pytest.raises(ScenarioError, match=r"twice.yaml: not valid YAML: line 6, column 5: "
                                            r"key 'decay_s' given twice \(first on line 5\)"):
        load_scenario(f)


def test_a_binary_file_names_itself(tmp_path):
    """A scenario that is not text (2 KiB of random bytes), and an extended one that is not: the file is named."""
    import numpy as np
    f = tmp_path / "binary.yaml"
    f.write_bytes(b"\xfd" + np.random.default_rng(3).bytes(2047))
    with pytest.raises(ScenarioError, match=rf"^{re.escape(str(f))}: not a text \(UTF-8\) file: byte 0 \(0xfd\)"):
        load_scenario(f)
    child = tmp_path / "child.yaml"
    child.write_text(f"scenario:\n  extends: {f}\n")
    with pytest.raises(ScenarioError, match=re.escape(str(f))):
        load_scenario(child)
    from fgs_nodes.core.attitude_series import AttitudeSeriesError, load_attitude_csv
    with pytest.raises(AttitudeSeriesError, match=rf"^{re.escape(str(f))}: not a readable attitude CSV"):
        load_attitude_csv(f)


@pytest.mark.parametrize("block,key,text", [
    ("fsc1", "position_y_mm", ".inf"), ("disturbance", "roll_amplitudes_arcsec", "[.nan, 1.0]"),
    ("fsm_controller", "kp_x_rad_per_mm", "-.inf"), ("optics_plant", "empirical_gain", ".nan")])
def test_non_finite_numbers_are_refused(tmp_path, block, key, text):
    f = tmp_path / "nan.yaml"
    f.write_text(f"scenario:\n  extends: {REPO_ROOT}/scenarios/superbit_multi.yaml\n"
                 f"{block}:\n  ros__parameters:\n    {key}: {text}\n")
    with pytest.raises(ScenarioError, match=f"{block}.ros__parameters.{key}: expected a finite number"):
        load_scenario(f)


def test_dump_yaml_writes_safe_dumps_text():
    """dump_yaml (libyaml's emitter where it writes the same) gives yaml.safe_dump's bytes on every shipped scenario,
    and on escaped strings long enough to fold (where it falls back to PyYAML's emitter)."""
    from fgs_nodes.core.scenario import dump_yaml
    docs = [load_scenario(p).to_document() for p in sorted(SCEN.glob("*.yaml")) if p.name != "study_reference.yaml"]
    for n in (20, 60, 100):
        d = yaml.safe_load(yaml.safe_dump(docs[0]))
        d["scenario"]["description"] = ("spec § 8, " * 20)[:n]
        docs.append(d)
    assert len(docs) > 20
    for d in docs:
        assert dump_yaml(d) == yaml.safe_dump(d, sort_keys=False)

