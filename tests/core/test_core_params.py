"""The parameter schema is the one source of every parameter, default, bound and enumeration."""
import dataclasses
from pathlib import Path

import pytest

from fgs_nodes.core import camera, control, estimator, guiding, gyro, kalman, optics, params
from fgs_nodes.core.scenario import FROM_SCENARIO_KEYS, ScenarioError, load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted(p for p in (REPO_ROOT / "scenarios").glob("*.yaml") if p.name != "study_reference.yaml")

# (dataclass, node type it is built from)
DATACLASSES = [(camera.CameraParams, "fsc_camera"), (optics.OpticsParams, "optics_plant"),
               (estimator.EstimatorParams, "estimator"), (control.ControllerParams, "fsm_controller"),
               (kalman.KalmanParams, "estimator"), (gyro.GyroParams, "gyro"), (guiding.GuidingParams, "fsc_camera")]


@pytest.mark.parametrize("cls,node_type", DATACLASSES)
def test_no_dataclass_restates_a_schema_default(cls, node_type):
    table = params.spec_table(node_type)
    restated = [f.name for f in dataclasses.fields(cls) if f.name in table and
                f.default is not dataclasses.MISSING]
    assert restated == [], f"{cls.__name__} restates schema defaults for {restated}"


@pytest.mark.parametrize("cls,node_type,field,bad,fragment", [
    (optics.OpticsParams, "optics_plant", "fsm_to_focal_plane_mm", 0.5, "expected >= 1.0"),
    (optics.OpticsParams, "optics_plant", "projection", "curved", "expected one of ['exact', 'uniform']"),
    (camera.CameraParams, "fsc_camera", "role", "pilot", "expected one of"),
    (camera.CameraParams, "fsc_camera", "dropout_probability", 1.5, "expected <= 1.0"),
    (estimator.EstimatorParams, "estimator", "decay_s", 0.0, "expected >= 1e-06"),
    (control.ControllerParams, "fsm_controller", "tau_s", -1.0, "expected >= 1e-06"),
    (guiding.GuidingParams, "fsc_camera", "acquire_frames", 0, "expected >= 1"),
])
def test_dataclasses_are_checked_against_the_schema(cls, node_type, field, bad, fragment):
    sc = load_scenario(REPO_ROOT / "scenarios" / "superbit_multi.yaml")
    block = {"fsc_camera": sc.nodes["fsc1"], "optics_plant": sc.nodes["optics_plant"],
             "estimator": sc.nodes["estimator"], "fsm_controller": sc.nodes["fsm_controller"]}[node_type]
    args = ("fsc1",) if cls is camera.CameraParams else ()
    good = cls.from_params(*args, block)
    with pytest.raises(ValueError, match=f"{node_type}.{field}: {fragment}".replace("[", r"\[").replace("]", r"\]")):
        dataclasses.replace(good, **{field: bad})


def test_resolve_fills_defaults_and_names_what_is_missing():
    v = params.resolve("fsc_camera", {"camera_id": 2, "role": "active", "pixel_um": 4.54, "rate_hz": 20.0,
                                      "rate_sigma_hz": 5.0, "noise_px": 0.07}, keys=("min_rate_hz", "role"))
    assert v == {"min_rate_hz": 0.5, "role": "active"}
    with pytest.raises(ValueError, match=r"fsc_camera.pixel_um: required"):
        params.resolve("fsc_camera", {}, keys=("pixel_um",))


def test_enumerations_come_from_the_schema():
    assert camera.ROLES is params.ROLES and estimator.MODES is params.ESTIMATOR_MODES
    assert optics.PROJECTIONS is params.PROJECTIONS
    assert params.spec_table("fsc_camera")["role"].choices == params.ROLES
    assert params.spec_table("estimator")["mode"].choices == params.ESTIMATOR_MODES
    assert camera.ROLE_CODES == {r: i for i, r in enumerate(params.ROLES)}


def test_every_spec_has_a_unit_or_is_dimensionless_text():
    """Numbers carry a unit in the name suffix or a ``[unit]`` in the description."""
    suffixes = ("_s", "_hz", "_mm", "_um", "_px", "_rad", "_deg", "_arcsec", "_per_um", "_per_px", "_per_mm",
                "_per_mm_s", "_per_hz")
    for node_type, specs in params.SCHEMA.items():
        for s in specs:
            if s.type in ("float", "float_list"):
                assert s.name.endswith(suffixes) or s.description.startswith("["), f"{node_type}.{s.name}"


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_ros_parameters_are_exactly_the_schema(path):
    """What the launcher gives each node is the schema of its type: nothing undeclared, nothing missing."""
    sc = load_scenario(path)
    for node, node_type in sc.node_types.items():
        p = sc.ros_parameters(node)
        nested = p.pop("camera", None)
        # a kalman estimator: the plant's block (and, gyro-aided, the gyro's); the gyro: the disturbance's; the
        # plant: the roll actuator's, when the scenario has one
        copies = {"optics": "optics_plant", "gyro": "gyro", "disturbance": "disturbance",
                  "roll_actuator": "roll_actuator"}
        for key, of in copies.items():
            block = p.pop(key, None) if key != "roll_actuator" or node_type == "optics_plant" else None
            expected = ((node_type == "estimator" and p["mode"] == "kalman" and (key == "optics" or p["gyro_aided"])
                         and key in ("optics", "gyro")) or (node_type == "gyro" and key == "disturbance")
                        or (node_type == "optics_plant" and key == "roll_actuator" and "roll_actuator" in sc.nodes))
            assert (block is not None) == expected, (node, key)
            if block is not None:
                assert block == {k: v for k, v in sc.nodes[of].items() if k in params.own_table(of)}, (node, key)
        assert set(p) == set(params.spec_table(node_type)), node
        if node_type in ("optics_plant", "estimator"):  # the plant: every camera; the estimator: its inputs
            assert list(nested) == (sc.cameras if node_type == "optics_plant" else sc.nodes[node]["inputs"])
            for cam, block in nested.items():
                assert set(block) == set(params.own_table("fsc_camera")), cam
                assert camera.CameraParams.from_params(cam, block) == camera.CameraParams.from_params(cam, sc.nodes[cam])
        else:
            assert nested is None


@pytest.mark.parametrize("key,value", [("time_mode", "realtime"), ("loop_closed", False), ("seed", 3),
                                       ("dt_s", 0.02), ("cameras", ["fsc1"])])
def test_a_scenario_setting_repeated_in_a_node_block_is_refused(tmp_path, key, value):
    assert key in FROM_SCENARIO_KEYS
    node = "optics_plant" if key == "cameras" else ("fsm_controller" if key == "loop_closed" else "estimator")
    f = tmp_path / "s.yaml"
    f.write_text(f"scenario:\n  extends: {REPO_ROOT}/scenarios/superbit_multi.yaml\n"
                 f"{node}:\n  ros__parameters:\n    {key}: {value!r}\n".replace("'", '"').replace("False", "false"))
    with pytest.raises(ScenarioError, match=f"{node}.ros__parameters.{key}: set it in the scenario block"):
        load_scenario(f)


def test_run_settings_reach_every_node_and_stay_out_of_the_document():
    sc = load_scenario(REPO_ROOT / "scenarios" / "open_loop_roll.yaml").with_overrides(time_mode="realtime")
    assert all(sc.nodes[n]["time_mode"] == "realtime" for n in sc.nodes)
    assert sc.nodes["fsm_controller"]["loop_closed"] is False
    doc = sc.to_document()
    assert doc["scenario"]["time_mode"] == "realtime"
    assert not any(k in FROM_SCENARIO_KEYS for n in sc.nodes for k in doc[n]["ros__parameters"])
