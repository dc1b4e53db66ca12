"""A node that hangs (SIGSTOP, standing in for a deadlock or a stuck driver) is found within the liveness bound.

* lockstep, one short run per node type (estimator, a camera, the plant, the controller, the recorder): no
  step progress for ``--liveness-s`` ends ``fgs run`` non-zero within the bound (plus the stop), naming the
  node in its message and ``summary.json``, with its Python stacks in its log; no process is left and the
  bag is readable;
* realtime, a camera with ``on_silent_node: continue`` (the run carries on to its end, exit 0) and the
  estimator (the default: the run ends non-zero naming it): an ERROR on /diagnostics names the node (in
  the bag).

The rules without a graph (stand-in processes, as tests/graph/test_graph_processes.py): the coordinator's
``silent_nodes``; the launcher's ``supervise`` on the coordinator's ``GRAPH_STALLED`` (the silent node, stopped,
gets its stacks dumped) and on a coordinator that is itself stopped.
"""
import json
import os
import signal
import sys
import time

import pytest

from conftest import REPO_ROOT, pids_with, wait_for

from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.graph.processes import STACKS_MARK

SCENARIO = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'
BOUND_S = 2.0           # [s] the liveness bound of these runs
STOP_ALLOWANCE_S = 8.0  # [s] after the bound: the stacks (at most 2 s), the stop (SIGINT, a node's exit), the summary


def test_silent_nodes_rule():
    from fgs_nodes.nodes.lockstep_clock import silent_nodes
    heard = {'estimator': 9.0, 'fsc1': 7.5}
    # a node never heard counts from the start (5.0); 'fsc1' heard 2.5 s ago, the estimator 1 s ago
    assert silent_nodes(heard, ['estimator', 'fsc1', 'recorder'], 10.0, 5.0, 2.0) == {'fsc1': 2.5, 'recorder': 5.0}
    assert silent_nodes(heard, ['estimator', 'fsc1'], 10.0, 9.5, 2.0) == {}   # heard before the start: from it


DEAF = f'{REPO_ROOT}/tests/helpers/deaf_node.py'   # SIGUSR1: its Python stacks (the nodes' own handler)


def _stand_ins(tmp_path, bodies, lines, events):
    from fgs_nodes.graph import NodeSpec, ros_env, spawn, write_params
    (tmp_path / 'logs').mkdir(exist_ok=True)
    out = []
    for name, body in bodies.items():
        script = tmp_path / f'{name}.sh'
        script.write_text(f'#!/bin/sh\n{body}\n')
        script.chmod(0o755)
        spec = NodeSpec(name, str(script), {'x': 1.0})
        out.append(spawn(spec, write_params(tmp_path, spec, time_mode='lockstep'), env=ros_env(0),
                         log_path=tmp_path / 'logs' / f'{name}.log',
                         on_line=lambda proc, line: lines.setdefault(proc.name, []).append(line) or events.on_line(proc, line)))
    return out


def test_supervise_a_stall_dumps_the_stacks_of_the_silent_node(tmp_path, started):
    """The coordinator's GRAPH_STALLED (exit 5) naming a node that is stopped: the run ends ``stalled`` naming it,
    its Python stacks in its log (SIGUSR1 with SIGCONT), and stop() ends it (SIGINT with SIGCONT, then on)."""
    from fgs_nodes.graph.processes import stop
    from fgs_nodes.graph.supervise import GraphEvents, supervise
    events, lines = GraphEvents(), {}
    stalled = json.dumps({'why': 'no step progress for 2.0 s', 'silent': ['estimator'], 'step': 7, 'bound_s': 2.0,
                          'nodes': {'estimator': {'silent_s': 2.1, 'last_callback': '/fgs/lockstep/ack',
                                                  'callbacks': 12, 'heard': True}}})
    (tmp_path / 'go').unlink(missing_ok=True)
    started += _stand_ins(tmp_path, {   # the coordinator stand-in says GRAPH_STALLED and exits 5 once told to
        'recorder': 'exec sleep 30', 'estimator': f'exec {sys.executable} {DEAF}',
        'lockstep_clock': f"while [ ! -e {tmp_path / 'go'} ]; do sleep 0.05; done; echo 'GRAPH_STALLED {stalled}'; exit 5"},
        lines, events)
    wait_for(lambda: 'ready' in lines.get('estimator', ()), 60, 'the stand-in to be ready')
    os.kill(started[1].pid, signal.SIGSTOP)
    (tmp_path / 'go').touch()
    out = supervise(started, events, time_mode='lockstep', timeout_s=20.0, poll_s=0.02)
    log = tmp_path / 'logs' / 'estimator.log'
    assert (out.status, out.failed) == ('stalled', ('estimator',))
    assert out.message == (f'no step progress for 2.0 s: node estimator silent for 2.1 s (its last callback '
                           f'/fgs/lockstep/ack (#12)); its Python stacks are in {log}')
    assert STACKS_MARK in log.read_text() and 'in wait_for_nothing' in log.read_text()
    stop(started, sigint_timeout_s=0.5, sigterm_timeout_s=0.5)
    assert all(p.poll() is not None for p in started)


def test_supervise_a_stopped_coordinator_ends_the_run_naming_it(tmp_path, started):
    from fgs_nodes.graph.supervise import GraphEvents, supervise
    events, lines = GraphEvents(), {}
    started += _stand_ins(tmp_path, {'recorder': 'exec sleep 30', 'estimator': 'exec sleep 30',
                                     'lockstep_clock': 'echo up; kill -STOP $$; exec sleep 30'}, lines, events)
    t0 = time.monotonic()
    out = supervise(started, events, time_mode='lockstep', timeout_s=20.0, poll_s=0.02, liveness_s=0.5)
    assert (out.status, out.failed) == ('stalled', ('lockstep_clock',)), out.message
    assert out.message.startswith('stopped (process state T) for more than the liveness bound of 0.5 s: '
                                  'node lockstep_clock silent for'), out.message
    assert time.monotonic() - t0 < 5.0


def _start(procs, ros_env, run_dir, mode, duration_s, *more):
    return procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', SCENARIO, '--out', run_dir,
                        '--duration-s', duration_s, '--time-mode', mode, '--liveness-s', BOUND_S,
                        '--domain-id', ros_env['ROS_DOMAIN_ID'], *more], env=ros_env, name='fgs_run')


def _stop_node(run_dir, node):
    """SIGSTOP of ``node`` once it runs (its start-up line is in its log) and the graph too (0.5 s later)."""
    log = run_dir / 'logs' / f'{node}.log'
    wait_for(lambda: log.is_file() and '; publishes ' in log.read_text(), 60, f'{node} to run')
    time.sleep(0.5)
    pids = wait_for(lambda: pids_with(str(run_dir / 'params' / f'{node}.yaml')), 10, f'the {node} process')
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    return time.monotonic()


@pytest.mark.parametrize('node', ['estimator', 'fsc2', 'optics_plant', 'fsm_controller', 'recorder'])
def test_lockstep_sigstop_ends_the_run_naming_the_node(tmp_path, procs, ros_env, node):
    run_dir = tmp_path / 'run'
    p = _start(procs, ros_env, run_dir, 'lockstep', 600.0)
    log = run_dir / 'logs' / 'lockstep_clock.log'
    wait_for(lambda: log.is_file() and 'GRAPH_CONNECTED' in log.read_text(), 60, 'the run to start\n' + procs.describe())
    t_stop = _stop_node(run_dir, node)
    wait_for(lambda: p.popen.poll() is not None, BOUND_S + STOP_ALLOWANCE_S + 10, 'fgs run to end\n' + procs.describe())
    took_s = time.monotonic() - t_stop
    assert p.popen.returncode == 1, p.describe()
    assert took_s <= BOUND_S + STOP_ALLOWANCE_S, f'{took_s:.1f} s'
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['failed_nodes'] == [node], summary['message']
    assert f'node {node} silent for' in summary['message'] and 'no step progress' in summary['message']
    assert f'node {node} silent for' in p.stderr()
    assert summary['stalled']['silent'] == [node] and summary['stalled']['bound_s'] == BOUND_S
    assert STACKS_MARK in (run_dir / 'logs' / f'{node}.log').read_text()
    wait_for(lambda: not pids_with(str(run_dir / 'params')), 10, 'every node to be gone')
    d = B.read_bag(run_dir / 'bag')    # readable: finalised by the recorder (or recovered, warning)
    assert len(d.attitude_step) > 0
    print(f'SIGSTOP of {node} (lockstep): fgs run ended {took_s:.1f} s later; {len(d.truth_step)} steps in the bag',
          file=sys.__stderr__)


def _liveness_errors(bag):
    out = []
    for _t, _topic, m in B.decoded(bag, topics=[T.DIAGNOSTICS]):
        out += [(s.hardware_id, s.message) for s in m.status if s.name == 'lockstep_clock/liveness' and s.level == 2]
    return out


@pytest.mark.realtime   # a wall-clock bound (2 s of silence) on every node: beside the parallel workers a starved one
@pytest.mark.parametrize('node, on_silent', [('fsc1', 'continue'), ('estimator', 'stop')])   # is named too
def test_realtime_silent_node_is_an_error_on_diagnostics(tmp_path, procs, ros_env, node, on_silent):
    run_dir = tmp_path / 'run'
    duration_s = 5.0 if on_silent == 'continue' else 60.0
    p = _start(procs, ros_env, run_dir, 'realtime', duration_s, '--set', f'on_silent_node={on_silent}')
    log = run_dir / 'logs' / 'lockstep_clock.log'
    wait_for(lambda: log.is_file() and 'GRAPH_CONNECTED' in log.read_text(), 60, 'the run to start\n' + procs.describe())
    t_stop = _stop_node(run_dir, node)
    wait_for(lambda: p.popen.poll() is not None, duration_s + 30, 'fgs run to end\n' + procs.describe())
    took_s = time.monotonic() - t_stop
    summary = json.loads((run_dir / 'summary.json').read_text())
    errors = _liveness_errors(run_dir / 'bag')
    assert [h for h, _m in errors] == [node], errors
    assert f'node {node} silent for' in errors[0][1]
    if on_silent == 'continue':
        assert p.popen.returncode == 0, p.describe()
        assert summary['stalled'] is None and summary['silent_nodes'] == [node]
    else:
        assert p.popen.returncode == 1 and summary['failed_nodes'] == [node], summary['message']
        assert took_s <= BOUND_S + STOP_ALLOWANCE_S, f'{took_s:.1f} s'
        assert STACKS_MARK in (run_dir / 'logs' / f'{node}.log').read_text()
    wait_for(lambda: not pids_with(str(run_dir / 'params')), 10, 'every node to be gone')
    print(f'SIGSTOP of {node} (realtime, {on_silent}): fgs run ended {took_s:.1f} s later', file=sys.__stderr__)
