"""The photometric camera model (issue 16, core/photometry.py): signal, SNR (the CCD equation), the
centroid noise (closed-form Cramér-Rao bound, against the exact pixel sum), saturation and the ROI
frame rate, each against values worked by hand here; the camera core with ``noise_model:
photometric``; the engine on the photometric scenarios."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from camera_frames import frames

from fgs_nodes.core import camera as cam
from fgs_nodes.core import photometry as P
from fgs_nodes.core.engine import run
from fgs_nodes.core.model import camera_params, kalman_filter
from fgs_nodes.core.scenario import ScenarioError, from_document, load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
ARCSEC_PER_RAD = 206264.80624709636


def test_area_flux_electrons_sky_and_airy_width_by_hand():
    # A = pi D^2 (1 - eps^2) / 4 = pi * 0.25 * 0.91 / 4 = 0.7853982 * 0.2275 = 0.1786781
    assert P.collecting_area_m2(0.5, 0.3) == pytest.approx(math.pi * 0.25 * 0.91 / 4, rel=1e-15)
    assert P.collecting_area_m2(0.5, 0.3) == pytest.approx(0.1786781, abs=1e-7)
    # Pogson: F = 3e10 * 10^(-0.4 * 10) = 3e6; with a colour term +0.5: 3e10 * 10^(-4.2) = 1.892872e6
    assert P.photon_flux_per_s_m2(10.0, 3e10) == pytest.approx(3e6, rel=1e-14)
    assert P.photon_flux_per_s_m2(10.0, 3e10, 0.5) == pytest.approx(1.892872e6, rel=1e-6)
    # N = F A tau eta t = 3e6 * 0.1786781 * 0.5 * 0.6 * 0.04 = 6432.41 e-
    assert P.electrons(3e6, 0.1786781, 0.5, 0.6, 0.04) == pytest.approx(3e6 * 0.1786781 * 0.5 * 0.6 * 0.04, rel=1e-15)
    assert P.electrons(3e6, 0.1786781, 0.5, 0.6, 0.04) == pytest.approx(6432.4116, rel=1e-7)
    # sky: 3e10 * 10^(-0.4 * 21.5) = 75.3566 photons/(s m^2 arcsec^2); * A tau eta = 4.03937 e-/(s arcsec^2);
    # * (0.17 arcsec)^2 = 0.116738 e-/(s px); * 0.04 s = 0.0046695 e-/px
    sky = P.sky_electrons_per_px(21.5, 3e10, 0.1786781, 0.5, 0.6, 0.17, 0.04)
    assert sky == pytest.approx(3e10 * 10 ** -8.6 * 0.1786781 * 0.3 * 0.17 ** 2 * 0.04, rel=1e-14)
    assert sky == pytest.approx(0.0046695, rel=1e-4)
    # Airy, best-fit Gaussian: 0.42 * 600e-9 m / 0.5 m = 5.04e-7 rad = 0.103957 arcsec
    assert P.airy_sigma_arcsec(600.0, 0.5) == pytest.approx(5.04e-7 * ARCSEC_PER_RAD, rel=1e-12)
    assert P.airy_sigma_arcsec(600.0, 0.5) == pytest.approx(0.103957, abs=1e-6)


def test_snr_is_the_ccd_equation():
    # N = 10000, n_pix = 20, S = 5, D = 1, R = 3: 10000 / sqrt(10000 + 20 * (5 + 1 + 9)) = 10000 / sqrt(10300)
    assert P.snr_ccd(10000.0, 20.0, 5.0, 1.0, 3.0) == pytest.approx(10000 / math.sqrt(10300), rel=1e-15)
    assert P.snr_ccd(10000.0, 20.0, 5.0, 1.0, 3.0) == pytest.approx(98.5329, abs=1e-4)
    # no sky, dark or read noise: the photon-noise limit sqrt(N)
    assert P.snr_ccd(2500.0, 50.0, 0.0, 0.0, 0.0) == pytest.approx(50.0, rel=1e-15)


def test_centroid_noise_by_hand():
    # N = 10000 e-, s = 1 px, b^2 = 15 e-^2/px: s_a^2 = 1 + 1/12 = 1.0833333
    # photon term  s_a^2 / N           = 1.0833333e-4
    # background   8 pi s_a^4 b^2 / N^2 = 25.132741 * 1.1736111 * 15 / 1e8 = 4.424410e-6
    # sigma = sqrt(1.1275774e-4) = 0.01061874 px
    sa2 = 1.0 + 1.0 / 12.0
    expected = math.sqrt(sa2 / 1e4 + 8 * math.pi * sa2 ** 2 * 15.0 / 1e8)
    assert P.centroid_sigma_px(1e4, 1.0, 15.0) == pytest.approx(expected, rel=1e-15)
    assert P.centroid_sigma_px(1e4, 1.0, 15.0) == pytest.approx(0.01061874, abs=1e-8)
    # photon-noise limit: sigma = s_a / sqrt(N) = sqrt(4.0833333) / 100 = 0.0202073 (s = 2 px, no background)
    assert P.centroid_sigma_px(1e4, 2.0, 0.0) == pytest.approx(math.sqrt(4 + 1 / 12) / 100, rel=1e-15)
    # a star of almost no electrons (a flux event's factor of 1e-232): N^2 underflows to 0; sigma is infinite,
    # not a ZeroDivisionError (found by tests/core/test_core_scenario_fuzz.py)
    assert P.centroid_sigma_px(1e-200, 1.0, 15.0) == math.inf
    assert P.centroid_sigma_px(1e-100, 1.0, 15.0) == pytest.approx(
        math.sqrt(sa2 / 1e-100 + 8 * math.pi * sa2 ** 2 * 15.0 / 1e-200), rel=1e-15)


@pytest.mark.parametrize("s_px", [3.0, 5.0])
def test_the_closed_form_meets_the_exact_bound_in_its_two_limits(s_px):
    # photon-noise limit (no background): the exact pixel sum gives s_a^2 / N
    n = 1e4
    assert P.centroid_crb_px(n, s_px, 0.0) == pytest.approx(P.centroid_sigma_px(n, s_px, 0.0), rel=1e-3)
    assert P.centroid_crb_px(n, s_px, 0.0) == pytest.approx(s_px / 100, rel=5e-3)          # s / sqrt(N)
    # background-dominated (N = 100 e-, b^2 = 1e6 e-^2/px): 8 pi s^4 b^2 / N^2, the 1/N^2 law
    n, b2 = 100.0, 1e6
    assert P.centroid_crb_px(n, s_px, b2) == pytest.approx(P.centroid_sigma_px(n, s_px, b2), rel=1e-3)
    assert P.centroid_crb_px(n, s_px, b2) == pytest.approx(math.sqrt(8 * math.pi * s_px ** 4 * b2) / n, rel=1e-2)
    # half the star: twice the noise (to the photon term, 1e-6 of it here)
    assert P.centroid_crb_px(n / 2, s_px, b2) == pytest.approx(2 * P.centroid_crb_px(n, s_px, b2), rel=1e-5)


@pytest.mark.parametrize("s_px", [0.7, 0.8, 1.0, 1.5, 2.0])
@pytest.mark.parametrize("n,b2", [(1e6, 0.0), (1e4, 10.0), (1e3, 10.0), (1e3, 100.0), (300.0, 50.0), (100.0, 100.0),
                                  (1e3, 1e5)])
def test_the_closed_form_is_within_11_percent_below_the_exact_bound(s_px, n, b2):
    exact = P.centroid_crb_px(n, s_px, b2)
    closed = P.centroid_sigma_px(n, s_px, b2)
    assert 0.89 * exact <= closed <= exact * (1 + 1e-4)
    # the star on a pixel corner instead of its centre: within 6 % at 0.7 px, 0.1 % from 1 px on
    assert P.centroid_crb_px(n, s_px, b2, offset_px=0.5) == pytest.approx(exact, rel=0.06 if s_px < 1 else 1e-3)


def test_peak_pixel_saturation_and_roi_frame_rate_by_hand():
    # a Gaussian of s = 1 px centred on a pixel: erf(1 / (2 sqrt 2))^2 = erf(0.3535534)^2 = 0.3829249^2 = 0.1466315
    assert P.peak_pixel_fraction(1.0) == pytest.approx(math.erf(1 / (2 * math.sqrt(2))) ** 2, rel=1e-15)
    assert P.peak_pixel_fraction(1.0) == pytest.approx(0.1466315, abs=1e-7)
    # a point-like PSF puts everything in one pixel
    assert P.peak_pixel_fraction(1e-3) == pytest.approx(1.0, rel=1e-12)
    # 64 x 64 px at 5e7 px/s + 1 ms: 4096 / 5e7 + 0.001 = 1.08192e-3 s; with 0.04 s exposure 1 / 0.04108192 Hz
    t = P.readout_time_s(64, 64, 5e7, 0.001)
    assert t == pytest.approx(1.08192e-3, rel=1e-14)
    assert P.max_frame_rate_hz(0.04, t) == pytest.approx(1 / 0.04108192, rel=1e-14)
    assert P.max_frame_rate_hz(0.04, t) == pytest.approx(24.34161, abs=1e-5)


@pytest.mark.parametrize("fn,args", [
    (P.collecting_area_m2, (math.nan, 0.0)), (P.collecting_area_m2, (0.5, 1.0)), (P.collecting_area_m2, (-1.0, 0.0)),
    (P.photon_flux_per_s_m2, (math.inf, 3e10)), (P.photon_flux_per_s_m2, (10.0, 0.0)),
    (P.electrons, (1e6, 0.1, 1.5, 0.5, 0.01)), (P.snr_ccd, (1e4, 10.0, math.nan, 0.0, 0.0)),
    (P.centroid_sigma_px, (0.0, 1.0, 0.0)), (P.centroid_sigma_px, (1e4, math.inf, 0.0)),
    (P.readout_time_s, (64, 64, 0.0, 0.0)), (P.airy_sigma_arcsec, (math.nan, 0.5)),
])
def test_non_finite_and_out_of_range_inputs_are_refused(fn, args):
    with pytest.raises(ValueError):
        fn(*args)


# --- one camera: the budget of a block, the frames ---------------------------------------------------

def _sb_camera(name="fsc2", **kw):
    sc = load_scenario(SCENARIOS / "superbit_multi_photometric.yaml")
    c = {c.name: c for c in camera_params(sc)}[name]
    return dataclasses.replace(c, **kw) if kw else c


def test_superbit_fsc2_budget_by_hand():
    """superbit_multi_photometric.yaml's FSC2 (0.5 m, eps 0.3, tau 0.5, eta 0.6, V = 10, 0.04 s, 0.17 "/px, Airy at
    600 nm, R = 6 e-, 1 e-/s dark, 21.5 mag/arcsec^2 sky, 15000 e- full well, 64 x 64 ROI at 5e7 px/s + 1 ms)."""
    b = _sb_camera().budget
    area = math.pi * 0.5 ** 2 * (1 - 0.3 ** 2) / 4                   # 0.1786781 m^2
    n = 3e10 * 10 ** (-0.4 * 10) * area * 0.5 * 0.6 * 0.04          # 6432.41 e-
    sky = 3e10 * 10 ** (-0.4 * 21.5) * area * 0.3 * 0.17 ** 2 * 0.04  # 0.0046695 e-/px
    dark = 1.0 * 0.04                                                 # 0.04 e-/px
    s = 0.42 * 600e-9 / 0.5 * ARCSEC_PER_RAD / 0.17                  # 0.103957 " / 0.17 "/px = 0.611514 px
    b2 = sky + dark + 6.0 ** 2                                        # 36.04467 e-^2/px
    sa2 = s * s + 1 / 12                                              # 0.4572833 px^2
    sigma = math.sqrt(sa2 / n + 8 * math.pi * sa2 ** 2 * b2 / n ** 2)  # sqrt(7.10905e-5 + 4.5783e-6) = 0.0086988 px
    r = 2 * math.sqrt(2 * math.log(2)) * s                            # 1 FWHM = 1.440007 px
    n_ap = n * (1 - 2 ** -4)                                          # 93.75 % of the Gaussian inside 1 FWHM
    snr = n_ap / math.sqrt(n_ap + math.pi * r * r * (sky + dark + 36.0))  # 6030.39 / sqrt(6030.39 + 6.51447 * 36.0447) = 76.1864
    peak = n * math.erf(1 / (2 * math.sqrt(2) * s)) ** 2 + sky + dark
    assert b.star_e == pytest.approx(n, rel=1e-13) and b.star_e == pytest.approx(6432.41, abs=0.01)
    assert b.sky_e_per_px == pytest.approx(sky, rel=1e-13) and b.dark_e_per_px == pytest.approx(dark, rel=1e-15)
    assert b.psf_sigma_px == pytest.approx(s, rel=1e-13) and b.psf_sigma_px == pytest.approx(0.611514, abs=1e-6)
    assert b.centroid_sigma_px == pytest.approx(sigma, rel=1e-13) and b.centroid_sigma_px == pytest.approx(0.0086988,
                                                                                                       abs=1e-7)
    assert b.snr == pytest.approx(snr, rel=1e-13) and b.snr == pytest.approx(76.186, abs=1e-3)
    assert b.peak_e == pytest.approx(peak, rel=1e-13) and b.peak_e == pytest.approx(2212.2, abs=0.1)
    assert not b.saturated
    assert b.readout_s == pytest.approx(64 * 64 / 5e7 + 0.001, rel=1e-15)
    assert b.max_frame_rate_hz == pytest.approx(24.34161, abs=1e-5)
    assert _sb_camera().centroid_noise_px == b.centroid_sigma_px


def test_star_photon_rate_replaces_the_magnitude():
    c = _sb_camera()
    direct = dataclasses.replace(c, star_photon_rate_per_s_m2=3e6, guide_star_mag=20.0)   # 3e6 = V 10's flux
    assert direct.budget.star_e == pytest.approx(c.budget.star_e, rel=1e-14)
    assert direct.budget.sky_e_per_px == c.budget.sky_e_per_px


def _frames(p, duration_s=30.0, **kw):
    return frames(p, duration_s=duration_s, **kw)


def test_a_photometric_camera_gives_a_fixed_cameras_frames_with_its_computed_noise():
    p = _sb_camera(rate_sigma_hz=0.0)
    sigma = p.budget.centroid_sigma_px
    # the fixed camera with the photometric one's ROI readout as its processing latency: the same frames
    fixed = dataclasses.replace(p, noise_model="fixed", noise_px=sigma, processing_latency_s=p.budget.readout_s)
    assert fixed.budget is None and fixed.centroid_noise_px == sigma and fixed.latency_s == p.latency_s > 0
    a, b = _frames(p), _frames(fixed)
    assert [c._replace(snr=0.0, flux_e=0.0) for c in a] == b and all(c.valid for c in a)   # the same draws, bit for bit
    assert {(c.snr, c.flux_e) for c in a} == {(p.budget.snr, p.budget.star_e)}             # the budget's (no modes)
    x = np.array([c.x_px for c in _frames(p, duration_s=200.0)])
    assert np.std(x) == pytest.approx(sigma, rel=0.1)                     # 4000 frames: ~1 % sampling error
    assert np.mean(x) == pytest.approx(0.01 / 4.54e-3, abs=3 * sigma)


def test_a_saturated_frame_is_invalid():
    p = _sb_camera(rate_sigma_hz=0.0)
    # V = 7: 10^(0.4 * 3) = 15.849 x V 10's flux; brightest pixel 15.849 * 2212.17 + 0.045 = 35061 e- > 15000
    bright = dataclasses.replace(p, guide_star_mag=7.0)
    assert bright.budget.peak_e == pytest.approx(10 ** 1.2 * (p.budget.peak_e - 0.0446695) + 0.0446695, rel=1e-9)
    assert bright.saturated and not p.saturated
    a, b = _frames(p, 5.0), _frames(bright, 5.0)
    assert [c.stamp_s for c in a] == [c.stamp_s for c in b] and not any(c.valid for c in b)
    # the limit: a full well just above the brightest pixel is not saturated, just below it is
    assert not dataclasses.replace(p, full_well_e=p.budget.peak_e * (1 + 1e-9)).saturated
    assert dataclasses.replace(p, full_well_e=p.budget.peak_e * (1 - 1e-9)).saturated


def test_the_fixed_model_is_unchanged():
    c = {c.name: c for c in camera_params(load_scenario(SCENARIOS / "superbit_multi.yaml"))}
    assert c["fsc1"].noise_model == "fixed" and c["fsc1"].budget is None and c["fsc1"].centroid_noise_px == 0.04
    assert not c["fsc2"].saturated and cam.describe_noise(c["fsc2"]) == "0.07 px noise"
    assert cam.describe_noise(_sb_camera()).startswith("photometric noise 0.008699 px (6432 e-, SNR 76.19")


# --- the scenario loader's rules ---------------------------------------------------------------------

def _doc(**fsc2):
    doc = load_scenario(SCENARIOS / "superbit_multi_photometric.yaml").to_document()
    doc["fsc2"]["ros__parameters"].update(fsc2)
    return doc


@pytest.mark.parametrize("change,key,fragment", [
    (dict(rate_hz=25.0), "rate_hz", "25 Hz is above the 24.3416 Hz that exposure_s = 0.04 s plus the ROI readout"),
    (dict(exposure_s=0.0), "exposure_s", "noise_model photometric needs an exposure"),
    (dict(aperture_diameter_m=0.0), "aperture_diameter_m", "noise_model photometric needs a value > 0"),
    (dict(full_well_e=0.0), "full_well_e", "needs a value > 0"),
    (dict(psf_model="gaussian"), "psf_sigma_arcsec", "psf_model gaussian needs a sigma > 0"),
    (dict(roi_width_px=4000), "roi_width_px", "larger than the detector's detector_width_px = 1940"),
    # a pixel scale so fine that the SNR aperture spans more than the detector (at 1.9e-267 its area overflowed
    # and the budget was NaN at the run's start instead of an error at load)
    (dict(pixel_scale_arcsec_per_px=1e-4), "pixel_scale_arcsec_per_px", "is larger than the 1940 px detector"),
    (dict(pixel_scale_arcsec_per_px=1.9e-267), "pixel_scale_arcsec_per_px", "is larger than the 1940 px detector"),
])
def test_the_loader_refuses_what_the_model_cannot_run(change, key, fragment):
    with pytest.raises(ScenarioError, match=rf"fsc2\.ros__parameters\.{key}: .*{fragment}"):
        from_document(_doc(**change))


def test_the_keys_are_ignored_with_the_fixed_model():
    sc = from_document(_doc(noise_model="fixed", exposure_s=0.0, aperture_diameter_m=0.0, rate_hz=20.0))
    assert camera_params(sc)[1].budget is None


@pytest.mark.parametrize("key,value", [("guide_star_mag", math.nan), ("read_noise_e", math.inf),
                                       ("throughput", 0.0), ("central_obstruction", 0.99)])
def test_schema_refuses_bad_photometric_values(key, value):
    with pytest.raises(ScenarioError, match=rf"fsc2\.ros__parameters\.{key}: expected"):
        from_document(_doc(**{key: value}))


# --- the engine ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["superbit_multi_photometric", "gigabit_multi_photometric"])
def test_engine_runs_a_photometric_scenario_as_fixed_noise_of_the_computed_sigma(name):
    """Over 20 s: every frame valid, and the run bit-equal to the same scenario with noise_model fixed,
    noise_px set to each camera's computed noise and processing_latency_s to its ROI readout time (the
    photometric model changes only sigma and the latency)."""
    sc = load_scenario(SCENARIOS / f"{name}.yaml", duration_s=20.0)
    sigma = {c.name: c.budget.centroid_sigma_px for c in camera_params(sc)}
    readout = {c.name: c.budget.readout_s for c in camera_params(sc)}
    doc = sc.to_document()
    for c, s in sigma.items():
        doc[c]["ros__parameters"].update(noise_model="fixed", noise_px=s, processing_latency_s=readout[c])
    r, f = run(sc), run(from_document(doc))
    for c in sigma:
        a, b = r.cameras[c], f.cameras[c]
        assert len(a.x_px) > 100 and a.valid.all()
        assert (a.x_px == b.x_px).all() and (a.y_px == b.y_px).all() and (a.stamp_s == b.stamp_s).all()
    assert (r.estimate_mm == f.estimate_mm).all() and (r.command_rad == f.command_rad).all()
    assert 0.1 < r.metrics()["sigma_sci_arcsec"] < 0.3


def test_engine_with_saturated_guide_stars_never_closes_the_loop():
    doc = load_scenario(SCENARIOS / "gigabit_multi_photometric.yaml", duration_s=5.0).to_document()
    for c in ("fsc1", "fsc2"):
        doc[c]["ros__parameters"]["guide_star_mag"] = 10.0      # the 1.2 m aperture saturates at V = 10
    r = run(from_document(doc))
    assert not any(rec.valid.any() for rec in r.cameras.values())
    assert not r.estimate_valid.any() and not r.command_rad.any()


def test_kalman_measurement_noise_is_the_photometric_sigma():
    kal = load_scenario(SCENARIOS / "superbit_kalman.yaml", duration_s=1.0).to_document()
    phot = load_scenario(SCENARIOS / "superbit_multi_photometric.yaml").to_document()
    for c in ("fsc1", "fsc2"):
        role = kal[c]["ros__parameters"]["role"]
        kal[c]["ros__parameters"] = dict(phot[c]["ros__parameters"], role=role)
    sc = from_document(kal)
    cams = {c.name: c for c in camera_params(sc)}
    r = kalman_filter(sc).model.r_mm2
    expected = [(cams[n].budget.centroid_sigma_px * cams[n].pixel_mm) ** 2 for n in sc.nodes["estimator"]["inputs"]]
    assert r.tolist() == expected
