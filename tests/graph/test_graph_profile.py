"""``FGS_PROFILE_DIR`` (benchmarks/profile_graph.py): every process of a run leaves its cProfile of the spin and
the samples it received per topic; in lockstep a per-step topic's samples are blocks of steps, far fewer than
the bag's messages."""
import json
import pstats

import pytest

from conftest import REPO_ROOT, allocate_domain_id

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.graph.run import COMPOSED_NODE, run_scenario
from fgs_nodes.nodes.profiling import PROFILE_ENV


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
            # the cameras take their truth from the plant's camera blocks (topics.CAMERA_TRUTH), not the PlantTruth's
            assert got[('fsc1', '/fgs/plant/camera_truth/block')] == got[('fsc2', '/fgs/plant/camera_truth/block')] < 150
            assert ('fsc1', '/fgs/plant/truth/block') not in got
            assert 0 < got[('fsm_controller', '/fgs/estimator/estimate/block')] < 150
            assert 0 < got[('optics_plant', '/fgs/fsm/state/block')] < 150
        if p.stem == 'recorder':
            assert counts['/fgs/fsm/state'] == 300 and 0 < got[('recorder', '/fgs/fsm/state/block')] < 150
            assert counts['/fgs/plant/truth'] == 300 and 0 < got[('recorder', '/fgs/plant/truth/block')] < 150
            assert '/fgs/plant/camera_truth' not in counts   # not recorded


def test_every_node_traces_its_callbacks_and_publishes_and_a_frame_adds_up(tmp_path):
    """``FGS_TRACE_DIR`` (benchmarks/chain_trace.py): every node of a lockstep run leaves its trace, and the loop's
    frames are followed through it, each the sum of its segments, none negative."""
    from fgs_nodes.trace import CHAIN_SEGMENTS, TRACE_ENV, frame_chain, read_traces
    lease = allocate_domain_id()
    try:
        s = run_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', out_dir=tmp_path / 'run', duration_s=4.0,
                         domain_id=lease.domain_id, progress=False, timeout_s=120,
                         extra_env={TRACE_ENV: str(tmp_path / 'trace')})
    finally:
        lease.release()
    assert s.ok, s.message
    traces = read_traces(tmp_path / 'trace')
    assert sorted(traces) == sorted(['disturbance', 'estimator', 'fsc1', 'fsc2', 'fsm_controller', 'lockstep_clock',
                                     'optics_plant', 'recorder'])
    for node, events in traces.items():
        kinds = {e for _t, e, _tp in events}
        assert {'cb0', 'cb1'} <= kinds or node == 'lockstep_clock' and 'pub0' in kinds, node
    counts = B.topic_counts(s.bag_path)
    est_pubs = [t for t, e, tp in traces['estimator'] if e == 'pub0' and tp == T.ESTIMATE]
    assert 0 < len(est_pubs) < counts[T.ESTIMATE]   # a block per frame or so, not one per step
    chain = frame_chain(traces, ['fsc1', 'fsc2'])
    assert len(chain['frame']) >= 0.5 * 0.6 * len(est_pubs)   # most of the middle 60 % followed
    for i, frame_us in enumerate(chain['frame']):
        parts = [chain[name][i] for name, _ in CHAIN_SEGMENTS]
        assert min(parts) >= 0 and abs(sum(parts) - frame_us) < 1e-6, (i, parts, frame_us)


def test_a_bad_trace_folder_stops_the_run_before_anything_starts(tmp_path):
    from fgs_nodes.trace import TRACE_ENV
    (tmp_path / 'file').write_text('')
    with pytest.raises(ValueError, match=f'{TRACE_ENV}=.*: cannot create or write the trace folder'):
        run_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', out_dir=tmp_path / 'run', duration_s=1.0,
                     progress=False, extra_env={TRACE_ENV: str(tmp_path / 'file' / 'x')})
    assert not (tmp_path / 'run').exists()


NODE_CHILD = r'''
import sys
import rclpy
from fgs_nodes.nodes.recorder import Recorder
rclpy.init(args=['--ros-args', '-p', f'scenario_file:={sys.argv[1]}', '-p', f'bag_path:={sys.argv[2]}'])
Recorder()
'''


def test_a_node_that_cannot_write_its_trace_says_so_in_one_line(tmp_path, ros_env):
    """A node started on its own (ros2 run) with an unusable FGS_TRACE_DIR: one line naming it, exit 1, no
    traceback."""
    import subprocess
    import sys
    from fgs_nodes.core.scenario import load_scenario
    from fgs_nodes.trace import TRACE_ENV
    sc = tmp_path / 'scenario.yaml'
    sc.write_text(load_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', duration_s=1.0).to_yaml())
    (tmp_path / 'file').write_text('')
    r = subprocess.run([sys.executable, '-c', NODE_CHILD, str(sc), str(tmp_path / 'bag')],
                       env={**ros_env, TRACE_ENV: str(tmp_path / 'file' / 'x')}, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f'{TRACE_ENV}: cannot write the trace' in r.stderr and 'Traceback' not in r.stderr, r.stderr
    assert not (tmp_path / 'bag').exists()
