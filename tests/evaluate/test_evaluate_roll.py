"""A reference-engine bag of a run with a roll actuator (``write_result``) carries the roll command and the applied
roll (``/fgs/roll/command``, ``/fgs/roll/state``, the actuator's quantised and noisy angle beside its continuous
state), and its evaluation reports the engine's ``roll_actuator`` metrics (``core.roll.roll_metrics``) exactly."""
import numpy as np
import pytest

from conftest import REPO_ROOT

from fgs_nodes import topics as T
from fgs_nodes.bag import read_bag, write_result
from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.evaluate import bagmetrics

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle priority beside the realtime tests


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
