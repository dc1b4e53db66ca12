"""Node graph: each node starts with the ros2-run-style invocation and talks to the
others; a killed node ends the run non-zero naming it with the bag readable;
bad parameter values are refused with a clear message."""
import json
import os
import signal
import subprocess
import sys

import pytest

from conftest import REPO_ROOT, pids_with, wait_for

from fgs_nodes import bag as B
from fgs_nodes.bag import read_bag
from fgs_nodes import topics as T
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.graph import NodeSpec, executable, graph_nodes, write_params


def _params_file(tmp_path, name, params):
    return write_params(tmp_path, NodeSpec(name, name, params), time_mode='lockstep')


def test_nodes_start_ros2_run_style_and_talk(tmp_path, procs, ros_env):
    """Every executable under lib/fgs_nodes/, started by hand with --ros-args, forms the graph."""
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', duration_s=1.0)
    (tmp_path / 'scenario.yaml').write_text(sc.to_yaml())
    started = {}
    for spec in graph_nodes(sc, tmp_path):
        exe = executable(spec.exe)
        assert exe.parent.name == 'fgs_nodes' and exe.parent.parent.name == 'lib'
        pf = write_params(tmp_path, spec, time_mode='lockstep')
        started[spec.name] = procs.start([exe, '--ros-args', '-r', f'__node:={spec.name}', '--params-file', pf],
                                         env=ros_env, name=spec.name)
    rec, clock = started['recorder'], started['lockstep_clock']
    wait_for(lambda: rec.popen.poll() is not None and clock.popen.poll() is not None, 60,
             'recorder and clock to finish\n' + procs.describe())
    assert clock.popen.returncode == 0, procs.describe()
    assert rec.popen.returncode == 0, procs.describe()
    assert any(line.startswith('RECORDER_DONE') and '"complete"' in line for line in rec.stdout_lines())
    counts = B.topic_counts(tmp_path / 'bag')
    assert counts[T.FSM_COMMAND] == 100 and counts[T.PLANT_TRUTH] == 100 and counts[T.CLOCK] == len(T.clock_ticks(100))
    assert counts[T.centroid_topic('fsc1')] > 0 and counts[T.centroid_topic('fsc2')] > 0
    for name, p in started.items():  # the rest stop cleanly on SIGINT, like under ros2 launch
        if p.popen.poll() is None:
            p.popen.send_signal(signal.SIGINT)
    for name, p in started.items():
        assert p.popen.wait(timeout=15) == 0, f'{name}\n' + p.describe()


# one real kill per path: a lockstep participant (a camera: the one the coordinator waits for), the coordinator
# itself (its own rule in supervise), a realtime node; that a SIGKILL of every other node ends the run naming it
# is supervise's table without a graph (test_graph_processes.py::test_supervise_sigkill_of_any_node_fails_the_run_naming_it)
# [s] simulated: far longer than the run lasts before the kill; the first PROGRESS line comes at 10 % of it (in
# realtime: 3 s of wall time)
KILL_RUN_S = {'lockstep': 120.0, 'realtime': 30.0}


@pytest.mark.parametrize('mode,node', [('lockstep', 'fsc1'), ('lockstep', 'lockstep_clock'), ('realtime', 'estimator')])
def test_killed_node_ends_run_naming_it(tmp_path, procs, ros_env, mode, node, capsys):
    """SIGKILL of a node but the recorder: the run ends non-zero naming it, no orphan is left, and the
    bag is finalised with everything recorded up to the kill. (SIGKILL of the recorder itself:
    tests/graph/test_graph_crash.py; of the launcher: tests/graph/test_graph_orphans.py.)"""
    run_dir = tmp_path / 'run'
    duration_s = KILL_RUN_S[mode]
    p = procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', f'{REPO_ROOT}/scenarios/superbit_single.yaml',
                     '--out', run_dir, '--duration-s', duration_s, '--time-mode', mode,
                     '--domain-id', ros_env['ROS_DOMAIN_ID']], env=ros_env, name='fgs_run')
    log = run_dir / 'logs' / 'lockstep_clock.log'
    wait_for(lambda: log.is_file() and 'PROGRESS' in log.read_text(), 60, 'the run to make progress\n' + procs.describe())
    target = str(run_dir / 'params' / f'{node}.yaml')
    pids = wait_for(lambda: pids_with(target), 10, f'the {node} process')
    for pid in pids:   # forked by the run's fork server (its parent), its command line the executable's
        ppid = int(open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()[1])
        parent = open(f'/proc/{ppid}/cmdline', 'rb').read()
        assert b'fgs_forkserver' in parent, parent
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    wait_for(lambda: p.popen.poll() is not None, 60, 'fgs run to end\n' + procs.describe())
    assert p.popen.returncode != 0
    assert node in p.stderr(), p.describe()
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['failed_nodes'] == [node] and summary['exit_code'] != 0
    assert summary['exit_status'][node]['returncode'] == -signal.SIGKILL
    # the bag is finalised and readable up to the kill (no recovery needed), and evaluates as partial
    assert (run_dir / 'bag' / 'metadata.yaml').is_file()
    capsys.readouterr()
    d = read_bag(run_dir / 'bag')
    assert 'fgs: warning' not in capsys.readouterr().err
    assert 0 < len(d.truth_step) < duration_s / 0.01
    print(f'SIGKILL of {node} ({mode}): {sum(summary["topics"][t]["count"] for t in summary["topics"])} messages '
          f'recorded, {len(d.truth_step)} steps, {(summary.get("recorder") or {}).get("drained")} of them after the '
          f'recorder\'s stop signal', file=sys.__stderr__)
    if mode == 'lockstep':
        assert (d.truth_step == range(len(d.truth_step))).all()
        assert (d.command_step[:len(d.truth_step) - 1] == range(len(d.truth_step) - 1)).all()
    from fgs_nodes.evaluate import bagmetrics
    part = bagmetrics.evaluate(d)[0]['partial']
    assert part['planned_s'] == duration_s and 0 < part['recorded_s'] < duration_s and part['bag_recovered'] is None
    # no orphan node processes of this run
    wait_for(lambda: not pids_with(str(run_dir / 'params')), 10, 'nodes to be stopped')


def _set(params, path, value):
    *outer, last = path.split('.')
    for k in outer:
        params = params[k]
    params[last] = value


# (node, parameter path, value, what the refusal says): the schema's own checks, then the cross-key rules of
# core.checks, which the scenario loader applies too
@pytest.mark.parametrize('node,key,value,expect', [
    ('fsc1', 'rate_hz', -5.0, "parameter 'rate_hz'"),
    ('fsc1', 'role', 'boss', 'expected one of'),
    ('fsc1', 'noise_px', 'loud', "parameter 'noise_px'"),
    ('fsc1', 'rate_hz', 250.0, 'above the loop rate 1/dt_s = 100 Hz'),
    ('estimator', 'weights', [0.0, 0.0], 'expected a positive sum'),
    ('optics_plant', 'camera.fsc1.position_y_mm', 2000.0, 'not on this focal plane'),
    ('optics_plant', 'camera.fsc2.pixel_um', 0.0, "parameter 'camera.fsc2.pixel_um': Invalid parameter value (0.0)"),
])
def test_bad_parameter_refused(tmp_path, ros_env, node, key, value, expect):
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml', duration_s=1.0)
    params = sc.ros_parameters(node)
    _set(params, key, value)
    pf = _params_file(tmp_path, node, params)
    exe = sc.node_types[node]
    r = subprocess.run([str(executable(exe)), '--ros-args', '-r', f'__node:={node}', '--params-file', str(pf)],
                       env=ros_env, capture_output=True, text=True, timeout=30)
    assert r.returncode != 0
    assert expect in r.stderr + r.stdout, r.stderr


def test_non_finite_parameter_refused(tmp_path, ros_env):
    """A params file written by hand with .nan: the node refuses it (the launcher never writes one). On a
    parameter with no declared range (position_x_mm), it is the schema's own check that refuses it."""
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml', duration_s=1.0)
    pf = _params_file(tmp_path, 'fsc1', sc.ros_parameters('fsc1'))
    text = pf.read_text()
    assert 'position_x_mm: 0.0' in text
    pf.write_text(text.replace('position_x_mm: 0.0', 'position_x_mm: .nan'))
    r = subprocess.run([str(executable('fsc_camera')), '--ros-args', '-r', '__node:=fsc1', '--params-file', str(pf)],
                       env=ros_env, capture_output=True, text=True, timeout=30)
    assert r.returncode != 0
    assert "position_x_mm: expected a finite number, got nan" in r.stderr + r.stdout, r.stderr


def test_missing_required_parameter_refused(tmp_path, ros_env):
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml', duration_s=1.0)
    params = sc.ros_parameters('estimator')
    del params['decay_s']
    pf = _params_file(tmp_path, 'estimator', params)
    r = subprocess.run([str(executable('estimator')), '--ros-args', '--params-file', str(pf)],
                       env=ros_env, capture_output=True, text=True, timeout=30)
    assert r.returncode != 0
    assert "parameter 'decay_s' is required" in r.stderr + r.stdout, r.stderr
