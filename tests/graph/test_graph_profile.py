"""``FGS_PROFILE_DIR`` (benchmarks/profile_graph.py): every process of a run leaves its cProfile of the spin and
the samples it received per topic; in lockstep a per-step topic's samples are blocks of steps, far fewer than
the bag's messages."""
import json
import pstats

from conftest import REPO_ROOT, allocate_domain_id

from fgs_nodes import bag as B
from fgs_nodes import topics as T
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
        # lockstep: samples are counted on the wire, and a per-step topic's samples are blocks of steps
        # (topics.STEP_TOPICS): the bag has every step, the wire far fewer samples
        if p.stem == COMPOSED_NODE:
            # the disturbance sends its steps at each /clock tick (every 50 steps): 300 steps in at most 7 blocks
            assert counts['/fgs/disturbance/attitude'] == 300
            assert 1 <= got[('optics_plant', '/fgs/disturbance/attitude/block')] <= len(T.clock_ticks(300))
            # the loop sends a block per camera frame or so (8 + 20 Hz: 84 frames in 3 s), not one per step
            assert got[('fsc1', '/fgs/plant/truth/block')] == got[('fsc2', '/fgs/plant/truth/block')] < 150
            assert 0 < got[('fsm_controller', '/fgs/estimator/estimate/block')] < 150
            assert 0 < got[('optics_plant', '/fgs/fsm/state/block')] < 150
        if p.stem == 'recorder':
            assert counts['/fgs/fsm/state'] == 300 and 0 < got[('recorder', '/fgs/fsm/state/block')] < 150
