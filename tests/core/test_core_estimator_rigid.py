"""Rigid-body estimator (issue 12): the weighted least-squares fit of translation and roll, from hand
derivations, and how ``estimate_rigid`` uses it (the multi-star weights, the correction point, fewer
than two cameras)."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fgs_nodes.core import estimator as est

# Hand-derived case. Cameras at p1 = (0, 20), p2 = (0, -20), p3 = (30, 0) mm; the image moves by
# T = (0.010, -0.020) mm plus a roll ω = 1e-4 rad about the boresight: d(p) = T + ω (-p_y, p_x), so
#   d1 = (0.010 - 20e-4, -0.020 + 0)     = (0.008, -0.020)
#   d2 = (0.010 + 20e-4, -0.020 + 0)     = (0.012, -0.020)
#   d3 = (0.010 - 0,     -0.020 + 30e-4) = (0.010, -0.017)
# and at the point c = (5, -3) mm: d(c) = T + ω (3, 5) = (0.0103, -0.0195).
P3 = ((0.0, 20.0), (0.0, -20.0), (30.0, 0.0))
D3 = ((0.008, -0.020), (0.012, -0.020), (0.010, -0.017))
T_MM, OMEGA = (0.010, -0.020), 1e-4
ATOL_MM = 1e-15   # [mm] noise-free data: exact to rounding (values ~1e-2 mm, double precision ~1e-18)
RTOL = 1e-10      # [-] roll: ω ~ 1e-4 from differences of ~1e-3 mm over ~10 mm


def _params(mode, inputs, positions, weights=None, cx=0.0, cy=0.0, decay_s=1.0, max_age_s=2.5):
    return est.EstimatorParams(mode, tuple(inputs), inputs[-1], tuple(weights or [1.0] * len(inputs)),
                               decay_s=decay_s, max_age_s=max_age_s, correction_x_mm=cx, correction_y_mm=cy,
                               positions_mm=tuple(positions))


def _held(p, centroids, stamps, valid=None):
    s = est.initial_state(p)
    for i, (name, (x, y), t) in enumerate(zip(p.inputs, centroids, stamps)):
        if t is not None:
            s = est.hold(p, s, name, x, y, t, True if valid is None else valid[i])
    return s


@pytest.mark.parametrize("weights", [(1.0, 1.0, 1.0), (1.0, 2.0, 0.5), (0.3, 0.01, 5.0)])
def test_fit_recovers_a_known_translation_and_roll_exactly(weights):
    f = est.rigid_fit(P3, D3, weights)
    assert f.roll_valid
    assert_allclose(f.roll_rad, OMEGA, rtol=RTOL, atol=0)
    assert_allclose((f.tx_mm, f.ty_mm), T_MM, rtol=0, atol=ATOL_MM)
    assert_allclose(f.at(5.0, -3.0), (0.0103, -0.0195), rtol=0, atol=ATOL_MM)
    assert_allclose(f.at(*P3[2]), D3[2], rtol=0, atol=ATOL_MM)


def test_two_cameras_roll_is_the_baseline_difference_whatever_the_weights():
    """Two points: ω = (J Δp)·Δd / |Δp|², here Δp = p1 - p2 = (0, 40), J Δp = (-40, 0), Δd = (-0.004, 0):
    ω = 0.16 / 1600 = 1e-4 rad; T from the weighted means."""
    for w in ((1.0, 1.0), (1.0, 3.0)):
        f = est.rigid_fit(P3[:2], D3[:2], w)
        assert f.roll_valid
        assert_allclose(f.roll_rad, OMEGA, rtol=RTOL, atol=0)
        assert_allclose((f.tx_mm, f.ty_mm), T_MM, rtol=0, atol=ATOL_MM)


def test_fit_is_the_weighted_least_squares_solution():
    """Inconsistent data (no rigid motion fits): on the y axis, a y difference cannot be a roll, so by hand
    ω = 0 and T = the weighted mean, T_y = (3 * 0.001 + 1 * (-0.001)) / 4 = 0.0005 mm; and for random data the
    normal-equation solution equals numpy's weighted least squares."""
    f = est.rigid_fit(P3[:2], ((0.0, 0.001), (0.0, -0.001)), (3.0, 1.0))
    assert_allclose((f.tx_mm, f.ty_mm, f.roll_rad), (0.0, 0.0005, 0.0), rtol=0, atol=ATOL_MM)
    rng = np.random.default_rng(7)
    p = rng.uniform(-80, 80, (5, 2))
    d = rng.normal(0, 0.01, (5, 2))
    w = rng.uniform(0.1, 2.0, 5)
    # rows: x_i = T_x - ω p_y,i ; y_i = T_y + ω p_x,i
    a = np.zeros((10, 3))
    a[0::2, 0], a[0::2, 2] = 1.0, -p[:, 1]
    a[1::2, 1], a[1::2, 2] = 1.0, p[:, 0]
    sw = np.sqrt(np.repeat(w, 2))
    ref = np.linalg.lstsq(a * sw[:, None], d.reshape(-1) * sw, rcond=None)[0]
    f = est.rigid_fit([tuple(x) for x in p], [tuple(x) for x in d], list(w))
    assert_allclose((f.tx_mm, f.ty_mm, f.roll_rad), ref, rtol=1e-9, atol=1e-15)


def test_one_point_or_one_position_is_translation_only():
    for pos, disp, w in [((P3[0],), (D3[0],), (1.0,)),
                         (P3, D3, (0.0, 2.0, 0.0)),                              # only p2 weighs
                         (((5.0, 5.0),) * 2, ((0.001, 0.0), (0.003, 0.0)), (1.0, 1.0))]:  # one position
        f = est.rigid_fit(pos, disp, w)
        m = sum(wi * np.asarray(di) for wi, di in zip(w, disp)) / sum(w)
        assert not f.roll_valid and f.roll_rad == 0.0
        assert_allclose((f.tx_mm, f.ty_mm), m, rtol=0, atol=ATOL_MM)
        assert_allclose(f.at(0.0, 0.0), m, rtol=0, atol=ATOL_MM)
    with pytest.raises(ValueError, match="sum to zero"):
        est.rigid_fit(P3, D3, (0.0, 0.0, 0.0))


def test_rigid_outputs_the_error_at_the_correction_point_with_the_multi_star_weights():
    inputs = ("fsc1", "fsc2", "fsc3")
    rigid = _params("rigid", inputs, P3, weights=(1.0, 2.0, 0.5), cx=5.0, cy=-3.0, decay_s=0.5)
    multi = _params("multi", inputs, P3, weights=(1.0, 2.0, 0.5), decay_s=0.5)
    t = 10.0
    s = _held(rigid, D3, (t - 0.1, t - 0.4, t))
    e, m = est.estimate(rigid, s, t), est.estimate(multi, s, t)
    assert e.valid and e.roll_valid
    assert e.weights == m.weights and e.ages_s == m.ages_s      # the same age weights, exp(-τ/τ_d)
    w = np.array([1.0 * math.exp(-0.1 / 0.5), 2.0 * math.exp(-0.4 / 0.5), 0.5])
    assert_allclose(e.weights, w / w.sum(), rtol=1e-12)
    assert_allclose((e.x_mm, e.y_mm), (0.0103, -0.0195), rtol=0, atol=ATOL_MM)
    assert_allclose(e.roll_rad, OMEGA, rtol=RTOL)
    assert not m.roll_valid and m.roll_rad == 0.0                # multi estimates no roll


def test_rigid_equals_multi_at_the_weighted_mean_of_the_cameras():
    """At c = p̄ the fitted displacement is d̄, the multi-star estimate, whatever the roll."""
    inputs = ("fsc1", "fsc2")
    pos = ((0.0, 20.3), (0.0, -20.3))
    s = _held(_params("multi", inputs, pos), ((0.004, -0.001), (-0.002, 0.003)), (1.0, 1.0))
    m = est.estimate(_params("multi", inputs, pos), s, 1.0)
    r = est.estimate(_params("rigid", inputs, pos), s, 1.0)
    assert r.roll_valid
    assert_allclose((r.x_mm, r.y_mm), (m.x_mm, m.y_mm), rtol=0, atol=ATOL_MM)


def test_rigid_degrades_to_the_one_camera_left_and_then_to_no_estimate():
    inputs = ("fsc1", "fsc2", "fsc3")
    p = _params("rigid", inputs, P3, cx=5.0, cy=-3.0)
    one = est.estimate(p, _held(p, D3, (None, 0.0, None)), 0.1)           # only fsc2 has a frame
    assert one.valid and not one.roll_valid and one.roll_rad == 0.0
    assert (one.x_mm, one.y_mm) == D3[1] and one.weights == (0.0, 1.0, 0.0)
    lost = est.estimate(p, _held(p, D3, (0.0, 0.0, 0.0), valid=(False, True, False)), 0.0)
    assert lost.valid and not lost.roll_valid and (lost.x_mm, lost.y_mm) == D3[1]
    stale = est.estimate(p, _held(p, D3, (0.0, 0.0, 2.0)), 3.0)            # two older than max_age_s
    assert stale.valid and not stale.roll_valid and (stale.x_mm, stale.y_mm) == D3[2]
    none = est.estimate(p, est.initial_state(p), 0.0)
    assert not none.valid and not none.roll_valid and none.weights == (0.0, 0.0, 0.0)


def test_rigid_needs_the_camera_positions():
    with pytest.raises(ValueError, match="positions"):
        _params("rigid", ("fsc1", "fsc2"), ())
    with pytest.raises(ValueError, match="one per input"):
        _params("multi", ("fsc1", "fsc2"), P3)


def test_a_rigid_estimator_refuses_a_roll_sensor_input():
    from pathlib import Path

    from fgs_nodes.core.scenario import ScenarioError, from_document, load_scenario
    doc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "superbit_single_rsc.yaml").to_document()
    doc["estimator"]["ros__parameters"].update(mode="rigid", inputs=["fsc1", "fsc2", "rsc"], weights=[1.0] * 3)
    with pytest.raises(ScenarioError, match="inputs: rsc is a roll_sensor"):
        from_document(doc)
    doc["estimator"]["ros__parameters"].update(inputs=["fsc1", "fsc2"], weights=[1.0] * 2)
    p = est.EstimatorParams.from_params(from_document(doc).nodes["estimator"],
                                        {"fsc1": doc["fsc1"]["ros__parameters"], "fsc2": doc["fsc2"]["ros__parameters"]})
    assert p.positions_mm == ((0.0, 20.3), (0.0, -20.3))


@pytest.mark.parametrize("mode,inputs,active,fragment", [
    ("multi", ["fsc1", "fsc2", "rsc"], "fsc2", "inputs: rsc is a roll_sensor, not on the focal plane: mode multi"),
    ("single", ["fsc1", "fsc2", "rsc"], "rsc", "active_camera: rsc is a roll_sensor"),
])
def test_single_and_multi_refuse_to_guide_on_a_roll_sensor(mode, inputs, active, fragment):
    """A roll sensor reads the boresight roll, not a guide star's focal-plane displacement: multi-star would fuse
    it with the stars, single-star would steer on it. Both are refused naming the key; as a passive input of
    single-star it is only observed, which stays allowed."""
    from pathlib import Path

    from fgs_nodes.core.scenario import ScenarioError, from_document, load_scenario
    doc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "superbit_single_rsc.yaml").to_document()
    doc["estimator"]["ros__parameters"].update(mode=mode, inputs=inputs, weights=[1.0] * len(inputs),
                                               active_camera=active)
    with pytest.raises(ScenarioError, match=fragment):
        from_document(doc)
    doc["estimator"]["ros__parameters"].update(mode="single", active_camera="fsc2")
    assert from_document(doc).nodes["estimator"]["inputs"] == inputs
