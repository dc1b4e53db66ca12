"""A reference-engine bag of a run with a roll actuator (``write_result``) carries the roll command and the applied
roll (``/fgs/roll/command``, ``/fgs/roll/state``, the actuator's quantised and noisy angle beside its continuous
state), and its evaluation reports the engine's ``roll_actuator`` metrics (``core.roll.roll_metrics``) exactly: the
roll residual (the science field's true roll after the actuator) among them; and σ̄_sci without the roll loop, the
reference engine's run of the same scenario and seed with the ``roll_actuator`` block removed."""
import numpy as np
import pytest

from conftest import REPO_ROOT

from fgs_nodes import topics as T
from fgs_nodes.bag import read_bag, write_result
from fgs_nodes.core.disturbance import ARCSEC_TO_RAD
from fgs_nodes.core.engine import run, sigma_sci_without_roll_loop_arcsec
from fgs_nodes.core.model import roll_boresight_per_image
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.evaluate import bagmetrics
from fgs_nodes.evaluate.report import markdown_report

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along


@pytest.mark.parametrize('name', ['gigabit_derotator', 'gigabit_roll_feedback'])
def test_engine_bag_carries_the_roll_loop_and_evaluates_as_the_engine(tmp_path, name):
    sc = load_scenario(f'{REPO_ROOT}/scenarios/{name}.yaml', duration_s=2.0).with_overrides(
        {'roll_actuator.resolution_rad': 1e-6, 'roll_actuator.noise_rad': 1e-7})
    result = run(sc)
    a = read_bag(write_result(result, tmp_path / 'bag'))
    K = len(result.t_s)
    assert a.topics[T.ROLL_COMMAND] == a.topics[T.ROLL_STATE] == K
    assert (a.roll_state_step == np.arange(K)).all() and (a.roll_command_step == np.arange(K)).all()
    assert (a.roll_state_rad == result.roll_actuator_rad).all()
    assert (a.roll_command_rad == result.roll_command_rad).all()
    assert (a.roll_command_held == ~result.roll_valid).all()
    assert np.abs(result.roll_position_rad - result.roll_actuator_rad).max() > 0   # quantised, noisy: not the state
    np.testing.assert_allclose(a.roll_state_rate_rad_per_s[1:], np.diff(result.roll_actuator_rad) / sc.dt_s,
                               rtol=1e-12, atol=0)
    m = bagmetrics.evaluate(a)[0]
    assert m['roll_actuator'] == result.metrics()['roll_actuator'] and m['roll_actuator']['travel_rad'] > 1e-5
    # the roll residual is the science field's true image roll: the rigid rotation fitted to its stars' truth
    ra = m['roll_actuator']
    assert ra['residual_rms_rad'] == pytest.approx(np.std(_fitted_image_roll_rad(result)), rel=0.05)
    assert ra['residual_rms_rad'] > 1e-5
    assert ra['residual_boresight_rms_arcsec'] == pytest.approx(
        ra['residual_rms_rad'] * abs(roll_boresight_per_image(sc.nodes['optics_plant'])) / ARCSEC_TO_RAD, rel=1e-12)
    # without the roll loop: the engine's run of the same scenario, the roll_actuator block removed; worse
    without = run(sc.without('roll_actuator'))
    assert len(without.roll_actuator_rad) == 0 and without.scenario.seed == sc.seed
    assert m['sigma_sci_without_roll_loop_arcsec'] == without.metrics()['sigma_sci_arcsec'] > m['sigma_sci_arcsec']
    text = markdown_report(m, {}, tmp_path)
    assert (f"σ̄_sci with the roll loop {m['sigma_sci_arcsec']:.4f}″, without the roll loop "
            f"{m['sigma_sci_without_roll_loop_arcsec']:.4f}″ (the reference engine, same scenario and seed, "
            "roll_actuator removed)") in text
    assert f"{ra['residual_rms_rad'] * 1e6:.3f} µrad rms of image roll" in text


def _fitted_image_roll_rad(result):
    """[rad] per step: the rotation of the equal-weight rigid fit (translation + rotation) of the science stars'
    true displacements about their nominal positions."""
    p, d = result.science_mm, result.science_truth_mm
    A = np.zeros((2 * len(p), 3))
    A[0::2, 0] = A[1::2, 1] = 1.0
    A[0::2, 2], A[1::2, 2] = -p[:, 1], p[:, 0]
    return np.linalg.lstsq(A, d.reshape(len(d), -1).T, rcond=None)[0][2]


def test_sigma_sci_without_roll_loop_of_a_partial_bag_is_over_its_recorded_span():
    sc = load_scenario(f'{REPO_ROOT}/scenarios/gigabit_derotator.yaml', duration_s=2.0)
    part = bagmetrics.without_roll_loop(sc, {'recorded_s': 1.0})
    assert part == sigma_sci_without_roll_loop_arcsec(sc.with_overrides(duration_s=1.0))
    assert part != bagmetrics.without_roll_loop(sc, None)
    assert sigma_sci_without_roll_loop_arcsec(sc.without('roll_actuator')) is None
