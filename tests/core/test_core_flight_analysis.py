"""Flight-data analysis (spec §9) on synthetic signals with known answers."""
import numpy as np
import pytest

from fgs_nodes.core import flight_analysis as fa


def _rsc(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    return t, 1.5 * np.sin(2 * np.pi * 0.49 * t + 0.3) + 0.8 * np.sin(2 * np.pi * 0.07 * t) + 0.2 * rng.standard_normal(n)


@pytest.mark.parametrize("k, alpha, sigma", [(3.6, 1.0, 0.5), (-0.135, 0.76, 0.02), (27.0, 0.76, 5.0)])
def test_k_fit_recovers_known_coupling(k, alpha, sigma):
    _, r = _rsc()
    rng = np.random.default_rng(1)
    passive = alpha * (k * r + sigma * rng.standard_normal(r.size) + 4.0)  # offset: removed by demeaning
    fit = fa.k_fit(passive, r, alpha)
    expected_stderr = sigma / np.sqrt(np.sum((r - r.mean()) ** 2))
    assert fit.stderr == pytest.approx(expected_stderr, rel=0.1)
    assert abs(fit.k - k) < 4 * fit.stderr
    assert fit.residual_rms_px == pytest.approx(sigma, rel=0.1)


def test_k_fit_exact_without_noise():
    _, r = _rsc()
    assert fa.k_fit(2.5 * 0.76 * r, r, 0.76).k == pytest.approx(2.5, rel=1e-12)
    assert fa.k_fit(2.5 * r, r, 1.0, demean=False).k == pytest.approx(2.5, rel=1e-12)


def test_pearson_recovers_known_correlation():
    _, r = _rsc(20000)
    rng = np.random.default_rng(2)
    s = np.std(r)
    for rho in (0.3, 0.6, 0.9):
        # y = x + noise with var chosen so that corr = rho
        noise_sd = s * np.sqrt(1 / rho ** 2 - 1)
        y = r + noise_sd * rng.standard_normal(r.size)
        assert fa.pearson(r, y) == pytest.approx(rho, abs=0.02)
        assert fa.pearson(r, -y) == pytest.approx(-rho, abs=0.02)
    assert fa.pearson(r, 3 * r + 1) == pytest.approx(1.0, abs=1e-12)
    assert np.isnan(fa.pearson(r, np.ones_like(r)))


def test_pixel_ratio_matches_spec():
    assert fa.pixel_ratio(3.45, 3.45) == 1.0
    assert fa.pixel_ratio(3.45, 4.54) == pytest.approx(0.76, abs=0.005)


def test_selection_flags():
    t = np.linspace(0, 10, 500)
    fsc1 = 4.9 * np.sin(t)          # range 9.8 px
    fsc2 = 5.1 * np.sin(t)          # range 10.2 px
    rsc = 1.3 * np.sin(t)           # range 2.6 px
    s = fa.selection_flags({"fsc1": fsc1}, rsc, 0.7)
    assert s.range_ok and s.high_roll
    assert s.max_fsc_range_px == pytest.approx(9.8, abs=0.01)
    assert not fa.selection_flags({"fsc1": fsc1, "fsc2": fsc2}, rsc, 0.7).range_ok
    assert not fa.selection_flags({"fsc1": fsc1}, rsc, 0.59).high_roll
    assert fa.selection_flags({"fsc1": fsc1}, rsc, -0.61).high_roll
    assert not fa.selection_flags({"fsc1": fsc1}, 1.2 * np.sin(t), 0.9).high_roll  # range 2.4 px


def test_psd_peak_and_parseval():
    fs, n = 100.0, 30000
    t = np.arange(n) / fs
    rng = np.random.default_rng(3)
    x = 2.0 * np.sin(2 * np.pi * 0.49 * t) + 0.1 * rng.standard_normal(n)
    f, p = fa.psd(x, fs, nperseg=8192)
    assert fa.peak_frequency_hz(f, p) == pytest.approx(0.49, abs=f[1])
    assert np.sum(p) * f[1] == pytest.approx(np.var(x), rel=0.05)
    f2, p2 = fa.psd(np.column_stack([x, 0.5 * x]), fs, nperseg=8192)
    assert p2.shape == (f2.size, 2)
    np.testing.assert_allclose(p2[:, 1], 0.25 * p2[:, 0], rtol=1e-12)


def test_align_uses_slower_camera_times():
    ta = np.arange(0, 10, 0.125)         # 8 Hz
    tb = np.arange(0, 10, 0.05)          # 20 Hz
    t, a, b = fa.align(ta, 2 * ta, tb, 3 * tb)
    np.testing.assert_allclose(t, ta[ta <= tb.max()])
    np.testing.assert_allclose(b, 3 * t, atol=1e-12)
    np.testing.assert_allclose(a, 2 * t)


def test_analyse_exposure_end_to_end():
    t, r = _rsc(600)
    rng = np.random.default_rng(4)
    tf = t[::3] + 0.01
    passive = 0.76 * (3.6 * np.interp(tf, t, r) + 0.05 * rng.standard_normal(tf.size))
    out = fa.analyse_exposure(tf, passive, t, r, 0.76, {"fsc2": passive})
    assert abs(out["k_fit"] - 3.6) < 4 * out["k_fit_stderr"] + 0.02
    assert out["rho"] > 0.99
    assert out["high_roll"] and not out["range_ok"]  # passive range ~ 0.76*3.6*5 px > 10 px
