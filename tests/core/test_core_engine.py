"""Reference engine: open loop (spec §8.1), the SuperBIT study row (§8.2), GigaBIT (§8.3)."""
from pathlib import Path

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SCEN = REPO_ROOT / "scenarios"
REF = yaml.safe_load((SCEN / "study_reference.yaml").read_text())["superbit"]


class _Metrics:
    """``study[geom, mode, proj]``: the metrics of that study run (tests/conftest.py: run once a session)."""

    def __init__(self, runs):
        self._runs = runs

    def __getitem__(self, key):
        return self._runs[key].extra["metrics"]


@pytest.fixture(scope="module")
def study(study_runs):
    """The study's runs: superbit, gigabit, gigabit_imx811_field x single, multi x exact, uniform (300 s each)."""
    return _Metrics(study_runs)


def test_open_loop_roll_fsc_x_equal_and_opposite_y_negligible():
    r = run(load_scenario(SCEN / "open_loop_roll.yaml"))
    x = r.camera_truth_mm[:, :, 0]
    y = r.camera_truth_mm[:, :, 1]
    assert np.corrcoef(x[:, 0], x[:, 1])[0, 1] < -0.99
    assert np.all(np.std(y, axis=0) < 1e-3 * np.std(x, axis=0))
    # the recorded (noise-free) centroids say the same at their own frame times
    c1, c2 = r.cameras["fsc1"], r.cameras["fsc2"]
    common = np.intersect1d(c1.step, c2.step)
    assert len(common) > 100
    x1 = c1.x_mm[np.isin(c1.step, common)]
    x2 = c2.x_mm[np.isin(c2.step, common)]
    assert np.corrcoef(x1, x2)[0, 1] < -0.99
    # spec §3 sanity value: each SuperBIT FSC moves ≈0.63" rms, FSM off
    m = r.metrics()
    for cam in ("fsc1", "fsc2"):
        assert m["fsc_rms"][cam]["x_arcsec"] == pytest.approx(0.63, abs=0.01)
    assert_allclose(r.fsm_rad, 0.0, atol=0)


def test_superbit_reproduces_the_study_row_with_the_uniform_projection(study):
    single = study["superbit", "single", "uniform"]["sigma_sci_arcsec"]
    multi = study["superbit", "multi", "uniform"]["sigma_sci_arcsec"]
    reduction = 100 * (1 - multi / single)
    assert single == pytest.approx(REF["single_arcsec"], rel=0.05)
    assert multi == pytest.approx(REF["multi_arcsec"], rel=0.05)
    assert reduction == pytest.approx(REF["reduction_pct"], abs=2.0)


def test_exact_projection_raises_single_star_about_13_percent_and_leaves_multi(study):
    """Spec §3: with the field-dependent projection single-star σ̄_sci came out ≈13 % above
    the uniform model, multi-star unchanged."""
    s_ratio = study["superbit", "single", "exact"]["sigma_sci_arcsec"] / study["superbit", "single", "uniform"]["sigma_sci_arcsec"]
    m_ratio = study["superbit", "multi", "exact"]["sigma_sci_arcsec"] / study["superbit", "multi", "uniform"]["sigma_sci_arcsec"]
    assert 1.08 < s_ratio < 1.18
    assert m_ratio == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("proj", ["uniform", "exact"])
def test_gigabit_multi_star_equals_superbit_s_at_superbit_s_science_positions(study, proj):
    """The study's reading (spec §2): with the science stars at SuperBIT's positions in mm, multi-star σ̄_sci
    is SuperBIT's within 2 % (the FSM barely moves; only the star positions and the roll matter), as in the
    study's table; over the IMX811's field it is not (the stars are farther from the rotation centre)."""
    sb, gb, field = (study[g, "multi", proj]["sigma_sci_arcsec"] for g in ("superbit", "gigabit", "gigabit_imx811_field"))
    assert gb == pytest.approx(sb, rel=0.02)
    assert field > 1.3 * gb


@pytest.mark.parametrize("proj", ["exact", "uniform"])
@pytest.mark.parametrize("gigabit", ["gigabit", "gigabit_imx811_field"])
def test_gigabit_reduction_grows_with_focal_plane_size(study, proj, gigabit):
    red = {g: 1 - study[g, "multi", proj]["sigma_sci_arcsec"] / study[g, "single", proj]["sigma_sci_arcsec"]
           for g in ("superbit", gigabit)}
    red["gigabit"] = red[gigabit]
    assert red["gigabit"] > red["superbit"] + 0.2


def test_single_star_pins_the_active_camera(study):
    m = study["superbit", "single", "exact"]
    assert m["fsc_rms"]["fsc2"]["total_arcsec"] < 0.15 * m["fsc_rms"]["fsc1"]["total_arcsec"]
    # the rotation centre moves to the active FSC (y = -20.3 mm); multi-star brings it back near the boresight
    assert m["rotation_centre_mm"][1] == pytest.approx(-20.3, abs=1.0)
    assert abs(study["superbit", "multi", "exact"]["rotation_centre_mm"][1]) < 1.0


def test_same_seed_same_run_other_seed_differs():
    s = load_scenario(SCEN / "superbit_multi.yaml", duration_s=20.0)
    a, b = run(s), run(s)
    c = run(s.with_overrides(seed=s.seed + 1))
    for name in ("fsm_rad", "command_rad", "estimate_mm", "science_truth_mm"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.command_rad, c.command_rad)


def test_camera_rates_are_near_nominal(study):
    rates = study["superbit", "multi", "exact"]["camera_rates"]
    # mean of 1/f with f ~ N(8, 2²) and N(20, 5²) is ~7% above 1/f̄: rates come out a little low
    assert rates["fsc1"]["mean_rate_hz"] == pytest.approx(7.5, rel=0.06)
    assert rates["fsc2"]["mean_rate_hz"] == pytest.approx(18.7, rel=0.06)


def test_roll_star_camera_reports_roll_not_focal_plane_motion():
    s = load_scenario(SCEN / "superbit_single_rsc.yaml", duration_s=60.0)
    r = run(s)
    m = r.metrics()
    (name,) = [c for c in s.cameras if s.nodes[c]["role"] == "roll_sensor"]
    assert name not in m["fsc_rms"]
    roll_rms_arcsec = np.std(r.attitude_rad[:, 2]) * 180 / np.pi * 3600
    # the truth channel is roll itself, seen as translation at rsc_arcsec_per_px
    assert m["rsc_rms"][name]["roll_arcsec"] == pytest.approx(roll_rms_arcsec, rel=1e-9)


@pytest.fixture(scope="module")
def star_loss():
    """The shipped star-loss scenarios, 16 s: FSC1 lost 4-7 s (no frames), FSC2 lost 10-12 s (invalid)."""
    return {m: run(load_scenario(SCEN / f"superbit_{m}_star_loss.yaml", duration_s=16.0)) for m in ("multi", "single")}


def _span(r, a, b):
    return (r.t_s >= a) & (r.t_s < b)


def test_multi_star_falls_back_to_the_camera_that_still_has_its_star(star_loss):
    r = star_loss["multi"]
    w1, w2 = r.weights[:, 0], r.weights[:, 1]
    assert r.estimate_valid.all(), "multi-star always had a camera"
    # FSC1 without frames: its weight decays with age, and it is dropped max_age_s (2.5 s) after its last frame
    last1 = r.cameras["fsc1"].stamp_s[r.cameras["fsc1"].stamp_s < 4.0].max()
    assert (w1[_span(r, last1 + 2.5 + 0.011, 7.0)] == 0).all() and (w1[_span(r, 3.0, 4.0)] > 0.2).all()
    assert not ((r.cameras["fsc1"].stamp_s >= 4.0) & (r.cameras["fsc1"].stamp_s < 7.0)).any()
    # FSC2's invalid frames: dropped at its first invalid frame, FSC1 carries the estimate alone
    first_bad = r.cameras["fsc2"].stamp_s[~r.cameras["fsc2"].valid].min()
    assert 10.0 <= first_bad < 10.2
    assert (w2[_span(r, first_bad + 0.011, 12.0)] == 0).all() and (w1[_span(r, first_bad + 0.011, 12.0)] == 1).all()
    # both back: fused again
    for a, b in ((8.0, 9.5), (13.0, 16.0)):
        assert (w1[_span(r, a, b)] > 0.05).all() and (w2[_span(r, a, b)] > 0.05).all()


def test_single_star_holds_its_command_while_its_camera_has_no_star_and_recovers(star_loss):
    r = star_loss["single"]
    fr = r.cameras["fsc2"]
    first_bad, last_bad = fr.stamp_s[~fr.valid].min(), fr.stamp_s[~fr.valid].max()
    held = _span(r, first_bad, last_bad + 0.001)
    assert not r.estimate_valid[held].any()
    assert (r.command_rad[held] == r.command_rad[held][0]).all(), "the command must hold, not integrate stale error"
    assert (r.integral_mm_s[held] == r.integral_mm_s[held][0]).all()
    assert r.estimate_valid[_span(r, 12.2, 16.0)].all()
    assert r.command_rad[_span(r, 12.2, 16.0)].std(axis=0).max() > 0, "the loop runs again"
    # FSC1 is passive in single-star: its loss changes nothing before FSC2's
    plain = run(load_scenario(SCEN / "superbit_single.yaml", duration_s=16.0))
    before = _span(r, 0.0, first_bad)
    assert_allclose(r.command_rad[before], plain.command_rad[before], rtol=0, atol=0)
