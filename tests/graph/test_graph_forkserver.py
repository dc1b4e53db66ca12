"""graph.forkserver / fgs_nodes.forking: a node forked by the run's fork server is the process its executable
would be (exit code, output, session, command line, environment, the fds it holds), and it dies with the
server. No graph: single node processes on their own domain (the whole graph runs forked in every graph test;
tests/graph/test_graph_lockstep.py compares a forked graph's bag with an executables-started one)."""
import os
import signal
import subprocess
import tempfile

from conftest import REPO_ROOT, wait_for

from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.graph import executable, graph_nodes, prepare_run_dir, write_params
from fgs_nodes.graph.forkserver import ForkServer


def _server(tmp_path, env):
    return ForkServer(env, tmp_path / 'fgs_forkserver.log')


def _ppid(pid):
    return int(open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()[1])


def test_a_node_that_fails_at_start_fails_as_its_executable_does(tmp_path, ros_env):
    """The estimator with no parameters: the same exit code and error line, forked or executed."""
    argv = [str(executable('estimator')), '--ros-args', '-r', '__node:=estimator']
    ran = subprocess.run(argv, env=ros_env, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    server = _server(tmp_path, ros_env)
    try:
        p = server.popen('estimator', argv, env=ros_env)
        out = p.stdout.read()
        assert p.wait(timeout=60) == ran.returncode == 1, out
    finally:
        server.close()
    want = "estimator: parameter 'seed' is required"
    assert want in ran.stderr and want in out, (ran.stderr, out)


def test_a_forked_node_is_its_own_process_and_dies_with_the_server(tmp_path, ros_env):
    """A node waiting for its graph: own session, the server its parent, the executable's command line, the
    given working directory, the passed fd held open; SIGKILL of the server: the node ends (its parent-death
    signal; alone, it would wait for its graph)."""
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml')
    run_dir = prepare_run_dir(tmp_path / 'run', sc)
    spec = next(s for s in graph_nodes(sc, run_dir) if s.name == 'estimator')
    params = write_params(run_dir, spec, time_mode='lockstep')
    argv = [str(executable('estimator')), '--ros-args', '-r', '__node:=estimator', '--params-file', str(params)]
    held = tempfile.TemporaryFile()
    server = _server(tmp_path, ros_env)
    try:
        p = server.popen('estimator', argv, env=ros_env, cwd=str(tmp_path),
                         pass_fds=(held.fileno(),))
        wait_for(lambda: b'__node:=estimator' in open(f'/proc/{p.pid}/cmdline', 'rb').read(), 30, 'its title')
        assert os.getsid(p.pid) == p.pid
        assert _ppid(p.pid) == server.pid and p.poll() is None
        assert open(f'/proc/{p.pid}/cmdline', 'rb').read().rstrip(b'\0') == ' '.join(argv).encode()
        assert os.readlink(f'/proc/{p.pid}/cwd') == str(tmp_path)
        target = os.readlink(f'/proc/self/fd/{held.fileno()}')
        assert any(os.readlink(f'/proc/{p.pid}/fd/{fd}') == target for fd in os.listdir(f'/proc/{p.pid}/fd'))
        os.kill(server.pid, signal.SIGKILL)
        wait_for(lambda: not os.path.exists(f'/proc/{p.pid}'), 30, 'the node to end after its server')
        assert p.poll() is not None
    finally:
        server.close()
        held.close()
