"""What a node process is before it starts: its spec, environment, run folder, params file and command line.

Every node is started like ``ros2 run`` does: the executable under ``lib/fgs_nodes/`` (:func:`executable`)
with ``--ros-args -r __node:=<name> --params-file <run>/params/<name>.yaml`` (:func:`node_command`).

The rules said once:

* the ROS environment of a run: :func:`ros_env`;
* the params file and ``use_sim_time`` (true in lockstep for every node but
  ``lockstep_clock``, which publishes ``/clock``): :func:`write_params`.
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import yaml

from ..core.params import TIME_MODES

REPO = Path(__file__).resolve().parents[3]
CLOCK_NODE = 'lockstep_clock'


PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'   # Fast DDS 2.x (Jazzy)
HEARTBEAT_PERIOD_NS = 100_000_000   # [ns] a reliable writer's periodic heartbeat (Fast DDS: 3 s)
LOCAL_PARTICIPANTS = 32   # a local node announces itself to this host's participant ids 0..31 on its domain
INITIAL_ANNOUNCEMENTS = (40, 100_000_000)   # a local node's first announcements: (count, period [ns]) (Fast DDS: 5, 100 ms)


def ros_env(domain_id: int, *, extra: Optional[dict] = None) -> dict:
    """The environment of a node process: ``os.environ`` plus the run's ROS settings.

    Parameters
    ----------
    domain_id : int
        ``ROS_DOMAIN_ID`` of the run.
    extra : dict, optional
        Applied last, over everything (e.g. a test's ``FGS_*`` switches).

    Returns
    -------
    dict
        A new dict (``os.environ`` is not changed): ``ROS_DOMAIN_ID``,
        ``PYTHONUNBUFFERED=1`` (output is line by line), and, unless already
        set, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
        ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp`` and ``OPENBLAS_NUM_THREADS=1``
        (a node's arrays are a few elements: a BLAS thread pool per process
        only costs CPU at its start and around each fork); with Fast DDS (and no
        ``FASTRTPS_DEFAULT_PROFILES_FILE`` of the user's), the profile of
        :func:`fastdds_profile`.
    """
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(int(domain_id)), 'PYTHONUNBUFFERED': '1'})
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    env.update({k: str(v) for k, v in (extra or {}).items()})
    if env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp' and not env.get(PROFILES_ENV):
        env[PROFILES_ENV] = str(fastdds_profile())
    return env


def fastdds_profile(domain_id: int | None = None, *, participants: int = LOCAL_PARTICIPANTS) -> Path:
    """The Fast DDS profile of a run's nodes (``FASTRTPS_DEFAULT_PROFILES_FILE``), written once (atomically) in
    the temporary directory.

    * Every data writer's heartbeat period is :data:`HEARTBEAT_PERIOD_NS` (Fast DDS: 3 s). A reliable reader
      acknowledges, and asks for what it missed, on a heartbeat: a writer waiting for its last sample to be
      acknowledged (the coordinator's last /clock tick, ``wait_for_all_acked``) waited up to 3 s, and a sample
      lost on the way (a loaded machine, a link between hosts) came up to 3 s late.
    * With ``domain_id`` (:func:`local_node_env`: a node the launcher starts on this host, on that domain and
      no other), initial peers at the discovery ports of this host's first ``participants`` participants on
      that domain. Localhost-only discovery has no multicast where ``lo`` carries none, and Fast DDS then
      announces a participant to ``127.0.0.1`` at the ports of participant ids 0-3 only (its default
      initial-peers range): of a run's eight node processes, those with ids 4-7 did not hear of each other
      from their first announcements and met at the next periodic one, up to 3 s later. The ports are the
      RTPS well-known metatraffic unicast ports, ``7400 + 250 * domain + 10 + 2 * id``: they belong to one
      domain, so a process that joins another domain too (a bridge) must not have them.
    """
    count, period_ns = INITIAL_ANNOUNCEMENTS
    name = (f'domain{int(domain_id)}-peers{participants}-ann{count}x{period_ns}-' if domain_id is not None else '') + \
        f'hb{HEARTBEAT_PERIOD_NS}'
    path = Path(tempfile.gettempdir()) / 'fgs-fastdds' / f'{name}.xml'
    if path.is_file():
        return path
    peers = ''
    if domain_id is not None:
        locators = ''.join(f'<locator><udpv4><address>127.0.0.1</address><port>{7400 + 250 * int(domain_id) + 10 + 2 * i}'
                           f'</port></udpv4></locator>' for i in range(participants))
        peers = ('<participant profile_name="fgs_local_node" is_default_profile="true"><rtps><builtin>'
                 f'<discovery_config><initialAnnouncements><count>{count}</count><period><sec>0</sec>'
                 f'<nanosec>{period_ns}</nanosec></period></initialAnnouncements></discovery_config>'
                 f'<initialPeersList>{locators}</initialPeersList></builtin></rtps></participant>')
    text = ('<?xml version="1.0" encoding="UTF-8" ?>\n<dds xmlns="http://www.eprosima.com"><profiles>' + peers +
            '<data_writer profile_name="fgs_writer" is_default_profile="true"><times><heartbeatPeriod>'
            f'<sec>0</sec><nanosec>{HEARTBEAT_PERIOD_NS}</nanosec></heartbeatPeriod></times></data_writer>'
            '</profiles></dds>\n')
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + '.', suffix='.tmp')   # one per writer (threads too)
    with os.fdopen(fd, 'w') as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def local_node_env(env: dict) -> dict:
    """``env`` (:func:`ros_env`) for a node the launcher starts on this host with no prefix command, on the
    run's domain and no other: with localhost discovery and the launcher's own profile, the profile with
    initial peers (:func:`fastdds_profile`); otherwise ``env`` itself."""
    if (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST' and env.get('RMW_IMPLEMENTATION') == 'rmw_fastrtps_cpp'
            and env.get(PROFILES_ENV) == str(fastdds_profile())):
        return {**env, PROFILES_ENV: str(fastdds_profile(int(env['ROS_DOMAIN_ID'])))}
    return env


def prepare_run_dir(out_dir, scenario, *, allow_non_empty: bool = True) -> Path:
    """Create a run folder with ``params/``, ``logs/`` and the resolved ``scenario.yaml``.

    Parameters
    ----------
    out_dir : path
        The run folder (created with its parents).
    scenario : Scenario
        Written as ``scenario.yaml`` (``Scenario.to_yaml()``).
    allow_non_empty : bool
        Keyword only. False (``fgs run`` without ``--force``): an existing folder that is not
        empty is refused. True (``--force``, and the default for library callers): it is used.

    Raises
    ------
    FileExistsError
        If it already holds a ``bag/`` (a run never overwrites a recording, not even with
        ``--force``), or it is not empty and ``allow_non_empty`` is False.
    OSError
        The folder cannot be created or written (read-only, full disk).
    """
    run_dir = Path(out_dir)
    if (run_dir / 'bag').exists():
        raise FileExistsError(f'{run_dir / "bag"} already exists: a run never overwrites a recording '
                              '(not even with --force); choose a new --out folder')
    if not allow_non_empty and run_dir.is_dir() and any(run_dir.iterdir()):
        raise FileExistsError(f'{run_dir} exists and is not empty; choose a new --out folder, or pass --force '
                              '(which uses it but still never overwrites a bag)')
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / 'params').mkdir(exist_ok=True)
    (run_dir / 'logs').mkdir(exist_ok=True)
    (run_dir / 'scenario.yaml').write_text(scenario.to_yaml())
    return run_dir


def executable(name) -> Path:
    """The node executable ``<prefix>/lib/fgs_nodes/<name>``.

    Parameters
    ----------
    name : str or path
        An executable name (searched in ``AMENT_PREFIX_PATH``, then the repo's
        ``ros2_ws/install``), or a path to an executable file (used as is).

    Raises
    ------
    FileNotFoundError
        If there is no such executable (the workspace is not built).
    """
    if os.sep in str(name):
        p = Path(name)
        if p.is_file():
            return p
        raise FileNotFoundError(f'executable {name} not found')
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
    """One node process of a run.

    Attributes
    ----------
    name : str
        The ROS node name (``__node:=``); also the params and log file names.
    exe : str
        The executable (see :func:`executable`), e.g. ``fsc_camera`` for every camera.
    params : dict
        ROS parameters, ``{name: value}`` (without ``use_sim_time``).
    namespace : str
        The node's ROS namespace (``__ns:=``; ``'/'``, the default, adds no remap): every FGS topic
        moves with it (:mod:`fgs_nodes.topics`).
    prefix : tuple of str
        Put before the command line, e.g. ``('ip', 'netns', 'exec', 'sim')`` to run the node in a network
        namespace (the command must ``exec`` the node, so signals and the parent-death signal reach it).
    children : tuple of NodeSpec
        A composed process (``exe`` ``composed``, :mod:`fgs_nodes.nodes.composed`): the nodes it holds, each
        with its own params file; ``params`` is then unused.
    cpus : tuple of int
        The CPUs the process may run on (``sched_setaffinity`` before exec, inherited by every thread and
        by a prefix command's exec); empty: wherever the launcher may (``fgs run --pin-cpus``:
        :func:`fgs_nodes.graph.run.cpu_plan`).
    """
    name: str
    exe: str
    params: dict = field(default_factory=dict)
    namespace: str = '/'
    prefix: tuple = ()
    children: tuple = ()
    cpus: tuple = ()


def uses_sim_time(node: str, time_mode: str) -> bool:
    """``use_sim_time`` of a node: true in lockstep for every node but the clock (it publishes ``/clock``)."""
    if time_mode not in TIME_MODES:
        raise ValueError(f'time_mode: expected lockstep or realtime, got {time_mode!r}')
    return time_mode == 'lockstep' and node != CLOCK_NODE


def params_document(node: str, params: dict, *, use_sim_time: bool) -> dict:
    """A ``--params-file`` document ``{'/**': {ros__parameters: {...}}}`` of ``params`` (nested dicts are
    nested parameters: ``{'camera': {'fsc1': {...}}}`` declares ``camera.fsc1.*``). Keyed ``/**`` (every
    node, any namespace), since each node gets a file of its own: it applies whatever the node's name
    or namespace (``ros2 run ... --ros-args -r __ns:=/bench1 --params-file <file>``); ``node`` names
    the node in error messages.

    Empty lists are left out: rcl's YAML parser cannot type them, and the node's declared default
    is ``[]``. A non-finite number is an error (``ValueError`` naming it): a params file carries what
    the scenario says or nothing.
    """
    def clean(d: dict, where: str) -> dict:
        out = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out[k] = clean(v, f'{where}{k}.')
            elif isinstance(v, (list, tuple)):
                if len(v) == 0:
                    continue
                if any(isinstance(x, float) and not math.isfinite(x) for x in v):
                    raise ValueError(f'{node}: parameter {where}{k}: non-finite value in {list(v)}')
                out[k] = list(v)
            else:
                if isinstance(v, float) and not math.isfinite(v):
                    raise ValueError(f'{node}: parameter {where}{k}: non-finite value {v}')
                out[k] = v
        return out
    body = clean(params, '')
    body['use_sim_time'] = bool(use_sim_time)
    return {'/**': {'ros__parameters': body}}


def write_params(run_dir, spec: NodeSpec, *, time_mode: str) -> Path:
    """Write the node's ``--params-file``: ``<run_dir>/params/<name>.yaml``.

    Parameters
    ----------
    run_dir : path
        The run folder (``params/`` is created if missing).
    spec : NodeSpec
        The node; its ``params`` are written with ``use_sim_time`` added.
    time_mode : {"lockstep", "realtime"}
        Keyword only; decides ``use_sim_time`` (:func:`uses_sim_time`).

    Returns
    -------
    Path
        The file, a ``{'/**': {ros__parameters: {...}}}`` YAML document
        (:func:`params_document`).
    """
    sim = uses_sim_time(spec.name, time_mode)
    pf = Path(run_dir) / 'params' / f'{spec.name}.yaml'
    pf.parent.mkdir(parents=True, exist_ok=True)
    pf.write_text(yaml.dump(params_document(spec.name, spec.params, use_sim_time=sim), sort_keys=False,
                            Dumper=getattr(yaml, 'CSafeDumper', yaml.SafeDumper)))   # libyaml: 5x faster
    return pf


def node_command(spec: NodeSpec, params_file) -> list[str]:
    """The ``ros2 run``-style command line of a node: ``[prefix] exe --ros-args -r __node:=<name>
    [-r __ns:=<ns> -r /clock:=<ns>/clock] --params-file <file>`` (:func:`fgs_nodes.topics.node_remaps`);
    of a composed process (``spec.children``; ``params_file`` one per child, in order): ``[prefix] composed
    --node <name>=<type>=<file> ... --namespace <ns>``.

    In a namespace, rclpy's sim-time subscription (the absolute ``/clock``) is remapped to the
    namespace's clock, the one the graph's coordinator publishes (:func:`fgs_nodes.topics.resolved`).
    """
    from .. import topics as T
    if spec.children:   # a composed process: its nodes' own params files (written by start_nodes)
        nodes = [a for c, pf in zip(spec.children, params_file) for a in ('--node', f'{c.name}={c.exe}={pf}')]
        return [*map(str, spec.prefix), str(executable(spec.exe)), *nodes, '--namespace',
                T.normalize_namespace(spec.namespace)]
    return [*map(str, spec.prefix), str(executable(spec.exe)), '--ros-args', *T.node_remaps(spec.name, spec.namespace),
            '--params-file', str(params_file)]
