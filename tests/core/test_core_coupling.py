"""k_fit in closed form (core.calibration, core.coupling) against the flight analysis of engine exposures, and
the flight-consistent calibration (a scenario's calibration block) derived from it."""
import math
from pathlib import Path

import numpy as np
import pytest

from fgs_nodes.core import calibration as cal
from fgs_nodes.core.coupling import hold_ages, predict_k_fit
from fgs_nodes.core.engine import run
from fgs_nodes.core.flight_analysis import analyse_cameras
from fgs_nodes.core.scenario import ScenarioError, load_scenario

SCEN = Path(__file__).resolve().parents[2] / "scenarios"
FLIGHT = SCEN / "flight"
ARCSEC = math.pi / 648000.0

# One 60 s exposure: a pendulation mode and the slow mode, amplitudes, frequency and phases inside the ranges
# fgs batch draws from (0.5-2", 0.4-0.6 Hz, 2-6" at 1/300 Hz).
EXPOSURE = {"duration_s": 60.0, "disturbance.roll_amplitudes_arcsec": [1.3, 3.6],
            "disturbance.roll_frequencies_hz": [0.52, 1.0 / 300.0], "disturbance.roll_phases_rad": [2.1, 4.4]}
MULTI = {"estimator.mode": "multi", "fsc1.role": "estimator_input", "fsc2.role": "estimator_input"}

CONFIGS = {
    "fsm off": ("superbit_single_rsc.yaml", {"loop_closed": False}),
    "single, FSC2 active": ("superbit_single_rsc.yaml", {}),
    "single, FSC1 active": ("superbit_single_fsc1_rsc.yaml", {}),
    "single, FSC2 active, uniform": ("superbit_single_rsc.yaml", {"optics_plant.projection": "uniform"}),
    "multi": ("superbit_single_rsc.yaml", MULTI),
    "single, FSC2 active, flight gain": ("flight/superbit_single_rsc_flight.yaml", {}),
}


def _measured(sc):
    r = run(sc)
    return analyse_cameras(r.cameras, {n: sc.nodes[n]["pixel_um"] for n in sc.cameras})["by_fsc"]


@pytest.fixture(scope="module", params=list(CONFIGS))
def exposure(request):
    name, over = CONFIGS[request.param]
    sc = load_scenario(SCEN / name, {**EXPOSURE, **over})
    return request.param, sc, _measured(sc), predict_k_fit(sc)


def test_closed_form_k_fit_within_the_noise_of_the_exposure(exposure):
    """Per configuration, the closed form's k_fit is within 3 standard errors of the fit's own (the camera
    and RSC noise of one 60 s exposure: 0.5-1 % here) for every camera the analysis fits."""
    label, sc, measured, predicted = exposure
    assert set(measured) == set(predicted) and measured
    for cam, m in measured.items():
        p = predicted[cam]
        assert abs(m["k_fit"] - p.k_fit) <= 3 * m["k_fit_stderr"], (label, cam, m["k_fit"], p.k_fit, m["k_fit_stderr"])
        assert 0 < m["k_fit_stderr"] < 0.02 * abs(m["k_fit"])


def test_the_loop_term_is_what_the_static_form_misses(exposure):
    """FSM off, the static closed form is the whole answer (but the dilution); locked on one star the loop holds
    only part of the pendulation (Λ < 1), and the static form (Λ = 1) is off by many standard errors."""
    label, sc, measured, predicted = exposure
    for cam, m in measured.items():
        p = predicted[cam]
        if label == "fsm off":
            assert p.k_fit == pytest.approx(p.k_fit_static * p.dilution, rel=1e-12)
            assert p.k_fit_static == pytest.approx(p.k_fit_fsm_off, rel=1e-12)
        elif label.startswith("single"):
            assert 0.4 < p.lock < 0.95
            assert abs(m["k_fit"] - p.k_fit_static) > 5 * m["k_fit_stderr"]
        else:   # multi-star, equal weights: the FSM nearly still for roll, k_fit near the camera's own lever arm
            assert p.k_fit_static == pytest.approx(p.k_fit_fsm_off, rel=0.03)
            assert m["k_fit"] == pytest.approx(p.k_fit_fsm_off, rel=0.06)


def test_static_closed_form_by_loop_state():
    """k per unit gain: FSM off and multi-star l/(2 f_RSC); locked on one star, uniform projection, l / f_RSC
    = the spec's k_geo ≈ 0.135; exact projection (l/2)(1 + J_p/J_a) / f_RSC."""
    f = cal.rsc_focal_length_mm(3.45, 2.37)
    assert f == pytest.approx(3.45e-3 / (2.37 * ARCSEC), rel=1e-12) and f == pytest.approx(300.0, rel=1e-3)
    r, j_uniform, j_exact = [20.3, -20.3], [254.6, 254.6], [283.27, 225.85]
    assert cal.lever_arm_mm(0, r, j_uniform, None) == 20.3
    assert cal.lever_arm_mm(0, r, j_uniform, [0.0, 1.0]) == pytest.approx(40.6, rel=1e-12)
    assert cal.lever_arm_mm(0, r, j_exact, [0.0, 1.0]) == pytest.approx(20.3 * (1 + 283.27 / 225.85), rel=1e-12)
    assert cal.lever_arm_mm(1, r, j_exact, [1.0, 0.0]) == pytest.approx(-20.3 * (1 + 225.85 / 283.27), rel=1e-12)
    assert cal.lever_arm_mm(0, r, j_exact, [1.0, 1.0]) == pytest.approx(20.3, rel=1e-12)
    assert cal.lever_arm_mm(0, r, j_uniform, [0.0, 1.0], lock=0.5) == pytest.approx(30.45, rel=1e-12)
    assert 40.6 / f == pytest.approx(0.135, abs=0.001)                     # spec §3: k_geo ≈ 0.135
    # the pixel factor: alpha cancels it when it is the true pixel ratio
    assert cal.k_fit_closed_form(2.0, 40.6, f, alpha=3.45 / 4.54, rsc_pixel_um=3.45, fsc_pixel_um=4.54) == \
        pytest.approx(2.0 * 40.6 / f, rel=1e-12)


def test_closed_form_gain_of_the_study_by_loop_state():
    """The literal 58.39 in the closed form: FSM off or multi-star 3.95, locked on one star 7.90 (uniform,
    static); no loop state gives the flight's 3.60 with it."""
    f = cal.rsc_focal_length_mm(3.45, 2.37)
    assert cal.k_fit_closed_form(58.39, 20.3, f) == pytest.approx(3.948, abs=0.001)
    assert cal.k_fit_closed_form(58.39, 40.6, f) == pytest.approx(7.895, abs=0.001)


def test_hold_ages_is_the_age_distribution_of_the_frame_schedule():
    """P(age) sums to 1; a camera without jitter at 20 Hz holds each frame 5 steps (ages 0-4, equally likely);
    the jittered 20 +- 5 Hz camera's mean interval is E[1/f] > 1/20 s (the README's 18.5 Hz mean rate)."""
    p, mean = hold_ages(20.0, 0.0, 0.5, 0.01)
    assert p.sum() == pytest.approx(1.0, abs=1e-9) and mean == pytest.approx(0.05, rel=1e-3)
    assert np.allclose(p[:5], 0.2, atol=0.01) and p[5:].sum() < 0.01
    p, mean = hold_ages(20.0, 5.0, 0.5, 0.01)
    assert p.sum() == pytest.approx(1.0, abs=1e-9) and 1 / mean == pytest.approx(18.5, abs=0.2)


def test_flight_gain_derived_from_the_stated_k_fit_and_geometry():
    """The calibration block's gain is |k_fit|_flight · f_RSC / l (single-star, rigid geometry): 3.60 · 300.26 /
    40.6 = 26.62 (the spec's "≈27×"), computed here from the stated values alone."""
    sc = load_scenario(FLIGHT / "superbit_single_rsc_flight.yaml")
    c = sc.calibration
    assert (c["flight_k_fit"], c["flight_fsc_separation_mm"], c["flight_rsc_pixel_um"],
            c["flight_rsc_arcsec_per_px"], c["flight_loop"]) == (3.60, 40.6, 3.45, 2.37, "single")
    expected = 3.60 * (3.45e-3 / (2.37 * ARCSEC)) / 40.6
    assert sc.nodes["optics_plant"]["empirical_gain"] == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(26.62, abs=0.01)
    assert load_scenario(SCEN / "superbit_single_rsc.yaml").nodes["optics_plant"]["empirical_gain"] == 58.39
    # the closed form with that gain gives the flight's k_fit back in the flight's configuration
    assert cal.k_fit_closed_form(expected, 40.6, cal.rsc_focal_length_mm(3.45, 2.37)) == pytest.approx(3.60, rel=1e-12)
    # other loop states and values by override (paths calibration.<key>)
    assert sc.with_overrides({"calibration.flight_loop": "fsm_off"}).nodes["optics_plant"]["empirical_gain"] == \
        pytest.approx(2 * expected, rel=1e-12)
    assert sc.with_overrides({"calibration.flight_k_fit": 7.2}).nodes["optics_plant"]["empirical_gain"] == \
        pytest.approx(2 * expected, rel=1e-12)
    with pytest.raises(ScenarioError, match=r"calibration\.flight_loop: expected one of"):
        sc.with_overrides({"calibration.flight_loop": "locked"})
    with pytest.raises(ScenarioError, match=r"derived optics_plant\.empirical_gain: expected <= 1000"):
        sc.with_overrides({"calibration.flight_k_fit": 500.0})
    with pytest.raises(ScenarioError, match=r"no block 'calibration'"):
        load_scenario(SCEN / "superbit_single_rsc.yaml", {"calibration.flight_k_fit": 3.6})


@pytest.mark.parametrize("flight, literal", [("superbit_single_rsc_flight.yaml", "superbit_single_rsc.yaml"),
                                             ("superbit_single_fsc1_rsc_flight.yaml", "superbit_single_fsc1_rsc.yaml")])
def test_flight_scenarios_are_their_literal_twins_but_for_the_calibration(flight, literal):
    f, lit = load_scenario(FLIGHT / flight), load_scenario(SCEN / literal)
    df, dl = f.to_document(), lit.to_document()
    assert df.pop("calibration") == f.calibration and "calibration" not in dl and lit.calibration == {}
    for d in (df, dl):
        d["optics_plant"]["ros__parameters"].pop("empirical_gain")
        for k in ("name", "description"):
            d["scenario"].pop(k)
    assert df == dl
    # the resolved document loads back to the same scenario (a bag's /fgs/scenario, fgs batch's exposures)
    again = type(f).to_yaml(load_scenario(FLIGHT / flight).with_overrides({}))
    assert again == f.to_yaml()
