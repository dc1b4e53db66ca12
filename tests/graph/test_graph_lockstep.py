"""The node graph in lockstep: every recorded centroid, estimate (its roll included) and FSM command
equals the reference engine's (<= 1e-12 abs, SI units), bags are deterministic (the same seed run
twice: alone and in a namespace), and no message is lost (counts == published, sequence numbers
contiguous). Single, multi, multi with a lost star, and
the rigid-body estimator on three guide cameras (``gigabit_asym_rigid``, issue 12)."""
import numpy as np
import pytest

from conftest import REPO_ROOT, allocate_domain_id
from engine_compare import assert_bag_equals_engine, assert_one_ack_per_step, graph_run

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.graph.run import run_scenario

DURATION_S = 13.0   # covers superbit_multi_star_loss's losses (4-7 s, 10-12 s) and the return after them
STEPS = int(DURATION_S * 100)
TOL = 1e-12
NAMES = ('superbit_single', 'superbit_multi', 'superbit_multi_star_loss', 'gigabit_asym_rigid')


def _run(name, out_dir, duration_s=DURATION_S):
    return graph_run(f'{REPO_ROOT}/scenarios/{name}.yaml', out_dir, duration_s=duration_s, timeout_s=100)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp('graph')
    return {n: _run(n, base / n) for n in NAMES}


@pytest.mark.parametrize('name', NAMES)
def test_lockstep_equals_reference_engine(runs, name):
    s = runs[name]
    sc = B.bag_scenario(s.bag_path)
    assert sc.duration_s == DURATION_S
    a, ref = assert_bag_equals_engine(s.bag_path, tol=TOL, steps=STEPS)
    if a.estimate_mode == 'rigid':
        assert sc.cameras == ['fsc1', 'fsc2', 'fsc3'] and ref.roll_valid.all()
        assert np.abs(ref.roll_rad).max() > 0  # a real roll estimate, not the 0 of a mode without one
    else:
        assert not ref.roll_valid.any() and not ref.roll_rad.any()


@pytest.mark.parametrize('name', NAMES)
def test_no_message_lost(runs, name):
    s = runs[name]
    sc = B.bag_scenario(s.bag_path)
    K = STEPS
    msgs = B.read_messages(s.bag_path)
    for topic in (T.ATTITUDE, T.PLANT_TRUTH, T.ESTIMATE, T.FSM_COMMAND):
        assert [m.step for m in msgs[topic]] == list(range(K)), topic
    assert [m.step for m in msgs[T.FSM_STATE]] == list(range(1, K + 1))
    clock_steps = [int(round((m.clock.sec + m.clock.nanosec * 1e-9) / sc.dt_s)) for m in msgs[T.CLOCK]]
    assert clock_steps == T.clock_ticks(K)
    assert len(msgs[T.SCENARIO]) == 1 and sc.name in msgs[T.SCENARIO][0].data
    acks = msgs[T.LOCKSTEP_ACK]
    assert len(acks) == K * len(sc.cameras)
    assert_one_ack_per_step(s.bag_path)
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
    assert cd[B.SEED_KEY] == str(sc.seed) and sc.name in cd[B.SCENARIO_KEY]
    assert (s.run_dir / 'summary.json').is_file() and (s.run_dir / 'scenario.yaml').is_file()
    assert all((s.run_dir / 'logs' / f'{n}.log').is_file() for n in ('recorder', 'lockstep_clock', *sc.nodes))
    # each node's start-up line: what it is, its time mode, what it publishes and subscribes to
    for n in ('recorder', 'lockstep_clock', *sc.nodes):
        lines = [x for x in (s.run_dir / 'logs' / f'{n}.log').read_text().splitlines() if f'/{n}: ' in x]
        assert len(lines) == 1 and 'lockstep; publishes ' in lines[0] and '; subscribes ' in lines[0], (n, lines)
    est = next(x for x in (s.run_dir / 'logs' / 'estimator.log').read_text().splitlines() if '/estimator: ' in x)
    assert f'publishes /diagnostics, {T.ESTIMATE}' in est and all(T.centroid_topic(c) in est for c in sc.cameras), est
    if name == 'gigabit_asym_rigid':
        assert 'rigid-body over fsc1, fsc2, fsc3' in est, est
        assert {m.camera_id for m in msgs[T.centroid_topic('fsc3')]} == {4}   # 3 is the RSC's


def _same_bag(a_path, b_path):
    a, b = B.raw_messages(a_path), B.raw_messages(b_path)
    assert set(a) == set(b)
    for topic in a:
        ra, rb = a[topic], b[topic]
        if topic in (T.LOCKSTEP_ACK, T.DIAGNOSTICS):  # several publishers: their interleaving is delivery order
            ra, rb = sorted(ra), sorted(rb)
        assert ra == rb, topic


def test_two_graphs_on_one_domain_in_two_namespaces(runs, tmp_path):
    """Issue 15: superbit_single under /bench_a and superbit_multi under /bench_b, at the same time on one
    ROS domain, record the same bags (canonical topic names) as the two runs made alone in the root
    namespace: nothing of one graph reaches the other. So the same seed gives the identical bag (every
    message's bytes, in order; only the interleaving of several publishers' topics is delivery order), run
    again: two runs of each scenario, not one of them alone. The superbit_multi graph here starts each node as
    its own executable (``FGS_FORKSERVER=0``), the module's run forks them (the fork server, the default): the
    same bag either way."""
    import threading
    from fgs_nodes.graph.forkserver import FORKSERVER_ENV
    lease = allocate_domain_id()
    out = {}

    def one(name, ns):
        out[name] = run_scenario(f'{REPO_ROOT}/scenarios/{name}.yaml', out_dir=tmp_path / name, namespace=ns,
                                 domain_id=lease.domain_id, duration_s=DURATION_S, progress=False, timeout_s=200,
                                 extra_env={FORKSERVER_ENV: '0'} if name == 'superbit_multi' else None)
    try:
        threads = [threading.Thread(target=one, args=a) for a in (('superbit_single', 'bench_a'),
                                                                 ('superbit_multi', '/bench_b'))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        lease.release()
    for name, ns in (('superbit_single', '/bench_a'), ('superbit_multi', '/bench_b')):
        s = out[name]
        assert s.ok, f'{name}: {s.message}\n{s.data.get("exit_status")}'
        assert s.data['namespace'] == ns and s.data['domain_id'] == lease.domain_id
        assert (s.run_dir / 'logs' / 'fgs_forkserver.log').is_file() == (name != 'superbit_multi')
        log = (s.run_dir / 'logs' / 'estimator.log').read_text()
        assert f'{ns}/estimator: ' in log and f'publishes {ns}/diagnostics, {ns}{T.ESTIMATE}' in log
        _same_bag(runs[name].bag_path, s.bag_path)
