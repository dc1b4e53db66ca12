"""Shared test helpers.

- ``ros_domain`` fixture / ``allocate_domain_id()``: every ROS test gets its own
  ROS_DOMAIN_ID. Ids are 1..101 (valid for Fast DDS); each one is held with an
  exclusive flock on /tmp/fgs-ros-domain-<id>.lock for the lifetime of the
  test, so concurrent pytest runs on one machine never share a domain (nor one
  an fgs run, or the nodes of a killed one, still claims). The
  search starts at a pid-derived offset to keep contention low.
- tests/core runs once a session: in the ROS-free run of
  tests/test_import_layers.py when that test is selected (its items are then
  deselected here), else in this process.
- ``wait_for(predicate, timeout_s, what)``: poll with a deadline (no bare sleeps).
- ``procs`` fixture: start subprocesses (own session, stdout lines kept in
  memory, stderr to a file) that are always stopped, with their children, on
  teardown (``fgs_nodes.graph.stop``: SIGINT -> SIGTERM -> SIGKILL).
- ``ros_env`` fixture: ``fgs_nodes.graph.ros_env`` for the test's ROS_DOMAIN_ID
  (the launcher's environment: localhost-only discovery, Fast DDS by default);
  call ``fgs_nodes.graph.ros_env(domain_id)`` directly for another id.
- ``study_runs`` fixture (session, no ROS): ``study_runs[geom, mode, proj]`` is the reference
  engine's run of ``scenarios/<geom>_<mode>.yaml`` (300 s, its seed) with that FSM projection, its
  metrics in ``.extra["metrics"]``, run once a session when first asked for (the study rows of
  tests/core/test_core_engine.py and the N-camera runs of test_core_engine_rigid.py share them).
  Tests only read them.
- ``superbit_single_bag`` fixture (session): the bag of one 5 s superbit_single lockstep run on the
  node graph (its own leased domain), recorded once a session for the tests that only read it
  (tests/replay: HIL, attitude replay, the player). Read only.
"""
import os
import subprocess
import sys
import threading
import time

import pytest

TESTS_DIR = os.path.dirname(os.path.abspath(__file__))
REPO_ROOT = os.path.dirname(TESTS_DIR)
HELPERS_DIR = os.path.join(TESTS_DIR, 'helpers')

if HELPERS_DIR not in sys.path:
    sys.path.insert(0, HELPERS_DIR)

CORE_TESTS_DIR = os.path.join(TESTS_DIR, 'core')

if os.environ.get('FGS_TEST_CPU_CSV'):    # per-test CPU to a file (tests/helpers/cpu_log.py)
    pytest_plugins = ['cpu_log']


def _in_core(item) -> bool:
    """Whether ``item`` is one of tests/core's (ROS-free) tests."""
    return str(item.path).startswith(CORE_TESTS_DIR + os.sep)


def pytest_collection_finish(session):
    """Every test but the pure-core ones (tests/core) needs the ROS environment: say how to get it."""
    if all(_in_core(item) for item in session.items):
        return
    try:
        import fgs_msgs.msg  # noqa: F401  (built by colcon, on PYTHONPATH via env.sh)
        import rclpy  # noqa: F401
    except ImportError as exc:  # pragma: no cover - environment problem, not a test
        raise pytest.UsageError(
            f'{exc}: run the tests with `make test`, or `source ros2_ws/env.sh` '
            'first (after `make setup`)') from exc


ROS_FREE_CORE_RUN = 'tests/test_import_layers.py::test_core_tests_run_without_ros'
# the files that take longest (make test PYTEST_ARGS=--durations=40), started first so that pytest-xdist's
# workers do not end on one of them alone (make test passes --no-loadscope-reorder: xdist's own order is by
# the number of tests in a file); a scheduling hint only (a file not listed runs after these)
LONG_FILES_FIRST = ('tests/test_docs_examples.py', 'tests/graph/test_graph_crash.py', 'tests/graph/test_graph_liveness.py',
                    'tests/graph/test_graph_lockstep_kalman.py', 'tests/graph/test_graph_lockstep.py',
                    'tests/graph/test_graph_bad_input.py', 'tests/test_tune.py', 'tests/cli/test_cli_study.py',
                    'tests/test_sweep.py', 'tests/replay/test_hil.py', 'tests/graph/test_graph_orphans.py',
                    'tests/evaluate/test_evaluate_graph.py', 'tests/graph/test_graph_live_params.py',
                    'tests/graph/test_graph_processes.py', 'tests/graph/test_graph_lockstep_roll.py',
                    'tests/graph/test_graph_nodes.py', 'tests/graph/test_graph_split.py',
                    'tests/graph/test_graph_compose.py',
                    # the background part's (CPU only)
                    'tests/test_results_unchanged.py', 'tests/cli/test_cli_estimators.py', 'tests/evaluate/test_evaluate.py',
                    'tests/bag/test_bag_recover.py', 'tests/evaluate/test_evaluate_partial.py', 'tests/bag/test_bag_read.py',
                    'tests/graph/test_graph_realtime.py')


def pytest_itemcollected(item):
    """tests/core is ROS-free and CPU only: its items are marked ``background`` as they are collected, before
    ``-m`` selects (``make test`` runs them, as the ROS-free run, at idle CPU priority all along)."""
    if _in_core(item):
        item.add_marker(pytest.mark.background)


@pytest.hookimpl(trylast=True)   # after -k / -m have deselected theirs: only what is really to run counts
def pytest_collection_modifyitems(config, items):
    """tests/core runs once a session. When :data:`ROS_FREE_CORE_RUN` is to run too, it runs the whole of tests/core
    in a fresh interpreter with rclpy and fgs_msgs unimportable (the stricter check), so tests/core's own items are
    deselected here rather than run a second time (about 90 s of CI); ``pytest tests/core`` still runs them here.
    The ROS-free run, the suite's longest test, is put first, then :data:`LONG_FILES_FIRST`: under pytest-xdist
    they start on the workers while the short files fill in after them."""
    order = {name: i for i, name in enumerate(LONG_FILES_FIRST)}
    items.sort(key=lambda item: (item.nodeid != ROS_FREE_CORE_RUN, order.get(item.nodeid.split('::')[0], len(order))))
    if not any(item.nodeid == ROS_FREE_CORE_RUN for item in items):
        return
    core = [item for item in items if _in_core(item)]
    if core:
        config.hook.pytest_deselected(items=core)
        items[:] = [item for item in items if not _in_core(item)]


def allocate_domain_id():
    """A leased ROS_DOMAIN_ID: the launcher's lease (one mechanism for tests and ``fgs run``)."""
    from fgs_nodes.graph import lease_domain
    return lease_domain()


@pytest.fixture
def ros_domain():
    lease = allocate_domain_id()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def ros_env(ros_domain):
    from fgs_nodes.graph import ros_env as env_for
    return env_for(ros_domain)


def wait_for(predicate, timeout_s, what, interval_s=0.02):
    """Poll predicate() until it returns a truthy value or the deadline passes.

    Returns the truthy value; raises AssertionError naming `what` on timeout.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f'timed out after {timeout_s:.1f} s waiting for {what}')
        time.sleep(interval_s)


class Proc:
    """A started subprocess whose stdout lines are collected by a thread."""

    def __init__(self, popen, name, stderr_path):
        self.popen = popen
        self.name = name
        self.stderr_path = stderr_path
        self.lines = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self):
        for line in self.popen.stdout:
            with self._lock:
                self.lines.append(line.rstrip('\n'))

    def stdout_lines(self):
        with self._lock:
            return list(self.lines)

    def stderr(self):
        try:
            with open(self.stderr_path, encoding='utf-8', errors='replace') as f:
                return f.read()
        except OSError:
            return ''

    def describe(self):
        return (f'--- {self.name} (rc={self.popen.poll()}) stdout:\n'
                + '\n'.join(self.stdout_lines()[-40:])
                + f'\n--- {self.name} stderr:\n' + self.stderr()[-4000:])


class ProcessGroup:
    """Test processes: any command (not only nodes), stdout lines in memory, stderr to a file.

    Not ``fgs_nodes.graph.spawn``: that starts a node from its spec and params
    file and merges stdout and stderr into one log, whereas tests start any
    command (``fgs run``, helpers, with a cwd) and check stdout and stderr
    apart. Stopping is shared: :meth:`kill_all` is ``fgs_nodes.graph.stop``.
    """
    def __init__(self, tmp_path):
        self._tmp = tmp_path
        self._procs = []

    def start(self, args, env=None, name=None, cwd=None):
        name = name or os.path.basename(str(args[0]))
        err = self._tmp / f'{name}.{len(self._procs)}.stderr'
        errf = open(err, 'w', encoding='utf-8')
        try:
            popen = subprocess.Popen(
                [str(a) for a in args], env=env, cwd=cwd or REPO_ROOT,
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=errf,
                text=True, start_new_session=True)
        finally:
            errf.close()
        proc = Proc(popen, name, err)
        self._procs.append(proc)
        return proc

    def describe(self):
        return '\n'.join(p.describe() for p in self._procs)

    def kill_all(self):
        from fgs_nodes.graph import stop
        stop(self._procs)
        for p in self._procs:
            p._thread.join(timeout=2.0)
            if p.popen.stdout:
                p.popen.stdout.close()


@pytest.fixture
def procs(tmp_path):
    group = ProcessGroup(tmp_path)
    try:
        yield group
    finally:
        group.kill_all()


def pids_with(text):
    """Live pids (not this one) whose command line has an argument containing ``text`` (e.g. a node's
    params file path, which names the run folder)."""
    out = []
    for d in os.listdir('/proc'):
        if d.isdigit() and int(d) != os.getpid():
            try:
                cmd = open(f'/proc/{d}/cmdline', 'rb').read().split(b'\0')
            except OSError:
                continue
            if any(text.encode() in a for a in cmd):
                out.append(int(d))
    return out


@pytest.fixture
def started():
    """Node processes a test spawns (``graph.spawn``): always stopped and closed at the end."""
    from fgs_nodes.graph import stop
    procs = []
    yield procs
    stop(procs, sigint_timeout_s=1.0, sigterm_timeout_s=1.0)
    for p in procs:
        p.close()


class StudyRuns(dict):
    """``{(geom, mode, proj): engine Result}``, each run on first access (``study_runs``)."""

    def __missing__(self, key):
        from fgs_nodes.core.engine import run
        from fgs_nodes.core.scenario import load_scenario
        from fgs_nodes.study import with_projection
        geom, mode, proj = key
        r = run(with_projection(load_scenario(os.path.join(REPO_ROOT, 'scenarios', f'{geom}_{mode}.yaml')), proj))
        r.extra['metrics'] = r.metrics()
        self[key] = r
        return r


@pytest.fixture(scope='session')
def study_runs():
    return StudyRuns()


@pytest.fixture(scope='session')
def superbit_single_bag(tmp_path_factory):
    """A 5 s SuperBIT single-star lockstep run on the node graph (own leased domain): its bag path."""
    from fgs_nodes.graph.run import run_scenario
    out = tmp_path_factory.mktemp('superbit_single_lockstep') / 'run'
    lease = allocate_domain_id()
    try:
        s = run_scenario(os.path.join(REPO_ROOT, 'scenarios', 'superbit_single.yaml'), out_dir=out, duration_s=5.0,
                         progress=False, time_mode='lockstep', domain_id=lease.domain_id)
    finally:
        lease.release()
    assert s.ok, s.message
    return s.bag_path
