"""``FGS_PROFILE_DIR`` (benchmarks/profile_graph.py): every process of a run leaves its cProfile of the spin and
the messages it received per topic, and the counts are the bag's (each subscription gets every message)."""
import json
import pstats

from conftest import REPO_ROOT, allocate_domain_id

from fgs_nodes import bag as B
from fgs_nodes.graph.run import COMPOSED_NODE, run_scenario
from fgs_nodes.nodes.base import PROFILE_ENV


def test_every_process_profiles_its_spin_and_counts_what_it_received(tmp_path):
    lease = allocate_domain_id()
    try:
        s = run_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', out_dir=tmp_path / 'run', duration_s=3.0,
                         domain_id=lease.domain_id, progress=False, timeout_s=120, compose=True,
                         extra_env={PROFILE_ENV: str(tmp_path / 'prof')})
    finally:
        lease.release()
    assert s.ok, s.message
    assert sorted(p.stem for p in (tmp_path / 'prof').glob('*.prof')) == sorted([COMPOSED_NODE, 'lockstep_clock',
                                                                                'recorder'])
    counts = B.topic_counts(s.bag_path)
    for p in (tmp_path / 'prof').glob('*.prof'):
        assert pstats.Stats(str(p)).total_tt > 0
        c = json.loads(p.with_suffix('.json').read_text())
        assert c['process_cpu_s'] >= c['spin_thread_cpu_s'] > 0
        got = {(n, t): k for n, t, k in c['received']}
        if p.stem == COMPOSED_NODE:     # the plant takes every attitude, each camera every truth
            assert got[('optics_plant', '/fgs/disturbance/attitude')] == counts['/fgs/disturbance/attitude'] == 300
            assert got[('fsc1', '/fgs/plant/truth')] == got[('fsc2', '/fgs/plant/truth')] <= counts['/fgs/plant/truth']
            assert got[('fsm_controller', '/fgs/estimator/estimate')] == counts['/fgs/estimator/estimate']
        if p.stem == 'recorder':
            assert got[('recorder', '/fgs/fsm/state')] == counts['/fgs/fsm/state']
