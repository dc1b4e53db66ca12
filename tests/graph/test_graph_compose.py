"""``fgs run --compose`` (issue 13): every scenario node in one process on one executor, the recorder and the
coordinator processes of their own. The bag is bit-equal to the reference engine's run (<= 1e-12 abs, SI
units), as the separate processes' is; the launcher sees three processes, which all end with code 0; the
composed process logs every node's start-up line; a bad node parameter stops it with the node's message."""
from conftest import REPO_ROOT
from engine_compare import assert_bag_equals_engine

from fgs_nodes.graph.specs import node_command, write_params
from fgs_nodes.graph.run import COMPOSED_NODE, graph_nodes, load_run_scenario

DURATION_S = 10.0


def test_composed_lockstep_equals_reference_engine(tmp_path):
    from conftest import allocate_domain_id
    from fgs_nodes.graph.run import run_scenario
    lease = allocate_domain_id()
    try:   # the gyro-aided Kalman scenario: every node type of a scenario (gyro included) in the one process
        s = run_scenario(f'{REPO_ROOT}/scenarios/superbit_kalman.yaml', out_dir=tmp_path / 'run',
                         domain_id=lease.domain_id, duration_s=DURATION_S, progress=False, timeout_s=150,
                         compose=True)
    finally:
        lease.release()
    assert s.ok, s.message
    assert set(s.data['exit_status']) == {'recorder', COMPOSED_NODE, 'lockstep_clock'}
    assert all(v['returncode'] == 0 for v in s.data['exit_status'].values()), s.data['exit_status']
    assert_bag_equals_engine(s.bag_path, tol=1e-12, steps=1000)
    log = (s.run_dir / 'logs' / f'{COMPOSED_NODE}.log').read_text()
    for node in ('disturbance', 'optics_plant', 'fsc1', 'fsc2', 'gyro', 'estimator', 'fsm_controller'):
        assert f'[{node}]: /{node}: ' in log, node
    assert 'Traceback' not in log


def test_the_composed_process_holds_every_scenario_node_with_its_own_params(tmp_path):
    sc = load_run_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml')
    specs = graph_nodes(sc, tmp_path, namespace='/bench1', compose=True)
    assert [x.name for x in specs] == ['recorder', COMPOSED_NODE, 'lockstep_clock']
    comp = specs[1]
    separate = graph_nodes(sc, tmp_path, namespace='/bench1')[1:-1]
    assert comp.children == tuple(separate) and comp.exe == 'composed'
    files = [write_params(tmp_path, c, time_mode='lockstep') for c in comp.children]
    cmd = node_command(comp, files)
    assert cmd[0].endswith('/composed') and cmd[-2:] == ['--namespace', '/bench1']
    assert cmd[1:-2] == [a for c, f in zip(comp.children, files) for a in ('--node', f'{c.name}={c.exe}={f}')]


def test_a_bad_node_parameter_stops_the_composed_process_with_its_message(tmp_path):
    import subprocess
    sc = load_run_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml')
    comp = graph_nodes(sc, tmp_path, compose=True)[1]
    files = [write_params(tmp_path, c, time_mode='lockstep') for c in comp.children]
    bad = next(f for c, f in zip(comp.children, files) if c.name == 'estimator')
    bad.write_text(bad.read_text().replace('mode: multi', 'mode: psychic'))
    from conftest import allocate_domain_id
    from fgs_nodes.graph.specs import ros_env
    lease = allocate_domain_id()
    try:
        r = subprocess.run(node_command(comp, files), env=ros_env(lease.domain_id), capture_output=True, text=True,
                           timeout=60)
    finally:
        lease.release()
    assert r.returncode == 1, (r.returncode, r.stderr[-2000:])
    assert "estimator: parameter 'mode'" in r.stderr and 'psychic' in r.stderr
