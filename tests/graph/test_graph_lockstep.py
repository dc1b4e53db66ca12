"""The node graph in lockstep: every recorded centroid, estimate and FSM command equals
the reference engine's (<= 1e-12 abs, SI units), bags are deterministic, and no
message is lost (counts == published, sequence numbers contiguous)."""
import numpy as np
import pytest

from conftest import REPO_ROOT, allocate_domain_id

from fgs_nodes import bag as B
from fgs_nodes.bag import read_bag
from fgs_nodes.evaluate import bagmetrics
from fgs_nodes import topics as T
from fgs_nodes.core.engine import run
from fgs_nodes.graph.run import run_scenario

DURATION_S = 30.0
TOL = 1e-12


def _run(name, out_dir, duration_s=DURATION_S):
    lease = allocate_domain_id()
    try:
        s = run_scenario(f'{REPO_ROOT}/scenarios/{name}.yaml', out_dir=out_dir, domain_id=lease.domain_id,
                         duration_s=duration_s, progress=False, timeout_s=100)
    finally:
        lease.release()
    assert s.ok, f'{name}: {s.message}\n{s.data.get("exit_status")}'
    return s


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp('graph')
    return {n: _run(n, base / n) for n in ('superbit_single', 'superbit_multi', 'superbit_multi_star_loss')}


@pytest.mark.parametrize('name', ['superbit_single', 'superbit_multi', 'superbit_multi_star_loss'])
def test_lockstep_equals_reference_engine(runs, name):
    s = runs[name]
    sc = B.bag_scenario(s.bag_path)
    assert sc.duration_s == DURATION_S
    ref = run(sc)
    a = read_bag(s.bag_path)
    K = len(ref.t_s)
    assert K == 3000
    for steps in (a.truth_step, a.estimate_step, a.command_step):
        assert (steps == np.arange(K)).all()
    mm = 1e-3  # mm -> m
    assert np.abs(a.command_rad - ref.command_rad).max() <= TOL
    assert np.abs(a.integral_mm_s - ref.integral_mm_s).max() * mm <= TOL
    assert np.abs(a.truth_fsm_rad - ref.fsm_rad).max() <= TOL
    assert np.abs(a.estimate_mm - ref.estimate_mm).max() * mm <= TOL
    assert (a.estimate_valid == ref.estimate_valid).all()
    np.testing.assert_allclose(a.weights, ref.weights, rtol=0, atol=TOL)
    np.testing.assert_allclose(a.ages_s, ref.ages_s, rtol=0, atol=TOL)
    for cam, rec in ref.cameras.items():
        g = a.cameras[cam]
        assert len(g.x_mm) == len(rec.x_mm) > 0, cam
        assert (g.frame_seq == rec.frame_seq).all()
        assert (g.valid == rec.valid).all()
        for key in ('x_mm', 'y_mm'):
            assert np.abs(getattr(g, key) - getattr(rec, key)).max() * mm <= TOL, (cam, key)
        for key in ('x_px', 'y_px'):
            assert np.abs(getattr(g, key) - getattr(rec, key)).max() <= TOL, (cam, key)
        assert np.abs(g.stamp_s - rec.stamp_s).max() <= 1e-9  # ns stamps
    # the graph's metrics equal the engine's
    gm, em = bagmetrics.evaluate(read_bag(s.bag_path), scenario=sc)[0], ref.metrics()
    assert gm['sigma_sci_arcsec'] == pytest.approx(em['sigma_sci_arcsec'], rel=1e-9)


@pytest.mark.parametrize('name', ['superbit_single', 'superbit_multi', 'superbit_multi_star_loss'])
def test_no_message_lost(runs, name):
    s = runs[name]
    sc = B.bag_scenario(s.bag_path)
    K = 3000
    msgs = B.read_messages(s.bag_path)
    for topic in (T.ATTITUDE, T.PLANT_TRUTH, T.ESTIMATE, T.FSM_COMMAND):
        assert [m.step for m in msgs[topic]] == list(range(K)), topic
    assert [m.step for m in msgs[T.FSM_STATE]] == list(range(1, K + 1))
    clock_steps = [int(round((m.clock.sec + m.clock.nanosec * 1e-9) / sc.dt_s)) for m in msgs[T.CLOCK]]
    assert clock_steps == T.clock_ticks(K)
    assert len(msgs[T.SCENARIO]) == 1 and 'superbit' in msgs[T.SCENARIO][0].data
    acks = msgs[T.LOCKSTEP_ACK]
    assert len(acks) == K * len(sc.cameras)
    for cam in sc.cameras:
        mine = [a for a in acks if a.node_name == cam]
        assert sorted(a.step for a in mine) == list(range(K))
        published = max(a.frames_published for a in mine)
        seqs = sorted(m.frame_seq for m in msgs[T.centroid_topic(cam)])
        assert seqs == list(range(published)), cam   # contiguous, none lost, none doubled
    counts = B.topic_counts(s.bag_path)
    assert counts == {t: v['count'] for t, v in s.data['topics'].items()}
    assert s.data['recorder']['why'] == 'complete'
    cd = B.custom_data(s.bag_path)
    assert cd[B.SEED_KEY] == str(sc.seed) and 'superbit' in cd[B.SCENARIO_KEY]
    assert (s.run_dir / 'summary.json').is_file() and (s.run_dir / 'scenario.yaml').is_file()
    assert all((s.run_dir / 'logs' / f'{n}.log').is_file() for n in ('recorder', 'lockstep_clock', *sc.nodes))
    # each node's start-up line: what it is, its time mode, what it publishes and subscribes to
    for n in ('recorder', 'lockstep_clock', *sc.nodes):
        lines = [x for x in (s.run_dir / 'logs' / f'{n}.log').read_text().splitlines() if f'/{n}: ' in x]
        assert len(lines) == 1 and 'lockstep; publishes ' in lines[0] and '; subscribes ' in lines[0], (n, lines)
    est = next(x for x in (s.run_dir / 'logs' / 'estimator.log').read_text().splitlines() if '/estimator: ' in x)
    assert f'publishes /diagnostics, {T.ESTIMATE}' in est and T.centroid_topic('fsc2') in est, est


def test_same_seed_identical_bag(runs, tmp_path):
    again = _run('superbit_multi', tmp_path / 'again')
    a = B.raw_messages(runs['superbit_multi'].bag_path)
    b = B.raw_messages(again.bag_path)
    assert set(a) == set(b)
    for topic in a:
        ra, rb = a[topic], b[topic]
        if topic in (T.LOCKSTEP_ACK, T.DIAGNOSTICS):  # several publishers: their interleaving is delivery order
            ra, rb = sorted(ra), sorted(rb)
        assert ra == rb, topic
