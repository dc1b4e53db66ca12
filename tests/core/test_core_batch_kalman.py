"""The batched Kalman filter (core/batch_kalman.py, KalmanBatch) driven directly, against the scalar filter
(core/kalman.py, KalmanFilter) fed the same events: each point's state, covariance, checkpoint and estimate to the
bit, on paths no shipped camera reaches (a frame whose exposure mid time lies before the point's checkpoint)."""
import numpy as np
import pytest

from fgs_nodes.core import kalman as KF
from fgs_nodes.core.batch_kalman import KalmanBatch
from fgs_nodes.core.gyro import GyroParams, samples_through_ns
from fgs_nodes.core.timebase import ns_from_s

from test_core_kalman import model   # the hand-built KalmanModel (no plant) of the scalar filter's tests

DT_S = 0.01
STEPS = 240
B = 3
# each point's frames at a step, by path: a late one (exposure and latency beyond the model's max_exposure_steps: its
# mid time lies before the point's checkpoint), a usual one (inside the horizon, possibly in the past), or none;
# each point takes each path in turn, and some steps have two points late at once (or one point two late frames)
LATE = [KF.Frame(0, 0, 0.0, 0.0, 0.16), KF.Frame(1, 0, 0.0, 0.0, 0.1, 3)]    # mid times t_k - 80 ms, t_k - 80 ms
USUAL = [KF.Frame(1, 0, 0.0, 0.0, 0.01), KF.Frame(0, 0, 0.0, 0.0, 0.0)]


def _models(gyro, max_exp):
    m_g = np.array([[0.0, 50.0, 0.0], [40.0, 0.0, 0.0], [0.0, 0.0, -3.0]]) if gyro is not None else None
    fsm = np.array([[[0.0, 7.0], [-9.0, 0.0]], [[0.0, 6.0], [-9.0, 0.0]]])
    return [model(positions=[(0.0, 20.0), (0.0, -20.0)], r_mm2=[1e-8 * (1 + b), 4e-8], dt_s=DT_S,
                  q_c=np.diag([1e-4 * (1 + b), 1e-4, 1e-6]), gyro=gyro,
                  m_g=None if m_g is None else m_g * (1.0 + 0.1 * b), q_gyro=1e-10 * np.eye(3), fsm=fsm,
                  p0=np.diag([1e-2] * 3 + [1e-3] * 3), max_exp=max_exp[b], correction=(1.0, -2.0))
            for b in range(B)]


def _scalar_latest(f):
    """``(t_ns, x, P)`` after the scalar filter's latest event (its checkpoint's without any)."""
    if f._keys:
        return (f._keys[-1][0], *f._nodes[-1])
    return f._cp


@pytest.mark.parametrize("gyro_hz", [100.0, 150.0, None])
@pytest.mark.parametrize("max_exp", [(1, 1, 1), (1, 3, 0)], ids=["one-horizon", "horizon-per-point"])
def test_frames_stamped_before_the_checkpoint_are_applied_there_as_the_scalar_filter_does(gyro_hz, max_exp):
    """B = 3 points on a shared gyro (100 Hz: a sample every step; 150 Hz: between steps; none: constant
    velocity), the same horizon or one per point. At some steps one point's frames are stamped before its
    checkpoint (the scalar filter applies them at the checkpoint), another's are usual and the third has none.
    After every step each point's latest event time, state, covariance, checkpoint, estimate, roll and update flag
    are the scalar filter's, bit for bit."""
    gyro = GyroParams(gyro_hz, 0.0, 0.0, 0.0, 0.0) if gyro_hz else None
    models = _models(gyro, max_exp)
    rng = np.random.default_rng(11)
    n_gyro = samples_through_ns(gyro, ns_from_s(STEPS * DT_S)) + 1 if gyro else 0
    rates = rng.normal(0.0, 1e-4, (n_gyro, B, 3)) if gyro else None
    batch = KalmanBatch(models, rates, DT_S, np)
    scalar = [KF.KalmanFilter(m) for m in models]
    j_next = 1
    paths = []     # per step, each point's path: 'late' (a frame before its checkpoint), 'usual' (frames) or ''
    for k in range(STEPS):
        t_ns = ns_from_s(k * DT_S)
        if gyro:
            for j in range(j_next, samples_through_ns(gyro, t_ns) + 1):
                for b, f in enumerate(scalar):
                    f.add_gyro(j, rates[j - 1, b])
                j_next = j + 1
        u = rng.normal(0.0, 1e-5, (B, 2))
        for b, f in enumerate(scalar):
            f.set_fsm(k, *u[b])
        turn = (k // 4) % B                      # which point is late (every 4th step: late, usual, none)
        frames = [[] for _ in range(B)]
        if k >= 10 and k % 4 == 0:
            frames[turn] = LATE[:1 + (k % 3 == 0)]
            frames[(turn + 1) % B] = USUAL[:1 + (k % 5 == 0)]
            if k % 24 == 0:                      # a second point late at the same step, with a usual frame too
                frames[(turn + 2) % B] = LATE[1:] + USUAL[1:]
        elif k % 4 == 2:                         # usual frames at every point in between
            frames = [USUAL[:1] for _ in range(B)]
        frames = [[f._replace(frame_seq=k, x_mm=float(x), y_mm=float(y))
                   for f, (x, y) in zip(fs, rng.normal(0.0, 1e-3, (len(fs), 2)))] for fs in frames]
        fb, fi, xy, ks, kr, tm = [], [], [], [], [], []
        step_paths = ["usual" if fs else "" for fs in frames]
        for b, fs in enumerate(frames):
            for fr in KF.frame_order(fs):
                k_r = k - fr.latency_steps
                k_s = k_r - int(round(fr.exposure_s / DT_S))
                t_mid = ns_from_s(0.5 * (k_s + k_r) * DT_S)
                if t_mid < scalar[b]._cp[0]:
                    step_paths[b] = "late"
                fb.append(b), fi.append(fr.input_index), xy.append((fr.x_mm, fr.y_mm))
                ks.append(k_s), kr.append(k_r), tm.append(t_mid)
        for f, fs in zip(scalar, frames):
            f.add_frames(k, fs)
        e, roll, upd = batch.step(k, u, fb, fi, np.reshape(xy, (-1, 2)), ks, kr, tm)
        paths.append(step_paths)
        t_last, x, p = batch.post[batch.slots[-1]] if batch.slots else batch.base
        for b, f in enumerate(scalar):
            t_s, x_s, p_s = _scalar_latest(f)
            assert int(t_last[b]) == t_s, (k, b)
            np.testing.assert_array_equal(x[:, b], x_s, err_msg=f"state, step {k}, point {b}")
            np.testing.assert_array_equal(p[:, :, b], p_s, err_msg=f"covariance, step {k}, point {b}")
            assert int(batch.cp_t[b]) == f._cp[0], (k, b)
            out = f.output(k * DT_S)
            np.testing.assert_array_equal(e[b], out[:2], err_msg=f"estimate, step {k}, point {b}")
            assert roll[b] == out[2] and upd[b] == (f.n_updates > 0), (k, b)
    # every point took every path, and the step pattern (late, usual, none) and two points late at once both occurred
    for b in range(B):
        assert {s[b] for s in paths} == {"late", "usual", ""}, b
    assert any(sorted(s) == ["", "late", "usual"] for s in paths)
    assert any(s.count("late") == 2 for s in paths)
