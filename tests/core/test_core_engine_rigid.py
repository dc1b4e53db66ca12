"""Reference engine with N guide cameras and the rigid-body estimator (issue 12): the 3- and 4-camera
GigaBIT scenarios run end to end; rigid equals multi on the symmetric SuperBIT layout and beats it on
the one-sided GigaBIT layout (300 s, seed 1, both projections: about 1 s per run)."""
import numpy as np
import pytest

MODES = ("single", "multi", "rigid")


@pytest.fixture(scope="module")
def results(study_runs):
    """``results[geom, mode, proj]``: superbit, gigabit, gigabit_4cam, gigabit_asym x single, multi, rigid x exact,
    uniform, each run when first used (tests/conftest.py: once a session, shared with test_core_engine.py)."""
    return study_runs


def _sigma(results, geom, mode, proj):
    return results[geom, mode, proj].extra["metrics"]["sigma_sci_arcsec"]


@pytest.mark.parametrize("geom,n", [("gigabit_4cam", 4), ("gigabit_asym", 3)])
@pytest.mark.parametrize("mode", MODES)
def test_n_camera_scenarios_run_end_to_end(results, geom, n, mode):
    r = results[geom, mode, "exact"]
    assert len(r.scenario.cameras) == n and r.camera_truth_mm.shape[1] == n
    assert r.weights.shape == (len(r.t_s), n) and r.estimate_valid.all()
    rates = r.extra["metrics"]["camera_rates"]
    for name in r.scenario.cameras:
        nominal = r.scenario.nodes[name]["rate_hz"]
        assert rates[name]["mean_rate_hz"] == pytest.approx(nominal, rel=0.1), name  # 1/mean(1/f) < f̄
    if mode == "single":
        if geom == "gigabit_4cam":  # FSC2 where gigabit has it drives the loop alone: the same science motion
            assert (r.science_truth_mm == results["gigabit", "single", "exact"].science_truth_mm).all()
    else:
        assert (r.weights[:, :] > 0).all(axis=1).mean() > 0.99  # every camera carries weight


@pytest.mark.parametrize("proj", ["exact", "uniform"])
def test_rigid_equals_multi_on_the_symmetric_superbit_layout(results, proj):
    """Both put the centre of rotation at the boresight (multi: the weighted mean of FSC1 and FSC2, off it
    only as far as their age weights differ), so σ̄_sci agrees within 2 % (measured: 0.2 % exact, 0.04 % uniform)."""
    multi, rigid = _sigma(results, "superbit", "multi", proj), _sigma(results, "superbit", "rigid", proj)
    assert abs(rigid - multi) <= 0.02 * multi, (rigid, multi)


@pytest.mark.parametrize("proj", ["exact", "uniform"])
def test_rigid_beats_multi_on_the_one_sided_gigabit_layout(results, proj):
    """Three cameras on +y: multi's centre of rotation sits near their mean position, about 60 mm from the
    science field; rigid's at the science field's centre, so σ̄_sci falls to GigaBIT's symmetric-layout
    value (measured, exact: multi 1.72", rigid 0.549")."""
    multi, rigid = _sigma(results, "gigabit_asym", "multi", proj), _sigma(results, "gigabit_asym", "rigid", proj)
    assert rigid < 0.5 * multi, (rigid, multi)
    sym = _sigma(results, "gigabit", "rigid", proj)
    assert rigid == pytest.approx(sym, rel=0.02)
    cm = results["gigabit_asym", "multi", proj].extra["metrics"]["rotation_centre_mm"]
    cr = results["gigabit_asym", "rigid", proj].extra["metrics"]["rotation_centre_mm"]
    assert 50.0 < cm[1] < 61.0 and np.hypot(*cr) < 0.5, (cm, cr)


@pytest.mark.parametrize("geom", ["superbit", "gigabit", "gigabit_4cam", "gigabit_asym"])
def test_rigid_puts_the_centre_of_rotation_at_the_science_field_and_reports_roll(results, geom):
    r = results[geom, "rigid", "exact"]
    assert np.hypot(*r.extra["metrics"]["rotation_centre_mm"]) < 0.5
    assert r.roll_valid.all() and r.roll_rad.shape == r.t_s.shape
    # the image roll the fit sees follows the disturbance's boresight roll, through the empirical gain
    # (58.39) and the fold's reflection (sign): a linear fit over the run
    k = np.polyfit(r.attitude_rad[:, 2], r.roll_rad, 1)[0]
    gain = r.scenario.nodes["optics_plant"]["empirical_gain"]
    assert k == pytest.approx(-gain, rel=0.01)
    for mode in ("single", "multi"):
        m = results[geom, mode, "exact"]
        assert not m.roll_valid.any() and (m.roll_rad == 0.0).all()
