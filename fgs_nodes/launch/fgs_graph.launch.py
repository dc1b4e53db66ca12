"""ROS 2 launch file (full ROS installs): the FGS node graph with the same
nodes and parameters as ``fgs run``.

    ros2 launch fgs_nodes fgs_graph.launch.py scenario:=/path/to/superbit_multi.yaml \
        out:=/tmp/run time_mode:=lockstep [duration_s:=30] [force:=true]

Parameters are generated from the scenario exactly as the project's launcher
does: ``fgs_nodes.graph.graph_nodes`` -> ``fgs_nodes.graph.write_params`` (params
files in ``<out>/params``, ``use_sim_time`` by the same rule). An ``out`` folder
that exists and is not empty is refused before anything starts, as by ``fgs run``
(``force:=true`` uses it; an existing bag is never overwritten).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    from fgs_nodes.graph import graph_nodes, load_run_scenario, prepare_run_dir, write_params
    dur = LaunchConfiguration('duration_s').perform(context)
    sc = load_run_scenario(LaunchConfiguration('scenario').perform(context), float(dur) if dur else None,
                           time_mode=LaunchConfiguration('time_mode').perform(context) or None)
    force = LaunchConfiguration('force').perform(context).lower() in ('1', 'true', 'yes')
    out = prepare_run_dir(LaunchConfiguration('out').perform(context), sc, allow_non_empty=force)
    actions = []
    clock = None
    for spec in graph_nodes(sc, out):
        pf = write_params(out, spec, time_mode=sc.time_mode)
        node = Node(package='fgs_nodes', executable=spec.exe, name=spec.name, parameters=[str(pf)],
                    output='screen', emulate_tty=True)
        if spec.name == 'lockstep_clock':
            clock = node
        actions.append(node)
    # the run ends when the coordinator is done (the recorder finalises the bag on shutdown)
    actions.append(RegisterEventHandler(OnProcessExit(target_action=clock,
                                                      on_exit=[EmitEvent(event=Shutdown(reason='run complete'))])))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('scenario', description='scenario YAML'),
        DeclareLaunchArgument('out', default_value='fgs_run', description='run folder (bag, params)'),
        DeclareLaunchArgument('time_mode', default_value='', description='lockstep | realtime (default: the scenario)'),
        DeclareLaunchArgument('duration_s', default_value='', description='override the run length [s]'),
        DeclareLaunchArgument('force', default_value='false',
                              description='use an out folder that exists and is not empty (a bag is never overwritten)'),
        OpaqueFunction(function=_nodes),
    ])
