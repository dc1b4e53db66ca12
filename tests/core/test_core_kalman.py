"""The Kalman filter of estimator mode ``kalman`` (core/kalman.py): its steady-state covariance against the
hand-derived Riccati solution of a constant-velocity model, re-filtering of frames stamped in the past
against a filter that sees every event in time order, and the image-motion Jacobians against the fold
geometry of spec §3."""
import math

import numpy as np
import pytest

from fgs_nodes.core import kalman as KF
from fgs_nodes.core.gyro import GyroParams, sample_ns
from fgs_nodes.core.optics import OpticsParams
from fgs_nodes.core.timebase import ns_from_s


def model(*, positions, r_mm2, q_c, dt_s, gyro=None, m_g=None, q_gyro=None, fsm=None, p0=None, max_exp=0,
          correction=(0.0, 0.0)):
    """A hand-built KalmanModel (no plant)."""
    pos = np.asarray(positions, float).reshape(-1, 2)
    n = len(pos)
    return KF.KalmanModel(
        image_per_body=np.zeros((3, 3)) if m_g is None else np.asarray(m_g, float), sky_per_attitude=np.eye(3),
        h=np.stack([KF.rigid_matrix(x, y) for x, y in pos]), fsm=np.zeros((n, 2, 2)) if fsm is None else fsm,
        h_c=KF.rigid_matrix(*correction), fsm_c=np.zeros((2, 2)), r_mm2=np.asarray(r_mm2, float),
        q_c=np.asarray(q_c, float), q_gyro=np.zeros((3, 3)) if q_gyro is None else np.asarray(q_gyro, float),
        p0=np.eye(6) if p0 is None else p0, positions_mm=pos, dt_s=dt_s, gyro=gyro, max_exposure_steps=max_exp,
        horizon_ns=ns_from_s((max_exp + 1) * dt_s))


def cv_steady_state(T, r, q):
    """Steady-state posterior covariance of the 1-D constant-velocity filter: state (position, rate), position
    measured every T with variance r, continuous white rate noise of density q: Q = q [[T³/3, T²/2], [T²/2, T]].

    Derivation. Let M be the prior and P the posterior covariance in steady state, S = M11 + r and the gains
    α = M11/S, β = T M12/S. The update gives p11 = α r, p12 = β r / T, p22 = M22 - (β/T)² S; the prediction
    M = F P Fᵀ + Q gives M11 = p11 + 2T p12 + T² p22 + qT³/3, M12 = p12 + T p22 + qT²/2, M22 = p22 + qT.
    From the two p22: (β/T)² S = qT, i.e. with S = r/(1-α):  β²/(1-α) = qT³/r ≡ λ².       (B)
    From M12: T p22 = (β/T) α S - qT²/2. Into M11, with αS - αr = α²S and qT³ = β²S:
              α² + αβ - 2β + β²/6 = 0.                                                   (A)
    With α = 1 - β²/λ² from (B), (A) is the quartic
              β⁴ - λ²β³ + (λ⁴/6 - 2λ²)β² - λ⁴β + λ⁴ = 0;
    the root with β > 0, 0 < α < 1 and a positive-definite P is the filter's, with p22 = αβ S/T² - qT/2 (a
    second root with β > 0 and 0 < α < 1 can exist, with p22 < 0: no covariance).
    """
    lam2 = q * T ** 3 / r
    out = []
    for b in np.roots([1.0, -lam2, lam2 ** 2 / 6 - 2 * lam2, -lam2 ** 2, lam2 ** 2]):
        if abs(b.imag) > 1e-9 or b.real <= 0:
            continue
        b = b.real
        a = 1 - b * b / lam2
        if 0 < a < 1:
            s = r / (1 - a)
            p = np.array([[a * r, b * r / T], [b * r / T, a * b * s / T ** 2 - q * T / 2]])
            if p[1, 1] > 0 and np.linalg.det(p) > 0:
                out.append(p)
    assert len(out) == 1
    return out[0]


@pytest.mark.parametrize("T,sigma_mm,q", [(0.05, 3e-4, 1e-4), (0.125, 1.4e-4, 1e-2), (0.01, 1e-3, 1e-8)])
def test_steady_state_covariance_is_the_riccati_solution(T, sigma_mm, q):
    """One input at the boresight measures (T_x, T_y) every T: each translation axis is the 1-D constant-velocity
    filter of :func:`cv_steady_state` (the roll is not seen there and does not couple)."""
    r = sigma_mm ** 2
    m = model(positions=[(0.0, 0.0)], r_mm2=[r], q_c=np.diag([q, q, 1e-6]), dt_s=T)
    f = KF.KalmanFilter(m)
    rng = np.random.default_rng(1)
    for k in range(6000):
        f.set_fsm(k, 0.0, 0.0)
        f.add_frames(k, [KF.Frame(0, k, *rng.normal(0, sigma_mm, 2), 0.0)])
    p = f.covariance()
    expect = cv_steady_state(T, r, q)
    for ax in (0, 1):   # x and y
        got = p[np.ix_([ax, ax + 3], [ax, ax + 3])]
        np.testing.assert_allclose(got, expect, rtol=1e-9)
    # and a plain numpy iteration of the Riccati recursion lands on the same matrix
    F = np.array([[1.0, T], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = q * np.array([[T ** 3 / 3, T ** 2 / 2], [T ** 2 / 2, T]])
    M = np.eye(2)
    for _ in range(6000):
        P = M - M @ H.T @ H @ M / (H @ M @ H.T + r)
        M = F @ P @ F.T + Q
    np.testing.assert_allclose(P, expect, rtol=1e-9)


def test_process_noise_composes_over_split_intervals():
    """Continuous white rate noise: propagating τ/2 twice adds exactly Q(τ) (F Q(τ/2) Fᵀ + Q(τ/2) = Q(τ))."""
    m = model(positions=[(0.0, 0.0)], r_mm2=[1.0], q_c=np.diag([2.0, 3.0, 5.0]), dt_s=0.01)
    x = np.zeros(6)
    zero = np.zeros((6, 6))
    _, half = KF.predict(m, *KF.predict(m, x, zero, 0.05, None), 0.05, None)
    _, whole = KF.predict(m, x, zero, 0.1, None)
    np.testing.assert_allclose(half, whole, rtol=1e-12, atol=1e-18)


def reference_filter(m, events):
    """Every event known in advance, applied in time order: gyro samples ``('g', t_ns, j, rate)`` propagate their
    interval with their rate; a measurement ``('m', t_ns, seq, z, input)`` inside a sample's interval uses that
    sample's rate (the last one's beyond)."""
    g = m.gyro
    rates = {e[2]: e[3] for e in events if e[0] == 'g'}
    last = max(rates)
    x, p, t = np.zeros(6), m.p0.copy(), 0
    for e in sorted(events, key=lambda e: (e[1], 0 if e[0] == 'g' else 1, e[2])):
        j = next((j for j in range(1, last + 1) if sample_ns(g, j) >= e[1]), last)
        if e[1] > t:
            x, p = KF.predict(m, x, p, (e[1] - t) * 1e-9, rates[j])
            t = e[1]
        if e[0] == 'm':
            x, p = KF.update(x, p, e[3], m.h[e[4]], float(m.r_mm2[e[4]]))
    return x, p


def test_frames_stamped_in_the_past_equal_time_ordered_filtering():
    """A 150 Hz gyro against 0.01 s steps (sample times fall between steps) and a camera with a 0.05 s exposure
    (its frames' mid times lie 25 ms, two to four gyro samples, in the past when they arrive): the filter's
    re-filtering gives the estimate of a filter that knew every event in time order."""
    dt = 0.01
    gp = GyroParams(150.0, 0.0, 0.0, 0.0, 0.0)
    m_g = np.array([[0.0, 50.0, 0.0], [40.0, 0.0, 0.0], [0.0, 0.0, -3.0]])
    fsm = np.array([[[0.0, 7.0], [-9.0, 0.0]], [[0.0, 6.0], [-9.0, 0.0]]])
    m = model(positions=[(0.0, 20.0), (0.0, -20.0)], r_mm2=[1e-8, 4e-8], q_c=np.diag([1e-4, 1e-4, 1e-6]), dt_s=dt,
              gyro=gp, m_g=m_g, q_gyro=1e-10 * np.eye(3), fsm=fsm, p0=np.diag([1e-2] * 3 + [1e-3] * 3), max_exp=5)
    f = KF.KalmanFilter(m)
    rng = np.random.default_rng(3)
    events, u, j, seq = [], {}, 1, 0
    for k in range(300):
        t_ns = ns_from_s(k * dt)
        while sample_ns(gp, j) <= t_ns:
            w = rng.normal(0, 1e-4, 3)
            f.add_gyro(j, w)
            events.append(('g', sample_ns(gp, j), j, w))
            j += 1
        u[k] = tuple(rng.normal(0, 1e-5, 2))
        f.set_fsm(k, *u[k])
        frames = []
        if k % 7 == 5:   # input 0: exposure 0.05 s (steps k-5 .. k), mid time t_k - 25 ms
            frames.append(KF.Frame(0, k, *rng.normal(0, 1e-3, 2), 0.05))
        if k % 3 == 0:   # input 1: instantaneous
            frames.append(KF.Frame(1, k, *rng.normal(0, 1e-3, 2), 0.0))
        f.add_frames(k, frames)
        for fr in KF.frame_order(frames):
            back = round(fr.exposure_s / dt)
            ub = np.mean([u[s] for s in range(k - back, k + 1)], axis=0)
            seq += 1
            events.append(('m', ns_from_s(0.5 * (2 * k - back) * dt), seq,
                           np.array([fr.x_mm, fr.y_mm]) - fsm[fr.input_index] @ ub, fr.input_index))
    x_ref, p_ref = reference_filter(m, events)
    t_last = max(e[1] for e in events)
    np.testing.assert_allclose(f.state_at(t_last), x_ref, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(f.covariance(), p_ref, rtol=1e-10, atol=1e-22)
    assert len(f._keys) < 20   # the history stays short (pruned behind the horizon)


SUPERBIT_OPTICS = dict(fsm_to_focal_plane_mm=180.0, fold_alpha_deg=45.0, mount_beta_deg=0.0, empirical_gain=58.39,
                       projection="exact")


@pytest.mark.parametrize("projection", ["exact", "uniform"])
def test_image_jacobians_are_the_fold_geometry(projection):
    """Spec §3, 45° fold, tip in the plane of incidence: at the boresight a pitch δθ_x moves the image by G d δθ_x
    along y, a cross-pitch δθ_y by G d δθ_y along x, and a roll δθ_z rotates it by -G δθ_z (the mirror flips its
    sense); G = 58.39, d = 180 mm: G d = 10510.2 mm/rad. Off axis the motion per state is the rigid
    [[1, 0, -p_y], [0, 1, p_x]] but for the field dependence (1.3 % at ±20.3 mm, field angle 0.11 rad)."""
    op = OpticsParams(**{**SUPERBIT_OPTICS, "projection": projection})
    pts = [(0.0, 20.3), (0.0, -20.3), (0.0, 0.0)]
    sky, att, fsm = KF.image_jacobians(op, pts)
    gd = 58.39 * 180.0
    expect = np.array([[0.0, gd, 0.0], [gd, 0.0, 0.0], [0.0, 0.0, -58.39]])
    np.testing.assert_allclose(sky, expect, rtol=1e-6, atol=1e-9 * gd)
    h = att @ np.linalg.inv(sky)
    for (x, y), hi in zip(pts, h):
        np.testing.assert_allclose(hi, KF.rigid_matrix(x, y), rtol=0, atol=0.01 * 20.3)
    # a ray at field angle φ (tan φ = y/d) turned by δ in the plane of incidence meets the flat focal plane
    # d (tan(φ + δ) - tan φ) = d δ (1 + (y/d)²) further on: pitch moves FSC1 and FSC2 1.27 % more than the boresight
    assert h[0, 1, 1] == pytest.approx(1 + (20.3 / 180.0) ** 2, rel=1e-5)
    assert h[1, 1, 1] == pytest.approx(1 + (20.3 / 180.0) ** 2, rel=1e-5)
    # the FSM: 2d in the plane of incidence (tip -> y), sqrt(2) d out of it (tilt -> x), times G, at the boresight
    assert fsm[2, 1, 0] == pytest.approx(-2 * 180.0 * 58.39, rel=1e-6)
    assert fsm[2, 0, 1] == pytest.approx(math.sqrt(2) * 180.0 * 58.39, rel=1e-6)
    if projection == "uniform":
        assert (fsm == fsm[2]).all()
    else:   # spec §3: the out-of-plane deflection differs by about 25 % between FSC1 and FSC2
        assert fsm[0, 0, 1] / fsm[1, 0, 1] == pytest.approx(1.25, abs=0.03)


def test_one_point_still_fixes_the_roll_column():
    sky, _, _ = KF.image_jacobians(OpticsParams(**SUPERBIT_OPTICS), [(0.0, 0.0)])
    assert sky[2, 2] == pytest.approx(-58.39, rel=1e-6)


def test_the_batch_kernels_round_as_the_scalar_filter():
    """predict_state, predict_covariance and update_xp on a batch (its axis last) give each point the bits of the
    scalar filter's float arithmetic (_predict_py, _update_py), and so do the one-point wrappers predict and update."""
    rng = np.random.default_rng(5)
    B = 7
    a = rng.standard_normal((B, 6, 6))
    p = a @ np.swapaxes(a, 1, 2) * 1e-3
    p = 0.5 * (p + np.swapaxes(p, 1, 2))
    x, z, h = rng.standard_normal((B, 6)) * 1e-3, rng.standard_normal((B, 2)) * 1e-3, rng.standard_normal((B, 2, 3))
    r, tau = 1e-8 * rng.random(B), 0.005 * rng.random(B)
    q_c, q_g = rng.standard_normal((B, 3, 3)) * 1e-6, rng.standard_normal((B, 3, 3)) * 1e-7
    m_g = rng.standard_normal((B, 3, 3))
    rate = rng.standard_normal((B, 3)) * 1e-5
    last = lambda v: np.moveaxis(v, 0, -1)   # noqa: E731
    drift = KF.gyro_drift(last(m_g), last(rate))
    xs, ps = KF.predict_state(np, last(x), tau, drift), KF.predict_covariance(np, last(q_c), last(q_g), last(p), tau)
    xu, pu = KF.update_xp(np, last(x), last(p), last(z), last(h), r)
    for b in range(B):
        d = [(m[0] * rate[b, 0] + m[1] * rate[b, 1]) + m[2] * rate[b, 2] for m in m_g[b].tolist()]
        assert drift[:, b].tolist() == d
        xb, pb = KF._predict_py(q_c[b].tolist(), q_g[b].tolist(), x[b].tolist(), p[b].tolist(), float(tau[b]), d)
        assert xs[:, b].tolist() == xb and ps[:, :, b].tolist() == pb
        xb, pb = KF._update_py(x[b].tolist(), p[b].tolist(), z[b].tolist(), h[b].tolist(), float(r[b]))
        assert xu[:, b].tolist() == xb and pu[:, :, b].tolist() == pb
        x1, p1 = KF.update(x[b], p[b], z[b], h[b], float(r[b]))
        assert x1.tolist() == xb and p1.tolist() == pb
