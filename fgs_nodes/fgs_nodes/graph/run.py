"""Run the FGS node graph from Python: one process per node, recorded, summarised.

    from fgs_nodes.graph import run_scenario
    summary = run_scenario("scenarios/superbit_multi.yaml", out_dir="runs/x")

:func:`run_scenario` composes the steps: load the scenario
(:func:`load_run_scenario`), prepare the run folder and the node specs
(:func:`graph_nodes`), start the nodes, supervise them, stop them, summarise (:mod:`.summary`).
How processes are started and stopped is :mod:`.processes`; when a run is over, :mod:`.supervise`. The
run gets its own ROS_DOMAIN_ID (flock lease, the scheme the tests use) unless
one is given; either way it claims the id (:func:`~.domain.claim_domain`: a
second run given the same id is refused at once, naming this one) until every
node has exited, and every node dies with the launcher (parent-death signal).
The coordinator refuses a domain that already carries another FGS graph
(``GRAPH_CONFLICT``: the run ends with exit code 3 and no bag). The run folder
holds ``scenario.yaml`` (resolved), ``params/``, ``logs/``, ``bag/`` (rosbag2,
MCAP) and ``summary.json``.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

from .. import topics as T
from ..trace import TRACE_ENV, check_dir as check_trace_dir
from .domain import claim_domain, lease_domain
from .forkserver import run_fork_server
from .processes import echo_line, start_nodes, stop
from .specs import CLOCK_NODE, NodeSpec, local_node_env, prepare_run_dir, ros_env
from .summary import RunSummary, summarise
from .supervise import (PROBE_ENV, RECORDER_NODE, SHARE_PROBE_S, GraphEvents, Outcome, await_domain_clear,
                        bag_complete, supervise)



def load_run_scenario(scenario_or_path, duration_s=None, *, time_mode=None):
    """The scenario of a run: a ``Scenario`` or a YAML path, with the run length ``duration_s`` [s] and
    the ``time_mode`` (lockstep | realtime) overridden where given, validated by the schema
    (``ScenarioError``, a ``ValueError``, naming what is wrong). The run's nodes, its
    ``scenario.yaml`` and the bag's ``/fgs/scenario`` all carry the result."""
    from ..core.scenario import Scenario, load_scenario
    over = {k: v for k, v in (('duration_s', None if duration_s is None else float(duration_s)),
                               ('time_mode', time_mode or None)) if v is not None}
    if isinstance(scenario_or_path, Scenario):
        return scenario_or_path.with_overrides(**over) if over else scenario_or_path
    return load_scenario(scenario_or_path, **over)


COMPOSED_NODE = 'composed'   # the process of fgs run --compose (nodes/composed.py): every scenario node
BRIDGE_NODE = T.VIEWER_NODE   # fgs run --foxglove (nodes/foxglove_bridge.py): the topics over Foxglove's WebSocket
FOXGLOVE_PORT = 8765              # Foxglove's default port


def parse_foxglove(text) -> tuple[str, int]:
    """``(host, port)`` of ``fgs run --foxglove [HOST:]PORT`` / the launch file's ``foxglove:=``: ``'8765'``,
    ``'0'`` (a free port), ``'0.0.0.0:8765'`` (every interface); the host defaults to ``127.0.0.1`` (this
    machine only). ``ValueError`` naming what is wrong."""
    host, sep, port = str(text).strip().rpartition(':')
    host = host.strip('[]') if sep else '127.0.0.1'
    if not port.isdigit() or not 0 <= int(port) <= 65535 or not host:
        raise ValueError(f'--foxglove {text!r}: expected [HOST:]PORT, PORT 0..65535 (0: a free one), e.g. 8765 '
                         f'or 0.0.0.0:8765')
    return host, int(port)


def graph_nodes(scenario, run_dir: Path, *, namespace: str = '/', record: bool = True,
                compose: bool = False, foxglove=None, max_speed: float = 0.0) -> list[NodeSpec]:
    """Every process of the run, in start order: recorder, scenario nodes, Foxglove bridge, coordinator.

    Scenario nodes get ``Scenario.ros_parameters`` (their ``params.SCHEMA``); the recorder and the
    coordinator read the run's ``<run_dir>/scenario.yaml`` (:func:`~.specs.prepare_run_dir`).
    ``namespace`` (keyword only) is every node's ROS namespace (the whole graph moves with it);
    ``record=False`` (keyword only; the launch file's ``record:=false``) leaves the recorder out and
    tells the coordinator not to wait for it. ``compose=True`` (keyword only; ``fgs run --compose``) puts
    every scenario node in one process, :data:`COMPOSED_NODE` (:mod:`fgs_nodes.nodes.composed`), on one
    executor; the recorder and the coordinator stay processes of their own. ``foxglove`` (keyword only; ``fgs run
    --foxglove``, the launch file's ``foxglove:=``): ``(host, port)`` of :func:`parse_foxglove`, the bridge
    :data:`BRIDGE_NODE` serving the run's topics over the Foxglove WebSocket protocol; the coordinator starts time
    once its subscriptions are connected too (``expect_viewer``), so a live view has the run from its start.
    ``max_speed`` (keyword only; ``fgs run --max-speed``) [sim-s per wall-s]: lockstep time goes at most this
    fast (the coordinator's ``max_sim_s_per_wall_s``; 0: as fast as the graph goes).
    """
    ns = T.normalize_namespace(namespace)
    scenario_file = str(Path(run_dir) / 'scenario.yaml')
    specs = [NodeSpec(RECORDER_NODE, 'recorder', {'scenario_file': scenario_file,
                                                   'bag_path': str(Path(run_dir) / 'bag')}, namespace=ns)] if record else []
    nodes = [NodeSpec(node, node_type, scenario.ros_parameters(node), namespace=ns)
             for node, node_type in scenario.node_types.items()]
    specs += [NodeSpec(COMPOSED_NODE, 'composed', namespace=ns, children=tuple(nodes))] if compose else nodes
    if foxglove is not None:
        host, port = foxglove
        specs.append(NodeSpec(BRIDGE_NODE, BRIDGE_NODE, {'scenario_file': scenario_file, 'host': host, 'port': int(port)},
                              namespace=ns))
    specs.append(NodeSpec(CLOCK_NODE, 'lockstep_clock', {'scenario_file': scenario_file, 'expect_recorder': bool(record),
                                                          'expect_viewer': foxglove is not None,
                                                          'max_sim_s_per_wall_s': float(max_speed or 0.0)}, namespace=ns))
    return specs


LOOP_NODE_TYPES = ('optics_plant', 'estimator', 'fsm_controller', 'roll_actuator')   # the closed loop, with the cameras


def cpu_plan(specs, cameras, cpus) -> dict[str, tuple[int, ...]]:
    """``fgs run --pin-cpus``: the CPUs of each process, ``{name: (cpu, ...)}``.

    In lockstep the loop closes at every camera frame: plant, cameras, estimator and controller take
    their turns one after another, so they share the first of ``cpus`` (a hand-over between them is then a
    switch on one warm CPU, not a wake-up on another); the cameras alternate with the other CPUs in the
    order given (the first, third, ... on the loop's: every camera takes every PlantTruth, so the others
    work in parallel), and the recorder, the coordinator, the disturbance (it works ahead) and the gyro
    share the others. A composed process is the loop. Fewer than 2 CPUs: ``{}`` (nothing is pinned).

    Parameters
    ----------
    specs : sequence of NodeSpec
        The run's processes (:func:`graph_nodes`).
    cameras : sequence of str
        The scenario's cameras, the one that closes the loop most often first (:func:`loop_camera_order`).
    cpus : iterable of int
        The CPUs the run may use (the launcher's, ``os.sched_getaffinity(0)``).
    """
    cpus = sorted(set(cpus))
    if len(cpus) < 2:
        return {}
    loop, rest = (cpus[0],), tuple(cpus[1:])
    cams = list(cameras)
    out = {}
    for spec in specs:
        if spec.children or spec.exe in LOOP_NODE_TYPES:
            out[spec.name] = loop
        elif spec.exe == 'fsc_camera' and spec.name in cams:
            out[spec.name] = loop if cams.index(spec.name) % 2 == 0 else rest
        else:
            out[spec.name] = rest
    return out


def loop_camera_order(scenario) -> list[str]:
    """The cameras in the order :func:`cpu_plan` gives them the loop's CPU: the estimator's inputs (they close
    the loop, once per frame) by frame rate, fastest first, then the others (in scenario order)."""
    inputs = scenario.nodes['estimator']['inputs']
    fed = sorted((c for c in scenario.cameras if c in inputs), key=lambda c: -scenario.nodes[c]['rate_hz'])
    return fed + [c for c in scenario.cameras if c not in inputs]


SPLIT_ENV = {  # a graph split across hosts: DDS over the network, not this machine's loopback or shared memory
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
    'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4',
}


def parse_split(groups, node_names) -> dict[str, tuple[str, ...]]:
    """``{node: command prefix}`` from ``fgs run --split`` groups ``'NODE,NODE@PREFIX'``.

    Each group names nodes of the graph and the command that runs them on the other host; the command
    must ``exec`` its arguments there (``ip netns exec flight``; ``ssh -tt flight-computer`` with the
    run folder and the workspace at the same paths on both hosts). Nodes in no group run here.

    Raises
    ------
    ValueError
        A group without ``@``, an empty prefix or node list, a node that is not in the graph (naming
        the graph's nodes), or a node in two groups.
    """
    import shlex
    names = list(node_names)
    out: dict[str, tuple[str, ...]] = {}
    for g in groups:
        nodes_text, sep, prefix_text = g.partition('@')
        nodes = [n.strip() for n in nodes_text.split(',') if n.strip()]
        try:
            prefix = tuple(shlex.split(prefix_text))
        except ValueError as exc:
            raise ValueError(f'--split {g!r}: the command after @: {exc}') from None
        if not sep or not nodes or not prefix:
            raise ValueError(f'--split {g!r}: expected NODE[,NODE...]@COMMAND, e.g. '
                             f"'estimator,fsm_controller@ip netns exec flight'")
        for n in nodes:
            if n not in names:
                raise ValueError(f'--split {g!r}: {n!r} is not a node of this graph (nodes: {", ".join(names)})')
            if n in out:
                raise ValueError(f'--split: node {n!r} is in two groups')
            out[n] = prefix
    return out


def default_timeout_s(scenario, time_mode: str, max_speed: float | None = None) -> float:
    """A generous wall-clock limit [s] for a run: 120 s of start-up plus the run (x1.5 in realtime; lockstep at
    ``max_speed`` [sim-s per wall-s], 1.5 times the run's wall time at that speed)."""
    if time_mode == 'realtime':
        return 120.0 + scenario.duration_s * 1.5
    return 120.0 + scenario.duration_s * max(1.0, 1.5 / max_speed if max_speed else 0.0)


class _Interrupts:
    """In the main thread: SIGINT/SIGTERM raise KeyboardInterrupt (an orderly shutdown, even where
    SIGINT was inherited as ignored); :meth:`ignore` while shutting down; restored on exit.
    :attr:`signum` is the signal that interrupted (None: none, or a KeyboardInterrupt of another
    origin, reported as Ctrl-C); :meth:`message` says which."""

    def __init__(self):
        self.old = {}
        self.signum = None

    def message(self) -> str:
        return 'interrupted (SIGTERM)' if self.signum == signal.SIGTERM else 'interrupted (Ctrl-C)'

    @contextmanager
    def raising(self):
        if threading.current_thread() is threading.main_thread():
            def _interrupt(signum, frame):
                if self.signum is None:
                    self.signum = signum
                raise KeyboardInterrupt
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, _interrupt)
        try:
            yield self
        finally:
            for sig, h in self.old.items():
                signal.signal(sig, h)

    def ignore(self):
        for sig in self.old:
            signal.signal(sig, signal.SIG_IGN)


def _progress_printer(sc, mode):
    def show(proc, e):
        echo_line(proc.name, f"{sc.name} {mode}: {100 * e['step'] / max(e['steps'], 1):3.0f} %  "
                             f"sim {e['sim_s']:.1f} s  wall {e['wall_s']:.1f} s")
    return show


def _stop_graph(procs, stacks=None, *, bag_closed: bool = False) -> dict:
    """Stop every node, the recorder last (it records the others' last messages and finalises the bag),
    or with the others when its bag is already closed (``bag_closed``: a complete lockstep bag);
    returns once each has exited and is reaped (the caller then releases the domain), or after a
    last SIGKILL wait for one that is stuck (it keeps the domain claimed through its inherited fd).
    ``stacks`` (a dict) gets the nodes that did not stop on SIGINT and where their stacks are (:func:`stop`)."""
    if bag_closed:
        how = stop(procs, stacks=stacks)
    else:
        how = stop([p for p in procs if p.name != RECORDER_NODE], stacks=stacks)
        how.update(stop([p for p in procs if p.name == RECORDER_NODE], stacks=stacks))
    for p in procs:
        if p.poll() is None:
            how.update(stop([p], sigint_timeout_s=0.0, sigterm_timeout_s=0.0, sigkill_timeout_s=10.0, stacks=stacks))
        p.close()
    return how


def run_scenario(scenario_or_path, *, out_dir, time_mode=None, domain_id=None, duration_s=None,
                 progress=True, timeout_s=None, extra_env=None, share_domain=False,
                 allow_non_empty=True, domain_source=None, namespace=None, split=None,
                 compose=False, pin_cpus=False, foxglove=None, max_speed=None) -> RunSummary:
    """Run one scenario on the node graph; returns the :class:`RunSummary` (also in ``summary.json``).

    Parameters
    ----------
    scenario_or_path : Scenario or path
    out_dir : path
        The run folder (created; must not already hold a bag).
    time_mode : {"lockstep", "realtime"}, optional
        Default: the scenario's ``time_mode``.
    domain_id : int, optional
        ROS_DOMAIN_ID; default: a free one is leased for the run. Either way the run claims it
        (:func:`~.domain.claim_domain`) until its last node has exited.
    duration_s : float, optional
        Override the run length [s].
    progress : bool
        Echo node output (``[node] ...``) and progress to stderr.
    timeout_s : float, optional
        Give up (non-zero exit) after this long [s]; default :func:`default_timeout_s`.
    extra_env : dict, optional
        Added to every node's environment (:func:`fgs_nodes.graph.specs.ros_env`).
    share_domain : bool
        With ``domain_id``: run even if another fgs run claims the domain (a shared claim); the
        coordinator is then started alone first and watches the domain for ``SHARE_PROBE_S``
        (``$FGS_DOMAIN_PROBE_S``) before the other nodes start, and refuses if it carries FGS traffic.

    allow_non_empty : bool
        False (``fgs run`` without ``--force``): an ``out_dir`` that exists and is not empty is refused
        (``FileExistsError``), after the domain is claimed and before anything is written.
    domain_source : str, optional
        Where ``domain_id`` came from, for the progress line (e.g. the exported ``ROS_DOMAIN_ID``).
    namespace : str, optional
        The graph's ROS namespace (``bench1`` or ``/lab/bench1``; default the root): every topic moves
        under it (``/bench1/fgs/...``, ``/bench1/clock``), so graphs in different namespaces share a
        domain without seeing each other; each (domain, namespace) is claimed apart. The bag records
        the canonical names (:mod:`fgs_nodes.topics`), so it does not depend on the namespace.
        ``ValueError`` if it is not a ROS namespace.
    split : sequence of str, optional
        ``fgs run --split`` groups, ``'NODE,NODE@COMMAND'`` (:func:`parse_split`): those nodes are started
        through ``COMMAND`` (on another host, or in another network namespace), the others here; the
        nodes' DDS then goes over the network (:data:`SPLIT_ENV`, unless set in ``extra_env`` or the
        environment). The launcher supervises and stops them all alike.
    compose : bool
        Every scenario node in one process on one executor (:func:`graph_nodes`); the topics, the bag and
        the supervision are the same (the composed process is one node process to the launcher).
    pin_cpus : bool
        Keyword only (``fgs run --pin-cpus``): each process on the CPUs of :func:`cpu_plan` (the loop on
        one CPU, the rest on the others); ``summary.json`` holds every process's CPUs (``cpu_affinity``).
    foxglove : (str, int), optional
        Keyword only (``fgs run --foxglove [HOST:]PORT``, :func:`parse_foxglove`): also start the Foxglove bridge
        (:mod:`fgs_nodes.nodes.foxglove_bridge`) on that address; it fails the run if it cannot listen there.
    max_speed : float, optional
        Keyword only (``fgs run --max-speed``) [sim-s per wall-s]: lockstep time goes at most this fast, e.g. 1
        to watch a run at its own pace or to act on a run while it is on; default as fast as the graph goes.
        The results do not depend on it. ``ValueError`` if it is not finite and > 0, or the run is not lockstep.

    Returns
    -------
    RunSummary
        ``exit_code`` 0 (complete), 1 (a node failed, the run timed out or
        the bag is unreadable), 3 (the domain carries another FGS graph: refused, no bag) or 130
        (interrupted: Ctrl-C or SIGTERM, told apart in the message).

    Raises
    ------
    DomainBusy
        ``domain_id`` is claimed by another fgs run (or the nodes of one whose launcher died), and
        not ``share_domain``: nothing is started and the run folder is not created.
    ValueError
        A bad ``split`` group, or ``$FGS_TRACE_DIR`` (in ``extra_env`` or the environment) that cannot be
        created or written: nothing is started.

    The node processes started here are forked by the run's fork server (:mod:`.forkserver`), which has
    imported numpy and the ROS-free modules once for all of them; ``FGS_FORKSERVER=0`` (in ``extra_env`` or
    the environment) starts each as its own executable instead.
    """
    if max_speed is not None and not (math.isfinite(max_speed) and max_speed > 0):
        raise ValueError(f'max_speed: expected a finite number > 0 [sim-s per wall-s], got {max_speed!r}')
    with run_fork_server(out_dir, extra_env) as forkserver:
        return _run_scenario(scenario_or_path, out_dir=out_dir, time_mode=time_mode, domain_id=domain_id,
                             duration_s=duration_s, progress=progress, timeout_s=timeout_s, extra_env=extra_env,
                             share_domain=share_domain, allow_non_empty=allow_non_empty,
                             domain_source=domain_source, namespace=namespace, split=split, compose=compose,
                             pin_cpus=pin_cpus, foxglove=foxglove, max_speed=max_speed, forkserver=forkserver)


def _run_scenario(scenario_or_path, *, out_dir, time_mode, domain_id, duration_s, progress, timeout_s, extra_env,
                  share_domain, allow_non_empty, domain_source, namespace, split, compose, pin_cpus, foxglove,
                  max_speed, forkserver) -> RunSummary:
    sc = load_run_scenario(scenario_or_path, duration_s, time_mode=time_mode)
    mode = sc.time_mode
    if max_speed is not None and mode != 'lockstep':
        raise ValueError(f'max_speed (fgs run --max-speed): only in lockstep; this run is {mode}')
    ns = T.normalize_namespace(namespace)
    prefixes = parse_split(split or (), [x.name for x in graph_nodes(sc, Path(out_dir), namespace=ns,
                                                                     compose=compose, foxglove=foxglove)])
    if prefixes:
        extra_env = {**{k: v for k, v in SPLIT_ENV.items() if k not in os.environ}, **(extra_env or {})}
    trace_dir = (extra_env or {}).get(TRACE_ENV, os.environ.get(TRACE_ENV))
    if trace_dir:   # every node would fail at start-up: say it once, before anything starts
        check_trace_dir(trace_dir)
    note = {'command': 'fgs run', 'scenario': sc.name, 'run_dir': str(Path(out_dir))}
    if domain_id is None:
        lease = lease_domain(claim=note, namespace=ns)
        share_domain = False
    else:
        lease = claim_domain(int(domain_id), info=note, shared=share_domain, namespace=ns)
    domain_id = lease.domain_id
    try:
        run_dir = prepare_run_dir(out_dir, sc, allow_non_empty=allow_non_empty)
    except BaseException:
        lease.release()
        raise
    specs = [replace(x, prefix=prefixes.get(x.name, ())) for x in graph_nodes(sc, run_dir, namespace=ns,
                                                                              compose=compose, foxglove=foxglove,
                                                                              max_speed=max_speed or 0.0)]
    if pin_cpus:
        plan = cpu_plan(specs, loop_camera_order(sc), os.sched_getaffinity(0))
        specs = [replace(x, cpus=plan.get(x.name, ())) for x in specs]
    if progress:
        print(f'{sc.name} {mode}: ROS domain {domain_id}' + (f' ({domain_source})' if domain_source else '')
              + (f', namespace {ns}' if ns != '/' else '')
              + f'; watch it with: ROS_DOMAIN_ID={domain_id} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST '
              f'ros2 topic hz {T.resolved(T.wire_topic(T.ESTIMATE, mode), ns)}'
              + (' (lockstep: the estimates travel in blocks of steps)' if mode == 'lockstep' else ''),
              file=sys.stderr, flush=True)
    events = GraphEvents(on_progress=_progress_printer(sc, mode) if progress else None)
    procs, how, outcome, interrupted, stacks = [], {}, Outcome('complete'), False, {}
    interrupts = _Interrupts()
    env = ros_env(domain_id, extra=extra_env)
    probe_s = float(env.pop(PROBE_ENV, SHARE_PROBE_S))  # only the coordinator of a shared run probes
    local = local_node_env(env)   # a node started here, on this domain alone: discovery's initial peers too

    def env_for(name: str, **more) -> dict:
        return {**(env if prefixes.get(name) else local), **more}
    start = dict(run_dir=run_dir, time_mode=mode, echo=progress, on_line=events.on_line, started=procs, lease=lease,
                 forkserver=forkserver)
    t0 = time.monotonic()
    try:
        with interrupts.raising():
            try:
                if share_domain:  # the coordinator alone first: its probe must not share the domain with our nodes
                    clock = [s for s in specs if s.name == CLOCK_NODE]
                    specs = [s for s in specs if s.name != CLOCK_NODE]
                    start_nodes(clock, env=env, env_for=lambda name: env_for(name, **{PROBE_ENV: str(probe_s)}),
                                **start)
                    outcome = await_domain_clear(procs[0], events, timeout_s=60.0 + probe_s,
                                                 domain_id=domain_id) or outcome
                if outcome.ok:
                    start_nodes(specs, env=env, env_for=env_for, **start)
                    outcome = supervise(procs, events, time_mode=mode, since=t0, domain_id=domain_id,
                                        liveness_s=sc.liveness_bound_s,
                                        timeout_s=default_timeout_s(sc, mode, max_speed) if timeout_s is None else timeout_s)
            except KeyboardInterrupt:
                interrupted = True
            finally:
                interrupts.ignore()
                how = _stop_graph(procs, stacks, bag_closed=bag_complete(events))
    finally:
        lease.release()  # after _stop_graph: every node has exited (a stuck one keeps the claim itself)
    message = interrupts.message() if interrupted else outcome.message
    failed = [] if interrupted else list(outcome.failed)
    return summarise(sc, mode, run_dir, domain_id, procs, how, events, failed, message, interrupted,
                      time.monotonic() - t0, progress, conflict=not interrupted and outcome.status == 'conflict',
                      namespace=ns, stacks=stacks)


def run_and_evaluate(scenario, *, out_dir, time_mode='lockstep', progress=True, **run_options):
    """Run ``scenario`` on the node graph and evaluate its bag into the reference engine's metrics table.

    The one path from a graph run to metrics (``fgs study --graph``, ``fgs sweep --graph``): the bag is
    evaluated by :func:`fgs_nodes.evaluate.bagmetrics.evaluate` against ``scenario`` (in lockstep the
    table equals the engine's, bit for bit).

    Parameters
    ----------
    scenario : Scenario
    out_dir : path
        The run folder (see :func:`run_scenario`).
    time_mode : {"lockstep", "realtime"}
    progress : bool
        Echo node output and progress to stderr.
    **run_options
        Passed to :func:`run_scenario` (``domain_id``, ``timeout_s``, ...).

    Returns
    -------
    (dict or None, RunSummary)
        The metrics (with ``bag``, the bag's path, and ``graph``: time mode, simulated and wall seconds
        of the run) or None when the run did not complete (``summary.message`` says why); the summary.
    """
    from .. import bag as B
    from ..evaluate import bagmetrics
    s = run_scenario(scenario, out_dir=out_dir, time_mode=time_mode, progress=progress, **run_options)
    if not s.ok:
        return None, s
    m = bagmetrics.evaluate(B.read_bag(s.bag_path), scenario=scenario)[0]
    m['bag'] = str(s.bag_path)
    m['graph'] = {k: s.data[k] for k in ('mode', 'sim_s', 'run_wall_s', 'sim_s_per_wall_s')}
    return m, s
