"""The node-start API (fgs_nodes.graph.processes) on its own, with tiny sh scripts
standing in for nodes: the ROS environment, the params file and its use_sim_time
rule, spawn (command line, merged log, echo), stop's SIGINT -> SIGTERM -> SIGKILL,
supervise's outcomes, and the ROS 2 launch file's use of the same functions."""
import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import types
from pathlib import Path

import pytest
import yaml

from conftest import REPO_ROOT, wait_for

from fgs_nodes.graph import (GraphEvents, NodeSpec, domain_holder, graph_nodes, load_run_scenario, ros_env, spawn, stop,
                             supervise, uses_sim_time, write_params)
from fgs_nodes.graph.specs import node_command, params_document

LONG = 'exec sleep 30'  # a node that runs until stopped (sleep dies on SIGINT)


def _script(tmp_path, name, body):
    p = tmp_path / 'bin' / f'{name}.sh'
    p.parent.mkdir(exist_ok=True)
    p.write_text('#!/bin/sh\n' + body + '\n')
    p.chmod(0o755)
    return p


def _start(tmp_path, bodies, events=None, lines=None, echo=False):
    """Spawn one script per {name: sh body}; returns the processes (in order)."""
    (tmp_path / 'logs').mkdir(exist_ok=True)

    def on_line(proc, line):
        if lines is not None:
            lines.setdefault(proc.name, []).append(line)
        return events.on_line(proc, line) if events is not None else not line.startswith('quiet')
    out = []
    for name, body in bodies.items():
        spec = NodeSpec(name, str(_script(tmp_path, name, body)), {'x': 1.0})
        pf = write_params(tmp_path, spec, time_mode='lockstep')
        out.append(spawn(spec, pf, env=ros_env(0), log_path=tmp_path / 'logs' / f'{name}.log', echo=echo,
                         on_line=on_line))
    return out


# ---------------------------------------------------------------- ros_env

def test_ros_env_defaults(monkeypatch):
    monkeypatch.delenv('RMW_IMPLEMENTATION', raising=False)
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    monkeypatch.delenv('OPENBLAS_NUM_THREADS', raising=False)
    monkeypatch.setenv('FGS_TEST_MARKER', 'kept')
    env = ros_env(17)
    assert env['ROS_DOMAIN_ID'] == '17'
    assert env['PYTHONUNBUFFERED'] == '1'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert env['OPENBLAS_NUM_THREADS'] == '1'        # no BLAS thread pool per node process
    assert env['FGS_TEST_MARKER'] == 'kept'          # os.environ is the base
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in os.environ  # ... and is not changed


def test_ros_env_keeps_users_choice_and_extra_wins(monkeypatch):
    monkeypatch.setenv('RMW_IMPLEMENTATION', 'rmw_cyclonedds_cpp')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('ROS_DOMAIN_ID', '99')
    monkeypatch.setenv('OPENBLAS_NUM_THREADS', '2')
    env = ros_env(3, extra={'FGS_X': 5, 'PYTHONUNBUFFERED': '0'})
    assert env['OPENBLAS_NUM_THREADS'] == '2'
    assert env['RMW_IMPLEMENTATION'] == 'rmw_cyclonedds_cpp'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert env['ROS_DOMAIN_ID'] == '3'               # the run's id, not the shell's
    assert env['FGS_X'] == '5' and env['PYTHONUNBUFFERED'] == '0'
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env   # not Fast DDS: no profile


@pytest.mark.parametrize('extra', [{}, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}])
def test_ros_env_gives_fast_dds_its_profile(monkeypatch, extra):
    """Fast DDS nodes get the run's profile, a 100 ms writer heartbeat and nothing tied to a domain (no
    initial peers: a bridge joining a second domain with it must not announce itself on the first);
    a user's own profile wins."""
    import xml.etree.ElementTree as ET
    monkeypatch.delenv('RMW_IMPLEMENTATION', raising=False)
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    path = ros_env(41, extra=extra)['FASTRTPS_DEFAULT_PROFILES_FILE']
    assert path == ros_env(42)['FASTRTPS_DEFAULT_PROFILES_FILE']
    doc = ET.parse(path).getroot()
    ns = {'d': 'http://www.eprosima.com'}
    assert doc.findall('.//d:participant', ns) == [] and doc.findall('.//d:initialPeersList', ns) == []
    hb = doc.find('.//d:data_writer[@is_default_profile="true"]/d:times/d:heartbeatPeriod', ns)
    assert (int(hb.find('d:sec', ns).text), int(hb.find('d:nanosec', ns).text)) == (0, 100_000_000)
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/my/profile.xml')
    assert ros_env(41, extra=extra)['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/my/profile.xml'


def test_a_local_node_also_gets_initial_peers_on_its_domain_alone(monkeypatch):
    """A node the launcher starts here (no prefix) on a localhost run: the heartbeat and initial peers at the
    discovery ports of participant ids 0-31 of its domain (7400 + 250 domain + 10 + 2 id); not with
    another discovery range or a user's profile."""
    import xml.etree.ElementTree as ET
    from fgs_nodes.graph.specs import local_node_env
    monkeypatch.delenv('RMW_IMPLEMENTATION', raising=False)
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    ns = {'d': 'http://www.eprosima.com'}
    doc = ET.parse(local_node_env(ros_env(41))['FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()
    ports = [int(p.text) for p in doc.findall('.//d:initialPeersList/d:locator/d:udpv4/d:port', ns)]
    assert ports == [7400 + 250 * 41 + 10 + 2 * i for i in range(32)]
    assert doc.find('.//d:data_writer/d:times/d:heartbeatPeriod/d:nanosec', ns).text == '100000000'
    subnet = ros_env(41, extra={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert local_node_env(subnet) == subnet
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/my/profile.xml')
    assert local_node_env(ros_env(41))['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/my/profile.xml'


# ---------------------------------------------------------------- write_params

@pytest.mark.parametrize('node,mode,sim', [
    ('estimator', 'lockstep', True), ('recorder', 'lockstep', True), ('lockstep_clock', 'lockstep', False),
    ('estimator', 'realtime', False), ('lockstep_clock', 'realtime', False),
])
def test_write_params_file_and_use_sim_time(tmp_path, node, mode, sim):
    spec = NodeSpec(node, node, {'rate_hz': 12.5, 'camera_names': ['fsc1', 'fsc2'], 'empty': []})
    pf = write_params(tmp_path / 'run', spec, time_mode=mode)
    assert pf == tmp_path / 'run' / 'params' / f'{node}.yaml'
    doc = yaml.safe_load(pf.read_text())
    assert doc == {'/**': {'ros__parameters': {'rate_hz': 12.5, 'camera_names': ['fsc1', 'fsc2'],
                                              'use_sim_time': sim}}}
    assert uses_sim_time(node, mode) is sim
    assert spec.params == {'rate_hz': 12.5, 'camera_names': ['fsc1', 'fsc2'], 'empty': []}  # not changed


def test_params_document_nests_drops_empty_lists_and_refuses_non_finite():
    doc = params_document('optics_plant', {'a_mm': 1.5, 'science_x_mm': [], 'names': ('x',),
                                           'camera': {'fsc1': {'pixel_um': 3.45, 'role': 'passive'}}},
                          use_sim_time=True)
    assert doc == {'/**': {'ros__parameters': {'a_mm': 1.5, 'names': ['x'], 'camera': {
        'fsc1': {'pixel_um': 3.45, 'role': 'passive'}}, 'use_sim_time': True}}}
    with pytest.raises(ValueError, match=r'optics_plant: parameter camera.fsc1.pixel_um: non-finite value nan'):
        params_document('optics_plant', {'camera': {'fsc1': {'pixel_um': float('nan')}}}, use_sim_time=False)
    with pytest.raises(ValueError, match=r'disturbance: parameter roll_amplitudes_arcsec: non-finite'):
        params_document('disturbance', {'roll_amplitudes_arcsec': [1.0, float('inf')]}, use_sim_time=False)


def test_write_params_refuses_unknown_time_mode(tmp_path):
    with pytest.raises(ValueError, match='lockstep or realtime'):
        write_params(tmp_path, NodeSpec('estimator', 'estimator', {}), time_mode='fast')


# ---------------------------------------------------------------- spawn, stop

def test_a_log_that_cannot_be_written_does_not_block_the_node(tmp_path, started, capsys):
    """Disk full under the run folder: the log (here /dev/full, every write ENOSPC) is dropped with one line,
    and the node's output is still drained, so a node printing more than a pipe holds (64 KiB) still ends."""
    seen = []
    spec = NodeSpec('chatty', str(_script(tmp_path, 'chatty', 'seq 1 40000; echo PROGRESS {}; exit 0')), {'x': 1.0})
    pf = write_params(tmp_path, spec, time_mode='lockstep')
    p = spawn(spec, pf, env=ros_env(0), log_path='/dev/full', on_line=lambda proc, line: seen.append(line) or True)
    started.append(p)
    wait_for(lambda: p.poll() is not None, 20, 'the node to end (it blocks if its output is not drained)')
    p.close()
    assert p.poll() == 0 and len(seen) == 40001 and seen[-1] == 'PROGRESS {}'
    assert capsys.readouterr().err.count('[chatty] log /dev/full not written further: [Errno 28]') == 1


def test_spawn_runs_ros2_run_style_with_merged_log_and_echo(tmp_path, started, capsys):
    started += _start(tmp_path, {'talker': 'echo "$@"; echo quiet line; echo to-stderr >&2; exit 4'}, echo=True)
    p = started[0]
    wait_for(lambda: p.poll() is not None, 10, 'the script to exit')
    p.close()
    assert p.poll() == 4
    log = (tmp_path / 'logs' / 'talker.log').read_text().splitlines()
    pf = tmp_path / 'params' / 'talker.yaml'
    assert log[0] == f'--ros-args -r __node:=talker --params-file {pf}'
    assert set(log[1:]) == {'quiet line', 'to-stderr'}      # stderr is in the log too
    err = capsys.readouterr().err
    assert '[talker] to-stderr' in err and '[talker] --ros-args' in err
    assert 'quiet line' not in err                            # on_line returned False: not echoed



ECHO_NODES, ECHO_LINES = 4, 3000   # with print's separate newline, 8 to 2356 of these 12000 lines were not whole


def test_the_echo_of_nodes_printing_at_once_keeps_every_line_whole(tmp_path, started, capfd):
    """Each process has its own pump thread; their echoes never join two nodes' lines into one."""
    loop = f'i=0; while [ $i -lt {ECHO_LINES} ]; do echo "line $i"; i=$((i+1)); done'
    started += _start(tmp_path, {f'n{i}': loop for i in range(ECHO_NODES)}, echo=True)
    for p in started:
        wait_for(lambda: p.poll() is not None, 30, f'{p.name} to exit')
        p.close()
    lines = capfd.readouterr().err.split('\n')
    assert lines[-1] == ''   # the output ends with a newline
    bad = [line for line in lines[:-1] if not re.fullmatch(r'\[n\d\] line \d+', line)]
    assert not bad, f'{len(bad)} of {len(lines) - 1} lines not whole, e.g. {bad[:3]}'
    assert len(lines) - 1 == ECHO_NODES * ECHO_LINES
def test_stop_escalates_sigint_sigterm_sigkill(tmp_path, started):
    lines = {}
    started += _start(tmp_path, {
        'polite': 'echo ready; ' + LONG,
        'deaf_to_int': "trap '' INT; echo ready; while :; do sleep 0.1; done",
        'deaf_to_both': "trap '' INT TERM; echo ready; while :; do sleep 0.1; done",
        'done_already': 'exit 0',
    }, lines=lines)
    wait_for(lambda: all('ready' in lines.get(n, ()) for n in ('polite', 'deaf_to_int', 'deaf_to_both')), 10,
             'the scripts to install their traps')
    wait_for(lambda: started[3].poll() is not None, 10, 'done_already to exit')
    how = stop(started, sigint_timeout_s=1.0, sigterm_timeout_s=1.0, sigkill_timeout_s=2.0)
    assert how == {'polite': 'SIGINT', 'deaf_to_int': 'SIGTERM', 'deaf_to_both': 'SIGKILL'}
    rc = {p.name: p.poll() for p in started}
    assert rc == {'polite': -signal.SIGINT, 'deaf_to_int': -signal.SIGTERM, 'deaf_to_both': -signal.SIGKILL,
                  'done_already': 0}


DEAF = Path(REPO_ROOT) / 'tests' / 'helpers' / 'deaf_node.py'   # deaf to SIGINT and SIGTERM; SIGUSR1: its stacks


def test_a_node_deaf_to_sigint_leaves_its_python_stacks_in_its_log_before_the_sigkill(tmp_path, started, capsys):
    """stop() asks a node that did not stop on SIGINT for its Python stacks (SIGUSR1) before the SIGTERM, and
    again before the SIGKILL: they are in its log, stop() says where and fills ``stacks``. A process that does
    not catch SIGUSR1 (sh, for which it would be fatal) is not sent it."""
    lines = {}
    started += _start(tmp_path, {'deaf': f'exec {sys.executable} {DEAF} "$@"',
                                 'deaf_sh': "trap '' INT TERM; echo ready; while :; do sleep 0.1; done",
                                 'polite': 'echo ready; ' + LONG}, lines=lines)
    wait_for(lambda: all('ready' in lines.get(n, ()) for n in ('deaf', 'deaf_sh', 'polite')), 60,
             'the stand-ins to be ready')
    stacks = {}
    how = stop(started, sigint_timeout_s=1.0, sigterm_timeout_s=1.0, sigkill_timeout_s=5.0, stacks=stacks)
    assert how == {'deaf': 'SIGKILL', 'deaf_sh': 'SIGKILL', 'polite': 'SIGINT'}
    assert [p.poll() for p in started] == [-signal.SIGKILL, -signal.SIGKILL, -signal.SIGINT]
    for p in started:
        p.close()
    log_path = tmp_path / 'logs' / 'deaf.log'
    assert stacks == {'deaf': {'stage': 'SIGINT', 'log': str(log_path), 'dumped': True}}
    log = log_path.read_text()
    # two dumps (before the SIGTERM, before the SIGKILL), each naming where the main thread waits
    assert log.count('Current thread') == 2 and log.count('in wait_for_nothing') == 2, log
    assert 'most recent call first' not in (tmp_path / 'logs' / 'deaf_sh.log').read_text()
    err = capsys.readouterr().err
    assert f'[deaf] did not stop within 1 s of SIGINT; its Python stacks are in {log_path}; sending SIGTERM' in err
    assert f'[deaf] did not stop within 1 s of SIGTERM; its Python stacks are in {log_path}; sending SIGKILL' in err
    assert '[deaf_sh]' not in err and '[polite]' not in err


# ---------------------------------------------------------------- supervise

DONE = """echo 'RECORDER_DONE {"why": "complete"}'; exit 0"""
CLOCK_DONE = """echo 'CLOCK_DONE {"steps": 10, "expected_steps": 10}'; exit 0"""


@pytest.mark.parametrize('mode,bodies,status,failed,message', [
    ('lockstep', {'recorder': LONG, 'estimator': 'exit 3', 'lockstep_clock': LONG},
     'failed', ('estimator',), 'node estimator exited unexpectedly with code 3'),
    ('lockstep', {'recorder': 'exit 0', 'estimator': LONG, 'lockstep_clock': LONG},
     'failed', ('recorder',), 'node recorder exited unexpectedly with code 0'),
    ('lockstep', {'recorder': LONG, 'estimator': LONG, 'lockstep_clock': 'exit 2'},
     'failed', ('lockstep_clock',), 'node lockstep_clock exited with code 2'),
    # lockstep: complete once the clock is done and the recorder reported a complete bag and exited 0
    ('lockstep', {'recorder': DONE, 'estimator': LONG, 'lockstep_clock': f'sleep 0.3; {CLOCK_DONE}'},
     'complete', (), ''),
    # a coordinator stopped by a signal exits 0 too, but without CLOCK_DONE: not a complete run
    ('lockstep', {'recorder': DONE, 'estimator': LONG, 'lockstep_clock': 'echo CLOCK_STOPPED {}; exit 0'},
     'failed', ('lockstep_clock',), 'node lockstep_clock was stopped (signal) before the run ended'),
    # realtime: the clock's exit 0 ends the run, the recorder is then stopped
    ('realtime', {'recorder': LONG, 'estimator': LONG, 'lockstep_clock': CLOCK_DONE},
     'complete', (), ''),
])
def test_supervise_outcomes(tmp_path, started, mode, bodies, status, failed, message):
    events = GraphEvents()
    started += _start(tmp_path, bodies, events=events)
    out = supervise(started, events, time_mode=mode, timeout_s=20.0, poll_s=0.02)
    assert (out.status, out.failed, out.message) == (status, failed, message)
    assert out.ok is (status == 'complete')


# the nodes of superbit_single's graph (checked against graph_nodes below): a SIGKILL of any one ends the run naming
# it. The graph runs of tests/graph/test_graph_nodes.py kill one node of each kind of path for real (a lockstep
# camera, the coordinator, a realtime node); the crash of the recorder: tests/graph/test_graph_crash.py
GRAPH = ('recorder', 'disturbance', 'optics_plant', 'estimator', 'fsm_controller', 'fsc1', 'fsc2', 'lockstep_clock')


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
@pytest.mark.parametrize('node', GRAPH)
def test_supervise_sigkill_of_any_node_fails_the_run_naming_it(tmp_path, started, mode, node):
    sc = load_run_scenario(Path(REPO_ROOT) / 'scenarios' / 'superbit_single.yaml', 1.0, time_mode=mode)
    assert tuple(s.name for s in graph_nodes(sc, tmp_path / 'out')) == GRAPH
    events = GraphEvents()
    started += _start(tmp_path, {n: 'sleep 0.2; kill -9 $$' if n == node else LONG for n in GRAPH}, events=events)
    out = supervise(started, events, time_mode=mode, timeout_s=20.0, poll_s=0.02)
    said = 'exited with code -9' if node == 'lockstep_clock' else 'exited unexpectedly with code -9'
    assert (out.status, out.failed, out.message) == ('failed', (node,), f'node {node} {said}')
    assert all(p.poll() is None for p in started if p.name != node)   # supervise only watches


def test_supervise_lockstep_recorder_must_finish_the_bag(tmp_path, started):
    events = GraphEvents()
    started += _start(tmp_path, {'recorder': LONG, 'estimator': LONG, 'lockstep_clock': CLOCK_DONE}, events=events)
    out = supervise(started, events, time_mode='lockstep', timeout_s=20.0, poll_s=0.02, recorder_grace_s=0.5)
    assert out.status == 'failed' and out.failed == ('recorder',)
    assert out.message == 'node recorder did not complete the bag within 0 s of the end'
    assert started[0].poll() is None   # supervise only watches: stopping is the caller's


def test_supervise_timeout_names_the_step(tmp_path, started):
    events = GraphEvents()
    progress = 'PROGRESS {"step": 7, "steps": 10, "sim_s": 0.07, "wall_s": 0.1}'
    started += _start(tmp_path, {'recorder': LONG, 'estimator': LONG,
                                 'lockstep_clock': f"echo '{progress}'; {LONG}"}, events=events)
    wait_for(lambda: events.get('progress'), 10, 'the progress line')
    assert events.get('progress')['step'] == 7
    out = supervise(started, events, time_mode='lockstep', timeout_s=1.0, poll_s=0.02)
    assert (out.status, out.failed) == ('timeout', ('timeout',))
    assert out.message == 'run did not finish within 1 s (step 7)'
    assert all(p.poll() is None for p in started)


# ---------------------------------------------------------------- the launch file

def test_launch_file_uses_graph_nodes_and_write_params(tmp_path, monkeypatch):
    """fgs_graph.launch.py, with stand-ins for the ROS launch packages (not installed here)."""
    class Action:
        def __init__(self, *args, **kw):
            self.args, self.kw = args, kw

    class Node(Action):
        pass

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]
    mods = {'launch': {'LaunchDescription': Action},
            'launch.actions': {'DeclareLaunchArgument': Action, 'EmitEvent': Action, 'OpaqueFunction': Action,
                               'RegisterEventHandler': Action},
            'launch.event_handlers': {'OnProcessExit': Action}, 'launch.events': {'Shutdown': Action},
            'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
            'launch_ros': {}, 'launch_ros.actions': {'Node': Node}}
    for name, attrs in mods.items():
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, m)
    path = Path(REPO_ROOT) / 'fgs_nodes' / 'launch' / 'fgs_graph.launch.py'
    spec = importlib.util.spec_from_file_location('fgs_graph_launch', path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    scenario = Path(REPO_ROOT) / 'scenarios' / 'superbit_single.yaml'
    args = {**{name: default for name, default, _ in mod.ARGUMENTS if default is not None},  # the declared defaults
            'scenario': str(scenario), 'out': str(tmp_path / 'out'), 'time_mode': 'realtime', 'duration_s': '2',
            'force': 'false'}
    actions = mod._nodes(args)
    nodes = [a for a in actions if isinstance(a, Node)]
    sc = load_run_scenario(scenario, 2.0, time_mode='realtime')
    mode = sc.time_mode
    expect = graph_nodes(sc, tmp_path / 'out')
    for n, s in zip(nodes, expect):  # the launch file's params files are fgs run's, node for node
        written = yaml.safe_load(Path(n.kw['parameters'][0]).read_text())
        assert written == params_document(s.name, s.params, use_sim_time=uses_sim_time(s.name, mode))
    assert 'time_mode: realtime' in (tmp_path / 'out' / 'scenario.yaml').read_text()
    assert [n.kw['name'] for n in nodes] == [s.name for s in expect]
    assert [n.kw['executable'] for n in nodes] == [s.exe for s in expect]
    for n, s in zip(nodes, expect):
        pf = Path(n.kw['parameters'][0])
        assert pf == tmp_path / 'out' / 'params' / f'{s.name}.yaml'
        assert yaml.safe_load(pf.read_text())['/**']['ros__parameters']['use_sim_time'] is uses_sim_time(s.name, mode)
    assert (tmp_path / 'out' / 'scenario.yaml').is_file()
    assert actions[-1].args and isinstance(actions[-1].args[0], Action)  # the shutdown-on-clock-exit handler
    # a relaunch into the same (now not empty) folder is refused before anything starts, as fgs run does
    with pytest.raises(FileExistsError, match='not empty'):
        mod._nodes(args)
    assert len(mod._nodes({**args, 'force': 'true'})) == len(actions)
    # issue 15: namespace, domain, record:=false, log levels
    ns_args = {**args, 'out': str(tmp_path / 'ns'), 'namespace': 'bench1', 'domain': '42', 'record': 'false',
               'log_level': 'warn', 'log_levels': 'estimator=debug'}
    nodes = [a for a in mod._nodes(ns_args) if isinstance(a, Node)]
    assert [n.kw['name'] for n in nodes] == [s.name for s in expect if s.name != 'recorder']
    assert all(n.kw['namespace'] == '/bench1' and n.kw['remappings'] == [('/clock', '/bench1/clock')] for n in nodes)
    assert all(n.kw['additional_env'] == {'ROS_DOMAIN_ID': '42'} for n in nodes)
    assert {n.kw['name']: n.kw['ros_arguments'][1] for n in nodes if n.kw['name'] in ('estimator', 'disturbance')} == {
        'estimator': 'debug', 'disturbance': 'warn'}
    clock_pf = Path(next(n for n in nodes if n.kw['name'] == 'lockstep_clock').kw['parameters'][0])
    assert yaml.safe_load(clock_pf.read_text())['/**']['ros__parameters']['expect_recorder'] is False
    # foxglove:= starts the bridge before the coordinator, with the address fgs run --foxglove gives it
    fox = [a for a in mod._nodes({**args, 'out': str(tmp_path / 'fox'), 'foxglove': '0.0.0.0:9000'}) if isinstance(a, Node)]
    assert [n.kw['name'] for n in fox] == [s.name for s in expect[:-1]] + ['foxglove_bridge', 'lockstep_clock']
    bridge = yaml.safe_load(Path(fox[-2].kw['parameters'][0]).read_text())['/**']['ros__parameters']
    assert (bridge['host'], bridge['port'], fox[-2].kw['executable']) == ('0.0.0.0', 9000, 'foxglove_bridge')
    fox = [a for a in mod._nodes({**args, 'out': str(tmp_path / 'fox2'), 'foxglove': 'true'}) if isinstance(a, Node)]
    assert yaml.safe_load(Path(fox[-2].kw['parameters'][0]).read_text())['/**']['ros__parameters']['port'] == 8765
    for bad, said in ((dict(record='maybe'), "record:='maybe': expected true or false"),
                      (dict(foxglove='port'), "--foxglove 'port': expected [HOST:]PORT"),
                      (dict(log_level='loud'), "log_level: 'loud': expected one of debug"),
                      (dict(log_levels='estimator'), "log_levels: 'estimator': expected name=level"),
                      (dict(domain='300'), "domain:='300': expected a ROS_DOMAIN_ID"),
                      (dict(namespace='bench-1'), "namespace 'bench-1': expected ROS name segments")):
        with pytest.raises(ValueError, match=re.escape(said)):
            mod._nodes({**ns_args, 'out': str(tmp_path / 'bad'), 'force': 'true', **bad})
    # a node that dies while the run is on fails the launch; one stopped by the launch's shutdown does not
    handler = mod.on_node_exit('estimator')
    with pytest.raises(mod.NodeDied, match='node estimator exited with code 1 while the run was on'):
        handler(types.SimpleNamespace(returncode=1), types.SimpleNamespace(is_shutdown=False))
    assert handler(types.SimpleNamespace(returncode=0), types.SimpleNamespace(is_shutdown=False)) is None
    assert handler(types.SimpleNamespace(returncode=-2), types.SimpleNamespace(is_shutdown=True)) is None
    handlers = [a for a in actions if isinstance(a, Action) and a.args and isinstance(a.args[0], Action)
                and 'on_exit' in a.args[0].kw]
    assert len(handlers) == len(nodes) + 2   # one per node (the recorder too) + the clock's shutdown handler


# ---------------------------------------------------------------- run_scenario's shutdown

# [s] simulated: far longer than the run lasts before the signal; the first PROGRESS line comes at 10 % of it (in
# realtime: 3 s of wall time, not 12 s of waiting at 120 s)
SIGNAL_RUN_S = {'lockstep': '120', 'realtime': '30'}


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_signal_to_fgs_run_is_an_orderly_shutdown(tmp_path, procs, ros_env, sig, mode):
    """SIGTERM / Ctrl-C to `fgs run`: every node is stopped by SIGINT and exits 0 with no traceback (the
    coordinator too, saying CLOCK_STOPPED), the recorder with the bag finalised; `fgs run` exits 130, saying which
    signal it was, and its domain claim is gone."""
    from fgs_nodes import bag as B
    run_dir = tmp_path / 'run'
    p = procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', f'{REPO_ROOT}/scenarios/superbit_single.yaml',
                     '--out', run_dir, '--duration-s', SIGNAL_RUN_S[mode], '--domain-id', ros_env['ROS_DOMAIN_ID'],
                     '--quiet', '--time-mode', mode], env=ros_env, name='fgs_run')
    log = run_dir / 'logs' / 'lockstep_clock.log'
    wait_for(lambda: (log.is_file() and 'PROGRESS' in log.read_text()) or p.popen.poll() is not None, 90,
             'the run to make progress')
    assert p.popen.poll() is None, 'fgs run ended before the signal\n' + procs.describe()
    p.popen.send_signal(sig)
    wait_for(lambda: p.popen.poll() is not None, 60, 'fgs run to end\n' + procs.describe())
    assert p.popen.returncode == 130, procs.describe()
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['stuck_nodes'] == {}, summary['message']   # a node that needed more than SIGINT: its stacks' log
    told = 'interrupted (SIGTERM)' if sig == signal.SIGTERM else 'interrupted (Ctrl-C)'
    assert summary['exit_code'] == 130 and summary['message'] == told
    assert domain_holder(int(ros_env['ROS_DOMAIN_ID'])) is None   # released: every node was reaped
    assert summary['failed_nodes'] == []
    status = summary['exit_status']
    assert set(status) == {'recorder', 'disturbance', 'optics_plant', 'fsc1', 'fsc2', 'estimator', 'fsm_controller',
                           'lockstep_clock'}
    assert 'CLOCK_STOPPED' in log.read_text()
    assert status == {n: {'returncode': 0, 'stopped_by': 'SIGINT'} for n in status}, status
    tracebacks = [f.name for f in (run_dir / 'logs').iterdir() if 'Traceback' in f.read_text()]
    assert tracebacks == [], tracebacks
    assert summary['recorder']['why'] == 'interrupted'
    assert (run_dir / 'bag' / 'metadata.yaml').is_file()
    assert B.topic_counts(run_dir / 'bag')['/fgs/plant/truth'] > 0


def test_a_node_deaf_to_sigint_is_named_in_the_summary_with_its_stacks(tmp_path, procs, ros_env):
    """SIGTERM to `fgs run` whose camera fsc1 does not stop on SIGINT (a stand-in started in its place through
    --split's command prefix, tests/helpers/deaf_node.py): its Python stacks are in its log before the SIGKILL,
    and summary.json and the message name it and its log."""
    run_dir = tmp_path / 'run'
    p = procs.start([sys.executable, '-m', 'fgs_nodes.cli', 'run', f'{REPO_ROOT}/scenarios/superbit_single.yaml',
                     '--out', run_dir, '--duration-s', '120', '--domain-id', ros_env['ROS_DOMAIN_ID'], '--quiet',
                     '--split', f'fsc1@{sys.executable} {DEAF}'], env=ros_env, name='fgs_run')
    log = run_dir / 'logs' / 'fsc1.log'
    others = [run_dir / 'logs' / f'{n}.log' for n in ('recorder', 'disturbance', 'optics_plant', 'fsc2', 'estimator',
                                                      'fsm_controller', 'lockstep_clock')]
    wait_for(lambda: (log.is_file() and 'ready' in log.read_text() and all(  # every node up (its start-up line)
        f.is_file() and '; publishes ' in f.read_text() for f in others)) or p.popen.poll() is not None, 90,
             'the stand-in and the nodes to be ready')
    assert p.popen.poll() is None, 'fgs run ended before the signal\n' + procs.describe()
    p.popen.send_signal(signal.SIGTERM)
    wait_for(lambda: p.popen.poll() is not None, 60, 'fgs run to end\n' + procs.describe())
    assert p.popen.returncode == 130, procs.describe()
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['stuck_nodes'] == {'fsc1': {'stage': 'SIGINT', 'log': str(log), 'dumped': True}}
    assert summary['message'] == f'interrupted (SIGTERM); node fsc1 did not stop on SIGINT: its Python stacks are in {log}'
    status = summary['exit_status']
    assert status['fsc1'] == {'returncode': -signal.SIGKILL, 'stopped_by': 'SIGKILL'}
    assert all(s == {'returncode': 0, 'stopped_by': 'SIGINT'} for n, s in status.items() if n != 'fsc1'), status
    text = log.read_text()
    assert text.count('Current thread') == 2 and 'in wait_for_nothing' in text, text
    assert domain_holder(int(ros_env['ROS_DOMAIN_ID'])) is None


# ---------------------------------------------------------------- namespaces (issue 15)

@pytest.mark.parametrize('given,expect', [(None, '/'), ('/', '/'), ('bench1', '/bench1'), ('/bench1/', '/bench1'),
                                          ('lab/bench_2', '/lab/bench_2')])
def test_namespace_normalised(given, expect):
    from fgs_nodes import topics as T
    assert T.normalize_namespace(given) == expect


@pytest.mark.parametrize('bad', ['bench-1', '1st', 'a//b/c d', 'x.y'])
def test_namespace_refused_with_the_rule(bad):
    from fgs_nodes import topics as T
    with pytest.raises(ValueError, match=r"namespace .*letters, digits and _"):
        T.normalize_namespace(bad)


@pytest.mark.parametrize('topic,ns,on_wire', [
    ('/fgs/fsm/command', '/', '/fgs/fsm/command'), ('/fgs/fsm/command', 'bench1', '/bench1/fgs/fsm/command'),
    ('/clock', '/bench1', '/bench1/clock'), ('/diagnostics', 'lab/b', '/lab/b/diagnostics'),
])
def test_topic_names_resolved_and_canonical_round_trip(topic, ns, on_wire):
    from fgs_nodes import topics as T
    assert T.resolved(topic, ns) == on_wire
    assert T.canonical(on_wire, ns) == topic
    assert T.wire(topic) == topic[1:]           # what nodes create: relative, resolved against their namespace


def test_node_command_in_a_namespace_remaps_ns_and_the_sim_time_clock(tmp_path, monkeypatch):
    exe = _script(tmp_path, 'talker', 'exit 0')
    plain = node_command(NodeSpec('estimator', str(exe)), 'p.yaml')
    assert plain == [str(exe), '--ros-args', '-r', '__node:=estimator', '--params-file', 'p.yaml']
    cmd = node_command(NodeSpec('estimator', str(exe), namespace='/bench1', prefix=('ip', 'netns', 'exec', 'sim')),
                       'p.yaml')
    assert cmd == ['ip', 'netns', 'exec', 'sim', str(exe), '--ros-args', '-r', '__node:=estimator',
                   '-r', '__ns:=/bench1', '-r', '/clock:=/bench1/clock', '--params-file', 'p.yaml']


def test_graph_nodes_carry_the_namespace(tmp_path):
    sc = load_run_scenario(Path(REPO_ROOT) / 'scenarios' / 'superbit_multi.yaml', 2.0)
    assert {s.namespace for s in graph_nodes(sc, tmp_path, namespace='bench1')} == {'/bench1'}
    assert {s.namespace for s in graph_nodes(sc, tmp_path)} == {'/'}


def test_domain_claims_are_per_namespace(tmp_path, monkeypatch):
    """Two graphs in two namespaces may claim one domain; a second claim in the same namespace is refused."""
    from fgs_nodes.graph import DomainBusy, claim_domain
    monkeypatch.setenv('FGS_DOMAIN_LOCK_DIR', str(tmp_path))
    a = claim_domain(42, info={'command': 'fgs run', 'scenario': 'a'}, namespace='/bench1')
    b = claim_domain(42, info={'command': 'fgs run', 'scenario': 'b'}, namespace='/bench2')
    root = claim_domain(42, info={'command': 'fgs run', 'scenario': 'root'})
    try:
        with pytest.raises(DomainBusy, match=r'domain 42 is in use by fgs run a \(pid \d+, namespace /bench1'):
            claim_domain(42, info={'command': 'fgs run', 'scenario': 'c'}, namespace='bench1')
        assert domain_holder(42, '/bench2')['scenario'] == 'b' and domain_holder(42)['scenario'] == 'root'
    finally:
        for lease in (a, b, root):
            lease.release()
    assert domain_holder(42, '/bench1') is None


# ---------------------------------------------------------------- a graph split across hosts (issue 15)

NODES = ['recorder', 'disturbance', 'optics_plant', 'fsc1', 'fsc2', 'estimator', 'fsm_controller', 'lockstep_clock']


def test_split_groups_parsed_to_command_prefixes():
    from fgs_nodes.graph.run import parse_split
    got = parse_split(["estimator, fsm_controller@ip netns exec flight", "fsc1@ssh -tt 'cam host'"], NODES)
    assert got == {'estimator': ('ip', 'netns', 'exec', 'flight'), 'fsm_controller': ('ip', 'netns', 'exec', 'flight'),
                   'fsc1': ('ssh', '-tt', 'cam host')}
    assert parse_split([], NODES) == {}


@pytest.mark.parametrize('groups,said', [
    (['estimator'], "--split 'estimator': expected NODE[,NODE...]@COMMAND"),
    (['estimator@'], "--split 'estimator@': expected NODE[,NODE...]@COMMAND"),
    (['@ip netns exec a'], "expected NODE[,NODE...]@COMMAND"),
    (['estimater@ip netns exec a'], "'estimater' is not a node of this graph (nodes: recorder, disturbance"),
    (['estimator@a', 'estimator@b'], "node 'estimator' is in two groups"),
    (["estimator@ssh 'x"], "the command after @: No closing quotation"),
])
def test_split_refused_with_what_was_expected(groups, said):
    from fgs_nodes.graph.run import parse_split
    with pytest.raises(ValueError, match=re.escape(said)):
        parse_split(groups, NODES)


def test_fgs_run_split_refuses_a_bad_group_before_anything_starts(tmp_path):
    import subprocess
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'run', f'{REPO_ROOT}/scenarios/superbit_multi.yaml',
                        '--out', str(tmp_path / 'run'), '--split', 'estimater@ip netns exec a'],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'Traceback' not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("fgs run: --split 'estimater@ip netns exec a': 'estimater' is not")
    assert not (tmp_path / 'run').exists()


# ---------------------------------------------------------------- summary.json from the recorder's report

class _Exited:
    name = 'recorder'

    def __init__(self, code):
        self.code = code

    def poll(self):
        return self.code


REPORT = {'why': 'complete', 'counts': {'/fgs/fsm/command': 100, '/clock': 3},
          'rejections': {'estimator': {'/fgs/fsc1/centroid': {'non_finite': 2}}}}


@pytest.mark.parametrize('change, code, used', [
    ({}, 0, True),
    ({'why': 'interrupted'}, 0, True),
    ({'why': 'write_error'}, 0, False),            # the bag may be cut: read it (recovered)
    ({}, 1, False),                                # the recorder failed after its report
    ({'counts': {'/clock': 'x'}}, 0, False),       # not what the recorder writes: the bag is read instead
    ({'counts': {'/clock': 1.5}}, 0, False),
    ({'counts': {'/clock': -1}}, 0, False),
    ({'rejections': {'estimator': {'/t': {'non_finite': float('nan')}}}}, 0, False),
    ({'rejections': []}, 0, False),
    ({'rejections': None}, 0, False),
])
def test_the_summary_takes_the_recorder_s_report_only_when_it_is_whole(change, code, used):
    from fgs_nodes.graph.summary import recorder_report
    events = GraphEvents()
    events.on_line(_Exited(code), 'RECORDER_DONE ' + json.dumps({**REPORT, **change}))
    got = recorder_report(events, [_Exited(code)])
    assert got == ((REPORT['counts'], REPORT['rejections']) if used else None)


def test_a_node_starts_with_no_signal_blocked_or_ignored():
    """The launcher's state is not the node's: spawned from a thread that blocks SIGINT, by a process that
    ignores it (both survive exec), a node still dies of SIGINT (here a ``sleep``, which has no handler)."""
    code = r'''
import os, signal, subprocess, threading
from fgs_nodes.graph.processes import _die_with_launcher
signal.signal(signal.SIGINT, signal.SIG_IGN)
out = {}
def run():
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    p = subprocess.Popen(['sh', '-c', 'echo up; exec sleep 30'], stdout=subprocess.PIPE, text=True,
                         preexec_fn=_die_with_launcher(os.getpid()))
    p.stdout.readline()
    p.send_signal(signal.SIGINT)
    try:
        out['rc'] = p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        out['rc'] = 'still running 10 s after SIGINT'
t = threading.Thread(target=run)
t.start()
t.join()
print(out['rc'])
'''
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == str(-signal.SIGINT), r.stdout + r.stderr


def test_the_profile_is_written_once_by_concurrent_runs(tmp_path, monkeypatch):
    """Two runs of one process (threads: two graphs at once) writing the same new profile: neither fails."""
    import tempfile
    import threading
    from fgs_nodes.graph.specs import fastdds_profile
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))
    errors, paths = [], []

    def write():
        try:
            paths.append(fastdds_profile(77))
        except Exception as exc:  # noqa: BLE001 - the test reports it
            errors.append(exc)
    threads = [threading.Thread(target=write) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(set(paths)) == 1
    assert sorted(p.name for p in (tmp_path / 'fgs-fastdds').iterdir()) == [paths[0].name]
