"""PI controller and first-order FSM (spec §6)."""
import math

import pytest
from numpy.testing import assert_allclose

from fgs_nodes.core.control import ControllerParams, FsmState, PiState, fsm_update, pi_update

P = ControllerParams(1.0e-4, 6.94e-5, 1.0e-4, 1.0e-4, tau_s=0.05, limit_rad=0.1)


@pytest.mark.parametrize("dt", [0.01, 0.001])
def test_fsm_step_response_is_first_order_with_time_constant_tau(dt):
    s = FsmState()
    n = int(round(0.3 / dt))
    for k in range(1, n + 1):
        s = fsm_update(P, s, 1.0, -2.0, dt)
        t = k * dt
        assert s.tip_rad == pytest.approx(1.0 - math.exp(-t / P.tau_s), abs=1e-12)
        assert s.tilt_rad == pytest.approx(-2.0 * (1.0 - math.exp(-t / P.tau_s)), abs=1e-12)
    # 63.2 % at t = tau
    s = FsmState()
    for _ in range(int(round(P.tau_s / dt))):
        s = fsm_update(P, s, 1.0, 0.0, dt)
    assert s.tip_rad == pytest.approx(1 - math.exp(-1), abs=1e-12)


def test_pi_follows_the_spec_sign_convention_and_integrates():
    dt = 0.01
    s = PiState()
    s = pi_update(P, s, True, 2.0, 3.0, dt)
    assert s.tip_rad == pytest.approx(6.94e-5 * 3.0 + 1e-4 * 3.0 * dt)
    assert s.tilt_rad == pytest.approx(-(1e-4 * 2.0 + 1e-4 * 2.0 * dt))
    s = pi_update(P, s, True, 2.0, 3.0, dt)
    assert s.integral_x_mm_s == pytest.approx(2 * 2.0 * dt)
    assert s.tip_rad == pytest.approx(6.94e-5 * 3.0 + 1e-4 * 2 * 3.0 * dt)


def test_pi_holds_on_invalid_estimate():
    s = pi_update(P, PiState(), True, 1.0, 1.0, 0.01)
    assert pi_update(P, s, False, 99.0, 99.0, 0.01) == s


def test_gain_scale_multiplies_all_gains():
    p = ControllerParams.from_params({"kp_x_rad_per_mm": 1e-4, "kp_y_rad_per_mm": 6.94e-5,
                                      "ki_x_rad_per_mm_s": 1e-4, "ki_y_rad_per_mm_s": 1e-4,
                                      "gain_scale": 180 / 610, "tau_s": 0.05, "limit_rad": 0.1})
    assert_allclose([p.kp_x_rad_per_mm, p.kp_y_rad_per_mm, p.ki_x_rad_per_mm_s, p.ki_y_rad_per_mm_s],
                    [1e-4 * 180 / 610, 6.94e-5 * 180 / 610, 1e-4 * 180 / 610, 1e-4 * 180 / 610], rtol=1e-15)


def test_command_is_clipped_to_the_limit():
    p = ControllerParams(1.0, 1.0, 0.0, 0.0, tau_s=0.05, limit_rad=1e-3)
    s = pi_update(p, PiState(), True, 10.0, -10.0, 0.01)
    assert (s.tip_rad, s.tilt_rad) == (-1e-3, -1e-3)


@pytest.mark.parametrize("x,y", [(float("nan"), 0.1), (0.1, float("inf")), (-float("inf"), float("nan"))])
def test_a_non_finite_estimate_holds_the_command(x, y):
    s = pi_update(P, PiState(), True, 0.01, -0.02, 0.01)
    assert pi_update(P, s, True, x, y, 0.01) == s


def test_the_integrator_does_not_wind_up_while_clipped():
    """A large error held for 10 s: the command sits at the limit and the integrator stops growing, so when the
    error reverses the command leaves the limit at the next step (a wound-up integrator would hold it for ~10 s)."""
    p = ControllerParams(1e-3, 1e-3, 1e-3, 1e-3, tau_s=0.05, limit_rad=1e-3)
    s = PiState()
    for _ in range(1000):
        s = pi_update(p, s, True, 5.0, 5.0, 0.01)
    assert (s.tip_rad, s.tilt_rad) == (1e-3, -1e-3)
    assert abs(s.integral_y_mm_s) < 0.05 and abs(s.integral_x_mm_s) < 0.05   # 50 mm s if it had wound up
    s = pi_update(p, s, True, -0.5, -0.5, 0.01)
    assert -1e-3 < s.tip_rad < 1e-3 and -1e-3 < s.tilt_rad < 1e-3


def test_away_from_the_limit_the_arithmetic_is_the_plain_pi():
    s = PiState(0.3, -0.2, 0.0, 0.0)
    out = pi_update(P, s, True, 0.01, -0.02, 0.01)
    iy, ix = -0.2 + -0.02 * 0.01, 0.3 + 0.01 * 0.01
    assert out == PiState(ix, iy, P.kp_y_rad_per_mm * -0.02 + P.ki_y_rad_per_mm_s * iy,
                          -P.kp_x_rad_per_mm * 0.01 - P.ki_x_rad_per_mm_s * ix)
