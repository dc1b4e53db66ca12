"""The gyro model (core/gyro.py): the body rates it derives from the disturbance attitude, and its noise and
bias statistics against the parameters (expected values derived by hand in each test)."""
import math

import numpy as np
import pytest

from fgs_nodes.core import gyro as G
from fgs_nodes.core.disturbance import ARCSEC_TO_RAD, Modes
from fgs_nodes.core.rng import stream
from fgs_nodes.core.rotations import expm_so3


class Still:
    """An attitude source that does not move: the gyro reports bias and noise only."""

    def attitude_rad(self, t_s):
        return np.zeros(np.shape(t_s) + (3,))


def params(rate_hz=400.0, n=0.0, s=0.0, b=0.0, k=0.0):
    return G.GyroParams(rate_hz, n, s, b, k)


def modes(axes, amps_arcsec, freqs_hz, phases=None):
    n = len(axes)
    return Modes(np.array(axes), np.array(amps_arcsec) * ARCSEC_TO_RAD, np.array(freqs_hz, float),
                 np.zeros(n) if phases is None else np.array(phases, float))


def test_log_inverts_the_exponential_map():
    rng = np.random.default_rng(0)
    for scale in (1e-12, 1e-6, 1e-3, 0.3):
        v = rng.normal(size=(50, 3)) * scale
        np.testing.assert_allclose(G.log_so3(expm_so3(v)), v, rtol=1e-9, atol=1e-15 * scale + 1e-300)


def test_roll_only_rate_is_minus_the_roll_difference():
    """Rotations about one axis commute: exp(θ_{j-1}) exp(-θ_j) = exp(-(θ_j - θ_{j-1})) exactly, so the
    sample is -(θ_j - θ_{j-1}) · rate_hz about z and 0 about x, y (the gondola turns against the light)."""
    src = modes([2, 2], [1.0, 4.0], [0.5, 1 / 300])
    gp = params(rate_hz=200.0)
    s = G.gyro_series(gp, src, 2000, stream(1, G.STREAM))
    theta = src.attitude_rad(np.arange(2001) / 200.0)[:, 2]
    expected = -np.diff(theta) * 200.0
    assert np.abs(s.true_rad_s[:, 2] - expected).max() <= 1e-12 * np.abs(expected).max()
    assert np.abs(s.true_rad_s[:, :2]).max() <= 1e-20
    assert (s.rate_rad_s == s.true_rad_s).all()      # no noise, no bias: the measured rate is the true one
    # 1" at 0.5 Hz peaks at 2 pi 0.5 Hz x 1" = 15.2 urad/s
    assert np.abs(s.true_rad_s[:, 2]).max() == pytest.approx(2 * math.pi * 0.5 * ARCSEC_TO_RAD
                                                             + 2 * math.pi / 300 * 4 * ARCSEC_TO_RAD, rel=2e-3)


def test_three_axis_increment_follows_the_bch_series():
    """For C = exp([θ]x), log(C_{j-1} C_jᵀ) = -Δθ - ½ θ_{j-1} × Δθ + O(|θ|² |Δθ|) (Baker-Campbell-Hausdorff to
    second order): with |θ| ~ 1e-3 rad the third-order rest is below |θ|²|Δθ|/4."""
    src = modes([0, 1, 2], [200.0, 150.0, 250.0], [0.7, 1.3, 0.4], [0.3, 1.1, 2.0])
    t = np.arange(401) / 200.0
    th = src.attitude_rad(t)
    inc = G.body_increments_rad(src, t)
    d = np.diff(th, axis=0)
    bch = -d - 0.5 * np.cross(th[:-1], d)
    bound = np.linalg.norm(th[:-1], axis=1) ** 2 * np.linalg.norm(d, axis=1) / 4
    assert (np.linalg.norm(inc - bch, axis=1) <= bound + 1e-18).all()
    assert np.abs(inc + d).max() > 10 * bound.max()   # the second-order term is really there


def test_increments_compose_to_the_gondola_rotation():
    """The gondola's attitude is R = C_dᵀ; composing the body increments from t_0 gives R_0ᵀ R_J = C_0 C_Jᵀ."""
    src = modes([0, 1, 2], [300.0, 100.0, 500.0], [0.2, 0.9, 0.5], [0.5, 0.0, 1.0])
    t = np.arange(1001) / 500.0
    r = np.eye(3)
    for phi in G.body_increments_rad(src, t):
        r = r @ expm_so3(phi)
    c = expm_so3(src.attitude_rad(t[[0, -1]]))
    np.testing.assert_allclose(r, c[0] @ c[1].T, rtol=0, atol=1e-13)


def test_white_rate_noise_rms_and_allan_deviation():
    """N = 1e-5 rad/s/√Hz at 400 Hz: per-sample σ = N √400 = 2e-4 rad/s; the Allan deviation of white rate noise
    is N / √τ (IEEE 952), 1e-5 rad/s at τ = 1 s and 3.16e-6 rad/s at 10 s."""
    n, f = 1e-5, 400.0
    gp = params(rate_hz=f, n=n)
    s = G.gyro_series(gp, Still(), int(f * 2000), stream(7, G.STREAM))
    assert gp.sample_sigma_rad_per_s == pytest.approx(n * math.sqrt(f))
    assert np.std(s.rate_rad_s, axis=0) == pytest.approx([n * math.sqrt(f)] * 3, rel=0.01)
    for tau in (1.0, 10.0):
        m = int(tau * f)
        means = s.rate_rad_s[: len(s.rate_rad_s) // m * m].reshape(-1, m, 3).mean(axis=1)
        adev = np.sqrt(0.5 * np.mean(np.diff(means, axis=0) ** 2))    # pooled over the three axes
        assert adev == pytest.approx(n / math.sqrt(tau), rel=0.08 if tau == 1.0 else 0.2)


def test_per_sample_sigma_adds_in_quadrature():
    gp = params(rate_hz=100.0, n=2e-5, s=3e-4)
    assert gp.sample_sigma_rad_per_s == pytest.approx(math.hypot(2e-5 * 10.0, 3e-4))
    s = G.gyro_series(gp, Still(), 100_000, stream(3, G.STREAM))
    assert np.std(s.rate_rad_s) == pytest.approx(gp.sample_sigma_rad_per_s, rel=0.01)


def test_bias_random_walk_grows_as_k_sqrt_t():
    """b_{j+L} - b_j is the sum of L steps of σ K √T: N(0, K² L T). With K = 1e-6 rad/s/√s at 100 Hz, over 1 s
    and 10 s: 1e-6 and 3.16e-6 rad/s."""
    k, f = 1e-6, 100.0
    s = G.gyro_series(params(rate_hz=f, k=k), Still(), 300_000, stream(11, G.STREAM))
    assert (s.rate_rad_s == s.bias_rad_s).all()      # no white noise: the rate is the bias
    for lag_s, rel in ((1.0, 0.04), (10.0, 0.12)):
        lag = int(lag_s * f)
        d = s.bias_rad_s[lag::lag] - s.bias_rad_s[:-lag:lag][: len(s.bias_rad_s[lag::lag])]
        assert np.sqrt(np.mean(d ** 2)) == pytest.approx(k * math.sqrt(lag_s), rel=rel)


def test_turn_on_bias_is_drawn_once_per_run():
    sigma = 5e-6
    gp = params(rate_hz=100.0, b=sigma)
    b0 = np.array([G.gyro_series(gp, Still(), 50, stream(seed, G.STREAM)).bias_rad_s for seed in range(400)])
    assert (b0 == b0[:, :1, :]).all()                # constant through each run (no walk)
    assert np.std(b0[:, 0, :]) == pytest.approx(sigma, rel=0.06)   # 1200 draws: 2 % standard error


def test_same_seed_same_series_other_seed_other_noise():
    gp = params(rate_hz=250.0, n=1e-5, b=1e-6, k=1e-7)
    src = modes([2], [1.0], [0.5])
    a, b = (G.gyro_series(gp, src, 500, stream(5, G.STREAM)) for _ in range(2))
    c = G.gyro_series(gp, src, 500, stream(6, G.STREAM))
    assert all((x == y).all() for x, y in zip(a, b))
    assert (a.true_rad_s == c.true_rad_s).all() and not (a.rate_rad_s == c.rate_rad_s).any()


@pytest.mark.parametrize("rate_hz", [100.0, 150.0, 200.0, 333.0, 1000.0])
def test_sample_times_and_counts(rate_hz):
    gp = params(rate_hz=rate_hz)
    assert G.sample_ns(gp, 0) == 0
    for j in (1, 7, 12345):
        ns = G.sample_ns(gp, j)
        assert ns == round(j * 1e9 / rate_hz) and G.sample_index(gp, ns) == j
    for k in range(0, 400):   # the samples taken by step k of a 0.01 s step: j / rate <= k dt (to the ns)
        t = k * 0.01
        assert G.samples_through(gp, t) == max(j for j in range(0, 5000) if G.sample_ns(gp, j) <= round(t * 1e9))
    assert G.run_samples(gp, 100, 0.01) == G.samples_through(gp, 0.99)


@pytest.mark.parametrize("rate_hz", [100.0, 150.0, 200.0, 333.0, 1000.0 / 7.0, 1e9 / 1000000.5])
def test_series_stamps_are_sample_ns(rate_hz):
    """gyro_series' stamps, made for all samples at once, are sample_ns of each (at 1e9 / 1000000.5 Hz every odd
    sample's j·1e9/rate is half way between two ns, rounded to the even one)."""
    n = 200_000
    s = G.gyro_series(params(rate_hz=rate_hz), Still(), n, stream(1, G.STREAM))
    assert s.t_ns.dtype == np.int64
    assert s.t_ns.tolist() == [G.sample_ns(params(rate_hz=rate_hz), j) for j in range(1, n + 1)]
