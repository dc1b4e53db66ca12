"""The node graph in lockstep with a gyro and the gyro-aided Kalman estimator (issue 12): the gyro node's
samples, every centroid, estimate (roll included) and FSM command equal the reference engine's, bit for bit
(``engine_compare.assert_bag_equals_engine``), and no gyro sample is lost. Three runs: the two shipped
kalman scenarios, and SuperBIT with a 150 Hz gyro (its samples fall between the 0.01 s steps) and 30 ms
exposures (every frame is applied 15 ms in the past: the filter's re-filtering path)."""
import numpy as np
import pytest

from conftest import REPO_ROOT
from engine_compare import assert_bag_equals_engine, graph_run

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.core.gyro import GyroParams, run_samples, sample_ns

DURATION_S = 6.0    # [s] ~50 FSC1 and ~120 FSC2 frames, 600-900 gyro samples a run: every path of the filter
STEPS = 600
NAMES = ('superbit_kalman', 'gigabit_asym_kalman', 'superbit_kalman_past_frames')

PAST_FRAMES = f"""scenario:
  extends: {REPO_ROOT}/scenarios/superbit_kalman.yaml
  name: superbit_kalman_past_frames
fsc1:
  ros__parameters:
    exposure_s: 0.03
fsc2:
  ros__parameters:
    exposure_s: 0.03
gyro:
  ros__parameters:
    rate_hz: 150.0
"""


def _run(path, out_dir):
    return graph_run(path, out_dir, duration_s=DURATION_S)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp('graph_kalman')
    (base / 'past.yaml').write_text(PAST_FRAMES)
    paths = {'superbit_kalman': f'{REPO_ROOT}/scenarios/superbit_kalman.yaml',
             'gigabit_asym_kalman': f'{REPO_ROOT}/scenarios/gigabit_asym_kalman.yaml',
             'superbit_kalman_past_frames': str(base / 'past.yaml')}
    return {n: _run(paths[n], base / n) for n in NAMES}


@pytest.mark.parametrize('name', NAMES)
def test_lockstep_kalman_equals_reference_engine(runs, name):
    s = runs[name]
    a, ref = assert_bag_equals_engine(s.bag_path, tol=1e-12, steps=STEPS)
    assert a.estimate_mode == 'kalman'
    assert ref.estimate_valid.all() and ref.roll_valid.all() and np.abs(ref.roll_rad).max() > 1e-4
    assert len(ref.gyro_t_s) > 0
    assert s.data['rejected_messages'] == 0


@pytest.mark.parametrize('name', NAMES)
def test_every_gyro_sample_recorded_as_rep145_imu(runs, name):
    s = runs[name]
    sc = B.bag_scenario(s.bag_path)
    gp = GyroParams.from_params(sc.nodes['gyro'])
    J = run_samples(gp, STEPS, sc.dt_s)
    assert J == int(gp.rate_hz * (STEPS - 1) * sc.dt_s + 1e-9)
    msgs = B.read_messages(s.bag_path)[T.GYRO]
    assert [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in msgs] == [sample_ns(gp, j) for j in
                                                                                   range(1, J + 1)]
    var = gp.sample_sigma_rad_per_s ** 2
    for m in msgs[:5] + msgs[-5:]:
        assert m.header.frame_id == 'gondola'
        assert m.orientation_covariance[0] == -1.0 and m.linear_acceleration_covariance[0] == -1.0   # REP-145
        assert list(m.angular_velocity_covariance) == [var, 0, 0, 0, var, 0, 0, 0, var]
    log = (s.run_dir / 'logs' / 'gyro.log').read_text()
    assert f'rate gyro, {gp.rate_hz:g} Hz' in log and f'{J} samples, lockstep; publishes {T.GYRO}; subscribes {T.CLOCK}' in log
    est = next(x for x in (s.run_dir / 'logs' / 'estimator.log').read_text().splitlines() if '/estimator: ' in x)
    assert 'Kalman filter over' in est and T.GYRO in est and T.FSM_STATE in est, est
