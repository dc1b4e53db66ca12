"""Overrides by path (``Scenario.with_overrides``, ``load_scenario``, ``fgs sweep --set``): one resolution and
one check, every bad path or value refused with an error naming the path and what was expected; and the
command line's PATH=VALUE text (``fgs run --set``, ``fgs sweep --set``)."""
import math
from pathlib import Path

import pytest

from fgs_nodes.core.scenario import ScenarioError, get_value, load_scenario, set_value, split_path
from fgs_nodes.core.value_text import parse_override, parse_value

SCEN = Path(__file__).resolve().parents[2] / "scenarios"
BASE = load_scenario(SCEN / "superbit_multi.yaml")


@pytest.mark.parametrize("path,parts", [
    ("estimator.decay_s", ("estimator", "decay_s")),
    ("fsc1.noise_px", ("fsc1", "noise_px")),
    ("scenario.seed", ("scenario", "seed")),
    ("duration_s", ("scenario", "duration_s")),
])
def test_split_path(path, parts):
    assert split_path(path) == parts


@pytest.mark.parametrize("values,read", [
    ({"estimator.decay_s": 0.5}, {"estimator.decay_s": 0.5}),
    ({"estimator.decay_s": 2}, {"estimator.decay_s": 2.0}),                  # an int where a float goes
    ({"duration_s": 30}, {"duration_s": 30.0, "scenario.duration_s": 30.0}),
    ({"scenario.seed": 7}, {"seed": 7}),
    ({"fsc1.noise_px": 0.3, "fsc2.noise_px": 0.05}, {"fsc1.noise_px": 0.3, "fsc2.noise_px": 0.05}),
    ({"fsm_controller.gain_scale": 1.5, "optics_plant.projection": "uniform"},
     {"fsm_controller.gain_scale": 1.5, "optics_plant.projection": "uniform"}),
    ({"estimator.weights": [2, 1]}, {"estimator.weights": [2.0, 1.0]}),
    ({"loop_closed": False}, {"loop_closed": False}),
])
def test_with_overrides_sets_what_it_names_and_nothing_else(values, read):
    sc = BASE.with_overrides(values)
    for path, want in read.items():
        got = sc.value(path)
        assert got == want and type(got) is type(want), (path, got)
    changed = {(n, k) for n in sc.nodes for k in sc.nodes[n] if sc.nodes[n][k] != BASE.nodes[n][k]}
    changed |= {("scenario", k) for k in sc.settings if sc.settings[k] != BASE.settings[k] and k != "extends"}
    named = {split_path(p) for p in values}
    from_scenario = {(n, k) for n in sc.nodes for (b, k) in named if b == "scenario" and k in sc.nodes[n]}
    assert changed == named | from_scenario
    assert BASE.value("estimator.decay_s") == 1.0 and BASE.duration_s == 300.0, "the original is unchanged"


def test_a_scenario_setting_reaches_every_node_that_receives_it():
    sc = BASE.with_overrides({"duration_s": 12.5, "seed": 3})
    assert {p["duration_s"] for p in sc.nodes.values()} == {12.5} and {p["seed"] for p in sc.nodes.values()} == {3}


def test_keywords_paths_and_load_scenario_are_one_path():
    by_path = BASE.with_overrides({"estimator.decay_s": 0.5, "duration_s": 30})
    by_keyword = BASE.with_overrides({"estimator.decay_s": 0.5}, duration_s=30)
    by_loader = load_scenario(SCEN / "superbit_multi.yaml", {"estimator.decay_s": 0.5}, duration_s=30)
    assert by_path.to_yaml() == by_keyword.to_yaml() == by_loader.to_yaml()
    assert BASE.with_overrides({"duration_s": 5}, duration_s=6).duration_s == 6.0, "keywords apply last"


@pytest.mark.parametrize("values,message", [
    ({"estimatr.decay_s": 0.5}, "estimatr.decay_s: no block 'estimatr' in the scenario (blocks: scenario, "
                                "disturbance, optics_plant, fsc1, fsc2, estimator, fsm_controller)"),
    ({"gyro.rate_hz": 200.0}, "gyro.rate_hz: no block 'gyro' in the scenario"),
    ({"estimator.decay": 0.5}, "estimator.decay: not a parameter of block 'estimator' (did you mean decay_s?)"),
    ({"fsc1.colour": 1}, "fsc1.colour: not a parameter of block 'fsc1' (an fsc_camera; known: acquire_frames, "),
    ({"colour": 1}, "colour: not a parameter of the scenario block (known: "),
    ({"estimator.duration_s": 3.0}, "estimator.duration_s: a scenario setting, set once for every node: "
                                    "scenario.duration_s"),
    ({"extends": "other.yaml"}, "extends: not an override"),
    ({"a.b.c": 1}, "'a.b.c': expected a parameter path block.key (estimator.decay_s) or a scenario key"),
    ({"estimator.": 1}, "'estimator.': expected a parameter path"),
    ({"estimator.decay_s": "fast"}, "estimator.decay_s: expected a number, got 'fast'"),
    ({"estimator.decay_s": "0.5"}, "estimator.decay_s: expected a number, got '0.5'"),
    ({"estimator.decay_s": True}, "estimator.decay_s: expected a number, got True"),
    ({"estimator.decay_s": math.nan}, "estimator.decay_s: expected a finite number, got nan"),
    ({"duration_s": math.inf}, "duration_s: expected a finite number, got inf"),
    ({"estimator.weights": [1.0, -math.inf]}, "estimator.weights: expected a finite number, got -inf"),
    ({"estimator.decay_s": -1}, "estimator.decay_s: expected >= 1e-06, got -1.0"),
    ({"seed": 1.5}, "seed: expected an integer, got 1.5"),
    ({"estimator.mode": "best"}, "estimator.mode: expected one of ['single', 'multi', 'rigid', 'kalman'], got 'best'"),
    ({"fsc1.role": 3}, "fsc1.role: expected a string, got 3"),
    ({"estimator.weights": [1.0]}, "estimator.ros__parameters.weights"),        # a rule across keys: the loader's
])
def test_bad_overrides_name_the_path_and_what_was_expected(values, message):
    for apply in (lambda: BASE.with_overrides(values), lambda: load_scenario(SCEN / "superbit_multi.yaml", values)):
        with pytest.raises(ScenarioError) as exc:
            apply()
        assert message in str(exc.value)


def test_bad_overrides_are_not_a_mapping():
    with pytest.raises(ScenarioError, match="expected a mapping of path to value"):
        BASE.with_overrides([("duration_s", 3.0)])


def test_set_and_get_on_a_document():
    doc = BASE.to_document()
    set_value(doc, "fsc2.position_y_mm", -12.0)
    assert get_value(doc, "fsc2.position_y_mm") == -12.0 == doc["fsc2"]["ros__parameters"]["position_y_mm"]
    with pytest.raises(ScenarioError, match=r"^fsc2.position_y_mm: expected a finite number, got nan$"):
        set_value(doc, "fsc2.position_y_mm", math.nan)
    assert get_value(doc, "fsc2.position_y_mm") == -12.0, "a refused value leaves the document as it was"


@pytest.mark.parametrize("text,value", [
    ("7", 7), ("-2", -2), ("0.5", 0.5), ("1e-3", 0.001), (" 2.5 ", 2.5), ("true", True), ("false", False),
    ("uniform", "uniform"), ("[1, 2.5]", [1, 2.5]), ("[fsc1, fsc2]", ["fsc1", "fsc2"]), ("[]", []),
])
def test_parse_value(text, value):
    got = parse_value(text)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("text,message", [
    ("nan", "'nan': expected a finite number"), ("-inf", "'-inf': expected a finite number"),
    (".inf", "'.inf': expected a finite number"), ("[1, .nan]", "'[1, .nan]': expected a finite number"),
    ("[1, 2", "'[1, 2': not a value"),
])
def test_parse_value_refuses(text, message):
    with pytest.raises(ScenarioError) as exc:
        parse_value(text)
    assert message in str(exc.value)


@pytest.mark.parametrize("text,parsed", [
    ("estimator.decay_s=0.5", ("estimator.decay_s", 0.5)),
    ("duration_s = 30", ("duration_s", 30)),
    ("estimator.weights=[2, 1]", ("estimator.weights", [2, 1])),
    ("optics_plant.projection=uniform", ("optics_plant.projection", "uniform")),
])
def test_parse_override(text, parsed):
    assert parse_override(text) == parsed
    assert BASE.with_overrides(dict([parse_override(text)])).value(parsed[0]) == parsed[1]


@pytest.mark.parametrize("text,message", [
    ("estimator.decay_s", "'estimator.decay_s': expected PATH=VALUE (e.g. estimator.decay_s=0.5)"),
    ("estimator..decay_s=1", "'estimator..decay_s': expected a parameter path"),
    ("=1", "'': expected a parameter path"),
    ("estimator.decay_s=inf", "'inf': expected a finite number"),
])
def test_parse_override_refuses(text, message):
    with pytest.raises(ScenarioError) as exc:
        parse_override(text)
    assert message in str(exc.value)
