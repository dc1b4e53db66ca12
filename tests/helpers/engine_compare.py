"""A lockstep bag against the reference engine: every recorded centroid, estimate (roll included),
FSM command and gyro sample equal to the engine's within ``tol`` (absolute, SI units; gyro rates
exactly), and the metrics too.
Used by the lockstep graph tests (tests/graph/test_graph_lockstep.py, test_graph_split.py)."""
import numpy as np
import pytest

from fgs_nodes import bag as B
from fgs_nodes.bag import read_bag
from fgs_nodes.core.engine import run
from fgs_nodes.evaluate import bagmetrics

MM = 1e-3  # mm -> m


def assert_bag_equals_engine(bag_path, *, tol=1e-12, steps=None):
    """Returns ``(bag arrays, engine result)`` after asserting the bag is the engine's run of its own
    scenario (``steps``: the expected number of steps, if given)."""
    sc = B.bag_scenario(bag_path)
    ref = run(sc)
    a = read_bag(bag_path)
    K = len(ref.t_s)
    if steps is not None:
        assert K == steps
    for s in (a.truth_step, a.estimate_step, a.command_step):
        assert (s == np.arange(K)).all()
    assert np.abs(a.command_rad - ref.command_rad).max() <= tol
    assert np.abs(a.integral_mm_s - ref.integral_mm_s).max() * MM <= tol
    assert np.abs(a.truth_fsm_rad - ref.fsm_rad).max() <= tol
    assert np.abs(a.estimate_mm - ref.estimate_mm).max() * MM <= tol
    assert (a.estimate_valid == ref.estimate_valid).all()
    np.testing.assert_allclose(a.weights, ref.weights, rtol=0, atol=tol)
    np.testing.assert_allclose(a.ages_s, ref.ages_s, rtol=0, atol=tol)
    assert np.isfinite(a.ages_s).all()     # a topic carries no NaN (an input without a frame yet included)
    assert np.abs(a.estimate_roll_rad - ref.roll_rad).max() <= tol
    assert (a.estimate_roll_valid == ref.roll_valid).all()
    for cam, rec in ref.cameras.items():
        g = a.cameras[cam]
        assert len(g.x_mm) == len(rec.x_mm) > 0, cam
        assert (g.frame_seq == rec.frame_seq).all()
        assert (g.valid == rec.valid).all()
        assert (g.mode == rec.mode).all(), cam                               # the guider's modes
        np.testing.assert_allclose(g.snr, rec.snr, rtol=1e-12, atol=0, err_msg=cam)
        np.testing.assert_allclose(g.flux_e, rec.flux_e, rtol=1e-12, atol=0, err_msg=cam)
        for key in ('x_mm', 'y_mm'):
            assert np.abs(getattr(g, key) - getattr(rec, key)).max() * MM <= tol, (cam, key)
        for key in ('x_px', 'y_px'):
            assert np.abs(getattr(g, key) - getattr(rec, key)).max() <= tol, (cam, key)
        assert np.abs(g.stamp_s - rec.stamp_s).max() <= 1e-9  # ns stamps
    assert len(a.gyro_t_s) == len(ref.gyro_t_s)   # a gyro's samples (none without a gyro block), bit for bit
    if len(ref.gyro_t_s):
        assert np.abs(a.gyro_t_s - ref.gyro_t_s).max() <= 1e-9  # ns stamps
        assert (a.gyro_rate_rad_s == ref.gyro_rate_rad_s).all()
    gm, em = bagmetrics.evaluate(read_bag(bag_path), scenario=sc)[0], ref.metrics()
    assert gm['sigma_sci_arcsec'] == pytest.approx(em['sigma_sci_arcsec'], rel=1e-9)
    return a, ref


def graph_run(path, out_dir, *, duration_s, timeout_s=150):
    """One lockstep-graph run of the scenario at ``path`` on its own leased ROS domain, asserted ok."""
    from conftest import allocate_domain_id
    from fgs_nodes.graph.run import run_scenario
    lease = allocate_domain_id()
    try:
        s = run_scenario(path, out_dir=out_dir, domain_id=lease.domain_id, duration_s=duration_s, progress=False,
                         timeout_s=timeout_s)
    finally:
        lease.release()
    assert s.ok, f'{path}: {s.message}\n{s.data.get("exit_status")}'
    return s


def assert_one_ack_per_step(bag_path, *, strays=()):
    """A lockstep bag's /fgs/lockstep/ack holds, per camera, one StepAck per step, in step order: stamp t_k (its log
    time too), frame_id '', step k, and the frames published by step k, i.e. the count of that camera's recorded
    centroids whose publication step (readout step + ``core.camera.delay_steps``) is at most k. The cameras send
    one ack per run of steps with the same count and the recorder fills the steps in (nodes/recorder.py); this is
    what the bag must hold whatever they send. (Fields, not bytes: CDR padding bytes are unspecified.)

    ``strays``: ``(node_name, step)`` of acks another publisher sent; each must be in the bag once, as it came
    (recorded, not filled in), and is left out of the rest."""
    from fgs_nodes import topics as T
    from fgs_nodes.core.camera import delay_steps
    from fgs_nodes.core.model import camera_params
    from fgs_nodes.core.timebase import ns_from_s, stamp_ns, step_of_stamp
    sc = B.bag_scenario(bag_path)
    msgs = B.read_messages(bag_path)
    raw = B.raw_messages(bag_path)[T.LOCKSTEP_ACK]
    by_cam, found = {}, []
    for (ts, _r), m in zip(raw, msgs[T.LOCKSTEP_ACK]):
        if (m.node_name, m.step) in strays:
            found.append((m.node_name, m.step))
        else:
            by_cam.setdefault(m.node_name, []).append((ts, m))
    assert sorted(found) == sorted(strays), 'each stray ack recorded once, as it came'
    assert set(by_cam) == set(sc.cameras)
    for cp in camera_params(sc):
        mine = by_cam[cp.name]
        assert [m.step for _, m in mine] == list(range(len(mine))), f'{cp.name}: one ack per step, in step order'
        pub = sorted(step_of_stamp(c.header.stamp, sc.dt_s) + delay_steps(cp, sc.dt_s)
                     for c in msgs[T.centroid_topic(cp.name)])
        for ts, m in mine:
            k = m.step
            want = (ns_from_s(k * sc.dt_s), ns_from_s(k * sc.dt_s), '', int(np.searchsorted(pub, k, side='right')))
            assert (ts, stamp_ns(m.header.stamp), m.header.frame_id, m.frames_published) == want, (cp.name, k)
