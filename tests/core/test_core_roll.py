"""The roll actuator and its PI roll controller (core/roll.py) in the reference engine: a perfect
actuator on a noiseless roll estimate removes the field rotation, the command holds while the roll
estimate is invalid, the actuator's dynamics, and the scenario checks (short GigaBIT rigid runs)."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fgs_nodes.core import engine
from fgs_nodes.core.batch_engine import unsupported
from fgs_nodes.core.disturbance import ARCSEC_TO_RAD
from fgs_nodes.core.metrics import sigma_sci
from fgs_nodes.core.model import roll_boresight_per_image
from fgs_nodes.core.rng import stream
from fgs_nodes.core.roll import STREAM, RollActuator, RollParams, RollPiState, roll_pi_update
from fgs_nodes.core.scenario import ScenarioError, load_scenario

REPO = Path(__file__).resolve().parents[2]
DURATION_S = 10.0
# noiseless, synchronous guide cameras at the plant rate: the rigid fit's roll is exact at every step
NOISELESS = {f"{c}.{k}": v for c in ("fsc1", "fsc2")
             for k, v in (("noise_px", 0.0), ("rate_hz", 100.0), ("rate_sigma_hz", 0.0))}
PERFECT = {"bandwidth_hz": 1e6, "kp_rad_per_rad": 0.0, "ki_rad_per_rad_s": 100.0}   # r_{k+1} = r_c,k; ki = 1/dt


def _scenario(tmp_path, roll=None, overrides=None, base="gigabit_rigid.yaml", duration_s=DURATION_S):
    doc = {"scenario": {"extends": str(REPO / "scenarios" / base), "name": "roll_test"}}
    if roll is not None:
        doc["roll_actuator"] = {"ros__parameters": roll}
    path = tmp_path / f"roll_{len(list(tmp_path.iterdir()))}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return load_scenario(path, overrides or {}, duration_s=duration_s)


def _sigmas(r):
    """σ̄_sci [arcsec] and its translation-only part (the science stars' mean motion: no field rotation)."""
    k = r.plate_scale_arcsec_per_mm
    return sigma_sci(r.science_truth_mm, k), sigma_sci(r.science_truth_mm.mean(axis=1, keepdims=True), k)


@pytest.fixture(scope="module")
def open_roll(tmp_path_factory):
    """The noiseless run without a roll loop (FSM loop closed)."""
    return engine.run(_scenario(tmp_path_factory.mktemp("roll"), None, NOISELESS))


@pytest.mark.parametrize("architecture", ["derotator", "roll_stage"])
def test_perfect_roll_loop_removes_the_field_rotation(tmp_path, open_roll, architecture):
    """σ̄_sci falls to the translation-only residual of the same run: what is left of the rotation is the
    one-step lag of the loop, under 5 % of the rotation without it (measured 2.7 %: 0.0042" of 0.154")."""
    r = engine.run(_scenario(tmp_path, {"architecture": architecture, **PERFECT}, NOISELESS))
    s0, t0 = _sigmas(open_roll)
    s1, t1 = _sigmas(r)
    assert s0 > 0.1 and t0 < 1e-6 * s0, (s0, t0)        # without the loop: nearly all rotation
    assert s1 - t1 < 0.05 * (s0 - t0), (s1, t1, s0)
    assert t1 < 1e-6 * s0
    assert r.roll_valid.all() and np.abs(r.roll_actuator_rad).max() > 1e-4
    # the roll residual (the science field's true roll after the actuator): the one-step lag, under 5 % of the
    # disturbance's image roll (the rigid fit's roll without the loop)
    assert r.metrics()["roll_actuator"]["residual_rms_rad"] < 0.05 * np.std(open_roll.roll_rad)
    # the actuator cancels the image roll: r_{k+1} equals the estimate's image roll at step k (guide stars see
    # the roll stage, so there the estimate is the residual and r is its running sum)
    if architecture == "derotator":
        np.testing.assert_allclose(r.roll_actuator_rad[1:], r.roll_rad[:-1], rtol=0, atol=1e-12)
        assert (r.camera_truth_mm == open_roll.camera_truth_mm).all()    # the guide stars do not see it
    else:
        assert np.abs(r.roll_rad[100:]).max() < 0.05 * np.abs(open_roll.roll_rad[100:]).max()


def test_roll_loop_holds_its_command_while_the_roll_estimate_is_invalid(tmp_path):
    """FSC1 loses its star for 2 s: the rigid fit has one input, no roll (roll_valid false), and the roll
    command and integrator hold; they move again once the star is back."""
    lost = (3.0, 5.0)
    sc = _scenario(tmp_path, {"architecture": "derotator", "ki_rad_per_rad_s": 5.0},
                   {"fsc1.star_lost_intervals_s": list(lost)})
    r = engine.run(sc)
    invalid = ~r.roll_valid
    assert invalid.sum() > 100, invalid.sum()
    k = np.flatnonzero(invalid)
    k0, k1 = k[0], k[-1]
    assert (np.diff(k) == 1).all()                       # one interval
    held = r.roll_command_rad[k0:k1 + 1]
    assert (held == r.roll_command_rad[k0 - 1]).all()    # the command before the interval, held
    assert np.ptp(r.roll_command_rad[k1 + 1:k1 + 50]) > 0  # and free again after it
    assert np.ptp(r.roll_command_rad[k0 - 50:k0]) > 0


def test_roll_pi_update_holds_on_invalid_or_non_finite_estimates():
    p = RollParams("derotator", 10.0, 0.01, 0.0, 0.0, 0.0, 0.5, 2.0)
    s = RollPiState(1e-4, 3e-4)
    assert roll_pi_update(p, s, False, 1e-3, 0.0, 0.01) is s
    assert roll_pi_update(p, s, True, math.nan, 0.0, 0.01) is s
    n = roll_pi_update(p, s, True, 1e-3, 4e-4, 0.01)   # derotator: error = estimate - applied
    assert n.integral_rad_s == pytest.approx(1e-4 + 6e-4 * 0.01)
    assert n.command_rad == pytest.approx(0.5 * 6e-4 + 2.0 * n.integral_rad_s)
    st = RollParams("roll_stage", 10.0, 0.01, 0.0, 0.0, 0.0, 0.5, 2.0)
    assert roll_pi_update(st, s, True, 1e-3, 4e-4, 0.01).integral_rad_s == pytest.approx(1e-4 + 1e-3 * 0.01)
    big = roll_pi_update(p, RollPiState(0.0, 0.0), True, 1.0, 0.0, 0.01)   # clipped to the range, no wind-up
    assert big.command_rad == 0.01 and big.integral_rad_s == 0.0


def test_actuator_first_order_rate_limit_range_resolution_and_noise():
    dt = 0.01
    a = RollActuator(RollParams("derotator", 2.0, 0.01, 0.0, 0.0, 0.0, 0.0, 1.0), stream(1, STREAM))
    x = [a.advance(1e-3, dt).position_rad for _ in range(100)]
    tau = 1.0 / (2 * math.pi * 2.0)
    np.testing.assert_allclose(x, 1e-3 * (1 - np.exp(-dt * np.arange(1, 101) / tau)), rtol=1e-12)
    a = RollActuator(RollParams("derotator", 1e6, 0.002, 0.05, 0.0, 0.0, 0.0, 1.0), stream(1, STREAM))
    x = [a.advance(1.0, dt).position_rad for _ in range(10)]
    np.testing.assert_allclose(np.diff([0.0] + x), [5e-4] * 4 + [0.0] * 6, atol=1e-15)   # rate, then range
    assert x[-1] == 0.002
    a = RollActuator(RollParams("derotator", 1e6, 0.01, 0.0, 1e-4, 0.0, 0.0, 1.0), stream(1, STREAM))
    assert a.advance(3.4e-4, dt).applied_rad == pytest.approx(3e-4, abs=1e-18)
    noisy = [RollActuator(RollParams("derotator", 1e6, 0.01, 0.0, 0.0, 1e-5, 0.0, 1.0), stream(s, STREAM))
             for s in (1, 1, 2)]
    runs = [[n.advance(0.0, dt).applied_rad for _ in range(200)] for n in noisy]
    assert runs[0] == runs[1] != runs[2]                 # the seed's stream
    assert np.std(runs[0]) == pytest.approx(1e-5, rel=0.2)


def test_roll_actuator_scenarios_are_checked_and_the_batch_refuses_them(tmp_path):
    plain = _scenario(tmp_path)
    assert "roll_actuator" not in plain.nodes and unsupported(plain) is None
    sc = _scenario(tmp_path, {"architecture": "roll_stage"})
    assert sc.node_types["roll_actuator"] == "roll_actuator" and unsupported(sc) == "a roll actuator"
    with pytest.raises(ScenarioError, match="roll_stage with estimator mode kalman"):
        _scenario(tmp_path, {"architecture": "roll_stage"}, base="superbit_kalman.yaml")
    with pytest.raises(ScenarioError, match="architecture"):
        _scenario(tmp_path, {"architecture": "gimbal"})


def test_roll_metrics_report_travel_rate_and_the_translation_only_residual(tmp_path):
    r = engine.run(_scenario(tmp_path, {"architecture": "derotator", **PERFECT}, NOISELESS, duration_s=2.0))
    m = r.metrics()["roll_actuator"]
    assert m["architecture"] == "derotator"
    assert m["travel_rad"] == np.abs(r.roll_actuator_rad).max() > 0
    assert m["rate_max_rad_per_s"] == pytest.approx(np.abs(np.diff(r.roll_actuator_rad)).max() / 0.01)
    assert m["sigma_sci_translation_only_arcsec"] == pytest.approx(_sigmas(r)[1])
    assert "roll_actuator" not in engine.run(_scenario(tmp_path, None, duration_s=2.0)).metrics()
    # the roll residual: the boresight roll the science trace takes, δθ_z - r / g, and as image roll
    b = roll_boresight_per_image(r.scenario.nodes["optics_plant"])
    resid = r.attitude_rad[:, 2] - r.roll_actuator_rad * b
    assert m["residual_boresight_rms_arcsec"] == pytest.approx(np.std(resid) / ARCSEC_TO_RAD, rel=1e-12)
    assert m["residual_rms_rad"] == pytest.approx(np.std(resid / b), rel=1e-12)
    assert m["residual_rms_rad"] < 0.05 * np.std(r.attitude_rad[:, 2] / b)


def test_a_scenario_without_a_block():
    sc = load_scenario(REPO / "scenarios" / "gigabit_derotator.yaml", duration_s=2.0)
    w = sc.without("roll_actuator")
    assert "roll_actuator" not in w.nodes and "roll_actuator" not in w.node_types and "roll_actuator" in sc.nodes
    assert w.nodes["estimator"] == sc.nodes["estimator"] and w.seed == sc.seed and w.duration_s == 2.0
    with pytest.raises(ScenarioError, match="no block 'gyro'"):
        sc.without("gyro")
    with pytest.raises(ScenarioError, match="fsc1"):
        sc.without("fsc1")


def test_no_valid_roll_estimate_gives_none_not_nan():
    """A camera whose first frame comes after the run (start_offset_s): the roll estimate is never valid, so its rms
    is None (undefined), and every number in the metrics is finite."""
    from fgs_nodes.core.scenario import load_scenario
    sc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "gigabit_derotator.yaml",
                       {"fsc1.start_offset_s": 290.0}, duration_s=3.0)
    m = engine.run(sc).metrics()
    assert m["roll_actuator"]["estimate_rms_rad"] is None

    def numbers(x):
        if isinstance(x, dict):
            for v in x.values():
                yield from numbers(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                yield from numbers(v)
        elif isinstance(x, float):
            yield x
    assert all(math.isfinite(v) for v in numbers(m))
