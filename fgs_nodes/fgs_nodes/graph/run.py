"""Launch the FGS node graph from Python: one process per node, recorded, summarised.

    from fgs_nodes.launch import run_scenario
    summary = run_scenario("scenarios/superbit_multi.yaml", out_dir="runs/x")

Mirrors ROS 2 launch: each node is its own process (the executable under
``lib/fgs_nodes/`` with ``--ros-args -r __node:=<name> --params-file``), output
prefixed ``[node_name]`` and written to ``<run>/logs/<node>.log``, shutdown by
SIGINT -> SIGTERM -> SIGKILL with timeouts. The run gets its own
ROS_DOMAIN_ID (flock lease, the scheme the tests use) unless one is given.
The run folder holds ``scenario.yaml`` (resolved), ``params/``, ``logs/``,
``bag/`` (rosbag2, MCAP) and ``summary.json``.
"""
from __future__ import annotations

import fcntl
import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .. import graph_params as G

REPO = Path(__file__).resolve().parents[3]
DOMAIN_MIN, DOMAIN_MAX = 1, 101
SIGINT_TIMEOUT_S = 5.0
SIGTERM_TIMEOUT_S = 3.0
_counter = itertools.count()


class DomainLease:
    def __init__(self, domain_id, fd=None):
        self.domain_id, self._fd = domain_id, fd

    def release(self):
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def lease_domain() -> DomainLease:
    """A ROS_DOMAIN_ID no other flock-honouring process (launcher or test) holds."""
    lock_dir = os.environ.get('FGS_DOMAIN_LOCK_DIR', '/tmp')
    n = DOMAIN_MAX - DOMAIN_MIN + 1
    start = (os.getpid() * 53 + next(_counter) * 11) % n
    for k in range(n):
        did = DOMAIN_MIN + (start + k) % n
        fd = os.open(os.path.join(lock_dir, f'fgs-ros-domain-{did}.lock'), os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainLease(did, fd)
    raise RuntimeError('all ROS domain ids 1..101 are leased')


def prepare_run_dir(out_dir, scenario) -> Path:
    """Create a run folder with ``params/``, ``logs/`` and the resolved ``scenario.yaml``.

    Raises ``FileExistsError`` if it already holds a bag (a run never overwrites a recording).
    """
    run_dir = Path(out_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if (run_dir / 'bag').exists():
        raise FileExistsError(f'{run_dir / "bag"} already exists; choose a new --out folder')
    (run_dir / 'params').mkdir(exist_ok=True)
    (run_dir / 'logs').mkdir(exist_ok=True)
    (run_dir / 'scenario.yaml').write_text(scenario.to_yaml())
    return run_dir


def executable(name: str) -> Path:
    """``<prefix>/lib/fgs_nodes/<name>`` from AMENT_PREFIX_PATH (else the repo's ros2_ws install)."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        p = Path(prefix) / 'lib' / 'fgs_nodes' / name
        if prefix and p.is_file():
            return p
    p = REPO / 'ros2_ws' / 'install' / 'fgs_nodes' / 'lib' / 'fgs_nodes' / name
    if p.is_file():
        return p
    raise FileNotFoundError(f'executable {name} not found under lib/fgs_nodes (run make setup)')


@dataclass
class NodeSpec:
    name: str
    exe: str
    params: dict


@dataclass
class RunSummary:
    run_dir: Path
    bag_path: Path
    exit_code: int
    failed: list = field(default_factory=list)
    message: str = ''
    data: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.exit_code == 0


def graph_nodes(scenario, time_mode: str, run_dir: Path) -> list[NodeSpec]:
    """Every process of the run, in start order: recorder, scenario nodes, coordinator."""
    est = scenario.nodes['estimator']
    common = {'time_mode': time_mode, 'dt_s': scenario.dt_s, 'duration_s': scenario.duration_s}
    specs = [NodeSpec('recorder', 'recorder', {**common, 'bag_path': str(run_dir / 'bag'),
                                                'scenario_file': str(run_dir / 'scenario.yaml'),
                                                'camera_names': scenario.cameras, 'seed': scenario.seed})]
    exe = {n: ('fsc_camera' if t == 'fsc_camera' else n) for n, t in scenario.node_types.items()}
    for node in scenario.nodes:
        specs.append(NodeSpec(node, exe[node], G.node_params(scenario, node, time_mode)))
    specs.append(NodeSpec('lockstep_clock', 'lockstep_clock', {
        **common, 'scenario_file': str(run_dir / 'scenario.yaml'), 'camera_names': scenario.cameras,
        'estimator_inputs': list(est['inputs'])}))
    return specs


class _Proc:
    def __init__(self, spec: NodeSpec, args, env, log_path: Path, echo: bool, on_line):
        self.spec = spec
        self.name = spec.name
        self.log = open(log_path, 'w', encoding='utf-8')
        self.popen = subprocess.Popen([str(a) for a in args], env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                      start_new_session=True, bufsize=1)
        self.echo = echo
        self.on_line = on_line
        self.stopping = False
        self.thread = threading.Thread(target=self._pump, daemon=True)
        self.thread.start()

    def _pump(self):
        for line in self.popen.stdout:
            line = line.rstrip('\n')
            self.log.write(line + '\n')
            self.log.flush()
            if self.on_line(self, line) and self.echo:
                print(f'[{self.name}] {line}', file=sys.stderr, flush=True)

    def poll(self):
        return self.popen.poll()

    def signal(self, sig):
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def close(self):
        self.thread.join(timeout=2.0)
        self.log.close()


def stop_processes(procs, sigint_timeout=SIGINT_TIMEOUT_S, sigterm_timeout=SIGTERM_TIMEOUT_S) -> dict:
    """SIGINT -> SIGTERM -> SIGKILL (like ROS 2 launch); returns {name: how it ended}."""
    how = {}
    for stage, sig, timeout in (('SIGINT', signal.SIGINT, sigint_timeout),
                                ('SIGTERM', signal.SIGTERM, sigterm_timeout), ('SIGKILL', signal.SIGKILL, 5.0)):
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            break
        for p in alive:
            p.stopping = True
            p.signal(sig)
            how[p.name] = stage
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.02)
    for p in procs:
        try:
            p.popen.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            pass
    return how


def _load(scenario_or_path, duration_s):
    from ..core.scenario import Scenario, load_scenario
    if isinstance(scenario_or_path, Scenario):
        sc = scenario_or_path
        return sc.with_overrides(duration_s=float(duration_s)) if duration_s is not None else sc
    over = {'duration_s': float(duration_s)} if duration_s is not None else {}
    return load_scenario(scenario_or_path, **over)


def run_scenario(scenario_or_path, *, out_dir, time_mode=None, domain_id=None, duration_s=None,
                 progress=True, timeout_s=None, extra_env=None) -> RunSummary:
    """Run one scenario on the node graph; returns the :class:`RunSummary` (also in ``summary.json``).

    Parameters
    ----------
    scenario_or_path : Scenario or path
    out_dir : path
        The run folder (created; must not already hold a bag).
    time_mode : {"lockstep", "realtime"}, optional
        Default: the scenario's ``time_mode``.
    domain_id : int, optional
        ROS_DOMAIN_ID; default: a free one is leased for the run.
    duration_s : float, optional
        Override the scenario's run length.
    progress : bool
        Echo node output (``[node] ...``) and progress to stderr.
    timeout_s : float, optional
        Give up (non-zero exit) after this long; default generous.
    """
    from .. import bag as B
    sc = _load(scenario_or_path, duration_s)
    mode = time_mode or sc.settings.get('time_mode', 'lockstep')
    if mode not in ('lockstep', 'realtime'):
        raise ValueError(f'time_mode: expected lockstep or realtime, got {mode!r}')
    run_dir = prepare_run_dir(out_dir, sc)
    specs = graph_nodes(sc, mode, run_dir)
    lease = None
    if domain_id is None:
        lease = lease_domain()
        domain_id = lease.domain_id
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain_id), 'PYTHONUNBUFFERED': '1'})
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.update(extra_env or {})
    if timeout_s is None:
        timeout_s = 120.0 + (sc.duration_s * (1.5 if mode == 'realtime' else 1.0))
    events = {'progress': None, 'clock_done': None, 'recorder_done': None, 'connected': None}
    lock = threading.Lock()

    def on_line(proc, line):
        for key, tag in (('progress', 'PROGRESS '), ('clock_done', 'CLOCK_DONE '),
                         ('recorder_done', 'RECORDER_DONE '), ('connected', 'GRAPH_CONNECTED ')):
            if line.startswith(tag):
                try:
                    with lock:
                        events[key] = json.loads(line[len(tag):])
                except ValueError:
                    pass
                if key == 'progress' and progress:
                    e = events['progress']
                    print(f"[{proc.name}] {sc.name} {mode}: {100 * e['step'] / max(e['steps'], 1):3.0f} %  "
                          f"sim {e['sim_s']:.1f} s  wall {e['wall_s']:.1f} s", file=sys.stderr, flush=True)
                    return False
        return True

    procs: list[_Proc] = []
    failed, message, interrupted = [], '', False
    old_handlers = {}
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C / SIGTERM -> orderly shutdown, even where SIGINT was inherited as ignored
        def _interrupt(signum, frame):
            raise KeyboardInterrupt
        for sig in (signal.SIGINT, signal.SIGTERM):
            old_handlers[sig] = signal.signal(sig, _interrupt)
    t0 = time.monotonic()
    try:
        for s in specs:
            pf = run_dir / 'params' / f'{s.name}.yaml'
            pf.write_text(yaml.safe_dump(G.params_file_doc(s.name, s.params, use_sim_time=(mode == 'lockstep'
                                                                                            and s.name != 'lockstep_clock')),
                                         sort_keys=False))
            args = [executable(s.exe), '--ros-args', '-r', f'__node:={s.name}', '--params-file', pf]
            procs.append(_Proc(s, args, env, run_dir / 'logs' / f'{s.name}.log', progress, on_line))
        by_name = {p.name: p for p in procs}
        clock, rec = by_name['lockstep_clock'], by_name['recorder']
        clock_exit_t = None
        while True:
            time.sleep(0.05)
            for p in procs:
                if p in (clock, rec):
                    continue
                if p.poll() is not None:
                    failed.append(p.name)
            if failed:
                message = ', '.join(f'node {n} exited unexpectedly with code {by_name[n].poll()}' for n in failed)
                break
            rec_complete = (events['recorder_done'] or {}).get('why') == 'complete' and rec.poll() == 0
            if rec.poll() is not None and not rec_complete:
                failed.append('recorder')
                message = f'node recorder exited unexpectedly with code {rec.poll()}'
                break
            rc = clock.poll()
            if rc is not None:
                if rc != 0:
                    failed.append('lockstep_clock')
                    message = f'node lockstep_clock exited with code {rc}'
                    break
                if mode == 'realtime':
                    break
                clock_exit_t = clock_exit_t or time.monotonic()
                if rec.poll() is not None:
                    break
                if time.monotonic() - clock_exit_t > 30.0:
                    failed.append('recorder')
                    message = 'node recorder did not complete the bag within 30 s of the end'
                    break
            if time.monotonic() - t0 > timeout_s:
                failed.append('timeout')
                message = f'run did not finish within {timeout_s:.0f} s (step {(events["progress"] or {}).get("step")})'
                break
    except KeyboardInterrupt:
        interrupted = True
        message = 'interrupted (Ctrl-C)'
    finally:
        for sig in old_handlers:
            signal.signal(sig, signal.SIG_IGN)
        others = [p for p in procs if p.name != 'recorder']
        how = stop_processes(others)
        rec_p = [p for p in procs if p.name == 'recorder']
        how.update(stop_processes(rec_p))
        for p in procs:
            p.close()
        if lease is not None:
            lease.release()
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
    wall = time.monotonic() - t0
    exit_status = {p.name: {'returncode': p.poll(), 'stopped_by': how.get(p.name)} for p in procs}
    bag_path = run_dir / 'bag'
    counts = {}
    try:
        counts = B.topic_counts(bag_path)
    except Exception as exc:  # bag unreadable: report it
        message = (message + '; ' if message else '') + f'bag not readable: {exc}'
        failed = failed or ['recorder']
    cd = events['clock_done'] or {}
    run_wall = cd.get('wall_s') or wall
    sim_s = cd.get('sim_s') or (events['progress'] or {}).get('sim_s', 0.0)
    rates = {t: {'count': n, 'per_wall_s': n / run_wall if run_wall else None,
                 'per_sim_s': n / sim_s if sim_s else None} for t, n in counts.items()}
    code = 130 if interrupted else (1 if failed else 0)
    data = {
        'scenario': sc.name, 'seed': sc.seed, 'mode': mode, 'duration_s': sc.duration_s, 'dt_s': sc.dt_s,
        'domain_id': domain_id, 'sim_s': sim_s, 'run_wall_s': run_wall, 'total_wall_s': wall,
        'sim_s_per_wall_s': (sim_s / run_wall) if run_wall else None,
        'graph_connect_s': (events['connected'] or {}).get('wait_s'),
        'topics': rates, 'exit_status': exit_status, 'failed_nodes': failed, 'message': message,
        'exit_code': code, 'bag': str(bag_path), 'recorder': events['recorder_done'],
    }
    (run_dir / 'summary.json').write_text(json.dumps(data, indent=2, default=str))
    if progress:
        print(f'{sc.name} {mode}: ' + (f'FAILED: {message}' if code else
                                       f'{sim_s:.1f} sim-s in {run_wall:.1f} wall-s, bag {bag_path}'),
              file=sys.stderr, flush=True)
    return RunSummary(run_dir, bag_path, code, failed, message, data)
