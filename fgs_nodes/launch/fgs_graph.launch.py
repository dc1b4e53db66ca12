"""ROS 2 launch file (full ROS installs): the FGS node graph with the same
nodes and parameters as ``fgs run``.

    ros2 launch fgs_nodes fgs_graph.launch.py scenario:=/path/to/superbit_multi.yaml \
        out:=/tmp/run [time_mode:=lockstep] [duration_s:=30] [force:=true] [namespace:=bench1] \
        [domain:=42] [record:=false] [log_level:=warn] [log_levels:=estimator=debug,recorder=info] \
        [foxglove:=8765]

Parameters are generated from the scenario exactly as the project's launcher
does: ``fgs_nodes.graph.graph_nodes`` -> ``fgs_nodes.graph.write_params`` (params
files in ``<out>/params``, keyed ``/**``, ``use_sim_time`` by the same rule). An
``out`` folder that exists and is not empty is refused before anything starts,
as by ``fgs run`` (``force:=true`` uses it; an existing bag is never overwritten).

* ``namespace``: every node's namespace (the whole graph moves: ``/bench1/fgs/...``,
  ``/bench1/clock``; the sim-time ``/clock`` is remapped with it), as ``fgs run --namespace``.
* ``domain``: ``ROS_DOMAIN_ID`` of every node (default: the environment's).
* ``record:=false``: no recorder (the coordinator is told not to wait for one); no bag.
* ``log_level`` for every node, ``log_levels`` per node (``name=level,...``) over it.
* ``foxglove:=[HOST:]PORT`` (``true``: 8765): the Foxglove bridge too, as ``fgs run --foxglove``.

The run ends when the coordinator exits 0 (the recorder finalises the bag on
the shutdown that follows). Any node that exits non-zero while the run is on
(a crash, the recorder unable to write) shuts the launch down with an error and
a non-zero exit (the handler raises, which ``ros2 launch`` reports as "Caught
exception in launch" and exits 1). Nodes stopped by the launch's own shutdown
(Ctrl-C) exit 0.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = (  # (name, default or None if required, description)
    ('scenario', None, 'scenario YAML'),
    ('out', 'fgs_run', 'run folder (bag, params)'),
    ('time_mode', '', 'lockstep | realtime (default: the scenario)'),
    ('duration_s', '', 'override the run length [s]'),
    ('force', 'false', 'use an out folder that exists and is not empty (a bag is never overwritten)'),
    ('namespace', '', 'ROS namespace of the whole graph (e.g. bench1); default the root'),
    ('domain', '', 'ROS_DOMAIN_ID of every node (default: the environment\'s)'),
    ('record', 'true', 'false: no recorder, no bag'),
    ('log_level', 'info', 'log level of every node (debug, info, warn, error, fatal)'),
    ('log_levels', '', 'per-node log levels over log_level: name=level,name=level'),
    ('foxglove', '', 'serve the topics to Foxglove over WebSocket: [HOST:]PORT, true for 8765; empty: no bridge'),
)
LOG_LEVELS = ('debug', 'info', 'warn', 'error', 'fatal')


class NodeDied(RuntimeError):
    """A node of the graph exited non-zero while the run was on."""


def _flag(text: str, name: str) -> bool:
    t = text.strip().lower()
    if t in ('1', 'true', 'yes', 'on'):
        return True
    if t in ('0', 'false', 'no', 'off'):
        return False
    raise ValueError(f'{name}:={text!r}: expected true or false')


def _levels(default: str, per_node: str) -> dict:
    """``{node or '': level}`` from ``log_level`` and ``log_levels``; a bad level or item is a ValueError."""
    out = {'': default.strip().lower() or 'info'}
    for item in filter(None, (s.strip() for s in per_node.split(','))):
        name, sep, level = item.partition('=')
        if not sep or not name.strip():
            raise ValueError(f'log_levels: {item!r}: expected name=level')
        out[name.strip()] = level.strip().lower()
    for name, level in out.items():
        if level not in LOG_LEVELS:
            raise ValueError(f'log_level{"s" if name else ""}: {level!r}' + (f' for {name}' if name else '')
                             + f': expected one of {", ".join(LOG_LEVELS)}')
    return out


def on_node_exit(name: str):
    """The ``OnProcessExit`` callback of node ``name``: a non-zero exit while the launch is not already
    shutting down fails the launch (raises :class:`NodeDied`: error message, shutdown, exit 1)."""
    def handler(event, context):
        code = getattr(event, 'returncode', 0)
        if code and not getattr(context, 'is_shutdown', False):
            raise NodeDied(f'node {name} exited with code {code} while the run was on '
                           f'(its log: the launch output; the bag keeps what was flushed)')
        return None
    return handler


def _nodes(context):
    from fgs_nodes import topics as T
    from fgs_nodes.graph import graph_nodes, load_run_scenario, parse_foxglove, prepare_run_dir, write_params
    from fgs_nodes.graph.run import FOXGLOVE_PORT

    def arg(name):
        return LaunchConfiguration(name).perform(context)
    dur = arg('duration_s')
    ns = T.normalize_namespace(arg('namespace') or '/')
    record = _flag(arg('record'), 'record')
    levels = _levels(arg('log_level'), arg('log_levels'))
    domain = arg('domain').strip()
    if domain and not (domain.isdigit() and 0 <= int(domain) <= 232):
        raise ValueError(f'domain:={domain!r}: expected a ROS_DOMAIN_ID, an integer 0..232')
    fox = arg('foxglove').strip()
    if fox.lower() in ('true', 'yes', 'on'):
        fox = str(FOXGLOVE_PORT)
    foxglove = parse_foxglove(fox) if fox and fox.lower() not in ('false', 'no', 'off') else None
    sc = load_run_scenario(arg('scenario'), float(dur) if dur else None, time_mode=arg('time_mode') or None)
    out = prepare_run_dir(arg('out'), sc, allow_non_empty=_flag(arg('force'), 'force'))
    actions, clock = [], None
    for spec in graph_nodes(sc, out, namespace=ns, record=record, foxglove=foxglove):
        pf = write_params(out, spec, time_mode=sc.time_mode)
        extra = {'namespace': ns, 'remappings': [(T.CLOCK, T.resolved(T.CLOCK, ns))]} if ns != '/' else {}
        if domain:
            extra['additional_env'] = {'ROS_DOMAIN_ID': domain}
        node = Node(package='fgs_nodes', executable=spec.exe, name=spec.name, parameters=[str(pf)],
                    ros_arguments=['--log-level', levels.get(spec.name, levels[''])],
                    output='screen', emulate_tty=True, **extra)
        if spec.name == 'lockstep_clock':
            clock = node
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(target_action=node, on_exit=on_node_exit(spec.name))))
    # the run ends when the coordinator is done (the recorder finalises the bag on shutdown)
    actions.append(RegisterEventHandler(OnProcessExit(target_action=clock,
                                                      on_exit=[EmitEvent(event=Shutdown(reason='run complete'))])))
    return actions


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, description=text, **({} if default is None else {'default_value': default}))
          for name, default, text in ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
